//! Statistics of a whole recorded time series (a finished case's
//! `series/<id>.csv`), after the run: where its equilibrated part begins, the
//! mean of that part with a standard error that counts the correlation of
//! neighbouring samples, and a drift test on it.
//!
//! A run's own statistics ([`super::Statistics`]) see only its last windows,
//! averaged in ten blocks. On the LES's laptop grid Q and the mass aloft
//! swing by 15 % (one sample's spread) with correlation times of 5–15 s, so
//! that a 60 s window holds a handful of independent samples and two of them
//! can differ by more than any useful tolerance (data/README.md, les-table).
//! The whole record past its spin-up holds several times more, and these are
//! the tools to use it.
//!
//! - The integrated autocorrelation time τ with Sokal's automatic window
//!   (Madras & Sokal 1988, J. Stat. Phys. 50, 109; Sokal 1997, "Monte Carlo
//!   methods in statistical mechanics", §3): τ(M) = ½ + Σ_{k=1..M} ρ(k), with
//!   M the smallest lag where M ≥ c τ(M), c = [`SOKAL_WINDOW`].
//! - The standard error of the mean, s √(2τ/n): the n samples are worth
//!   n/(2τ) independent ones.
//! - The start of the equilibrated part by Chodera's rule (Chodera 2016,
//!   J. Chem. Theory Comput. 12, 1799): the start t₀ that leaves the most
//!   independent samples, n(t₀)/(2τ(t₀)). A transient inflates the variance
//!   and the correlation of any part that holds it, so a part without it is
//!   worth more despite its fewer samples.

/// The c of Sokal's automatic window, M ≥ c τ(M): for a correlation that
/// decays about exponentially, the neglected tail is then e^{−c} of τ while
/// the noise of the sum grows as √M. Sokal (1997) advises c between 4 and 6;
/// 5 is the usual choice (e.g. the emcee sampler's default).
pub const SOKAL_WINDOW: f64 = 5.0;

/// Independent samples a part must hold for its standard error to be trusted
/// ([`SeriesStats::independent_samples`]): with ν of them a standard
/// deviation is uncertain by about 1/√(2ν), 22 % at 10.
pub const MIN_INDEPENDENT_SAMPLES: f64 = 10.0;

/// The integrated autocorrelation time of `x` in samples (τ = ½ for
/// uncorrelated samples), and whether Sokal's window closed within the
/// first half of the series (else τ is a lower bound: the series is too
/// short for its own correlation). A constant series has τ = ½.
pub fn autocorrelation_time(x: &[f64]) -> (f64, bool) {
    let n = x.len();
    if n < 4 {
        return (0.5, false);
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let c0 = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
    // A constant series (u*,s of a one-way flow) deviates from its computed
    // mean only by the mean's rounding, the same for every sample: that is
    // no correlation, and no variance either.
    let rounding = 4.0 * n as f64 * f64::EPSILON * mean.abs();
    if c0.sqrt() <= rounding {
        return (0.5, true);
    }
    let mut tau = 0.5;
    for lag in 1..n / 2 {
        let ck = x[..n - lag]
            .iter()
            .zip(&x[lag..])
            .map(|(a, b)| (a - mean) * (b - mean))
            .sum::<f64>()
            / n as f64;
        tau += ck / c0;
        if lag as f64 >= SOKAL_WINDOW * tau {
            return (tau.max(0.5), true);
        }
    }
    (tau.max(0.5), false)
}

/// Mean, spread and drift of one quantity over a part of its record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesStats {
    pub samples: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1).
    pub sd: f64,
    /// Integrated autocorrelation time [samples].
    pub tau: f64,
    /// Whether Sokal's window closed ([`autocorrelation_time`]).
    pub tau_converged: bool,
    /// n / (2τ).
    pub independent_samples: f64,
    /// Standard error of the mean, sd √(2τ/n).
    pub se: f64,
    /// Change of the least-squares line over the part's span (same unit as x).
    pub drift: f64,
    /// Its standard error, from the residuals about the line and their own
    /// autocorrelation time.
    pub drift_se: f64,
}

