//! The charts (plotters, SVG text) and the report's figures drawn from the
//! runs and sweep tables.

use super::compare::{case_comparison, comparison_tables, CaseComparison};
use super::{
    col, crossings, key_number, run_label, wind_during, z, RunData, SeriesField, SweepData,
};
use crate::fit::{self, FitLaw};
use crate::run_files::{ProfileRow, SeriesRow};
use plotters::prelude::*;

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// A named line of (x, y) points; dashed lines are drawn thinner.
pub(super) struct Line {
    pub(super) label: String,
    pub(super) points: Vec<(f64, f64)>,
    pub(super) dashed: bool,
    pub(super) markers: bool,
    /// Colour index (default: the line's position).
    pub(super) colour: Option<usize>,
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        (lo / 1.3, hi * 1.3)
    } else if hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else {
        (lo - 0.5 * lo.abs().max(1e-9), hi + 0.5 * hi.abs().max(1e-9))
    }
}

/// A line chart as SVG text. Plot errors (none expected for finite data) give
/// an SVG that says so rather than aborting the report.
pub(super) fn chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    log_x: bool,
    log_y: bool,
    marks: &[(f64, f64, String)],
) -> String {
    let mut svg = String::new();
    let result = (|| -> Result<(), Box<dyn std::error::Error + '_>> {
        let root = SVGBackend::with_string(&mut svg, (720, 440)).into_drawing_area();
        root.fill(&WHITE)?;
        // The marks count towards the range, so none falls off the plot.
        let (x0, x1) = range(
            lines
                .iter()
                .flat_map(|l| l.points.iter().map(|p| p.0))
                .chain(marks.iter().map(|m| m.0)),
            log_x,
        );
        let (y0, y1) = range(
            lines
                .iter()
                .flat_map(|l| l.points.iter().map(|p| p.1))
                .chain(marks.iter().map(|m| m.1)),
            log_y,
        );
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut c = $chart;
                c.configure_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .light_line_style(WHITE.mix(0.0))
                    .draw()?;
                for (i, l) in lines.iter().enumerate() {
                    let colour = COLOURS[l.colour.unwrap_or(i) % COLOURS.len()];
                    let style =
                        ShapeStyle::from(&colour).stroke_width(if l.dashed { 1 } else { 2 });
                    let pts: Vec<(f64, f64)> = l
                        .points
                        .iter()
                        .copied()
                        .filter(|(x, y)| {
                            x.is_finite()
                                && y.is_finite()
                                && (!log_x || *x > 0.0)
                                && (!log_y || *y > 0.0)
                        })
                        .collect();
                    if l.markers {
                        c.draw_series(pts.iter().map(|p| Circle::new(*p, 3, colour.filled())))?;
                    }
                    c.draw_series(LineSeries::new(pts, style))?
                        .label(l.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
                }
                for (x, y, text) in marks {
                    c.draw_series(std::iter::once(Cross::new(
                        (*x, *y),
                        7,
                        BLACK.stroke_width(2),
                    )))?;
                    c.draw_series(std::iter::once(Text::new(
                        text.clone(),
                        (*x, *y),
                        ("sans-serif", 13),
                    )))?;
                }
                c.configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()?;
            }};
        }
        match (log_x, log_y) {
            (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1)?),
            (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?),
            (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?),
            (true, true) => {
                draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?)
            }
        }
        root.present()?;
        Ok(())
    })();
    match result {
        Ok(()) => svg,
        Err(e) => format!("<svg xmlns='http://www.w3.org/2000/svg' width='720' height='60'><text x='10' y='30'>{title}: {e}</text></svg>"),
    }
}

/// One solid line per run, its points picked from the run's outputs.
fn per_run_lines(runs: &[RunData], points: impl Fn(&RunData) -> Vec<(f64, f64)>) -> Vec<Line> {
    runs.iter()
        .map(|r| Line {
            label: run_label(r),
            points: points(r),
            dashed: false,
            markers: false,
            colour: None,
        })
        .collect()
}

