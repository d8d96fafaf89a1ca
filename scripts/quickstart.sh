#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build,
# then run the most complete pipeline plies has.
# Usage: bash scripts/quickstart.sh      (the README's first command)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${PLIES_BUILD_DIR:-build}
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --parallel "$(nproc)" --target plies
mkdir -p out
SHARED=../shared/data/eflesh/slip
echo "== import the real eFlesh slip recordings"
"$BUILD/plies" import csv "$SHARED" --labels "$SHARED/labels.csv" --label-column slip -o out/slip.h5
"$BUILD/plies" info out/slip.h5
