#!/usr/bin/env bash
# How much of a 2-way speed-up this machine allows (docs/distributed.md,
# "Why 2 slab ranks stay below 1.7x here"): each round runs the slab bench
# (benches/slab_scaling.rs, the flow alone, one thread per process) three ways:
# one process alone; two at once, one pinned to each core; and 2 MPI ranks.
#   cargo bench --features mpi --bench slab_scaling --no-run
#   bash validation/core-ceiling.sh [ROUNDS]     (default 8)
# LES_BENCH_GRID and LES_BENCH_STEPS pass to the bench (default 64x64x128, 30).
# Pause anything else that runs (kill -STOP) for the measurement.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-8}
export RAYON_NUM_THREADS=1
source validation/slab-bench-setup.sh
echo "round,alone_ms,two_at_once_core0_ms,two_at_once_core1_ms,two_ranks_ms"
for round in $(seq 1 "$rounds"); do
  mpirun -np 1 "$bench" --bench > "$tmp/alone" 2>&1
  taskset -c 0 mpirun -np 1 --bind-to none "$bench" --bench > "$tmp/a" 2>&1 &
  taskset -c 1 mpirun -np 1 --bind-to none "$bench" --bench > "$tmp/b" 2>&1 &
  wait
  mpirun -np 2 "$bench" --bench > "$tmp/ranks" 2>&1
  echo "$round,$(ms "$tmp/alone"),$(ms "$tmp/a"),$(ms "$tmp/b"),$(ms "$tmp/ranks")"
done
