#!/usr/bin/env bash
# Regenerate the shipped column-model table and its fitted coefficients:
#   bash validation/regenerate-data.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
rm -rf data/column-sweep data/column-fit
./target/release/saltation sweep validation/sweeps/all.toml --out data/column-sweep
./target/release/saltation fit data/column-sweep/table.csv --out data/column-fit
