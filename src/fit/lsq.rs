//! Weighted least squares of one law against one bed's points: the argmin
//! objectives (Gauss–Newton, Nelder–Mead as a fallback for the nonlinear fit),
//! the closed-form solution of the laws that are linear in their coefficients,
//! and the coefficient covariance s² (JᵀWJ)⁻¹.

use argmin::core::{
    CostFunction, Error as ArgminError, Executor, Jacobian, Operator, State, TerminationReason,
};
use argmin::solver::gaussnewton::GaussNewton;
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use thiserror::Error;

use crate::models::{Bagnold, Duran, FluxConditions, MassFluxLaw, PomeroyGray, Sorensen};

/// The curves fitted to each bed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitLaw {
    /// Bagnold (1941): C.
    Bagnold,
    /// Pomeroy & Gray (1990): C [m s⁻¹], u\*,it from the table.
    PomeroyGray,
    /// Sørensen (2004): α, β, γ, u\*,it from the table.
    Sorensen,
    /// Durán et al. (2011): C, u\*,it from the table.
    Duran,
    /// Durán et al. (2011): C and u\*,it fitted together.
    DuranJoint,
    /// a u\*² + b.
    Quadratic,
    /// a u\*³ + b.
    Cubic,
}

/// A coefficient's name and unit (`""` for dimensionless), as they appear in the outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ParameterSpec {
    /// Name, e.g. `C`, `u_star_it`, `a`.
    pub name: &'static str,
    /// Unit with `_` for spaces and no exponent signs (`m_s` is m s⁻¹,
    /// `kg_s_m3` is kg s m⁻³); empty when dimensionless.
    pub unit: &'static str,
}

const fn spec(name: &'static str, unit: &'static str) -> ParameterSpec {
    ParameterSpec { name, unit }
}

impl FitLaw {
    /// Every law, in output order.
    pub const ALL: [FitLaw; 7] = [
        FitLaw::Bagnold,
        FitLaw::PomeroyGray,
        FitLaw::Sorensen,
        FitLaw::Duran,
        FitLaw::DuranJoint,
        FitLaw::Quadratic,
        FitLaw::Cubic,
    ];

