//! The report's section on the closed forms across beds: for each sweep table
//! with two beds or more, `parameterise` is run on it (in memory), and the
//! chosen form, its constants, the leave-one-bed-out residuals per bed and
//! two plots are shown. A table still being filled, some of whose beds have
//! no row at or around u\* = 0.4 m s⁻¹, is parameterised with their u\*,eq
//! at the nearest u\* instead (`--threshold nearest`), and the section says
//! so, naming those beds.

use super::plots::{chart, Line};
use super::SweepData;
use crate::fit::{FitError, ThresholdRule, ThresholdSource};
use crate::parameterise::{self, Parameterisation};
use std::fmt::Write as _;

/// Markdown and plots (file, caption, SVG) of the section, empty when no
/// table has two beds.
pub fn section(sweeps: &[SweepData]) -> (String, Vec<(String, String, String)>) {
    let mut md = String::new();
    let mut plots = Vec::new();
    for (n, s) in sweeps.iter().enumerate() {
        let p = match parameterise::parameterise(&s.table, &s.name) {
            Err(parameterise::ParamError::Fit(FitError::Threshold { .. })) => {
                parameterise::parameterise_with(&s.table, &s.name, ThresholdRule::Nearest)
            }
            other => other,
        };
        let p = match p {
            Ok(p) => p,
            // A one-bed table has nothing to fit across beds.
            Err(parameterise::ParamError::OneBed { .. }) => continue,
            Err(e) => {
                let _ = writeln!(
                    md,
                    "## Closed forms across beds: {}\n\nNot fitted: {e}\n",
                    s.name
                );
                continue;
            }
        };
        write_section(&mut md, &s.name, &p);
        plots.push(threshold_plot(n, &s.name, &p));
        plots.push(lobo_plot(n, &s.name, &p));
        plots.push(coefficient_plot(n, &s.name, &p));
    }
    (md, plots)
}

