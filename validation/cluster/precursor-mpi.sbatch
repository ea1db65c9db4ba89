#!/usr/bin/env bash
# Build the particle-free LES precursor of a scene's grid on the MPI ranks of
# one Slurm job, one z-slab of levels per rank (docs/distributed.md). The
# file is bit for bit the one a single process builds, so it serves every
# run of that grid, on one machine or many.
#
#   SCENE=validation/scenes/les_reference.toml \
#     sbatch --ntasks=16 validation/cluster/precursor-mpi.sbatch
#
# Needs saltation built with the mpi feature (cargo build --release --features
# mpi; Debian's libopenmpi-dev, openmpi-bin, libclang-dev) and at least 2
# levels per rank (64 ranks at most for the study's nz = 128; the job refuses
# more in one line). Environment: SCENE (required), OUT (the file; default:
# the user cache, where les.precursor = "auto" looks), SALTATION (the binary;
# default: saltation on PATH), MPI_LAUNCHER (default: mpirun -np
# $SLURM_NTASKS, which Open MPI maps onto the job's allocation; srun where
# the site's Open MPI was built with PMIx), and Slurm's own variables.
#SBATCH --job-name=saltation-precursor
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=2G
#SBATCH --time=02:00:00
#SBATCH --output=saltation-precursor-%j.out
set -euo pipefail
: "${SCENE:?set SCENE to the scene file whose grid the precursor is for, e.g. SCENE=validation/scenes/les_reference.toml}"
: "${SLURM_NTASKS:?not a Slurm job with tasks: submit with sbatch --ntasks=P}"
saltation=${SALTATION:-saltation}
launcher=${MPI_LAUNCHER:-mpirun -np $SLURM_NTASKS}
# One thread per rank: the ranks share the cores (results do not depend on it).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
args=(precursor "$SCENE" --mpi)
if [ -n "${OUT:-}" ]; then args+=(--out "$OUT"); fi
echo "precursor of $SCENE on $SLURM_NTASKS ranks ($launcher) on $(hostname)"
# shellcheck disable=SC2086 # the launcher is a command and its arguments
exec $launcher "$saltation" "${args[@]}"
