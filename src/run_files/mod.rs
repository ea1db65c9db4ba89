//! A run's files: the scene file read in; the run directory written out
//! (atomically, `summary.json` last as the completion marker) and recognised
//! when finished; precursor files (`precursor`: shipped, cached, built on
//! first use). Through `io`'s primitives; the physics layers below never touch
//! the filesystem.

pub mod precursor;
pub mod table;

use crate::io::netcdf::{Data, NetcdfFile};
use crate::io::{io_err, sync_dir, write_atomic, write_rows, IoError};
use crate::numerics::fnv1a64;
use crate::scene::{Scene, SceneError};
use crate::sim::RunOutput;
use crate::stats::{Profiles, Sample};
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

/// One row of `profiles.csv`: the window's profiles at one layer.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProfileRow {
    /// Layer centre and thickness [m].
    #[serde(rename = "z_m", with = "crate::io::sci")]
    pub z: f64,
    #[serde(rename = "dz_m", with = "crate::io::sci")]
    pub dz: f64,
    /// Grain mass concentration [kg m⁻³].
    #[serde(rename = "concentration_kg_m3", with = "crate::io::sci")]
    pub concentration: f64,
    /// Mass-weighted streamwise grain velocity [m s⁻¹].
    #[serde(rename = "particle_velocity_m_s", with = "crate::io::sci")]
    pub particle_velocity: f64,
    /// Streamwise mass flux [kg m⁻² s⁻¹].
    #[serde(rename = "mass_flux_kg_m2_s", with = "crate::io::sci")]
    pub mass_flux: f64,
    /// Horizontally averaged wind before erosion and during saltation [m s⁻¹].
    #[serde(rename = "wind_before_m_s", with = "crate::io::sci")]
    pub wind_before: f64,
    #[serde(rename = "wind_during_m_s", with = "crate::io::sci")]
    pub wind_during: f64,
}

impl ProfileRow {
    /// The rows of a run's profiles.
    pub fn of(p: &Profiles) -> Vec<ProfileRow> {
        (0..p.z.len())
            .map(|k| ProfileRow {
                z: p.z[k],
                dz: p.dz[k],
                concentration: p.concentration[k],
                particle_velocity: p.particle_velocity[k],
                mass_flux: p.mass_flux[k],
                wind_before: p.wind_before[k],
                wind_during: p.wind_during[k],
            })
            .collect()
    }
}

fn not_recorded() -> f64 {
    f64::NAN
}

/// One row of `timeseries.csv`: one sample of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeriesRow {
    /// Time since the bed became erodible [s].
    #[serde(rename = "t_s", with = "crate::io::sci")]
    pub time: f64,
    #[serde(rename = "mass_aloft_kg_m2", with = "crate::io::sci")]
    pub mass_aloft: f64,
    #[serde(rename = "Q_kg_m_s", with = "crate::io::sci")]
    pub q: f64,
    #[serde(rename = "u_star_s_m_s", with = "crate::io::sci")]
    pub u_star_s: f64,
    #[serde(rename = "entrainment_flux_kg_m2_s", with = "crate::io::sci")]
    pub entrainment_flux: f64,
    #[serde(rename = "splash_flux_kg_m2_s", with = "crate::io::sci")]
    pub splash_flux: f64,
    #[serde(rename = "deposition_flux_kg_m2_s", with = "crate::io::sci")]
    pub deposition_flux: f64,
    #[serde(rename = "exit_flux_kg_m2_s", with = "crate::io::sci")]
    pub exit_flux: f64,
    #[serde(rename = "grain_stress_Pa", with = "crate::io::sci")]
    pub grain_stress: f64,
    pub parcels: u64,
    /// Columns added after the first shipped runs (NaN when reading those).
    #[serde(
        rename = "u_star_log_m_s",
        with = "crate::io::sci",
        default = "not_recorded"
    )]
    pub u_star_log: f64,
    #[serde(
        rename = "Q_total_kg_m_s",
        with = "crate::io::sci",
        default = "not_recorded"
    )]
    pub q_total: f64,
    #[serde(
        rename = "mass_above_flux_top_kg_m2",
        with = "crate::io::sci",
        default = "not_recorded"
    )]
    pub mass_above_flux_top: f64,
    #[serde(
        rename = "seen_wind_ratio",
        with = "crate::io::sci",
        default = "not_recorded"
    )]
    pub seen_wind_ratio: f64,
}

impl SeriesRow {
    pub fn of(s: &Sample) -> SeriesRow {
        SeriesRow {
            time: s.time,
            mass_aloft: s.mass_aloft,
            q: s.q_integrated,
            u_star_s: s.u_star_s,
            entrainment_flux: s.entrainment_flux,
            splash_flux: s.splash_flux,
            deposition_flux: s.deposition_flux,
            exit_flux: s.exit_flux,
            grain_stress: s.grain_stress,
            parcels: s.parcels as u64,
            u_star_log: s.u_star_log,
            q_total: s.q_total,
            mass_above_flux_top: s.mass_above_flux_top,
            seen_wind_ratio: s.seen_wind_ratio.unwrap_or(f64::NAN),
        }
    }

