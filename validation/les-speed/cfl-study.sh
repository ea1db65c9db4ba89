#!/usr/bin/env bash
# The largest accurate LES step (LES time to solution). Runs S1 at u* = 0.4 on
# the laptop grid (validation/scenes/les_laptop.toml: precursor turbulence,
# column-primed start) for 60 s of saltation at several (CFL number,
# diffusion number) pairs, the grain step uncapped (numerics.dt = 0.01 s), and
# prints Q and u*,eq of each against the first pair's, in units of the first
# run's window standard deviation.
# Usage: bash validation/les-speed/cfl-study.sh [OUT_DIR] [CFL:D ...]
# Default pairs: 0.1:0.5 (the old defaults) 0.5:0.9 (the new ones).
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-out/cfl-study}
shift || true
pairs=${*:-0.1:0.5 0.5:0.9}
cargo build --release --quiet
bin=target/release/saltation
for p in $pairs; do
  c=${p%%:*}; d=${p##*:}
  [ -f "$out/cfl$c-d$d/summary.json" ] && continue
  $bin run validation/scenes/les_laptop.toml --quiet --out "$out/cfl$c-d$d" \
    --set les.cfl="$c" --set les.diffusion_number="$d" --set numerics.dt=0.01 \
    --set run.stop_when_steady=false --set run.duration=60 \
    --set run.checkpoint_interval=0 >/dev/null
done
python3 - "$out" $pairs <<'PY'
import json, sys
out, pairs = sys.argv[1], sys.argv[2:]
rows = []
for p in pairs:
    c, d = p.split(":")
    rows.append((c, d, json.load(open(f"{out}/cfl{c}-d{d}/summary.json"))))
ref = rows[0][2]
print("| CFL | diffusion number | steps | wall [s] | Q [kg m⁻¹ s⁻¹] | ΔQ / Q_sd | u*,eq [m s⁻¹] | Δu*,eq / sd | steady |")
print("|---|---|---|---|---|---|---|---|---|")
for c, d, s in rows:
    dq = (s["Q"] - ref["Q"]) / ref["Q_sd"]
    du = (s["u_star_eq"] - ref["u_star_eq"]) / ref["u_star_eq_sd"]
    print(f"| {c} | {d} | {s['steps']} | {s['wall_time_s']:.0f} | {s['Q']:.5f} ± {s['Q_sd']:.5f} | {dq:+.2f} "
          f"| {s['u_star_eq']:.4f} ± {s['u_star_eq_sd']:.4f} | {du:+.2f} | {s['steady']} |")
PY
