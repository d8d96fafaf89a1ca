#!/usr/bin/env bash
# Builds plies and runs the whole test suite (GoogleTest via CTest).
# Usage: bash scripts/test.sh        (the README's second command; .ci/run calls it)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${PLIES_BUILD_DIR:-build}
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPLIES_BUILD_TESTS=ON >/dev/null
cmake --build "$BUILD" --parallel "$(nproc)"
cd "$BUILD"
ctest --output-on-failure --parallel "$(nproc)" --timeout 900
