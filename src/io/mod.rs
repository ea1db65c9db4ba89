//! Files: atomic writes, run directories, CSV tables. Only `io`, `report` and
//! `main.rs` touch the filesystem.

pub mod precursor;

use crate::scene::Scene;
use crate::sim::RunOutput;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
///
/// A variant that wraps a cause keeps it as its `source` and leaves it out of
/// its own message: the binary prints the whole chain, so each cause appears
/// once.
pub enum IoError {
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
    /// A sweep table that the fit's reader refuses (its message names the file).
    #[error(transparent)]
    Table(#[from] crate::fit::FitError),
    #[error("{path}: the output directory is not writable")]
    NotWritable {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> IoError + '_ {
    move |source| IoError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Write `bytes` to `path` atomically: a temporary file in the same directory,
/// flushed to disk, renamed over the target, and the directory entry flushed
/// too. A kill leaves the old file or the new one, never half of one; on any
/// error the temporary file is removed (it is owned by a `NamedTempFile`
/// until the rename succeeds), so failures leave no debris.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut tmp = temp_file_in(dir, &format!(".{name}."))?;
    tmp.write_all(bytes).map_err(io_err(tmp.path()))?;
    tmp.as_file().sync_all().map_err(io_err(tmp.path()))?;
    tmp.persist(path).map_err(|e| io_err(path)(e.error))?;
    sync_dir(dir);
    Ok(())
}

/// A temporary file in `dir` named `{prefix}…tmp`, readable like any output
/// (`NamedTempFile` alone would create it owner-only, and the rename keeps
/// the mode).
fn temp_file_in(dir: &Path, prefix: &str) -> Result<tempfile::NamedTempFile, IoError> {
    let mut b = tempfile::Builder::new();
    b.prefix(prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // 0o666 less the process umask, as `File::create` gives.
        b.permissions(fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir).map_err(io_err(dir))
}

/// Make sure outputs can be written into `dir` *before* a long computation:
/// create it, then write, flush and remove a probe file. A run that would
/// compute for hours and then fail to write stops at once instead.
pub fn check_writable(dir: &Path) -> Result<(), IoError> {
    let not_writable = |source: std::io::Error| IoError::NotWritable {
        path: dir.display().to_string(),
        source,
    };
    fs::create_dir_all(dir).map_err(not_writable)?;
    let mut b = tempfile::Builder::new();
    b.prefix(".write-probe.")
        .tempfile_in(dir)
        .and_then(|mut f| {
            f.write_all(b"probe")?;
            f.as_file().sync_all()?;
            f.close()
        })
        .map_err(not_writable)
}

/// The memory the kernel says is available to a new process [bytes]
/// (`MemAvailable` of /proc/meminfo); `None` where that cannot be read, and
/// then no check is made.
pub fn available_memory_bytes() -> Option<u64> {
    let text = fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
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

pub use crate::numerics::fnv1a64;

/// The key of `summary.json` that holds the fingerprint of the `scene.toml`
/// written beside it, so a reader can tell whether the two belong together.
const SCENE_FINGERPRINT_KEY: &str = "scene_fingerprint";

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

/// Write the speed–accuracy table `table.csv` of a trade-off study: one row per
/// level, deviations relative to the last (reference) level.
pub fn write_tradeoff(dir: &Path, results: &[crate::tradeoff::LevelResult]) -> Result<(), IoError> {
    fs::create_dir_all(dir).map_err(io_err(dir))?;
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
            let d = crate::tradeoff::deviation(&r.output, &reference.output);
            let s = &r.output.summary;
            vec![
                format!("\"{}\"", r.level.name),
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
        write_run(&dir.join(format!("level{i:02}")), &r.scene, &r.output)?;
    }
    Ok(())
}

/// What a sweep directory records about its sweep (`sweep.json`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct SweepManifest {
    pub source: String,
    pub fingerprint: String,
    pub cases: usize,
    pub header: Vec<String>,
}

/// Prepare `dir` for `sweep`: claim it, or check that it holds the same sweep
/// (so a rerun resumes it). Returns the ids of the cases already done.
///
/// The claim is atomic: `sweep.json` is written complete into a temporary file
/// and then linked into place only if no manifest exists yet (create-new
/// semantics), so of two sweeps started at once into one new directory exactly
/// one owns it and the other is refused before it runs a case. Two runs of the
/// *same* sweep at once are allowed: every case is deterministic and written
/// atomically, so they only duplicate work, never mix rows.
pub fn open_sweep_dir(dir: &Path, sweep: &crate::sweep::Sweep) -> Result<Vec<String>, IoError> {
    let manifest = SweepManifest {
        source: sweep.source.clone(),
        fingerprint: sweep.fingerprint(),
        cases: sweep.cases.len(),
        header: sweep.header(),
    };
    claim_sweep_dir(dir, &manifest)?;
    fs::create_dir_all(dir.join("cases")).map_err(io_err(dir))?;
    Ok(done_cases(dir)?.into_keys().collect())
}

/// Make `dir` the directory of the sweep `manifest` describes: create its
/// `sweep.json` if there is none (atomically, create-new), else require the
/// one there to name the same sweep. A directory that holds case files but no
/// manifest is refused: its rows could belong to anything.
fn claim_sweep_dir(dir: &Path, manifest: &SweepManifest) -> Result<(), IoError> {
    let path = dir.join("sweep.json");
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    if !path.exists() && !done_cases(dir)?.is_empty() {
        return Err(IoError::Format {
            path: dir.join("cases").display().to_string(),
            reason: "holds case files but no sweep.json, so they cannot be told apart from this sweep's; use another --out".into(),
        });
    }
    let json = serde_json::to_string_pretty(manifest).expect("manifest serialises");
    let mut tmp = temp_file_in(dir, ".sweep.json.")?;
    tmp.write_all(json.as_bytes()).map_err(io_err(tmp.path()))?;
    tmp.as_file().sync_all().map_err(io_err(tmp.path()))?;
    match tmp.persist_noclobber(&path) {
        Ok(_) => {
            sync_dir(dir);
            Ok(())
        }
        Err(e) if e.error.kind() == std::io::ErrorKind::AlreadyExists => {
            // The temporary file is removed when `e` drops.
            let old = read_manifest(dir)?;
            if old.fingerprint != manifest.fingerprint {
                return Err(IoError::Format {
                    path: path.display().to_string(),
                    reason: format!(
                        "this directory holds another sweep (fingerprint {} from {}, this one {} from {}); use another --out",
                        old.fingerprint, old.source, manifest.fingerprint, manifest.source
                    ),
                });
            }
            Ok(())
        }
        Err(e) => Err(IoError::Io {
            path: path.display().to_string(),
            source: e.error,
        }),
    }
}

/// Flush a directory's entries (the names of files just renamed or linked
/// into it) to disk. Best effort: not every platform can open a directory.
fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

fn read_manifest(dir: &Path) -> Result<SweepManifest, IoError> {
    let path = dir.join("sweep.json");
    let text = fs::read_to_string(&path).map_err(io_err(&path))?;
    serde_json::from_str(&text).map_err(|e| IoError::Format {
        path: path.display().to_string(),
        reason: format!("not a sweep manifest: {e}"),
    })
}

/// The finished cases of a sweep directory: id → row text (without header).
fn done_cases(dir: &Path) -> Result<std::collections::BTreeMap<String, String>, IoError> {
    let cases = dir.join("cases");
    let mut out = std::collections::BTreeMap::new();
    let Ok(entries) = fs::read_dir(&cases) else {
        return Ok(out);
    };
    for e in entries {
        let e = e.map_err(io_err(&cases))?;
        let name = e.file_name().to_string_lossy().to_string();
        // Temporary files of interrupted writes start with a dot: not done.
        if let Some(id) = name.strip_suffix(".csv").filter(|_| !name.starts_with('.')) {
            let text = fs::read_to_string(e.path()).map_err(io_err(&e.path()))?;
            if let Some(row) = text.lines().nth(1) {
                out.insert(id.to_string(), row.to_string());
            }
        }
    }
    Ok(out)
}

/// Record a finished case atomically (header and one row), then remove the
/// checkpoint it may have left while in progress: once the row is on disk the
/// checkpoint can only mislead.
pub fn write_case(dir: &Path, header: &[String], id: &str, row: &[String]) -> Result<(), IoError> {
    let text = format!("{}\n{}\n", header.join(","), row.join(","));
    write_atomic(
        &dir.join("cases").join(format!("{id}.csv")),
        text.as_bytes(),
    )?;
    let checkpoint = case_checkpoint_path(dir, id);
    match fs::remove_file(&checkpoint) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_err(&checkpoint)(e)),
        _ => Ok(()),
    }
}

/// Where a sweep in `dir` keeps the checkpoint of case `id` while it runs
/// (its scene's `run.checkpoint_interval` > 0): a rerun of the sweep resumes
/// the case from it. Not a `.csv`, so never counted as a finished case.
pub fn case_checkpoint_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("cases").join(format!("{id}.checkpoint.bin"))
}

