#!/usr/bin/env bash
# Whether two saltation binaries give the same LES output bit for bit: a
# 1.5 s laptop LES (S1 at u* = 0.4, 30 parcels per grid column, the LES
# table's settings) with each, then its files compared byte for byte, wall
# times aside. This is the check a same-bits change passes before a sweep
# in progress is re-pinned to it (data/README.md, `les-table/`):
#   bash validation/same-bits.sh OLD_BINARY NEW_BINARY [EXTRA --set ARGS ...]
# Prints each run's wall time and one line per file; exits 1 if any differs.
# Binaries of different versions may write different scene keys (a newer
# one lists keys the older lacks): scene.toml and summary.json then differ
# in those lines only, which it shows.
set -euo pipefail
cd "$(dirname "$0")/.."
old=$1 new=$2
shift 2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for which in old new; do
  bin=${!which}
  RAYON_NUM_THREADS=1 CI=1 "$bin" run validation/scenes/les_laptop.toml \
    --set numerics.parcels_per_column=30 --set run.duration=1.5 \
    --set run.window=0.5 --set run.stop_when_steady=false \
    --set run.checkpoint_interval=0 "$@" --out "$tmp/$which" > "$tmp/$which.log" 2>&1
  echo "$which: $(grep 'wall time' "$tmp/$which.log" | tr -s ' ')"
done
status=0
for f in timeseries.csv profiles.csv flow_profile.csv wind_profile.csv; do
  if cmp -s "$tmp/old/$f" "$tmp/new/$f"; then echo "same $f"; else echo "DIFFERENT $f"; status=1; fi
done
# The summary without its wall times; the scene as written.
for f in summary.json scene.toml; do
  if diff <(grep -v '"wall_time' "$tmp/old/$f") <(grep -v '"wall_time' "$tmp/new/$f") > "$tmp/diff"; then
    echo "same $f (wall times aside)"
  else
    echo "DIFFERENT $f:"; sed 's/^/  /' "$tmp/diff"; status=1
  fi
done
exit $status
