//! `saltation calibrate`: one global value of a column-only scene key, fitted
//! so that the column model reproduces an LES table case by case, and tested
//! on LES cases held back from the fit.
//!
//! The column model and the LES share the bed, grain and splash code, so
//! only what the column represents instead of resolving may be calibrated:
//! keys of the sections `flow` and `column` (the intensity of the stochastic
//! turbulence the grains see, the mixing length's bound, ...). A bed or
//! splash key would fit the shared physics to one flow's errors, so it is
//! refused.
//!
//! **Objective.** With r_Q = Q_column/Q_LES − 1 and r_u = u\*,eq,column /
//! u\*,eq,LES − 1 per training case, the cost is the mean of r_Q² + r_u²
//! over the training cases: the sum of the squared RMS relative errors, the
//! measure the targets are stated in (within 10 % in Q and in u\*,eq).
//! Relative rather than logarithmic errors keep a column case with no
//! saltation (Q = 0) finite. Every case counts alike: weighting by the LES's
//! window standard deviations would hand the fit to u\*,eq, whose spread is
//! a tenth of Q's, whatever the parameter does to Q.
//!
//! **Which u\*,eq.** By default ([`Friction::Surface`]) each model's own
//! u\*,eq: the column's air stress at the bed on its grid, the LES's
//! plane mean of its wall model's local stresses at z₁. The latter also
//! counts the resolved fluctuations of the wind at z₁, which the column
//! cannot have (docs/model.md (7.2a)). [`Friction::LogLaw`] compares the
//! log-law friction velocity of the mean wind at the reference height
//! instead (`u_star_eq_log_m_s`, docs/model.md (7.2)), the same definition
//! in both models.
//!
//! **Search.** [`search::minimise`]: a uniform scan of the bounds, then
//! argmin's Brent method on the bracket of the best scanned point.
//!
//! **Runs.** Each evaluated value is a sweep directory of the column sweep
//! with `KEY=VALUE` added to every case (`OUT/evaluations/KEY=VALUE/`),
//! holding only the cases matched to LES rows. Cases land as they finish, so
//! an interrupted calibration rerun with the same command reruns nothing it
//! finished: the search is deterministic and finds its finished evaluations.

pub mod search;

use crate::fit::{KeyValue, Table, TableRow};
use crate::io::IoError;
use crate::scene::FlowModel;
use crate::sweep::{Case, Sweep, SweepError};
use search::{Evaluation, Search, SearchSettings};
use std::path::{Path, PathBuf};

/// Why a calibration could not run.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error("calibrate: {0}")]
    Invalid(String),
    #[error(transparent)]
    Table(#[from] crate::fit::FitError),
    #[error(transparent)]
    Sweep(#[from] SweepError),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("calibrate: {key} = {value}: case {case} failed: {error}")]
    CaseFailed {
        key: String,
        value: f64,
        case: String,
        error: String,
    },
    #[error("calibrate: interrupted at {key} = {value}; rerun the same command to resume (finished cases are kept in {dir})")]
    Interrupted {
        key: String,
        value: f64,
        dir: String,
    },
}

/// The part an LES case plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// In the objective.
    Train,
    /// Scored at the calibrated value only: the test of the fit.
    HeldBack,
    /// Left out on the user's word (`--exclude`), e.g. a case at threshold
    /// where the relative error in Q measures the threshold, not the flow.
    Excluded,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Train => "train",
            Role::HeldBack => "held-back",
            Role::Excluded => "excluded",
        }
    }
}

/// `KEY=VALUE`: LES rows whose input `KEY` equals `VALUE` train the fit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Filter {
    pub key: String,
    pub value: f64,
}

impl Filter {
    pub fn parse(text: &str) -> Result<Filter, CalibrateError> {
        let bad = || {
            CalibrateError::Invalid(format!(
                "--train `{text}`: expected KEY=NUMBER with KEY an input column of the LES table, e.g. bed.diameter_sd=0"
            ))
        };
        let (k, v) = text.split_once('=').ok_or_else(bad)?;
        let value: f64 = v.trim().parse().map_err(|_| bad())?;
        if k.trim().is_empty() || !value.is_finite() {
            return Err(bad());
        }
        Ok(Filter {
            key: k.trim().to_string(),
            value,
        })
    }
}