fn write_section(md: &mut String, name: &str, p: &Parameterisation) {
    let chosen = &p.candidates[p.chosen];
    let fit = p.chosen_fit();
    let form = p.chosen_form();
    let _ = writeln!(
        md,
        "## Closed forms across beds: {name}\n\nOne threshold law u*,it(⟨d⟩, σ_d, φ) and one flux coefficient for all {} beds (`saltation parameterise`; docs/model.md §7.7). Chosen by leave-one-bed-out (LOBO) RMSE of Q (within 1 % of the smallest, the form with fewer free constants): **{}**.\n\n| constant | value | standard error | unit |\n|---|---|---|---|",
        p.beds.len(),
        chosen.candidate.name
    );
    let nearest: Vec<String> = p
        .beds
        .iter()
        .enumerate()
        .filter_map(|(i, b)| match b.u_star_it_source {
            ThresholdSource::Nearest { u_star } => Some(format!("bed {} (at {u_star} m/s)", i + 1)),
            _ => None,
        })
        .collect();
    if !nearest.is_empty() {
        let _ = writeln!(
            md,
            "\n**A partial table:** {} of its beds have no case at or around u* = 0.4 m/s, so their u*,eq at the nearest u* stands for u*,eq at 0.4 (`--threshold nearest`, docs/model.md §7.6): {}.",
            nearest.len(),
            nearest.join(", ")
        );
    }
    for k in &fit.constants {
        let se = match (&k.fixed, k.standard_error) {
            (Some(_), _) => "fixed at 0".to_string(),
            (None, Some(se)) => format!("{se:.3e}"),
            (None, None) => "-".to_string(),
        };
        let _ = writeln!(md, "| {} | {:.4e} | {se} | {} |", k.name, k.value, k.unit);
    }
    if let Some(l) = &chosen.lobo {
        let _ = writeln!(
            md,
            "\nLOBO RMSE of Q {:.4e} kg/m/s ({:.1} % of the RMS of Q); the per-bed fits of the same law {}; ratio {} (target ≤ {}).{}{}\n\nu*,eq at 0.4 is the table's threshold of each bed; in a form fitted jointly to Q, u*,it is the flux law's effective threshold and need not equal it.\n\nThe flux coefficient of a bed is the closed form's (C; C (1 + e √x) for a `_cohesive` form, C (1 + s σ_d/⟨d⟩) for the `_sorted` one, C (1 + e √x)(1 + s (σ_d/⟨d⟩)²) for the `_cohesive_sorted` one); the bed's own is the C that fits its Q alone with the closed form's threshold.\n\n| bed left out | ⟨d⟩ [µm] | σ_d [µm] | φ [J] | u*,eq at 0.4, table [m/s] | u*,it of the closed form [m/s] | flux coefficient: closed form / bed's own | LOBO RMSE of Q [kg/m/s] |\n|---|---|---|---|---|---|---|---|",
            l.rmse_kg_m_s,
            100.0 * l.relative_rmse,
            l.per_bed_fit_rmse_kg_m_s
                .map_or("-".to_string(), |x| format!("{x:.4e} kg/m/s")),
            l.ratio_to_per_bed
                .map_or("-".to_string(), |r| format!("{r:.2}")),
            parameterise::TARGET_RATIO,
            match (l.per_bed_residual_se_kg_m_s, l.ratio_to_per_bed_residual_se) {
                (Some(se), Some(r)) => {
                    let floor = l
                        .per_bed_fit_rmse_kg_m_s
                        .filter(|rmse| *rmse > 0.0)
                        .map_or(String::new(), |rmse| format!(" Where that scatter is independent noise, even an exact closed form predicts a left-out bed no better than about it, so the first ratio cannot be expected below about s / per-bed RMSE = {:.2} (`validation/parameterise-null.py` gives its distribution on a table's own design).", se / rmse));
                    format!(" Counted per degree of freedom (beds with more u* than the law's constants), the per-bed fits leave a residual standard error s of {se:.4e} kg/m/s; LOBO RMSE / s = {r:.2}.{floor}")
                }
                _ => " The per-bed fits' residual standard error is not known: no bed has more u* than the per-bed law has constants, or such a bed's per-bed fit failed.".to_string(),
            },
            match (l.rms_in_standard_errors, fit.rms_in_standard_errors) {
                (Some(lobo), Some(all)) => format!(" In units of each row's standard error of Q the residuals are {all:.2} RMS for the fit to every bed and {lobo:.2} RMS left out (1 would be the table's own noise)."),
                _ => String::new(),
            }
        );
        if let Some(sel) = &p.selection_lobo {
            let switched = sel
                .folds
                .iter()
                .filter(|f| f.chosen != chosen.candidate.name)
                .count();
            let _ = writeln!(
                md,
                "With the choice of form made inside each fold too (each bed predicted by the form chosen from the other beds alone, so that the choice does not see it), the LOBO RMSE of Q is {:.4e} kg/m/s ({:.1} % of the RMS of Q); {switched} of {} folds chose another form than {}.\n",
                sel.rmse_kg_m_s,
                100.0 * sel.relative_rmse,
                sel.folds.len(),
                chosen.candidate.name
            );
        }
        for (i, (bed, fold)) in p.beds.iter().zip(&l.folds).enumerate() {
            let b = &bed.inputs;
            let own = parameterise::own_coefficient(&form, bed)
                .map_or("-".to_string(), |c| format!("{c:.3}"));
            let _ = writeln!(
                md,
                "| {} | {:.0} | {:.0} | {:.1e} | {:.4} | {:.4} | {:.3} / {own} | {:.3e} |",
                i + 1,
                b.mean_diameter * 1e6,
                b.diameter_sd * 1e6,
                b.cohesion_energy,
                bed.u_star_it_m_s,
                form.threshold(b),
                form.coefficient(b),
                fold.rmse_kg_m_s
            );
        }
    }
    let _ = writeln!(md);
}

