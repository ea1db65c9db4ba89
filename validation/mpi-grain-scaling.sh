#!/usr/bin/env bash
# The laptop LES with grains on 1 process x 1 thread, on 2 MPI ranks with
# the bed rank's grain work shared (les.share_grain_work) and not, and on
# 1 process x 2 threads: 3 s of saltation from the column-primed start,
# keyed draws (docs/distributed.md, "Sharing the grains' work"). Prints each
# run's wall time, steps, Q and u*,eq (the same bits in every configuration).
# Needs the binary built with the mpi feature and Open MPI's mpirun; pause
# anything else running on the cores first (a background sweep: kill -STOP).
#   cargo build --release --features mpi
#   bash validation/mpi-grain-scaling.sh [EXTRA --set ARGS ...]
# EXTRA, e.g. "--set numerics.parcels_per_column=30", goes to every run.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BIN:-target/release/saltation}
out=${OUT:-out/mpi-grain-scaling}
mkdir -p "$out"
scene=(validation/scenes/les_laptop.toml --set numerics.random=keyed
  --set run.stop_when_steady=false --set run.checkpoint_interval=0
  --set run.duration=3 --set run.window=1 --quiet "$@")
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 CI=1
report() {
  python3 -c "import json,sys; s=json.load(open(sys.argv[1]+'/summary.json')); print(f\"{sys.argv[2]:28s} wall {s['wall_time_s']:7.2f} s  steps {s['steps']}  parcels {s['parcels']:.0f}  Q {s['Q']!r}  u*,eq {s['u_star_eq']!r}\")" "$1" "$2"
}
RAYON_NUM_THREADS=1 "$bin" run "${scene[@]}" --out "$out/1x1" >/dev/null
report "$out/1x1" "1 process x 1 thread"
RAYON_NUM_THREADS=1 mpirun -np 2 "$bin" run "${scene[@]}" --mpi --out "$out/2x1-shared" >/dev/null
report "$out/2x1-shared" "2 MPI ranks, shared"
RAYON_NUM_THREADS=1 mpirun -np 2 "$bin" run "${scene[@]}" --mpi --set les.share_grain_work=false --out "$out/2x1-alone" >/dev/null
report "$out/2x1-alone" "2 MPI ranks, not shared"
RAYON_NUM_THREADS=2 "$bin" run "${scene[@]}" --out "$out/1x2" >/dev/null
report "$out/1x2" "1 process x 2 threads"