/// The training rule of the reference study's design: the uniform,
/// cohesionless beds (S1 and S2) train, the rest (S3, S4) are held back.
pub fn default_train_filters() -> Vec<Filter> {
    vec![
        Filter {
            key: "bed.diameter_sd".into(),
            value: 0.0,
        },
        Filter {
            key: "bed.cohesion_energy".into(),
            value: 0.0,
        },
    ]
}

/// Which equilibrium friction velocity the calibration compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Friction {
    /// Each model's own u\*,eq (`u_star_eq_m_s`): the window mean of u\*,s.
    #[default]
    Surface,
    /// The log-law friction velocity of the mean wind at the reference
    /// height (`u_star_eq_log_m_s`, docs/model.md (7.2)).
    LogLaw,
}

impl Friction {
    /// The table column that holds it.
    pub fn column(self) -> &'static str {
        match self {
            Friction::Surface => crate::fit::U_STAR_EQ,
            Friction::LogLaw => crate::fit::U_STAR_EQ_LOG,
        }
    }

    /// The stem of its names in `cases.csv` (`u_star_eq_les_m_s`, ...).
    fn stem(self) -> &'static str {
        match self {
            Friction::Surface => "u_star_eq",
            Friction::LogLaw => "u_star_eq_log",
        }
    }
}

/// One LES case and the column case that stands for it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Target {
    /// The LES table's case id (`line N` where it has no `case` column).
    pub les_case: String,
    /// The id of the column sweep's case with the same inputs.
    pub column_case: String,
    pub role: Role,
    pub u_star: f64,
    pub diameter: f64,
    pub diameter_sd: f64,
    pub cohesion_energy: f64,
    pub q_les: f64,
    pub q_sd_les: Option<f64>,
    /// The LES's equilibrium friction velocity of the calibration's
    /// [`Friction`] [m s⁻¹].
    pub u_star_eq_les: f64,
}

/// What a column case gave.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CaseResult {
    pub q: f64,
    /// The column's equilibrium friction velocity of the calibration's
    /// [`Friction`] [m s⁻¹].
    pub u_star_eq: f64,
    /// The case's own wall time when it ran (its row's `wall_time_s`) [s].
    pub wall_time_s: f64,
}

/// Relative errors of the column against the LES over a set of cases.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Score {
    pub cases: usize,
    /// Mean of r_Q² + r_u² (the calibration's cost).
    pub objective: f64,
    pub rms_q: f64,
    pub rms_u_star_eq: f64,
    pub max_abs_q: f64,
    pub max_abs_u_star_eq: f64,
}

/// The relative error of `column` against `les`.
pub fn relative_error(column: f64, les: f64) -> f64 {
    column / les - 1.0
}

/// The score of `results` (in the order of `targets`) over the targets of
/// `role`; `None` when there are none.
pub fn score(targets: &[Target], results: &[CaseResult], role: Role) -> Option<Score> {
    let errors: Vec<(f64, f64)> = targets
        .iter()
        .zip(results)
        .filter(|(t, _)| t.role == role)
        .map(|(t, r)| {
            (
                relative_error(r.q, t.q_les),
                relative_error(r.u_star_eq, t.u_star_eq_les),
            )
        })
        .collect();
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mean_sq =
        |f: &dyn Fn(&(f64, f64)) -> f64| errors.iter().map(|e| f(e).powi(2)).sum::<f64>() / n;
    let max_abs =
        |f: &dyn Fn(&(f64, f64)) -> f64| errors.iter().map(|e| f(e).abs()).fold(0.0, f64::max);
    let (sq_q, sq_u) = (mean_sq(&|e| e.0), mean_sq(&|e| e.1));
    Some(Score {
        cases: errors.len(),
        objective: sq_q + sq_u,
        rms_q: sq_q.sqrt(),
        rms_u_star_eq: sq_u.sqrt(),
        max_abs_q: max_abs(&|e| e.0),
        max_abs_u_star_eq: max_abs(&|e| e.1),
    })
}