    /// The sample this row records (the inverse of [`SeriesRow::of`]; a
    /// NaN seen-wind ratio, not recorded, is `None`).
    pub fn sample(&self) -> Sample {
        Sample {
            time: self.time,
            mass_aloft: self.mass_aloft,
            q_integrated: self.q,
            q_total: self.q_total,
            mass_above_flux_top: self.mass_above_flux_top,
            u_star_s: self.u_star_s,
            u_star_log: self.u_star_log,
            entrainment_flux: self.entrainment_flux,
            splash_flux: self.splash_flux,
            deposition_flux: self.deposition_flux,
            exit_flux: self.exit_flux,
            grain_stress: self.grain_stress,
            parcels: self.parcels as usize,
            seen_wind_ratio: self
                .seen_wind_ratio
                .is_finite()
                .then_some(self.seen_wind_ratio),
        }
    }
}

/// One row of `wind_profile.csv`: the mean wind at one height, before
/// erosion and at the end of the run [m s⁻¹].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindRow {
    #[serde(rename = "z_m", with = "crate::io::sci")]
    pub z: f64,
    #[serde(rename = "wind_before_m_s", with = "crate::io::sci")]
    pub before: f64,
    #[serde(rename = "wind_end_m_s", with = "crate::io::sci")]
    pub end: f64,
}

/// One row of `flow_profile.csv`: the air's streamwise stress at one face
/// between the flow's levels at the end of the run ([`crate::flow::FlowProfile`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowProfileRow {
    #[serde(rename = "z_m", with = "crate::io::sci")]
    pub z: f64,
    #[serde(rename = "resolved_stress_m2_s2", with = "crate::io::sci")]
    pub resolved_stress: f64,
    #[serde(rename = "modelled_stress_m2_s2", with = "crate::io::sci")]
    pub modelled_stress: f64,
    #[serde(rename = "wind_shear_s-1", with = "crate::io::sci")]
    pub wind_shear: f64,
    #[serde(rename = "mixing_length_m", with = "crate::io::sci")]
    pub mixing_length: f64,
    #[serde(rename = "effective_mixing_length_m", with = "crate::io::sci")]
    pub effective_mixing_length: f64,
    #[serde(rename = "kappa_z_m", with = "crate::io::sci")]
    pub kappa_z: f64,
}

impl FlowProfileRow {
    pub fn of(p: &crate::flow::FlowProfile) -> Vec<FlowProfileRow> {
        let effective = p.effective_mixing_length();
        (0..p.z.len())
            .map(|k| FlowProfileRow {
                z: p.z[k],
                resolved_stress: p.resolved_stress[k],
                modelled_stress: p.modelled_stress[k],
                wind_shear: p.wind_shear[k],
                mixing_length: p.mixing_length[k],
                effective_mixing_length: effective[k],
                kappa_z: crate::flow::KARMAN * p.z[k],
            })
            .collect()
    }
}

/// Write `series` to `path` in the columns of `timeseries.csv`, thinned to
/// the first sample of every `spacing` seconds of erosion time (all of them
/// for `spacing` 0): a sweep case's time series, small enough to keep beside
/// its row, from which its drift, its oscillations and its steadiness can be
/// judged afterwards.
pub fn write_thinned_series(
    path: &Path,
    series: &[crate::stats::Sample],
    spacing: f64,
) -> Result<(), IoError> {
    let rows: Vec<SeriesRow> = crate::stats::record::thinned(series, spacing)
        .iter()
        .map(SeriesRow::of)
        .collect();
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    write_rows(path, &rows)
}

/// Write a run directory: `summary.json`, `profiles.csv`, `timeseries.csv`,
/// `wind_profile.csv`, `flow_profile.csv` (flows with a stress of their own)
/// and the scene that produced them, `scene.toml`.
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
    write_rows(&dir.join("profiles.csv"), &ProfileRow::of(&out.profiles))?;
    let series: Vec<SeriesRow> = out.series.iter().map(SeriesRow::of).collect();
    write_rows(&dir.join("timeseries.csv"), &series)?;
    let wind: Vec<WindRow> = out
        .wind_profile
        .iter()
        .map(|r| WindRow {
            z: r[0],
            before: r[1],
            end: r[2],
        })
        .collect();
    write_rows(&dir.join("wind_profile.csv"), &wind)?;
    let flow_profile = dir.join("flow_profile.csv");
    match &out.flow_profile {
        Some(p) => write_rows(&flow_profile, &FlowProfileRow::of(p))?,
        // No file of an earlier run may stand beside this one's summary.
        None => match fs::remove_file(&flow_profile) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(io_err(&flow_profile)(e))
            }
            _ => {}
        },
    }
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
    run_netcdf(out, &value).write(&dir.join("run.nc"))?;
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

