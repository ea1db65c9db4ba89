//! Least-squares fits of the mass-flux laws of [`crate::models`] to a sweep
//! table, per bed (docs/model.md §7.6).
//!
//! For each **bed** — a distinct combination of the table's dotted input columns
//! other than `forcing.u_star` — the points (u\*, Q) are fitted by weighted least
//! squares with [argmin](https://argmin-rs.org):
//!
//! | fit | coefficients | u\*,it |
//! |---|---|---|
//! | `bagnold` | C | – |
//! | `pomeroy_gray` | C [m s⁻¹] | table |
//! | `sorensen` | α, β, γ | table |
//! | `duran` | C | table |
//! | `duran_joint` | C, u\*,it [m s⁻¹] | fitted |
//! | `quadratic` | a u\*² + b | – |
//! | `cubic` | a u\*³ + b | – |
//!
//! **Threshold.** u\*,it is the bed's u\*,eq at u\* = 0.4 m s⁻¹ (docs/model.md §7.6):
//! the mean `u_star_eq_m_s` of the rows at that u\*, or, without such a row,
//! linear interpolation in u\* between the nearest rows on either side; a bed
//! whose u\* range does not contain 0.4 m s⁻¹ is an error.
//!
//! **Weights.** When the table has `Q_sd_kg_m_s` and every row of a bed has
//! Q_sd > 0, the points weigh 1/Q_sd²; otherwise (a column missing, or one run
//! with Q_sd = 0) the bed is fitted unweighted, and [`BedFit::weighted`] says so.
//!
//! **Solvers.** Every fit runs through argmin: Gauss–Newton (exact in one step
//! for the laws linear in their coefficients, which start from the published
//! values), and for the nonlinear joint Durán fit Gauss–Newton from the
//! closed-form C at the table's u\*,it with a Nelder–Mead fallback.
//! [`closed_form`] solves the linear ones directly (SVD); the tests check that
//! the two agree.
//!
//! **Uncertainty.** Standard errors are √diag(s² (JᵀWJ)⁻¹) with
//! s² = Σ w r²/(n − p) at the optimum (none when n = p).
//!
//! **Misfit.** Each fit reports the RMSE √(mean r²) [kg m⁻¹ s⁻¹] and the
//! weighted RMSE √(Σ w r²/Σ w) (what the fit minimises), for the fitted
//! coefficients and for the published ones. The quadratic and cubic forms are
//! compared by weighted RMSE (they have as many coefficients; the weighted RMSE
//! is the RMSE of an unweighted bed).
//!
//! Errors name the file, the line or bed and column, and the problem, on one
//! line; a law that cannot be fitted for numerical reasons (a joint fit with no
//! finite optimum) is recorded in [`BedFit::failures`] instead of failing the
//! table, but a bed with fewer distinct u\* than a law has coefficients fails it.

mod lsq;
mod output;
mod table;

pub use lsq::{
    closed_form, fit_law, misfit, standard_errors, Coefficient, FitLaw, LawFit, LawFitError,
    Misfit, Observations, ParameterSpec,
};
pub use output::{coefficients_csv, coefficients_json};
pub use table::{
    parse_table, read_table, read_tables, sweep_grid, sweep_grids, table_label, KeyValue, Table,
    TableRow, Q, U_STAR, U_STAR_EQ, U_STAR_EQ_LOG,
};

use serde::Serialize;
use thiserror::Error;

use crate::models::FluxConditions;

/// The u\* [m s⁻¹] at which u\*,eq defines the impact threshold (docs/model.md §7.6).
pub const THRESHOLD_U_STAR: f64 = 0.4;

