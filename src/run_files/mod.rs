//! A run's files: the scene file read in; the run directory written out
//! (atomically, `summary.json` last as the completion marker) and recognised
//! when finished; precursor files (`precursor`: shipped, cached, built on
//! first use). Through `io`'s primitives; the physics layers below never touch
//! the filesystem.

pub mod precursor;

use crate::io::{csv_text, io_err, num, sync_dir, write_atomic, IoError};
use crate::numerics::fnv1a64;
use crate::scene::{Scene, SceneError};
use crate::sim::RunOutput;
use std::fs;
use std::path::Path;

/// The scene in the TOML file at `path` (none: the built-in default) with
/// `section.key=value` overrides, validated.
pub fn load_scene(path: Option<&Path>, overrides: &[String]) -> Result<Scene, SceneError> {
    match path {
        None => Scene::from_toml_str("", overrides),
        Some(p) => {
            let text = fs::read_to_string(p).map_err(|e| SceneError::File {
                path: p.display().to_string(),
                reason: e.to_string(),
            })?;
            Scene::from_toml_str(&text, overrides)
        }
    }
}

/// The key of `summary.json` that holds the fingerprint of the `scene.toml`
/// written beside it, so a reader can tell whether the two belong together.
pub const SCENE_FINGERPRINT_KEY: &str = "scene_fingerprint";

/// Write a run directory: `summary.json`, `profiles.csv`, `timeseries.csv`,
/// `wind_profile.csv` and the scene that produced them, `scene.toml`.
///
/// `summary.json` is the completion marker: an earlier run's summary is
/// removed *before* anything else is written and the new one is written last,
/// so a run that fails half-way never leaves its files beside another run's
/// summary (which `report` would take as one complete run). The summary also
/// records the fingerprint of the scene text ([`fnv1a64`]).
pub fn write_run(dir: &Path, scene: &Scene, out: &RunOutput) -> Result<(), IoError> {
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let summary_path = dir.join("summary.json");
    match fs::remove_file(&summary_path) {
        Ok(()) => sync_dir(dir),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err(&summary_path)(e)),
    }
    let scene_text = scene.to_toml();
    write_atomic(&dir.join("scene.toml"), scene_text.as_bytes())?;
    let p = &out.profiles;
    let profiles = csv_text(
        &[
            "z_m",
            "dz_m",
            "concentration_kg_m3",
            "particle_velocity_m_s",
            "mass_flux_kg_m2_s",
            "wind_before_m_s",
            "wind_during_m_s",
        ],
        (0..p.z.len()).map(|k| {
            vec![
                num(p.z[k]),
                num(p.dz[k]),
                num(p.concentration[k]),
                num(p.particle_velocity[k]),
                num(p.mass_flux[k]),
                num(p.wind_before[k]),
                num(p.wind_during[k]),
            ]
        }),
    );
    write_atomic(&dir.join("profiles.csv"), profiles.as_bytes())?;
    let series = csv_text(
        &[
            "t_s",
            "mass_aloft_kg_m2",
            "Q_kg_m_s",
            "u_star_s_m_s",
            "entrainment_flux_kg_m2_s",
            "splash_flux_kg_m2_s",
            "deposition_flux_kg_m2_s",
            "exit_flux_kg_m2_s",
            "grain_stress_Pa",
            "parcels",
            "u_star_log_m_s",
            "Q_total_kg_m_s",
            "mass_above_flux_top_kg_m2",
        ],
        out.series.iter().map(|s| {
            vec![
                num(s.time),
                num(s.mass_aloft),
                num(s.q_integrated),
                num(s.u_star_s),
                num(s.entrainment_flux),
                num(s.splash_flux),
                num(s.deposition_flux),
                num(s.exit_flux),
                num(s.grain_stress),
                s.parcels.to_string(),
                num(s.u_star_log),
                num(s.q_total),
                num(s.mass_above_flux_top),
            ]
        }),
    );
    write_atomic(&dir.join("timeseries.csv"), series.as_bytes())?;
    let wind = csv_text(
        &["z_m", "wind_before_m_s", "wind_end_m_s"],
        out.wind_profile
            .iter()
            .map(|r| r.iter().map(|x| num(*x)).collect()),
    );
    write_atomic(&dir.join("wind_profile.csv"), wind.as_bytes())?;
    let format_err = |e: serde_json::Error| IoError::Format {
        path: summary_path.display().to_string(),
        reason: e.to_string(),
    };
    let mut value = serde_json::to_value(&out.summary).map_err(format_err)?;
    if let Some(map) = value.as_object_mut() {
        map.insert(
            SCENE_FINGERPRINT_KEY.into(),
            format!("{:016x}", fnv1a64(scene_text.as_bytes())).into(),
        );
    }
    let json = serde_json::to_string_pretty(&value).map_err(format_err)?;
    // summary.json last: its presence marks a complete run directory.
    write_atomic(&summary_path, json.as_bytes())?;
    Ok(())
}

/// The summary of `dir` if it holds the finished run of exactly `scene`
/// (`summary.json` present, `scene.toml` the same text): `--resume` of a
/// finished run then has nothing to do and must change nothing.
pub fn finished_run(dir: &Path, scene: &Scene) -> Result<Option<crate::sim::Summary>, IoError> {
    let summary_path = dir.join("summary.json");
    let Ok(scene_text) = fs::read_to_string(dir.join("scene.toml")) else {
        return Ok(None);
    };
    if !summary_path.exists() || !scene.is_described_by(&scene_text) {
        return Ok(None);
    }
    let text = fs::read_to_string(&summary_path).map_err(io_err(&summary_path))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| IoError::Format {
            path: summary_path.display().to_string(),
            reason: e.to_string(),
        })
}
