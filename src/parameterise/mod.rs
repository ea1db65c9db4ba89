//! Closed forms across beds: u\*,it(⟨d⟩, σ_d, φ) and the flux coefficient of
//! the Bagnold and Durán laws fitted to *all* beds of a sweep table at once,
//! compared by leave-one-bed-out (LOBO) cross-validation, for host models
//! that carry a snow surface's ⟨d⟩, σ_d and φ rather than a bed name.
//!
//! The forms are in [`form`] (with their sources: Bagnold 1941, Shao & Lu
//! 2000, Durán et al. 2011). Each bed's observed threshold is
//! [`crate::fit`]'s u\*,it (u\*,eq at u\* = 0.4 m s⁻¹, PHYSICS.md §6).
//!
//! **Candidates** ([`CANDIDATES`]):
//!
//! | name | threshold | flux | fitted |
//! |---|---|---|---|
//! | `bagnold` | corrected | Bagnold C | staged |
//! | `duran` | corrected | Durán C | staged |
//! | `duran_joint_scaling` | scaling (A only) | Durán C | jointly |
//! | `duran_joint` | corrected | Durán C | jointly |
//! | `duran_joint_shao_lu` | Shao & Lu | Durán C | jointly |
//! | `duran_joint_cohesive` | corrected | Durán C (1 + e √x) | jointly |
//! | `duran_joint_shao_lu_cohesive` | Shao & Lu | Durán C (1 + e √x) | jointly |
//! | `duran_joint_shao_lu_sorted` | Shao & Lu | Durán C (1 + s σ_d/⟨d⟩) | jointly |
//! | `duran_joint_shao_lu_cohesive_sorted` | Shao & Lu | Durán C (1 + e √x)(1 + s (σ_d/⟨d⟩)²) | jointly |
//!
//! *Staged*: A, b, c by unweighted least squares of the form against the beds'
//! observed u\*,it, then C by weighted least squares of Q with that threshold;
//! the covariance is block diagonal (C's block is conditional on the
//! threshold). *Jointly*: A, b, c (γ), C (e or s) together against Q (the threshold is
//! then the flux law's effective one, as in [`crate::fit`]'s `duran_joint`),
//! started from the staged solution; full covariance. Q points weigh 1/Q_sd²
//! when every row has Q_sd > 0, else 1. Solvers: argmin Gauss–Newton, with a
//! Nelder–Mead fallback ([`solve`]). Standard errors √diag(s² (JᵀWJ)⁻¹),
//! s² = Σ w r²/(n − p).
//!
//! **A coefficient the beds cannot determine** is fixed at 0 (its neutral
//! value) and the fit says so, naming the regressor: b when σ_d/⟨d⟩ takes one
//! value in every bed, c when φ/(ρ_p g⟨d⟩⁴) does, and (c first, then b) when
//! there are fewer beds than threshold coefficients. The same rule applies in
//! each LOBO fold. c is also fixed at 0 when a free fit puts it below 0:
//! bonds only hold grains down, and a negative c leaves the threshold
//! undefined for strong bonds (a fold without the most cohesive bed would
//! otherwise fail to predict it).
//!
//! **LOBO.** For each bed, the candidate is refitted to the other beds and
//! predicts the left-out bed's Q at every u\*; the LOBO RMSE pools those
//! residuals over all rows. It is compared with the pooled RMSE of the per-bed
//! fits of the same law ([`crate::fit`]: `bagnold`, `duran`, `duran_joint`);
//! the target is LOBO RMSE ≤ 1.15 × per-bed RMSE. The chosen candidate has the
//! smallest LOBO RMSE, except that a candidate within [`PARSIMONY`] of it
//! with fewer free constants wins (a constant that does not improve the
//! prediction of unseen beds only adds risk outside the table), and among
//! equals the first in [`CANDIDATES`]; on exact data (LOBO RMSE below 10⁻⁶
//! of the RMS of Q) every such candidate ties.
//! The chosen form's LOBO RMSE is the least of several and so optimistic;
//! [`selection_lobo`] cross-validates the choice as well (each bed predicted
//! by the form chosen on the other beds alone).
//!
//! **e**, the bonds' raise of the flux coefficient, is free only in the
//! `_cohesive` candidates and only when φ/(ρ_p g⟨d⟩⁴) takes two values or
//! more; it is fixed at 0 when a free fit puts it below 0 (the coefficient
//! would turn negative for strong bonds), as c is. **s**, the sorting's raise,
//! likewise in `duran_joint_shao_lu_sorted`, with σ_d/⟨d⟩ in place of x;
//! `duran_joint_shao_lu_cohesive_sorted` frees both, by the same rules (its s
//! multiplies (σ_d/⟨d⟩)², which takes two values where σ_d/⟨d⟩ does). b is
//! fixed at 0 when a free fit puts it below 0, too: the threshold would fall
//! with the sorting and vanish for beds wider than σ_d/⟨d⟩ = −1/b (a joint
//! fit can trade b against s that way).
//!
//! Refused, in one line each: a table with one bed, a table whose `model`
//! column mixes flow models, a bed whose rows mix `turbulence` on and off.

pub mod export;
pub mod form;
mod output;
mod solve;

pub use form::{BedInputs, ClosedForm, FittedRange, FluxForm, ThresholdForm};
pub use output::{parameterisation_json, residuals_csv, write_outputs};

use nalgebra::DMatrix;
use serde::Serialize;
use thiserror::Error;

use crate::fit::{
    self, distinct_lines, show_lines, FitError, FitLaw, KeyValue, Table, TableRow, ThresholdRule,
    ThresholdSource,
};
use crate::models::FluxConditions;
use form::{A, B, CC, C_FLUX, E, G, NAMES, N_CONSTANTS, S, UNITS};

/// Shao & Lu's (2000) γ [kg s⁻²] (the middle of their 1.65–5 × 10⁻⁴), the
/// start of the `shao_lu` threshold fits.
pub const SHAO_LU_GAMMA: f64 = 3e-4;

/// The LOBO target: LOBO RMSE within this factor of the per-bed fits' RMSE.
pub const TARGET_RATIO: f64 = 1.15;

/// A candidate whose LOBO RMSE is within this fraction of the smallest, and
/// which has fewer free constants, is chosen instead (1 %: well inside the
/// fold-to-fold scatter of every table so far).
pub const PARSIMONY: f64 = 0.01;

/// Column of the cohesive bond energy φ \[J\] (0 when absent).
pub const COHESION: &str = "bed.cohesion_energy";
/// Column of the grain density ρ_p [kg m⁻³] (the scene default when absent).
pub const GRAIN_DENSITY: &str = "bed.grain_density";