/// Errors of reading and fitting a table: one line naming the file, the line
/// (header = line 1) or bed and column, and the problem.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// The file could not be read.
    #[error("{path}: cannot read the table: {reason}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// Not well-formed CSV (e.g. a row with the wrong number of fields).
    #[error("{path}: line {line}: malformed CSV: {reason}")]
    Csv {
        /// The file.
        path: String,
        /// Line in the file.
        line: u64,
        /// Why.
        reason: String,
    },
    /// No header or no data rows.
    #[error("{path}: empty table: {what}")]
    Empty {
        /// The file.
        path: String,
        /// What is missing.
        what: String,
    },
    /// A required column is absent.
    #[error("{path}: missing column \"{column}\" (needed for {purpose})")]
    MissingColumn {
        /// The file.
        path: String,
        /// The column.
        column: String,
        /// What it is needed for.
        purpose: &'static str,
    },
    /// A column name appears twice.
    #[error("{path}: column \"{column}\" appears more than once in the header")]
    DuplicateColumn {
        /// The file.
        path: String,
        /// The column.
        column: String,
    },
    /// A numeric field does not parse.
    #[error(
        "{path}: line {line}, column \"{column}\": {} is not a number",
        describe(value)
    )]
    NotANumber {
        /// The file.
        path: String,
        /// Line in the file.
        line: u64,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// A numeric field is NaN or infinite.
    #[error("{path}: line {line}, column \"{column}\": \"{value}\" is not finite (NaN and infinite values cannot be fitted)")]
    NonFinite {
        /// The file.
        path: String,
        /// Line in the file.
        line: u64,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// A field that must be `true` or `false` is not.
    #[error(
        "{path}: line {line}, column \"{column}\": {} is not true or false",
        describe(value)
    )]
    NotABoolean {
        /// The file.
        path: String,
        /// Line in the file.
        line: u64,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// One bed's rows come from runs of different physics (flow model, or
    /// column turbulence on and off): a fit would blend two models.
    #[error("{path}: bed [{bed}] mixes {column} {detail} in one bed, so a fit would blend two models; rerun the sweep with one (flow.model, flow.turbulence set explicitly), or pass --allow-mixed to fit it anyway")]
    Mixed {
        /// The file.
        path: String,
        /// The bed, as `column=value` pairs.
        bed: String,
        /// The column whose values differ (`model` or `turbulence`).
        column: String,
        /// Each value with the lines that hold it.
        detail: String,
    },
    /// A number outside its range (u\* ≤ 0, Q_sd < 0, ...).
    #[error(
        "{path}: line {line}, column \"{column}\": {} is out of range: expected {expected}",
        show(*value)
    )]
    OutOfRange {
        /// The file.
        path: String,
        /// Line in the file.
        line: u64,
        /// The column.
        column: String,
        /// The value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
    /// Tables to be fitted together vary different scene keys.
    #[error("{path}: its input columns ({columns}) are not those of {first} ({first_columns}): tables fitted together must vary the same scene keys, since a bed is a combination of their values")]
    KeysDiffer {
        /// The table that differs.
        path: String,
        /// Its key columns.
        columns: String,
        /// The first table.
        first: String,
        /// The first table's key columns.
        first_columns: String,
    },
    /// A bed at a u\* that an earlier table already holds.
    #[error("{path}: line {line}: its bed at u* = {u_star} m s-1 is already in an earlier table ({earlier}): the same case given twice would count twice")]
    DuplicateCase {
        /// The later table.
        path: String,
        /// Line of the row in it.
        line: u64,
        /// Its u* [m s⁻¹].
        u_star: f64,
        /// The earlier row's case id (or line).
        earlier: String,
    },
    /// u\*,it cannot be read off the bed's rows.
    #[error("{path}: bed [{bed}]: cannot determine u*,it: {reason}")]
    Threshold {
        /// The file.
        path: String,
        /// The bed, as `column=value` pairs.
        bed: String,
        /// Why.
        reason: ThresholdError,
    },
}

/// Why a bed's u\*,it cannot be read off its rows.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ThresholdError {
    /// No row at the threshold's u\* and the rows' u\* range \[lo, hi\] does not bracket it.
    #[error(
        "no row at u* = {THRESHOLD_U_STAR} m s-1 and its u* range [{lo}, {hi}] m s-1 does not \
         bracket it, so u*,eq there cannot be interpolated (add a case at u* = \
         {THRESHOLD_U_STAR}, or pass --threshold nearest to take u*,eq of the row nearest it)"
    )]
    NotBracketed { lo: f64, hi: f64 },
}

