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
rm -rf data/column-resolution
$bin sweep validation/sweeps/column-resolution.toml --out data/column-resolution
if [ "${1:-}" = "--les" ]; then
  # Not removed first: finished cases are kept and the sweep resumes.
  $bin sweep validation/sweeps/les.toml --out data/les-sweep
  rm -rf data/les-fit
  $bin fit data/les-sweep/table.csv --out data/les-fit
  rm -rf data/les-parameterisation
  $bin parameterise data/les-sweep/table.csv --out data/les-parameterisation
fi