/// Refuse a key the calibration may not move, or bounds outside its range.
pub fn check_key(key: &str, lower: f64, upper: f64) -> Result<(), CalibrateError> {
    use crate::scene::spec::{self, Accept, DefaultValue};
    let allowed = || {
        spec::KEYS
            .iter()
            .filter(|k| is_column_only(k.path) && matches!(k.default, DefaultValue::Float(_)))
            .map(|k| k.path)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let Some(k) = spec::find(key) else {
        return Err(CalibrateError::Invalid(format!(
            "--key {key}: no such scene key; the column's own keys are {}",
            allowed()
        )));
    };
    if !is_column_only(key) || !matches!(k.default, DefaultValue::Float(_)) {
        return Err(CalibrateError::Invalid(format!(
            "--key {key}: not a real-valued key of the column's own (sections flow and column); the bed, grain and splash keys are shared with the LES and must not absorb one flow's error; calibrate one of {}",
            allowed()
        )));
    }
    if !(lower.is_finite() && upper.is_finite() && lower < upper) {
        return Err(CalibrateError::Invalid(format!(
            "--bounds {lower},{upper}: expected two finite numbers LOWER,UPPER with LOWER < UPPER"
        )));
    }
    if let Accept::Range {
        min,
        max,
        open_min,
        open_max,
    } = k.accept
    {
        let below = lower < min || (open_min && lower == min);
        let above = upper > max || (open_max && upper == max);
        if below || above {
            return Err(CalibrateError::Invalid(format!(
                "--bounds {lower},{upper}: outside the accepted range of {key}, {}",
                spec::describe_accept(k)
            )));
        }
    }
    Ok(())
}

fn is_column_only(key: &str) -> bool {
    (key.starts_with("flow.") && key != "flow.model") || key.starts_with("column.")
}

/// The value of `key` in `row`: an input column, or u\*.
fn row_value(table: &Table, row: &TableRow, key: &str) -> Option<f64> {
    if key == crate::fit::U_STAR {
        return Some(row.u_star);
    }
    let i = table.key_columns.iter().position(|c| c == key)?;
    match &row.key[i] {
        KeyValue::Number(x) => Some(*x),
        KeyValue::Text(_) => None,
    }
}

fn same(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

fn les_id(row: &TableRow) -> String {
    row.case
        .clone()
        .unwrap_or_else(|| format!("line {}", row.line))
}

/// Pair every LES row with the column sweep's case of the same inputs, and
/// give it its role. Refuses a table that is not the LES's, a row no case or
/// several cases match, a filter on a column the table lacks, an unknown
/// excluded case, and a fit with no training case.
pub fn targets(
    les: &Table,
    sweep: &Sweep,
    train: &[Filter],
    exclude: &[String],
) -> Result<Vec<Target>, CalibrateError> {
    targets_for(les, sweep, train, exclude, Friction::Surface)
}

/// [`targets`] comparing the friction velocity `friction`; refuses an LES
/// row without it.
pub fn targets_for(
    les: &Table,
    sweep: &Sweep,
    train: &[Filter],
    exclude: &[String],
    friction: Friction,
) -> Result<Vec<Target>, CalibrateError> {
    let invalid = |m: String| CalibrateError::Invalid(m);
    if les.rows.is_empty() {
        return Err(invalid(format!(
            "{}: the LES table has no rows",
            les.source
        )));
    }
    for row in &les.rows {
        if row.model.as_deref() != Some("les") {
            return Err(invalid(format!(
                "{}: case {} has model {}; the column is calibrated against an LES table (model = les in every row)",
                les.source,
                les_id(row),
                row.model.as_deref().unwrap_or("(no model column)")
            )));
        }
    }
    for case in &sweep.cases {
        if crate::sim::driver::resolve_model(&case.scene) != FlowModel::Column {
            return Err(invalid(format!(
                "{}: case {} runs the {} model; the sweep to calibrate must run the column model",
                sweep.source,
                case.id,
                crate::sim::driver::resolve_model(&case.scene).name()
            )));
        }
    }
    for f in train {
        if f.key != crate::fit::U_STAR && !les.key_columns.contains(&f.key) {
            return Err(invalid(format!(
                "--train {}={}: {} is not an input column of {} (its inputs: forcing.u_star, {})",
                f.key,
                f.value,
                f.key,
                les.source,
                les.key_columns.join(", ")
            )));
        }
    }
    for id in exclude {
        if !les.rows.iter().any(|r| r.case.as_deref() == Some(id)) {
            return Err(invalid(format!(
                "--exclude {id}: no case {id} in {}",
                les.source
            )));
        }
    }
    let mut out = Vec::new();
    for row in &les.rows {
        let matches: Vec<&Case> = sweep
            .cases
            .iter()
            .filter(|c| {
                c.inputs.iter().all(|(k, v)| {
                    match (row_value(les, row, k), v.trim().parse::<f64>()) {
                        (Some(a), Ok(b)) => same(a, b),
                        // A sweep input the LES table lacks does not tell
                        // the cases apart here; ambiguity is refused below.
                        (None, _) => !les.key_columns.contains(k) && k != "forcing.u_star",
                        (Some(_), Err(_)) => false,
                    }
                })
            })
            .collect();
        let inputs = || {
            let mut s = format!("forcing.u_star={}", row.u_star);
            for (k, v) in les.key_columns.iter().zip(&row.key) {
                s.push_str(&format!(" {k}={v}"));
            }
            s
        };
        let column_case = match matches.as_slice() {
            [one] => one.id.clone(),
            [] => {
                return Err(invalid(format!(
                    "LES case {} ({}) has no case with those inputs in {}",
                    les_id(row),
                    inputs(),
                    sweep.source
                )))
            }
            many => {
                return Err(invalid(format!(
                    "LES case {} ({}) matches cases {} of {}: the sweep varies a key the LES table does not record",
                    les_id(row),
                    inputs(),
                    many.iter().map(|c| c.id.as_str()).collect::<Vec<_>>().join(", "),
                    sweep.source
                )))
            }
        };
        let role = if row.case.as_ref().is_some_and(|c| exclude.contains(c)) {
            Role::Excluded
        } else if train
            .iter()
            .all(|f| row_value(les, row, &f.key).is_some_and(|v| same(v, f.value)))
        {
            Role::Train
        } else {
            Role::HeldBack
        };
        out.push(Target {
            les_case: les_id(row),
            column_case,
            role,
            u_star: row.u_star,
            diameter: row.diameter,
            diameter_sd: row.diameter_sd,
            cohesion_energy: row_value(les, row, "bed.cohesion_energy").unwrap_or(0.0),
            q_les: row.q,
            q_sd_les: row.q_sd,
            u_star_eq_les: match friction {
                Friction::Surface => row.u_star_eq,
                Friction::LogLaw => row.u_star_eq_log.ok_or_else(|| {
                    invalid(format!(
                        "{}: case {} has no {} (needed to compare the log-law friction velocity); calibrate on u_star_eq_m_s with --friction surface",
                        les.source,
                        les_id(row),
                        crate::fit::U_STAR_EQ_LOG
                    ))
                })?,
            },
        });
    }
    if !out.iter().any(|t| t.role == Role::Train) {
        return Err(invalid(format!(
            "no LES case of {} trains the fit (filters {}, excluded {}): loosen --train or --exclude",
            les.source,
            train
                .iter()
                .map(|f| format!("{}={}", f.key, f.value))
                .collect::<Vec<_>>()
                .join(" "),
            if exclude.is_empty() {
                "none".to_string()
            } else {
                exclude.join(" ")
            }
        )));
    }
    Ok(out)
}

/// Runs the column sweep with the calibrated key set to a value.
pub struct SweepRunner {
    /// The sweep file's text, its name and the directory its paths are relative to.
    pub text: String,
    pub source: String,
    pub dir: PathBuf,
    /// Overrides of every case (`--set`), before the calibrated key.
    pub set: Vec<String>,
    pub key: String,
    /// The calibration's output directory.
    pub out: PathBuf,
    /// Which u\*,eq the column's runs give the calibration.
    pub friction: Friction,
}

impl SweepRunner {
    /// The sweep with `key = value` added to every case (none: as written).
    pub fn sweep(&self, value: Option<f64>) -> Result<Sweep, SweepError> {
        let mut set = self.set.clone();
        if let Some(v) = value {
            set.push(format!("{}={v:e}", self.key));
        }
        Sweep::parse(&self.text, &self.source, &self.dir, &set)
    }

    /// Where the runs at `value` live.
    pub fn evaluation_dir(&self, value: f64) -> PathBuf {
        self.out
            .join("evaluations")
            .join(format!("{}={value:e}", self.key))
    }

    /// Run (or find finished) the column cases `ids` at `value`, in the
    /// order given.
    pub fn run(&self, value: f64, ids: &[&str]) -> Result<Vec<CaseResult>, CalibrateError> {
        let sweep = self.sweep(Some(value))?;
        let dir = self.evaluation_dir(value);
        let all = crate::sweep::dir::plan(&sweep, &dir, 0, 1)?;
        let mine: Vec<&Case> = all
            .mine
            .iter()
            .copied()
            .filter(|c| ids.contains(&c.id.as_str()))
            .collect();
        let pending = all
            .pending
            .iter()
            .copied()
            .filter(|c| ids.contains(&c.id.as_str()))
            .collect();
        let plan = crate::sweep::dir::Plan { mine, pending };
        let outcome = crate::sweep::dir::run(&sweep, &dir, &plan, &|_| {})?;
        if let Some(f) = outcome.failures.first() {
            return Err(CalibrateError::CaseFailed {
                key: self.key.clone(),
                value,
                case: f.id.clone(),
                error: f.error.clone(),
            });
        }
        if !outcome.interrupted.is_empty() {
            return Err(CalibrateError::Interrupted {
                key: self.key.clone(),
                value,
                dir: dir.display().to_string(),
            });
        }
        let header = sweep.header();
        let rows = crate::sweep::dir::done_cases(&dir, &header)?;
        let column = |name: &str| {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| CalibrateError::Invalid(format!("the sweep's header lacks {name}")))
        };
        let (iq, iu, iw) = (
            column(crate::fit::Q)?,
            column(self.friction.column())?,
            column("wall_time_s")?,
        );
        ids.iter()
            .map(|id| {
                let row = rows.get(*id).ok_or_else(|| {
                    CalibrateError::Invalid(format!("case {id} did not land in {}", dir.display()))
                })?;
                let number = |i: usize| {
                    row.get(i)
                        .and_then(|s| s.parse::<f64>().ok())
                        .ok_or_else(|| {
                            CalibrateError::Invalid(format!(
                                "{}: case {id}: field {} is not a number",
                                dir.display(),
                                header[i]
                            ))
                        })
                };
                Ok(CaseResult {
                    q: number(iq)?,
                    u_star_eq: number(iu)?,
                    wall_time_s: number(iw)?,
                })
            })
            .collect()
    }
}

/// The calibrated value of the key before the fit: what the sweep's cases
/// use (the scene's value), when it is one number for all of them.
pub fn reference_value(sweep: &Sweep, key: &str) -> Option<f64> {
    let values: Vec<f64> = sweep
        .cases
        .iter()
        .filter_map(|c| crate::sweep::scene_value(&c.scene, key).parse().ok())
        .collect();
    let first = *values.first()?;
    (values.len() == sweep.cases.len() && values.iter().all(|&v| v == first)).then_some(first)
}

/// The outcome of a calibration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Calibration {
    pub key: String,
    pub lower: f64,
    pub upper: f64,
    pub scan_points: usize,
    pub tolerance: f64,
    pub solver: &'static str,
    pub les_table: String,
    pub column_sweep: String,
    pub column_set: Vec<String>,
    pub train_filters: Vec<Filter>,
    pub excluded: Vec<String>,
    /// Which u\*,eq the column and the LES were compared on.
    pub friction: Friction,
    /// The calibrated value: the best of every evaluation.
    pub value: f64,
    /// The key's value before the fit (the sweep's), when it has one.
    pub reference_value: Option<f64>,
    pub train: Score,
    pub held_back: Option<Score>,
    pub train_at_reference: Option<Score>,
    pub held_back_at_reference: Option<Score>,
    #[serde(skip)]
    pub search: Search,
    /// Train scores of every evaluation, in the order of `search.evaluations`.
    #[serde(skip)]
    pub evaluation_scores: Vec<Score>,
    #[serde(skip)]
    pub targets: Vec<Target>,
    /// Every target's column result at the calibrated value.
    #[serde(skip)]
    pub at_value: Vec<CaseResult>,
    /// ... and at the reference value.
    #[serde(skip)]
    pub at_reference: Option<Vec<CaseResult>>,
    pub evaluations: usize,
    /// Wall time of this invocation [s] (0 when it found every run done).
    pub wall_time_s: f64,
    /// Summed wall time of every column case the calibration used, each
    /// counted once, whenever it ran [s]: the calibration's cost.
    pub column_runs_wall_time_s: f64,
}

