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
//! window_start_s and steady. The profile measures z50, z95 and the near-bed
//! grain speed come from the run's last window (the record holds no
//! profiles) and stay, as does time_to_steady_s (when the run first tested
//! steady by its own rule).

use crate::run_files::SeriesRow;
use crate::stats::record::{record_window, RecordWindow, SteadyTest, WindowStart};

/// The statistics of a case's record (its `series/<id>.csv` rows) over the
/// window from `start`, for the case's `scene`; `two_way`: the flow feels the
/// grains (the bed momentum balance is tested too). An error is one line.
pub fn long_window(
    record: &[SeriesRow],
    start: WindowStart,
    scene: &crate::scene::Scene,
    two_way: bool,
) -> Result<RecordWindow, String> {
    let samples: Vec<crate::stats::Sample> = record.iter().map(SeriesRow::sample).collect();
    record_window(&samples, start, &SteadyTest::of(scene, two_way))
}

/// The cells of a sweep-table row that `window` replaces, by column name
/// (numbers in the table's `{:e}` format; an empty cell where the record
/// lacks the quantity). time_to_steady_s stays the run's own: when the run
/// first tested steady by its own rule, which a window over the record does
/// not say (window_start_s is where the window begins).
pub fn cells(w: &RecordWindow) -> Vec<(&'static str, String)> {
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x:e}")
        } else {
            String::new()
        }
    };
    let log = w.u_star_log.as_ref();
    vec![
        ("Q_kg_m_s", num(w.q.mean)),
        ("Q_sd_kg_m_s", num(w.q.sd)),
        ("u_star_eq_m_s", num(w.u_star_s.mean)),
        ("u_star_eq_sd_m_s", num(w.u_star_s.sd)),
        ("mass_aloft_kg_m2", num(w.mass_aloft.mean)),
        ("steady", w.steady.to_string()),
        ("u_star_eq_log_m_s", num(log.map_or(f64::NAN, |s| s.mean))),
        ("u_star_eq_log_sd_m_s", num(log.map_or(f64::NAN, |s| s.sd))),
        ("Q_total_kg_m_s", num(w.q_total)),
        ("suspended_fraction", num(w.suspended_fraction)),
        ("Q_se_kg_m_s", num(w.q.se)),
        ("u_star_eq_se_m_s", num(w.u_star_s.se)),
        ("window_start_s", num(w.start_s)),
    ]
}
