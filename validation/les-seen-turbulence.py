#!/usr/bin/env python3
"""The turbulence the LES's grains see near the bed, from a run's snapshots.

    saltation run validation/scenes/les_laptop.toml --set run.duration=4 \
        --set run.window=2 --set run.stop_when_steady=false \
        --set run.checkpoint_interval=0 --set output.snapshot_interval=0.5 \
        --set numerics.parcels_per_column=30 --out out/alpha/s1-u0.4
    python3 validation/les-seen-turbulence.py out/alpha/s1-u0.4 [U_STAR [U_STAR_EQ]]

For each of the lowest levels: the plane standard deviation of the resolved
u, v (cell centres) and w (faces), and their ratio to the neutral surface
layer's 2.5, 1.9 and 1.4 u* (the column's stochastic model at
flow.turbulence_intensity = 1, docs/model.md 2.7). Then, for the parcels
below the first w-face, the resolved w they sample (w is zero at the bed and
linear up to that face, docs/model.md 5.8; here taken at the parcel's grid
column, without the horizontal interpolation), mass-weighted, against 1.4 u*
and 1.4 u*,eq. The first snapshots (the first quarter) are skipped as
start-up. Needs numpy and scipy.
"""
import glob
import sys

import numpy as np
from scipy.io import netcdf_file


def main():
    run = sys.argv[1]
    u_star = float(sys.argv[2]) if len(sys.argv) > 2 else 0.4
    u_star_eq = float(sys.argv[3]) if len(sys.argv) > 3 else None
    files = sorted(glob.glob(f"{run}/snapshots/snapshot_*.nc"))
    if not files:
        sys.exit(f"no snapshots in {run}/snapshots (run with output.snapshot_interval > 0)")
    files = files[len(files) // 4:]
    levels = {}
    seen = []
    for name in files:
        f = netcdf_file(name, "r", mmap=False)
        var = lambda k: f.variables[k][:].copy()
        z, zf = var("z"), var("z_face")
        u, v, w = var("u"), var("v"), var("w")
        x, y = var("x"), var("y")
        for k in range(min(6, len(z))):
            levels.setdefault(k, []).append((z[k], u[k].std(), v[k].std(), zf[k], w[k].std()))
        px, py, pz, pm = var("parcel_x"), var("parcel_y"), var("parcel_z"), var("parcel_mass")
        dx, dy = x[1] - x[0], y[1] - y[0]
        i = np.floor(px / dx).astype(int) % len(x)
        j = np.floor(py / dy).astype(int) % len(y)
        low = (pz < zf[1]) & (pz >= 0)
        w_seen = w[1][j[low], i[low]] * pz[low] / zf[1]
        seen.append(
            (
                np.sqrt(np.average(w_seen**2, weights=pm[low])),
                pm[low].sum() / pm.sum(),
                np.sqrt(np.average((pz[low] / zf[1]) ** 2, weights=pm[low])),
            )
        )
    print(f"{run}: {len(files)} snapshots, u* = {u_star} m/s")
    print("| z_c [cm] | sigma_u / 2.5u* | sigma_v / 1.9u* | z_w [cm] | sigma_w / 1.4u* |")
    print("|---|---|---|---|---|")
    for k, rows in levels.items():
        zc, su, sv, zw, sw = np.array(rows).mean(axis=0)
        print(
            f"| {100 * zc:.2f} | {su / (2.5 * u_star):.2f} | {sv / (1.9 * u_star):.2f} "
            f"| {100 * zw:.2f} | {sw / (1.4 * u_star):.2f} |"
        )
    sw, frac, rms = np.array(seen).mean(axis=0)
    line = (
        f"mass below the first w-face: {100 * frac:.1f} %, rms z/z_w1 {rms:.3f}; "
        f"resolved sigma_w seen there {sw:.4f} m/s = {sw / (1.4 * u_star):.3f} x 1.4 u*"
    )
    if u_star_eq:
        line += f" = {sw / (1.4 * u_star_eq):.3f} x 1.4 u*,eq"
    print(line)


if __name__ == "__main__":
    main()
