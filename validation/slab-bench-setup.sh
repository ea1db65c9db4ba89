# Sourced by the slab-bench trials (validation/core-ceiling.sh,
# validation/rank-binding.sh): Open MPI as root, the bench's step count, the
# newest built slab bench in $bench, a scratch directory $tmp removed on exit,
# and ms FILE, the bench's ms per step in FILE.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export LES_BENCH_STEPS=${LES_BENCH_STEPS:-30}
bench=$(ls -t target/release/deps/slab_scaling-* | grep -v '\.d$' | grep -v '\.rmeta$' | head -1)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ms() { grep -o '[0-9.]* ms per step' "$1" | head -1 | cut -d' ' -f1; }
