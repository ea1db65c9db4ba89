#!/usr/bin/env bash
# One saltation LES split over the MPI ranks of one Slurm job, one z-slab of
# levels per rank (docs/distributed.md). Same scene and seed, the same run
# as on one process, up to the order of the force sums at the slab edges
# (relative 1e-12 in Q and u*,eq in the tests). Rank 0 writes the run
# directory; each rank writes its own checkpoint there
# (checkpoint.rank-R-of-P.bin), which resumes on the same rank count.
#
#   SCENE=validation/scenes/les_reference.toml OUT=out/les-reference \
#     sbatch --ntasks=16 validation/cluster/les-mpi.sbatch
#   RESUME=1 SCENE=... OUT=... sbatch --ntasks=16 validation/cluster/les-mpi.sbatch
#
# Needs saltation built with the mpi feature (cargo build --release --features
# mpi; Debian's libopenmpi-dev, openmpi-bin, libclang-dev) and at least 2
# levels per rank (64 ranks at most for the study's nz = 128, and at most
# nx/2 + 1; the job refuses more in one line). Build the grid's precursor
# first (precursor-mpi.sbatch), or every rank builds it on first use.
# The draws are keyed (numerics.random = "keyed", added here): the run's one
# generator in item order is an order a split run cannot keep.
# Environment: SCENE (required), OUT (the run directory; default
# out/les-mpi-$SLURM_JOB_ID), SET (more --set overrides, space separated),
# RESUME=1 (continue from the ranks' checkpoints), SALTATION (the binary;
# default: saltation on PATH), MPI_LAUNCHER (default: mpirun -np
# $SLURM_NTASKS; srun where the site's Open MPI was built with PMIx), and
# Slurm's own variables.
#SBATCH --job-name=saltation-les
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=2G
#SBATCH --time=12:00:00
#SBATCH --output=saltation-les-%j.out
set -euo pipefail
: "${SCENE:?set SCENE to the LES scene file, e.g. SCENE=validation/scenes/les_reference.toml}"
: "${SLURM_NTASKS:?not a Slurm job with tasks: submit with sbatch --ntasks=P}"
saltation=${SALTATION:-saltation}
launcher=${MPI_LAUNCHER:-mpirun -np $SLURM_NTASKS}
out=${OUT:-out/les-mpi-${SLURM_JOB_ID:-local}}
# One thread per rank: the ranks share the cores (results do not depend on it).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
args=(run "$SCENE" --mpi --quiet --out "$out" --set numerics.random=keyed)
for kv in ${SET:-}; do args+=(--set "$kv"); done
if [ "${RESUME:-0}" = 1 ]; then args+=(--resume); fi
echo "LES $SCENE on $SLURM_NTASKS ranks ($launcher) on $(hostname) into $out"
# shellcheck disable=SC2086 # the launcher is a command and its arguments
exec $launcher "$saltation" "${args[@]}"
