//! The documents: the report as Markdown, then HTML from that Markdown with
//! the SVGs inline.

use super::checks::reference_checks;
use super::compare::{
    case_comparison_and_unpaired, comparison_tables, model_comparison, rel, resolution_study,
    CaseComparison,
};
use super::plots::figures;
use super::{bed_label, parameterisation, Report, RunData, SweepData};
use std::fmt::Write as _;

/// Build the report from what was read.
pub fn build(runs: &[RunData], sweeps: &[SweepData]) -> Report {
    let checks = reference_checks(runs, sweeps);
    let mut figs = figures(runs, sweeps);
    let (parameterisation_md, parameterisation_plots) = parameterisation::section(sweeps);
    figs.extend(parameterisation_plots);
    let mut md = String::new();
    let _ = writeln!(md, "# Saltation validation report\n");
    let _ = writeln!(
        md,
        "Built from {} run(s) and {} sweep table(s); nothing was simulated to make it.\n",
        runs.len(),
        sweeps.len()
    );
    if !runs.is_empty() {
        let _ = writeln!(md, "## Runs\n\n| run | model | bed | u* [m/s] | Q [kg/m/s] | u*,eq [m/s] | mass aloft [kg/m2] | steady | wall [s] |\n|---|---|---|---|---|---|---|---|---|");
        for r in runs {
            let s = &r.summary;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.2} | {:.5} ± {:.5} | {:.4} | {:.3e} | {} | {:.1} |",
                r.name,
                s.model,
                bed_label(&r.scene),
                s.u_star,
                s.q,
                s.q_sd,
                s.u_star_eq,
                s.mass_aloft,
                s.steady,
                s.wall_time_s
            );
        }
        let _ = writeln!(md);
    }
    let pairs = model_comparison(runs);
    if !pairs.is_empty() {
        let _ = writeln!(md, "## LES against column\n\n| u* | bed | Q LES | Q column | ΔQ | u*,eq LES | u*,eq column | Δu*,eq | z95 LES | z95 column |\n|---|---|---|---|---|---|---|---|---|---|");
        for (i, j) in &pairs {
            let (a, b) = (&runs[*i].summary, &runs[*j].summary);
            let _ = writeln!(
                md,
                "| {:.2} | {} | {:.5} | {:.5} | {} | {:.4} | {:.4} | {} | {:.3} | {:.3} |",
                a.u_star,
                bed_label(&runs[*i].scene),
                a.q,
                b.q,
                rel(a.q, b.q),
                a.u_star_eq,
                b.u_star_eq,
                rel(a.u_star_eq, b.u_star_eq),
                a.z95_m,
                b.z95_m
            );
        }
        let _ = writeln!(md, "\n(Δ: LES relative to column.)\n");
    }
    let (cases, unpaired) = case_comparison_and_unpaired(sweeps);
    if !cases.is_empty() {
        let _ = writeln!(md, "## LES against column, every case\n\nEvery LES row of the sweep tables against the column row of the same bed and u*, from each column table given (a column table on the LES's vertical grid, e.g. `validation/sweeps/column-on-les-grid.toml`, separates what the grid does from what the models do). u*,eq is each model's own u*,s (LES: the wall model at its first node; column: the air stress at the bed); u*,log is κU(z₁)/ln(z₁/z₀) at the LES's first node in both, the like-for-like definition; where the two tables took it at different heights (an LES on a finer grid against a column's fixed 1.53 cm) Δu*,log is \"–\" and left out of its RMS. A column table holding one case on several grids (`column.first_cell`) pairs each LES row with its row on the LES's own grid. Δ: column relative to LES. Where grains carry most of the stress, u*,eq magnifies small differences: with the steady bed balance ρu*,eq² + τ_g = ρu*², the grains' share of the imposed stress is 1 − (u*,eq/u*)², and δu*,eq/u*,eq = −A δτ_g/τ_g with A = ½ (1 − s)/s at the air's share s (the LES's here); Δshare is the column's grain share less the LES's, in percentage points of ρu*². se(Q) LES is the standard error of the LES's Q relative to it, where its table has one (a table re-averaged over whole records, `saltation merge --window`): a ΔQ within about twice it is not a measured difference. An LES Q marked † is from a case its table calls not steady.\n");
        for table in comparison_tables(&cases) {
            let group: Vec<&CaseComparison> =
                cases.iter().filter(|c| c.column_table == table).collect();
            let _ = writeln!(md, "### Column table `{table}`\n\n| u* | ⟨d⟩ [µm] | σ_d [µm] | φ [J] | Q LES | se(Q) LES | Q column | ΔQ | u*,eq LES | u*,eq column | Δu*,eq | u*,log LES | u*,log column | Δu*,log | grain share LES | Δshare [pp] | A |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
            let (mut sq, mut se, mut sl, mut nl, mut ss) = (0.0, 0.0, 0.0, 0, 0.0);
            let (mut s_qse, mut n_qse) = (0.0, 0);
            for c in &group {
                let log = if c.log_heights_agree() {
                    rel(c.column[2], c.les[2])
                } else {
                    "–".into()
                };
                let share = c.grain_share();
                let q_se = if c.les_q_se.is_finite() && c.les[0] > 0.0 {
                    s_qse += (c.les_q_se / c.les[0]).powi(2);
                    n_qse += 1;
                    format!("{:.1} %", 100.0 * c.les_q_se / c.les[0])
                } else {
                    "–".into()
                };
                let _ = writeln!(
                md,
                "| {:.2} | {:.0} | {:.0} | {:e} | {:.5}{} | {} | {:.5} | {} | {:.4} | {:.4} | {} | {:.4} | {:.4} | {} | {:.3} | {:+.1} | {:.1} |",
                c.u_star,
                c.diameter * 1e6,
                c.diameter_sd * 1e6,
                c.cohesion,
                c.les[0],
                if c.les_steady == Some(false) { " †" } else { "" },
                q_se,
                c.column[0],
                rel(c.column[0], c.les[0]),
                c.les[1],
                c.column[1],
                rel(c.column[1], c.les[1]),
                c.les[2],
                c.column[2],
                log,
                share[0],
                100.0 * (share[1] - share[0]),
                c.u_star_eq_amplification(),
            );
                sq += (c.column[0] / c.les[0] - 1.0).powi(2);
                ss += (share[1] - share[0]).powi(2);
                se += (c.column[1] / c.les[1] - 1.0).powi(2);
                if c.log_heights_agree() {
                    sl += (c.column[2] / c.les[2] - 1.0).powi(2);
                    nl += 1;
                }
            }
            let n = group.len() as f64;
            // u*,log compares only where both took it at the same height (an
            // LES on a finer grid against a column's fixed height does not).
            let log_rms = match nl {
                0 => "– (no case has both at the same height)".to_string(),
                _ if nl == group.len() => format!("{:.1} %", 100.0 * (sl / nl as f64).sqrt()),
                _ => format!(
                    "{:.1} % (over {nl} of the {} cases, those with both at the same height)",
                    100.0 * (sl / nl as f64).sqrt(),
                    group.len()
                ),
            };
            let q_noise = match n_qse {
                0 => String::new(),
                _ => format!(
                    " (the LES's own standard error of Q: RMS {:.1} % over the {n_qse} case(s) that have one)",
                    100.0 * (s_qse / n_qse as f64).sqrt()
                ),
            };
            let _ = writeln!(
                md,
                "\nRMS over {} cases: ΔQ {:.1} %{q_noise}, Δu*,eq {:.1} %, Δu*,log {log_rms}, Δshare {:.1} percentage points.\n",
                group.len(),
                100.0 * (sq / n).sqrt(),
                100.0 * (se / n).sqrt(),
                100.0 * (ss / n).sqrt(),
            );
            let missing: Vec<String> = unpaired
                .iter()
                .filter(|u| u.column_table == table)
                .map(|u| {
                    format!(
                        "u* = {:.2}, ⟨d⟩ = {:.0} µm, σ_d = {:.0} µm, φ = {:e} J",
                        u.key[0],
                        u.key[1] * 1e6,
                        u.key[2] * 1e6,
                        u.key[3]
                    )
                })
                .collect();
            if !missing.is_empty() {
                let _ = writeln!(
                    md,
                    "{} LES case(s) have no row in this column table (on the LES's own grid, where it holds several) and are not in it or its RMS: {}.\n",
                    missing.len(),
                    missing.join("; ")
                );
            }
        }
    }
    let resolution = resolution_study(sweeps);
    if !resolution.is_empty() {
        let _ = writeln!(md, "## LES near-bed resolution\n\nCases of one bed and u* on different vertical grids, the LES's coarsest first, then the column's on the same kind of grid (tables that set `column.first_cell`, e.g. `validation/sweeps/column-resolution.toml`): z₁ is the first u-node (the LES's wall-model height; the column's first cell centre), u*,eq each model's own u*,s, u*,log = κU(z₁)/ln(z₁/z₀) at the height its table names, z95 the height below 95 % of the mass flux, u_p the mean grain speed near the bed. ΔQ: relative to the coarsest grid of the same model. LES/column: the LES's Q over the column's on the same grid (first nodes within 5 %), what the models differ by once the grid is the same.\n");
        for g in &resolution {
            let _ = writeln!(
                md,
                "### u* = {:.2} m/s, ⟨d⟩ = {:.0} µm, σ_d = {:.0} µm, φ = {:e} J\n\n| model | z₁ [mm] | Q [kg/m/s] | ΔQ | LES/column | u*,eq [m/s] | u*,log [m/s] | z95 [cm] | u_p [m/s] | table |\n|---|---|---|---|---|---|---|---|---|---|",
                g.u_star,
                g.diameter * 1e6,
                g.diameter_sd * 1e6,
                g.cohesion
            );
            for model in ["les", "column"] {
                let coarse = match g.of_model(model).next() {
                    Some(r) => r.q[0],
                    None => continue,
                };
                for r in g.of_model(model) {
                    let paired = match (model, g.column_on_grid_of(r)) {
                        ("les", Some(c)) => format!("{:.3}", r.q[0] / c.q[0]),
                        _ => "–".into(),
                    };
                    let _ = writeln!(
                        md,
                        "| {} | {:.2} | {:.5} ± {:.5} | {} | {} | {:.4} | {:.4} | {:.2} | {:.3} | {} |",
                        r.model,
                        r.first_node_m * 1e3,
                        r.q[0],
                        r.q[1],
                        rel(r.q[0], coarse),
                        paired,
                        r.u_star_eq,
                        r.u_star_log,
                        r.z95_m * 100.0,
                        r.near_bed_speed,
                        r.table
                    );
                }
            }
            let _ = writeln!(md);
        }
    }
    md.push_str(&parameterisation_md);
    let _ = writeln!(md, "## The reference study's known results\n\n| result | reference | measured | reproduced |\n|---|---|---|---|");
    for c in &checks {
        let verdict = match c.reproduced {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "not tested",
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            c.claim, c.reference, c.measured, verdict
        );
    }
    let _ = writeln!(md, "\n## Plots\n");
    for (file, caption, _) in &figs {
        let _ = writeln!(md, "![{caption}](plots/{file})\n\n{caption}\n");
    }
    // HTML: the same content, SVGs inline, a minimal table renderer.
    let mut html = String::from("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Saltation validation report</title>\n<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}table{border-collapse:collapse;margin:1em 0;font-size:14px}td,th{border:1px solid #bbb;padding:3px 8px}th{background:#eee}figure{margin:1.5em 0}figcaption{font-size:14px;color:#444}.no{color:#b00;font-weight:bold}.yes{color:#070}</style></head><body>\n");
    for block in md.split("\n\n") {
        let b = block.trim();
        if b.starts_with("![") {
            continue;
        } else if let Some(h) = b.strip_prefix("## ") {
            let _ = writeln!(html, "<h2>{}</h2>", escape(h));
        } else if let Some(h) = b.strip_prefix("# ") {
            let _ = writeln!(html, "<h1>{}</h1>", escape(h));
        } else if b.starts_with('|') {
            html.push_str("<table>\n");
            for (k, line) in b.lines().enumerate() {
                if k == 1 {
                    continue;
                }
                let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
                let tag = if k == 0 { "th" } else { "td" };
                html.push_str("<tr>");
                for c in cells {
                    let class = match c {
                        "yes" => " class=\"yes\"",
                        "**no**" => " class=\"no\"",
                        _ => "",
                    };
                    let _ = write!(
                        html,
                        "<{tag}{class}>{}</{tag}>",
                        escape(
                            c.strip_prefix("**")
                                .and_then(|x| x.strip_suffix("**"))
                                .unwrap_or(c)
                        )
                    );
                }
                html.push_str("</tr>\n");
            }
            html.push_str("</table>\n");
        } else if !b.is_empty() && !figs.iter().any(|(_, cap, _)| b == cap) {
            let _ = writeln!(html, "<p>{}</p>", escape(b));
        }
    }
    for (file, caption, svg) in &figs {
        let _ = writeln!(
            html,
            "<figure id=\"{}\">{}<figcaption>{}</figcaption></figure>",
            file.trim_end_matches(".svg"),
            svg,
            escape(caption)
        );
    }
    html.push_str("</body></html>\n");
    Report {
        html,
        markdown: md,
        plots: figs.into_iter().map(|(f, _, s)| (f, s)).collect(),
    }
}

/// Text escaped for HTML.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