/// Errors of `parameterise`: one line naming the file, and the column, bed or
/// lines at fault.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// Reading the table or the per-bed thresholds failed.
    #[error(transparent)]
    Fit(#[from] FitError),
    /// Fewer than two beds.
    #[error("{path}: only one bed ([{bed}], {rows} row(s)): parameterise fits closed forms across beds and needs at least 2 (leave-one-bed-out needs more to test anything); use `saltation fit` for a single bed")]
    OneBed {
        /// The file.
        path: String,
        /// The bed.
        bed: String,
        /// Its rows.
        rows: usize,
    },
    /// The `model` column holds more than one flow model.
    #[error("{path}: column \"model\" mixes {detail}: one parameterisation across beds would blend two models; parameterise each model's table separately")]
    MixedModels {
        /// The file.
        path: String,
        /// Each value with its lines.
        detail: String,
    },
    /// The rows differ in an input that describes neither the bed nor the air
    /// (a grid, a step, a seed): their "beds" would be one bed run differently.
    #[error("{path}: column \"{column}\" varies ({values}) but describes neither the bed nor the air: the closed forms take beds (bed.*) in an air (fluid.*), and rows that differ in {column} would be fitted as different beds; parameterise a table with one value of it (a sweep that sets it in `set`)")]
    NotABedKey {
        /// The file.
        path: String,
        /// The column.
        column: String,
        /// Its distinct values.
        values: String,
    },
    /// A bed mixes turbulence on and off.
    #[error("{path}: bed [{bed}] mixes column \"turbulence\" {detail}: its points come from two models; rerun the sweep with flow.turbulence set explicitly")]
    MixedTurbulence {
        /// The file.
        path: String,
        /// The bed.
        bed: String,
        /// Each value with its lines.
        detail: String,
    },
    /// An input column of a bed is unusable.
    #[error(
        "{path}: bed [{bed}]: column \"{column}\" = {value} is out of range: expected {expected}"
    )]
    BadInput {
        /// The file.
        path: String,
        /// The bed.
        bed: String,
        /// The column.
        column: String,
        /// The value as written.
        value: String,
        /// The accepted range.
        expected: String,
    },
    /// No candidate could be fitted.
    #[error("{path}: no closed form could be fitted: {reasons}")]
    NoFit {
        /// The file.
        path: String,
        /// Each candidate's reason.
        reasons: String,
    },
}

/// How a candidate is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Threshold to the beds' u\*,it, then C to Q.
    Staged,
    /// All constants to Q together.
    Joint,
}

/// A candidate closed form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// Machine name.
    pub name: &'static str,
    /// Threshold form.
    pub threshold: ThresholdForm,
    /// Flux form.
    pub flux: FluxForm,
    /// How it is fitted.
    pub method: Method,
    /// The per-bed fit it is compared with.
    pub per_bed_law: FitLaw,
}

/// The candidates compared, in output order.
pub const CANDIDATES: [Candidate; 9] = [
    Candidate {
        name: "bagnold",
        threshold: ThresholdForm::Corrected,
        flux: FluxForm::Bagnold,
        method: Method::Staged,
        per_bed_law: FitLaw::Bagnold,
    },
    Candidate {
        name: "duran",
        threshold: ThresholdForm::Corrected,
        flux: FluxForm::Duran,
        method: Method::Staged,
        per_bed_law: FitLaw::Duran,
    },
    Candidate {
        name: "duran_joint_scaling",
        threshold: ThresholdForm::Scaling,
        flux: FluxForm::Duran,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint",
        threshold: ThresholdForm::Corrected,
        flux: FluxForm::Duran,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint_shao_lu",
        threshold: ThresholdForm::ShaoLu,
        flux: FluxForm::Duran,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint_cohesive",
        threshold: ThresholdForm::Corrected,
        flux: FluxForm::DuranCohesive,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint_shao_lu_cohesive",
        threshold: ThresholdForm::ShaoLu,
        flux: FluxForm::DuranCohesive,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint_shao_lu_sorted",
        threshold: ThresholdForm::ShaoLu,
        flux: FluxForm::DuranSorted,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
    Candidate {
        name: "duran_joint_shao_lu_cohesive_sorted",
        threshold: ThresholdForm::ShaoLu,
        flux: FluxForm::DuranCohesiveSorted,
        method: Method::Joint,
        per_bed_law: FitLaw::DuranJoint,
    },
];

/// One row of a bed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    /// Line in the table (header = 1).
    pub line: u64,
    /// The `case` id.
    pub case: Option<String>,
    /// u\* [m s⁻¹].
    pub u_star: f64,
    /// Q [kg m⁻¹ s⁻¹].
    pub q: f64,
    /// Q_sd [kg m⁻¹ s⁻¹].
    pub q_sd: Option<f64>,
    /// Q's standard error [kg m⁻¹ s⁻¹] (`Q_se_kg_m_s`), when the table has it.
    pub q_se: Option<f64>,
    /// Weight in the fits (1/Q_sd² or 1).
    pub weight: f64,
}

/// One bed of the table, as the parameterisation sees it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bed {
    /// `column=value, ...` of its key.
    pub label: String,
    /// ⟨d⟩, σ_d, φ, ρ_a, ρ_p, g.
    pub inputs: BedInputs,
    /// Observed u\*,it [m s⁻¹] (u\*,eq at u\* = 0.4 m s⁻¹).
    pub u_star_it_m_s: f64,
    /// How it was read off the bed's rows (at 0.4, interpolated, or, under
    /// [`ThresholdRule::Nearest`], at the nearest u\*).
    pub u_star_it_source: ThresholdSource,
    /// Its rows, by u\*.
    #[serde(skip)]
    pub points: Vec<Point>,
    /// Coefficients of the per-bed fits of `bagnold`, `duran`, `duran_joint`
    /// ([`crate::fit`]), where they succeeded.
    #[serde(skip)]
    pub per_bed: Vec<(FitLaw, Vec<f64>)>,
}

impl Bed {
    fn conditions(&self) -> FluxConditions {
        FluxConditions {
            u_star_it: self.u_star_it_m_s,
            diameter: self.inputs.mean_diameter,
            air_density: self.inputs.air_density,
            gravity: self.inputs.gravity,
        }
    }

    /// Q of this bed's per-bed fit of `law` at `u_star`, if fitted.
    pub fn per_bed_q(&self, law: FitLaw, u_star: f64) -> Option<f64> {
        self.per_bed
            .iter()
            .find(|(l, _)| *l == law)
            .map(|(_, p)| law.value(p, u_star, &self.conditions()))
    }
}

/// A fitted constant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Constant {
    /// `A`, `b`, `c`, `C`, `gamma`, `e` or `s`.
    pub name: &'static str,
    /// Unit (empty: dimensionless).
    pub unit: &'static str,
    /// Value.
    pub value: f64,
    /// Standard error (`None` when fixed or undetermined).
    pub standard_error: Option<f64>,
    /// Why it is fixed, when it is.
    pub fixed: Option<String>,
}

