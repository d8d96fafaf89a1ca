#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build,
# then run the most complete pipeline plies has (until `plies reproduce`
# exists): simulate the reference work's data set, cross-validate its kNN as
# the reference work did (Table 3.1), import and inspect the real eFlesh
# recordings, train a small CNN+LSTM, export it as TorchScript and stream it
# through the real-time engine at 400 Hz.
# Usage: bash scripts/quickstart.sh      (the README's first command)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${PLIES_BUILD_DIR:-build}
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --parallel "$(nproc)" --target plies
PLIES="$BUILD/plies"
OUT=out
mkdir -p "$OUT"

echo "== 1. simulate the gray-towel training set at the reference work's scale [SIMULATED]"
"$PLIES" simulate --cloth gray_towel --seed 1 -o "$OUT/gray.h5"
"$PLIES" info "$OUT/gray.h5" | head -14

echo "== 2. Table 3.1: kNN (k=10, distance), 100 random episode splits, 80% of each class to train"
"$PLIES" cv --model knn:k=10,weights=distance "$OUT/gray.h5" --folds 100 --scheme paper --report "$OUT/table3.1"

echo "== 3. the real eFlesh slip recordings"
SLIP=../shared/data/eflesh/slip
"$PLIES" import csv "$SLIP" --labels "$SLIP/labels.csv" --label-column slip -o "$OUT/slip.h5"
"$PLIES" info "$OUT/slip.h5" | head -14

echo "== 4. a small CNN+LSTM on the simulated set, exported as TorchScript"
"$PLIES" train --model cnn-lstm:conv=2,hidden=32,rnn=2 "$OUT/gray.h5" --epochs 4 -o "$OUT/cnn_lstm.plies"
"$PLIES" export "$OUT/cnn_lstm.plies" --format torchscript -o "$OUT/cnn_lstm.pt"

echo "== 5. the engine at 400 Hz: 10 s of replayed readings"
"$PLIES" run --model "$OUT/cnn_lstm.plies" --replay "$OUT/gray.h5" --duration 10 --episodes-shown 5
echo "done: outputs in $OUT/"