    /// Machine name used in outputs.
    pub fn name(self) -> &'static str {
        match self {
            FitLaw::Bagnold => "bagnold",
            FitLaw::PomeroyGray => "pomeroy_gray",
            FitLaw::Sorensen => "sorensen",
            FitLaw::Duran => "duran",
            FitLaw::DuranJoint => "duran_joint",
            FitLaw::Quadratic => "quadratic",
            FitLaw::Cubic => "cubic",
        }
    }

    /// The fitted coefficients.
    pub fn parameters(self) -> &'static [ParameterSpec] {
        const BAGNOLD: [ParameterSpec; 1] = [spec("C", "")];
        const PG: [ParameterSpec; 1] = [spec("C", "m_s")];
        const SORENSEN: [ParameterSpec; 3] =
            [spec("alpha", ""), spec("beta", ""), spec("gamma", "")];
        const DURAN_JOINT: [ParameterSpec; 2] = [spec("C", ""), spec("u_star_it", "m_s")];
        const QUADRATIC: [ParameterSpec; 2] = [spec("a", "kg_s_m3"), spec("b", "kg_m_s")];
        const CUBIC: [ParameterSpec; 2] = [spec("a", "kg_s2_m4"), spec("b", "kg_m_s")];
        match self {
            FitLaw::Bagnold | FitLaw::Duran => &BAGNOLD,
            FitLaw::PomeroyGray => &PG,
            FitLaw::Sorensen => &SORENSEN,
            FitLaw::DuranJoint => &DURAN_JOINT,
            FitLaw::Quadratic => &QUADRATIC,
            FitLaw::Cubic => &CUBIC,
        }
    }

    /// Whether Q is linear in the coefficients (closed form exists).
    pub fn is_linear(self) -> bool {
        self != FitLaw::DuranJoint
    }

    /// Whether the law uses the threshold u\*,it (and gives 0 at or below it).
    pub fn uses_threshold(self) -> bool {
        matches!(
            self,
            FitLaw::PomeroyGray | FitLaw::Sorensen | FitLaw::Duran | FitLaw::DuranJoint
        )
    }

    /// The published coefficients (docs/model.md §7.6), `None` for the polynomials.
    /// Bagnold's C depends on whether the bed is `non_uniform`; the joint Durán
    /// fit's literature u\*,it is the one in `conditions` (from the table).
    pub fn literature(self, conditions: &FluxConditions, non_uniform: bool) -> Option<Vec<f64>> {
        match self {
            FitLaw::Bagnold => Some(vec![if non_uniform {
                Bagnold::C_NON_UNIFORM
            } else {
                Bagnold::C_UNIFORM
            }]),
            FitLaw::PomeroyGray => Some(vec![PomeroyGray::C]),
            FitLaw::Sorensen => Some(vec![Sorensen::ALPHA, Sorensen::BETA, Sorensen::GAMMA]),
            FitLaw::Duran => Some(vec![Duran::C]),
            FitLaw::DuranJoint => Some(vec![Duran::C, conditions.u_star_it]),
            FitLaw::Quadratic | FitLaw::Cubic => None,
        }
    }

    /// Q [kg m⁻¹ s⁻¹] of the law with coefficients `p` (in the order of
    /// [`FitLaw::parameters`]; missing entries read as NaN) at `u_star`,
    /// evaluated by the law types of [`crate::models`].
    pub fn value(self, p: &[f64], u_star: f64, c: &FluxConditions) -> f64 {
        match self {
            FitLaw::Bagnold => Bagnold::new(at(p, 0)).flux(u_star, c),
            FitLaw::PomeroyGray => PomeroyGray::new(at(p, 0)).flux(u_star, c),
            FitLaw::Sorensen => Sorensen::new(at(p, 0), at(p, 1), at(p, 2)).flux(u_star, c),
            FitLaw::Duran => Duran::new(at(p, 0)).flux(u_star, c),
            FitLaw::DuranJoint => Duran::new(at(p, 0)).flux(
                u_star,
                &FluxConditions {
                    u_star_it: at(p, 1),
                    ..*c
                },
            ),
            FitLaw::Quadratic => at(p, 0) * u_star * u_star + at(p, 1),
            FitLaw::Cubic => at(p, 0) * u_star.powi(3) + at(p, 1),
        }
    }

    /// ∂Q/∂p at `u_star`, into `out` (one entry per coefficient; extra entries
    /// are left alone or, for linear laws, set to 0).
    pub fn gradient(self, p: &[f64], u_star: f64, c: &FluxConditions, out: &mut [f64]) {
        match self {
            FitLaw::DuranJoint => {
                let c2 = FluxConditions {
                    u_star_it: at(p, 1),
                    ..*c
                };
                let g = [
                    Duran::new(1.0).flux(u_star, &c2),
                    Duran::new(at(p, 0)).d_flux_d_threshold(u_star, &c2),
                ];
                for (o, g) in out.iter_mut().zip(g) {
                    *o = g;
                }
            }
            _ => {
                // Linear: the derivative along p_k is the law with p = e_k.
                let mut e = vec![0.0; out.len().max(self.parameters().len())];
                for k in 0..out.len() {
                    e[k] = 1.0;
                    out[k] = self.value(&e, u_star, c);
                    e[k] = 0.0;
                }
            }
        }
    }
}

/// One bed's points: u\*, Q and the weight of each.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    /// Friction velocity u\* [m s⁻¹].
    pub u_star: Vec<f64>,
    /// Integrated mass flux Q [kg m⁻¹ s⁻¹].
    pub q: Vec<f64>,
    /// Weight of each point (1/Q_sd² or 1).
    pub weight: Vec<f64>,
}

impl Observations {
    /// Unweighted points.
    pub fn unweighted(u_star: Vec<f64>, q: Vec<f64>) -> Observations {
        let weight = vec![1.0; u_star.len()];
        Observations { u_star, q, weight }
    }

