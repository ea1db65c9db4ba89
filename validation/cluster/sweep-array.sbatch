#!/usr/bin/env bash
# One shard of a saltation sweep per task of a Slurm array job. Each task runs
# the cases whose index is congruent to its shard number modulo the number of
# shards, into its own directory; merge.sbatch then joins the shards into one
# table. A task that hits its time limit loses nothing finished: resubmit the
# same array and every shard resumes (cases in progress restart from their
# last checkpoint when the scene writes checkpoints, as the LES scenes do).
#
#   SWEEP=validation/sweeps/les.toml OUT=$SCRATCH/les-sweep \
#     sbatch --array=0-26 validation/cluster/sweep-array.sbatch
#
# or submit the array and the merge together with submit-sweep.sh.
# Environment: SWEEP (required), OUT (default out/cluster-sweep), SALTATION
# (the binary; default: saltation on PATH), and Slurm's own variables.
#SBATCH --job-name=saltation-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --output=saltation-sweep-%A_%a.out
# Five minutes before the time limit Slurm sends USR1: the cases in progress
# finish their step, write a checkpoint of it and the task ends (SIGTERM at
# the limit does the same); resubmitting resumes them there.
#SBATCH --signal=B:USR1@300
set -euo pipefail
: "${SWEEP:?set SWEEP to the sweep file, e.g. SWEEP=validation/sweeps/les.toml}"
out=${OUT:-out/cluster-sweep}
saltation=${SALTATION:-saltation}
: "${SLURM_ARRAY_TASK_ID:?not a task of a Slurm array job: submit with sbatch --array=0-(N-1)}"
first=${SLURM_ARRAY_TASK_MIN:-0}
last=${SLURM_ARRAY_TASK_MAX:?Slurm did not set SLURM_ARRAY_TASK_MAX}
if [ "${SLURM_ARRAY_TASK_STEP:-1}" != 1 ]; then
  echo "sweep-array.sbatch: the array must be contiguous (--array=0-N, no :step), got step $SLURM_ARRAY_TASK_STEP" >&2
  exit 2
fi
shards=$((last - first + 1))
shard=$((SLURM_ARRAY_TASK_ID - first))
# The flow's threads: the CPUs Slurm gave this task (results do not depend on it).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
echo "shard $shard/$shards of $SWEEP into $out/shard-$shard on $(hostname) with $RAYON_NUM_THREADS threads"
exec "$saltation" sweep "$SWEEP" --shard "$shard/$shards" --out "$out/shard-$shard" --quiet
