#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build,
# then `plies reproduce --quick` (every table of the reference work on
# simulated data, with a Markdown report), then import and inspect the real
# eFlesh recordings, train a small CNN+LSTM, export it as TorchScript and
# stream it through the real-time engine at 400 Hz.
# Usage: bash scripts/quickstart.sh      (the README's first command)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${PLIES_BUILD_DIR:-build}
# All cores, even where OMP_NUM_THREADS is set (GNU nproc would count that instead).
cores=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --parallel "$cores" --target plies
PLIES="$BUILD/plies"
OUT=out
mkdir -p "$OUT"

echo "== 1. plies reproduce --quick: every table of the reference work, from nothing [SIMULATED]"
"$PLIES" reproduce --quick -o "$OUT/reproduce"

echo "== 2. the real eFlesh slip recordings"
SLIP="$BUILD/data/eflesh/slip"   # data/eflesh.tar.xz, unpacked by cmake
"$PLIES" import csv "$SLIP" --labels "$SLIP/labels.csv" --label-column slip -o "$OUT/slip.h5"
"$PLIES" info "$OUT/slip.h5" | head -14

echo "== 3. a small CNN+LSTM on the simulated training set, exported as TorchScript"
"$PLIES" train --model cnn-lstm:conv=2,hidden=32,rnn=2 "$OUT/reproduce/data/gray_towel.h5" --epochs 4 -o "$OUT/cnn_lstm.plies"
"$PLIES" export "$OUT/cnn_lstm.plies" --format torchscript -o "$OUT/cnn_lstm.pt"

echo "== 4. the engine at 400 Hz: 10 s of replayed readings"
"$PLIES" run --model "$OUT/cnn_lstm.plies" --replay "$OUT/reproduce/data/gray_towel.h5" --duration 10 --episodes-shown 5
echo "done: the report is $OUT/reproduce/report.md; everything else in $OUT/"