/// A case of a sweep that stopped with an error.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedCase {
    pub id: String,
    /// The case's inputs as `key=value` words.
    pub inputs: String,
    /// The error with its causes, one line.
    pub error: String,
}

/// Record the failed cases of a sweep run as `failed.csv` (case, inputs,
/// error; quoted as CSV needs), or remove a stale one when none failed. The
/// finished cases stay in `cases/`; `table.csv` is written only when every
/// case has finished, so a partial table is never named as the complete one.
pub fn write_failed(dir: &Path, failed: &[FailedCase]) -> Result<(), IoError> {
    let path = dir.join("failed.csv");
    if failed.is_empty() {
        return match fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_err(&path)(e)),
            _ => Ok(()),
        };
    }
    let format_err = |e: csv::Error| IoError::Format {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["case", "inputs", "error"])
        .map_err(format_err)?;
    for f in failed {
        w.write_record([&f.id, &f.inputs, &f.error])
            .map_err(format_err)?;
    }
    let bytes = w.into_inner().map_err(|e| IoError::Format {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    write_atomic(&path, &bytes)
}

/// Assemble `table.csv` from the finished cases, in case order. Returns the
/// ids of cases of `expected` that are missing.
pub fn write_sweep_table(
    dir: &Path,
    header: &[String],
    expected: &[String],
) -> Result<Vec<String>, IoError> {
    let done = done_cases(dir)?;
    let mut text = header.join(",");
    text.push('\n');
    let mut missing = Vec::new();
    for id in expected {
        match done.get(id) {
            Some(row) => {
                text.push_str(row);
                text.push('\n');
            }
            None => missing.push(id.clone()),
        }
    }
    write_atomic(&dir.join("table.csv"), text.as_bytes())?;
    Ok(missing)
}

/// Join shard directories of one sweep into `out`. Every shard must hold the
/// same sweep; a case found in two shards must have the same row (apart from
/// its wall time). Returns the number of cases and the missing ones.
pub fn merge_sweeps(dirs: &[PathBuf], out: &Path) -> Result<(usize, Vec<String>), IoError> {
    let first = dirs.first().ok_or_else(|| IoError::Format {
        path: out.display().to_string(),
        reason: "nothing to merge: name at least one sweep directory".into(),
    })?;
    let manifest = read_manifest(first)?;
    let wall = manifest.header.iter().position(|h| h == "wall_time_s");
    let strip = |row: &str| -> Vec<String> {
        row.split(',')
            .enumerate()
            .filter(|(i, _)| Some(*i) != wall)
            .map(|(_, v)| v.to_string())
            .collect()
    };
    let mut rows: std::collections::BTreeMap<String, String> = std::collections::BTreeMap::new();
    for d in dirs {
        let m = read_manifest(d)?;
        if m.fingerprint != manifest.fingerprint {
            return Err(IoError::Format {
                path: d.join("sweep.json").display().to_string(),
                reason: format!(
                    "a different sweep (fingerprint {}) from {} ({})",
                    m.fingerprint,
                    first.display(),
                    manifest.fingerprint
                ),
            });
        }
        for (id, row) in done_cases(d)? {
            if let Some(prev) = rows.get(&id) {
                if strip(prev) != strip(&row) {
                    return Err(IoError::Format {
                        path: d
                            .join("cases")
                            .join(format!("{id}.csv"))
                            .display()
                            .to_string(),
                        reason: format!("case {id} differs from the same case in another shard"),
                    });
                }
                continue;
            }
            rows.insert(id, row);
        }
    }
    let same_dir = dirs.iter().any(|d| d == out);
    if !same_dir {
        // `out` must be new, empty or hold this same sweep: never another
        // sweep's manifest, cases and table mixed with these.
        claim_sweep_dir(out, &manifest)?;
        fs::create_dir_all(out.join("cases")).map_err(io_err(out))?;
        for (id, row) in &rows {
            write_case(out, &manifest.header, id, std::slice::from_ref(row))?;
        }
    }
    let width = manifest.cases.to_string().len().max(4);
    let expected: Vec<String> = (0..manifest.cases)
        .map(|i| format!("c{i:0width$}"))
        .collect();
    let missing = write_sweep_table(out, &manifest.header, &expected)?;
    Ok((rows.len(), missing))
}

/// Write the extremes matrix summary `table.csv`.
pub fn write_extremes(dir: &Path, verdicts: &[crate::extremes::Verdict]) -> Result<(), IoError> {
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
            let f = |g: fn(&crate::sim::Summary) -> f64| s.map(|s| num(g(s))).unwrap_or_default();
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

/// Read a CSV file as (header, rows of text).
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), IoError> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| IoError::Format {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    let header = reader
        .headers()
        .map_err(|e| IoError::Format {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, r) in reader.records().enumerate() {
        let r = r.map_err(|e| IoError::Format {
            path: path.display().to_string(),
            reason: format!("row {}: {e}", i + 2),
        })?;
        rows.push(r.iter().map(str::to_string).collect());
    }
    Ok((header, rows))
}

/// Read a numeric CSV whose header must start with `expect`.
fn read_numeric(path: &Path, expect: &[&str]) -> Result<Vec<Vec<f64>>, IoError> {
    let (header, rows) = read_csv(path)?;
    if header.len() < expect.len() || header.iter().zip(expect).any(|(h, e)| h != e) {
        return Err(IoError::Format {
            path: path.display().to_string(),
            reason: format!("expected columns {}", expect.join(",")),
        });
    }
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            r.iter()
                .map(|v| {
                    v.parse::<f64>().map_err(|_| IoError::Format {
                        path: path.display().to_string(),
                        reason: format!("row {}: `{v}` is not a number", i + 2),
                    })
                })
                .collect()
        })
        .collect()
}