/// The figures drawn from the runs and sweep tables, as (file name, caption,
/// SVG text), in the order the report shows them.
pub(super) fn figures(runs: &[RunData], sweeps: &[SweepData]) -> Vec<(String, String, String)> {
    let mut out: Vec<(String, String, String)> = Vec::new();
    let mut push = |file: &str, caption: &str, svg: String| {
        out.push((file.to_string(), caption.to_string(), svg))
    };
    if !runs.is_empty() {
        // Wind profiles before and during saltation, focus point marked.
        let mut lines = Vec::new();
        for (i, r) in runs.iter().enumerate() {
            let z = col(&r.profiles, z);
            lines.push(Line {
                label: format!("{} during", run_label(r)),
                points: col(&r.profiles, wind_during)
                    .into_iter()
                    .zip(z.iter().copied())
                    .collect(),
                dashed: false,
                markers: false,
                colour: Some(i),
            });
            lines.push(Line {
                label: format!("{} before", run_label(r)),
                points: col(&r.profiles, |p| p.wind_before)
                    .into_iter()
                    .zip(z.iter().copied())
                    .collect(),
                dashed: true,
                markers: false,
                colour: Some(i),
            });
        }
        let mut marks = Vec::new();
        let mut cross = Vec::new();
        for (i, a) in runs.iter().enumerate() {
            for b in &runs[i + 1..] {
                if a.summary.model == b.summary.model {
                    let z = col(&a.profiles, z);
                    for zc in crossings(
                        &z,
                        &col(&a.profiles, wind_during),
                        &col(&b.profiles, wind_during),
                    ) {
                        let k = z.iter().position(|v| *v >= zc).unwrap_or(0);
                        cross.push((col(&a.profiles, wind_during)[k], zc));
                    }
                }
            }
        }
        cross.sort_by(|a, b| a.1.total_cmp(&b.1));
        if let Some(&(u, z)) = cross.get(cross.len() / 2) {
            marks.push((u, z, format!("  focus {:.1} mm", z * 1e3)));
        }
        push("wind_profiles.svg", "Horizontally averaged wind before erosion (thin) and during saltation (thick); the cross marks where saltation profiles of different u* meet.", chart("Wind profiles", "u [m/s]", "z [m]", &lines, false, true, &marks));
        for (file, caption, title, x, i, logx) in [
            (
                "mass_flux_profiles.svg",
                "Streamwise mass flux q(z) over the averaging window.",
                "Mass flux",
                "q [kg/m2/s]",
                (|p: &ProfileRow| p.mass_flux) as fn(&ProfileRow) -> f64,
                true,
            ),
            (
                "concentration_profiles.svg",
                "Grain concentration c(z).",
                "Concentration",
                "c [kg/m3]",
                |p: &ProfileRow| p.concentration,
                true,
            ),
            (
                "particle_velocity_profiles.svg",
                "Mass-weighted mean streamwise grain velocity.",
                "Grain velocity",
                "<u_p> [m/s]",
                |p: &ProfileRow| p.particle_velocity,
                false,
            ),
        ] {
            // Only layers that hold grains: elsewhere ⟨u_p⟩ is undefined.
            let lines = per_run_lines(runs, |r| {
                col(&r.profiles, i)
                    .into_iter()
                    .zip(col(&r.profiles, z))
                    .zip(col(&r.profiles, |p| p.concentration))
                    .filter(|((v, _), c)| *c > 0.0 && (!logx || *v > 0.0))
                    .map(|(p, _)| p)
                    .collect()
            });
            push(
                file,
                caption,
                chart(title, x, "z [m]", &lines, logx, false, &[]),
            );
        }
        for (file, caption, title, y_label, i) in [
            (
                "surface_friction_velocity.svg",
                "Bed-averaged surface friction velocity u*,s(t).",
                "Surface friction velocity",
                "u*,s [m/s]",
                (|s: &SeriesRow| s.u_star_s) as SeriesField,
            ),
            (
                "mass_aloft.svg",
                "Mass of grains aloft per unit bed area.",
                "Mass aloft",
                "M [kg/m2]",
                |s: &SeriesRow| s.mass_aloft,
            ),
        ] {
            let lines = per_run_lines(runs, |r| {
                col(&r.series, |s| s.time)
                    .into_iter()
                    .zip(col(&r.series, i))
                    .collect()
            });
            push(
                file,
                caption,
                chart(title, "t [s]", y_label, &lines, false, false, &[]),
            );
        }
        let r = &runs[0];
        let t = col(&r.series, |s| s.time);
        let fluxes: [(&str, SeriesField); 3] = [
            ("entrainment", |s| s.entrainment_flux),
            ("splash", |s| s.splash_flux),
            ("deposition", |s| s.deposition_flux),
        ];
        let lines: Vec<Line> = fluxes
            .iter()
            .map(|(name, f)| Line {
                label: name.to_string(),
                points: t.iter().copied().zip(col(&r.series, *f)).collect(),
                dashed: false,
                markers: false,
                colour: None,
            })
            .collect();
        push(
            "vertical_fluxes.svg",
            &format!(
                "Vertical mass fluxes of {} (sampled averages).",
                run_label(r)
            ),
            chart(
                "Vertical mass fluxes",
                "t [s]",
                "flux [kg/m2/s]",
                &lines,
                false,
                false,
                &[],
            ),
        );
    }
    // Q(u*) and u*,eq(u*) per bed from sweeps, with fitted and literature laws.
    for sw in sweeps {
        let Ok(report) = sw.fits() else {
            continue;
        };
        let mut q_lines = Vec::new();
        let mut ue_lines = Vec::new();
        for (b, bed) in report.beds.iter().enumerate() {
            let rows: Vec<&fit::TableRow> = sw
                .table
                .rows
                .iter()
                .filter(|r| r.key == bed.key.iter().map(|(_, v)| v.clone()).collect::<Vec<_>>())
                .collect();
            let label = format!(
                "bed {b}: d={:.0}um sd={:.0}um phi={:e}",
                bed.diameter_m * 1e6,
                bed.diameter_sd_m * 1e6,
                key_number(bed, "bed.cohesion_energy")
            );
            q_lines.push(Line {
                label: label.clone(),
                points: rows.iter().map(|r| (r.u_star, r.q)).collect(),
                dashed: false,
                markers: true,
                colour: None,
            });
            ue_lines.push(Line {
                label,
                points: rows.iter().map(|r| (r.u_star, r.u_star_eq)).collect(),
                dashed: false,
                markers: true,
                colour: None,
            });
            if b == 0 {
                let cond = crate::models::FluxConditions {
                    u_star_it: bed.u_star_it_m_s,
                    diameter: bed.diameter_m,
                    air_density: bed.air_density_kg_m3,
                    gravity: bed.gravity_m_s2,
                };
                let us: Vec<f64> = (0..=40).map(|k| 0.2 + 0.7 * k as f64 / 40.0).collect();
                for f in bed
                    .fits
                    .iter()
                    .filter(|f| matches!(f.law, FitLaw::Bagnold | FitLaw::Duran))
                {
                    let p: Vec<f64> = f.coefficients.iter().map(|c| c.value).collect();
                    q_lines.push(Line {
                        label: format!("{} fitted (bed 0)", f.law.name()),
                        points: us
                            .iter()
                            .map(|u| (*u, f.law.value(&p, *u, &cond)))
                            .collect(),
                        dashed: true,
                        markers: false,
                        colour: None,
                    });
                }
                for law in crate::models::literature_laws(bed.diameter_sd_m > 0.0) {
                    q_lines.push(Line {
                        label: format!("{} literature", law.name()),
                        points: us.iter().map(|u| (*u, law.flux(*u, &cond))).collect(),
                        dashed: true,
                        markers: false,
                        colour: None,
                    });
                }
            }
        }
        push(&format!("{}_flux.svg", sw.name), &format!("Q(u*) per bed from {}, with the fitted Bagnold and Durán laws and the literature laws (bed 0).", sw.name), chart("Integrated mass flux", "u* [m/s]", "Q [kg/m/s]", &q_lines, false, false, &[]));
        push(
            &format!("{}_u_star_eq.svg", sw.name),
            &format!(
                "Equilibrium surface friction velocity per bed from {}.",
                sw.name
            ),
            chart(
                "Equilibrium surface friction velocity",
                "u* [m/s]",
                "u*,eq [m/s]",
                &ue_lines,
                false,
                false,
                &[],
            ),
        );
    }
    let cases = case_comparison(sweeps);
    if !cases.is_empty() {
        let tables = comparison_tables(&cases);
        let several = tables.len() > 1;
        let pct = |a: f64, b: f64| 100.0 * (a / b - 1.0);
        let mut lines = Vec::new();
        let mut share_lines = Vec::new();
        for table in &tables {
            let group: Vec<&CaseComparison> =
                cases.iter().filter(|c| c.column_table == *table).collect();
            let pts = |f: &dyn Fn(&CaseComparison) -> f64| -> Vec<(f64, f64)> {
                group
                    .iter()
                    .enumerate()
                    .map(|(i, c)| (i as f64, f(c)))
                    .collect()
            };
            let label = |what: &str| {
                if several {
                    format!("{what}, {table}")
                } else {
                    what.to_string()
                }
            };
            lines.push(Line {
                label: label("ΔQ"),
                points: pts(&|c| pct(c.column[0], c.les[0])),
                dashed: false,
                markers: true,
                colour: None,
            });
            lines.push(Line {
                label: label("Δu*,eq (each model's own u*,s)"),
                points: pts(&|c| pct(c.column[1], c.les[1])),
                dashed: true,
                markers: true,
                colour: None,
            });
            // Only the cases whose two models took u*,log at the same height.
            let log_points: Vec<(f64, f64)> = group
                .iter()
                .enumerate()
                .filter(|(_, c)| c.log_heights_agree())
                .map(|(i, c)| (i as f64, pct(c.column[2], c.les[2])))
                .collect();
            lines.push(Line {
                label: label("Δu*,log at the LES's first node"),
                points: log_points,
                dashed: false,
                markers: true,
                colour: None,
            });
            // The LES's share is the same against every column table: once.
            if share_lines.is_empty() {
                share_lines.push(Line {
                    label: "LES".into(),
                    points: pts(&|c| 100.0 * c.grain_share()[0]),
                    dashed: false,
                    markers: true,
                    colour: None,
                });
            }
            share_lines.push(Line {
                label: format!("column, {table}"),
                points: pts(&|c| 100.0 * c.grain_share()[1]),
                dashed: true,
                markers: true,
                colour: None,
            });
        }
        push(
            "les_vs_column_cases.svg",
            "Column against LES, case by case (the order of the table \"LES against column, every case\"): relative difference of the column from the LES in %.",
            chart(
                "Column against LES",
                "case",
                "column / LES − 1 [%]",
                &lines,
                false,
                false,
                &[],
            ),
        );
        push(
            "les_vs_column_share.svg",
            "The share of the imposed stress ρu*² that the grains carry to the bed, 1 − (u*,eq/u*)² by the steady bed balance, case by case (the order of the table \"LES against column, every case\"): where it is near 100 %, a small difference in it is a large one in u*,eq.",
            chart(
                "Grains' share of the stress",
                "case",
                "1 − (u*,eq/u*)² [%]",
                &share_lines,
                false,
                false,
                &[],
            ),
        );
    }
    out
}
