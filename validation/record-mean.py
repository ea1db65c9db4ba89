#!/usr/bin/env python3
"""Means of a run's record from T0 to T1, with batch-means standard errors:
for a run directory, the counterpart of `saltation merge --window T0` for a
sweep's cases (which counts correlation by the autocorrelation time instead).

    python3 validation/record-mean.py RUN/timeseries.csv [--from T0 ...] [--to T1] [--batch B]
    (standard library only; defaults: T0 = 0, T1 = the record's end, B = 30 s)

For each T0: the mean of Q, u*,s, u*,log and mass aloft over the samples with
T0 <= t < T1 (so that records of different lengths compare over one window), and the standard error of each mean by batch means (Flyvbjerg &
Petersen 1989): the samples are cut into consecutive blocks of B seconds (the
last, shorter one dropped), and the standard error is the sample standard
deviation of the block means over the square root of their number. B must
exceed the series' correlation time for the error to be unbiased; on the
laptop LES, 30-80 s blocks hold the slow swing's correlation (docs/model.md
§7.1). At least 4 blocks are needed.
"""
import argparse
import csv
import math
import sys

KEYS = [("Q_kg_m_s", "Q [kg m-1 s-1]"), ("u_star_s_m_s", "u*,s [m s-1]"),
        ("u_star_log_m_s", "u*,log [m s-1]"), ("mass_aloft_kg_m2", "mass aloft [kg m-2]")]


def batch_mean(times, values, t0, batch):
    """(mean, standard error, number of blocks) of values at times >= t0."""
    sel = [(t, v) for t, v in zip(times, values) if t >= t0]
    if not sel:
        return None
    start = sel[0][0]
    blocks = {}
    for t, v in sel:
        blocks.setdefault(int((t - start) // batch), []).append(v)
    n_full = int((sel[-1][0] - start) // batch)
    means = [sum(blocks[k]) / len(blocks[k]) for k in range(n_full) if k in blocks]
    if len(means) < 4:
        return None
    mean = sum(v for _, v in sel) / len(sel)
    m = sum(means) / len(means)
    sd = math.sqrt(sum((x - m) ** 2 for x in means) / (len(means) - 1))
    return mean, sd / math.sqrt(len(means)), len(means)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("timeseries")
    ap.add_argument("--from", dest="starts", type=float, action="append",
                    help="start of the window, seconds after erosion (repeatable; default 0)")
    ap.add_argument("--to", type=float, default=math.inf,
                    help="end of the window, seconds after erosion (default: the record's end)")
    ap.add_argument("--batch", type=float, default=30.0, help="block length [s] (default 30)")
    args = ap.parse_args()
    if not (args.batch > 0.0):
        sys.exit(f"--batch {args.batch}: must be > 0")
    with open(args.timeseries, newline="") as f:
        reader = csv.DictReader(f)
        missing = [k for k, _ in KEYS + [("t_s", "")] if k not in (reader.fieldnames or [])]
        if missing:
            sys.exit(f"{args.timeseries}: no column {', '.join(missing)}")
        rows = [r for r in reader if float(r["t_s"]) < args.to]
    if not rows:
        sys.exit(f"{args.timeseries}: no sample before --to {args.to:g}")
    times = [float(r["t_s"]) for r in rows]
    print(f"{args.timeseries}: {len(rows)} samples, t = {times[0]:.1f}-{times[-1]:.1f} s; "
          f"blocks of {args.batch:g} s")
    for t0 in args.starts or [0.0]:
        parts = []
        for key, label in KEYS:
            r = batch_mean(times, [float(x[key]) for x in rows], t0, args.batch)
            if r is None:
                sys.exit(f"--from {t0:g}: fewer than 4 blocks of {args.batch:g} s after it")
            mean, se, n = r
            parts.append(f"{label} {mean:.5g} +- {se:.2g} ({100 * se / abs(mean):.1f} %)")
        print(f"from {t0:g} s ({n} blocks): " + "; ".join(parts))


if __name__ == "__main__":
    main()
