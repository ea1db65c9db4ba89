#!/usr/bin/env bash
# Run (or resume) the LES sweep of the reference study in the background at
# low priority, and, with --commit, commit each finished case to git as it
# lands, so that the end of a session loses no finished case:
#   bash validation/les-sweep-background.sh [--commit]
#   bash validation/les-sweep-background.sh --park
# SWEEP and OUT name another sweep file and directory (default: the LES sweep
# validation/sweeps/les.toml into data/les-sweep); two sweeps into different
# directories run side by side.
# Logs, named by NAME (default: OUT's last component, here les-sweep):
# out/les-sweep.log (the sweep), out/les-sweep-commits.log (commits); pids in
# out/les-sweep.pids. SWEEP_ARGS passes options to the sweep, e.g.
# SWEEP_ARGS="--shard 0/3" NAME=les-resolution-0 to run one shard of it.
# Cases in progress checkpoint every 20 s of simulated time into
# data/les-sweep/cases/<id>.checkpoint.bin and resume there. Those files are
# git-ignored, so a fresh clone would restart its cases in progress from zero
# (an hour or more of work each). --park, run before a session ends, commits
# the latest checkpoints (8-16 MB each) so that the next clone resumes them;
# the watcher of --commit commits their removal when the case lands, and
# never commits a changed checkpoint on its own (that would add MBs a minute).
# Park once per session, at its end: every park and every landing counts the
# checkpoints' size again against a submission's diff limit (256 MiB), and a
# session that parked five times was refused whole. Check with
#   bash validation/submission-size.sh BASE   (BASE: the session's first commit)
# Where each case stands (done, running and how far, pending), any time:
#   saltation sweep "$SWEEP" --out "$OUT" --status
# Stop both: kill $(cat out/les-sweep.pids). SIGTERM makes the cases in
# progress write a checkpoint of their last step first; wait for the sweep to
# exit (a few seconds), then --park.
# A sweep directory may pin the commit whose binary runs it:
#   bash validation/les-sweep-background.sh --pin [COMMIT]   (default HEAD)
# writes and commits $dir/build-commit. Every later start then builds that
# commit in a git worktree (out/pinned-<commit>, target out/pinned-target-<commit>:
# one target per pin, because cargo names a package's artefacts without its
# path, so two pinned worktrees sharing a target get one binary between them)
# and runs its binary, so that work on main that changes outputs or the
# checkpoints' contents (the random generator, say) never reaches a sweep in
# progress; the table is then one version's. Remove the file to unpin.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${OUT:-data/les-sweep}
name=${NAME:-$(basename "$dir")}
if [ "${1:-}" = "--park" ]; then
  # -f: the files are ignored until tracked. A checkpoint is replaced by an
  # atomic rename, so the committed file is always a complete one.
  parked=$(ls "$dir"/cases/*.checkpoint.bin 2>/dev/null || true)
  if [ -z "$parked" ]; then echo "no checkpoint to park in $dir/cases"; exit 0; fi
  git add -f -- $parked
  if git diff --cached --quiet -- $parked; then
    echo "already parked, unchanged: $(echo $parked | tr '\n' ' ')"
    exit 0
  fi
  git commit -q --only -m "Sweep: park checkpoints of the cases in progress ($dir)" -- $parked
  echo "parked: $(echo $parked | tr '\n' ' ')"
  exit 0
fi
if [ "${1:-}" = "--pin" ]; then
  commit=$(git rev-parse --verify "${2:-HEAD}^{commit}")
  mkdir -p "$dir"
  echo "$commit" > "$dir/build-commit"
  git add -- "$dir/build-commit"
  git commit -q --only -m "Sweep: pin $dir to the binary of ${commit:0:12}" -- "$dir/build-commit"
  echo "pinned $dir to $commit"
  exit 0
fi
mkdir -p out
# The sweep's binary is built for this machine's instruction set with
# whole-program optimisation (fat LTO, one codegen unit). That changes no
# result: Rust never fuses or reorders floating-point operations on its own,
# and the library calls (libm, the FFT's kernels) choose their code at run
# time either way; the 1.5 s LES of validation/same-bits.sh, fresh and
# resumed from the plain build's checkpoint, is byte-identical. Five
# alternating pairs of a 5 s laptop LES took 9 % less CPU time (2026-12-24,
# README "Speed and accuracy"). SWEEP_NATIVE=0 builds the plain release.
# The binary stays on this machine (out/ is not committed), so "native" is
# always the CPU that runs it.
build_env=()
if [ "${SWEEP_NATIVE:-1}" = 1 ]; then
  build_env=(env "RUSTFLAGS=-C target-cpu=native" CARGO_PROFILE_RELEASE_LTO=fat
    CARGO_PROFILE_RELEASE_CODEGEN_UNITS=1)
fi
if [ -f "$dir/build-commit" ]; then
  pin=$(tr -d '[:space:]' < "$dir/build-commit")
  tree=out/pinned-$pin
  if [ ! -d "$tree" ]; then git worktree add --detach "$tree" "$pin"; fi
  ${build_env[@]+"${build_env[@]}"} cargo build --release --manifest-path "$tree/Cargo.toml" \
    --target-dir "out/pinned-target-$pin"
  binary=out/pinned-target-$pin/release/saltation
  echo "running the binary of pinned commit $pin ($dir/build-commit)"
else
  # Its own target directory, so that the flags do not rebuild target/.
  ${build_env[@]+"${build_env[@]}"} cargo build --release --target-dir out/sweep-target
  binary=out/sweep-target/release/saltation
fi
# A copy of the binary, so that rebuilding while the sweep runs changes nothing.
cp "$binary" "out/saltation-$name"
sweep=${SWEEP:-validation/sweeps/les.toml}
# shellcheck disable=SC2086 # SWEEP_ARGS is a list of words
nohup nice -n 19 "out/saltation-$name" sweep "$sweep" \
  --out "$dir" --quiet ${SWEEP_ARGS:-} > "out/$name.log" 2>&1 &
echo $! > "out/$name.pids"
# Commit what the sweep has finished since the last commit, if anything.
commit_new() {
  local new ids
  # Finished rows, the manifest and the table; of the parked checkpoints only
  # their removal (a case that landed), never a newer version of one.
  new=$( (git status --porcelain --untracked-files=all "$dir" \
    | awk '{print $2}' | grep -E '(\.csv|sweep\.json|table\.nc)$'
    git ls-files --deleted -- "$dir/cases/*.checkpoint.bin") || true)
  [ -z "$new" ] && return 0
  # A landed case writes its row and its series: name it once.
  ids=$(echo "$new" | grep -o 'c[0-9]*\.csv' | sed 's/\.csv//' | sort -u | paste -sd' ' - || true)
  # --only: commit just these files, whatever else is staged.
  git add -- $new && git commit -q --only -m "Sweep: ${ids:-manifest or table} landed ($dir)" -- $new \
    && echo "$(date -u +%FT%TZ) committed ${ids:-manifest or table}"
}
if [ "${1:-}" = "--commit" ]; then
  (
    while kill -0 "$(head -1 "out/$name.pids")" 2>/dev/null; do
      sleep 60
      commit_new || true
    done
    commit_new || true # the table, written as the sweep ends
  ) > "out/$name-commits.log" 2>&1 &
  echo $! >> "out/$name.pids"
fi
echo "$sweep running in the background into $dir (pids in out/$name.pids; log out/$name.log)"
