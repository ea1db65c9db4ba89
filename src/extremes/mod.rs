//! Stability at the extremes: a matrix of scenes at the edges of the parameter
//! space (weak and strong winds, tiny and large grains, wide size spreads,
//! strong cohesion, coarse and fine steps, both integrators, both column
//! schemes, LES grids). Each must end with finite, physically bounded outputs,
//! or, where the numerics cannot hold (forward Euler far above its stability
//! limit), stop with a diagnosis that says so.
//!
//! Bounded is not enough: a run can end finite and wrong (a coupling that flips
//! the wind every step once gave u*,eq = 0 with Q at 3.4× its converged value).
//! So the quasi-steady column's cases must also carry the imposed stress to the
//! bed (ρ_f⟨u*,s²⟩ + τ_grains = ρ_f u*², docs/model.md §7.5), and a case that
//! changes only the numerics (step, integrator, grid, parcel mass) is compared
//! with a converged reference case of the same physics in the matrix.

use crate::io::{csv_text, num, write_atomic, IoError};
use crate::scene::{ColumnScheme, FlowModel, Scene};
use crate::sim::driver::resolve_model;
use crate::sim::{run_scene, SimError, Summary};
use rayon::prelude::*;
use std::path::Path;

/// What a case must do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Finish with bounded outputs.
    Bounded,
    /// Stop with an instability diagnosis (never NaN output).
    Diagnosis,
}

/// A converged case of the same physics that a case must agree with.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Name of the reference case in the matrix.
    pub case: String,
    /// Accepted relative difference of Q and of u*,eq.
    pub tolerance: f64,
}

/// One extreme scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtremeCase {
    pub name: String,
    pub overrides: Vec<String>,
    pub expect: Expect,
    pub reference: Option<Reference>,
}

/// Accepted relative residual of the bed momentum balance of a short
/// quasi-steady column case. Its window (1 s, from 2 s after erosion) still
/// holds part of the spin-up, when the grains aloft gain momentum; over the
/// matrix the residual is at most 9 % (measured with `saltation check-extremes`).
pub const BALANCE_TOLERANCE: f64 = 0.2;

/// Accepted relative difference from the converged reference for a case that
/// changes only the numerics within their accurate range: the windows of
/// 1 s differ by their noise (Q_sd/Q ≈ 5–10 %) and by at most 9 % between
/// the coarsest and the finest grid (measured).
pub const NUMERICS_TOLERANCE: f64 = 0.2;

/// Short runs: every case must show its behaviour within a few seconds.
const SHORT: &[&str] = &[
    "run.window=1",
    "run.duration=3",
    "numerics.parcel_mass=1e-3",
    "output.sample_interval=0.01",
];

fn case(name: &str, extra: &[&str], expect: Expect) -> ExtremeCase {
    let mut overrides: Vec<String> = SHORT.iter().map(|s| s.to_string()).collect();
    overrides.extend(extra.iter().map(|s| s.to_string()));
    ExtremeCase {
        name: name.to_string(),
        overrides,
        expect,
        reference: None,
    }
}

impl ExtremeCase {
    fn against(mut self, reference: &str, tolerance: f64) -> ExtremeCase {
        self.reference = Some(Reference {
            case: reference.to_string(),
            tolerance,
        });
        self
    }
}

/// Accepted relative difference from the converged reference for the default
/// step on a 50 µm bed, dt/τ_p = 0.26, just past the accurate range (the run
/// warns): Q is biased by +14 % there (4 s windows against dt/τ_p = 0.033, see
/// [`crate::sim::COARSE_STEP_RATIO`]), and a 1 s window adds up to about 10 %.
/// It was inside [`NUMERICS_TOLERANCE`] only while the grain step handed the
/// air the whole last step of an impacting grain, an error that offset part
/// of the bias.
pub const DEFAULT_STEP_50UM_TOLERANCE: f64 = 0.3;