    /// Points weighted by 1/sd².
    pub fn with_sd(u_star: Vec<f64>, q: Vec<f64>, sd: &[f64]) -> Observations {
        let weight = sd.iter().map(|s| 1.0 / (s * s)).collect();
        Observations { u_star, q, weight }
    }

    /// Number of points (the shortest of the three vectors, should they differ).
    pub fn len(&self) -> usize {
        self.u_star.len().min(self.q.len()).min(self.weight.len())
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.u_star.is_empty()
    }
}

/// One fitted coefficient.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coefficient {
    /// Name and unit.
    #[serde(flatten)]
    pub spec: ParameterSpec,
    /// Fitted value.
    pub value: f64,
    /// Standard error from s² (JᵀWJ)⁻¹ (`None` with as many points as coefficients).
    pub standard_error: Option<f64>,
    /// Published value, where there is one.
    pub literature: Option<f64>,
}

/// Misfit measures of a curve against the points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Misfit {
    /// √(mean r²) [kg m⁻¹ s⁻¹], r = Q_law − Q.
    pub rmse_kg_m_s: f64,
    /// √(Σ w r² / Σ w) [kg m⁻¹ s⁻¹]: what the fit minimises; equals the RMSE
    /// when the points are unweighted.
    pub weighted_rmse_kg_m_s: f64,
}

/// The fit of one law to one bed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LawFit {
    /// Which law.
    pub law: FitLaw,
    /// Fitted coefficients.
    pub coefficients: Vec<Coefficient>,
    /// The threshold u\*,it [m s⁻¹] the curve uses (table value, or fitted for
    /// `duran_joint`; `None` for laws without one).
    pub u_star_it_m_s: Option<f64>,
    /// Misfit of the fitted curve.
    pub fitted: Misfit,
    /// Misfit of the same law with the published coefficients.
    pub literature: Option<Misfit>,
    /// Number of points.
    pub points: usize,
    /// Which solver produced the coefficients.
    pub solver: &'static str,
    /// Solver iterations.
    pub iterations: u64,
}

/// Why a law could not be fitted to a set of points.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LawFitError {
    /// Fewer usable points than coefficients.
    #[error("{points} point(s){where_} for {parameters} coefficient(s)")]
    TooFewPoints {
        /// Usable points.
        points: usize,
        /// Coefficients of the law.
        parameters: usize,
        /// Which points count (" above u*,it" for threshold laws).
        where_: &'static str,
    },
    /// The problem has no unique finite solution.
    #[error("{0}")]
    Degenerate(String),
}

/// `p[k]`, or NaN when `p` is too short.
fn at(p: &[f64], k: usize) -> f64 {
    p.get(k).copied().unwrap_or(f64::NAN)
}

/// Singular values and Vᵀ of `a`, or `None` when `a` holds non-finite entries,
/// the SVD does not converge, or `a` is (numerically) rank deficient.
fn full_rank_svd(
    a: DMatrix<f64>,
    compute_u: bool,
) -> Option<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    if a.is_empty() || !a.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = a.try_svd(compute_u, true, f64::EPSILON, 10_000)?;
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    (smax > 0.0 && smin > smax * 1e-13).then_some(svd)
}

/// Misfit of `law` with coefficients `p`.
pub fn misfit(law: FitLaw, p: &[f64], c: &FluxConditions, obs: &Observations) -> Misfit {
    let (mut s, mut sw, mut w) = (0.0, 0.0, 0.0);
    for i in 0..obs.len() {
        let r = law.value(p, obs.u_star[i], c) - obs.q[i];
        s += r * r;
        sw += obs.weight[i] * r * r;
        w += obs.weight[i];
    }
    let n = obs.len().max(1) as f64;
    Misfit {
        rmse_kg_m_s: (s / n).sqrt(),
        weighted_rmse_kg_m_s: if w > 0.0 { (sw / w).sqrt() } else { f64::NAN },
    }
}

