#!/usr/bin/env python3
"""The LES resolution study as one table: for each level's record, the means
of Q, u*,s and u*,log over a common window, each with batch-means standard
errors, and each level's change from the level before with its error.

    python3 validation/resolution-table.py LABEL=TIMESERIES.csv ... \\
        [--window T0:T1 ...] [--batch B ...]
    (standard library only; defaults: one window over the common record,
    blocks of 30, 60 and 100 s)

The levels are given coarse to fine. A window is in seconds after erosion;
T1 may be left out (`--window 75:`) for the end of the shortest record, so
that every level is averaged over the same span of its own record. The
standard error is that of validation/record-mean.py (Flyvbjerg & Petersen
1989): block means of B seconds, their standard deviation over the square
root of their number. It is printed for each block length, because it is
trustworthy only once it stops growing with B (the plateau of Flyvbjerg &
Petersen): the laptop LES's Q swings with a period of about 130 s, so short
blocks hold correlated halves of one swing and understate the error. The
change between levels takes the larger (longest-block) error of each, as
independent records (each level is its own run): se(r)/r is the root sum of
squares of the two relative errors. Beside the block errors, Q gets the
error that `saltation merge --window auto` would give (docs/model.md §7.5a:
Sokal's integrated autocorrelation time with the window W >= 5 tau,
`stats::record::autocorrelation_time`), on 0.5 s means of the samples as a
sweep's series stores them; marked * where Sokal's window did not close.
"""
import argparse
import csv
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from importlib import import_module  # noqa: E402

batch_mean = import_module("record-mean").batch_mean

KEYS = [("Q_kg_m_s", "Q [kg m-1 s-1]", 5), ("u_star_s_m_s", "u*,s [m s-1]", 4),
        ("u_star_log_m_s", "u*,log [m s-1]", 4)]


def read(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [k for k, _, _ in KEYS + [("t_s", "", 0)] if k not in (reader.fieldnames or [])]
        if missing:
            sys.exit(f"{path}: no column {', '.join(missing)}")
        rows = list(reader)
    if not rows:
        sys.exit(f"{path}: no samples")
    times = [float(r["t_s"]) for r in rows]
    return times, {k: [float(r[k]) for r in rows] for k, _, _ in KEYS}


def parse_window(text, end, spacing):
    try:
        a, b = text.split(":")
        t0 = float(a) if a else 0.0
        t1 = float(b) if b else end
    except ValueError:
        sys.exit(f"--window {text}: expected T0:T1 in seconds (T1 may be empty: the common end)")
    # A record's last sample falls a little short of its nominal end.
    if not (0.0 <= t0 < t1 <= end + spacing):
        sys.exit(f"--window {text}: needs 0 <= T0 < T1 <= {end:.1f} s (the shortest record's end)")
    return t0, t1


SERIES_INTERVAL = 0.5  # s, a sweep's stored series (merge reads these)
SOKAL_WINDOW = 5.0


def sokal_se(times, values, t0):
    """(standard error, closed) of the mean by Sokal's autocorrelation time,
    as stats::record does, on SERIES_INTERVAL means of the samples."""
    bins = {}
    for t, v in zip(times, values):
        bins.setdefault(int((t - t0) // SERIES_INTERVAL), []).append(v)
    x = [sum(b) / len(b) for _, b in sorted(bins.items())]
    n = len(x)
    if n < 4:
        return None
    mean = sum(x) / n
    c0 = sum((v - mean) ** 2 for v in x) / n
    if c0 == 0.0:
        return 0.0, True
    tau, closed = 0.5, False
    for lag in range(1, n // 2):
        tau += sum((x[i] - mean) * (x[i + lag] - mean) for i in range(n - lag)) / n / c0
        if lag >= SOKAL_WINDOW * tau:
            closed = True
            break
    tau = max(tau, 0.5)
    sd = math.sqrt(sum((v - mean) ** 2 for v in x) / (n - 1))
    return sd * math.sqrt(2.0 * tau / n), closed


def in_window(times, values, t0, t1):
    """The samples with t0 <= t < t1, as (times, values)."""
    sel = [(t, v) for t, v in zip(times, values) if t0 <= t < t1]
    return [t for t, _ in sel], [v for _, v in sel]


def window_stats(times, values, t0, t1, batches):
    ts, vs = in_window(times, values, t0, t1)
    return sum(vs) / len(vs), [batch_mean(ts, vs, t0, b) for b in batches]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("levels", nargs="+", metavar="LABEL=TIMESERIES.csv")
    ap.add_argument("--window", action="append", help="T0:T1 in seconds after erosion (repeatable)")
    ap.add_argument("--batch", type=float, action="append",
                    help="block length [s] (repeatable; default 30, 60, 100)")
    args = ap.parse_args()
    batches = args.batch or [30.0, 60.0, 100.0]
    if any(not (b > 0.0) for b in batches):
        sys.exit(f"--batch {batches}: every block length must be > 0")
    levels = []
    for item in args.levels:
        if "=" not in item:
            sys.exit(f"{item}: expected LABEL=TIMESERIES.csv")
        label, path = item.split("=", 1)
        if not os.path.isfile(path):
            sys.exit(f"{path}: no such file (level {label})")
        levels.append((label, path, *read(path)))
    end = min(times[-1] for _, _, times, _ in levels)
    spacing = max(times[-1] - times[-2] for _, _, times, _ in levels if len(times) > 1)
    for label, path, times, _ in levels:
        print(f"{label}: {path}, {len(times)} samples, t = {times[0]:.1f}-{times[-1]:.1f} s")
    for w in args.window or [f"0:{end}"]:
        t0, t1 = parse_window(w, end, spacing)
        print(f"\n### window {t0:g}-{t1:g} s, blocks of {', '.join(f'{b:g}' for b in batches)} s\n")
        print("| level | " + " | ".join(
            f"{name} ± se ({'/'.join(f'{b:g}' for b in batches)} s)" for _, name, _ in KEYS)
            + " | se(Q), autocorrelation | ΔQ from the level before |")
        print("|---" * (len(KEYS) + 3) + "|")
        before = None
        for label, _, times, series in levels:
            cells = []
            q = None
            for key, _, digits in KEYS:
                mean, errs = window_stats(times, series[key], t0, t1, batches)
                se = "/".join("–" if e is None else f"{e[1]:.2g}" for e in errs)
                cells.append(f"{mean:.{digits}g} ± {se}")
                if key == "Q_kg_m_s":
                    known = [e[1] for e in errs if e is not None]
                    q = (mean, max(known) if known else math.nan)
            r = sokal_se(*in_window(times, series["Q_kg_m_s"], t0, t1), t0)
            cells.append("–" if r is None else f"{r[0]:.2g}{'' if r[1] else '*'}")
            if before is None:
                change = "–"
            else:
                r = q[0] / before[0]
                rel = math.hypot(q[1] / q[0], before[1] / before[0])
                change = f"{100 * (r - 1):+.1f} ± {100 * r * rel:.1f} %"
            before = q
            print(f"| {label} | " + " | ".join(cells) + f" | {change} |")


if __name__ == "__main__":
    main()
