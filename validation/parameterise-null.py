#!/usr/bin/env python3
"""What an exact closed form would score: `saltation parameterise` on synthetic
copies of a table whose Q is the shipped export's plus the table's own noise.

    python3 validation/parameterise-null.py [--export DIR] [--seeds N]
        [--noise-scale K] [--noise-column NAME] [--binary PATH] TABLE.csv [TABLE.csv ...]
    (standard library only; defaults: data/les-parameterisation, 20 seeds,
    K = 1, Q_se_kg_m_s, target/release/saltation)

For each seed, every row's Q is replaced by Q_form + K * Q_se * N(0, 1): Q_form
from `saltation_flux` of the export in DIR (the chosen closed form with its
fitted constants, evaluated at the row's u*, bed and air density), Q_se the
row's standard error of Q (`Q_se_kg_m_s`, the LES's sampling error of its
mean; a table without it, such as a column sweep's, can take its window sd
with `--noise-column Q_sd_kg_m_s`). Every other column, the rows and the tables are kept, so the design
(beds, u* per bed, weights 1/Q_sd^2) is the real one. `parameterise` is run
on each copy and the printed figures are those of the export's own form:
its LOBO RMSE over the per-bed fits' in-sample RMSE and over their residual
standard error, and the same with the choice of form made inside each fold.

The null hypothesis is that the closed form is exact and the table's only
error is its sampling noise. Under it, the ratios `parameterise` reports
are not 1: a per-bed fit of two constants to two or three u* absorbs part
of the noise (its in-sample RMSE is about sqrt((n - p)/n) of the noise),
while a left-out bed's prediction carries all of it. The distribution
printed here is the yardstick for the ratios of the real table (README,
"The same on the LES table"); the target of issue 14, LOBO within 15 % of
the per-bed error, can be judged against it.
"""
import argparse
import csv
import importlib.util
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile


def load_export(directory):
    # Importing the export must leave no __pycache__ beside the shipped file.
    sys.dont_write_bytecode = True
    path = os.path.join(directory, "saltation_flux.py")
    spec = importlib.util.spec_from_file_location("export", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def synthetic_tables(tables, export, rng, scale, noise_column, out_dir):
    """Write each table, Q replaced, under out_dir/<its directory's name>/
    (the name `parameterise` prefixes case ids with); returns the paths."""
    paths = []
    for table in tables:
        with open(table, newline="") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames
            rows = list(reader)
        missing = [c for c in ("Q_kg_m_s", noise_column) if c not in header]
        if missing:
            sys.exit(f"{table}: no column {', '.join(missing)} (a table re-averaged "
                     f"by `saltation merge --window` has Q_se_kg_m_s; else try "
                     f"--noise-column Q_sd_kg_m_s)")
        for row in rows:
            q_form = export.saltation_flux(
                float(row["forcing.u_star"]), float(row["bed.mean_diameter"]),
                float(row["bed.diameter_sd"]), float(row["bed.cohesion_energy"]),
                air_density=float(row["fluid.density"]))
            se = float(row[noise_column])
            row["Q_kg_m_s"] = repr(q_form + scale * se * rng.gauss(0.0, 1.0))
        name = os.path.basename(os.path.dirname(os.path.abspath(table)))
        os.makedirs(os.path.join(out_dir, name), exist_ok=True)
        path = os.path.join(out_dir, name, os.path.basename(table))
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=header, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
        paths.append(path)
    return paths


def quantiles(xs, fmt=".3f"):
    """Median and the 10 and 90 % points (nearest rank) of xs."""
    xs = sorted(xs)

    def pick(q):
        return xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))]

    return (f"median {statistics.median(xs):{fmt}}, "
            f"10-90 % {pick(0.1):{fmt}}-{pick(0.9):{fmt}}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+")
    ap.add_argument("--export", default="data/les-parameterisation")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--noise-scale", type=float, default=1.0)
    ap.add_argument("--noise-column", default="Q_se_kg_m_s")
    ap.add_argument("--binary", default="target/release/saltation")
    args = ap.parse_args()
    if args.seeds < 2:
        sys.exit(f"--seeds {args.seeds}: needs at least 2")
    if not (args.noise_scale >= 0.0):
        sys.exit(f"--noise-scale {args.noise_scale}: must be >= 0")
    export = load_export(args.export)
    with open(os.path.join(args.export, "parameterisation.json")) as f:
        form = json.load(f)["chosen"]["name"]
    print(f"null: Q = {form} of {args.export} + {args.noise_scale} x {args.noise_column} x N(0, 1); "
          f"{args.seeds} seeds")
    stats = {k: [] for k in ("ratio", "ratio_s", "nested_s", "rel", "s", "chosen")}
    below = 0
    for seed in range(args.seeds):
        rng = random.Random(seed)
        with tempfile.TemporaryDirectory() as tmp:
            paths = synthetic_tables(args.tables, export, rng, args.noise_scale,
                                     args.noise_column, tmp)
            out = os.path.join(tmp, "par")
            run = subprocess.run([args.binary, "parameterise", *paths, "--out", out],
                                 capture_output=True, text=True)
            if run.returncode != 0:
                sys.exit(f"seed {seed}: parameterise failed: {run.stderr.strip()}")
            with open(os.path.join(out, "parameterisation.json")) as f:
                j = json.load(f)
        cand = next(c for c in j["candidates"] if c["name"] == form)
        lobo = cand["lobo"]
        nested = j["chosen"]["selection_lobo"]["rmse_kg_m_s"]
        s = lobo["per_bed_residual_se_kg_m_s"]
        stats["ratio"].append(lobo["ratio_to_per_bed"])
        stats["ratio_s"].append(lobo["ratio_to_per_bed_residual_se"])
        stats["nested_s"].append(nested / s)
        stats["rel"].append(lobo["relative_rmse"])
        stats["s"].append(s)
        stats["chosen"].append(j["chosen"]["name"])
        below += lobo["ratio_to_per_bed"] <= 1.15
        print(f"seed {seed:3d}: LOBO {lobo['rmse_kg_m_s']:.5f} ({100 * lobo['relative_rmse']:.1f} %), "
              f"/ per-bed RMSE {lobo['ratio_to_per_bed']:.3f}, / per-bed s {s:.5f} "
              f"{lobo['ratio_to_per_bed_residual_se']:.3f}; nested / s {nested / s:.3f}; "
              f"chosen {j['chosen']['name']}")
    print(f"LOBO / per-bed RMSE:        {quantiles(stats['ratio'])}")
    print(f"LOBO / per-bed residual s:  {quantiles(stats['ratio_s'])}")
    print(f"nested LOBO / per-bed s:    {quantiles(stats['nested_s'])}")
    print(f"LOBO / RMS of Q:            {quantiles(stats['rel'])}")
    print(f"per-bed residual s [kg m-1 s-1]: {quantiles(stats['s'], '.5f')}")
    print(f"seeds with LOBO / per-bed RMSE <= 1.15 (the target): {below} of {args.seeds}")
    chosen = {c: stats["chosen"].count(c) for c in sorted(set(stats["chosen"]))}
    print("chosen: " + ", ".join(f"{c} x{n}" for c, n in chosen.items()))


if __name__ == "__main__":
    main()
