#!/usr/bin/env bash
# How big the commits since BASE are, measured the two ways a submission is
# limited: packed as git sends them (at most 512 MiB), and their diffs added
# up (at most 256 MiB; a file added in one commit and changed or removed in a
# later one counts each time, old and new side alike).
#   bash validation/submission-size.sh BASE     (BASE: the commit a session started from)
# Each parked LES checkpoint is 8-16 MB and each park or landing of one
# counts it again, so park once per session, at its end (--park of
# les-sweep-background.sh), and run this before stopping.
set -euo pipefail
cd "$(dirname "$0")/.."
base=${1:?usage: submission-size.sh BASE (the commit the session started from)}
git rev-parse --verify -q "$base^{commit}" > /dev/null || {
  echo "submission-size.sh: '$base' is not a commit" >&2
  exit 2
}
packed=$(git rev-list --objects "$base..HEAD" | git pack-objects --stdout -q | wc -c)
# Upper bound of the diffs as text: both sides of every changed blob.
diffs=0
for c in $(git rev-list "$base..HEAD"); do
  while read -r old new; do
    for blob in $old $new; do
      if [ "$blob" != 0000000000000000000000000000000000000000 ]; then
        diffs=$((diffs + $(git cat-file -s "$blob")))
      fi
    done
  done < <(git diff-tree -r --no-commit-id --raw -m --first-parent "$c" | awk '{print $3, $4}')
done
mib() { awk -v b="$1" 'BEGIN { printf "%.1f MiB", b / 1048576 }'; }
echo "commits since $base: $(git rev-list --count "$base..HEAD")"
echo "packed: $(mib "$packed") of 512 MiB"
echo "diffs (both sides of every changed file): $(mib "$diffs") of 256 MiB"
if [ "$packed" -gt $((448 * 1048576)) ] || [ "$diffs" -gt $((224 * 1048576)) ]; then
  echo "within an eighth of a limit: squash or drop parked checkpoints before stopping" >&2
  exit 1
fi
