//! The speed–accuracy trade: one scene run at rising fidelity, each level's
//! wall time against its deviation from the finest level.
//!
//! Levels are scene overrides, so every level is an ordinary, reproducible run
//! (`saltation run --set ...` gives the same numbers). The finest level is the
//! reference: its Q, u*,eq and q profile are what the others are compared to.
//! The same table is the column model's convergence study: the rows `dt/2` and
//! `parcels×2` are the default scene with the time step halved and with twice
//! as many parcels.

use crate::io::{csv_text, io_err, num, write_atomic, IoError};
use crate::scene::{Scene, SceneError};
use crate::sim::{run_scene, RunOutput, SimError};
use std::path::Path;

/// One fidelity level: a name and the overrides that make it from the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    pub name: String,
    pub overrides: Vec<String>,
}

/// A level's outcome.
#[derive(Debug, Clone)]
pub struct LevelResult {
    pub level: Level,
    pub scene: Scene,
    pub output: RunOutput,
}

/// Which groups of levels to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LevelSet {
    /// Column-model levels: coarse steps and parcels, defaults, refinements,
    /// turbulence switched, the transient scheme.
    pub column: bool,
    /// LES levels on coarse, medium and fine grids (expensive).
    pub les: bool,
}

fn level(name: &str, overrides: &[String]) -> Level {
    Level {
        name: name.to_string(),
        overrides: overrides.to_vec(),
    }
}

/// The levels for `scene`, cheapest first; the last is the reference.
pub fn levels(scene: &Scene, set: LevelSet) -> Vec<Level> {
    let dt = scene.numerics.dt;
    let pm = scene.numerics.parcel_mass;
    // The column's levels carry the scene's parcel mass: a parcel count per
    // LES grid column (`numerics.parcels_per_column`) means nothing there.
    let col = |extra: &[String]| {
        let mut o = vec![
            "flow.model=column".to_string(),
            "numerics.parcels_per_column=0".to_string(),
        ];
        o.extend_from_slice(extra);
        o
    };
    let dt_set = |f: f64| format!("numerics.dt={:e}", dt * f);
    let pm_set = |f: f64| format!("numerics.parcel_mass={:e}", pm * f);
    let mut out = Vec::new();
    if set.column {
        out.push(level(
            "column dt×4 parcels/4",
            &col(&[dt_set(4.0), pm_set(4.0)]),
        ));
        out.push(level(
            "column dt×2 parcels/2",
            &col(&[dt_set(2.0), pm_set(2.0)]),
        ));
        out.push(level(
            "column turbulence off",
            &col(&["flow.turbulence=off".into()]),
        ));
        out.push(level(
            "column turbulence on",
            &col(&["flow.turbulence=on".into()]),
        ));
        out.push(level("column (scene)", &col(&[])));
        out.push(level("column dt/2", &col(&[dt_set(0.5)])));
        out.push(level("column parcels×2", &col(&[pm_set(0.5)])));
        out.push(level(
            "column transient scheme",
            &col(&[
                "column.scheme=transient".into(),
                format!("run.duration={:e}", scene.run.duration.max(600.0)),
                format!("run.window={:e}", scene.run.window.max(20.0)),
            ]),
        ));
    }
    if set.les {
        for (name, nx, nz) in [
            ("les coarse", 16, 32),
            ("les medium", 32, 64),
            ("les fine", 64, 128),
        ] {
            out.push(level(
                name,
                &[
                    "flow.model=les".to_string(),
                    format!("les.nx={nx}"),
                    format!("les.ny={nx}"),
                    format!("les.nz={nz}"),
                ],
            ));
        }
    } else if set.column {
        out.push(level(
            "column dt/2 parcels×2 (reference)",
            &col(&[dt_set(0.5), pm_set(0.5)]),
        ));
    }
    out
}

/// Deviation of a level from the reference: relative errors of Q and u*,eq,
/// and the relative L2 error of the q profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    pub q: f64,
    pub u_star_eq: f64,
    pub q_profile: f64,
}

fn relative(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        if a == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        (a - b) / b
    }
}

