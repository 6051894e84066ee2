#!/usr/bin/env bash
# Sets up gpis-grasp from a fresh checkout, and brings an existing setup up to date: the Debian
# packages, a virtual environment in .venv, and the package (its C++ extension built here) with
# its test extras installed into it. demo.sh and test.sh run it first.
#
# Safe and quick to run again: when nothing that goes into the package has changed since the last
# install (a stamp of the sources in .venv) and the package imports, it does nothing. Otherwise it
# rebuilds only what changed: the build tools live in .venv and the CMake build directory
# (build/<wheel tag>) persists between runs.
#
# Environment: PYTHON (default python3) makes the virtual environment; GPIS_GRASP_SKIP_SETUP=1
# makes demo.sh and test.sh skip this script altogether.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"

./scripts/install-deps.sh

python=${PYTHON:-python3}
# A half-made environment (an interrupted run) is made again.
if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
  rm -rf .venv
  echo "setup: creating the virtual environment .venv"
  "$python" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
py=.venv/bin/python

# Everything the installed package is made of. The extension copied into python/gpis_grasp for
# source-tree runs is an output, not an input.
stamp_file=.venv/gpis-grasp-setup.stamp
stamp=$(
  {
    "$py" --version
    find CMakeLists.txt pyproject.toml README.md cpp python/gpis_grasp urdf -type f \
      ! -name '*.so' ! -path '*/__pycache__/*' -print0 | LC_ALL=C sort -z | xargs -0 sha256sum
  } | sha256sum | cut -d' ' -f1
)
if [ -f "$stamp_file" ] && [ "$(cat "$stamp_file")" = "$stamp" ] &&
  (cd / && "$here/$py" -c "import gpis_grasp._core") >/dev/null 2>&1; then
  echo "setup: gpis-grasp in $here/.venv is up to date"
  exit 0
fi
rm -f "$stamp_file"

# The build requirements of pyproject.toml, installed into .venv: the build then runs in .venv
# itself (no isolated environment whose paths change every time and invalidate CMake's cache).
mapfile -t build_requires < <("$py" - <<'EOF'
import re
try:
    import tomllib
    with open("pyproject.toml", "rb") as f:
        print("\n".join(tomllib.load(f)["build-system"]["requires"]))
except ImportError:  # Python < 3.11: the one list is simple enough to read directly
    text = open("pyproject.toml").read()
    block = re.search(r"\[build-system\].*?requires\s*=\s*\[(.*?)\]", text, re.S).group(1)
    print("\n".join(re.findall(r'"([^"]+)"', block)))
EOF
)
"$py" -m pip install -q "${build_requires[@]}"

# The build's whole output goes to a log; its progress (the packages collected, the compiler's
# [n/N] lines) is shown as it comes.
mkdir -p build
log=build/setup-pip.log
echo "setup: building the C++ extension gpis_grasp._core (a first build takes a few minutes, later" \
  "ones only recompile what changed) and installing gpis-grasp[test] into .venv; log: $log"
status=0
"$py" -m pip install -v --no-build-isolation ".[test]" </dev/null 2>&1 | tee "$log" |
  { grep --line-buffered -E '^ *\[[0-9]+/[0-9]+\] |^(Collecting|Successfully installed) ' |
    sed -u 's/^ */  /' || true; } || status=$?
if [ "$status" -ne 0 ]; then
  tail -n 60 "$log"
  echo "setup: FAILED (pip exit $status); the whole log is $here/$log"
  exit 1
fi
echo "$stamp" >"$stamp_file"
echo "setup: gpis-grasp installed in $here/.venv"