/// u*,it of each bed (crosses) and the closed form for a sorted, cohesionless
/// bed against ⟨d⟩.
fn threshold_plot(n: usize, name: &str, p: &Parameterisation) -> (String, String, String) {
    let form = p.chosen_form();
    let template = &p.beds[0].inputs;
    let (lo, hi) = p.beds.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), b| {
        (
            lo.min(b.inputs.mean_diameter),
            hi.max(b.inputs.mean_diameter),
        )
    });
    let (lo, hi) = (0.8 * lo, 1.2 * hi);
    let curve: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let d = lo * (hi / lo).powf(i as f64 / 60.0);
            let mut b = *template;
            b.mean_diameter = d;
            b.diameter_sd = 0.0;
            b.cohesion_energy = 0.0;
            (d * 1e6, form.threshold(&b))
        })
        .collect();
    let marks: Vec<(f64, f64, String)> = p
        .beds
        .iter()
        .map(|b| {
            (
                b.inputs.mean_diameter * 1e6,
                b.u_star_it_m_s,
                b.label.clone(),
            )
        })
        .collect();
    let mut lines = vec![Line {
        label: "closed form, σ_d = 0, φ = 0".into(),
        points: curve,
        dashed: false,
        markers: false,
        colour: Some(0),
    }];
    // The fitted value at every bed, so σ_d and φ corrections show.
    let mut fitted: Vec<(f64, f64)> = p
        .beds
        .iter()
        .map(|b| (b.inputs.mean_diameter * 1e6, form.threshold(&b.inputs)))
        .collect();
    fitted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    lines.push(Line {
        label: "closed form at each bed".into(),
        points: fitted,
        dashed: true,
        markers: true,
        colour: Some(1),
    });
    let svg = chart(
        &format!("u*,it across beds ({name}): table (x) and closed form"),
        "mean grain diameter [µm]",
        "u*,it [m/s]",
        &lines,
        true,
        false,
        &marks,
    );
    (
        format!("parameterisation_threshold_{n}.svg"),
        format!("Impact threshold of each bed of {name} (crosses, numbered as in the table: the table's u*,eq at u* = 0.4 m/s) and u*,it of the chosen closed form (line: a sorted, cohesionless bed; dashed: at each bed's own σ_d and φ)."),
        svg,
    )
}

/// Q of every row against its leave-one-bed-out prediction, per bed.
fn lobo_plot(n: usize, name: &str, p: &Parameterisation) -> (String, String, String) {
    let chosen = &p.candidates[p.chosen];
    let mut lines = Vec::new();
    let mut all = Vec::new();
    if let Some(l) = &chosen.lobo {
        for (i, (bed, fold)) in p.beds.iter().zip(&l.folds).enumerate() {
            let mut pts: Vec<(f64, f64)> = bed
                .points
                .iter()
                .zip(&fold.q)
                .map(|(pt, q)| (pt.q, *q))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            all.extend(pts.iter().map(|p| p.0));
            lines.push(Line {
                label: format!("bed {}", i + 1),
                points: pts,
                dashed: false,
                markers: true,
                colour: Some(i),
            });
        }
    }
    let (lo, hi) = all
        .iter()
        .filter(|q| **q > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), q| {
            (lo.min(*q), hi.max(*q))
        });
    if lo.is_finite() && hi > lo {
        lines.push(Line {
            label: "1:1".into(),
            points: vec![(lo, lo), (hi, hi)],
            dashed: true,
            markers: false,
            colour: Some(7),
        });
    }
    let svg = chart(
        &format!("Leave-one-bed-out ({name})"),
        "Q of the table [kg/m/s]",
        "Q predicted without the bed [kg/m/s]",
        &lines,
        true,
        true,
        &[],
    );
    (
        format!("parameterisation_lobo_{n}.svg"),
        format!("Q of every row of {name} against the chosen closed form fitted to the other beds only (leave-one-bed-out), one colour per bed; the dashed line is 1:1."),
        svg,
    )
}

