#!/usr/bin/env python3
"""How much simulated time an LES case needs for a given standard error of Q,
measured on tables re-averaged by `saltation merge --window auto`.

    python3 validation/time-to-solution.py [--target 0.05] TABLE.csv [TABLE.csv ...]
    (standard library only)

For each row: the spin-up the automatic window left out (`window_start_s`),
the window's length T (`simulated_s` - `window_start_s`), the relative
standard error of mean Q over it (`Q_se_kg_m_s` / `Q_kg_m_s`, by batch means,
docs/model.md §6), and the window that reaches the target standard error,
T_target = T (se/Q / target)^2: a standard error falls as 1/sqrt(T) once the
window is many integral time scales long. Spin-up plus T_target is the record
that case needs. Printed per u* and over all rows (median, range). Wall
times are not used: the table's cases shared the cores unevenly.
"""
import argparse
import csv
import statistics
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+")
    ap.add_argument("--target", type=float, default=0.05,
                    help="relative standard error of Q to reach (default 0.05)")
    args = ap.parse_args()
    if not (0.0 < args.target < 1.0):
        sys.exit(f"--target {args.target}: must lie in (0, 1)")
    cases = []
    for table in args.tables:
        with open(table, newline="") as f:
            reader = csv.DictReader(f)
            need = ["forcing.u_star", "Q_kg_m_s", "Q_se_kg_m_s", "simulated_s", "window_start_s"]
            missing = [c for c in need if c not in (reader.fieldnames or [])]
            if missing:
                sys.exit(f"{table}: no column {', '.join(missing)} (re-average it with "
                         f"`saltation merge DIR --out DIR2 --partial --window auto`)")
            for row in reader:
                q, se = float(row["Q_kg_m_s"]), float(row["Q_se_kg_m_s"])
                start = float(row["window_start_s"])
                window = float(row["simulated_s"]) - start
                if not (q > 0.0 and se > 0.0 and window > 0.0):
                    continue
                needed = window * (se / q / args.target) ** 2
                cases.append((float(row["forcing.u_star"]), se / q, start, needed))
    if not cases:
        sys.exit("no row with Q > 0, Q_se > 0 and a window")

    def line(label, rows):
        spin = [r[2] for r in rows]
        need = [r[3] for r in rows]
        total = [r[2] + r[3] for r in rows]
        return (f"{label}: {len(rows):2d} case(s); se/Q {100 * statistics.median([r[1] for r in rows]):.1f} % "
                f"(median); spin-up {statistics.median(spin):4.0f} s ({min(spin):.0f}-{max(spin):.0f}); "
                f"window for {100 * args.target:.0f} % {statistics.median(need):4.0f} s "
                f"({min(need):.0f}-{max(need):.0f}); record {statistics.median(total):4.0f} s "
                f"({min(total):.0f}-{max(total):.0f})")

    for u in sorted({c[0] for c in cases}):
        print(line(f"u* = {u:.2f} m/s", [c for c in cases if abs(c[0] - u) < 1e-9]))
    print(line("all         ", cases))


if __name__ == "__main__":
    main()
