#!/usr/bin/env bash
# Strong scaling of `trackbound run` on one study: 1 rank x 1 thread, 1 rank x 2 threads and
# 2 ranks x 1 thread (MPI on localhost). Prints the wall time of each (median of REPEAT runs),
# the speed-up against 1 x 1, and checks that the per-sample datasets are identical.
#   bench/mpi_scaling.sh [STUDY.toml] [REPEAT]     (default studies/example2_uncertain.toml, 3)
set -euo pipefail
cd "$(dirname "$0")/.."
study=${1:-studies/example2_uncertain.toml}
repeat=${2:-3}
exe=build/trackbound
mpirun=$(command -v mpirun || true)
[ -x "$exe" ] || { echo "build/trackbound not built" >&2; exit 2; }
[ -n "$mpirun" ] || { echo "mpirun not found (openmpi-bin)" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

measure() {  # name, then the command; prints the median wall time in seconds
  local name=$1; shift
  local times=()
  for _ in $(seq "$repeat"); do
    local t0 t1
    t0=$(date +%s.%N)
    "$@" > /dev/null 2>&1
    t1=$(date +%s.%N)
    times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')")
  done
  printf '%s\n' "${times[@]}" | sort -n | awk -v n="$repeat" '{a[NR]=$1} END {print a[int((n+1)/2)]}'
}

echo "study $study, median of $repeat runs, $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p'))"
t11=$(measure 1x1 "$exe" run "$study" -o "$work/a.h5" --force -q --threads 1)
t12=$(measure 1x2 "$exe" run "$study" -o "$work/b.h5" --force -q --threads 2)
t21=$(measure 2x1 "$mpirun" --allow-run-as-root --oversubscribe -np 2 "$exe" run "$study" -o "$work/c.h5" --force -q --threads 1)
printf '%-22s %10s %10s\n' configuration "wall (s)" speed-up
printf '%-22s %10.2f %10.2f\n' "1 rank x 1 thread" "$t11" 1
printf '%-22s %10.2f %10.2f\n' "1 rank x 2 threads" "$t12" "$(awk -v a="$t11" -v b="$t12" 'BEGIN { print a / b }')"
printf '%-22s %10.2f %10.2f\n' "2 ranks x 1 thread" "$t21" "$(awk -v a="$t11" -v b="$t21" 'BEGIN { print a / b }')"
/usr/bin/python3 - "$work" <<'PY'
import sys, h5py, numpy as np
w = sys.argv[1]
with h5py.File(f"{w}/a.h5") as a, h5py.File(f"{w}/b.h5") as b, h5py.File(f"{w}/c.h5") as c:
    same = all(np.array_equal(a["samples"][k][:], x["samples"][k][:], equal_nan=True)
               for k in a["samples"] for x in (b, c))
print("per-sample datasets identical:", same)
PY
