//! Stability at the extremes: a matrix of scenes at the edges of the parameter
//! space (weak and strong winds, tiny and large grains, wide size spreads,
//! strong cohesion, coarse and fine steps, both integrators, both column
//! schemes, LES grids). Each must end with finite, physically bounded outputs,
//! or, where the numerics cannot hold (forward Euler far above its stability
//! limit), stop with a diagnosis that says so.

use crate::io::{csv_text, num, write_atomic, IoError};
use crate::scene::Scene;
use crate::sim::{run_scene, SimError, Summary};
use std::path::Path;

/// What a case must do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Finish with bounded outputs.
    Bounded,
    /// Stop with an instability diagnosis (never NaN output).
    Diagnosis,
}

/// One extreme scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtremeCase {
    pub name: String,
    pub overrides: Vec<String>,
    pub expect: Expect,
}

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
    }
}

/// The full matrix: column cases, then LES cases on coarse and fine grids.
pub fn matrix() -> Vec<ExtremeCase> {
    use Expect::*;
    let mut m = vec![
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
        ),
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
        case(
            "dt=1e-5",
            &["numerics.dt=1e-5", "run.duration=1.5", "run.window=1"],
            Bounded,
        ),
        case("dt=1e-4", &["numerics.dt=1e-4"], Bounded),
        case(
            "dt=1e-2",
            &["numerics.dt=1e-2", "output.sample_interval=0.02"],
            Bounded,
        ),
        case(
            "dt=1e-2 d=50um",
            &[
                "numerics.dt=1e-2",
                "output.sample_interval=0.02",
                "bed.mean_diameter=50e-6",
                "bed.min_diameter=10e-6",
            ],
            Bounded,
        ),
        case(
            "euler dt=1e-4",
            &["numerics.integrator=euler", "numerics.dt=1e-4"],
            Bounded,
        ),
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
        ),
        case(
            "fine grid nz=400",
            &["column.nz=400", "column.first_cell=2e-4"],
            Bounded,
        ),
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
        case("small parcels", &["numerics.parcel_mass=5e-5"], Bounded),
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
            }
        }
    };
    match (run_scene(&scene, &mut |_| {}), case.expect) {
        (Ok(out), Expect::Bounded) => {
            let v = violation(&out.summary);
            Verdict {
                case: case.clone(),
                pass: v.is_none(),
                note: v.unwrap_or_default(),
                summary: Some(out.summary),
            }
        }
        (Ok(out), Expect::Diagnosis) => Verdict {
            case: case.clone(),
            pass: false,
            note: "expected an instability diagnosis, the run finished".into(),
            summary: Some(out.summary),
        },
        (Err(e), Expect::Diagnosis) => Verdict {
            case: case.clone(),
            pass: matches!(e, SimError::UnstableGrains { .. } | SimError::Flow(_)),
            note: e.to_string(),
            summary: None,
        },
        (Err(e), Expect::Bounded) => Verdict {
            case: case.clone(),
            pass: false,
            note: e.to_string(),
            summary: None,
        },
    }
}
/// Write the extremes matrix summary `table.csv`.
pub fn write_table(dir: &Path, verdicts: &[Verdict]) -> Result<(), IoError> {
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "'"));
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
            "wall_time_s",
            "note",
            "overrides",
        ],
        verdicts.iter().map(|v| {
            let s = v.summary.as_ref();
            let f = |g: fn(&Summary) -> f64| s.map(|s| num(g(s))).unwrap_or_default();
            vec![
                quote(&v.case.name),
                format!("{:?}", v.case.expect).to_lowercase(),
                v.pass.to_string(),
                f(|s| s.q),
                f(|s| s.u_star),
                f(|s| s.u_star_eq),
                f(|s| s.mass_aloft),
                s.map(|s| s.steady.to_string()).unwrap_or_default(),
                s.map(|s| format!("{:.3}", s.wall_time_s))
                    .unwrap_or_default(),
                quote(&v.note),
                quote(&v.case.overrides.join(" ")),
            ]
        }),
    );
    write_atomic(&dir.join("table.csv"), text.as_bytes())
}