/// Calibrate `runner.key` over `settings` against `les`; `on_evaluation`
/// hears of each evaluated value and its training score.
pub fn calibrate(
    runner: &SweepRunner,
    les: &Table,
    settings: &SearchSettings,
    train: &[Filter],
    exclude: &[String],
    on_evaluation: &mut dyn FnMut(&Evaluation, &Score),
) -> Result<Calibration, CalibrateError> {
    let started = std::time::Instant::now();
    check_key(&runner.key, settings.lower, settings.upper)?;
    // Validate the bounds against the scene before anything runs.
    runner.sweep(Some(settings.lower))?;
    runner.sweep(Some(settings.upper))?;
    let base = runner.sweep(None)?;
    let targets = targets_for(les, &base, train, exclude, runner.friction)?;
    let ids = |roles: &[Role]| -> Vec<&str> {
        targets
            .iter()
            .filter(|t| roles.contains(&t.role))
            .map(|t| t.column_case.as_str())
            .collect()
    };
    let train_ids = ids(&[Role::Train]);
    let train_targets: Vec<Target> = targets
        .iter()
        .filter(|t| t.role == Role::Train)
        .cloned()
        .collect();
    let mut scores: Vec<(f64, Score)> = Vec::new();
    // (value, case) → wall time of each column run used, counted once.
    let mut cost = std::collections::BTreeMap::<(u64, String), f64>::new();
    let mut count = |value: f64, ids: &[&str], results: &[CaseResult]| {
        for (id, r) in ids.iter().zip(results) {
            cost.insert((value.to_bits(), id.to_string()), r.wall_time_s);
        }
    };
    let search = search::minimise(settings, &mut |value| {
        let results = runner.run(value, &train_ids)?;
        count(value, &train_ids, &results);
        let s = score(&train_targets, &results, Role::Train).expect("training cases exist");
        on_evaluation(
            &Evaluation {
                value,
                cost: s.objective,
                stage: if scores.len() < settings.scan_points {
                    "scan"
                } else {
                    "brent"
                },
            },
            &s,
        );
        scores.push((value, s));
        Ok::<f64, CalibrateError>(s.objective)
    })
    .map_err(|e| match e {
        search::SearchError::Cost(e) => e,
        other => CalibrateError::Invalid(other.to_string()),
    })?;
    let evaluation_scores = search
        .evaluations
        .iter()
        .map(|e| {
            scores
                .iter()
                .find(|(v, _)| *v == e.value)
                .map(|(_, s)| *s)
                .expect("every evaluation was scored")
        })
        .collect();
    let scored = ids(&[Role::Train, Role::HeldBack, Role::Excluded]);
    let value = search.best.value;
    let at_value = runner.run(value, &scored)?;
    count(value, &scored, &at_value);
    let reference = reference_value(&base, &runner.key);
    let at_reference = match reference {
        Some(r) => {
            let results = runner.run(r, &scored)?;
            count(r, &scored, &results);
            Some(results)
        }
        None => None,
    };
    let of = |results: &Option<Vec<CaseResult>>, role| {
        results.as_ref().and_then(|r| score(&targets, r, role))
    };
    Ok(Calibration {
        key: runner.key.clone(),
        lower: settings.lower,
        upper: settings.upper,
        scan_points: settings.scan_points,
        tolerance: settings.tolerance,
        solver: "uniform scan, then argmin Brent on the best point's bracket",
        les_table: les.source.clone(),
        column_sweep: runner.source.clone(),
        column_set: runner.set.clone(),
        train_filters: train.to_vec(),
        excluded: exclude.to_vec(),
        friction: runner.friction,
        value,
        reference_value: reference,
        train: score(&targets, &at_value, Role::Train).expect("training cases exist"),
        held_back: score(&targets, &at_value, Role::HeldBack),
        train_at_reference: of(&at_reference, Role::Train),
        held_back_at_reference: of(&at_reference, Role::HeldBack),
        evaluations: search.evaluations.len(),
        search,
        evaluation_scores,
        targets,
        at_value,
        at_reference,
        wall_time_s: started.elapsed().as_secs_f64(),
        column_runs_wall_time_s: cost.values().sum(),
    })
}

