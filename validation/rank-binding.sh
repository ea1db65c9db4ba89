#!/usr/bin/env bash
# Whether letting 2 slab ranks move between the cores, or giving each a
# second thread, evens out unequal cores (docs/distributed.md, "2 slab ranks
# against the 1.7x target"): each round runs the slab bench (the flow alone,
# 64x64x128) as one process, as 2 ranks bound to their cores (mpirun's
# default), 2 ranks x 2 threads unbound with and without Open MPI yielding
# when idle, and 2 ranks unbound; ms per step.
#   cargo bench --features mpi --bench slab_scaling --no-run
#   bash validation/rank-binding.sh [ROUNDS]     (default 3)
# Pause anything else that runs (kill -STOP) for the measurement.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
source validation/slab-bench-setup.sh
echo "round,one_process,two_ranks_bound,two_ranks_x2_unbound_yield,two_ranks_x2_unbound,two_ranks_unbound"
for r in $(seq 1 "$rounds"); do
  RAYON_NUM_THREADS=1 mpirun -np 1 "$bench" --bench > "$tmp/1" 2>&1
  RAYON_NUM_THREADS=1 mpirun -np 2 "$bench" --bench > "$tmp/2" 2>&1
  RAYON_NUM_THREADS=2 mpirun -np 2 --bind-to none --mca mpi_yield_when_idle 1 "$bench" --bench > "$tmp/3" 2>&1
  RAYON_NUM_THREADS=2 mpirun -np 2 --bind-to none "$bench" --bench > "$tmp/4" 2>&1
  RAYON_NUM_THREADS=1 mpirun -np 2 --bind-to none "$bench" --bench > "$tmp/5" 2>&1
  echo "$r,$(ms "$tmp/1"),$(ms "$tmp/2"),$(ms "$tmp/3"),$(ms "$tmp/4"),$(ms "$tmp/5")"
done