/// √w-scaled Jacobian (n × p) of `law` at `p`.
fn weighted_jacobian(
    law: FitLaw,
    p: &[f64],
    c: &FluxConditions,
    obs: &Observations,
) -> DMatrix<f64> {
    let np = p.len();
    let mut j = DMatrix::zeros(obs.len(), np);
    let mut g = vec![0.0; np];
    for i in 0..obs.len() {
        law.gradient(p, obs.u_star[i], c, &mut g);
        let sw = obs.weight[i].sqrt();
        for k in 0..np {
            j[(i, k)] = sw * g[k];
        }
    }
    j
}

/// Closed-form weighted least squares of a law linear in its coefficients
/// (SVD of √W Φ, so collinear bases such as Sørensen's lose no accuracy to the
/// normal equations). `None` for the nonlinear joint Durán fit or a rank-deficient
/// design.
pub fn closed_form(law: FitLaw, c: &FluxConditions, obs: &Observations) -> Option<Vec<f64>> {
    if !law.is_linear() || obs.len() < law.parameters().len() {
        return None;
    }
    let np = law.parameters().len();
    let a = weighted_jacobian(law, &vec![0.0; np], c, obs);
    let b = DVector::from_iterator(
        obs.len(),
        (0..obs.len()).map(|i| obs.weight[i].sqrt() * obs.q[i]),
    );
    if !b.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = full_rank_svd(a, true)?;
    let x = svd.solve(&b, 0.0).ok()?;
    let v: Vec<f64> = x.iter().copied().collect();
    v.iter().all(|x| x.is_finite()).then_some(v)
}

/// The argmin problem: scaled residuals √w (Q_law − Q)/s and their Jacobian.
struct Problem<'a> {
    law: FitLaw,
    conditions: &'a FluxConditions,
    obs: &'a Observations,
    /// Residual scale s = √(Σ w Q²/n), so the cost is O(1) and argmin's absolute
    /// tolerance on it is a relative one.
    scale: f64,
}

impl Problem<'_> {
    fn residuals(&self, p: &[f64]) -> DVector<f64> {
        DVector::from_iterator(
            self.obs.len(),
            (0..self.obs.len()).map(|i| {
                self.obs.weight[i].sqrt()
                    * (self.law.value(p, self.obs.u_star[i], self.conditions) - self.obs.q[i])
                    / self.scale
            }),
        )
    }
}

impl Operator for Problem<'_> {
    type Param = DVector<f64>;
    type Output = DVector<f64>;

    fn apply(&self, p: &DVector<f64>) -> Result<DVector<f64>, ArgminError> {
        let r = self.residuals(p.as_slice());
        if r.iter().all(|x| x.is_finite()) {
            Ok(r)
        } else {
            Err(ArgminError::msg("non-finite residual"))
        }
    }
}

impl Jacobian for Problem<'_> {
    type Param = DVector<f64>;
    type Jacobian = DMatrix<f64>;

    fn jacobian(&self, p: &DVector<f64>) -> Result<DMatrix<f64>, ArgminError> {
        let j = weighted_jacobian(self.law, p.as_slice(), self.conditions, self.obs) / self.scale;
        if j.iter().all(|x| x.is_finite()) {
            Ok(j)
        } else {
            Err(ArgminError::msg("non-finite Jacobian"))
        }
    }
}

impl CostFunction for Problem<'_> {
    type Param = DVector<f64>;
    type Output = f64;

    fn cost(&self, p: &DVector<f64>) -> Result<f64, ArgminError> {
        let r = self.residuals(p.as_slice());
        let c = r.norm_squared();
        Ok(if c.is_finite() { c } else { f64::INFINITY })
    }
}

/// A solver's result: best parameters, their cost Σr², iterations, and whether
/// the solver met its own convergence test (not merely its iteration limit).
type Solved = (Vec<f64>, f64, u64, bool);

