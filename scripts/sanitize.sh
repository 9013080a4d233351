#!/usr/bin/env bash
# Sanitizer and fuzzing runs (part of the test command, scripts/test.sh):
#   1. the whole test suite built with AddressSanitizer + UndefinedBehaviorSanitizer (GCC);
#   2. the parallel runner's tests and the bootstrap's thread-count test ([threads]) built with
#      ThreadSanitizer (the other sensitivity tests are serial, and slow under TSan);
#   3. the study-file parser under libFuzzer (clang) for FUZZ_SECONDS (default 40) from a seed corpus,
#      then the expression parser and its evaluators for half that.
# These builds leave MPI out (-DTRACKBOUND_MPI=OFF, which also checks that the build without it
# works): OpenMPI's own allocations would drown LeakSanitizer. The MPI test runs in the Release
# build of scripts/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
fuzz_seconds=${FUZZ_SECONDS:-40}

echo "== AddressSanitizer + UndefinedBehaviorSanitizer: whole test suite"
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE=-O1 \
  -DTRACKBOUND_SANITIZE=address,undefined -DTRACKBOUND_BUILD_BENCH=OFF -DTRACKBOUND_MPI=OFF > /dev/null
cmake --build build-asan
# The fault-injection suite runs here on every 60th point (the Release run takes every 4th): the
# error paths of a killed, full or damaged run are exactly where memory errors hide.
# TRACKBOUND_SANITIZED=1: the report test runs its 10 000-sample study with 1 000 samples here.
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  LSAN_OPTIONS="suppressions=$PWD/tests/lsan.supp" TRACKBOUND_FAULT_STRIDE=60 TRACKBOUND_SANITIZED=1 \
  ctest --test-dir build-asan --output-on-failure -j "$jobs"

echo "== ThreadSanitizer: the parallel runner"
cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE=-O1 \
  -DTRACKBOUND_SANITIZE=thread -DTRACKBOUND_BUILD_BENCH=OFF -DTRACKBOUND_MPI=OFF > /dev/null
cmake --build build-tsan --target test_study
TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/tsan.supp" \
  build-tsan/tests/test_study "[runner],[threads]"

echo "== libFuzzer: study-file parser for ${fuzz_seconds} s"
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE=-O1 \
  -DTRACKBOUND_FUZZ=ON -DTRACKBOUND_BUILD_TESTS=OFF -DTRACKBOUND_BUILD_BENCH=OFF -DTRACKBOUND_MPI=OFF > /dev/null
cmake --build build-fuzz --target fuzz_study_file fuzz_expression
mkdir -p build-fuzz/corpus build-fuzz/expressions
ASAN_OPTIONS=detect_leaks=1 build-fuzz/fuzz_study_file -max_total_time="$fuzz_seconds" \
  -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 build-fuzz/corpus tests/fuzz/corpus
echo "== libFuzzer: expression parser and evaluators for $((fuzz_seconds / 2)) s"
ASAN_OPTIONS=detect_leaks=1 build-fuzz/fuzz_expression -max_total_time="$((fuzz_seconds / 2))" \
  -timeout=10 -rss_limit_mb=2048 -max_len=512 -print_final_stats=1 build-fuzz/expressions tests/fuzz/expressions
echo "sanitizers and fuzzing: clean"
