//! Scenes: the serde boundary. TOML in, a validated [`Scene`] out.
//!
//! A scene file may give any subset of the keys of [`spec::KEYS`]; the rest keep
//! their defaults. `--set section.key=value` overrides are applied to the same
//! tree before validation, so a file and an override are checked alike. Every
//! error names the key, the value and what is accepted.

pub mod spec;

use serde::{Deserialize, Serialize};
use spec::{Accept, DefaultValue, KeySpec, KEYS, SECTIONS};
use std::fmt::Write as _;
use thiserror::Error;
use toml::{Table, Value};

/// A scene that could not be read or is out of range. Display is one line.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SceneError {
    #[error("scene file {path}: {reason}")]
    File { path: String, reason: String },
    #[error("scene is not valid TOML: {0}")]
    Syntax(String),
    #[error("unknown key `{key}` (accepted keys in [{section}]: {accepted})")]
    UnknownKey {
        key: String,
        section: String,
        accepted: String,
    },
    #[error("unknown section `[{section}]` (accepted sections: {accepted})")]
    UnknownSection { section: String, accepted: String },
    #[error("{key} = {value}: expected {expected}")]
    Invalid {
        key: String,
        value: String,
        expected: String,
    },
    #[error("--set {0}: expected section.key=value")]
    BadOverride(String),
}

/// The bed material (`bed.material`): naming it sets the defaults of the keys
/// in [`Material::preset`], which the scene file and `--set` still override.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Material {
    Snow,
    Sand,
}

impl Material {
    pub fn parse(name: &str) -> Option<Material> {
        match name {
            "snow" => Some(Material::Snow),
            "sand" => Some(Material::Sand),
            _ => None,
        }
    }

    /// The keys a material sets, with their values. Snow: the built-in
    /// defaults (ice grains of 200 µm in cold air; Comola & Lehning 2017).
    /// Sand (docs/model.md §1): quartz grains (ρ_p = 2650 kg m⁻³) of 250 µm,
    /// the reference size of Bagnold (1941); air at 20 °C (ρ_f = 1.20 kg m⁻³,
    /// ν_f = 1.50×10⁻⁵ m² s⁻¹); the rough-wall roughness z₀ = d/30 of a bed
    /// of 250 µm grains (Bagnold 1941, after Nikuradse); the rebound
    /// probability plateau P_m = 0.95 (Anderson & Haff 1991, as in COMSALT,
    /// Kok & Renno 2009); and the flux and profile tops at 1 m, since sand
    /// saltates higher (a 0.15 m top cut its Q by 4–14 %). Every other
    /// constant (splash, entrainment) stays the snow calibration.
    pub fn preset(self) -> &'static [(&'static str, f64)] {
        match self {
            Material::Snow => &[
                ("bed.grain_density", 918.4),
                ("bed.mean_diameter", 2e-4),
                ("bed.roughness_length", 1e-5),
                ("fluid.density", 1.34),
                ("fluid.kinematic_viscosity", 1.24e-5),
                ("rebound.max_probability", 0.9),
                ("output.flux_top", 0.15),
                ("output.profile_top", 0.3),
            ],
            Material::Sand => &[
                ("bed.grain_density", 2650.0),
                ("bed.mean_diameter", 2.5e-4),
                ("bed.roughness_length", 2.5e-4 / 30.0),
                ("fluid.density", 1.2),
                ("fluid.kinematic_viscosity", 1.5e-5),
                ("rebound.max_probability", 0.95),
                ("output.flux_top", 1.0),
                ("output.profile_top", 1.0),
            ],
        }
    }
}

/// Which wind the grains see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowModel {
    Prescribed,
    Column,
    Les,
    Auto,
}

impl FlowModel {
    pub fn name(self) -> &'static str {
        match self {
            FlowModel::Prescribed => "prescribed",
            FlowModel::Column => "column",
            FlowModel::Les => "les",
            FlowModel::Auto => "auto",
        }
    }
}