/// Gauss–Newton from `p0`.
fn gauss_newton(problem: Problem<'_>, p0: &[f64]) -> Option<Solved> {
    let solver = GaussNewton::new().with_tolerance(1e-13).ok()?;
    let start = DVector::from_column_slice(p0);
    let res = Executor::new(problem, solver)
        .configure(|s| s.param(start).max_iters(100))
        .run()
        .ok()?;
    let state = res.state();
    let p = state.get_best_param()?.as_slice().to_vec();
    let cost = state.get_best_cost();
    let converged = state.get_termination_reason() == Some(&TerminationReason::SolverConverged);
    (cost.is_finite() && p.iter().all(|x| x.is_finite()))
        .then(|| (p, cost * cost, state.get_iter(), converged))
}

/// Nelder–Mead from `p0` (simplex of ±10 % steps); for the nonlinear fit when
/// Gauss–Newton fails.
fn nelder_mead(problem: Problem<'_>, p0: &[f64]) -> Option<Solved> {
    let mut simplex = vec![DVector::from_column_slice(p0)];
    for k in 0..p0.len() {
        let mut v = DVector::from_column_slice(p0);
        v[k] = if v[k] != 0.0 { v[k] * 1.1 } else { 1e-3 };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-12).ok()?;
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(5000))
        .run()
        .ok()?;
    let state = res.state();
    let p = state.get_best_param()?.as_slice().to_vec();
    let cost = state.get_best_cost();
    let converged = state.get_termination_reason() == Some(&TerminationReason::SolverConverged);
    (cost.is_finite() && p.iter().all(|x| x.is_finite()))
        .then(|| (p, cost, state.get_iter(), converged))
}

/// Fit `law` to `obs` under `conditions` (u\*,it of `conditions` is the table's
/// threshold; the joint Durán fit frees it). Linear laws are solved by argmin's
/// Gauss–Newton from the published coefficients (one step is exact; more refine
/// round-off); the joint Durán fit starts from the closed-form C at the table's
/// u\*,it and falls back to Nelder–Mead, polished by Gauss–Newton, when
/// Gauss–Newton does not improve on its start.
pub fn fit_law(
    law: FitLaw,
    conditions: &FluxConditions,
    non_uniform: bool,
    obs: &Observations,
) -> Result<LawFit, LawFitError> {
    let np = law.parameters().len();
    let all = distinct(obs.u_star.iter().copied());
    if all < np {
        return Err(LawFitError::TooFewPoints {
            points: all,
            parameters: np,
            where_: " (distinct u*)",
        });
    }
    if law.uses_threshold() && law != FitLaw::DuranJoint {
        let above = distinct(
            obs.u_star
                .iter()
                .copied()
                .filter(|u| *u > conditions.u_star_it),
        );
        if above < np {
            return Err(LawFitError::TooFewPoints {
                points: above,
                parameters: np,
                where_: " (distinct u* above u*,it)",
            });
        }
    }
    let literature = law.literature(conditions, non_uniform);
    let n = obs.len() as f64;
    let s2q: f64 = (0..obs.len())
        .map(|i| obs.weight[i] * obs.q[i] * obs.q[i])
        .sum::<f64>()
        / n;
    let scale = if s2q > 0.0 && s2q.is_finite() {
        s2q.sqrt()
    } else {
        1.0
    };
    let problem = || Problem {
        law,
        conditions,
        obs,
        scale,
    };
    let start_cost = |p: &[f64]| {
        problem()
            .cost(&DVector::from_column_slice(p))
            .unwrap_or(f64::INFINITY)
    };

    let (p, solver, iterations) = if law.is_linear() {
        let p0 = literature.clone().unwrap_or_else(|| vec![0.0; np]);
        let (p, _, it, _) = gauss_newton(problem(), &p0).ok_or_else(|| {
            LawFitError::Degenerate("Gauss-Newton found no solution (singular design)".into())
        })?;
        (p, "argmin Gauss-Newton", it)
    } else {
        let u_it0 = conditions.u_star_it;
        let c0 = closed_form(FitLaw::Duran, conditions, obs)
            .map(|c| c[0])
            .unwrap_or(Duran::C);
        let p0 = vec![c0, u_it0];
        let c_start = start_cost(&p0);
        let accept = |s: &Solved, from: f64| s.3 && s.1 <= from && admissible(&s.0, obs);
        match gauss_newton(problem(), &p0) {
            Some(s) if accept(&s, c_start) => (s.0, "argmin Gauss-Newton", s.2),
            _ => {
                let nm = nelder_mead(problem(), &p0).filter(|s| s.3).ok_or_else(|| {
                    LawFitError::Degenerate(
                        "neither Gauss-Newton nor Nelder-Mead converged: the optimum drifts \
                             towards u*,it -> 0 or past the largest u*, so the points do not have \
                             the shape of the law"
                            .into(),
                    )
                })?;
                match gauss_newton(problem(), &nm.0) {
                    Some(s) if accept(&s, start_cost(&nm.0)) => {
                        (s.0, "argmin Nelder-Mead + Gauss-Newton", nm.2 + s.2)
                    }
                    _ => (nm.0, "argmin Nelder-Mead", nm.2),
                }
            }
        }
    };
    if law == FitLaw::DuranJoint && !admissible(&p, obs) {
        return Err(LawFitError::Degenerate(format!(
            "the joint fit ends at C = {}, u*,it = {} m s-1, outside C > 0, 0 < u*,it < max u*: \
             the points do not have the shape of the law",
            p[0], p[1]
        )));
    }
    let cond_fit = match law {
        FitLaw::DuranJoint => FluxConditions {
            u_star_it: p[1],
            ..*conditions
        },
        _ => *conditions,
    };
    let se = standard_errors(law, &p, &cond_fit, obs);
    let coefficients = law
        .parameters()
        .iter()
        .enumerate()
        .map(|(k, spec)| Coefficient {
            spec: *spec,
            value: p[k],
            standard_error: se.as_ref().map(|s| s[k]),
            literature: literature.as_ref().map(|l| l[k]),
        })
        .collect();
    Ok(LawFit {
        law,
        coefficients,
        u_star_it_m_s: match law {
            FitLaw::DuranJoint => Some(p[1]),
            l if l.uses_threshold() => Some(conditions.u_star_it),
            _ => None,
        },
        fitted: misfit(law, &p, conditions, obs),
        literature: literature.map(|l| misfit(law, &l, conditions, obs)),
        points: obs.len(),
        solver,
        iterations,
    })
}

