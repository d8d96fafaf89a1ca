#!/usr/bin/env bash
# A trained model and two held-out real episodes, for the tests that run the
# engine outside the plies tree (tests/install, tests/ros).
#   eflesh_heldout.sh PLIES DATA_DIR OUT_DIR
# The eFlesh slip recordings (board b0: 15 channels, as a ReSkin reading), all
# but seq_003 (slip) and seq_090 (no slip) -> OUT/knn.plies (knn:k=10, uniform
# weights: the reference work's model family) and OUT/logreg.plies (its
# probabilities differ from reading to reading, so a comparison of them can
# tell one reading from the next: the kNN is certain on these easy episodes);
# the two held out -> OUT/held/*.csv (the raw recordings, all 30 columns) and
# OUT/held.h5, in that order.
set -euo pipefail
PLIES=$1 OUT=$3
SLIP=$(cd "$2/eflesh/slip" && pwd)  # absolute: train/ links to it
HELD="seq_003.csv seq_090.csv"
mkdir -p "$OUT/train" "$OUT/held"
head -n 1 "$SLIP/labels.csv" >"$OUT/train/labels.csv"
head -n 1 "$SLIP/labels.csv" >"$OUT/held/labels.csv"
tail -n +2 "$SLIP/labels.csv" | while IFS=, read -r file label; do
  case " $HELD " in
    *" $file "*) ;;
    *) ln -s "$SLIP/$file" "$OUT/train/$file"; echo "$file,$label" >>"$OUT/train/labels.csv" ;;
  esac
done
for f in $HELD; do
  cp "$SLIP/$f" "$OUT/held/$f"
  grep "^$f," "$SLIP/labels.csv" >>"$OUT/held/labels.csv"
done
"$PLIES" import csv "$OUT/train" --labels "$OUT/train/labels.csv" --label-column slip --channels 'b0_*' -o "$OUT/train.h5" >/dev/null
"$PLIES" import csv "$OUT/held" --labels "$OUT/held/labels.csv" --label-column slip --channels 'b0_*' --classes 0,1 \
  -o "$OUT/held.h5" >/dev/null
for spec in knn:k=10,weights=uniform logreg; do
  "$PLIES" train --model "$spec" "$OUT/train.h5" -o "$OUT/${spec%%:*}.plies" >"$OUT/train.log" \
    || { cat "$OUT/train.log" >&2; exit 1; }
done