/// The covariance of the free constants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Covariance {
    /// The free constants, in matrix order.
    pub parameters: Vec<&'static str>,
    /// Row-major matrix (`None` when not determined: n ≤ p or rank deficient).
    pub matrix: Option<Vec<Vec<f64>>>,
    /// What it is.
    pub note: &'static str,
}

/// A candidate fitted to a set of beds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateFit {
    /// The closed form.
    pub form: ClosedForm,
    /// A, b, c, C with standard errors.
    pub constants: Vec<Constant>,
    /// Covariance of the free constants.
    pub covariance: Covariance,
    /// RMSE of Q over the fitted rows [kg m⁻¹ s⁻¹].
    pub rmse_kg_m_s: f64,
    /// √(Σ w r²/Σ w) [kg m⁻¹ s⁻¹].
    pub weighted_rmse_kg_m_s: f64,
    /// RMSE of the threshold form against the beds' observed u\*,it [m s⁻¹].
    pub threshold_rmse_m_s: f64,
    /// RMS of the residuals of Q in units of each row's standard error of
    /// Q (`None` unless every row has one > 0): how far the form lies
    /// outside the table's own noise.
    pub rms_in_standard_errors: Option<f64>,
    /// Solvers used (threshold stage; flux or joint stage).
    pub solver: Vec<&'static str>,
    /// Coefficients fixed, and why.
    pub notes: Vec<String>,
}

/// One LOBO fold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoboFold {
    /// The bed left out.
    pub bed: String,
    /// RMSE of its predicted Q [kg m⁻¹ s⁻¹].
    pub rmse_kg_m_s: f64,
    /// u\*,it predicted for it [m s⁻¹].
    pub u_star_it_m_s: f64,
    /// A, b, c, C, γ, e, s of the fold.
    pub constants: [f64; N_CONSTANTS],
    /// Coefficients fixed in this fold.
    pub notes: Vec<String>,
    /// Predicted Q of each of its rows.
    #[serde(skip)]
    pub q: Vec<f64>,
}

/// The LOBO summary of a candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Lobo {
    /// Pooled RMSE of the left-out predictions [kg m⁻¹ s⁻¹].
    pub rmse_kg_m_s: f64,
    /// Pooled √(Σ w r²/Σ w) [kg m⁻¹ s⁻¹].
    pub weighted_rmse_kg_m_s: f64,
    /// RMSE / RMS(Q).
    pub relative_rmse: f64,
    /// Pooled RMSE of the per-bed fits of the same law [kg m⁻¹ s⁻¹].
    pub per_bed_fit_rmse_kg_m_s: Option<f64>,
    /// LOBO RMSE / per-bed RMSE.
    pub ratio_to_per_bed: Option<f64>,
    /// Residual standard error of the per-bed fits of the same law,
    /// √(Σ_b SSR_b / Σ_b (n_b − p)) over the beds with more rows n_b than the
    /// law has constants p [kg m⁻¹ s⁻¹] (`None` when no bed has, or when
    /// one of them has no per-bed fit): the scatter
    /// a per-bed fit leaves, counted per degree of freedom, so that a bed it
    /// fits exactly (two u\* for two constants) adds neither error nor
    /// weight. The in-sample RMSE of `per_bed_fit_rmse_kg_m_s` counts such a
    /// bed as error-free and shrinks towards 0 as the beds thin out; this is
    /// the yardstick that stays fair there (s² = SSR/(n − p), the unbiased
    /// estimate of the error variance of a least-squares fit; Draper & Smith
    /// 1998, Applied Regression Analysis).
    pub per_bed_residual_se_kg_m_s: Option<f64>,
    /// LOBO RMSE / per-bed residual standard error.
    pub ratio_to_per_bed_residual_se: Option<f64>,
    /// RMS of the left-out residuals in units of each row's standard error
    /// of Q (`None` unless every row has one > 0). A yardstick where the
    /// per-bed fits are exact (two u\* per bed for two constants) and the
    /// ratio tells nothing.
    pub rms_in_standard_errors: Option<f64>,
    /// ratio ≤ [`TARGET_RATIO`].
    pub target_met: Option<bool>,
    /// The folds, in bed order.
    pub folds: Vec<LoboFold>,
}

/// A candidate's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateResult {
    /// The candidate.
    pub candidate: Candidate,
    /// Its fit to every bed (`None`: see `failure`).
    pub fit: Option<CandidateFit>,
    /// Its LOBO summary (`None`: see `failure`).
    pub lobo: Option<Lobo>,
    /// Why the fit or a LOBO fold failed.
    pub failure: Option<String>,
}

/// One fold of the cross-validation that includes the choice of form.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelectionFold {
    /// The bed left out.
    pub bed: String,
    /// The candidate chosen from the other beds alone (their own LOBO and
    /// the rule of [`choose`]).
    pub chosen: &'static str,
    /// RMSE of the left-out bed's Q predicted by that candidate fitted to
    /// the other beds [kg m⁻¹ s⁻¹].
    pub rmse_kg_m_s: f64,
}

/// Leave-one-bed-out of the whole procedure, choice of form included: each
/// bed is predicted by the candidate that `parameterise` would choose on
/// the other beds, fitted to them. Choosing the form by its LOBO RMSE and
/// then quoting that RMSE is optimistic (the winner of several is partly
/// the luckiest); this estimate is not, because the left-out bed takes no
/// part in the choice (nested cross-validation; Varma & Simon 2006, BMC
/// Bioinformatics 7, 91; Cawley & Talbot 2010, J. Mach. Learn. Res. 11,
/// 2079).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelectionLobo {
    /// Pooled RMSE of the left-out predictions [kg m⁻¹ s⁻¹].
    pub rmse_kg_m_s: f64,
    /// RMSE / RMS(Q).
    pub relative_rmse: f64,
    /// The folds, in bed order.
    pub folds: Vec<SelectionFold>,
}

/// Where the table came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Provenance {
    /// The table's path.
    pub table: String,
    /// Its `model` column (the one value).
    pub model: Option<String>,
    /// Distinct `turbulence` values.
    pub turbulence: Option<String>,
    /// Distinct `version` values (the crate that ran the sweep).
    pub sweep_version: Option<String>,
    /// The `les.*` input columns and their values, when the table has any.
    pub grid: Vec<(String, String)>,
    /// The flow and grid the table's sweep recorded (`sweep.json`), if any.
    pub flow_grid: Option<String>,
    /// This crate's version.
    pub crate_version: &'static str,
    /// How each bed's observed u\*,it was read off its rows.
    pub threshold_rule: ThresholdRule,
}

