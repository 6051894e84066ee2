#!/usr/bin/env bash
# Sets up gpis-grasp from a fresh checkout: Debian packages, a virtual environment in .venv,
# and `pip install .` of the package with its test extras. Safe to run again.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"

./scripts/install-deps.sh

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q ".[test]"
echo "setup: gpis-grasp installed in $here/.venv"
