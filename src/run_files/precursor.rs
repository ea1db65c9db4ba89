//! Precursor files on disk: read a named file, or find the `auto` precursor
//! of a grid in the shipped data or the user cache, building and caching it
//! on first use; then register it for the runs of this process.

use crate::les::precursor::{self, Precursor, PrecursorChoice};
use crate::les::LesConfig;
use crate::scene::{FlowModel, Scene};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a precursor could not be had.
#[derive(Debug, Error)]
pub enum PrecursorIoError {
    #[error("les.precursor = \"{path}\": cannot read it ({reason}); write one with `saltation precursor --out {path}` or set les.precursor = \"auto\" or \"none\"")]
    Unreadable { path: String, reason: String },
    #[error("precursor file {path} is {reason}; delete it (auto rebuilds it) or name another with les.precursor")]
    Damaged {
        path: String,
        reason: crate::les::precursor::PrecursorError,
    },
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error("building the precursor: {0}")]
    Build(String),
    #[error("no cache directory for precursors: set SALTATION_CACHE_DIR (or HOME)")]
    NoCache,
    #[error(transparent)]
    Write(#[from] crate::io::IoError),
}

/// The directory of the precursors shipped with the source (read only).
pub fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/precursors")
}

/// The user cache of built precursors: `$SALTATION_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/saltation/precursors`, else `$HOME/.cache/saltation/precursors`.
pub fn cache_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("SALTATION_CACHE_DIR") {
        return Some(PathBuf::from(d));
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("saltation/precursors"))
}

/// Read and check a precursor file.
pub fn read(path: &Path) -> Result<Precursor, PrecursorIoError> {
    let bytes = std::fs::read(path).map_err(|e| PrecursorIoError::Unreadable {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    Precursor::from_bytes(&bytes).map_err(|reason| PrecursorIoError::Damaged {
        path: path.display().to_string(),
        reason,
    })
}

/// Write a precursor atomically.
pub fn write(path: &Path, p: &Precursor) -> Result<(), PrecursorIoError> {
    super::write_atomic(path, &p.to_bytes())?;
    Ok(())
}

/// Make the precursor that `scene` asks for available to its run: nothing for
/// a scene without LES or with `les.precursor = "none"`; a named file is read;
/// `auto` is looked up in [`shipped_dir`] then [`cache_dir`], and built and
/// cached when absent (`notify` is told before the build starts, `progress`
/// gets its simulated time).
pub fn prepare(
    scene: &Scene,
    notify: &mut dyn FnMut(&str),
    progress: &mut dyn FnMut(f64),
) -> Result<(), PrecursorIoError> {
    if crate::sim::driver::resolve_model(scene) != FlowModel::Les {
        return Ok(());
    }
    let cfg = LesConfig::from_scene(scene)?;
    let choice = PrecursorChoice::of(scene, &cfg);
    let Some(name) = choice.name() else {
        return Ok(());
    };
    if precursor::lookup(&name).is_some() {
        return Ok(());
    }
    let p = match &choice {
        PrecursorChoice::None => return Ok(()),
        PrecursorChoice::File(path) => read(Path::new(path))?,
        PrecursorChoice::Auto(key) => {
            let file = key.file_name();
            let cache = cache_dir();
            let found = std::iter::once(shipped_dir())
                .chain(cache.clone())
                .map(|d| d.join(&file))
                .find(|p| p.is_file());
            match found {
                Some(path) => read(&path)?,
                None => {
                    let target = cache.ok_or(PrecursorIoError::NoCache)?.join(&file);
                    notify(&format!(
                        "building the LES precursor for {} ({} s of particle-free LES at u* = {} m/s, once; cached as {})",
                        key.describe(),
                        key.duration,
                        precursor::U_STAR_REF,
                        target.display()
                    ));
                    let p = Precursor::build(&cfg, key.duration, progress)
                        .map_err(|e| PrecursorIoError::Build(e.to_string()))?;
                    write(&target, &p)?;
                    p
                }
            }
        }
    };
    precursor::register(&name, p);
    Ok(())
}

/// Fail now, not after a long build, if `path` cannot be written (its
/// directory is created and probed, as for a run directory).
pub fn check_writable(path: &Path) -> Result<(), PrecursorIoError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    Ok(crate::io::check_writable(dir)?)
}

/// The spin-up record of a precursor as CSV (time, resolved TKE, stress
/// deviation, wall friction velocity).
pub fn write_spinup(path: &Path, p: &Precursor) -> Result<(), PrecursorIoError> {
    let mut text = String::from("time_s,resolved_tke_m2_s-2,stress_deviation,u_star_s_m_s-1\n");
    for s in &p.spinup {
        text.push_str(&format!(
            "{:e},{:e},{:e},{:e}\n",
            s.time, s.resolved_tke, s.stress_deviation, s.u_star_s
        ));
    }
    super::write_atomic(path, text.as_bytes())?;
    Ok(())
}