/// The parameterisation of a table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameterisation {
    /// Provenance.
    pub provenance: Provenance,
    /// The beds.
    pub beds: Vec<Bed>,
    /// Whether Q points were weighted by 1/Q_sd².
    pub weighted: bool,
    /// Fitted range.
    pub range: FittedRange,
    /// Every candidate.
    pub candidates: Vec<CandidateResult>,
    /// Index of the chosen candidate in `candidates`.
    pub chosen: usize,
    /// LOBO with the choice of form inside each fold (`None` with fewer
    /// than three beds, or when a fold's other beds admit no choice or its
    /// choice cannot predict the bed).
    pub selection_lobo: Option<SelectionLobo>,
}

impl Parameterisation {
    /// The chosen candidate's full fit.
    pub fn chosen_fit(&self) -> &CandidateFit {
        // `parameterise` only chooses a candidate with a fit.
        self.candidates[self.chosen]
            .fit
            .as_ref()
            .expect("chosen candidate has a fit")
    }

    /// The chosen closed form.
    pub fn chosen_form(&self) -> ClosedForm {
        self.chosen_fit().form
    }
}

fn joined(seen: &[(String, Vec<u64>)]) -> Option<String> {
    (!seen.is_empty()).then(|| {
        seen.iter()
            .map(|(v, _)| v.as_str())
            .collect::<Vec<_>>()
            .join(";")
    })
}

fn key_text(v: &KeyValue) -> String {
    v.to_string()
}

