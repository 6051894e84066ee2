#!/usr/bin/env bash
# Sets up (scripts/setup.sh: quick when nothing changed), then runs the C++ tests (ctest, on a
# plain CMake build of the gtest binaries in build/cpp-tests) and the Python tests (pytest, on the
# package installed in .venv).
#
# Usage: scripts/test.sh [PYTEST ARGS...]   e.g. scripts/test.sh -k gpis -x
# Environment: GPIS_GRASP_SKIP_SETUP=1 skips the setup step (the tests then run against whatever
# .venv holds).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"

[ "${GPIS_GRASP_SKIP_SETUP:-0}" = 1 ] || ./scripts/setup.sh
py=.venv/bin/python
jobs=$(nproc 2>/dev/null || echo 2)

# C++: a plain CMake build of the gtest binaries from the same CMakeLists.txt.
cmake -S . -B build/cpp-tests -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DGPIS_GRASP_BUILD_TESTS=ON -DGPIS_GRASP_BUILD_PYTHON=OFF >/dev/null
cmake --build build/cpp-tests -j "$jobs"
cpp_status=0
ctest --test-dir build/cpp-tests --output-on-failure -j "$jobs" || cpp_status=$?

# Python: against the installed package, from outside the source tree's python/ folder.
py_status=0
$py -m pytest tests/python "$@" || py_status=$?

if [ $cpp_status -ne 0 ] || [ $py_status -ne 0 ]; then
  echo "test: FAILED (ctest exit $cpp_status, pytest exit $py_status)"
  exit 1
fi
echo "test: all C++ and Python tests passed"
