#!/usr/bin/env bash
# README command (a): install dependencies, build build/trackbound, run the main job on the
# built-in default (both paper examples) and draw their figures.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build
./build/trackbound simulate --example 1
./build/trackbound simulate --example 2
./build/trackbound hysteresis
for f in results/example1.h5 results/example2.h5 results/hysteresis.h5; do
  ./build/trackbound plot "$f"
done
