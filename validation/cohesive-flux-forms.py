#!/usr/bin/env python3
"""Compare three flux coefficients of Durán's law across the beds of sweep tables.

    python3 validation/cohesive-flux-forms.py TABLE.csv [TABLE.csv ...]
    (needs numpy and scipy: pip install numpy scipy)

For each table, fits Durán, Claudin & Andreotti's (2011) law
Q = C' (rho_a/g) u*,it (u*^2 - u*,it^2) jointly to Q (weights 1/Q_sd^2), with the
threshold of `saltation parameterise` (Bagnold scaling, sorting and bond factors,
optionally Shao & Lu's small-grain term), and the flux coefficient C' as
  none:  C
  lin:   C (1 + e x)
  sqrt:  C (1 + e sqrt(x))      (the product's `_cohesive` candidates)
  root:  C sqrt(1 + e x)
with x = phi / (rho_p g d^4), and prints the fit RMSE, the leave-one-bed-out
RMSE of Q (and % of the RMS of Q), the constants and each fold's RMSE.

A prototype, used to choose the form (docs/model.md §7.7): unlike the product
it does not fix c or e at 0 when a fold puts them below 0, so its sqrt numbers
differ slightly from `saltation parameterise`'s.
"""
import csv
import sys

import numpy as np
from scipy.optimize import least_squares

RHO_P = 918.4  # kg m-3, the scene's ice density
G = 9.81  # m s-2
FORMS = ["none", "lin", "sqrt", "root"]


def load(path):
    rows = list(csv.DictReader(open(path)))
    cols = ["forcing.u_star", "bed.mean_diameter", "bed.diameter_sd",
            "bed.cohesion_energy", "fluid.density", "Q_kg_m_s", "Q_sd_kg_m_s"]
    return np.array([[float(r[c]) for c in cols] for r in rows])


def flux(k, x_rows, form):
    u, d, sd, phi, rho_a = (x_rows[:, i] for i in range(5))
    a, b, c, coef, gamma, e = k
    scale = np.sqrt((RHO_P - rho_a) / rho_a * G * d + gamma / (rho_a * d))
    x = phi / (RHO_P * G * d**4)
    ut = a * scale * (1 + b * sd / d) * np.sqrt(np.maximum(1 + c * x, 1e-12))
    raise_by = {
        "none": 1.0,
        "lin": 1 + e * x,
        "sqrt": 1 + e * np.sqrt(x),
        "root": np.sqrt(np.maximum(1 + e * x, 1e-12)),
    }[form]
    q = coef * raise_by * rho_a / G * ut * (u * u - ut * ut)
    return np.where(u > ut, q, 0.0)


def fit(x_rows, form, shao_lu):
    w = 1 / x_rows[:, 6]

    def constants(p):
        return [p[0], p[1], p[2], p[3], p[4] if shao_lu else 0.0,
                p[5] if form != "none" else 0.0]

    def residual(p):
        return (flux(constants(p), x_rows, form) - x_rows[:, 5]) * w

    start = [0.135, 0.4, 0.002, 5.0, 3e-4, 0.0]
    scale = [0.1, 0.3, 0.002, 1, 1e-4, 0.001]
    return constants(least_squares(residual, start, x_scale=scale).x)


def main(paths):
    for path in paths:
        x_rows = load(path)
        keys = [tuple(r[1:5]) for r in x_rows]
        beds = list(dict.fromkeys(keys))
        rms_q = np.sqrt(np.mean(x_rows[:, 5] ** 2))
        print(f"{path}: {len(x_rows)} rows, {len(beds)} beds")
        for shao_lu in (False, True):
            for form in FORMS:
                k = fit(x_rows, form, shao_lu)
                rmse = np.sqrt(np.mean((flux(k, x_rows, form) - x_rows[:, 5]) ** 2))
                errors, folds = [], []
                for bed in beds:
                    out = np.array([key == bed for key in keys])
                    kf = fit(x_rows[~out], form, shao_lu)
                    r = flux(kf, x_rows[out], form) - x_rows[out, 5]
                    errors.extend(r)
                    folds.append(np.sqrt(np.mean(r**2)))
                lobo = np.sqrt(np.mean(np.array(errors) ** 2))
                print(f"  {'shao_lu' if shao_lu else 'corrected':9} {form:4} fit {rmse:.5f} "
                      f"LOBO {lobo:.5f} ({100 * lobo / rms_q:.1f} %) "
                      f"A b c C gamma e = {np.round(k, 5)} folds {np.round(folds, 4)}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
