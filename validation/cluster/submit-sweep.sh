#!/usr/bin/env bash
# Submit a sweep as a Slurm array of SHARDS tasks and its merge, which waits
# for the whole array to succeed:
#   bash validation/cluster/submit-sweep.sh validation/sweeps/les.toml $SCRATCH/les-sweep 27
# Extra sbatch options (partition, account, time) go in SBATCH_EXTRA, e.g.
#   SBATCH_EXTRA="--partition=short --account=snow" bash validation/cluster/submit-sweep.sh ...
# More shards than cases leaves some tasks with nothing to do (they succeed).
set -euo pipefail
if [ $# -ne 3 ]; then
  echo "usage: $0 SWEEP.toml OUT_DIR SHARDS" >&2
  exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
sweep=$1 out=$2 shards=$3
case $shards in
  '' | *[!0-9]* | 0) echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2 ;;
esac
export SWEEP=$sweep OUT=$out
array=$(sbatch --parsable ${SBATCH_EXTRA:-} --export=ALL --array=0-$((shards - 1)) "$here/sweep-array.sbatch")
merge=$(sbatch --parsable ${SBATCH_EXTRA:-} --export=ALL --dependency=afterok:"${array%%;*}" "$here/merge.sbatch")
echo "array job $array ($shards shards into $out/shard-*), merge job $merge (into $out/table)"
