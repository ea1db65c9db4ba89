//! A finished case's statistics taken again over the long part of its
//! record: `saltation merge DIR --out OUT --window auto|T0`.
//!
//! A run ends with the means of its last window (`run.window`) and a steady
//! flag from its last two windows. Where the flow's own variability is slow
//! — Q and the mass aloft of the laptop-grid LES swing by about 15 % with
//! correlation times of 5–15 s — one window holds only a handful of
//! independent samples, so its mean is uncertain by 5 % or more and the
//! steady test fails on noise rather than on drift. Each sweep case keeps its
//! whole record (`series/<id>.csv`, [`super::dir::case_series_path`]); this
//! module averages it from a start `T0` (given; or the earliest from which
//! the window tests steady; or, where none does, Chodera's start,
//! [`crate::stats::record::equilibration_start`]) to its end, with standard
//! errors that count the correlation ([`crate::stats::record`]), and tests
//! it for steadiness on the same quantities as the run's own test.
//!
//! What changes in the row, by column: Q, u*,eq, u*,log, the mass aloft
//! (means and spreads), Q_total, the suspended fraction, Q_se, u*,eq_se,
//! window_start_s, steady and time_to_steady_s (the window's start when it is
//! steady). The profile measures z50, z95 and the near-bed grain speed come
//! from the run's last window (the record holds no profiles) and stay.

use crate::run_files::SeriesRow;
use crate::stats::record::{equilibration_start, series_stats, SeriesStats};

/// Where the averaging window of a re-averaged case starts.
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
                "--window {text}: expected `auto` (Chodera's equilibrated start) or a time after erosion in seconds, >= 0"
            )),
        }
    }
}

/// Fewer samples than this in the window and its statistics mean nothing.
const MIN_WINDOW_SAMPLES: usize = 20;

/// The statistics of a case's record over the window [start, end].
#[derive(Debug, Clone, PartialEq)]
pub struct LongWindow {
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
    /// Q, the mass aloft and u*,s are each settled to the tolerance
    /// ([`SeriesStats::is_settled`]) and, on a two-way flow, the carried
    /// stress is the imposed one within the tolerance.
    pub steady: bool,
}

/// The statistics of `record` (a case's series, time after erosion
/// increasing) over the window from `start`, for a case with air density
/// `air_density` [kg m⁻³], imposed friction velocity `u_star` [m s⁻¹] and
/// steady tolerance `tolerance`; `two_way`: the flow feels the grains, so the
/// bed momentum balance is tested too. An error (one line) where the window
/// would hold fewer than [`MIN_WINDOW_SAMPLES`] samples.
pub fn long_window(
    record: &[SeriesRow],
    start: WindowStart,
    air_density: f64,
    u_star: f64,
    tolerance: f64,
    two_way: bool,
) -> Result<LongWindow, String> {
    // Erosion begins at t = 0; the spin-up before it is no part of a window.
    let eroding: Vec<&SeriesRow> = record.iter().filter(|r| r.time >= 0.0).collect();
    let end_s = eroding.last().map_or(0.0, |r| r.time);
    let test = StressTest {
        air_density,
        u_star,
        tolerance,
        two_way,
    };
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
            Ok(window_from(&eroding[first..], end_s, &test))
        }
        WindowStart::Equilibrated => {
            if eroding.len() < 2 * MIN_WINDOW_SAMPLES {
                return Err(too_short(0, "from its equilibrated start".into()));
            }
            // Candidate starts every 1 % of the record over its first half.
            let stride = (eroding.len() / 100).max(1);
            for first in (0..=eroding.len() / 2).step_by(stride) {
                let w = window_from(&eroding[first..], end_s, &test);
                if w.steady {
                    return Ok(w);
                }
            }
            let column =
                |f: fn(&SeriesRow) -> f64| -> Vec<f64> { eroding.iter().map(|r| f(r)).collect() };
            let first = [
                equilibration_start(&column(|r| r.q), stride),
                equilibration_start(&column(|r| r.mass_aloft), stride),
                equilibration_start(&column(|r| r.u_star_s), stride),
            ]
            .into_iter()
            .max()
            .unwrap_or(0);
            Ok(window_from(&eroding[first..], end_s, &test))
        }
    }
}

/// What the steady test of a window needs besides the record.
struct StressTest {
    air_density: f64,
    u_star: f64,
    tolerance: f64,
    two_way: bool,
}

