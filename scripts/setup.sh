#!/usr/bin/env bash
# Sets up gpis-grasp from a fresh checkout: Debian packages, a virtual environment in .venv,
# and `pip install .` of the package with its test extras. Safe to run again.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"

./scripts/install-deps.sh

python=${PYTHON:-python3}
# A half-made environment (an interrupted run) is made again.
if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
  rm -rf .venv
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q ".[test]"
echo "setup: gpis-grasp installed in $here/.venv"
