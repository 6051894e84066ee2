#!/usr/bin/env bash
# Runs the C++ tests and a fast part of the Python tests under AddressSanitizer and
# UndefinedBehaviorSanitizer: every target built with -fsanitize=address,undefined in
# build/sanitize, any finding aborts its process and fails the run. Python itself is not
# instrumented: the sanitizer runtime is preloaded and leak detection is off for it (the
# interpreter's own allocations at exit are not the extension's leaks).
#
# Usage: scripts/test-sanitizers.sh   (after scripts/setup.sh: it uses .venv's Python, pybind11
# and pytest). Environment: PYTHON overrides that interpreter.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"

py=${PYTHON:-.venv/bin/python}
jobs=$(nproc 2>/dev/null || echo 2)
build=build/sanitize
start=$(date +%s)

# -O1 -g1: what the sanitizers recommend, and quick to compile; assertions (Eigen's among them) on.
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Sanitize -DCMAKE_CXX_FLAGS_SANITIZE="-O1 -g1" \
  -DGPIS_GRASP_SANITIZE=address,undefined -DGPIS_GRASP_BUILD_TESTS=ON \
  -DGPIS_GRASP_BUILD_PYTHON=ON -DPython_EXECUTABLE="$(command -v "$py")" \
  -Dpybind11_DIR="$("$py" -m pybind11 --cmakedir)" >/dev/null
# The test binaries and the extension (not the benchmarks); compiler warnings are the normal
# build's business.
build_status=0
cmake --build "$build" -j "$jobs" --target test_robot test_gpis test_sparse_gpis test_controller test_sim _core 2>&1 |
  { grep -E '^\[[0-9]+/[0-9]+\]|error|FAILED' || true; } || build_status=$?
[ $build_status -eq 0 ] || { echo "test-sanitizers: the build failed"; exit 1; }

export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export ASAN_OPTIONS=abort_on_error=0:detect_stack_use_after_return=1:strict_init_order=1
cpp_status=0
ctest --test-dir "$build" --output-on-failure -j "$jobs" || cpp_status=$?

# The Python sources with the sanitized extension beside them (and the robot description, found
# as an installed package finds it), so nothing else on the path provides gpis_grasp._core.
pkg=$build/python/gpis_grasp
rm -rf "$build/python"
mkdir -p "$pkg"
(cd python/gpis_grasp && find . -name '*.py' -o -name '*.pyi' -o -name py.typed) |
  while read -r f; do mkdir -p "$pkg/$(dirname "$f")" && cp "python/gpis_grasp/$f" "$pkg/$f"; done
cp "$build"/gpis_grasp_core/_core*.so "$pkg/"
ln -s "$here/urdf" "$pkg/urdf"

# The ASan runtime first, and libstdc++ loaded with it: Python does not link libstdc++, and ASan
# must find the real __cxa_throw when it starts, or the extension's first exception aborts.
preload="$(${CXX:-c++} -print-file-name=libasan.so) $(${CXX:-c++} -print-file-name=libstdc++.so)"
py_status=0
(
  cd "$here"
  # The extension under test is the sanitized one, not an installed copy.
  LD_PRELOAD="$preload" ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" PYTHONPATH="$here/$build/python" \
    "$py" -c "import gpis_grasp._core as c, sys; sys.exit('$build/python' not in c.__file__)"
  # Python is not instrumented: its allocations at exit are not the extension's leaks.
  LD_PRELOAD="$preload" ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" \
    PYTHONPATH="$here/$build/python" \
    "$py" -m pytest -q -p no:cacheprovider \
    tests/python/test_gpis.py tests/python/test_controller.py tests/python/test_sim.py
) || py_status=$?

echo "test-sanitizers: $(($(date +%s) - start)) s"
if [ $cpp_status -ne 0 ] || [ $py_status -ne 0 ]; then
  echo "test-sanitizers: FAILED (ctest exit $cpp_status, pytest exit $py_status)"
  exit 1
fi
echo "test-sanitizers: no findings in the C++ tests and the Python subset"