/// A run as NetCDF (`run.nc`): the profiles on `z`, the time series on `t`,
/// the wind profile on `z_wind`, the summary's numbers as scalars and its
/// texts as global attributes. Variable names are the CSV columns' without
/// their unit suffix; the units are attributes.
pub fn run_netcdf(out: &RunOutput, summary: &serde_json::Value) -> NetcdfFile {
    let mut nc = NetcdfFile::new("saltation run");
    let p = &out.profiles;
    nc.coordinate(
        "z",
        "m",
        "height of the profile layer's centre",
        "Z",
        p.z.clone(),
    );
    for (name, units, long, data) in [
        ("dz", "m", "thickness of the profile layer", &p.dz),
        (
            "concentration",
            "kg m-3",
            "mass concentration of grains",
            &p.concentration,
        ),
        (
            "particle_velocity",
            "m s-1",
            "mass-weighted streamwise grain velocity",
            &p.particle_velocity,
        ),
        (
            "mass_flux",
            "kg m-2 s-1",
            "streamwise mass flux density q",
            &p.mass_flux,
        ),
        (
            "wind_before",
            "m s-1",
            "mean wind before erosion",
            &p.wind_before,
        ),
        (
            "wind_during",
            "m s-1",
            "mean wind during saltation, window mean",
            &p.wind_during,
        ),
    ] {
        nc.variable(name, &["z"], units, long, Data::F64(data.clone()));
    }
    let s = &out.series;
    nc.coordinate(
        "t",
        "s",
        "time since the bed became erodible",
        "T",
        s.iter().map(|x| x.time).collect(),
    );
    type Field = fn(&crate::stats::Sample) -> f64;
    let series: [(&str, &str, &str, Field); 13] = [
        (
            "mass_aloft",
            "kg m-2",
            "mass of grains aloft per unit bed area",
            |x| x.mass_aloft,
        ),
        (
            "Q",
            "kg m-1 s-1",
            "integrated mass flux Q up to output.flux_top",
            |x| x.q_integrated,
        ),
        ("u_star_s", "m s-1", "surface friction velocity u*,s", |x| {
            x.u_star_s
        }),
        (
            "entrainment_flux",
            "kg m-2 s-1",
            "aerodynamic entrainment flux",
            |x| x.entrainment_flux,
        ),
        ("splash_flux", "kg m-2 s-1", "splash ejection flux", |x| {
            x.splash_flux
        }),
        ("deposition_flux", "kg m-2 s-1", "deposition flux", |x| {
            x.deposition_flux
        }),
        (
            "exit_flux",
            "kg m-2 s-1",
            "flux of grains leaving through the top",
            |x| x.exit_flux,
        ),
        (
            "grain_stress",
            "Pa",
            "grain-borne shear stress at the bed",
            |x| x.grain_stress,
        ),
        ("parcels", "1", "parcels aloft", |x| x.parcels as f64),
        (
            "u_star_log",
            "m s-1",
            "log-law friction velocity kappa U(z_r)/ln(z_r/z0)",
            |x| x.u_star_log,
        ),
        (
            "Q_total",
            "kg m-1 s-1",
            "mass flux of all grains aloft",
            |x| x.q_total,
        ),
        (
            "mass_above_flux_top",
            "kg m-2",
            "mass aloft above output.flux_top",
            |x| x.mass_above_flux_top,
        ),
        (
            "seen_wind_ratio",
            "1",
            "wind seen by the grains below output.flux_top over the plane mean at their heights, mass-weighted (NaN without grains)",
            |x| x.seen_wind_ratio.unwrap_or(f64::NAN),
        ),
    ];
    for (name, units, long, f) in series {
        nc.variable(
            &format!("series_{name}"),
            &["t"],
            units,
            long,
            Data::F64(s.iter().map(f).collect()),
        );
    }
    nc.coordinate(
        "z_wind",
        "m",
        "height of the wind profile level",
        "Z",
        out.wind_profile.iter().map(|r| r[0]).collect(),
    );
    nc.variable(
        "wind_profile_before",
        &["z_wind"],
        "m s-1",
        "mean wind before erosion",
        Data::F64(out.wind_profile.iter().map(|r| r[1]).collect()),
    );
    nc.variable(
        "wind_profile_end",
        &["z_wind"],
        "m s-1",
        "mean wind at the end of the run",
        Data::F64(out.wind_profile.iter().map(|r| r[2]).collect()),
    );
    let meta = |key: &str| -> (&'static str, String) {
        crate::sim::summary_field(key).map_or(("", key.to_string()), |(u, l)| (u, l.to_string()))
    };
    for (key, value) in summary.as_object().into_iter().flatten() {
        let number = match value {
            serde_json::Value::Number(x) => x.as_f64(),
            // A number not reached (time_to_steady_s of an unsteady run).
            serde_json::Value::Null => Some(crate::io::netcdf::FILL),
            serde_json::Value::Bool(b) => {
                nc.variable(key, &[], "1", key, Data::Flag(vec![*b]));
                None
            }
            serde_json::Value::String(t) => {
                nc.global_text(key, t);
                None
            }
            _ => None,
        };
        if let Some(x) = number {
            let (units, long) = meta(key);
            nc.variable(key, &[], units, &long, Data::F64(vec![x]));
        }
    }
    nc
}