/// Stochastic turbulence seen by grains in the column model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Switch {
    Off,
    On,
    Auto,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ColumnScheme {
    Transient,
    QuasiSteady,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Closure {
    Lasd,
    Smagorinsky,
}

/// What the LES holds when the bed becomes erodible (`les.initial`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LesInitial {
    /// The steady saltation state of the column model of the same scene.
    Column,
    /// The particle-free wind, no grains aloft.
    LogLaw,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    Exponential,
    Euler,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSection {
    pub model: FlowModel,
    pub turbulence: Switch,
    pub turbulence_intensity: f64,
    pub turbulence_vertical_share: f64,
    pub turbulence_time_scale: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Forcing {
    pub u_star: f64,
    /// Seed the run with the steady saltation of this friction velocity (0: off).
    pub seed_u_star: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    pub density: f64,
    pub kinematic_viscosity: f64,
    pub gravity: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BedSection {
    /// The material whose constants the other keys default to (`snow`, `sand`).
    pub material: Material,
    pub grain_density: f64,
    pub mean_diameter: f64,
    pub diameter_sd: f64,
    pub min_diameter: f64,
    pub roughness_length: f64,
    pub threshold_coefficient: f64,
    pub cohesion_energy: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntrainmentSection {
    pub coefficient: f64,
    pub launch_height_diameters: f64,
    pub speed_mean_ustar: f64,
    pub speed_sd_ustar: f64,
    pub angle_sd_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReboundSection {
    pub max_probability: f64,
    pub probability_rate: f64,
    pub energy_fraction: f64,
    pub angle_mean_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplashSection {
    pub friction_energy_factor: f64,
    pub friction_momentum_fraction: f64,
    pub mass_energy_correlation: f64,
    pub mass_speed_correlation: f64,
    pub mean_cos_vertical: f64,
    pub mean_cos_horizontal: f64,
    pub speed_coefficient: f64,
    pub speed_exponent: f64,
    pub angle_mean_deg: f64,
    pub horizontal_angle_sd_deg: f64,
    pub min_angle_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColumnSection {
    pub nz: i64,
    pub first_cell: f64,
    pub scheme: ColumnScheme,
    pub max_mixing_length: f64,
    pub relaxation_time: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LesSection {
    pub nx: i64,
    pub ny: i64,
    pub nz: i64,
    pub stretching: f64,
    pub cfl: f64,
    pub diffusion_number: f64,
    pub closure: Closure,
    pub smagorinsky_constant: f64,
    pub closure_interval: i64,
    pub noise: f64,
    pub initial: LesInitial,
    pub precursor: String,
    pub precursor_time: f64,
    /// Ranks share the grain step of the lowest rank's parcels
    /// (`grains::share`).
    pub share_grain_work: bool,
    pub force_sums: ForceSumMode,
    /// Grains get a stochastic sub-grid velocity (`grains::turbulence`).
    pub grain_subgrid_turbulence: bool,
    /// The air the grains sample (`les.grain_air`).
    pub grain_air: GrainAir,
    /// What the grains' sub-grid velocity leaves to the resolved eddies
    /// (`les.grain_subgrid_split`).
    pub grain_subgrid_split: SubgridSplit,
}

/// How the grains' sub-grid velocity shares the surface layer's turbulence
/// with the resolved velocity (`les.grain_subgrid_split`; docs/model.md §5.8a).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SubgridSplit {
    /// Each component's variance is the surface layer's less the resolved
    /// variance the grains sample (Weil, Sullivan & Moeng 2004).
    Variance,
    /// As `Variance`, and at most the share of the surface layer's variance
    /// that the resolved eddies leave of the shear stress, so that resolved
    /// and modelled parts together carry no more flux than the surface layer.
    Flux,
}

/// The air the LES's grains sample (`les.grain_air`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GrainAir {
    /// The resolved velocity at each grain (interpolated from the grid).
    Resolved,
    /// The plane-mean wind of each grain's height, as the column's grains
    /// see the air: a diagnostic that takes the resolved fluctuations out of
    /// what the grains feel while the air still feels the grains.
    Mean,
}

/// How the grains' forces are summed onto the LES's nodes (`les.force_sums`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ForceSumMode {
    /// Floating-point sums in the order of the parcels in memory.
    Float,
    /// Exact fixed-point sums (`numerics::FixedSum`): the same bits in any
    /// order, on any number of ranks or threads.
    Exact,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NumericsSection {
    pub dt: f64,
    pub integrator: Integrator,
    pub parcel_mass: f64,
    /// Parcels per LES grid column that set the parcel mass (0: off;
    /// `sim::resolve_parcel_mass`).
    pub parcels_per_column: f64,
    pub seed: i64,
    pub random: RandomDraws,
}

/// The shortest run whose record can be averaged (`run.averaging =
/// "record"`) [s]: `stats::record::MIN_WINDOW_SAMPLES` samples at
/// `stats::record::RECORD_SPACING` (a test there holds the two together).
pub const MIN_RECORD_SPAN: f64 = 10.0;

/// What the summary's means and the steady test cover (`run.averaging`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Averaging {
    /// The last `run.window`, in ten blocks (`stats::Statistics::window`).
    Window,
    /// The longest steady tail of the whole record (`stats::record::record_window`).
    Record,
}

/// Where the random draws come from (`numerics.random`; src/random.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RandomDraws {
    /// One generator, drawn in the order of parcels, impacts and patches.
    Sequential,
    /// One generator per parcel, impact and patch, keyed by (seed, step, id).
    Keyed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub spinup: f64,
    pub duration: f64,
    pub window: f64,
    pub stop_when_steady: bool,
    pub steady_tolerance: f64,
    pub averaging: Averaging,
    pub checkpoint_interval: f64,
    pub max_parcels: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    pub layer_thickness: f64,
    pub profile_top: f64,
    pub flux_top: f64,
    pub log_law_height: f64,
    pub sample_interval: f64,
    pub snapshot_interval: f64,
}

/// A complete, validated scene. Build it with [`Scene::default`],
/// [`Scene::from_toml_str`] (or `run_files::load_scene`); then every value is in range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub flow: FlowSection,
    pub forcing: Forcing,
    pub fluid: Fluid,
    pub bed: BedSection,
    pub entrainment: EntrainmentSection,
    pub rebound: ReboundSection,
    pub splash: SplashSection,
    pub domain: DomainSection,
    pub column: ColumnSection,
    pub les: LesSection,
    pub numerics: NumericsSection,
    pub run: RunSection,
    pub output: OutputSection,
}

/// A TOML error on one line: where it is, then what is wrong (toml prints the
/// offending source line in between, which a one-line message leaves out).
pub fn one_line(e: &toml::de::Error) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    match (lines.first(), lines.last()) {
        (Some(first), Some(last)) if first != last => format!("{first}: {last}"),
        (Some(first), _) => first.to_string(),
        _ => String::new(),
    }
}

/// A TOML error of a scene file on one line, naming a duplicate key. The
/// parser says only "duplicate key" (with its line); the key is in the
/// error's span. It is named as the scene key `section.key`: the span's own
/// text, qualified by a dotted key on its line or by the `[section]` above
/// it (a section given twice is named by its header).
fn toml_message(e: &toml::de::Error, text: &str) -> String {
    let line = one_line(e);
    if !e.message().contains("duplicate key") {
        return line;
    }
    let Some(span) = e.span() else {
        return line;
    };
    let Some(name) = text.get(span.clone()) else {
        return line;
    };
    let unquote = |k: &str| {
        k.split('.')
            .map(|p| p.trim().trim_matches(|c| c == '"' || c == '\''))
            .collect::<Vec<_>>()
            .join(".")
    };
    let name = unquote(name);
    let line_start = text
        .get(..span.start)
        .and_then(|b| b.rfind('\n'))
        .map_or(0, |i| i + 1);
    let above = text.get(..line_start).unwrap_or("");
    let source_line = text
        .get(line_start..)
        .and_then(|l| l.lines().next())
        .unwrap_or("")
        .trim();
    let key = if source_line.starts_with('[') {
        name
    } else {
        let dotted = source_line.split_once('=').map(|(k, _)| unquote(k));
        let section = above
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('[') && !l.starts_with("[["))
            .map(|l| unquote(l.trim_start_matches('[').split(']').next().unwrap_or("")));
        match (dotted, section) {
            (Some(d), Some(s)) if d.ends_with(&name) => format!("{s}.{d}"),
            (Some(d), None) if d.ends_with(&name) => d,
            (_, Some(s)) => format!("{s}.{name}"),
            _ => name,
        }
    };
    format!("{line} `{key}`")
}

fn default_value(d: DefaultValue) -> Value {
    match d {
        DefaultValue::Float(x) => Value::Float(x),
        DefaultValue::Int(i) => Value::Integer(i),
        DefaultValue::Bool(b) => Value::Boolean(b),
        DefaultValue::Str(s) => Value::String(s.to_string()),
    }
}

/// The default scene as a TOML tree (built from the key table).
pub fn default_tree() -> Table {
    let mut root = Table::new();
    for k in KEYS {
        let (section, key) = k.path.split_once('.').expect("key paths are section.key");
        let sec = root
            .entry(section.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        if let Value::Table(t) = sec {
            t.insert(key.to_string(), default_value(k.default));
        }
    }
    root
}

fn show_value(v: &Value) -> String {
    match v {
        Value::String(s) => format!("\"{s}\""),
        Value::Float(x) => spec::fmt_num(*x),
        other => other.to_string(),
    }
}

fn accepted_keys(section: &str) -> String {
    KEYS.iter()
        .filter_map(|k| k.path.strip_prefix(&format!("{section}.")))
        .collect::<Vec<_>>()
        .join(", ")
}

fn accepted_sections() -> String {
    SECTIONS
        .iter()
        .map(|(s, _)| *s)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Check one value against its key's type and range; returns it normalised
/// (integers given for float keys become floats).
fn check_value(spec: &KeySpec, v: &Value) -> Result<Value, SceneError> {
    let invalid = || SceneError::Invalid {
        key: spec.path.to_string(),
        value: show_value(v),
        expected: spec::describe_accept(spec),
    };
    match (spec.default, spec.accept) {
        (DefaultValue::Float(_), Accept::Range { .. })
        | (DefaultValue::Int(_), Accept::Range { .. }) => {
            let is_int_key = matches!(spec.default, DefaultValue::Int(_));
            let x = match v {
                Value::Float(x) if !is_int_key => *x,
                Value::Integer(i) => *i as f64,
                Value::Float(x) if is_int_key && x.fract() == 0.0 && x.is_finite() => *x,
                _ => return Err(invalid()),
            };
            if let Accept::Range {
                min,
                max,
                open_min,
                open_max,
            } = spec.accept
            {
                let above = if open_min { x > min } else { x >= min };
                let below = if open_max { x < max } else { x <= max };
                if !(x.is_finite() && above && below) {
                    return Err(invalid());
                }
            }
            Ok(if is_int_key {
                Value::Integer(x as i64)
            } else {
                Value::Float(x)
            })
        }
        (_, Accept::Choice(choices)) => match v {
            Value::String(s) if choices.contains(&s.as_str()) => Ok(v.clone()),
            _ => Err(invalid()),
        },
        (_, Accept::Flag) => match v {
            Value::Boolean(_) => Ok(v.clone()),
            _ => Err(invalid()),
        },
        (_, Accept::Text) => match v {
            Value::String(s) if !s.trim().is_empty() => Ok(v.clone()),
            _ => Err(invalid()),
        },
        _ => Err(invalid()),
    }
}

/// Set `path` in the tree after checking that it is a key and the value fits.
fn set_checked(tree: &mut Table, path: &str, v: &Value) -> Result<(), SceneError> {
    let (section, key) = path
        .split_once('.')
        .ok_or_else(|| SceneError::BadOverride(path.to_string()))?;
    if !SECTIONS.iter().any(|(s, _)| *s == section) {
        return Err(SceneError::UnknownSection {
            section: section.to_string(),
            accepted: accepted_sections(),
        });
    }
    let spec = spec::find(path).ok_or_else(|| SceneError::UnknownKey {
        key: path.to_string(),
        section: section.to_string(),
        accepted: accepted_keys(section),
    })?;
    let value = check_value(spec, v)?;
    if let Some(Value::Table(t)) = tree.get_mut(section) {
        t.insert(key.to_string(), value);
    }
    Ok(())
}

/// Set `bed.material` to `value` (checked) and every key of its preset.
fn apply_material(tree: &mut Table, value: &Value) -> Result<(), SceneError> {
    set_checked(tree, "bed.material", value)?;
    let material = value
        .as_str()
        .and_then(Material::parse)
        .expect("bed.material was checked against its choices");
    for (key, v) in material.preset() {
        set_checked(tree, key, &Value::Float(*v))?;
    }
    Ok(())
}

/// Parse the right-hand side of `--set key=value` as a TOML value; a bare word
/// that is not TOML is taken as a string (so `--set flow.model=les` works).
fn parse_override_value(raw: &str) -> Value {
    let trimmed = raw.trim();
    match toml::from_str::<Table>(&format!("v = {trimmed}")) {
        Ok(mut t) => t.remove("v").unwrap_or(Value::String(trimmed.to_string())),
        Err(_) => Value::String(trimmed.to_string()),
    }
}

impl Default for Scene {
    fn default() -> Self {
        Scene::from_tree(default_tree()).expect("the default scene is valid")
    }
}

impl Scene {
    /// Read a scene from TOML text, apply `overrides` (`section.key=value`), validate.
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
        let given: Table =
            toml::from_str(text).map_err(|e| SceneError::Syntax(toml_message(&e, text)))?;
        let mut tree = default_tree();
        // A material named in the file or on the command line sets its
        // defaults first; the file's values and the overrides come after.
        let in_file = given.get("bed").and_then(|b| b.get("material")).cloned();
        if let Some(m) = Self::material_overridden(overrides).or(in_file) {
            apply_material(&mut tree, &m)?;
        }
        for (section, body) in &given {
            let Value::Table(body) = body else {
                return Err(SceneError::Invalid {
                    key: section.clone(),
                    value: show_value(body),
                    expected: "a [section] table".into(),
                });
            };
            if !SECTIONS.iter().any(|(s, _)| s == section) {
                return Err(SceneError::UnknownSection {
                    section: section.clone(),
                    accepted: accepted_sections(),
                });
            }
            for (key, v) in body {
                set_checked(&mut tree, &format!("{section}.{key}"), v)?;
            }
        }
        Self::apply_overrides(&mut tree, overrides)?;
        Scene::from_tree(tree)
    }

    /// A copy of this scene with overrides applied and validated.
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Scene, SceneError> {
        let mut tree = self.to_tree();
        // Switching the material resets its keys to the material's values
        // first; the other overrides come after.
        if let Some(m) = Self::material_overridden(overrides) {
            apply_material(&mut tree, &m)?;
        }
        Self::apply_overrides(&mut tree, overrides)?;
        Scene::from_tree(tree)
    }

    /// The last `bed.material` among the overrides, as a value.
    fn material_overridden(overrides: &[String]) -> Option<Value> {
        overrides
            .iter()
            .filter_map(|o| o.split_once('='))
            .filter(|(k, _)| k.trim() == "bed.material")
            .map(|(_, v)| parse_override_value(v))
            .next_back()
    }

    fn apply_overrides(tree: &mut Table, overrides: &[String]) -> Result<(), SceneError> {
        for o in overrides {
            let (path, raw) = o
                .split_once('=')
                .ok_or_else(|| SceneError::BadOverride(o.clone()))?;
            let path = path.trim();
            if !path.contains('.') || raw.trim().is_empty() {
                return Err(SceneError::BadOverride(o.clone()));
            }
            set_checked(tree, path, &parse_override_value(raw))?;
        }
        Ok(())
    }

    /// The scene as a TOML tree.
    pub fn to_tree(&self) -> Table {
        Table::try_from(self).expect("a scene serialises")
    }

    /// The scene as TOML text (what a run directory stores as `scene.toml`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scene serialises")
    }

    /// The keys whose values differ from the built-in default, as TOML text:
    /// what identifies the scene across versions of the code, since a key
    /// added later (with a default that keeps the old behaviour) does not
    /// appear in it. Sweep fingerprints are made of it.
    pub fn non_default_toml(&self) -> String {
        let default = default_tree();
        let mut out = Table::new();
        for (section, body) in self.to_tree() {
            let (Value::Table(body), Some(Value::Table(base))) = (body, default.get(&section))
            else {
                continue;
            };
            let changed: Table = body
                .into_iter()
                .filter(|(k, v)| base.get(k) != Some(v))
                .collect();
            if !changed.is_empty() {
                out.insert(section, Value::Table(changed));
            }
        }
        toml::to_string(&out).expect("a table serialises")
    }

    /// Whether `text` (a stored `scene.toml`, perhaps written by an older
    /// version) describes this scene: parsed with today's defaults for keys it
    /// lacks, it gives the same scene. A key that no longer exists, or any
    /// other difference, makes it another scene.
    pub fn is_described_by(&self, text: &str) -> bool {
        Scene::from_toml_str(text, &[]).is_ok_and(|stored| stored.to_toml() == self.to_toml())
    }

    /// Whether a run of this scene may continue a checkpoint whose scene is
    /// `text`: the same scene ([`Scene::is_described_by`]), or the same but
    /// for a longer `run.duration`, so that a finished record can be
    /// lengthened afterwards (a slow swing that a first record turned out too
    /// short for) without redoing what it holds. Nothing else a run computes
    /// reads `run.duration` — only the reporting interval of progress — so
    /// the lengthened run is the longer run. `Err` says, in a sentence, why not.
    pub fn may_continue(&self, text: &str) -> Result<(), String> {
        const ANOTHER: &str = "the checkpoint belongs to another scene (scene.toml differs); run without --resume or with the original scene";
        let Ok(stored) = Scene::from_toml_str(text, &[]) else {
            return Err(ANOTHER.into());
        };
        let mine = self.to_toml();
        if stored.to_toml() == mine {
            return Ok(());
        }
        let mut lengthened = stored.clone();
        lengthened.run.duration = self.run.duration;
        if lengthened.to_toml() != mine {
            return Err(ANOTHER.into());
        }
        if self.run.duration < stored.run.duration {
            return Err(format!(
                "run.duration = {} s is shorter than the checkpointed run's {} s: a resumed run may lengthen its record, never shorten it (run without --resume for a shorter run)",
                spec::fmt_num(self.run.duration),
                spec::fmt_num(stored.run.duration)
            ));
        }
        Ok(())
    }

    fn from_tree(tree: Table) -> Result<Scene, SceneError> {
        let scene: Scene = Value::Table(tree)
            .try_into()
            .map_err(|e: toml::de::Error| SceneError::Syntax(e.to_string()))?;
        scene.check_consistency()?;
        Ok(scene)
    }

    /// Checks that involve more than one key.
    fn check_consistency(&self) -> Result<(), SceneError> {
        let b = &self.bed;
        if b.diameter_sd > 0.0 && b.min_diameter >= b.mean_diameter {
            return Err(SceneError::Invalid {
                key: "bed.min_diameter".into(),
                value: spec::fmt_num(b.min_diameter),
                expected: format!(
                    "a diameter below bed.mean_diameter = {} m for a lognormal bed",
                    spec::fmt_num(b.mean_diameter)
                ),
            });
        }
        if b.grain_density <= self.fluid.density {
            return Err(SceneError::Invalid {
                key: "bed.grain_density".into(),
                value: spec::fmt_num(b.grain_density),
                expected: format!(
                    "a density above fluid.density = {} kg m-3",
                    spec::fmt_num(self.fluid.density)
                ),
            });
        }
        if self.numerics.parcels_per_column > 0.0
            && matches!(self.flow.model, FlowModel::Column | FlowModel::Prescribed)
        {
            return Err(SceneError::Invalid {
                key: "numerics.parcels_per_column".into(),
                value: spec::fmt_num(self.numerics.parcels_per_column),
                expected: format!(
                    "0 for flow.model = \"{}\", which has no LES grid columns (set numerics.parcel_mass instead)",
                    self.flow.model.name()
                ),
            });
        }
        if self.run.window > self.run.duration {
            return Err(SceneError::Invalid {
                key: "run.window".into(),
                value: spec::fmt_num(self.run.window),
                expected: format!(
                    "a window no longer than run.duration = {} s",
                    spec::fmt_num(self.run.duration)
                ),
            });
        }
        let record_span = MIN_RECORD_SPAN;
        if self.run.averaging == Averaging::Record && self.run.duration < record_span {
            return Err(SceneError::Invalid {
                key: "run.duration".into(),
                value: spec::fmt_num(self.run.duration),
                expected: format!(
                    "at least {} s with run.averaging = \"record\" (20 samples of its 0.5 s record)",
                    spec::fmt_num(record_span)
                ),
            });
        }
        if self.output.sample_interval * 4.0 > self.run.window {
            return Err(SceneError::Invalid {
                key: "output.sample_interval".into(),
                value: spec::fmt_num(self.output.sample_interval),
                expected: format!(
                    "at most a quarter of run.window = {} s",
                    spec::fmt_num(self.run.window)
                ),
            });
        }
        if self.numerics.dt > self.output.sample_interval {
            return Err(SceneError::Invalid {
                key: "numerics.dt".into(),
                value: spec::fmt_num(self.numerics.dt),
                expected: format!(
                    "a step no longer than output.sample_interval = {} s",
                    spec::fmt_num(self.output.sample_interval)
                ),
            });
        }
        for (key, top) in [
            ("output.profile_top", self.output.profile_top),
            ("output.flux_top", self.output.flux_top),
            ("column.first_cell", self.column.first_cell),
        ] {
            if top > self.domain.lz {
                return Err(SceneError::Invalid {
                    key: key.into(),
                    value: spec::fmt_num(top),
                    expected: format!(
                        "a height no larger than domain.lz = {} m",
                        spec::fmt_num(self.domain.lz)
                    ),
                });
            }
        }
        if self.output.layer_thickness > self.output.profile_top {
            return Err(SceneError::Invalid {
                key: "output.layer_thickness".into(),
                value: spec::fmt_num(self.output.layer_thickness),
                expected: format!(
                    "a thickness no larger than output.profile_top = {} m",
                    spec::fmt_num(self.output.profile_top)
                ),
            });
        }
        let z0 = b.roughness_length;
        if 0.5 * self.column.first_cell <= z0 {
            return Err(SceneError::Invalid {
                key: "column.first_cell".into(),
                value: spec::fmt_num(self.column.first_cell),
                expected: format!(
                    "more than twice bed.roughness_length = {} m (the first level must lie above z0)",
                    spec::fmt_num(z0)
                ),
            });
        }
        if self.column.first_cell * self.column.nz as f64 > self.domain.lz {
            return Err(SceneError::Invalid {
                key: "column.nz".into(),
                value: self.column.nz.to_string(),
                expected: format!(
                    "at most domain.lz / column.first_cell = {:.0} cells",
                    (self.domain.lz / self.column.first_cell).floor()
                ),
            });
        }
        for (key, n) in [("les.nx", self.les.nx), ("les.ny", self.les.ny)] {
            if n % 2 != 0 {
                return Err(SceneError::Invalid {
                    key: key.into(),
                    value: n.to_string(),
                    expected: "an even number of cells".into(),
                });
            }
        }
        Ok(())
    }
}

/// The default scene as commented TOML: every key with its unit, default and
/// accepted range. Parsing this text gives the default scene back.
pub fn documented_default() -> String {
    let mut out = String::new();
    out.push_str(
        "# saltation: the built-in default scene.\n\
         # SI units throughout. Every key may be omitted (its default is used) or\n\
         # overridden on the command line with --set section.key=value.\n",
    );
    for (section, about) in SECTIONS {
        let _ = writeln!(out, "\n# {about}\n[{section}]");
        for k in KEYS
            .iter()
            .filter(|k| k.path.starts_with(&format!("{section}.")))
        {
            let key = &k.path[section.len() + 1..];
            let unit = if k.unit == "-" {
                String::new()
            } else {
                format!(" [{}]", k.unit)
            };
            let _ = writeln!(out, "# {}{unit}; {}", k.doc, spec::describe_accept(k));
            let _ = writeln!(out, "{key} = {}", show_value(&default_value(k.default)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_default_toml_holds_exactly_the_changed_keys() {
        assert_eq!(Scene::default().non_default_toml(), "");
        let s = Scene::default()
            .with_overrides(&["forcing.u_star=0.55".into(), "les.nx=16".into()])
            .unwrap();
        let t: Table = toml::from_str(&s.non_default_toml()).unwrap();
        assert_eq!(t.len(), 2, "{t:?}");
        assert_eq!(t["forcing"]["u_star"].as_float(), Some(0.55));
        assert_eq!(t["les"]["nx"].as_integer(), Some(16));
    }

    #[test]
    fn a_stored_scene_from_before_a_key_existed_still_describes_the_scene() {
        let s = Scene::default()
            .with_overrides(&["forcing.u_star=0.55".into()])
            .unwrap();
        let text = s.to_toml();
        assert!(s.is_described_by(&text));
        // An older version knew no output.log_law_height: its scene.toml
        // lacks the line, and today's default fills it in.
        let older: String = text
            .lines()
            .filter(|l| !l.starts_with("log_law_height"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(older, text);
        assert!(s.is_described_by(&older));
        // Any value changed, or a key today's code does not know: another scene.
        assert!(!s.is_described_by(&text.replace("u_star = 0.55", "u_star = 0.56")));
        assert!(!s.is_described_by(&format!("{text}\n[bed]\nno_such_key = 1\n")));
        assert!(!Scene::default().is_described_by(&text));
    }

    fn leaf_paths(t: &Table) -> Vec<String> {
        let mut v = Vec::new();
        for (s, body) in t {
            if let Value::Table(b) = body {
                for k in b.keys() {
                    v.push(format!("{s}.{k}"));
                }
            }
        }
        v.sort();
        v
    }

    #[test]
    fn every_field_of_scene_has_a_spec_and_back() {
        let from_struct = leaf_paths(&Scene::default().to_tree());
        let mut from_spec: Vec<String> = KEYS.iter().map(|k| k.path.to_string()).collect();
        from_spec.sort();
        assert_eq!(from_struct, from_spec);
    }

    #[test]
    fn documented_default_parses_back_to_default() {
        let s = Scene::from_toml_str(&documented_default(), &[]).unwrap();
        assert_eq!(s, Scene::default());
    }

    #[test]
    fn overrides_are_validated() {
        let s = Scene::default()
            .with_overrides(&["forcing.u_star=0.6".into(), "flow.model=les".into()])
            .unwrap();
        assert_eq!(s.forcing.u_star, 0.6);
        assert_eq!(s.flow.model, FlowModel::Les);
        let e = Scene::default()
            .with_overrides(&["bed.mean_diameter=-1".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bed.mean_diameter") && e.contains("-1") && e.contains("(0, 0.01]"),
            "{e}"
        );
        let e = Scene::from_toml_str("[bed]\nmean_diameter = nan\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("NaN") && e.contains("bed.mean_diameter"), "{e}");
    }

    #[test]
    fn a_duplicate_key_is_named_with_its_line() {
        let cases = [
            (
                "[forcing]\nu_star = 0.4\n\n[bed]\nmean_diameter = 2e-4\nmean_diameter = 3e-4\n",
                "line 6",
                "`bed.mean_diameter`",
            ),
            (
                "[bed]\n\"mean_diameter\" = 2e-4\n  mean_diameter = 3e-4\n",
                "line 3",
                "`bed.mean_diameter`",
            ),
            (
                "bed.mean_diameter = 2e-4\nbed.mean_diameter = 3e-4\n",
                "line 2",
                "`bed.mean_diameter`",
            ),
            (
                "[bed]\nmean_diameter = 2e-4\n[bed.extra]\nx = 1\nx = 2\n",
                "line 5",
                "`bed.extra.x`",
            ),
            (
                "[forcing]\nu_star = 0.4\n[forcing]\nu_star = 0.5\n",
                "line 3",
                "`forcing`",
            ),
        ];
        for (text, line, key) in cases {
            let e = Scene::from_toml_str(text, &[]).unwrap_err().to_string();
            assert!(!e.contains('\n'), "{e}");
            assert!(
                e.contains(line) && e.contains(&format!("duplicate key {key}")),
                "{text:?}: {e}"
            );
        }
    }

    fn value_of(scene: &Scene, key: &str) -> f64 {
        let (section, name) = key.split_once('.').unwrap();
        scene.to_tree()[section][name].as_float().unwrap()
    }

    #[test]
    fn the_snow_preset_is_the_built_in_default() {
        let d = Scene::default();
        assert_eq!(d.bed.material, Material::Snow);
        for (key, v) in Material::Snow.preset() {
            assert_eq!(value_of(&d, key), *v, "{key}");
        }
        // Both presets set the same keys.
        let keys = |m: Material| m.preset().iter().map(|(k, _)| *k).collect::<Vec<_>>();
        assert_eq!(keys(Material::Snow), keys(Material::Sand));
    }

    #[test]
    fn a_material_sets_its_defaults_and_the_file_and_set_still_win() {
        let sand = Scene::from_toml_str("[bed]\nmaterial = \"sand\"\n", &[]).unwrap();
        for (key, v) in Material::Sand.preset() {
            assert_eq!(value_of(&sand, key), *v, "{key}");
        }
        // A value in the file wins over the material, whichever comes first
        // in the file, and --set wins over both.
        let text = "[bed]\ngrain_density = 2600.0\nmaterial = \"sand\"\n";
        let s = Scene::from_toml_str(text, &["fluid.density=1.1".into()]).unwrap();
        assert_eq!(s.bed.grain_density, 2600.0);
        assert_eq!(s.fluid.density, 1.1);
        assert_eq!(s.bed.mean_diameter, 2.5e-4);
        // Naming the material on the command line works on a file too.
        let s = Scene::from_toml_str(
            "[bed]\ngrain_density = 2600.0\n",
            &["bed.material=sand".into()],
        )
        .unwrap();
        assert_eq!((s.bed.grain_density, s.output.flux_top), (2600.0, 1.0));
        // Switching an existing scene (a sweep axis) resets the material's keys.
        let back = sand.with_overrides(&["bed.material=snow".into()]).unwrap();
        assert_eq!(back, Scene::default());
        // The stored scene describes itself.
        assert!(sand.is_described_by(&sand.to_toml()));
        assert_eq!(Scene::from_toml_str(&sand.to_toml(), &[]).unwrap(), sand);
        // An unknown material is refused, naming the choices.
        let e = Scene::from_toml_str("", &["bed.material=basalt".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bed.material") && e.contains("snow, sand"),
            "{e}"
        );
    }
}