/// The summary of `dir` if it holds the finished run of exactly `scene`
/// (`summary.json` present, `scene.toml` the same text): `--resume` of a
/// finished run then has nothing to do and must change nothing.
pub fn finished_run(dir: &Path, scene: &Scene) -> Result<Option<crate::sim::Summary>, IoError> {
    let summary_path = dir.join("summary.json");
    let Ok(scene_text) = fs::read_to_string(dir.join("scene.toml")) else {
        return Ok(None);
    };
    if !summary_path.exists() || scene_text != scene.to_toml() {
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

/// Read a run directory written by [`write_run`]. A directory without
/// `summary.json` is an unfinished or failed run and is refused, and so is one
/// whose summary and scene disagree (files of two different runs).
pub fn read_run(dir: &Path) -> Result<crate::report::RunData, IoError> {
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
    Ok(crate::report::RunData {
        name: dir.display().to_string(),
        scene,
        summary,
        profiles: read_numeric(
            &dir.join("profiles.csv"),
            &["z_m", "dz_m", "concentration_kg_m3"],
        )?,
        series: read_numeric(
            &dir.join("timeseries.csv"),
            &["t_s", "mass_aloft_kg_m2", "Q_kg_m_s"],
        )?,
    })
}

/// Read a sweep (or merged, or shipped) directory's `table.csv`.
pub fn read_sweep(dir: &Path) -> Result<crate::report::SweepData, IoError> {
    let path = dir.join("table.csv");
    let table = crate::fit::read_table(&path)?;
    let (header, rows) = read_csv(&path)?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "sweep".into());
    Ok(crate::report::SweepData {
        name,
        table,
        header,
        rows,
    })
}

/// Write `index.html`, `report.md` and `plots/*.svg`.
pub fn write_report(dir: &Path, report: &crate::report::Report) -> Result<(), IoError> {
    for (file, svg) in &report.plots {
        write_atomic(&dir.join("plots").join(file), svg.as_bytes())?;
    }
    write_atomic(&dir.join("report.md"), report.markdown.as_bytes())?;
    write_atomic(&dir.join("index.html"), report.html.as_bytes())
}
