#!/usr/bin/env bash
# README command (b): build and run the whole test suite with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTRACKBOUND_WERROR=ON
cmake --build build
ctest --test-dir build --output-on-failure -j "$(nproc)"