/// Write `calibration.json`, `cases.csv` (every LES case against the column
/// at the calibrated and the reference value) and `evaluations.csv` (the
/// search's path) into `out`, each atomically.
pub fn write(out: &Path, c: &Calibration) -> Result<(), IoError> {
    use crate::io::{csv_text, write_atomic};
    let json = serde_json::to_string_pretty(c).expect("a calibration serialises");
    write_atomic(
        &out.join("calibration.json"),
        format!("{json}\n").as_bytes(),
    )?;
    let stem = c.friction.stem();
    let named = |h: &str| h.replacen("u_star_eq", stem, 1);
    let header = [
        "les_case",
        "column_case",
        "role",
        "forcing.u_star",
        "bed.mean_diameter",
        "bed.diameter_sd",
        "bed.cohesion_energy",
        "Q_les_kg_m_s",
        "Q_les_sd_kg_m_s",
        "u_star_eq_les_m_s",
        "Q_column_kg_m_s",
        "Q_rel_error",
        "u_star_eq_column_m_s",
        "u_star_eq_rel_error",
        "Q_column_reference_kg_m_s",
        "Q_rel_error_reference",
        "u_star_eq_column_reference_m_s",
        "u_star_eq_rel_error_reference",
    ]
    .map(named);
    let rows = c.targets.iter().enumerate().map(|(i, t)| {
        let r = c.at_value[i];
        let reference = c.at_reference.as_ref().map(|v| v[i]);
        let opt = |x: Option<f64>| x.map(|v| format!("{v:e}")).unwrap_or_default();
        vec![
            t.les_case.clone(),
            t.column_case.clone(),
            t.role.name().to_string(),
            format!("{:e}", t.u_star),
            format!("{:e}", t.diameter),
            format!("{:e}", t.diameter_sd),
            format!("{:e}", t.cohesion_energy),
            format!("{:e}", t.q_les),
            opt(t.q_sd_les),
            format!("{:e}", t.u_star_eq_les),
            format!("{:e}", r.q),
            format!("{:e}", relative_error(r.q, t.q_les)),
            format!("{:e}", r.u_star_eq),
            format!("{:e}", relative_error(r.u_star_eq, t.u_star_eq_les)),
            opt(reference.map(|r| r.q)),
            opt(reference.map(|r| relative_error(r.q, t.q_les))),
            opt(reference.map(|r| r.u_star_eq)),
            opt(reference.map(|r| relative_error(r.u_star_eq, t.u_star_eq_les))),
        ]
    });
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    write_atomic(&out.join("cases.csv"), csv_text(&header, rows).as_bytes())?;
    let header = [
        "evaluation",
        "stage",
        c.key.as_str(),
        "objective",
        "Q_rms_rel_error",
        "u_star_eq_rms_rel_error",
        "Q_max_abs_rel_error",
        "u_star_eq_max_abs_rel_error",
    ]
    .map(named);
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let rows = c
        .search
        .evaluations
        .iter()
        .zip(&c.evaluation_scores)
        .enumerate()
        .map(|(i, (e, s))| {
            vec![
                (i + 1).to_string(),
                e.stage.to_string(),
                format!("{:e}", e.value),
                format!("{:e}", s.objective),
                format!("{:e}", s.rms_q),
                format!("{:e}", s.rms_u_star_eq),
                format!("{:e}", s.max_abs_q),
                format!("{:e}", s.max_abs_u_star_eq),
            ]
        });
    write_atomic(
        &out.join("evaluations.csv"),
        csv_text(&header, rows).as_bytes(),
    )
}
