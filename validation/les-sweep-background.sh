#!/usr/bin/env bash
# Run (or resume) the LES sweep of the reference study in the background at
# low priority, and, with --commit, commit each finished case to git as it
# lands, so that the end of a session loses no finished case:
#   bash validation/les-sweep-background.sh [--commit]
# SWEEP and OUT name another sweep file and directory (default: the LES sweep
# validation/sweeps/les.toml into data/les-sweep).
# Logs: out/les-sweep.log (the sweep), out/les-sweep-commits.log (commits).
# Cases in progress checkpoint every 20 s of simulated time into
# data/les-sweep/cases/<id>.checkpoint.bin (not committed) and resume there.
# Stop both: kill $(cat out/les-sweep.pids).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
mkdir -p out
# A copy of the binary, so that rebuilding while the sweep runs changes nothing.
cp target/release/saltation out/saltation-les-sweep
sweep=${SWEEP:-validation/sweeps/les.toml}
dir=${OUT:-data/les-sweep}
nohup nice -n 19 out/saltation-les-sweep sweep "$sweep" \
  --out "$dir" --quiet > out/les-sweep.log 2>&1 &
echo $! > out/les-sweep.pids
# Commit what the sweep has finished since the last commit, if anything.
commit_new() {
  local new ids
  new=$(git status --porcelain --untracked-files=all "$dir" \
    | awk '{print $2}' | grep -E '(\.csv|sweep\.json|table\.nc)$' || true)
  [ -z "$new" ] && return 0
  ids=$(echo "$new" | grep -o 'c[0-9]*\.csv' | sed 's/\.csv//' | tr '\n' ' ' || true)
  # --only: commit just these files, whatever else is staged.
  git add -- $new && git commit -q --only -m "Sweep: ${ids:-manifest or table} landed ($dir)" -- $new \
    && echo "$(date -u +%FT%TZ) committed ${ids:-manifest or table}"
}
if [ "${1:-}" = "--commit" ]; then
  (
    while kill -0 "$(head -1 out/les-sweep.pids)" 2>/dev/null; do
      sleep 60
      commit_new || true
    done
    commit_new || true # the table, written as the sweep ends
  ) > out/les-sweep-commits.log 2>&1 &
  echo $! >> out/les-sweep.pids
fi
echo "LES sweep running in the background (pids in out/les-sweep.pids; log out/les-sweep.log)"
