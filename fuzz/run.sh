#!/usr/bin/env bash
# Builds and runs a libFuzzer target (fuzz/README in docs/robustness.md).
#   fuzz/run.sh TARGET SECONDS [RUNS]     TARGET: model_file hdf5 csv spec sweep packet torch_weights
#   fuzz/run.sh all SECONDS [RUNS]        each in turn
# Stops after SECONDS or RUNS executions, whichever comes first. The seed
# corpus (fuzz/corpus/TARGET) is read, never written: new inputs go to
# $BUILD/fuzz/corpus/TARGET, crashes to $BUILD/fuzz/crashes/TARGET/. Exit 1 on a crash.
# Needs clang and libFuzzer: apt-get install clang libclang-rt-dev (Debian 12's clang 14).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=${PLIES_FUZZ_BUILD:-$ROOT/build-fuzz}
TARGETS=(model_file hdf5 csv spec sweep packet torch_weights)
[ $# -ge 2 ] || { echo "usage: fuzz/run.sh TARGET|all SECONDS [RUNS]  (targets: ${TARGETS[*]})" >&2; exit 2; }
what=$1 secs=$2 runs=${3:--1}
if [ "$what" = all ]; then list=("${TARGETS[@]}"); else list=("$what"); fi
for t in "${list[@]}"; do
  [[ " ${TARGETS[*]} " == *" $t "* ]] || { echo "fuzz/run.sh: unknown target '$t' (known: ${TARGETS[*]})" >&2; exit 2; }
done
if [ ! -f "$BUILD/build.ninja" ]; then
  CC=clang CXX=clang++ cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPLIES_BUILD_FUZZ=ON \
    -DPLIES_BUILD_TESTS=OFF -DPLIES_BUILD_BENCH=OFF -DPLIES_BUILD_PYTHON=OFF -DPLIES_BUILD_ROS=OFF >/dev/null
fi
# PLIES_FUZZ_NO_BUILD=1: run what is built (two runs at once must not both run ninja in one folder).
[ "${PLIES_FUZZ_NO_BUILD:-0}" = 1 ] || ninja -C "$BUILD" "${list[@]/#/fuzz_}" >/dev/null
# Temporary files of the harnesses in memory where there is /dev/shm.
[ -d /dev/shm ] && [ -w /dev/shm ] && export TMPDIR=${TMPDIR:-/dev/shm}
status=0
for t in "${list[@]}"; do
  work="$BUILD/fuzz/corpus/$t" crashes="$BUILD/fuzz/crashes/$t/"
  mkdir -p "$work" "$crashes"
  echo "== fuzz_$t: ${secs}s, runs ${runs}"
  # libhdf5 1.10.8 (Debian's) has decoding bugs of its own (docs/robustness.md):
  # fork mode keeps fuzzing past them, each one saved as a crash file; its
  # free lists are not freed on error paths (not leaks of plies); and a
  # malloc of 2^54 bytes returns NULL there as it does outside ASan.
  extra=()
  [ "$t" = hdf5 ] && extra=(-fork=1 -ignore_crashes=1 -detect_leaks=0)
  [ "$t" = hdf5 ] && export ASAN_OPTIONS=${ASAN_OPTIONS:-allocator_may_return_null=1}
  # LibTorch's zip reader leaks on its own error path (fuzz/lsan_libtorch.supp),
  # and a damaged TorchScript file can make LibTorch's own unpickler ask for
  # 4 GB (docs/robustness.md): fork mode keeps fuzzing past those, each saved.
  [ "$t" = torch_weights ] && export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$ROOT/fuzz/lsan_libtorch.supp}
  [ "$t" = torch_weights ] && extra=(-fork=1 -ignore_ooms=1)
  # -timeout: an input that takes 10 s is a hang; -rss_limit_mb: 2 GB is a leak or a blow-up.
  "$BUILD/fuzz/fuzz_$t" -max_total_time="$secs" -runs="$runs" -timeout=10 -rss_limit_mb=2048 "${extra[@]}" \
    -print_final_stats=1 -artifact_prefix="$crashes" "$work" "$ROOT/fuzz/corpus/$t" 2>"$BUILD/fuzz/$t.log" || status=1
  grep -E "^stat::number_of_executed_units|^stat::new_units_added|^stat::peak_rss_mb" "$BUILD/fuzz/$t.log" || true
  echo "corpus: $(ls "$work" | wc -l) files; crashes: $(ls "$crashes" | wc -l) (log: $BUILD/fuzz/$t.log)"
done
exit $status