/// Prepare the beds of `table` (the per-bed fits of [`crate::fit`] give each
/// bed's u\*,it and the comparison fits).
pub fn beds_of(
    table: &Table,
    source: &str,
    threshold_rule: ThresholdRule,
) -> Result<(Vec<Bed>, Provenance, bool), ParamError> {
    let all: Vec<&TableRow> = table.rows.iter().collect();
    let models = distinct_lines(&all, |r| r.model.clone());
    if models.len() > 1 {
        return Err(ParamError::MixedModels {
            path: source.to_string(),
            detail: show_lines(&models),
        });
    }
    for (i, column) in table.key_columns.iter().enumerate() {
        if column.starts_with("bed.") || column.starts_with("fluid.") {
            continue;
        }
        let values = distinct_lines(&all, |r| Some(key_text(&r.key[i])));
        if values.len() > 1 {
            let shown: Vec<&str> = values.iter().map(|(v, _)| v.as_str()).collect();
            return Err(ParamError::NotABedKey {
                path: source.to_string(),
                column: column.clone(),
                values: shown.join(", "),
            });
        }
    }
    let col = |name: &str| table.key_columns.iter().position(|c| c == name);
    let (cohesion, density) = (col(COHESION), col(GRAIN_DENSITY));
    // Group like fit does, to name beds and check turbulence before fitting.
    let mut groups: Vec<(Vec<KeyValue>, Vec<&TableRow>)> = Vec::new();
    for row in &table.rows {
        match groups.iter_mut().find(|(k, _)| *k == row.key) {
            Some((_, rows)) => rows.push(row),
            None => groups.push((row.key.clone(), vec![row])),
        }
    }
    let label = |key: &[KeyValue]| -> String {
        if key.is_empty() {
            return "single bed".into();
        }
        table
            .key_columns
            .iter()
            .zip(key)
            .map(|(c, v)| format!("{c}={v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (key, rows) in &groups {
        let t = distinct_lines(rows, |r| r.turbulence.map(|t| t.to_string()));
        if t.len() > 1 {
            return Err(ParamError::MixedTurbulence {
                path: source.to_string(),
                bed: label(key),
                detail: show_lines(&t),
            });
        }
    }
    if groups.len() < 2 {
        let (key, rows) = &groups[0];
        return Err(ParamError::OneBed {
            path: source.to_string(),
            bed: label(key),
            rows: rows.len(),
        });
    }
    let options = fit::FitOptions {
        allow_mixed: false,
        threshold: threshold_rule,
    };
    let report = fit::fit_table_with(table, source, options)?;
    let weighted = table.has_q_sd && table.rows.iter().all(|r| r.q_sd.is_some_and(|s| s > 0.0));
    let default_density = crate::scene::Scene::default().bed.grain_density;
    let mut beds = Vec::new();
    for ((key, rows), fitted) in groups.iter().zip(&report.beds) {
        let name = label(key);
        let bad = |column: &str, value: String, expected: &str| ParamError::BadInput {
            path: source.to_string(),
            bed: name.clone(),
            column: column.to_string(),
            value,
            expected: expected.to_string(),
        };
        let number = |i: Option<usize>, column: &str, default: f64| match i.map(|i| &key[i]) {
            None => Ok(default),
            Some(KeyValue::Number(x)) => Ok(*x),
            Some(KeyValue::Text(t)) => Err(bad(column, format!("\"{t}\""), "a number")),
        };
        let phi = number(cohesion, COHESION, 0.0)?;
        if phi < 0.0 {
            return Err(bad(COHESION, phi.to_string(), "a value >= 0 J"));
        }
        let rho_p = number(density, GRAIN_DENSITY, default_density)?;
        let first = rows[0];
        if rho_p <= first.air_density {
            return Err(bad(
                GRAIN_DENSITY,
                rho_p.to_string(),
                &format!("a value > fluid.density = {} kg m-3", first.air_density),
            ));
        }
        let mut sorted = rows.clone();
        sorted.sort_by(|a, b| a.u_star.total_cmp(&b.u_star));
        let points = sorted
            .iter()
            .map(|r| Point {
                line: r.line,
                case: r.case.clone(),
                u_star: r.u_star,
                q: r.q,
                q_sd: r.q_sd,
                q_se: r.q_se,
                weight: if weighted {
                    let s = r.q_sd.unwrap_or(1.0);
                    1.0 / (s * s)
                } else {
                    1.0
                },
            })
            .collect();
        let per_bed = [FitLaw::Bagnold, FitLaw::Duran, FitLaw::DuranJoint]
            .into_iter()
            .filter_map(|law| {
                fitted
                    .fit(law)
                    .map(|f| (law, f.coefficients.iter().map(|c| c.value).collect()))
            })
            .collect();
        beds.push(Bed {
            label: name,
            inputs: BedInputs {
                mean_diameter: first.diameter,
                diameter_sd: first.diameter_sd,
                cohesion_energy: phi,
                air_density: first.air_density,
                particle_density: rho_p,
                gravity: first.gravity,
            },
            u_star_it_m_s: fitted.u_star_it_m_s,
            u_star_it_source: fitted.u_star_it_source,
            points,
            per_bed,
        });
    }
    let grid: Vec<(String, String)> = table
        .key_columns
        .iter()
        .enumerate()
        .filter(|(_, c)| c.starts_with("les."))
        .map(|(i, c)| {
            let vals = distinct_lines(&all, |r| Some(key_text(&r.key[i])));
            (c.clone(), joined(&vals).unwrap_or_default())
        })
        .collect();
    let provenance = Provenance {
        table: source.to_string(),
        model: joined(&models),
        turbulence: joined(&distinct_lines(&all, |r| {
            r.turbulence.map(|t| t.to_string())
        })),
        sweep_version: joined(&distinct_lines(&all, |r| r.version.clone())),
        grid,
        flow_grid: None,
        crate_version: env!("CARGO_PKG_VERSION"),
        threshold_rule,
    };
    Ok((beds, provenance, weighted))
}

fn distinct_count(values: impl Iterator<Item = f64>) -> usize {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v.len()
}

/// A constant, its regressor, how to show the regressor's value, the table
/// columns it is made of, and what the constant does.
type RegressorRule = (
    usize,
    fn(&BedInputs) -> f64,
    fn(f64) -> String,
    &'static str,
    &'static str,
);

/// Which constants are free for `cand` on `beds`, with the reasons for those fixed.
fn free_constants(cand: &Candidate, beds: &[&Bed]) -> ([bool; N_CONSTANTS], Vec<(usize, String)>) {
    let form = cand.threshold;
    let mut free = [true; N_CONSTANTS];
    let mut notes = Vec::new();
    let n = beds.len();
    if form != ThresholdForm::ShaoLu {
        free[G] = false;
    }
    if !matches!(
        cand.flux,
        FluxForm::DuranCohesive | FluxForm::DuranCohesiveSorted
    ) {
        free[E] = false;
    }
    if !matches!(
        cand.flux,
        FluxForm::DuranSorted | FluxForm::DuranCohesiveSorted
    ) {
        free[S] = false;
    }
    if form == ThresholdForm::Scaling {
        free[B] = false;
        free[CC] = false;
    }
    if free[G] && distinct_count(beds.iter().map(|b| b.inputs.mean_diameter)) < 2 {
        free[G] = false;
        notes.push((
            G,
            format!(
                "gamma fixed at 0: bed.mean_diameter takes one value ({} m) in all {n} bed(s), so the small-grain term cannot be told from A",
                beds[0].inputs.mean_diameter
            ),
        ));
    }
    // The coefficient of a regressor that takes one value in every bed
    // cannot be fitted: (constant, regressor, its columns, what it does).
    fn plain(x: f64) -> String {
        x.to_string()
    }
    fn exponent(x: f64) -> String {
        format!("{x:e}")
    }
    let by_regressor: [RegressorRule; 4] = [
        (
            B,
            BedInputs::sorting,
            plain,
            "bed.diameter_sd / bed.mean_diameter",
            "the sorting correction",
        ),
        (
            CC,
            BedInputs::bond,
            exponent,
            "bed.cohesion_energy / (rho_p g d^4)",
            "the cohesion correction",
        ),
        (
            E,
            BedInputs::bond,
            exponent,
            "bed.cohesion_energy / (rho_p g d^4)",
            "the bonds' raise of the flux coefficient",
        ),
        (
            S,
            BedInputs::sorting,
            plain,
            "bed.diameter_sd / bed.mean_diameter",
            "the sorting's raise of the flux coefficient",
        ),
    ];
    for (k, regressor, show, columns, what) in by_regressor {
        if free[k] && distinct_count(beds.iter().map(|b| regressor(&b.inputs))) < 2 {
            free[k] = false;
            notes.push((
                k,
                format!(
                    "{} fixed at 0: {columns} takes one value ({}) in all {n} bed(s), so {what} cannot be fitted",
                    NAMES[k],
                    show(regressor(&beds[0].inputs))
                ),
            ));
        }
    }
    for k in [G, CC, B] {
        let nfree = [A, B, CC, G].iter().filter(|&&i| free[i]).count();
        if nfree > n && free[k] {
            free[k] = false;
            notes.push((
                k,
                format!(
                    "{} fixed at 0: only {n} bed(s) for {nfree} threshold coefficients",
                    NAMES[k]
                ),
            ));
        }
    }
    (free, notes)
}

fn expand(
    free: &[bool; N_CONSTANTS],
    base: &[f64; N_CONSTANTS],
    z: &[f64],
    which: &[usize],
) -> [f64; N_CONSTANTS] {
    let mut k = *base;
    for (i, &w) in which.iter().enumerate() {
        if free[w] {
            k[w] = z[i];
        }
    }
    k
}

fn rms_scale(y: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in y {
        s += v * v;
        n += 1;
    }
    let r = (s / n.max(1) as f64).sqrt();
    if r > 0.0 && r.is_finite() {
        r
    } else {
        1.0
    }
}

/// Why a candidate form could not be fitted to the beds, or cross-validated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CandidateError {
    #[error("the threshold form could not be fitted to the beds' u*,it")]
    Threshold,
    #[error("no row lies above the fitted threshold, so C cannot be fitted")]
    NoRowAboveThreshold,
    #[error("the flux form could not be fitted to Q")]
    Flux,
    #[error("the fit ends at C = {c} (expected C > 0)")]
    NonPositiveC { c: f64 },
    #[error("fold without bed [{bed}]: {reason}")]
    Fold {
        bed: String,
        reason: Box<CandidateError>,
    },
    #[error("fold without bed [{bed}]: its threshold form is undefined for that bed")]
    UndefinedForBed { bed: String },
}

/// Fit `cand` to `beds`. Cohesion can only hold grains down, so c ≥ 0: a fit
/// whose c comes out below 0 (from beds that barely constrain it, as a
/// leave-one-bed-out fold without the most cohesive bed does; it would make
/// √(1 + c φ/(ρ_p g⟨d⟩⁴)) undefined for strong bonds) is redone with c
/// fixed at 0, and its notes say so. Then b, e and s likewise, one at a time
/// (a negative one makes the threshold or the flux coefficient vanish for
/// wide or strongly bonded beds). A fit that fails outright while s, e or b
/// is free (a joint fit that trades one of them into an undefined threshold
/// or C ≤ 0) is redone with that constant fixed at 0 (s first), said so.
pub fn fit_candidate(cand: &Candidate, beds: &[&Bed]) -> Result<CandidateFit, CandidateError> {
    let (mut free, mut fixed) = free_constants(cand, beds);
    // c first (the threshold), then b, e and s: each refit may move the others.
    loop {
        let fit = fit_with(cand, beds, free, fixed.clone());
        // Each constant that must stay >= 0, and what a negative one would do.
        let sign_rules = [
            (
                CC,
                "would let cohesion lower the threshold (bonds only hold grains down)",
            ),
            (
                B,
                "would make the threshold fall with the sorting and vanish for wide beds",
            ),
            (
                E,
                "would turn the flux coefficient negative for strong bonds",
            ),
            (S, "would turn the flux coefficient negative for wide beds"),
        ];
        let negative = fit.as_ref().ok().and_then(|f| {
            sign_rules
                .iter()
                .find(|(k, _)| free[*k] && f.form.k[*k] < 0.0)
                .map(|&(k, why)| {
                    // Where a negative b makes the threshold vanish.
                    let beyond = if k == B {
                        format!(" (sd/d > {:.3})", -1.0 / f.form.k[B])
                    } else {
                        String::new()
                    };
                    (
                        k,
                        format!(
                            "{} fixed at 0: fitted freely it was {:e} < 0, which {why}{beyond}",
                            NAMES[k], f.form.k[k]
                        ),
                    )
                })
        });
        // A failed fit: fix the raise terms, then b, before giving up.
        let failed = match &fit {
            Err(e) if negative.is_none() => [S, E, B].into_iter().find(|&k| free[k]).map(|k| {
                (
                    k,
                    format!("{} fixed at 0: the fit with it free failed ({e})", NAMES[k]),
                )
            }),
            _ => None,
        };
        match negative.or(failed) {
            Some((k, why)) => {
                free[k] = false;
                fixed.push((k, why));
            }
            None => return fit,
        }
    }
}

/// [`fit_candidate`] with the free constants given.
fn fit_with(
    cand: &Candidate,
    beds: &[&Bed],
    free: [bool; N_CONSTANTS],
    fixed: Vec<(usize, String)>,
) -> Result<CandidateFit, CandidateError> {
    let mut k = [0.0; N_CONSTANTS];
    // Shao & Lu's (2000) gamma as the start where it is free.
    if free[G] {
        k[G] = SHAO_LU_GAMMA;
    }
    // Stage 1: the threshold form against the beds' observed u*,it.
    let tparams: Vec<usize> = [A, B, CC, G].into_iter().filter(|&i| free[i]).collect();
    k[A] = beds
        .iter()
        .map(|b| {
            b.u_star_it_m_s
                / form::threshold_value(&[1.0, 0.0, 0.0, 0.0, k[G], 0.0, 0.0], &b.inputs)
        })
        .sum::<f64>()
        / beds.len() as f64;
    let base = k;
    let threshold_model = |z: &[f64]| -> Option<(Vec<f64>, DMatrix<f64>)> {
        let kk = expand(&free, &base, z, &tparams);
        let mut r = Vec::with_capacity(beds.len());
        let mut j = DMatrix::zeros(beds.len(), tparams.len());
        for (i, b) in beds.iter().enumerate() {
            let ut = form::threshold_value(&kk, &b.inputs);
            if !(ut > 0.0 && ut.is_finite()) {
                return None;
            }
            r.push(ut - b.u_star_it_m_s);
            let g = form::threshold_gradient(&kk, &b.inputs);
            for (m, &p) in tparams.iter().enumerate() {
                j[(i, m)] = g[p];
            }
        }
        Some((r, j))
    };
    let z0: Vec<f64> = tparams.iter().map(|&p| k[p]).collect();
    let tscale = rms_scale(beds.iter().map(|b| b.u_star_it_m_s));
    let t = solve::least_squares(&threshold_model, tscale, &z0).ok_or(CandidateError::Threshold)?;
    k = expand(&free, &base, &t.p, &tparams);
    let tcov = solve::covariance(&threshold_model, &t.p);
    let mut solver = vec![t.solver];

    // The Q points of every bed.
    let pts: Vec<(&Bed, &Point)> = beds
        .iter()
        .flat_map(|b| b.points.iter().map(move |p| (*b, p)))
        .collect();
    let qscale = rms_scale(pts.iter().map(|(_, p)| p.weight.sqrt() * p.q));
    let qparams: Vec<usize> = match cand.method {
        Method::Staged => vec![C_FLUX],
        Method::Joint => [A, B, CC, G, C_FLUX, E, S]
            .into_iter()
            .filter(|&i| free[i])
            .collect(),
    };
    // C's start: closed-form weighted least squares with the stage-1 threshold.
    let mut unit = k;
    unit[C_FLUX] = 1.0;
    k[C_FLUX] = weighted_coefficient(pts.iter().map(|(b, p)| {
        let (g, _) = form::flux_and_gradient(cand.flux, &unit, p.u_star, &b.inputs);
        (g, *p)
    }))
    .ok_or(CandidateError::NoRowAboveThreshold)?;
    let base = k;
    let flux_model = |z: &[f64]| -> Option<(Vec<f64>, DMatrix<f64>)> {
        let kk = expand(&[true; N_CONSTANTS], &base, z, &qparams);
        let mut r = Vec::with_capacity(pts.len());
        let mut j = DMatrix::zeros(pts.len(), qparams.len());
        for (i, (b, p)) in pts.iter().enumerate() {
            let ut = form::threshold_value(&kk, &b.inputs);
            if ut.is_nan() || ut <= 0.0 {
                return None;
            }
            let (q, g) = form::flux_and_gradient(cand.flux, &kk, p.u_star, &b.inputs);
            let sw = p.weight.sqrt();
            r.push(sw * (q - p.q));
            for (m, &c) in qparams.iter().enumerate() {
                j[(i, m)] = sw * g[c];
            }
        }
        Some((r, j))
    };
    let z0: Vec<f64> = qparams.iter().map(|&p| k[p]).collect();
    let f = solve::least_squares(&flux_model, qscale, &z0).ok_or(CandidateError::Flux)?;
    k = expand(&[true; N_CONSTANTS], &base, &f.p, &qparams);
    solver.push(f.solver);
    if k[C_FLUX].is_nan() || k[C_FLUX] <= 0.0 {
        return Err(CandidateError::NonPositiveC { c: k[C_FLUX] });
    }
    let fcov = solve::covariance(&flux_model, &f.p);

    // Covariance of the free constants: block diagonal when staged.
    // Matrix order: the threshold constants, then C (and e or s).
    let names: Vec<usize> = [A, B, CC, G, C_FLUX, E, S]
        .into_iter()
        .filter(|&i| free[i])
        .collect();
    let matrix = match cand.method {
        Method::Joint => fcov.map(|c| {
            (0..c.nrows())
                .map(|a| (0..c.ncols()).map(|b| c[(a, b)]).collect())
                .collect()
        }),
        Method::Staged => match (tcov, fcov) {
            (Some(tc), Some(fc)) => {
                let n = names.len();
                let mut m = vec![vec![0.0; n]; n];
                for a in 0..tparams.len() {
                    for b in 0..tparams.len() {
                        m[a][b] = tc[(a, b)];
                    }
                }
                m[n - 1][n - 1] = fc[(0, 0)];
                Some(m)
            }
            _ => None,
        },
    };
    let se = |i: usize| -> Option<f64> {
        let pos = names.iter().position(|&n| n == i)?;
        matrix.as_ref().map(|m| m[pos][pos].sqrt())
    };
    // e and s only where the flux form has them.
    let listed: &[usize] = match cand.flux {
        FluxForm::DuranCohesive => &[A, B, CC, G, C_FLUX, E],
        FluxForm::DuranSorted => &[A, B, CC, G, C_FLUX, S],
        FluxForm::DuranCohesiveSorted => &[A, B, CC, G, C_FLUX, E, S],
        FluxForm::Bagnold | FluxForm::Duran => &[A, B, CC, G, C_FLUX],
    };
    let constants = listed
        .iter()
        .map(|&i| Constant {
            name: NAMES[i],
            unit: UNITS[i],
            value: k[i],
            standard_error: se(i),
            fixed: fixed.iter().find(|(w, _)| *w == i).map(|(_, s)| s.clone()),
        })
        .collect();
    let closed = ClosedForm { flux: cand.flux, k };
    let (mut s, mut sw, mut w) = (0.0, 0.0, 0.0);
    for (b, p) in &pts {
        let r = closed.flux(p.u_star, &b.inputs) - p.q;
        s += r * r;
        sw += p.weight * r * r;
        w += p.weight;
    }
    let ts: f64 = beds
        .iter()
        .map(|b| (closed.threshold(&b.inputs) - b.u_star_it_m_s).powi(2))
        .sum();
    let in_se = rms_in_standard_errors(
        pts.iter()
            .map(|(b, p)| (closed.flux(p.u_star, &b.inputs) - p.q, p.q_se)),
    );
    Ok(CandidateFit {
        form: closed,
        constants,
        covariance: Covariance {
            parameters: names.iter().map(|&i| NAMES[i]).collect(),
            matrix,
            note: match cand.method {
                Method::Staged => "block diagonal: (A, b, c) from the threshold stage, C from the flux stage conditional on that threshold (the threshold's uncertainty is not propagated into C)",
                Method::Joint => "joint: s^2 (J^T W J)^-1 of every free constant against Q",
            },
        },
        rmse_kg_m_s: (s / pts.len() as f64).sqrt(),
        weighted_rmse_kg_m_s: (sw / w).sqrt(),
        threshold_rmse_m_s: (ts / beds.len() as f64).sqrt(),
        rms_in_standard_errors: in_se,
        solver,
        notes: fixed.into_iter().map(|(_, s)| s).collect(),
    })
}

/// A bed's own flux coefficient under `form`'s threshold: the weighted
/// least-squares C of the bed's Q alone, with u\*,it from the closed form
/// and no raise by the bonds or the sorting (what [`ClosedForm::coefficient`]
/// predicts for it). `None` when no row lies above that threshold.
pub fn own_coefficient(form: &ClosedForm, bed: &Bed) -> Option<f64> {
    let ut = form.threshold(&bed.inputs);
    let mut unit = form.k;
    unit[C_FLUX] = 1.0;
    unit[E] = 0.0;
    unit[S] = 0.0;
    weighted_coefficient(bed.points.iter().filter(|p| p.u_star > ut).map(|p| {
        (
            form::flux_above(form.flux, &unit, p.u_star, ut, &bed.inputs),
            p,
        )
    }))
}

/// The C of Q = C g by weighted least squares, Σ w g Q / Σ w g², over
/// (g, point) pairs: g is the form's Q at C = 1. `None` when Σ w g² is not
/// a positive finite number (no row above the threshold).
fn weighted_coefficient<'a>(terms: impl Iterator<Item = (f64, &'a Point)>) -> Option<f64> {
    let (mut num, mut den) = (0.0, 0.0);
    for (g, p) in terms {
        num += p.weight * g * p.q;
        den += p.weight * g * g;
    }
    (den > 0.0 && den.is_finite()).then(|| num / den)
}

