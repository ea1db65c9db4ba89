//! `parameterisation.json`, `residuals.csv` and the exports, written.

use serde_json::{json, Value};

use super::{Parameterisation, TARGET_RATIO};
use crate::fit::ThresholdRule;
use crate::io::{num, write_atomic, IoError};

/// Write `parameterisation.json`, `residuals.csv` and the Fortran, C and
/// Python exports into `dir`, each atomically.
pub fn write_outputs(dir: &std::path::Path, p: &Parameterisation) -> Result<(), IoError> {
    write_atomic(
        &dir.join("parameterisation.json"),
        parameterisation_json(p).as_bytes(),
    )?;
    write_atomic(&dir.join("residuals.csv"), residuals_csv(p).as_bytes())?;
    for (name, text) in super::export::all(p) {
        write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// The whole parameterisation as pretty JSON: `chosen` (name, forms, constants
/// with units and standard errors, covariance), `candidates` (every form's fit
/// and LOBO summary), `beds`, `fitted_range`, `out_of_range` (the behaviour
/// of the exports), `provenance`. Unavailable numbers are `null`.
pub fn parameterisation_json(p: &Parameterisation) -> String {
    let cands: Vec<Value> = p
        .candidates
        .iter()
        .map(|c| {
            json!({
                "name": c.candidate.name,
                "threshold_form": c.candidate.threshold,
                "threshold_formula": c.candidate.threshold.formula(),
                "flux_form": c.candidate.flux,
                "flux_formula": c.candidate.flux.formula(),
                "method": c.candidate.method,
                "per_bed_law": c.candidate.per_bed_law,
                "fit": c.fit,
                "lobo": c.lobo,
                "failure": c.failure,
            })
        })
        .collect();
    let chosen = &p.candidates[p.chosen];
    let fit = p.chosen_fit();
    let doc = json!({
        "chosen": {
            "name": chosen.candidate.name,
            "threshold_formula": chosen.candidate.threshold.formula(),
            "flux_formula": chosen.candidate.flux.formula(),
            "constants": fit.constants,
            "covariance": fit.covariance,
            "notes": fit.notes,
            "lobo_rmse_kg_m_s": chosen.lobo.as_ref().map(|l| l.rmse_kg_m_s),
            "per_bed_fit_rmse_kg_m_s": chosen.lobo.as_ref().and_then(|l| l.per_bed_fit_rmse_kg_m_s),
            "per_bed_residual_se_kg_m_s": chosen.lobo.as_ref().and_then(|l| l.per_bed_residual_se_kg_m_s),
            "ratio_to_per_bed_residual_se": chosen.lobo.as_ref().and_then(|l| l.ratio_to_per_bed_residual_se),
            "target": format!("LOBO RMSE <= {TARGET_RATIO} x per-bed RMSE of the same law"),
            "target_met": chosen.lobo.as_ref().and_then(|l| l.target_met),
            "lobo_rms_in_standard_errors": chosen.lobo.as_ref().and_then(|l| l.rms_in_standard_errors),
            "fit_rms_in_standard_errors": fit.rms_in_standard_errors,
            "selection_lobo": p.selection_lobo,
        },
        "units": {
            "A": "dimensionless", "b": "dimensionless", "c": "dimensionless", "C": "dimensionless",
            "gamma": "kg s-2", "e": "dimensionless", "s": "dimensionless",
            "u_star": "m s-1", "mean_diameter": "m", "diameter_sd": "m",
            "cohesion_energy": "J", "air_density": "kg m-3", "particle_density": "kg m-3",
            "gravity": "m s-2", "Q": "kg m-1 s-1",
        },
        "out_of_range": "NaN for invalid inputs (any non-finite input, u* < 0, mean_diameter <= 0, diameter_sd < 0, cohesion_energy < 0, air_density <= 0, particle_density <= air_density, gravity <= 0, or a threshold that is not > 0); inputs outside fitted_range are evaluated (extrapolated) and flagged only by saltation_in_range",
        "weighted": p.weighted,
        "fitted_range": p.range,
        "beds": p.beds,
        "candidates": cands,
        "provenance": {
            "table": p.provenance.table,
            "model": p.provenance.model,
            "turbulence": p.provenance.turbulence,
            "sweep_version": p.provenance.sweep_version,
            "grid": p.provenance.grid.iter().map(|(k, v)| json!({"column": k, "values": v})).collect::<Vec<_>>(),
            "flow_grid": p.provenance.flow_grid,
            "crate": "saltation",
            "crate_version": p.provenance.crate_version,
            "threshold_observed": match p.provenance.threshold_rule {
                ThresholdRule::Reference => "per bed: u*,eq at u* = 0.4 m s-1 (saltation fit's u*,it)",
                ThresholdRule::Nearest => "per bed: u*,eq at u* = 0.4 m s-1 (saltation fit's u*,it), or, for a bed without rows at or around 0.4 (--threshold nearest), u*,eq at its u* nearest 0.4 (each bed's u_star_it_source says which)",
            },
        },
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default()
}

/// One row per table row of every bed, for the chosen form: the bed's number
/// (1-based, in the order of `beds` in the JSON) and inputs,
/// u\*, Q, Q_sd, the observed and fitted u\*,it, Q of the full fit, of the
/// LOBO fold that left the bed out, and of the per-bed fit of the same law,
/// with residuals (model − table). SI units in the headers.
pub fn residuals_csv(p: &Parameterisation) -> String {
    let header = [
        "bed",
        "case",
        "line",
        "mean_diameter_m",
        "diameter_sd_m",
        "cohesion_energy_J",
        "u_star_m_s",
        "Q_kg_m_s",
        "Q_sd_kg_m_s",
        "u_star_it_observed_m_s",
        "u_star_it_fit_m_s",
        "u_star_it_lobo_m_s",
        "Q_fit_kg_m_s",
        "residual_fit_kg_m_s",
        "Q_lobo_kg_m_s",
        "residual_lobo_kg_m_s",
        "Q_per_bed_kg_m_s",
        "residual_per_bed_kg_m_s",
    ];
    let chosen = &p.candidates[p.chosen];
    let f = p.chosen_fit().form;
    let law = chosen.candidate.per_bed_law;
    let opt = |x: Option<f64>| x.map(num).unwrap_or_default();
    let mut rows = Vec::new();
    for (i, b) in p.beds.iter().enumerate() {
        let fold = chosen.lobo.as_ref().map(|l| &l.folds[i]);
        for (j, pt) in b.points.iter().enumerate() {
            let q_fit = f.flux(pt.u_star, &b.inputs);
            let q_lobo = fold.map(|f| f.q[j]);
            let q_bed = b.per_bed_q(law, pt.u_star);
            rows.push(vec![
                (i + 1).to_string(),
                pt.case.clone().unwrap_or_default(),
                pt.line.to_string(),
                num(b.inputs.mean_diameter),
                num(b.inputs.diameter_sd),
                num(b.inputs.cohesion_energy),
                num(pt.u_star),
                num(pt.q),
                opt(pt.q_sd),
                num(b.u_star_it_m_s),
                num(f.threshold(&b.inputs)),
                opt(fold.map(|f| f.u_star_it_m_s)),
                num(q_fit),
                num(q_fit - pt.q),
                opt(q_lobo),
                opt(q_lobo.map(|q| q - pt.q)),
                opt(q_bed),
                opt(q_bed.map(|q| q - pt.q)),
            ]);
        }
    }
    crate::io::csv_text(&header, rows.into_iter())
}
