#!/usr/bin/env bash
# Regenerate the shipped tables and their fitted coefficients:
#   bash validation/regenerate-data.sh          # column table, fit, parameterisation, the column on the
#                                               # LES grids (minutes on 2 cores)
#   bash validation/regenerate-data.sh --les    # also the LES sweep and fit (hours on 2 cores;
#                                               # resumable: rerun to continue)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
bin=./target/release/saltation
rm -rf data/column-sweep data/column-fit data/column-parameterisation
$bin sweep validation/sweeps/all.toml --out data/column-sweep
$bin fit data/column-sweep/table.csv --out data/column-fit
$bin parameterise data/column-sweep/table.csv --out data/column-parameterisation
rm -rf data/column-on-les-grid
$bin sweep validation/sweeps/column-on-les-grid.toml --out data/column-on-les-grid
rm -rf data/column-on-les-grid-turbulence-off
$bin sweep validation/sweeps/column-on-les-grid-turbulence-off.toml \
  --out data/column-on-les-grid-turbulence-off
rm -rf data/column-bonds-on-les-grid
$bin sweep validation/sweeps/column-bonds-on-les-grid.toml --out data/column-bonds-on-les-grid
rm -rf data/column-resolution
$bin sweep validation/sweeps/column-resolution.toml --out data/column-resolution
rm -rf data/column-time-scale
$bin sweep validation/sweeps/column-time-scale.toml --out data/column-time-scale
# The column calibrated against the LES cases finished so far (each dir's
# les-table.csv: `saltation merge data/les-sweep --partial --out DIR`; about
# 20 min of column runs each on one core, shared by two cases at a time).
mkdir -p out
for cal in column-calibration column-calibration-with-c0000; do
  cp data/$cal/les-table.csv out/$cal-les-table.csv
  rm -rf data/$cal && mkdir -p data/$cal
  mv out/$cal-les-table.csv data/$cal/les-table.csv
done
$bin calibrate data/column-calibration/les-table.csv --exclude c0000 \
  --sweep validation/sweeps/column-on-les-grid.toml --out data/column-calibration
$bin calibrate data/column-calibration-with-c0000/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --out data/column-calibration-with-c0000
# The same against the light-parcel LES table (its cases landed by then,
# each dir's les-table.csv a copy of data/les-table-long/table.csv): the
# isotropic intensity, the vertical share alone, and the isotropic intensity
# on the log-law friction velocity at z1 (minutes each).
for cal in column-calibration-light column-calibration-light-vertical column-calibration-light-log \
  column-calibration-light-late; do
  cp data/$cal/les-table.csv out/$cal-les-table.csv
  rm -rf data/$cal && mkdir -p data/$cal
  mv out/$cal-les-table.csv data/$cal/les-table.csv
done
$bin calibrate data/column-calibration-light/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --out data/column-calibration-light
$bin calibrate data/column-calibration-light-vertical/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --key flow.turbulence_vertical_share \
  --out data/column-calibration-light-vertical
$bin calibrate data/column-calibration-light-log/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --friction log-law \
  --out data/column-calibration-light-log
# Its les-table.csv: the LES table averaged from 150 s after erosion
# (saltation merge data/les-table --out DIR --partial --window 150).
$bin calibrate data/column-calibration-light-late/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --friction log-law \
  --out data/column-calibration-light-late
# The LES table's finished cases re-averaged over the long part of their
# records (seconds; data/les-table itself grows in the background sweep,
# validation/les-sweep-background.sh).
rm -rf data/les-table-long
$bin merge data/les-table --out data/les-table-long --partial --window auto
# Fits of that partial table: a bed without a case at or around u* = 0.4
# takes u*,eq at its u* nearest 0.4 as u*,it (--threshold nearest; each
# bed's u_star_it_source says which it got).
rm -rf data/les-fit-partial data/les-parameterisation-partial
$bin fit data/les-table-long/table.csv --threshold nearest --out data/les-fit-partial
$bin parameterise data/les-table-long/table.csv --threshold nearest \
  --out data/les-parameterisation-partial
if [ "${1:-}" = "--les" ]; then
  # Not removed first: finished cases are kept and the sweep resumes.
  $bin sweep validation/sweeps/les.toml --out data/les-sweep
  rm -rf data/les-fit
  $bin fit data/les-sweep/table.csv --out data/les-fit
  rm -rf data/les-parameterisation
  $bin parameterise data/les-sweep/table.csv --out data/les-parameterisation
fi
