#!/usr/bin/env bash
# Regenerates python/gpis_grasp/_core.pyi from the installed extension (pybind11-stubgen).
# Usage: scripts/stubs.sh [PYTHON]   (default: .venv/bin/python)
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
py=${1:-$here/.venv/bin/python}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$py" -m pybind11_stubgen gpis_grasp._core --numpy-array-use-type-var -o "$tmp" >/dev/null
cp "$tmp/gpis_grasp/_core.pyi" "$here/python/gpis_grasp/_core.pyi"
echo "stubs: wrote python/gpis_grasp/_core.pyi"