/// Where snapshot `index` of a run in `dir` goes.
pub fn snapshot_path(dir: &Path, index: u64) -> std::path::PathBuf {
    dir.join("snapshots")
        .join(format!("snapshot_{index:04}.nc"))
}

/// Write a snapshot as NetCDF (`snapshots/snapshot_NNNN.nc`): the parcels on
/// dimension `parcel`; for the LES also u, v (cell centres `z`) and w (faces
/// `z_face`) over (z, y, x), and the grain mass concentration per cell.
pub fn write_snapshot(dir: &Path, snapshot: &crate::sim::Snapshot) -> Result<(), IoError> {
    let mut nc = NetcdfFile::new("saltation snapshot");
    nc.global_number("time_s", snapshot.time);
    nc.variable(
        "time",
        &[],
        "s",
        "time since the bed became erodible",
        Data::F64(vec![snapshot.time]),
    );
    nc.dimension("parcel", snapshot.x.len());
    for (name, units, long, data) in [
        ("parcel_x", "m", "parcel position, streamwise", &snapshot.x),
        ("parcel_y", "m", "parcel position, spanwise", &snapshot.y),
        ("parcel_z", "m", "parcel height", &snapshot.z),
        (
            "parcel_u",
            "m s-1",
            "parcel velocity, streamwise",
            &snapshot.u,
        ),
        (
            "parcel_v",
            "m s-1",
            "parcel velocity, spanwise",
            &snapshot.v,
        ),
        (
            "parcel_w",
            "m s-1",
            "parcel velocity, vertical",
            &snapshot.w,
        ),
        ("parcel_diameter", "m", "grain diameter", &snapshot.diameter),
        (
            "parcel_grains",
            "1",
            "grains in the parcel",
            &snapshot.grains,
        ),
        ("parcel_mass", "kg", "mass of the parcel", &snapshot.mass),
    ] {
        nc.variable(name, &["parcel"], units, long, Data::F64(data.clone()));
    }
    if let Some(f) = &snapshot.field {
        nc.coordinate("x", "m", "streamwise cell centre", "X", f.x.clone());
        nc.coordinate("y", "m", "spanwise cell centre", "Y", f.y.clone());
        nc.coordinate(
            "z",
            "m",
            "height of the cell centre",
            "Z",
            f.z_centre.clone(),
        );
        nc.coordinate(
            "z_face",
            "m",
            "height of the cell's lower face",
            "",
            f.z_face.clone(),
        );
        let dims = ["z", "y", "x"];
        nc.variable(
            "u",
            &dims,
            "m s-1",
            "resolved streamwise velocity",
            Data::F64(f.u.clone()),
        );
        nc.variable(
            "v",
            &dims,
            "m s-1",
            "resolved spanwise velocity",
            Data::F64(f.v.clone()),
        );
        nc.variable(
            "w",
            &["z_face", "y", "x"],
            "m s-1",
            "resolved vertical velocity",
            Data::F64(f.w.clone()),
        );
        if let Some(c) = &snapshot.grain_concentration {
            nc.variable(
                "grain_concentration",
                &dims,
                "kg m-3",
                "grain mass concentration of the cell",
                Data::F64(c.clone()),
            );
        }
    }
    let path = snapshot_path(dir, snapshot.index);
    fs::create_dir_all(path.parent().expect("a snapshot has a directory")).map_err(io_err(dir))?;
    nc.write(&path)
}

/// Remove the snapshots an earlier run left in `dir`, so a fresh run's
/// snapshots are never mixed with another run's.
pub fn clear_snapshots(dir: &Path) -> Result<(), IoError> {
    let snapshots = dir.join("snapshots");
    let Ok(entries) = fs::read_dir(&snapshots) else {
        return Ok(());
    };
    for e in entries {
        let path = e.map_err(io_err(&snapshots))?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if name.starts_with("snapshot_") && name.ends_with(".nc") {
            fs::remove_file(&path).map_err(io_err(&path))?;
        }
    }
    Ok(())
}
