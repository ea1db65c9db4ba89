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

use super::Sample;

/// Seconds between the samples a record's statistics use: a run's samples
/// (every `output.sample_interval`) thinned to one per this spacing, as a
/// sweep case's `series/<id>.csv` keeps them, so that a run's own record
/// statistics and `merge --window` of its case give the same numbers. 0.5 s
/// resolves the LES's correlation times (5–15 s on the laptop grid) and keeps
/// Sokal's sums cheap.
pub const RECORD_SPACING: f64 = 0.5;

/// The samples of `series` kept at `spacing`: the first at or after each
/// multiple of it (all of them when `spacing` ≤ 0).
pub fn thinned(series: &[Sample], spacing: f64) -> Vec<Sample> {
    let mut kept = Vec::new();
    let mut next = f64::NEG_INFINITY;
    // Sample times are sums of steps, a little off the multiples they aim
    // at: a sample within the slack of one belongs to it.
    let slack = 1e-6 * spacing;
    for s in series {
        if spacing <= 0.0 || s.time + slack >= next {
            kept.push(*s);
            next = ((s.time + slack) / spacing).floor() * spacing + spacing;
        }
    }
    kept
}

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

/// Where the averaging window over a record starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowStart {
    /// The earliest start, among every 1 % of the record over its first
    /// half, from which the window tests steady: the longest steady tail.
    /// Where no start does, Chodera's start (the one that leaves the most
    /// independent samples; the latest of those of Q, the mass aloft and
    /// u*,s), and the window is not steady.
    Equilibrated,
    /// A fixed time after erosion began [s].
    At(f64),
}

impl std::str::FromStr for WindowStart {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        if text == "auto" {
            return Ok(WindowStart::Equilibrated);
        }
        match text.parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(WindowStart::At(t)),
            _ => Err(format!(
                "--window {text}: expected `auto` (the longest steady tail of the record) or a time after erosion in seconds, >= 0"
            )),
        }
    }
}

/// Fewer samples than this in the window and its statistics mean nothing.
pub const MIN_WINDOW_SAMPLES: usize = 20;

/// The statistics of a record over the window [start, end].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordWindow {
    /// Time after erosion at which the window starts, and at which the record ends [s].
    pub start_s: f64,
    pub end_s: f64,
    pub q: SeriesStats,
    pub mass_aloft: SeriesStats,
    pub u_star_s: SeriesStats,
    /// Absent from records written before the column existed.
    pub u_star_log: Option<SeriesStats>,
    /// Window means; NaN where the record lacks the column.
    pub q_total: f64,
    pub suspended_fraction: f64,
    /// ρ⟨u*,s²⟩ + ⟨τ_grains⟩ over the window and ρu*² [Pa]: equal in steady
    /// saltation (the stress the bed carries).
    pub carried_stress: f64,
    pub imposed_stress: f64,
    /// Window mean of the grain-borne stress at the bed [Pa].
    pub grain_stress: f64,
    /// The window spans at least [`SteadyTest::min_span`], Q, the mass
    /// aloft and u*,s are each settled to the tolerance
    /// ([`SeriesStats::is_settled`]) and, on a two-way flow, the carried
    /// stress is the imposed one within the tolerance.
    pub steady: bool,
}

/// The statistics of `record` (a run's samples, time after erosion
/// increasing, thinned to [`RECORD_SPACING`]) over the window from `start`,
/// tested for steadiness by `test`. An error (one line) where the window
/// would hold fewer than [`MIN_WINDOW_SAMPLES`] samples.
pub fn record_window(
    record: &[Sample],
    start: WindowStart,
    test: &SteadyTest,
) -> Result<RecordWindow, String> {
    // Erosion begins at t = 0; the spin-up before it is no part of a window.
    let eroding: Vec<&Sample> = record.iter().filter(|r| r.time >= 0.0).collect();
    let end_s = eroding.last().map_or(0.0, |r| r.time);
    let too_short = |first: usize, asked: String| {
        format!(
            "the window {asked} holds {} samples of the record (it ends at {end_s} s); at least {MIN_WINDOW_SAMPLES} are needed",
            eroding.len() - first.min(eroding.len())
        )
    };
    match start {
        WindowStart::At(t0) => {
            let first = eroding
                .iter()
                .position(|r| r.time >= t0)
                .unwrap_or(eroding.len());
            if eroding.len() - first < MIN_WINDOW_SAMPLES {
                return Err(too_short(first, format!("from {t0} s")));
            }
            Ok(window_from(&eroding[first..], end_s, test))
        }
        WindowStart::Equilibrated => {
            if eroding.len() < MIN_WINDOW_SAMPLES {
                return Err(too_short(0, "from its equilibrated start".into()));
            }
            // Candidate starts every 1 % of the record over its first half,
            // leaving at least the shortest span and MIN_WINDOW_SAMPLES.
            let stride = (eroding.len() / 100).max(1);
            for first in (0..=eroding.len() / 2).step_by(stride) {
                if end_s - eroding[first].time < test.min_span
                    || eroding.len() - first < MIN_WINDOW_SAMPLES
                {
                    break;
                }
                let w = window_from(&eroding[first..], end_s, test);
                if w.steady {
                    return Ok(w);
                }
            }
            let column =
                |f: fn(&Sample) -> f64| -> Vec<f64> { eroding.iter().map(|r| f(r)).collect() };
            let first = [
                equilibration_start(&column(|r| r.q_integrated), stride),
                equilibration_start(&column(|r| r.mass_aloft), stride),
                equilibration_start(&column(|r| r.u_star_s), stride),
            ]
            .into_iter()
            .max()
            .unwrap_or(0);
            Ok(window_from(&eroding[first..], end_s, test))
        }
    }
}

