#!/usr/bin/env python3
"""The grains' vertical eddy diffusivity in suspension, measured from each
run's mean concentration profile, band by band, beside the share of the shear
stress that the LES resolves there: a test of the Reynolds analogy behind
`les.grain_subgrid_split = "flux"` (docs/model.md §5.8a).

    python3 validation/grain-diffusivity.py LABEL=RUNDIR ... \\
        [--bands Z0:Z1,Z0:Z1,...]
    (standard library only; RUNDIR holds profiles.csv, flow_profile.csv,
    timeseries.csv and scene.toml, as `saltation run` writes them)

Above the saltation layer a steady suspension of one grain size carries a net
upward mass flux only through the top (grains that leave the domain): the
grains settle at their terminal speed w_t and the turbulence lifts them with
an eddy diffusivity K, so w_t c + K dc/dz = −F_top. In a band where
c ∝ z^(−P) (the Rouse profile, P fitted by least squares on ln c against
ln z), that gives

    K / (κ z u_τ) = (w_t + F_top / c) / (κ u_τ P),

the grains' diffusivity in units of the surface layer's momentum diffusivity
(the Reynolds analogy gives 1 for fluid particles), with u_τ the root of the
total streamwise shear stress, resolved plus modelled, in the band
(flow_profile.csv). For the LES, f is the resolved share of that stress in
the band. The analogy behind the flux split says that the resolved eddies
alone give f times the diffusivity of the whole turbulence: an LES run whose
grains see the resolved wind only should have K/K_ref = f against a column
run of the same scene as the reference (the first label; the column models
all of the turbulence with the grains' own Ornstein-Uhlenbeck velocity,
grains/turbulence.rs).

Caveats, printed with the table: w_t is that of the bed's mean diameter in
still air (Schiller-Naumann drag, grains/mod.rs), so a bed with a spread of
sizes is refused; the profile is the run's window mean, and a suspension
still filling or draining carries a net flux the balance ignores, so the
trend of the mass aloft over the window is printed against w_t times the
concentration at each band's centre; in the saltation layer (the lowest
centimetres) grains hop ballistically and the balance does not hold.
"""
import argparse
import csv
import math
import sys
import tomllib

KARMAN = 0.4  # src/flow/mod.rs
NAUMANN_EXPONENT = 0.687  # src/grains/mod.rs


def terminal_velocity(scene):
    """Terminal speed [m s-1] of the bed's mean grain in still air: the fixed
    point of g tau_p(w) = w with Schiller-Naumann drag, by bisection, as
    grains::terminal_velocity."""
    fluid, bed = scene["fluid"], scene["bed"]
    d, nu, g = bed["mean_diameter"], fluid["kinematic_viscosity"], fluid["gravity"]
    stokes = 18.0 * fluid["density"] * nu / (bed["grain_density"] * d * d)
    lo, hi = 0.0, g / stokes
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        rate = stokes * (1.0 + 0.15 * (mid * d / nu) ** NAUMANN_EXPONENT)
        if g / rate > mid:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def read_csv(path, columns):
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in columns if c not in (reader.fieldnames or [])]
            if missing:
                sys.exit(f"{path}: no column {', '.join(missing)}")
            rows = [{c: float(r[c]) for c in columns} for r in reader]
    except FileNotFoundError:
        sys.exit(f"{path}: no such file (a run directory of `saltation run` holds it)")
    if not rows:
        sys.exit(f"{path}: no rows")
    return rows


