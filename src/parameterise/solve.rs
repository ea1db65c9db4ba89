//! Nonlinear weighted least squares of the closed forms over many beds with
//! argmin: Gauss–Newton, with a Nelder–Mead fallback polished by Gauss–Newton
//! (as [`crate::fit`] fits its joint Durán law), and the covariance
//! s² (JᵀWJ)⁻¹ of the free coefficients.

use argmin::core::{
    CostFunction, Error as ArgminError, Executor, Jacobian, Operator, State, TerminationReason,
};
use argmin::solver::gaussnewton::GaussNewton;
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DMatrix, DVector};

/// √w-scaled residuals (n) and their Jacobian (n × p) at a parameter vector;
/// `None` where the model is not defined (a non-positive threshold).
pub(crate) type Model<'a> = dyn Fn(&[f64]) -> Option<(Vec<f64>, DMatrix<f64>)> + 'a;

struct Problem<'a, 'b> {
    model: &'b Model<'a>,
    /// Residual scale, so argmin's absolute tolerances act as relative ones.
    scale: f64,
}

impl Operator for Problem<'_, '_> {
    type Param = DVector<f64>;
    type Output = DVector<f64>;

    fn apply(&self, p: &DVector<f64>) -> Result<DVector<f64>, ArgminError> {
        match (self.model)(p.as_slice()) {
            Some((r, _)) if r.iter().all(|x| x.is_finite()) => {
                Ok(DVector::from_vec(r) / self.scale)
            }
            _ => Err(ArgminError::msg("model undefined at these coefficients")),
        }
    }
}

impl Jacobian for Problem<'_, '_> {
    type Param = DVector<f64>;
    type Jacobian = DMatrix<f64>;

    fn jacobian(&self, p: &DVector<f64>) -> Result<DMatrix<f64>, ArgminError> {
        match (self.model)(p.as_slice()) {
            Some((_, j)) if j.iter().all(|x| x.is_finite()) => Ok(j / self.scale),
            _ => Err(ArgminError::msg("Jacobian undefined at these coefficients")),
        }
    }
}

impl CostFunction for Problem<'_, '_> {
    type Param = DVector<f64>;
    type Output = f64;

    fn cost(&self, p: &DVector<f64>) -> Result<f64, ArgminError> {
        Ok(match (self.model)(p.as_slice()) {
            Some((r, _)) => {
                let c: f64 = r.iter().map(|x| (x / self.scale).powi(2)).sum();
                if c.is_finite() {
                    c
                } else {
                    f64::INFINITY
                }
            }
            None => f64::INFINITY,
        })
    }
}

/// A solution: coefficients and the solver that found them.
pub(crate) struct Solution {
    pub p: Vec<f64>,
    pub solver: &'static str,
}

fn chi2(model: &Model<'_>, p: &[f64]) -> f64 {
    match model(p) {
        Some((r, _)) => {
            let c: f64 = r.iter().map(|x| x * x).sum();
            if c.is_finite() {
                c
            } else {
                f64::INFINITY
            }
        }
        None => f64::INFINITY,
    }
}

fn gauss_newton(model: &Model<'_>, scale: f64, p0: &[f64]) -> Option<(Vec<f64>, u64, bool)> {
    let solver = GaussNewton::new().with_tolerance(1e-14).ok()?;
    let res = Executor::new(Problem { model, scale }, solver)
        .configure(|s| s.param(DVector::from_column_slice(p0)).max_iters(200))
        .run()
        .ok()?;
    let state = res.state();
    let p = state.get_best_param()?.as_slice().to_vec();
    let ok = state.get_termination_reason() == Some(&TerminationReason::SolverConverged);
    p.iter()
        .all(|x| x.is_finite())
        .then_some((p, state.get_iter(), ok))
}

fn nelder_mead(model: &Model<'_>, scale: f64, p0: &[f64]) -> Option<(Vec<f64>, u64)> {
    let mut simplex = vec![DVector::from_column_slice(p0)];
    for k in 0..p0.len() {
        let mut v = DVector::from_column_slice(p0);
        v[k] = if v[k] != 0.0 { v[k] * 1.1 } else { 0.05 };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-13).ok()?;
    let res = Executor::new(Problem { model, scale }, solver)
        .configure(|s| s.max_iters(20_000))
        .run()
        .ok()?;
    let state = res.state();
    let p = state.get_best_param()?.as_slice().to_vec();
    p.iter()
        .all(|x| x.is_finite())
        .then_some((p, state.get_iter()))
}

/// Minimise Σ r² of `model` from `p0`: Gauss–Newton, accepted when it
/// converges to a cost no larger than the start's; otherwise Nelder–Mead, then
/// Gauss–Newton from there if that improves it. `scale` makes the cost O(1).
pub(crate) fn least_squares(model: &Model<'_>, scale: f64, p0: &[f64]) -> Option<Solution> {
    let start = chi2(model, p0);
    if let Some((p, _, true)) = gauss_newton(model, scale, p0) {
        let c = chi2(model, &p);
        if c.is_finite() && c <= start {
            return Some(Solution {
                p,
                solver: "argmin Gauss-Newton",
            });
        }
    }
    let (nm, _) = nelder_mead(model, scale, p0)?;
    let c_nm = chi2(model, &nm);
    if !c_nm.is_finite() {
        return None;
    }
    if let Some((p, _, true)) = gauss_newton(model, scale, &nm) {
        let c = chi2(model, &p);
        if c.is_finite() && c <= c_nm {
            return Some(Solution {
                p,
                solver: "argmin Nelder-Mead + Gauss-Newton",
            });
        }
    }
    Some(Solution {
        p: nm,
        solver: "argmin Nelder-Mead",
    })
}

/// s² (JᵀWJ)⁻¹ with s² = Σ w r²/(n − p) at `p`, through the SVD of √W J;
/// `None` when n ≤ p or the Jacobian is rank deficient.
pub(crate) fn covariance(model: &Model<'_>, p: &[f64]) -> Option<DMatrix<f64>> {
    let (r, j) = model(p)?;
    let (n, np) = (r.len(), p.len());
    if n <= np {
        return None;
    }
    let s2 = r.iter().map(|x| x * x).sum::<f64>() / (n - np) as f64;
    if !s2.is_finite() || !j.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = j.try_svd(false, true, f64::EPSILON, 10_000)?;
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if !(smax > 0.0 && smin > smax * 1e-13) {
        return None;
    }
    let v_t = svd.v_t?;
    let mut cov = DMatrix::zeros(np, np);
    for a in 0..np {
        for b in 0..np {
            cov[(a, b)] = s2
                * (0..np)
                    .map(|m| v_t[(m, a)] * v_t[(m, b)] / svd.singular_values[m].powi(2))
                    .sum::<f64>();
        }
    }
    Some(cov)
}