/// The statistics of `window` (a record's samples from the window's start
/// to `end_s`, at least one).
fn window_from(window: &[&SeriesRow], end_s: f64, test: &StressTest) -> LongWindow {
    let t: Vec<f64> = window.iter().map(|r| r.time).collect();
    let stats_of = |f: fn(&SeriesRow) -> f64| -> SeriesStats {
        let x: Vec<f64> = window.iter().map(|r| f(r)).collect();
        series_stats(&t, &x)
    };
    let mean_of = |f: fn(&SeriesRow) -> f64| -> f64 {
        window.iter().map(|r| f(r)).sum::<f64>() / window.len() as f64
    };
    let q = stats_of(|r| r.q);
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
    let carried_stress =
        test.air_density * mean_of(|r| r.u_star_s * r.u_star_s) + mean_of(|r| r.grain_stress);
    let imposed_stress = test.air_density * test.u_star * test.u_star;
    let balance_closes =
        !test.two_way || (carried_stress - imposed_stress).abs() <= test.tolerance * imposed_stress;
    let steady = [&q, &mass_aloft, &u_star_s]
        .iter()
        .all(|s| s.is_settled(test.tolerance))
        && balance_closes;
    LongWindow {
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
        steady,
    }
}

impl LongWindow {
    /// The cells of a sweep-table row this window replaces, by column name
    /// (numbers in the table's `{:e}` format; an empty cell where the record
    /// lacks the quantity or, for time_to_steady_s, where it is not steady).
    pub fn cells(&self) -> Vec<(&'static str, String)> {
        let num = |x: f64| {
            if x.is_finite() {
                format!("{x:e}")
            } else {
                String::new()
            }
        };
        let log = self.u_star_log.as_ref();
        vec![
            ("Q_kg_m_s", num(self.q.mean)),
            ("Q_sd_kg_m_s", num(self.q.sd)),
            ("u_star_eq_m_s", num(self.u_star_s.mean)),
            ("u_star_eq_sd_m_s", num(self.u_star_s.sd)),
            ("mass_aloft_kg_m2", num(self.mass_aloft.mean)),
            ("steady", self.steady.to_string()),
            (
                "time_to_steady_s",
                if self.steady {
                    num(self.start_s)
                } else {
                    String::new()
                },
            ),
            ("u_star_eq_log_m_s", num(log.map_or(f64::NAN, |s| s.mean))),
            ("u_star_eq_log_sd_m_s", num(log.map_or(f64::NAN, |s| s.sd))),
            ("Q_total_kg_m_s", num(self.q_total)),
            ("suspended_fraction", num(self.suspended_fraction)),
            ("Q_se_kg_m_s", num(self.q.se)),
            ("u_star_eq_se_m_s", num(self.u_star_s.se)),
            ("window_start_s", num(self.start_s)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record of `n` samples every 0.5 s: Q and the mass aloft decay from
    /// twice their final value with e-folding time `relax` [s] and carry
    /// correlated noise of 3 % (AR(1), φ = 0.9: τ = 9.5 samples, 4.75 s);
    /// u*,s is constant; the grain stress closes the momentum balance of
    /// u* = 0.4 at ρ = 1.3 once Q has settled.
    fn record(n: usize, relax: f64) -> Vec<SeriesRow> {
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
                SeriesRow {
                    time: t,
                    q: 0.014 * level * wiggle,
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
        let w = long_window(&r, WindowStart::Equilibrated, 1.3, 0.4, 0.1, true).unwrap();
        // The transient is e^{-t/20}: the window starts once what remains of
        // it no longer drifts the mean by the tolerance, and well inside the
        // first half of the record.
        assert!(w.start_s > 0.0 && w.start_s <= 100.0, "{}", w.start_s);
        assert!((w.q.mean / 0.014 - 1.0).abs() < 0.05, "{}", w.q.mean);
        assert!(w.steady, "{w:?}");
        assert_eq!(w.end_s, 299.5);
        // From the start the transient weighs in: Q is 10 % high and drifts.
        let all = long_window(&r, WindowStart::At(0.0), 1.3, 0.4, 0.1, true).unwrap();
        assert!(all.q.mean > 1.05 * 0.014);
        assert!(!all.steady);
    }

    #[test]
    fn a_window_that_leaves_too_few_samples_is_refused_in_one_line() {
        let r = record(100, 5.0);
        let e = long_window(&r, WindowStart::At(45.0), 1.3, 0.4, 0.1, true).unwrap_err();
        assert!(
            e.contains("from 45 s") && e.contains("ends at 49.5 s"),
            "{e}"
        );
        assert!(!e.contains('\n'));
    }

    #[test]
    fn an_unbalanced_bed_is_not_steady_on_a_two_way_flow() {
        // Half the grain stress: the bed carries 58 % of the imposed stress.
        let r: Vec<SeriesRow> = record(600, 5.0)
            .into_iter()
            .map(|mut s| {
                s.grain_stress *= 0.5;
                s
            })
            .collect();
        let w = long_window(&r, WindowStart::At(60.0), 1.3, 0.4, 0.1, true).unwrap();
        assert!((w.carried_stress / w.imposed_stress) < 0.9);
        assert!(!w.steady);
        let one_way = long_window(&r, WindowStart::At(60.0), 1.3, 0.4, 0.1, false).unwrap();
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
