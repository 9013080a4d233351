#!/usr/bin/env bash
# README command (b): build and run the whole test suite with ctest: first under the sanitizers
# and the fuzzer (scripts/sanitize.sh), then the Release build, whose ctest summary ends the log.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/sanitize.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTRACKBOUND_WERROR=ON
cmake --build build
ctest --test-dir build --output-on-failure -j "$(nproc)"