/// √(mean((r/se)²)) over (residual, standard error) pairs; `None` when any
/// standard error is missing or not > 0.
fn rms_in_standard_errors(pairs: impl Iterator<Item = (f64, Option<f64>)>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for (r, se) in pairs {
        let se = se.filter(|se| *se > 0.0)?;
        s += (r / se).powi(2);
        n += 1;
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// Leave-one-bed-out cross-validation of `cand` on `beds`.
pub fn lobo(cand: &Candidate, beds: &[Bed]) -> Result<Lobo, CandidateError> {
    let mut folds = Vec::new();
    let (mut s, mut sw, mut w, mut sq, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for (i, out) in beds.iter().enumerate() {
        let train: Vec<&Bed> = beds
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, b)| b)
            .collect();
        let fit = fit_candidate(cand, &train).map_err(|e| CandidateError::Fold {
            bed: out.label.clone(),
            reason: Box::new(e),
        })?;
        let q: Vec<f64> = out
            .points
            .iter()
            .map(|p| fit.form.flux(p.u_star, &out.inputs))
            .collect();
        if q.iter().any(|x| x.is_nan()) {
            return Err(CandidateError::UndefinedForBed {
                bed: out.label.clone(),
            });
        }
        let mut fs = 0.0;
        for (p, qp) in out.points.iter().zip(&q) {
            let r = qp - p.q;
            fs += r * r;
            sw += p.weight * r * r;
            w += p.weight;
            sq += p.q * p.q;
            n += 1;
        }
        s += fs;
        folds.push(LoboFold {
            bed: out.label.clone(),
            rmse_kg_m_s: (fs / out.points.len() as f64).sqrt(),
            u_star_it_m_s: fit.form.threshold(&out.inputs),
            constants: fit.form.k,
            notes: fit.notes,
            q,
        });
    }
    let rmse = (s / n as f64).sqrt();
    let (per_bed, per_bed_se) = per_bed_errors(beds, cand.per_bed_law);
    let ratio = per_bed.map(|p| rmse / p);
    let in_se = rms_in_standard_errors(
        beds.iter()
            .zip(&folds)
            .flat_map(|(b, f)| b.points.iter().zip(&f.q).map(|(p, q)| (q - p.q, p.q_se))),
    );
    Ok(Lobo {
        rmse_kg_m_s: rmse,
        weighted_rmse_kg_m_s: (sw / w).sqrt(),
        relative_rmse: rmse / (sq / n as f64).sqrt(),
        per_bed_fit_rmse_kg_m_s: per_bed,
        ratio_to_per_bed: ratio,
        per_bed_residual_se_kg_m_s: per_bed_se,
        ratio_to_per_bed_residual_se: per_bed_se.map(|p| rmse / p),
        rms_in_standard_errors: in_se,
        target_met: ratio.map(|r| r <= TARGET_RATIO),
        folds,
    })
}

/// The per-bed fits of `law` against their own rows: the RMSE pooled over
/// every row (`None` when a bed has no per-bed fit, as a bed with fewer rows
/// than the law has constants has not), and the residual standard error
/// √(Σ SSR_b / Σ (n_b − p)) over the beds with n_b > p (`None` when no bed
/// has, or when one of them has no per-bed fit): a bed with n_b ≤ p adds no
/// degree of freedom, fitted or not.
fn per_bed_errors(beds: &[Bed], law: FitLaw) -> (Option<f64>, Option<f64>) {
    let p = law.parameters().len();
    let ssr_of = |b: &Bed| -> Option<f64> {
        b.points
            .iter()
            .map(|pt| b.per_bed_q(law, pt.u_star).map(|q| (q - pt.q).powi(2)))
            .sum()
    };
    let mut all = Some((0.0, 0usize));
    let mut with_dof = Some((0.0, 0usize));
    for b in beds {
        let ssr = ssr_of(b);
        let n = b.points.len();
        all = all.zip(ssr).map(|((s, m), r)| (s + r, m + n));
        if n > p {
            with_dof = with_dof.zip(ssr).map(|((s, d), r)| (s + r, d + n - p));
        }
    }
    (
        all.map(|(s, n)| (s / n as f64).sqrt()),
        with_dof
            .filter(|&(_, d)| d > 0)
            .map(|(s, d)| (s / d as f64).sqrt()),
    )
}

/// The candidate with the smallest LOBO RMSE, or, among those within
/// [`PARSIMONY`] of it (or, on exact data, below 10⁻⁶ of the RMS of Q), the
/// one with the fewest free constants, then the first in [`CANDIDATES`]
/// (the simpler forms come first): within the window the LOBO RMSEs tie.
fn choose(candidates: &[CandidateResult], beds: &[Bed]) -> Option<usize> {
    let scored: Vec<(usize, f64, usize)> = candidates
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let l = c.lobo.as_ref()?;
            let free = c.fit.as_ref()?.covariance.parameters.len();
            l.rmse_kg_m_s
                .is_finite()
                .then_some((i, l.rmse_kg_m_s, free))
        })
        .collect();
    let best = scored.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let rms_q = rms_scale(beds.iter().flat_map(|b| b.points.iter().map(|p| p.q)));
    let tie = (best * (1.0 + PARSIMONY)).max(1e-6 * rms_q);
    scored
        .iter()
        .filter(|s| s.1 <= tie)
        .min_by_key(|s| (s.2, s.0))
        .map(|s| s.0)
}

