#!/usr/bin/env python3
"""The steady test of `saltation` (src/stats, drift_is_within_over) applied
after the fact to a run's timeseries.csv for several averaging windows: for
each window W and each end time t (every 20 s from 2W), the largest over mass
aloft, Q and u*,s of (|drift| + one standard error of it) / mean, fitted over
the 20 block means of [t - 2W, t). A run with run.window = W is steady at t
(momentum balance aside) when this is at most run.steady_tolerance.

Usage: python3 validation/drift-windows.py RUN/timeseries.csv [W ...]
"""
import csv
import math
import sys

KEYS = ["mass_aloft_kg_m2", "Q_kg_m_s", "u_star_s_m_s"]


def drift_over_mean(y):
    n = len(y)
    tm = 0.5 * (n - 1)
    ym = sum(y) / n
    sxy = sum((i - tm) * (v - ym) for i, v in enumerate(y))
    sxx = sum((i - tm) ** 2 for i in range(n))
    slope = sxy / sxx
    rss = sum((v - ym - slope * (i - tm)) ** 2 for i, v in enumerate(y))
    se = math.sqrt(rss / (n - 2) / sxx)
    span = n - 1
    return (abs(slope * span) + se * span) / abs(ym)


def main():
    path = sys.argv[1]
    windows = [float(w) for w in sys.argv[2:]] or [20, 30, 40, 60, 80, 100, 120]
    rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(path))]
    end = rows[-1]["t_s"]
    print(f"{path}: {end:.1f} s")
    for w in windows:
        block = w / 10.0
        cells = []
        t = 2.0 * w
        while t <= end + 1e-6:
            worst = 0.0
            for key in KEYS:
                means = []
                for b in range(20):
                    lo = t - 2.0 * w + b * block
                    vals = [r[key] for r in rows if lo <= r["t_s"] < lo + block]
                    means.append(sum(vals) / len(vals) if vals else float("nan"))
                worst = max(worst, drift_over_mean(means))
            cells.append(f"{t:.0f}:{worst:.3f}")
            t += 20.0
        print(f"  W {w:g} s  " + " ".join(cells))


if __name__ == "__main__":
    main()