impl SeriesStats {
    /// Whether the mean of this part stands for the equilibrium value to
    /// within `tolerance` × |mean|. The line fitted to the part sets the
    /// mean's offset from the value at the part's end, D/2; that offset plus
    /// one standard error of it, (|D| + s_D)/2, must be within tolerance
    /// (the test of [`super::drift_is_within`], on the mean rather than on the
    /// whole span). The part must also hold [`MIN_INDEPENDENT_SAMPLES`] with
    /// a closed Sokal window, or its errors are not known.
    pub fn is_settled(&self, tolerance: f64) -> bool {
        self.tau_converged
            && self.independent_samples >= MIN_INDEPENDENT_SAMPLES
            && self.mean.is_finite()
            && 0.5 * (self.drift.abs() + self.drift_se) <= tolerance * self.mean.abs()
    }
}

/// The statistics of `x` sampled at times `t` (equal lengths, at least
/// three samples, times increasing).
pub fn series_stats(t: &[f64], x: &[f64]) -> SeriesStats {
    let n = x.len().min(t.len());
    let (t, x) = (&t[..n], &x[..n]);
    let nf = n as f64;
    let mean = x.iter().sum::<f64>() / nf;
    let sd = if n > 1 {
        (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (nf - 1.0)).sqrt()
    } else {
        0.0
    };
    let (tau, tau_converged) = autocorrelation_time(x);
    let independent_samples = nf / (2.0 * tau);
    let se = sd / independent_samples.sqrt();
    let (drift, drift_se) = if n >= 3 {
        let t_mean = t.iter().sum::<f64>() / nf;
        let sxx: f64 = t.iter().map(|v| (v - t_mean).powi(2)).sum();
        let sxy: f64 = t
            .iter()
            .zip(x)
            .map(|(a, b)| (a - t_mean) * (b - mean))
            .sum();
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let residuals: Vec<f64> = t
            .iter()
            .zip(x)
            .map(|(a, b)| b - mean - slope * (a - t_mean))
            .collect();
        let rss: f64 = residuals.iter().map(|r| r * r).sum();
        let (tau_r, _) = autocorrelation_time(&residuals);
        // Correlated residuals: the slope's variance grows by 2τ as the mean's does.
        let se_slope = if sxx > 0.0 {
            (rss / (nf - 2.0) / sxx * 2.0 * tau_r).sqrt()
        } else {
            0.0
        };
        let span = t[n - 1] - t[0];
        (slope * span, se_slope * span)
    } else {
        (0.0, f64::INFINITY)
    };
    SeriesStats {
        samples: n,
        mean,
        sd,
        tau,
        tau_converged,
        independent_samples,
        se,
        drift,
        drift_se,
    }
}

