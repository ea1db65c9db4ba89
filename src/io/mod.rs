//! Files: atomic writes, run directories, CSV tables. Only `io`, `report` and
//! `main.rs` touch the filesystem.

use crate::scene::Scene;
use crate::sim::RunOutput;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> IoError + '_ {
    move |source| IoError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Write `bytes` to `path` atomically: a temporary file in the same directory,
/// flushed to disk, then renamed over the target. A kill leaves the old file or
/// the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let tmp: PathBuf = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    {
        let mut f = fs::File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(io_err(path))?;
    Ok(())
}

/// Format a float for CSV: shortest representation that round-trips.
pub fn num(x: f64) -> String {
    format!("{x:e}")
}

/// A CSV table as text from a header and rows of numbers.
pub fn csv_text(header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> String {
    let mut out = header.join(",");
    out.push('\n');
    for r in rows {
        out.push_str(&r.join(","));
        out.push('\n');
    }
    out
}

/// Write a run directory: `summary.json`, `profiles.csv`, `timeseries.csv`,
/// `wind_profile.csv` and the scene that produced them, `scene.toml`.
pub fn write_run(dir: &Path, scene: &Scene, out: &RunOutput) -> Result<(), IoError> {
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    write_atomic(&dir.join("scene.toml"), scene.to_toml().as_bytes())?;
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
            ]
        }),
    );
    write_atomic(&dir.join("timeseries.csv"), series.as_bytes())?;
    let wind = csv_text(
        &["z_m", "wind_before_m_s", "wind_end_m_s"],
        out.wind_profile.iter().map(|r| r.iter().map(|x| num(*x)).collect()),
    );
    write_atomic(&dir.join("wind_profile.csv"), wind.as_bytes())?;
    let json = serde_json::to_string_pretty(&out.summary).map_err(|e| IoError::Format {
        path: dir.join("summary.json").display().to_string(),
        reason: e.to_string(),
    })?;
    // summary.json last: its presence marks a complete run directory.
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    Ok(())
}