/// Accepted relative difference from the converged reference for a step far
/// beyond the accurate one (dt/τ_p ≈ 1.3, where Q is biased by +62 % in 4 s
/// windows, measured; +66 % in the matrix's 1 s window).
pub const COARSE_STEP_TOLERANCE: f64 = 0.8;

/// The reference of the default bed at the default step.
pub const DEFAULT_CASE: &str = "default scene";
/// The converged reference of the 50 µm bed (a quarter of the default step).
pub const FINE_50UM_CASE: &str = "d=50um dt=5e-4";

/// The full matrix: column cases, then LES cases on coarse and fine grids.
pub fn matrix() -> Vec<ExtremeCase> {
    use Expect::*;
    let numerics = NUMERICS_TOLERANCE;
    let mut m = vec![
        case(DEFAULT_CASE, &[], Bounded),
        case(
            FINE_50UM_CASE,
            &[
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
                "numerics.dt=5e-4",
            ],
            Bounded,
        ),
        case(
            "u*=0.15 (just above u*,ft)",
            &["forcing.u_star=0.15"],
            Bounded,
        ),
        case("u*=0.2", &["forcing.u_star=0.2"], Bounded),
        case("u*=1.0", &["forcing.u_star=1.0"], Bounded),
        case(
            "u*=1.5",
            &["forcing.u_star=1.5", "numerics.parcel_mass=4e-3"],
            Bounded,
        ),
        case("u*=0.1 (below u*,ft)", &["forcing.u_star=0.1"], Bounded),
        case(
            "d=50um",
            &["bed.mean_diameter=50e-6", "bed.min_diameter=10e-6"],
            Bounded,
        )
        .against(FINE_50UM_CASE, DEFAULT_STEP_50UM_TOLERANCE),
        case(
            "d=50um u*=1.2",
            &[
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
                "forcing.u_star=1.2",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case("d=1mm", &["bed.mean_diameter=1e-3"], Bounded),
        case(
            "d=1mm u*=0.25",
            &["bed.mean_diameter=1e-3", "forcing.u_star=0.25"],
            Bounded,
        ),
        case(
            "d=1mm u*=1.5",
            &[
                "bed.mean_diameter=1e-3",
                "forcing.u_star=1.5",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case("sd=300um", &["bed.diameter_sd=300e-6"], Bounded),
        case(
            "sd=150um d=100um (the largest accepted spread)",
            &[
                "bed.mean_diameter=100e-6",
                "bed.diameter_sd=150e-6",
                "bed.min_diameter=20e-6",
            ],
            Bounded,
        ),
        case(
            "sd=100um u*=1.2",
            &[
                "bed.diameter_sd=100e-6",
                "forcing.u_star=1.2",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case("sand", &["bed.material=sand"], Bounded),
        case(
            "sand u*=1.0",
            &[
                "bed.material=sand",
                "forcing.u_star=1.0",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case("phi=1e-8", &["bed.cohesion_energy=1e-8"], Bounded),
        case(
            "phi=1e-8 u*=0.3",
            &["bed.cohesion_energy=1e-8", "forcing.u_star=0.3"],
            Bounded,
        ),
        case(
            "phi=1e-8 u*=1.2",
            &[
                "bed.cohesion_energy=1e-8",
                "forcing.u_star=1.2",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case(
            "phi=5e-9 sd=100um",
            &["bed.cohesion_energy=5e-9", "bed.diameter_sd=100e-6"],
            Bounded,
        ),
        case("dt=1e-5", &["numerics.dt=1e-5"], Bounded).against(DEFAULT_CASE, numerics),
        case("dt=1e-4", &["numerics.dt=1e-4"], Bounded).against(DEFAULT_CASE, numerics),
        case(
            "dt=1e-2",
            &["numerics.dt=1e-2", "output.sample_interval=0.02"],
            Bounded,
        )
        .against(DEFAULT_CASE, numerics),
        case(
            "dt=1e-2 d=50um",
            &[
                "numerics.dt=1e-2",
                "output.sample_interval=0.02",
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
            ],
            Bounded,
        )
        // dt = 1.3 τ_p of the mean grain, far beyond the accurate step (the run
        // warns, `sim::coarse_step_warning`): Q is biased by +62 %. The
        // reference guards against what this case once hid, a coupling that
        // flipped the wind every step (u*,eq = 0, Q at 3.4×).
        .against(FINE_50UM_CASE, COARSE_STEP_TOLERANCE),
        case(
            "euler dt=1e-4",
            &["numerics.integrator=euler", "numerics.dt=1e-4"],
            Bounded,
        )
        .against(DEFAULT_CASE, numerics),
        case(
            "euler dt=1e-2 d=50um",
            &[
                "numerics.integrator=euler",
                "numerics.dt=1e-2",
                "output.sample_interval=0.02",
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
            ],
            Diagnosis,
        ),
        case(
            "coarse grid nz=16",
            &["column.nz=16", "column.first_cell=5e-3"],
            Bounded,
        )
        .against(DEFAULT_CASE, numerics),
        case(
            "fine grid nz=400",
            &["column.nz=400", "column.first_cell=2e-4"],
            Bounded,
        )
        .against(DEFAULT_CASE, numerics),
        case("transient scheme", &["column.scheme=transient"], Bounded),
        case(
            "transient u*=1.2",
            &[
                "column.scheme=transient",
                "forcing.u_star=1.2",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case("turbulence on", &["flow.turbulence=on"], Bounded),
        case(
            "turbulence on d=50um u*=1.0",
            &[
                "flow.turbulence=on",
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
                "forcing.u_star=1.0",
                "numerics.parcel_mass=4e-3",
            ],
            Bounded,
        ),
        case(
            "mixing length capped",
            &["column.max_mixing_length=0.05"],
            Bounded,
        ),
        case("small parcels", &["numerics.parcel_mass=5e-5"], Bounded)
            .against(DEFAULT_CASE, numerics),
        case(
            "shallow domain lz=0.5",
            &["domain.lz=0.5", "column.nz=48"],
            Bounded,
        ),
    ];
    // LES cases: short runs on coarse grids (a fine-step one on a finer grid).
    let les = |extra: &[&'static str]| -> Vec<&'static str> {
        // No precursor: these test the solver at its extremes, not the start.
        let mut o = vec![
            "flow.model=les",
            "les.precursor=none",
            "run.duration=1",
            "run.window=0.5",
        ];
        o.extend_from_slice(extra);
        o
    };
    m.push(case(
        "les coarse 16x16x24",
        &les(&["les.nx=16", "les.ny=16", "les.nz=24"]),
        Bounded,
    ));
    m.push(case(
        "les fine dt 32x32x48",
        &les(&[
            "les.nx=32",
            "les.ny=32",
            "les.nz=48",
            "run.duration=0.5",
            "run.window=0.25",
            "numerics.dt=2e-4",
            "output.sample_interval=0.01",
        ]),
        Bounded,
    ));
    m.push(case(
        "les u*=1.0",
        &les(&[
            "les.nx=16",
            "les.ny=16",
            "les.nz=24",
            "forcing.u_star=1.0",
            "numerics.parcel_mass=4e-3",
        ]),
        Bounded,
    ));
    m
}

/// What happened to a case, and whether that is what it had to do.
#[derive(Debug, Clone)]
pub struct Verdict {
    pub case: ExtremeCase,
    pub pass: bool,
    pub summary: Option<Summary>,
    /// Why it failed, or the diagnosis it stopped with.
    pub note: String,
    /// (ρ_f⟨u*,s²⟩ + τ_grains − ρ_f u*²)/(ρ_f u*²) over the window, where the
    /// balance is required (the quasi-steady column).
    pub momentum_residual: Option<f64>,
    /// Relative differences of Q and u*,eq from the reference case.
    pub reference_difference: Option<[f64; 2]>,
}

impl Verdict {
    fn fail(&mut self, why: String) {
        if self.pass {
            self.pass = false;
            self.note = why;
        }
    }
}

/// Relative residual of the bed momentum balance of a finished run:
/// (ρ_f(⟨u*,s⟩² + sd²) + τ_grains − ρ_f u*²)/(ρ_f u*²); the window's ⟨u*,s²⟩
/// is rebuilt from the mean and standard deviation of u*,s.
pub fn momentum_residual(scene: &Scene, s: &Summary) -> f64 {
    let rho = scene.fluid.density;
    let carried = rho * (s.u_star_eq.powi(2) + s.u_star_eq_sd.powi(2)) + s.grain_stress_bed;
    let imposed = rho * s.u_star * s.u_star;
    (carried - imposed) / imposed
}

/// Whether the bed momentum balance must close in a short run of `scene`: in
/// the quasi-steady column the wind follows the grain load at once, so the
/// air above the saltation layer holds no momentum in transit (the transient
/// column and the LES decelerate for minutes).
fn balance_required(scene: &Scene) -> bool {
    resolve_model(scene) == FlowModel::Column && scene.column.scheme == ColumnScheme::QuasiSteady
}

/// Physical bounds of a finished run: finite, Q ≥ 0, mass aloft ≥ 0,
/// u*,eq ≤ u*, mass conserved. Returns the first violation.
pub fn violation(s: &Summary) -> Option<String> {
    for (name, v) in [
        ("Q", s.q),
        ("Q_sd", s.q_sd),
        ("u_star_eq", s.u_star_eq),
        ("u_star_eq_sd", s.u_star_eq_sd),
        ("mass_aloft", s.mass_aloft),
        ("z95_m", s.z95_m),
    ] {
        if !v.is_finite() {
            return Some(format!("{name} = {v}"));
        }
        if v < 0.0 {
            return Some(format!("{name} = {v} < 0"));
        }
    }
    if s.u_star_eq > s.u_star * (1.0 + 1e-6) {
        return Some(format!("u*,eq = {} above u* = {}", s.u_star_eq, s.u_star));
    }
    if s.mass_budget_residual.abs() > 1e-10 {
        return Some(format!(
            "mass budget residual {:.3e}",
            s.mass_budget_residual
        ));
    }
    None
}

/// Run one case and judge it.
pub fn check(case: &ExtremeCase) -> Verdict {
    let scene = match Scene::default().with_overrides(&case.overrides) {
        Ok(s) => s,
        Err(e) => {
            return Verdict {
                case: case.clone(),
                pass: false,
                summary: None,
                note: format!("scene rejected: {e}"),
                momentum_residual: None,
                reference_difference: None,
            }
        }
    };
    let verdict = |pass: bool, note: String, summary: Option<Summary>| Verdict {
        case: case.clone(),
        pass,
        note,
        summary,
        momentum_residual: None,
        reference_difference: None,
    };
    match (run_scene(&scene, &mut |_| {}), case.expect) {
        (Ok(out), Expect::Bounded) => {
            let bound = violation(&out.summary);
            let mut v = verdict(true, String::new(), None);
            if let Some(why) = bound {
                v.fail(why);
            }
            if balance_required(&scene) {
                let r = momentum_residual(&scene, &out.summary);
                v.momentum_residual = Some(r);
                // A NaN residual fails too.
                if r.is_nan() || r.abs() > BALANCE_TOLERANCE {
                    v.fail(format!(
                        "bed momentum balance off by {:+.1} % (accepted: {} %): the air and the grains do not carry the imposed stress",
                        100.0 * r,
                        100.0 * BALANCE_TOLERANCE
                    ));
                }
            }
            v.summary = Some(out.summary);
            v
        }
        (Ok(out), Expect::Diagnosis) => verdict(
            false,
            "expected an instability diagnosis, the run finished".into(),
            Some(out.summary),
        ),
        (Err(e), Expect::Diagnosis) => verdict(
            matches!(e, SimError::UnstableGrains { .. } | SimError::Flow(_)),
            e.to_string(),
            None,
        ),
        (Err(e), Expect::Bounded) => verdict(false, e.to_string(), None),
    }
}

/// Run `cases` (in parallel, one case per task) together with the reference
/// cases they name from the full matrix, and judge every case, including its
/// agreement with its reference. Verdicts come back in the order of `cases`.
pub fn check_all(cases: &[ExtremeCase]) -> Vec<Verdict> {
    let all = matrix();
    let mut to_run: Vec<ExtremeCase> = cases.to_vec();
    for c in cases {
        if let Some(r) = &c.reference {
            if !to_run.iter().any(|x| x.name == r.case) {
                if let Some(found) = all.iter().find(|x| x.name == r.case) {
                    to_run.push(found.clone());
                }
            }
        }
    }
    let mut verdicts: Vec<Verdict> = to_run.par_iter().with_max_len(1).map(check).collect();
    let finished: Vec<(String, Option<Summary>)> = verdicts
        .iter()
        .map(|v| (v.case.name.clone(), v.summary.clone()))
        .collect();
    for v in verdicts.iter_mut() {
        let Some(r) = v.case.reference.clone() else {
            continue;
        };
        let Some(s) = v.summary.clone() else {
            continue;
        };
        let reference = finished.iter().find(|(n, _)| *n == r.case);
        match reference {
            Some((_, Some(rs))) => {
                let rel = |a: f64, b: f64| {
                    if b > 0.0 {
                        a / b - 1.0
                    } else if a == b {
                        0.0
                    } else {
                        f64::NAN
                    }
                };
                let d = [rel(s.q, rs.q), rel(s.u_star_eq, rs.u_star_eq)];
                v.reference_difference = Some(d);
                if d.iter().any(|x| x.is_nan() || x.abs() > r.tolerance) {
                    v.fail(format!(
                        "off its converged reference \"{}\" by {:+.1} % in Q and {:+.1} % in u*,eq (accepted: {} %)",
                        r.case,
                        100.0 * d[0],
                        100.0 * d[1],
                        100.0 * r.tolerance
                    ));
                }
            }
            Some((_, None)) => v.fail(format!("its reference \"{}\" did not finish", r.case)),
            None => v.fail(format!("no reference case \"{}\" in the matrix", r.case)),
        }
    }
    verdicts.truncate(cases.len());
    verdicts
}
/// Write the extremes matrix summary `table.csv`.
pub fn write_table(dir: &Path, verdicts: &[Verdict]) -> Result<(), IoError> {
    let text = csv_text(
        &[
            "case",
            "expect",
            "pass",
            "Q_kg_m_s",
            "u_star_m_s",
            "u_star_eq_m_s",
            "mass_aloft_kg_m2",
            "steady",
            "momentum_residual",
            "Q_vs_reference",
            "u_star_eq_vs_reference",
            "wall_time_s",
            "note",
            "overrides",
        ],
        verdicts.iter().map(|v| {
            let s = v.summary.as_ref();
            let f = |g: fn(&Summary) -> f64| s.map(|s| num(g(s))).unwrap_or_default();
            vec![
                v.case.name.clone(),
                format!("{:?}", v.case.expect).to_lowercase(),
                v.pass.to_string(),
                f(|s| s.q),
                f(|s| s.u_star),
                f(|s| s.u_star_eq),
                f(|s| s.mass_aloft),
                s.map(|s| s.steady.to_string()).unwrap_or_default(),
                v.momentum_residual.map(num).unwrap_or_default(),
                v.reference_difference
                    .map(|d| num(d[0]))
                    .unwrap_or_default(),
                v.reference_difference
                    .map(|d| num(d[1]))
                    .unwrap_or_default(),
                s.map(|s| format!("{:.3}", s.wall_time_s))
                    .unwrap_or_default(),
                v.note.clone(),
                v.case.overrides.join(" "),
            ]
        }),
    );
    write_atomic(&dir.join("table.csv"), text.as_bytes())
}
