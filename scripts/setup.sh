#!/usr/bin/env bash
# README command (a): install dependencies, build build/trackbound, run the main job on the
# default study (Example 2 with every unknown +-50%, 10 000 samples, about 15 s on 2 cores),
# simulate both paper examples, draw the figures and write the study's HTML report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
# The same configuration as the test command's Release build (-Werror included), so that
# command rebuilds nothing after this one.
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTRACKBOUND_WERROR=ON
cmake --build build
./build/trackbound run studies/example2_uncertain.toml --force
./build/trackbound simulate --example 1 --force
./build/trackbound simulate --example 2 --force
./build/trackbound hysteresis --force
for f in results/example2_uncertain.h5 results/example1.h5 results/example2.h5 results/hysteresis.h5; do
  ./build/trackbound plot "$f" --force
done
./build/trackbound report results/example2_uncertain.h5 --force
