#!/usr/bin/env bash
# The C++ cores under AddressSanitizer and UndefinedBehaviorSanitizer: a separate build in build/asan,
# its GoogleTest tests, then the Python tests that drive the cores, with the sanitized modules loaded in
# place of the normal ones. For hunting memory errors that only sometimes crash a component.
#
#   scripts/sanitizers.sh                  # the default selection of tests (a few minutes)
#   scripts/sanitizers.sh tests/test_x.py  # other pytest arguments
#
# Needs the set-up of `make test` (scripts/setup.sh --test). Leak reports are off: the Python
# interpreter itself does not free everything at exit.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
build=build/asan
flags="-fsanitize=address,undefined -fno-omit-frame-pointer"
pybind11_dir=$(.venv/bin/python -c "import pybind11; print(pybind11.get_cmake_dir())")
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPython_EXECUTABLE="$root/.venv/bin/python" \
  -Dpybind11_DIR="$pybind11_dir" -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_SHARED_LINKER_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="$flags" > "$build.cmake.log" 2>&1 || { cat "$build.cmake.log"; exit 1; }
ninja -C "$build" -j2

export ASAN_OPTIONS=detect_leaks=0:halt_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
ctest --test-dir "$build" --output-on-failure --no-tests=error

# The sanitized extension modules replace the installed ones when the packages import them.
mkdir -p "$build/site"
cat > "$build/site/sitecustomize.py" <<EOF
import glob, importlib.util, sys
for name, pattern in (("components.vision._vision", "$root/$build/components/vision/_vision*.so"),
                      ("components.lidar_legs_cpp._lidar_legs",
                       "$root/$build/components/lidar_legs_cpp/_lidar_legs*.so")):
    spec = importlib.util.spec_from_file_location(name, glob.glob(pattern)[0])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[name] = module
EOF
if [[ $# -eq 0 ]]; then
  set -- tests/test_vision_pipeline.py tests/test_vision_prior.py tests/test_vision_realdata.py \
    tests/test_vision_faces.py tests/test_lidar_segmentation_module.py tests/test_lidar_worker.py \
    tests/test_lidar_detect_bag.py tests/test_lidar_sim.py
fi
LD_PRELOAD="$(gcc -print-file-name=libasan.so):$(gcc -print-file-name=libubsan.so)" \
  PYTHONPATH="$root/$build/site" .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