/// Number of distinct values.
fn distinct(values: impl Iterator<Item = f64>) -> usize {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v.len()
}

/// C > 0 and 0 < u\*,it < max u\* for the joint Durán fit.
fn admissible(p: &[f64], obs: &Observations) -> bool {
    let umax = obs.u_star.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    p[0] > 0.0 && p[1] > 0.0 && p[1] < umax
}

/// Standard errors √diag(s² (JᵀWJ)⁻¹), s² = Σ w r²/(n − p); `None` when n = p
/// or JᵀWJ is singular.
pub fn standard_errors(
    law: FitLaw,
    p: &[f64],
    c: &FluxConditions,
    obs: &Observations,
) -> Option<Vec<f64>> {
    let np = p.len();
    if obs.len() <= np {
        return None;
    }
    let mut chi2 = 0.0;
    for i in 0..obs.len() {
        let r = law.value(p, obs.u_star[i], c) - obs.q[i];
        chi2 += obs.weight[i] * r * r;
    }
    let s2 = chi2 / (obs.len() - np) as f64;
    let j = weighted_jacobian(law, p, c, obs);
    if !s2.is_finite() {
        return None;
    }
    let svd = full_rank_svd(j, false)?;
    let v_t = svd.v_t?;
    let mut out = vec![0.0; np];
    for (k, o) in out.iter_mut().enumerate() {
        let var: f64 = (0..np)
            .map(|m| (v_t[(m, k)] / svd.singular_values[m]).powi(2))
            .sum();
        *o = (s2 * var).sqrt();
    }
    Some(out)
}