/// Every candidate fitted to `beds` and cross-validated on them.
fn evaluate_candidates(beds: &[Bed]) -> Vec<CandidateResult> {
    let refs: Vec<&Bed> = beds.iter().collect();
    CANDIDATES
        .iter()
        .map(|c| {
            let fit = fit_candidate(c, &refs);
            let lobo = fit.as_ref().ok().map(|_| lobo(c, beds));
            let failure = match (&fit, &lobo) {
                (Err(e), _) => Some(e.to_string()),
                (_, Some(Err(e))) => Some(e.to_string()),
                _ => None,
            };
            CandidateResult {
                candidate: *c,
                fit: fit.ok(),
                lobo: lobo.and_then(Result::ok),
                failure,
            }
        })
        .collect()
}

/// [`SelectionLobo`]: for each bed, the candidates are fitted and
/// cross-validated on the other beds, one is chosen by [`choose`], and its
/// fit to those beds predicts the left-out one. `None` with fewer than three
/// beds (a fold's inner LOBO needs two), or when a fold chooses nothing or
/// predicts NaN.
pub fn selection_lobo(beds: &[Bed]) -> Option<SelectionLobo> {
    if beds.len() < 3 {
        return None;
    }
    let mut folds = Vec::with_capacity(beds.len());
    let (mut ssr, mut sq, mut n) = (0.0, 0.0, 0usize);
    for (i, out) in beds.iter().enumerate() {
        let train: Vec<Bed> = beds
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, b)| b.clone())
            .collect();
        let inner = evaluate_candidates(&train);
        let pick = choose(&inner, &train)?;
        let form = inner[pick].fit.as_ref()?.form;
        let mut fold_ssr = 0.0;
        for p in &out.points {
            let q = form.flux(p.u_star, &out.inputs);
            if q.is_nan() {
                return None;
            }
            fold_ssr += (q - p.q) * (q - p.q);
            sq += p.q * p.q;
            n += 1;
        }
        ssr += fold_ssr;
        folds.push(SelectionFold {
            bed: out.label.clone(),
            chosen: inner[pick].candidate.name,
            rmse_kg_m_s: (fold_ssr / out.points.len() as f64).sqrt(),
        });
    }
    let rmse = (ssr / n as f64).sqrt();
    Some(SelectionLobo {
        rmse_kg_m_s: rmse,
        relative_rmse: rmse / (sq / n as f64).sqrt(),
        folds,
    })
}