/// A number as a person reads it: plain when moderate, else in e-notation
/// (1e300 rather than three hundred digits).
fn show(x: f64) -> String {
    if x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

fn describe(value: &str) -> String {
    if value.is_empty() {
        "an empty field".to_string()
    } else {
        format!("\"{value}\"")
    }
}

/// How u\*,it was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ThresholdSource {
    /// Mean u\*,eq of the rows at u\* = 0.4 m s⁻¹.
    Row,
    /// Linear interpolation between the rows at u\* = `below` and `above` [m s⁻¹].
    Interpolated {
        /// Nearest u\* below 0.4 m s⁻¹.
        below: f64,
        /// Nearest u\* above 0.4 m s⁻¹.
        above: f64,
    },
    /// Mean u\*,eq of the rows at `u_star`, the u\* nearest 0.4 m s⁻¹, for a
    /// bed whose rows do not bracket 0.4 ([`ThresholdRule::Nearest`]).
    Nearest {
        /// The u\* [m s⁻¹] of the rows used.
        u_star: f64,
    },
}

/// How a bed's u\*,it is read off its rows when none is at u\* = 0.4 m s⁻¹
/// and they do not bracket it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdRule {
    /// Refuse the bed (the definition: u\*,eq at 0.4, docs/model.md §7.6).
    #[default]
    Reference,
    /// Take u\*,eq at the u\* nearest 0.4. u\*,eq hardly moves with u\*
    /// (Bagnold's and Owen's picture of a bed held at its threshold; the
    /// reference study finds it falls slightly as u\* rises), so this is an
    /// estimate for a partial table, with a bias of the bed's u\*,eq slope:
    /// in the LES table's S1, u\*,eq at 0.3 and 0.6 m s⁻¹ was 1.4 % below
    /// and 2.5 % above its value at 0.4 (data/les-table-long).
    Nearest,
}

impl std::str::FromStr for ThresholdRule {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "reference" => Ok(ThresholdRule::Reference),
            "nearest" => Ok(ThresholdRule::Nearest),
            other => Err(format!(
                "{other:?} is neither \"reference\" (u*,eq at u* = {THRESHOLD_U_STAR} m s-1, interpolated between rows that bracket it) nor \"nearest\" (also: u*,eq of the rows nearest it, for beds without such rows)"
            )),
        }
    }
}

impl ThresholdSource {
    /// `row`, `interpolated` or `nearest`.
    pub fn label(&self) -> &'static str {
        match self {
            ThresholdSource::Row => "row",
            ThresholdSource::Interpolated { .. } => "interpolated",
            ThresholdSource::Nearest { .. } => "nearest",
        }
    }
}

/// A law that could not be fitted to a bed, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LawFailure {
    /// The law.
    pub law: FitLaw,
    /// Why.
    pub reason: String,
}

/// The quadratic-versus-cubic comparison of a bed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PowerComparison {
    /// Misfit of a u\*² + b.
    pub quadratic: Misfit,
    /// Misfit of a u\*³ + b.
    pub cubic: Misfit,
    /// The form with the smaller weighted RMSE (quadratic on a tie).
    pub preferred: FitLaw,
}

/// All fits of one bed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BedFit {
    /// The bed's input values (dotted columns except `forcing.u_star`).
    pub key: Vec<(String, KeyValue)>,
    /// Rows of the bed.
    pub points: usize,
    /// Whether the points were weighted by 1/Q_sd².
    pub weighted: bool,
    /// ⟨d⟩ \[m\].
    pub diameter_m: f64,
    /// σ_d \[m\] (Bagnold's published C is 2.8 when it is > 0, else 1.5).
    pub diameter_sd_m: f64,
    /// ρ_f [kg m⁻³].
    pub air_density_kg_m3: f64,
    /// g [m s⁻²].
    pub gravity_m_s2: f64,
    /// u\*,it [m s⁻¹] from the table.
    pub u_star_it_m_s: f64,
    /// How u\*,it was obtained.
    pub u_star_it_source: ThresholdSource,
    /// The fits, in the order of [`FitLaw::ALL`] (less the failures).
    pub fits: Vec<LawFit>,
    /// Laws that could not be fitted.
    pub failures: Vec<LawFailure>,
    /// Quadratic versus cubic (when both were fitted).
    pub power_comparison: Option<PowerComparison>,
    /// Distinct values of the table's `model` column in this bed, joined by `;`.
    pub model: Option<String>,
    /// Distinct values of the table's `version` column in this bed, joined by `;`.
    pub version: Option<String>,
    /// Distinct values of the table's `turbulence` column in this bed, joined
    /// by `;` (two only when fitted with [`FitOptions::allow_mixed`]).
    pub turbulence: Option<String>,
}

