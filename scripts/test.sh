#!/usr/bin/env bash
# Builds plies and runs the whole test suite (GoogleTest via CTest).
# Usage: bash scripts/test.sh        (the README's second command; .ci/run calls it)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${PLIES_BUILD_DIR:-build}
# All cores, even where OMP_NUM_THREADS is set (GNU nproc would count that instead).
cores=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPLIES_BUILD_TESTS=ON >/dev/null
cmake --build "$BUILD" --parallel "$cores"
cd "$BUILD"
ctest --output-on-failure --parallel "$cores" --timeout 900