/// Each bed's own flux coefficient (crosses, numbered) and the closed form's,
/// against the regressor its flux coefficient is raised by: σ_d/⟨d⟩ for a
/// `_sorted` form, else √(φ/(ρ_p g⟨d⟩⁴)), the bond number's root (the
/// `_cohesive` forms' regressor; a flat line for the plain ones). For the
/// `_cohesive_sorted` form, which raises the coefficient by both, the
/// sorting's raise 1 + s (σ_d/⟨d⟩)² is divided out of each bed's own coefficient
/// and the line is drawn for a bed of σ_d = 0. Where the beds' effect on the
/// flux shows.
fn coefficient_plot(n: usize, name: &str, p: &Parameterisation) -> (String, String, String) {
    let form = p.chosen_form();
    let sorted = form.flux == parameterise::FluxForm::DuranSorted;
    let both = form.flux == parameterise::FluxForm::DuranCohesiveSorted;
    // The sorting's raise, divided out of the beds' own coefficients where
    // the plot's axis is the bonds' regressor but the form raises by both.
    let spread = |b: &parameterise::BedInputs| {
        if both {
            1.0 + form.k[parameterise::form::S] * (b.sorting() * b.sorting())
        } else {
            1.0
        }
    };
    let regressor = |b: &parameterise::BedInputs| {
        if sorted {
            b.sorting()
        } else {
            b.bond().sqrt()
        }
    };
    let marks: Vec<(f64, f64, String)> = p
        .beds
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            parameterise::own_coefficient(&form, b).map(|c| {
                (
                    regressor(&b.inputs),
                    c / spread(&b.inputs),
                    format!("{}", i + 1),
                )
            })
        })
        .collect();
    let hi = p
        .beds
        .iter()
        .map(|b| regressor(&b.inputs))
        .fold(0.0f64, f64::max);
    let hi = if hi > 0.0 { hi } else { 1.0 };
    let template = p.beds[0].inputs;
    let curve: Vec<(f64, f64)> = (0..=40)
        .map(|i| {
            let r = 1.1 * hi * i as f64 / 40.0;
            // A loose bed of the given sorting, or a uniform bed of the
            // given bond number: only the regressor enters the coefficient.
            let d = template.mean_diameter;
            let b = if sorted {
                parameterise::BedInputs {
                    diameter_sd: r * d,
                    cohesion_energy: 0.0,
                    ..template
                }
            } else {
                parameterise::BedInputs {
                    diameter_sd: if both { 0.0 } else { template.diameter_sd },
                    cohesion_energy: r
                        * r
                        * template.particle_density
                        * template.gravity
                        * d
                        * d
                        * d
                        * d,
                    ..template
                }
            };
            (r, form.coefficient(&b))
        })
        .collect();
    let lines = vec![Line {
        label: "closed form".into(),
        points: curve,
        dashed: false,
        markers: false,
        colour: Some(0),
    }];
    let (axis, caption_axis) = if sorted {
        ("sd / d", "the sorting sd/d, the `_sorted` form's regressor")
    } else if both {
        (
            "sqrt(phi / (rho_p g d^4))",
            "the root of the bond number x = phi/(rho_p g d^4), with the sorting's raise (1 + s (sd/d)^2) divided out of each bed's coefficient and the line drawn for sd = 0",
        )
    } else {
        (
            "sqrt(phi / (rho_p g d^4))",
            "the root of the bond number x = phi/(rho_p g d^4), the `_cohesive` forms' regressor",
        )
    };
    let svg = chart(
        &format!("Flux coefficient across beds ({name})"),
        axis,
        "flux coefficient",
        &lines,
        false,
        false,
        &marks,
    );
    (
        format!("parameterisation_coefficient_{n}.svg"),
        format!("The flux coefficient of the chosen closed form of {name} (line: C, C (1 + e sqrt(x)) for a `_cohesive` form, C (1 + s sd/d) for the `_sorted` one, C (1 + e sqrt(x))(1 + s (sd/d)^2) for the `_cohesive_sorted` one) and each bed's own (crosses, numbered as in the table: the C that fits the bed's Q alone with the closed form's threshold), against {caption_axis}."),
        svg,
    )
}
