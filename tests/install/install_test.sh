#!/usr/bin/env bash
# The engine installed like a library, tried as a new user would (docs/install.md):
#   1. cmake --install BUILD --prefix TMP (and checks what landed there);
#   2. a separate CMake project (tests/install/consumer) finds it with
#      find_package(plies) and builds infer/examples/controller.c and a C++
#      program over plies::Engine (engine_check.cpp);
#   3. controller.c again, with pkg-config's flags only (plies-infer.pc);
#   4. the installed `plies` (handing off to the installed plies-torch) trains
#      a kNN on real eFlesh recordings, two episodes held out (tests/util/eflesh_heldout.sh);
#   5. both programs run on it and must agree with `plies predict`: per reading
#      (label and probabilities) and per episode (every rule);
#   6. Python's ctypes over the installed libplies_infer_c.so (ffi_check.py)
#      must print what engine_check prints, and the library exports plies_* alone.
# Usage: install_test.sh BUILD_DIR SOURCE_DIR DATA_DIR
set -euo pipefail
BUILD=$1 SRC=$2 DATA=$3
cmake() { "${PLIES_CMAKE:-cmake}" "$@"; }  # the cmake that configured the build (ctest passes it)
T=$(mktemp -d "${TMPDIR:-/tmp}/plies_install_test.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
PREFIX=$T/prefix

echo "== cmake --install $BUILD --prefix $PREFIX"
cmake --install "$BUILD" --prefix "$PREFIX" >"$T/install.log"
for f in bin/plies bin/plies-torch lib/libplies_infer.a lib/libplies_infer_c.so include/plies/infer/plies_infer.h include/plies/infer/engine.hpp \
         include/plies/infer/vote.hpp include/plies/infer/model_file.hpp include/plies/src/error.hpp \
         lib/cmake/plies/pliesConfig.cmake lib/cmake/plies/pliesConfigVersion.cmake lib/cmake/plies/pliesTargets.cmake \
         lib/pkgconfig/plies-infer.pc share/plies/examples/controller.c; do
  [ -e "$PREFIX/$f" ] || fail "cmake --install left out $f"
done
# Every header an installed header includes must be installed too.
for h in "$PREFIX"/include/plies/infer/*; do
  for inc in $(sed -n 's/^#include "\([^"]*\)".*/\1/p' "$h"); do
    [ -e "$PREFIX/include/plies/$inc" ] || fail "$h includes $inc, which is not installed"
  done
done
# The shared C API exports the plies_* functions and nothing of the C++ inside.
exported=$(nm -D --defined-only "$PREFIX/lib/libplies_infer_c.so" | awk '$2 ~ /^[TtWwDdBbRrVv]$/ { print $3 }' | sort)
[ -n "$exported" ] || fail "libplies_infer_c.so exports nothing"
other=$(echo "$exported" | grep -v '^plies_' || true)
[ -z "$other" ] || fail "libplies_infer_c.so exports more than plies_*: $(echo $other | head -c 300)"
for fn in $(sed -n 's/^[a-z_][a-z_ *]*[ *]\(plies_[a-z_]*\)(.*/\1/p' "$SRC/infer/plies_infer.h"); do
  echo "$exported" | grep -qx "$fn" || fail "libplies_infer_c.so does not export $fn (plies_infer.h declares it)"
done
# The installed plies-torch runs from the prefix (its libraries resolve there).
"$PREFIX/bin/plies-torch" --version | grep -q "plies $(sed -n 's/^project(plies VERSION \([0-9.]*\).*/\1/p' "$SRC/CMakeLists.txt")" \
  || fail "installed plies-torch --version"

echo "== consumer project: find_package(plies) against the prefix"
# Only the prefix: CMAKE_FIND_USE_PACKAGE_REGISTRY off, no source tree on any path.
cmake -S "$SRC/tests/install/consumer" -B "$T/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PREFIX" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF -DCMAKE_EXPORT_COMPILE_COMMANDS=ON \
  -DPLIES_CONTROLLER_C="$SRC/infer/examples/controller.c" >"$T/consumer-configure.log" \
  || { cat "$T/consumer-configure.log"; fail "consumer configure"; }
cmake --build "$T/consumer" >"$T/consumer-build.log" 2>&1 || { cat "$T/consumer-build.log"; fail "consumer build"; }
[ -s "$T/consumer/compile_commands.json" ] || fail "consumer: no compile_commands.json"
if grep -Eq -- "(-I|-isystem )$SRC" "$T/consumer/compile_commands.json"; then fail "the consumer build reached into the source tree"; fi
grep -q "plies_DIR:PATH=$PREFIX/lib/cmake/plies" "$T/consumer/CMakeCache.txt" || fail "find_package(plies) did not use $PREFIX"

echo "== a C-only project is told to enable CXX"
mkdir -p "$T/c_only"
printf 'cmake_minimum_required(VERSION 3.16)\nproject(c_only LANGUAGES C)\nfind_package(plies 0.1 REQUIRED)\n' \
  >"$T/c_only/CMakeLists.txt"
if cmake -S "$T/c_only" -B "$T/c_only/build" -DCMAKE_PREFIX_PATH="$PREFIX" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF \
     >"$T/c_only.log" 2>&1; then fail "a C-only project found plies (it cannot link it)"; fi
grep -q "enable CXX in your project" "$T/c_only.log" || { cat "$T/c_only.log"; fail "a C-only project: no clear message"; }

echo "== controller.c with pkg-config flags only"
export PKG_CONFIG_PATH=$PREFIX/lib/pkgconfig
cc -O2 -o "$T/controller_pc" "$SRC/infer/examples/controller.c" $(pkg-config --cflags --libs plies-infer) \
  || fail "cc controller.c \$(pkg-config --cflags --libs plies-infer)"

echo "== installed plies: import and train (a kNN on real eFlesh recordings, two episodes held out)"
PLIES=$PREFIX/bin/plies
cd "$T"
# train is a LibTorch command: plies must hand it to the plies-torch beside it,
# not to the one in the build tree (cli/main.cpp). A wrapper there proves which ran.
mv "$PREFIX/bin/plies-torch" "$PREFIX/bin/plies-torch.real"
printf '#!/bin/sh\ntouch "%s/handed_off"\nexec "%s/bin/plies-torch.real" "$@"\n' "$T" "$PREFIX" >"$PREFIX/bin/plies-torch"
chmod +x "$PREFIX/bin/plies-torch"
bash "$SRC/tests/util/eflesh_heldout.sh" "$PLIES" "$DATA" "$T/m"
[ -e "$T/handed_off" ] || fail "installed plies did not hand 'train' to the installed plies-torch"
mv "$PREFIX/bin/plies-torch.real" "$PREFIX/bin/plies-torch"
echo "== engine_check (C++, plies::Engine) against plies predict on two held-out real episodes"
for model in knn logreg; do
  for rule in mode log-proba mean-proba last; do
    "$PLIES" predict "m/$model.plies" m/held.h5 -o "pred_$rule.csv" --episodes "ep_$rule.csv" --rule "$rule" >/dev/null
  done
  e=0
  for f in seq_003.csv seq_090.csv; do  # held.h5's episodes 0 and 1
    # engine_check picks the model's channels (b0_*) from the raw 30-column recording by name.
    "$T/consumer/engine_check" "m/$model.plies" run "m/held/$f" >"check_$e.txt"
    python3 "$SRC/tests/install/ffi_check.py" "$PREFIX/lib/libplies_infer_c.so" "m/$model.plies" "m/held/$f" \
      >"ffi_$e.txt" || fail "ffi_check.py $model $f"
    cmp -s "check_$e.txt" "ffi_$e.txt" || { diff "check_$e.txt" "ffi_$e.txt" | head -5; fail "$model, $f: ctypes differs from engine_check"; }
    for rule in mode log-proba mean-proba last; do
      want=$(awk -F, -v e=$e 'NR > 1 && $1 == e { print $4 }' "ep_$rule.csv")
      got=$(sed -n "s/^decision $rule //p" "check_$e.txt")
      [ -n "$want" ] && [ "$want" = "$got" ] || fail "$model, $f, rule $rule: plies predict decided '$want', engine_check '$got'"
    done
    # predictions.csv rows are episode,index,predicted,p_0..: this episode's, less the episode column.
    awk -F, -v e=$e 'NR > 1 && $1 == e' pred_mode.csv | cut -d, -f2- >"pred_$e.csv"
    grep -v '^decision' "check_$e.txt" >"readings_$e.csv"
    n=$(wc -l <"pred_$e.csv")
    [ "$n" -eq 300 ] || fail "plies predict wrote $n readings for $f, expected 300"
    cmp -s "pred_$e.csv" "readings_$e.csv" || { diff "pred_$e.csv" "readings_$e.csv" | head -5; fail "$model, $f: per-reading outputs differ"; }
    distinct=$(cut -d, -f3 "readings_$e.csv" | sort -u | wc -l)
    echo "   $model, $f: all four rules decide class $got as plies predict; $n readings identical ($distinct distinct p_0), through ctypes too"
    e=$((e + 1))
  done
  # The two episodes are of different classes: a constant answer cannot pass.
  [ "$(sed -n 's/^decision log-proba //p' check_0.txt)" != "$(sed -n 's/^decision log-proba //p' check_1.txt)" ] \
    || fail "$model: both held-out episodes decided alike"
done
# The logreg's probabilities change from reading to reading, so the rows above
# could tell a skipped or shifted reading (the kNN is certain throughout).
[ "$distinct" -gt 100 ] || fail "logreg: only $distinct distinct probabilities over 300 readings"
MODEL=$T/m/knn.plies

echo "== controller (find_package and pkg-config builds) against plies predict on its own readings"
# 0.4 s at 400 Hz: 160 readings, exactly what its vote window of 160 holds.
"$T/consumer/engine_check" "$MODEL" synth 160 >synth_dir_csv
mkdir synth && mv synth_dir_csv synth/synth.csv
printf 'file,slip\nsynth.csv,0\n' >synth/labels.csv
"$PLIES" import csv synth --labels synth/labels.csv --label-column slip --classes 0,1 -o synth.h5 >/dev/null
for rule in mode log-proba; do
  "$PLIES" predict "$MODEL" synth.h5 -o "spred_$rule.csv" --episodes "sep_$rule.csv" --rule "$rule" >/dev/null
done
want="mode $(tail -n 1 sep_mode.csv | cut -d, -f4), log-proba $(tail -n 1 sep_log-proba.csv | cut -d, -f4)"
# The channel order it prints (plies_channel_name) is the one plies info names.
chans=$("$PLIES" info "$MODEL" | sed -n 's/^  channels   [0-9]*, in the order it reads them: //p')
[ -n "$chans" ] || fail "plies info $MODEL names no channels"
for c in "$T/consumer/controller" "$T/controller_pc"; do
  out=$("$c" "$MODEL" 0.4 2>/dev/null)
  echo "$out" | grep -q "^160 readings" || fail "$c: expected 160 readings: $out"
  echo "$out" | grep -qxF "channels ${chans%%, *} .. ${chans##*, }" \
    || fail "$c: expected 'channels ${chans%%, *} .. ${chans##*, }' (plies info), got: $out"
  got=$(echo "$out" | sed -n 's/.*over the last 160 predictions: //p')
  [ "$got" = "$want" ] || fail "$c decided '$got', plies predict '$want'"
  echo "   $(basename "$c"): $got (plies predict: $want)"
done
echo "PASS"