class Run:
    def __init__(self, label, path):
        self.label, self.path = label, path
        try:
            with open(f"{path}/scene.toml", "rb") as f:
                scene = tomllib.load(f)
        except FileNotFoundError:
            sys.exit(f"{path}/scene.toml: no such file")
        if scene["bed"]["diameter_sd"] > 0.0:
            sys.exit(
                f"{path}: bed.diameter_sd = {scene['bed']['diameter_sd']} m; the estimate "
                "needs one grain size (bed.diameter_sd = 0), whose terminal speed it uses"
            )
        self.model = scene["flow"]["model"]
        self.w_t = terminal_velocity(scene)
        self.profile = read_csv(f"{path}/profiles.csv", ["z_m", "concentration_kg_m3"])
        self.stress = read_csv(
            f"{path}/flow_profile.csv",
            ["z_m", "resolved_stress_m2_s2", "modelled_stress_m2_s2"],
        )
        series = read_csv(
            f"{path}/timeseries.csv", ["t_s", "mass_aloft_kg_m2", "exit_flux_kg_m2_s"]
        )
        window = scene["run"]["window"]
        end = series[-1]["t_s"]
        tail = [r for r in series if r["t_s"] >= end - window]
        self.window = (tail[0]["t_s"], end)
        self.exit_flux = sum(r["exit_flux_kg_m2_s"] for r in tail) / len(tail)
        span = tail[-1]["t_s"] - tail[0]["t_s"]
        self.aloft_trend = (
            (tail[-1]["mass_aloft_kg_m2"] - tail[0]["mass_aloft_kg_m2"]) / span
            if span > 0
            else 0.0
        )

    def band(self, z0, z1):
        """(P, c at the band's geometric centre, u_tau, f, K/(kappa z u_tau))."""
        pts = [
            (math.log(r["z_m"]), math.log(r["concentration_kg_m3"]))
            for r in self.profile
            if z0 <= r["z_m"] < z1 and r["concentration_kg_m3"] > 0.0
        ]
        layers = [r for r in self.stress if z0 <= r["z_m"] < z1]
        if len(pts) < 3 or not layers:
            sys.exit(
                f"{self.path}: the band {z0}:{z1} m holds {len(pts)} concentration levels "
                f"and {len(layers)} stress levels (at least 3 and 1 needed)"
            )
        mx = sum(p[0] for p in pts) / len(pts)
        my = sum(p[1] for p in pts) / len(pts)
        slope = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
        rouse = -slope
        centre = 0.5 * (math.log(z0) + math.log(z1))
        c_centre = math.exp(my + slope * (centre - mx))
        resolved = sum(r["resolved_stress_m2_s2"] for r in layers) / len(layers)
        total = resolved + sum(r["modelled_stress_m2_s2"] for r in layers) / len(layers)
        u_tau = math.sqrt(total)
        share = resolved / total
        k_ratio = (self.w_t + self.exit_flux / c_centre) / (KARMAN * u_tau * rouse)
        return rouse, c_centre, u_tau, share, k_ratio


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUNDIR")
    ap.add_argument(
        "--bands",
        default="0.02:0.04,0.04:0.08,0.08:0.15,0.15:0.3",
        help="height bands [m], Z0:Z1 separated by commas (default %(default)s)",
    )
    args = ap.parse_args()
    runs = []
    for item in args.runs:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            sys.exit(f"{item}: expected LABEL=RUNDIR")
        runs.append(Run(label, path))
    bands = []
    for text in args.bands.split(","):
        try:
            z0, z1 = (float(v) for v in text.split(":"))
        except ValueError:
            sys.exit(f"--bands: {text!r} is not Z0:Z1 (heights in metres)")
        if not (0.0 < z0 < z1):
            sys.exit(f"--bands: {text!r} needs 0 < Z0 < Z1")
        bands.append((z0, z1))

    for r in runs:
        print(
            f"{r.label}: {r.path} ({r.model}), w_t {r.w_t:.4f} m/s, window "
            f"{r.window[0]:.1f}-{r.window[1]:.1f} s, exit flux {r.exit_flux:.2e} kg m-2 s-1, "
            f"trend of the mass aloft {r.aloft_trend:+.2e} kg m-2 s-1"
        )
    ref = runs[0]
    print(
        f"\nK/(kz u_tau): the grains' diffusivity over the surface layer's; "
        f"K/K_ref: over {ref.label}'s in the same band; f: the resolved share of the stress; "
        f"trend/(w_t c): the mass aloft's trend over the settling flux at the band's centre\n"
    )
    head = f"{'band [m]':>11} {'run':>10} {'P':>6} {'u_tau':>7} {'f':>5} {'K/(kz u_tau)':>13} {'K/K_ref':>8} {'trend/(w_t c)':>14}"
    print(head)
    print("-" * len(head))
    for z0, z1 in bands:
        _, _, ref_u_tau, _, ref_k = ref.band(z0, z1)
        for r in runs:
            rouse, c, u_tau, share, k = r.band(z0, z1)
            trend = r.aloft_trend / (r.w_t * c)
            print(
                f"{z0:5.2f}-{z1:<5.2f} {r.label:>10} {rouse:6.2f} {u_tau:7.3f} {share:5.2f} "
                f"{k:13.2f} {k * u_tau / (ref_k * ref_u_tau):8.2f} {trend:+14.2f}"
            )
        print()


if __name__ == "__main__":
    main()
