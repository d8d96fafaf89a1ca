#!/usr/bin/env bash
# The sanitizer jobs of CI (issue 20; docs/robustness.md says what each covers).
# Usage: bash scripts/sanitize.sh [address|thread|realtime|all]   (default: all)
#   address   ASan + UBSan (gcc): every test but the install test and the
#             allocation-counting one (it replaces malloc itself)
#   thread    TSan (gcc): the threaded parts: the simulator's threads, parallel
#             forest/SVM/kNN/CV fits, shared engine weights, the serial reader,
#             emulator and recorder threads, the policy experiments (tactile and image), sweep workers
#   realtime  RTSan (Debian's clang-22): the engine tests for every model kind,
#             with push, reset and the vote helper marked [[clang::nonblocking]]
# Each job has its own build folder (build-asan, build-tsan, build-rtsan) and
# stops at the first report: a sanitizer finding fails CI.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${1:-all}
[ "$jobs" = all ] && jobs="realtime thread address"
for j in $jobs; do
  case $j in address|thread|realtime) ;;
    *) echo "sanitize.sh: unknown job '$j' (expected address, thread, realtime or all)" >&2; exit 2 ;; esac
done
bash scripts/setup.sh

# -O1: a sanitizer build's tests run about as fast as at -O2 and it compiles
# in less time; -g1 gives file:line in every report.
common=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
        -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1"
        -DPLIES_NATIVE=OFF -DPLIES_BUILD_TESTS=ON -DPLIES_BUILD_BENCH=OFF
        -DPLIES_BUILD_PYTHON=OFF -DPLIES_BUILD_ROS=OFF)
# Tests that run the plies binary, which the thread and realtime builds do not build.
cli_cases='SimCli\.|PliesReproduce\.|TrialCells\.PliesTrials|PliesRun\.'
# addr2line symbolizes when llvm-symbolizer is absent (Debian's clang-22 has none).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:halt_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp:print_suppressions=0"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/scripts/tsan.supp"
export RTSAN_OPTIONS="halt_on_error=1:external_symbolizer_path=/usr/bin/addr2line"
# Cores for the builds and ctest, counted before the export below: GNU nproc
# honours OMP_NUM_THREADS, so "$(nproc)" after it said 1 and every job built
# and tested on one core.
cores=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)
# LibTorch's OpenMP pool is not instrumented: TSan would report its hand-offs.
# One intra-op thread keeps TSan on plies' own threads (workers, fits, readers).
export OMP_NUM_THREADS=1

run_job() {
  local job=$1 dir t0
  t0=$(date +%s)
  echo "sanitize.sh: $job on $cores cores"
  case $job in
    address)
      dir=build-asan
      cmake -S . -B $dir "${common[@]}" -DPLIES_SANITIZE=address >/dev/null
      cmake --build $dir --parallel "$cores"
      # The kill -9 cases check files after SIGKILL, not memory (the main build
      # runs them; the writers they kill are run whole by the other CLI cases).
      # OpenMPI keeps its launcher's and components' allocations to exit in
      # components it dlclose()s, which no suppression can name: the MPI case
      # runs with ASan and UBSan but without the leak check.
      (cd $dir && ctest --output-on-failure --parallel "$cores" --timeout 1800 -E 'CliKill\.|CliSweep\.Mpi' &&
                  ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" ctest --output-on-failure --timeout 1800 -R 'CliSweep\.Mpi')
      ;;
    thread)
      dir=build-tsan
      cmake -S . -B $dir "${common[@]}" -DPLIES_SANITIZE=thread >/dev/null
      cmake --build $dir --parallel "$cores" --target \
        test_simulator test_forest test_svm test_knn test_cv test_engine test_sensor test_policy test_image_policy test_sweep
      # The scikit-learn parity cases check numbers and take 25 min under TSan
      # (the main build and the ASan job run them); the threaded paths they take
      # are run by Knn.BatchEqualsSingle, ForestFit.SameForestForAnyThreadCount
      # and SvmFit.PairParallelFitIsSvmTrain.
      (cd $dir && ctest --output-on-failure --parallel "$cores" --timeout 1800 \
                   -E "_NOT_BUILT|$cli_cases|KnnSklearnParity\.|ForestParity\.|SvmParity\.")
      ;;
    realtime)
      dir=build-rtsan
      CC=clang-22 CXX=clang++-22 cmake -S . -B $dir "${common[@]}" -DPLIES_SANITIZE=realtime >/dev/null
      cmake --build $dir --parallel "$cores" --target test_engine
      (cd $dir && ctest --output-on-failure --parallel "$cores" --timeout 600 -E "_NOT_BUILT|$cli_cases")
      ;;
  esac
  echo "sanitize.sh: $job passed in $(( $(date +%s) - t0 )) s"
}

for j in $jobs; do run_job "$j"; done
