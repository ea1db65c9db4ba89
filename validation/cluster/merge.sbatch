#!/usr/bin/env bash
# Join the shard directories that sweep-array.sbatch wrote into one table,
# $OUT/table/table.csv. submit-sweep.sh runs it after the whole array has
# succeeded; `saltation merge --partial` (PARTIAL=1) writes the finished cases
# of an unfinished sweep.
#SBATCH --job-name=saltation-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:10:00
#SBATCH --output=saltation-merge-%j.out
set -euo pipefail
out=${OUT:-out/cluster-sweep}
saltation=${SALTATION:-saltation}
shopt -s nullglob
shards=("$out"/shard-*)
if [ ${#shards[@]} -eq 0 ]; then
  echo "merge.sbatch: no shard directories in $out (run sweep-array.sbatch first)" >&2
  exit 2
fi
partial=()
[ "${PARTIAL:-0}" = 1 ] && partial=(--partial)
exec "$saltation" merge "${shards[@]}" --out "$out/table" "${partial[@]}"
