#!/usr/bin/env bash
# Installs the Debian packages gpis-grasp builds and tests against. Idempotent: packages already
# present are left as they are. Runs apt-get through sudo when not root.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  python3 python3-dev python3-venv
  libeigen3-dev libopenblas-dev
  libgtest-dev
  liborocos-kdl-dev liburdfdom-dev liburdfdom-tools
  libbullet-dev libbullet-extras-dev
  chromium
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all Debian packages present"
  exit 0
fi

sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
echo "install-deps: installing ${missing[*]}"
"${sudo_cmd[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
