//! The report's files: run and sweep directories read back, the report written.

use super::{Report, RunData, SweepData};
use crate::io::{io_err, read_rows, write_atomic, IoError};
use crate::numerics::fnv1a64;
use crate::run_files::SCENE_FINGERPRINT_KEY;
use std::fs;
use std::path::Path;
use thiserror::Error;

/// Why a sweep directory could not be read.
///
/// Each variant's message names the file.
#[derive(Debug, Error)]
pub enum ReadError {
    #[error(transparent)]
    Io(#[from] IoError),
    /// A sweep table that the fit's reader refuses.
    #[error(transparent)]
    Table(#[from] crate::fit::FitError),
}

/// Read what `saltation report` is given: each directory is a run
/// (`summary.json`, or a `scene.toml` left by an unfinished run, which
/// [`read_run`] refuses), a sweep (`table.csv`), or a trade-off study (its
/// `levelNN` run directories). A missing path, a sweep without its table yet,
/// or anything else is refused, naming the path and what to do.
pub fn read_inputs(
    dirs: &[std::path::PathBuf],
) -> Result<(Vec<RunData>, Vec<SweepData>), InputError> {
    let mut runs = Vec::new();
    let mut sweeps = Vec::new();
    for d in dirs {
        let path = d.display().to_string();
        if !d.exists() && path.contains('+') {
            // `A+B`: sweep directories read as one table (read_joined_sweeps).
            let parts: Vec<std::path::PathBuf> = path.split('+').map(Into::into).collect();
            if let Some(missing) = parts.iter().find(|p| !p.join("table.csv").is_file()) {
                return Err(InputError::Missing {
                    path: missing.display().to_string(),
                });
            }
            sweeps.push(read_joined_sweeps(&parts)?);
            continue;
        }
        if !d.exists() {
            return Err(InputError::Missing { path });
        }
        let level = |k: usize| d.join(format!("level{k:02}"));
        if d.join("summary.json").exists() || d.join("scene.toml").exists() {
            runs.push(read_run(d)?);
        } else if d.join("table.csv").exists() && !level(0).exists() {
            sweeps.push(read_sweep(d)?);
        } else if level(0).exists() {
            let mut k = 0;
            while level(k).exists() {
                runs.push(read_run(&level(k))?);
                k += 1;
            }
        } else if d.join("sweep.json").exists() {
            return Err(InputError::UnfinishedSweep { path });
        } else {
            return Err(InputError::Unknown { path });
        }
    }
    Ok((runs, sweeps))
}

/// Why the report's inputs could not be read.
#[derive(Debug, Error)]
pub enum InputError {
    #[error(
        "{path}: does not exist (name a run directory with summary.json or a sweep with table.csv)"
    )]
    Missing { path: String },
    #[error("{path}: a sweep whose table is not written yet (not all its cases have finished): rerun the sweep to finish it, or `saltation merge {path} --out DIR --partial` and report DIR for the finished cases")]
    UnfinishedSweep { path: String },
    #[error("{path}: neither a run directory (summary.json) nor a sweep (table.csv)")]
    Unknown { path: String },
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Read(#[from] ReadError),
}

/// Read a run directory written by [`crate::run_files::write_run`]. A directory without
/// `summary.json` is an unfinished or failed run and is refused, and so is one
/// whose summary and scene disagree (files of two different runs).
pub fn read_run(dir: &Path) -> Result<RunData, IoError> {
    let summary_path = dir.join("summary.json");
    if !summary_path.exists() {
        return Err(IoError::Format {
            path: dir.display().to_string(),
            reason: "no summary.json: the run did not finish (or failed while writing); rerun it"
                .into(),
        });
    }
    let text = fs::read_to_string(&summary_path).map_err(io_err(&summary_path))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| IoError::Format {
        path: summary_path.display().to_string(),
        reason: e.to_string(),
    })?;
    let recorded = value
        .get(SCENE_FINGERPRINT_KEY)
        .and_then(|v| v.as_str())
        .map(str::to_string);
    let summary: crate::sim::Summary =
        serde_json::from_value(value).map_err(|e| IoError::Format {
            path: summary_path.display().to_string(),
            reason: e.to_string(),
        })?;
    let scene_path = dir.join("scene.toml");
    let scene_text = fs::read_to_string(&scene_path).map_err(io_err(&scene_path))?;
    let scene =
        crate::scene::Scene::from_toml_str(&scene_text, &[]).map_err(|e| IoError::Format {
            path: scene_path.display().to_string(),
            reason: e.to_string(),
        })?;
    let mixed = |what: String| {
        IoError::Format {
        path: dir.display().to_string(),
        reason: format!(
            "summary.json and scene.toml belong to different runs ({what}); rerun into an empty directory"
        ),
    }
    };
    if let Some(fp) = recorded {
        let actual = format!("{:016x}", fnv1a64(scene_text.as_bytes()));
        if fp != actual {
            return Err(mixed(format!(
                "scene fingerprint {fp} in the summary, {actual} of scene.toml"
            )));
        }
    }
    if summary.seed != scene.numerics.seed {
        return Err(mixed(format!(
            "seed {} against numerics.seed = {}",
            summary.seed, scene.numerics.seed
        )));
    }
    if summary.u_star != scene.forcing.u_star {
        return Err(mixed(format!(
            "u* {} against forcing.u_star = {}",
            summary.u_star, scene.forcing.u_star
        )));
    }
    Ok(RunData {
        name: dir.display().to_string(),
        scene,
        summary,
        profiles: read_rows(&dir.join("profiles.csv"))?,
        series: read_rows(&dir.join("timeseries.csv"))?,
    })
}

/// Read a sweep (or merged, or shipped) directory's `table.csv`.
pub fn read_sweep(dir: &Path) -> Result<SweepData, ReadError> {
    let path = dir.join("table.csv");
    let table = crate::fit::read_table(&path)?;
    let rows = crate::run_files::table::read_case_rows(&path)?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "sweep".into());
    Ok(SweepData { name, table, rows })
}

/// Sweep directories read as one sweep, named `A + B`: their tables joined
/// as [`crate::fit::read_tables`] joins them (the same keys, no case twice,
/// each case id prefixed by its directory's name, here as there), so that
/// a bed run in a sweep of its own joins the closed forms across beds.
pub fn read_joined_sweeps(dirs: &[std::path::PathBuf]) -> Result<SweepData, ReadError> {
    let tables: Vec<std::path::PathBuf> = dirs.iter().map(|d| d.join("table.csv")).collect();
    let table = crate::fit::read_tables(&tables)?;
    let mut rows = Vec::new();
    let mut names = Vec::new();
    for t in &tables {
        let name = crate::fit::table_label(t);
        for mut r in crate::run_files::table::read_case_rows(t)? {
            if !r.case.is_empty() {
                r.case = format!("{name}/{}", r.case);
            }
            rows.push(r);
        }
        names.push(name);
    }
    Ok(SweepData {
        name: names.join(" + "),
        table,
        rows,
    })
}

/// Write `index.html`, `report.md` and `plots/*.svg`.
pub fn write_report(dir: &Path, report: &Report) -> Result<(), IoError> {
    for (file, svg) in &report.plots {
        write_atomic(&dir.join("plots").join(file), svg.as_bytes())?;
    }
    write_atomic(&dir.join("report.md"), report.markdown.as_bytes())?;
    write_atomic(&dir.join("index.html"), report.html.as_bytes())
}
