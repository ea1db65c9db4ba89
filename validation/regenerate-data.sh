#!/usr/bin/env bash
# Regenerate the shipped tables and their fitted coefficients:
#   bash validation/regenerate-data.sh          # column table, fit, parameterisation, the column on the
#                                               # LES grids (minutes on 2 cores)
#   bash validation/regenerate-data.sh --les    # also starts the LES sweeps in the background
#                                               # (hours on 2 cores; resumable: rerun to continue)
# The LES products (les-table-long, les-bonds-long, les-cohesion-u06-long, les-sorting-long, les-fit,
# les-parameterisation) are remade from the LES cases finished so far either way.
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
rm -rf data/column-cohesion-u06-on-les-grid
$bin sweep validation/sweeps/column-cohesion-u06-on-les-grid.toml \
  --out data/column-cohesion-u06-on-les-grid
rm -rf data/column-sorting-on-les-grid
$bin sweep validation/sweeps/column-sorting-on-les-grid.toml --out data/column-sorting-on-les-grid
# The calibrated column on the eight LES cases its fit never saw (α of
# data/column-calibration-table, set in the sweep file).
rm -rf data/column-calibrated-new-cases-on-les-grid
$bin sweep validation/sweeps/column-calibrated-new-cases-on-les-grid.toml \
  --out data/column-calibrated-new-cases-on-les-grid
rm -rf data/column-resolution
$bin sweep validation/sweeps/column-resolution.toml --out data/column-resolution
rm -rf data/column-resolution-u08
$bin sweep validation/sweeps/column-resolution-u08.toml --out data/column-resolution-u08
# S2's 100 um bed at 0.8 on the same grids, default and calibrated (α of
# data/column-calibration-table); about 9 and 1.5 min on two shared cores.
rm -rf data/column-resolution-d100-u08 data/column-resolution-d100-u08-calibrated
$bin sweep validation/sweeps/column-resolution-d100-u08.toml --out data/column-resolution-d100-u08
$bin sweep validation/sweeps/column-resolution-d100-u08.toml \
  --out data/column-resolution-d100-u08-calibrated --set flow.turbulence_intensity=0.5590169943749475
# The default column of that bed on the first cell of the LES's 3.5 mm grid,
# 240 s with a 120 s window, whose concentration profile
# validation/grain-diffusivity.py takes as the reference grain diffusivity
# (383 s wall on one core beside two LES runs); its NetCDF copy is not kept.
rm -rf data/column-d100-u08-7mm-240s
$bin run validation/scenes/s1_d200.toml --quiet --out data/column-d100-u08-7mm-240s \
  --set forcing.u_star=0.8 --set bed.mean_diameter=100e-6 --set flow.turbulence=on \
  --set column.first_cell=0.007 --set column.nz=64 --set numerics.seed=3 \
  --set run.stop_when_steady=false --set run.duration=240 --set run.window=120
rm -f data/column-d100-u08-7mm-240s/run.nc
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
# Against all 27 cases of the LES table (its les-table.csv a copy of
# data/les-table-long/table.csv, 2026-12-24), S3 and S4 held back (9 min).
cp data/column-calibration-table/les-table.csv out/column-calibration-table-les-table.csv
rm -rf data/column-calibration-table && mkdir -p data/column-calibration-table
mv out/column-calibration-table-les-table.csv data/column-calibration-table/les-table.csv
$bin calibrate data/column-calibration-table/les-table.csv \
  --sweep validation/sweeps/column-on-les-grid.toml --friction log-law \
  --out data/column-calibration-table
# The LES table's finished cases re-averaged over the long part of their
# records (seconds; data/les-table and data/les-bonds are run by
# validation/les-sweep-background.sh), and fitted as one table: the 27 cases
# of the reference study, the fourth cohesion (validation/sweeps/
# les-bonds.toml), the bonded beds at u* = 0.6 (validation/sweeps/
# les-cohesion-u06.toml) and the third sorting (validation/sweeps/
# les-sorting.toml). --partial: a case still running is left out.
rm -rf data/les-table-long data/les-bonds-long data/les-cohesion-u06-long data/les-sorting-long
$bin merge data/les-table --out data/les-table-long --partial --window auto
$bin merge data/les-bonds --out data/les-bonds-long --partial --window auto
$bin merge data/les-cohesion-u06 --out data/les-cohesion-u06-long --partial --window auto
$bin merge data/les-sorting --out data/les-sorting-long --partial --window auto
# The LES table with the grains' sub-grid velocity split by flux
# (validation/sweeps/les-table-flux.toml, in progress), re-averaged the same
# way: the reference the default column is judged by (README, "A sub-grid
# velocity split by flux").
rm -rf data/les-table-flux-long
$bin merge data/les-table-flux --out data/les-table-flux-long --partial --window auto
# The near-bed resolution study with light parcels (validation/sweeps/
# les-resolution-light.toml), re-averaged the same way.
rm -rf data/les-resolution-light-long
$bin merge data/les-resolution-light --out data/les-resolution-light-long --partial --window auto
les_tables="data/les-table-long/table.csv data/les-bonds-long/table.csv data/les-cohesion-u06-long/table.csv
  data/les-sorting-long/table.csv"
rm -rf data/les-fit data/les-parameterisation
# shellcheck disable=SC2086 # les_tables is a list of paths
$bin fit $les_tables --out data/les-fit
# shellcheck disable=SC2086
$bin parameterise $les_tables --out data/les-parameterisation
if [ "${1:-}" = "--les" ]; then
  # The LES sweeps themselves (hours on 2 cores; resumable: rerun to
  # continue), then the merge and fits above again.
  OUT=data/les-table SWEEP=validation/sweeps/les-table.toml bash validation/les-sweep-background.sh
  OUT=data/les-bonds SWEEP=validation/sweeps/les-bonds.toml RAYON_NUM_THREADS=1 \
    bash validation/les-sweep-background.sh
  OUT=data/les-cohesion-u06 SWEEP=validation/sweeps/les-cohesion-u06.toml RAYON_NUM_THREADS=1 \
    bash validation/les-sweep-background.sh
  OUT=data/les-sorting SWEEP=validation/sweeps/les-sorting.toml RAYON_NUM_THREADS=1 \
    bash validation/les-sweep-background.sh
  OUT=data/les-resolution-light SWEEP=validation/sweeps/les-resolution-light.toml \
    RAYON_NUM_THREADS=1 bash validation/les-sweep-background.sh
  echo "LES sweeps running in the background; when they end, rerun this script (without --les)"
fi