/// Parameterise `table` (named `source` in errors and provenance): every
/// candidate fitted to all beds and cross-validated; the chosen one has the
/// smallest LOBO RMSE of Q, unless a simpler one is within [`PARSIMONY`]. Each bed's u\*,it is its u\*,eq at 0.4 m s⁻¹
/// ([`ThresholdRule::Reference`]); see [`parameterise_with`].
pub fn parameterise(table: &Table, source: &str) -> Result<Parameterisation, ParamError> {
    parameterise_with(table, source, ThresholdRule::Reference)
}

/// [`parameterise`] with the rule that reads each bed's observed u\*,it off
/// its rows: [`ThresholdRule::Nearest`] admits a partial table whose beds
/// lack rows at or around 0.4 m s⁻¹ (the provenance and each bed say so).
pub fn parameterise_with(
    table: &Table,
    source: &str,
    threshold_rule: ThresholdRule,
) -> Result<Parameterisation, ParamError> {
    let (beds, provenance, weighted) = beds_of(table, source, threshold_rule)?;
    let candidates = evaluate_candidates(&beds);
    let chosen =
        choose(&candidates, &beds).or_else(|| candidates.iter().position(|c| c.fit.is_some()));
    let Some(chosen) = chosen else {
        return Err(ParamError::NoFit {
            path: source.to_string(),
            reasons: candidates
                .iter()
                .map(|c| {
                    format!(
                        "{}: {}",
                        c.candidate.name,
                        c.failure.clone().unwrap_or_default()
                    )
                })
                .collect::<Vec<_>>()
                .join("; "),
        });
    };
    let span = |f: &dyn Fn(&Bed) -> f64| {
        let lo = beds.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = beds.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        [lo, hi]
    };
    let ustar = |f: fn(f64, f64) -> f64, init: f64| {
        beds.iter()
            .flat_map(|b| b.points.iter().map(|p| p.u_star))
            .fold(init, f)
    };
    let range = FittedRange {
        mean_diameter_m: span(&|b| b.inputs.mean_diameter),
        diameter_sd_m: span(&|b| b.inputs.diameter_sd),
        cohesion_energy_j: span(&|b| b.inputs.cohesion_energy),
        u_star_m_s: [
            ustar(f64::min, f64::INFINITY),
            ustar(f64::max, f64::NEG_INFINITY),
        ],
    };
    let selection_lobo = selection_lobo(&beds);
    Ok(Parameterisation {
        provenance,
        beds,
        weighted,
        range,
        candidates,
        chosen,
        selection_lobo,
    })
}