impl BedFit {
    /// The fit of `law`, if it succeeded.
    pub fn fit(&self, law: FitLaw) -> Option<&LawFit> {
        self.fits.iter().find(|f| f.law == law)
    }

    /// The bed as `column=value, ...`.
    pub fn describe(&self) -> String {
        describe_key(&self.key)
    }
}

fn describe_key(key: &[(String, KeyValue)]) -> String {
    if key.is_empty() {
        return "single bed".to_string();
    }
    key.iter()
        .map(|(c, v)| format!("{c}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Every bed's fits, with provenance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    /// The table's path (provenance).
    pub source: String,
    /// The flow and grid of the table's sweep ([`sweep_grid`]), if recorded.
    pub grid: Option<String>,
    /// The columns that define a bed.
    pub key_columns: Vec<String>,
    /// One entry per bed, in order of first appearance in the table.
    pub beds: Vec<BedFit>,
}

/// How [`fit_table_with`] treats a table.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FitOptions {
    /// Fit a bed whose rows mix flow models (`model`) or column turbulence on
    /// and off (`turbulence`) instead of refusing it. Such a bed's points come
    /// from two models (the turbulence switch alone moves Q by 16–20 %), so
    /// its coefficients describe neither; the report's provenance lists both.
    pub allow_mixed: bool,
    /// How u\*,it is read off a bed without rows at or around 0.4 m s⁻¹.
    pub threshold: ThresholdRule,
}

/// Fit every law to every bed of `table`; `source` names the table in errors
/// and in the report. A bed whose rows mix models or turbulence is refused
/// ([`FitError::Mixed`]); see [`fit_table_with`].
pub fn fit_table(table: &Table, source: &str) -> Result<FitReport, FitError> {
    fit_table_with(table, source, FitOptions::default())
}

/// The distinct values of one provenance column over `rows`, in order of
/// first appearance, each with the lines holding it. Empty fields and absent
/// columns are unknown and never count.
pub(crate) fn distinct_lines(
    rows: &[&TableRow],
    value: impl Fn(&TableRow) -> Option<String>,
) -> Vec<(String, Vec<u64>)> {
    let mut seen: Vec<(String, Vec<u64>)> = Vec::new();
    for r in rows {
        let Some(v) = value(r).filter(|v| !v.is_empty()) else {
            continue;
        };
        match seen.iter_mut().find(|(s, _)| *s == v) {
            Some((_, lines)) => lines.push(r.line),
            None => seen.push((v, vec![r.line])),
        }
    }
    seen
}

/// Values with their lines, as `value (line(s) …) and value (line(s) …)`.
pub(crate) fn show_lines(seen: &[(String, Vec<u64>)]) -> String {
    seen.iter()
        .map(|(v, lines)| {
            let shown: Vec<String> = lines.iter().take(6).map(u64::to_string).collect();
            let more = if lines.len() > 6 { ", ..." } else { "" };
            format!("{v} (line(s) {}{more})", shown.join(", "))
        })
        .collect::<Vec<_>>()
        .join(" and ")
}

/// The values of one provenance column within a bed and the lines holding
/// each, when there is more than one value.
fn mixed_values(rows: &[&TableRow], value: impl Fn(&TableRow) -> Option<String>) -> Option<String> {
    let seen = distinct_lines(rows, value);
    (seen.len() > 1).then(|| show_lines(&seen))
}

/// [`fit_table`] with `options`. Unless `options.allow_mixed`, every bed's
/// rows must agree on `model` and on `turbulence` (where the table has those
/// columns): a sweep that switched physics along u\* would otherwise be fitted
/// as if one model had made every point.
pub fn fit_table_with(
    table: &Table,
    source: &str,
    options: FitOptions,
) -> Result<FitReport, FitError> {
    if table.rows.is_empty() {
        return Err(FitError::Empty {
            path: source.to_string(),
            what: "no data rows below the header".into(),
        });
    }
    // Group rows into beds, keeping the order of first appearance.
    let mut groups: Vec<(Vec<KeyValue>, Vec<&TableRow>)> = Vec::new();
    for row in &table.rows {
        match groups.iter_mut().find(|(k, _)| *k == row.key) {
            Some((_, rows)) => rows.push(row),
            None => groups.push((row.key.clone(), vec![row])),
        }
    }
    let beds = groups
        .into_iter()
        .map(|(key, rows)| {
            let key: Vec<(String, KeyValue)> = table.key_columns.iter().cloned().zip(key).collect();
            if !options.allow_mixed {
                let model = mixed_values(&rows, |r| r.model.clone());
                let turbulence = mixed_values(&rows, |r| r.turbulence.map(|t| t.to_string()));
                for (column, detail) in [("model", model), ("turbulence", turbulence)] {
                    if let Some(detail) = detail {
                        return Err(FitError::Mixed {
                            path: source.to_string(),
                            bed: describe_key(&key),
                            column: column.to_string(),
                            detail,
                        });
                    }
                }
            }
            fit_bed(key, rows, table.has_q_sd, source, options.threshold)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(FitReport {
        source: source.to_string(),
        grid: None,
        key_columns: table.key_columns.clone(),
        beds,
    })
}

fn distinct_joined<'a>(values: impl Iterator<Item = Option<&'a String>>) -> Option<String> {
    let mut seen: Vec<&str> = Vec::new();
    for v in values.flatten() {
        if !seen.contains(&v.as_str()) {
            seen.push(v);
        }
    }
    (!seen.is_empty()).then(|| seen.join(";"))
}

/// u\*,it of a bed whose rows are sorted by u\*: u\*,eq at 0.4 m s⁻¹ (the
/// rows there, or interpolated between the nearest below and above), else,
/// under [`ThresholdRule::Nearest`], at the u\* nearest 0.4 (the lower of two
/// as near).
fn threshold(
    rows: &[&TableRow],
    rule: ThresholdRule,
) -> Result<(f64, ThresholdSource), ThresholdError> {
    let mean_at = |pred: &dyn Fn(f64) -> bool| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| pred(r.u_star))
            .map(|r| r.u_star_eq)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let close = |u: f64| (u - THRESHOLD_U_STAR).abs() <= 1e-9;
    if rows.iter().any(|r| close(r.u_star)) {
        return Ok((mean_at(&|u| close(u)), ThresholdSource::Row));
    }
    let below = rows
        .iter()
        .map(|r| r.u_star)
        .filter(|u| *u < THRESHOLD_U_STAR)
        .fold(f64::NAN, f64::max);
    let above = rows
        .iter()
        .map(|r| r.u_star)
        .filter(|u| *u > THRESHOLD_U_STAR)
        .fold(f64::NAN, f64::min);
    if (below.is_nan() || above.is_nan()) && rule == ThresholdRule::Nearest && !rows.is_empty() {
        let distance = |u: f64| (u - THRESHOLD_U_STAR).abs();
        let nearest = rows.iter().map(|r| r.u_star).fold(f64::NAN, |best, u| {
            if best.is_nan() || distance(u) < distance(best) {
                u
            } else {
                best
            }
        });
        return Ok((
            mean_at(&|u| u == nearest),
            ThresholdSource::Nearest { u_star: nearest },
        ));
    }
    if below.is_nan() || above.is_nan() {
        let lo = rows.first().map_or(f64::NAN, |r| r.u_star);
        let hi = rows.last().map_or(f64::NAN, |r| r.u_star);
        return Err(ThresholdError::NotBracketed { lo, hi });
    }
    let e_lo = mean_at(&|u| u == below);
    let e_hi = mean_at(&|u| u == above);
    let t = (THRESHOLD_U_STAR - below) / (above - below);
    Ok((
        e_lo + t * (e_hi - e_lo),
        ThresholdSource::Interpolated { below, above },
    ))
}

fn fit_bed(
    key: Vec<(String, KeyValue)>,
    mut rows: Vec<&TableRow>,
    has_q_sd: bool,
    source: &str,
    rule: ThresholdRule,
) -> Result<BedFit, FitError> {
    rows.sort_by(|a, b| a.u_star.total_cmp(&b.u_star));
    let bed = describe_key(&key);
    let first = rows[0];
    let (u_star_it, how) = threshold(&rows, rule).map_err(|reason| FitError::Threshold {
        path: source.to_string(),
        bed: bed.clone(),
        reason,
    })?;
    let conditions = FluxConditions {
        u_star_it,
        diameter: first.diameter,
        air_density: first.air_density,
        gravity: first.gravity,
    };
    let u: Vec<f64> = rows.iter().map(|r| r.u_star).collect();
    let q: Vec<f64> = rows.iter().map(|r| r.q).collect();
    let weighted = has_q_sd && rows.iter().all(|r| r.q_sd.is_some_and(|s| s > 0.0));
    let obs = if weighted {
        let sd: Vec<f64> = rows.iter().map(|r| r.q_sd.unwrap_or(1.0)).collect();
        Observations::with_sd(u, q, &sd)
    } else {
        Observations::unweighted(u, q)
    };
    let non_uniform = first.diameter_sd > 0.0;
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    // A bed without any mass flux would "fit" every law with zero
    // coefficients: say there is nothing to fit instead of presenting those.
    let no_flux = rows.iter().all(|r| r.q == 0.0);
    let lines: Vec<String> = rows.iter().map(|r| r.line.to_string()).collect();
    for law in FitLaw::ALL {
        if no_flux {
            failures.push(LawFailure {
                law,
                reason: format!(
                    "every Q of this bed is 0 (no saltation in any of its {} row(s)): nothing to fit",
                    rows.len()
                ),
            });
            continue;
        }
        match fit_law(law, &conditions, non_uniform, &obs) {
            Ok(f) => fits.push(f),
            // Too few rows for this law is this law's failure on this bed, not
            // the table's: the other laws and beds are fitted with what is there.
            Err(e @ LawFitError::TooFewPoints { .. }) => failures.push(LawFailure {
                law,
                reason: format!(
                    "{e}: bed [{bed}] has {} row(s) (line(s) {}); add cases at more u*",
                    rows.len(),
                    lines.join(", ")
                ),
            }),
            Err(LawFitError::Degenerate(reason)) => failures.push(LawFailure { law, reason }),
        }
    }
    let turbulence: Vec<Option<String>> = rows
        .iter()
        .map(|r| r.turbulence.map(|t| t.to_string()))
        .collect();
    let power = |l: FitLaw| fits.iter().find(|f| f.law == l).map(|f| f.fitted);
    let power_comparison = match (power(FitLaw::Quadratic), power(FitLaw::Cubic)) {
        (Some(quadratic), Some(cubic)) => Some(PowerComparison {
            quadratic,
            cubic,
            preferred: if cubic.weighted_rmse_kg_m_s < quadratic.weighted_rmse_kg_m_s {
                FitLaw::Cubic
            } else {
                FitLaw::Quadratic
            },
        }),
        _ => None,
    };
    Ok(BedFit {
        key,
        points: rows.len(),
        weighted,
        diameter_m: first.diameter,
        diameter_sd_m: first.diameter_sd,
        air_density_kg_m3: first.air_density,
        gravity_m_s2: first.gravity,
        u_star_it_m_s: u_star_it,
        u_star_it_source: how,
        fits,
        failures,
        power_comparison,
        model: distinct_joined(rows.iter().map(|r| r.model.as_ref())),
        version: distinct_joined(rows.iter().map(|r| r.version.as_ref())),
        turbulence: distinct_joined(turbulence.iter().map(Option::as_ref)),
    })
}