/// Compare `run` with `reference`.
pub fn deviation(run: &RunOutput, reference: &RunOutput) -> Deviation {
    let (a, b) = (&run.profiles.mass_flux, &reference.profiles.mass_flux);
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    Deviation {
        q: relative(run.summary.q, reference.summary.q),
        u_star_eq: relative(run.summary.u_star_eq, reference.summary.u_star_eq),
        q_profile: if den > 0.0 { (num / den).sqrt() } else { 0.0 },
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TradeoffError {
    #[error("level `{level}`: {source}")]
    Scene {
        level: String,
        #[source]
        source: SceneError,
    },
    #[error("level `{level}`: {source}")]
    Run {
        level: String,
        #[source]
        source: SimError,
    },
}

/// Run every level in order (one at a time, so wall times are honest).
pub fn run_levels(
    scene: &Scene,
    levels: &[Level],
    on_level: &mut dyn FnMut(usize, &Level),
) -> Result<Vec<LevelResult>, TradeoffError> {
    let mut out = Vec::with_capacity(levels.len());
    for (i, l) in levels.iter().enumerate() {
        on_level(i, l);
        let s = scene
            .with_overrides(&l.overrides)
            .map_err(|e| TradeoffError::Scene {
                level: l.name.clone(),
                source: e,
            })?;
        let output = run_scene(&s, &mut |_| {}).map_err(|e| TradeoffError::Run {
            level: l.name.clone(),
            source: e,
        })?;
        out.push(LevelResult {
            level: l.clone(),
            scene: s,
            output,
        });
    }
    Ok(out)
}
/// Write the speed–accuracy table `table.csv` of a trade-off study: one row per
/// level, deviations relative to the last (reference) level.
pub fn write_study(dir: &Path, results: &[LevelResult]) -> Result<(), IoError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let Some(reference) = results.last() else {
        return Ok(());
    };
    let text = csv_text(
        &[
            "level",
            "model",
            "scheme",
            "dt_s",
            "parcel_mass_kg",
            "turbulence",
            "wall_time_s",
            "Q_kg_m_s",
            "Q_sd_kg_m_s",
            "u_star_eq_m_s",
            "parcels",
            "steady",
            "rel_err_Q",
            "rel_err_u_star_eq",
            "rel_err_q_profile",
        ],
        results.iter().map(|r| {
            let d = deviation(&r.output, &reference.output);
            let s = &r.output.summary;
            vec![
                r.level.name.clone(),
                s.model.clone(),
                match r.scene.column.scheme {
                    crate::scene::ColumnScheme::Transient => "transient".into(),
                    crate::scene::ColumnScheme::QuasiSteady => "quasi-steady".into(),
                },
                num(r.scene.numerics.dt),
                num(r.scene.numerics.parcel_mass),
                s.turbulence.to_string(),
                format!("{:.3}", s.wall_time_s),
                num(s.q),
                num(s.q_sd),
                num(s.u_star_eq),
                format!("{:.0}", s.parcels),
                s.steady.to_string(),
                num(d.q),
                num(d.u_star_eq),
                num(d.q_profile),
            ]
        }),
    );
    write_atomic(&dir.join("table.csv"), text.as_bytes())?;
    for (i, r) in results.iter().enumerate() {
        crate::run_files::write_run(&dir.join(format!("level{i:02}")), &r.scene, &r.output)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An LES scene whose parcels follow its grid columns gives levels that
    /// all make valid scenes: the column's carry the parcel mass, the LES's
    /// keep the count per grid column.
    #[test]
    fn the_levels_of_a_scene_with_parcels_per_column_are_all_valid() {
        let scene = Scene::default()
            .with_overrides(&[
                "flow.model=les".to_string(),
                "numerics.parcels_per_column=30".to_string(),
            ])
            .unwrap();
        let all = levels(
            &scene,
            LevelSet {
                column: true,
                les: true,
            },
        );
        assert!(all.len() > 6);
        for l in &all {
            let s = scene
                .with_overrides(&l.overrides)
                .unwrap_or_else(|e| panic!("{}: {e}", l.name));
            let les = s.flow.model == crate::scene::FlowModel::Les;
            assert_eq!(s.numerics.parcels_per_column > 0.0, les, "{}", l.name);
        }
    }
}