/// Chodera's start of the equilibrated part of `x` (Chodera 2016): the index
/// i₀ among every `stride`-th sample of the series' first half that
/// maximises the independent samples of x[i₀..], (n − i₀)/(2τ). Restricted
/// to the first half so that the part is never the noisy tail of a record.
pub fn equilibration_start(x: &[f64], stride: usize) -> usize {
    let n = x.len();
    let stride = stride.max(1);
    let mut best = (0, f64::NEG_INFINITY);
    for start in (0..=n / 2).step_by(stride) {
        let part = &x[start..];
        let (tau, _) = autocorrelation_time(part);
        let independent = part.len() as f64 / (2.0 * tau);
        if independent > best.1 {
            best = (start, independent);
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// An AR(1) series x_{i+1} = φ x_i + ε: τ = (1 + φ) / (2 (1 − φ)) exactly.
    fn ar1(phi: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut x = Vec::with_capacity(n);
        // Start from the stationary distribution, variance 1/(1 − φ²).
        let mut v: f64 = rng.sample::<f64, _>(StandardNormal) / (1.0 - phi * phi).sqrt();
        for _ in 0..n {
            x.push(v);
            v = phi * v + rng.sample::<f64, _>(StandardNormal);
        }
        x
    }

    #[test]
    fn the_autocorrelation_time_of_ar1_series_matches_the_analytic_value() {
        for phi in [0.0, 0.5, 0.9] {
            let exact = (1.0 + phi) / (2.0 * (1.0 - phi));
            let mut estimates = Vec::new();
            for seed in 0..20 {
                let (tau, converged) = autocorrelation_time(&ar1(phi, 20_000, seed));
                assert!(converged);
                estimates.push(tau);
            }
            let mean = estimates.iter().sum::<f64>() / estimates.len() as f64;
            // The window's bias is e^{-c}-small; its noise over 20 series ~1 %.
            assert!(
                (mean - exact).abs() <= 0.05 * exact,
                "phi {phi}: tau {mean} against {exact}"
            );
        }
    }

    #[test]
    fn the_standard_error_covers_the_spread_of_means_of_independent_series() {
        // The mean of a correlated series scatters by its standard error:
        // over 200 AR(1) series of φ = 0.8 (τ = 4.5) of 2 000 samples, the
        // spread of the means matches the typical se within 15 %.
        let (mut means, mut ses) = (Vec::new(), Vec::new());
        for seed in 0..200 {
            let x = ar1(0.8, 2000, 100 + seed);
            let t: Vec<f64> = (0..x.len()).map(|i| i as f64).collect();
            let s = series_stats(&t, &x);
            means.push(s.mean);
            ses.push(s.se);
        }
        let m = means.iter().sum::<f64>() / 200.0;
        let spread = (means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 199.0).sqrt();
        let typical = (ses.iter().map(|s| s * s).sum::<f64>() / 200.0).sqrt();
        assert!(
            (spread / typical - 1.0).abs() < 0.15,
            "spread {spread}, se {typical}"
        );
        // And the naive error, which ignores the correlation, would be 3× too small.
        let naive = typical / (2.0f64 * 4.5).sqrt();
        assert!(spread > 2.5 * naive);
    }

    #[test]
    fn a_constant_series_has_no_error_and_no_drift() {
        let x = vec![0.25; 100];
        let t: Vec<f64> = (0..100).map(|i| 0.5 * i as f64).collect();
        let s = series_stats(&t, &x);
        assert_eq!(s.mean, 0.25);
        assert_eq!((s.sd, s.se, s.drift, s.drift_se), (0.0, 0.0, 0.0, 0.0));
        assert!(s.is_settled(0.01));
    }

    #[test]
    fn a_linear_drift_is_measured_exactly_and_a_drifting_series_is_not_settled() {
        // 1 + 0.3 t/T plus correlated noise of 5 %: the fitted drift is 0.3
        // within its error, and the mean is off its end value by 15 %.
        let noise = ar1(0.8, 600, 7);
        let t: Vec<f64> = (0..600).map(|i| 0.5 * i as f64).collect();
        let x: Vec<f64> = t
            .iter()
            .zip(&noise)
            .map(|(ti, e)| 1.0 + 0.3 * ti / 299.5 + 0.05 * 0.6 * e)
            .collect();
        let s = series_stats(&t, &x);
        assert!((s.drift - 0.3).abs() < 3.0 * s.drift_se, "{s:?}");
        assert!(!s.is_settled(0.1));
        // Without the drift, the same noise is settled at 10 %.
        let flat: Vec<f64> = noise.iter().map(|e| 1.15 + 0.05 * 0.6 * e).collect();
        assert!(series_stats(&t, &flat).is_settled(0.1));
    }

    #[test]
    fn too_few_independent_samples_are_never_settled() {
        // φ = 0.99 (τ ≈ 100 samples) over 600 samples: 3 independent ones.
        let x: Vec<f64> = ar1(0.99, 600, 3).iter().map(|e| 10.0 + e).collect();
        let t: Vec<f64> = (0..600).map(|i| i as f64).collect();
        let s = series_stats(&t, &x);
        assert!(s.independent_samples < MIN_INDEPENDENT_SAMPLES, "{s:?}");
        assert!(!s.is_settled(0.5));
    }

    #[test]
    fn the_equilibration_start_falls_after_a_transient() {
        // A decaying transient of amplitude 10 sd and e-folding 40 samples,
        // then stationary AR(1) noise: the start falls where the transient has
        // decayed to about the noise (i ≈ 40 ln 10 = 92), never at 0, and a
        // stationary series starts at or near 0.
        for seed in 0..10 {
            let noise = ar1(0.7, 1000, 50 + seed);
            let x: Vec<f64> = noise
                .iter()
                .enumerate()
                .map(|(i, e)| 10.0 * (-(i as f64) / 40.0).exp() + e)
                .collect();
            let start = equilibration_start(&x, 5);
            assert!((60..=300).contains(&start), "seed {seed}: start {start}");
            assert!(equilibration_start(&noise, 5) <= 150, "seed {seed}");
        }
    }
}