/// What the steady test of a record's window needs besides the record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyTest {
    /// Air density [kg m⁻³] and imposed friction velocity [m s⁻¹]: the
    /// imposed stress ρu*² the bed must carry.
    pub air_density: f64,
    pub u_star: f64,
    /// `run.steady_tolerance`.
    pub tolerance: f64,
    /// The flow feels the grains: the bed momentum balance is tested too.
    pub two_way: bool,
    /// The shortest window that can be steady [s]: the two windows of the
    /// run's own test ([`super::STEADY_WINDOWS`] × `run.window`). A short
    /// early window underestimates a correlation slower than itself and may
    /// look flat by chance: on the LES's laptop grid a record of 18 s tested
    /// steady over its last 11 s while Q was still falling by a third.
    pub min_span: f64,
}

impl SteadyTest {
    /// The test of a scene: its air density, u*, tolerance and two windows.
    pub fn of(scene: &crate::scene::Scene, two_way: bool) -> SteadyTest {
        SteadyTest {
            air_density: scene.fluid.density,
            u_star: scene.forcing.u_star,
            tolerance: scene.run.steady_tolerance,
            two_way,
            min_span: super::STEADY_WINDOWS as f64 * scene.run.window,
        }
    }
}

/// The statistics of `window` (a record's samples from the window's start
/// to `end_s`, at least one).
fn window_from(window: &[&Sample], end_s: f64, test: &SteadyTest) -> RecordWindow {
    let t: Vec<f64> = window.iter().map(|r| r.time).collect();
    let stats_of = |f: fn(&Sample) -> f64| -> SeriesStats {
        let x: Vec<f64> = window.iter().map(|r| f(r)).collect();
        series_stats(&t, &x)
    };
    let mean_of = |f: fn(&Sample) -> f64| -> f64 {
        window.iter().map(|r| f(r)).sum::<f64>() / window.len() as f64
    };
    let q = stats_of(|r| r.q_integrated);
    let mass_aloft = stats_of(|r| r.mass_aloft);
    let u_star_s = stats_of(|r| r.u_star_s);
    let u_star_log = window
        .iter()
        .all(|r| r.u_star_log.is_finite())
        .then(|| stats_of(|r| r.u_star_log));
    let q_total = mean_of(|r| r.q_total);
    let mass_above = mean_of(|r| r.mass_above_flux_top);
    let suspended_fraction = if mass_aloft.mean > 0.0 {
        mass_above / mass_aloft.mean
    } else {
        0.0
    };
    let grain_stress = mean_of(|r| r.grain_stress);
    let carried_stress = test.air_density * mean_of(|r| r.u_star_s * r.u_star_s) + grain_stress;
    let imposed_stress = test.air_density * test.u_star * test.u_star;
    let balance_closes =
        !test.two_way || (carried_stress - imposed_stress).abs() <= test.tolerance * imposed_stress;
    let long_enough = t[t.len() - 1] - t[0] >= test.min_span;
    let steady = long_enough
        && [&q, &mass_aloft, &u_star_s]
            .iter()
            .all(|s| s.is_settled(test.tolerance))
        && balance_closes;
    RecordWindow {
        start_s: t[0],
        end_s,
        q,
        mass_aloft,
        u_star_s,
        u_star_log,
        q_total,
        suspended_fraction,
        carried_stress,
        imposed_stress,
        grain_stress,
        steady,
    }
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
    fn the_scene_asks_for_a_record_long_enough_to_average() {
        assert_eq!(
            crate::scene::MIN_RECORD_SPAN,
            MIN_WINDOW_SAMPLES as f64 * RECORD_SPACING
        );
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

    /// The steady test of u* = 0.4 at ρ = 1.3, tolerance 10 %, windows of at least 20 s.
    fn steady_test(two_way: bool) -> SteadyTest {
        SteadyTest {
            air_density: 1.3,
            u_star: 0.4,
            tolerance: 0.1,
            two_way,
            min_span: 20.0,
        }
    }

    #[test]
    fn a_window_shorter_than_the_shortest_span_is_never_steady() {
        // The record that is steady from its equilibrated start, asked for
        // windows of at least 200 s: `auto` finds none in its 300 s (the
        // start would fall before the transient has gone) or is not steady.
        let r = record(600, 20.0);
        let long = SteadyTest {
            min_span: 280.0,
            ..steady_test(true)
        };
        let w = record_window(&r, WindowStart::Equilibrated, &long).unwrap();
        assert!(!w.steady, "{w:?}");
        let tail = record_window(&r, WindowStart::At(150.0), &long).unwrap();
        assert!(!tail.steady);
        assert!(
            record_window(&r, WindowStart::At(150.0), &steady_test(true))
                .unwrap()
                .steady
        );
    }

    /// A record of `n` samples every 0.5 s: Q and the mass aloft decay from
    /// twice their final value with e-folding time `relax` [s] and carry
    /// correlated noise of 3 % (AR(1), φ = 0.9: τ = 9.5 samples, 4.75 s);
    /// u*,s is constant; the grain stress closes the momentum balance of
    /// u* = 0.4 at ρ = 1.3 once Q has settled.
    fn record(n: usize, relax: f64) -> Vec<Sample> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let phi: f64 = 0.9;
        let mut e = 0.0;
        (0..n)
            .map(|i| {
                let t = 0.5 * i as f64;
                e = phi * e
                    + (1.0 - phi * phi).sqrt() * rng.sample::<f64, _>(rand_distr::StandardNormal);
                let wiggle = 1.0 + 0.03 * e;
                let level = 1.0 + (-t / relax).exp();
                Sample {
                    time: t,
                    q_integrated: 0.014 * level * wiggle,
                    mass_aloft: 0.011 * level * wiggle,
                    u_star_s: 0.16,
                    grain_stress: 1.3 * (0.16 - 0.0256) * level,
                    u_star_log: 0.15,
                    q_total: 0.014 * level * wiggle,
                    mass_above_flux_top: 0.0,
                    ..Default::default()
                }
            })
            .collect()
    }

    #[test]
    fn the_equilibrated_window_skips_the_transient_and_is_steady() {
        let r = record(600, 20.0);
        let w = record_window(&r, WindowStart::Equilibrated, &steady_test(true)).unwrap();
        // The transient is e^{-t/20}: the window starts once what remains of
        // it no longer drifts the mean by the tolerance, and well inside the
        // first half of the record.
        assert!(w.start_s > 0.0 && w.start_s <= 100.0, "{}", w.start_s);
        assert!((w.q.mean / 0.014 - 1.0).abs() < 0.05, "{}", w.q.mean);
        assert!(w.steady, "{w:?}");
        assert_eq!(w.end_s, 299.5);
        // From the start the transient weighs in: Q is 10 % high and drifts.
        let all = record_window(&r, WindowStart::At(0.0), &steady_test(true)).unwrap();
        assert!(all.q.mean > 1.05 * 0.014);
        assert!(!all.steady);
    }

    #[test]
    fn a_window_that_leaves_too_few_samples_is_refused_in_one_line() {
        let r = record(100, 5.0);
        let e = record_window(&r, WindowStart::At(45.0), &steady_test(true)).unwrap_err();
        assert!(
            e.contains("from 45 s") && e.contains("ends at 49.5 s"),
            "{e}"
        );
        assert!(!e.contains('\n'));
    }

    #[test]
    fn an_unbalanced_bed_is_not_steady_on_a_two_way_flow() {
        // Half the grain stress: the bed carries 58 % of the imposed stress.
        let r: Vec<Sample> = record(600, 5.0)
            .into_iter()
            .map(|mut s| {
                s.grain_stress *= 0.5;
                s
            })
            .collect();
        let w = record_window(&r, WindowStart::At(60.0), &steady_test(true)).unwrap();
        assert!((w.carried_stress / w.imposed_stress) < 0.9);
        assert!(!w.steady);
        let one_way = record_window(&r, WindowStart::At(60.0), &steady_test(false)).unwrap();
        assert!(one_way.steady);
    }

    #[test]
    fn window_starts_parse_and_bad_ones_name_the_accepted_values() {
        assert_eq!("auto".parse(), Ok(WindowStart::Equilibrated));
        assert_eq!("60".parse(), Ok(WindowStart::At(60.0)));
        for bad in ["-1", "NaN", "soon"] {
            let e = bad.parse::<WindowStart>().unwrap_err();
            assert!(e.contains("auto") && e.contains(">= 0"), "{e}");
        }
    }
}
