//! `saltation parameterise`: synthetic tables made from known constants are
//! recovered, leave-one-bed-out is what it says, the Fortran, C and Python
//! exports agree with the Rust evaluation to 1e-12, and bad tables get one line.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use saltation::fit::parse_table;
use saltation::parameterise::{
    self, export, fit_candidate, BedInputs, CandidateResult, ClosedForm, FluxForm,
    Parameterisation, CANDIDATES,
};

mod common;
use common::saltation;

const U_STARS: [f64; 6] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8];

/// The nine beds of the reference study: ⟨d⟩, σ_d, φ.
const BEDS: [(f64, f64, f64); 9] = [
    (2e-4, 0.0, 0.0),
    (1e-4, 0.0, 0.0),
    (3e-4, 0.0, 0.0),
    (4e-4, 0.0, 0.0),
    (2e-4, 1e-4, 0.0),
    (2e-4, 2e-4, 0.0),
    (2e-4, 1e-4, 1e-10),
    (2e-4, 1e-4, 5e-10),
    (2e-4, 1e-4, 5e-9),
];

fn inputs(d: f64, sd: f64, phi: f64) -> BedInputs {
    BedInputs {
        mean_diameter: d,
        diameter_sd: sd,
        cohesion_energy: phi,
        air_density: 1.34,
        particle_density: 918.4,
        gravity: 9.81,
    }
}

/// A sweep table whose Q follow `truth` exactly (Q_sd = 3 % of Q) and whose
/// u*,eq equals the form's threshold.
fn synthetic_table(truth: &ClosedForm, beds: &[(f64, f64, f64)], model: &str) -> String {
    let mut t = String::from(
        "case,forcing.u_star,bed.mean_diameter,bed.diameter_sd,bed.cohesion_energy,fluid.density,fluid.gravity,Q_kg_m_s,Q_sd_kg_m_s,u_star_eq_m_s,model,turbulence\n",
    );
    let mut i = 0;
    for &(d, sd, phi) in beds {
        let b = inputs(d, sd, phi);
        let ut = truth.threshold(&b);
        for u in U_STARS {
            let q = truth.flux(u, &b);
            t.push_str(&format!(
                "c{i:04},{u:e},{d:e},{sd:e},{phi:e},1.34e0,9.81e0,{q:e},{:e},{ut:e},{model},true\n",
                0.03 * q
            ));
            i += 1;
        }
    }
    t
}

/// Constants near the shipped column fit: A, b, c, C, γ (and e = s = 0).
const TRUTH: [f64; 7] = [0.13, 0.19, 1.2e-3, 6.5, 3.7e-4, 0.0, 0.0];

/// The result of the candidate called `name`.
fn candidate<'a>(p: &'a Parameterisation, name: &str) -> &'a CandidateResult {
    p.candidates
        .iter()
        .find(|c| c.candidate.name == name)
        .unwrap_or_else(|| panic!("no candidate {name}"))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn run_synthetic(truth: ClosedForm) -> Parameterisation {
    let text = synthetic_table(&truth, &BEDS, "column");
    let table = parse_table(&text, "synthetic.csv").unwrap();
    parameterise::parameterise(&table, "synthetic.csv").unwrap()
}

#[test]
fn a_table_made_from_known_constants_is_recovered() {
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    };
    let p = run_synthetic(truth);
    let c = &p.candidates[p.chosen];
    assert_eq!(c.candidate.name, "duran_joint_shao_lu");
    let fit = p.chosen_fit();
    for (k, want) in fit.form.k.iter().zip(TRUTH) {
        assert!(rel(*k, want) < 1e-7, "{:?} against {TRUTH:?}", fit.form.k);
    }
    assert!(fit.rmse_kg_m_s < 1e-10, "{}", fit.rmse_kg_m_s);
    let lobo = c.lobo.as_ref().unwrap();
    assert!(lobo.rmse_kg_m_s < 1e-9, "LOBO RMSE {}", lobo.rmse_kg_m_s);
    // Exact data: standard errors vanish with the residuals.
    for k in &fit.constants {
        assert!(k.standard_error.unwrap() < 1e-6 * k.value.abs(), "{k:?}");
    }
    // Staged Durán with the corrected threshold: a table from that form (γ = 0)
    // is recovered by the threshold stage (u*,eq = the form) and the C stage.
    let mut k = TRUTH;
    k[4] = 0.0;
    k[0] = 0.09;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::Duran,
        k,
    });
    let duran = candidate(&p, "duran");
    let f = duran.fit.as_ref().unwrap();
    for (a, b) in f.form.k.iter().zip(k) {
        assert!(
            (a - b).abs() <= 1e-7 * b.abs().max(1e-12),
            "{:?} vs {k:?}",
            f.form.k
        );
    }
    assert!(f.threshold_rmse_m_s < 1e-10);
    // Bagnold's C from a Bagnold table.
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::Bagnold,
        k,
    });
    let b = candidate(&p, "bagnold");
    assert!(rel(b.fit.as_ref().unwrap().form.k[3], 6.5) < 1e-9);
}

/// A table whose flux coefficient grows with the bonds (Durán's law times
/// 1 + e √(φ/(ρ_p g⟨d⟩⁴))) is recovered, e included, by the cohesive
/// candidate, which is then chosen; the candidates without e cannot follow
/// the cohesive beds and cross-validate worse. A table without the raise
/// (e = 0) is fitted exactly by both Shao & Lu candidates, and the one with
/// fewer constants is chosen.
#[test]
fn a_flux_coefficient_raised_by_bonds_is_recovered_and_chosen() {
    let mut k = TRUTH;
    k[5] = 0.03;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::DuranCohesive,
        k,
    });
    let c = &p.candidates[p.chosen];
    assert_eq!(c.candidate.name, "duran_joint_shao_lu_cohesive");
    let fit = p.chosen_fit();
    for (got, want) in fit.form.k.iter().zip(k) {
        assert!(rel(*got, want) < 1e-7, "{:?} against {k:?}", fit.form.k);
    }
    let names: Vec<&str> = fit.constants.iter().map(|k| k.name).collect();
    assert_eq!(names, ["A", "b", "c", "gamma", "C", "e"]);
    let best = c.lobo.as_ref().unwrap().rmse_kg_m_s;
    let plain = candidate(&p, "duran_joint_shao_lu");
    assert!(plain.lobo.as_ref().unwrap().rmse_kg_m_s > 1e3 * best);
    // e = 0: both Shao & Lu forms are exact; the simpler is chosen, and the
    // cohesive one finds e = 0 to round-off.
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    });
    assert_eq!(p.candidates[p.chosen].candidate.name, "duran_joint_shao_lu");
    let cohesive = candidate(&p, "duran_joint_shao_lu_cohesive");
    let e = cohesive.fit.as_ref().unwrap().form.k[5];
    assert!(e.abs() < 1e-8, "e = {e}");
}

/// The same for a flux coefficient raised by the sorting,
/// C (1 + s σ_d/⟨d⟩) (Bagnold 1941: his C rises for poorly sorted sand).
#[test]
fn a_flux_coefficient_raised_by_sorting_is_recovered_and_chosen() {
    let mut k = TRUTH;
    k[6] = 0.4;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::DuranSorted,
        k,
    });
    let c = &p.candidates[p.chosen];
    assert_eq!(c.candidate.name, "duran_joint_shao_lu_sorted");
    let fit = p.chosen_fit();
    for (got, want) in fit.form.k.iter().zip(k) {
        assert!(
            (got - want).abs() <= 1e-7 * want.abs().max(1e-12),
            "{:?} against {k:?}",
            fit.form.k
        );
    }
    let names: Vec<&str> = fit.constants.iter().map(|k| k.name).collect();
    assert_eq!(names, ["A", "b", "c", "gamma", "C", "s"]);
    // The coefficient a bed is given is C (1 + s σ_d/⟨d⟩).
    let wide = inputs(2e-4, 2e-4, 0.0);
    assert!(rel(fit.form.coefficient(&wide), 6.5 * 1.4) < 1e-7);
    // A coefficient falling with the sorting (s < 0) is fixed at 0, said so.
    k[6] = -0.2;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::DuranSorted,
        k,
    });
    let sorted = candidate(&p, "duran_joint_shao_lu_sorted");
    let fit = sorted.fit.as_ref().unwrap();
    assert_eq!(fit.form.k[6], 0.0);
    assert!(
        fit.notes
            .iter()
            .any(|n| n.starts_with("s fixed at 0: fitted freely it was -")),
        "{:?}",
        fit.notes
    );
}

/// Both raises at once, C (1 + e √x)(1 + s (σ_d/⟨d⟩)²): recovered, e and s
/// included, by the `_cohesive_sorted` candidate, which is then chosen; each
/// one-factor candidate misses the other factor and cross-validates worse.
#[test]
fn a_flux_coefficient_raised_by_bonds_and_sorting_is_recovered_and_chosen() {
    let mut k = TRUTH;
    k[5] = 0.03;
    k[6] = 0.4;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::DuranCohesiveSorted,
        k,
    });
    let c = &p.candidates[p.chosen];
    assert_eq!(c.candidate.name, "duran_joint_shao_lu_cohesive_sorted");
    let fit = p.chosen_fit();
    for (got, want) in fit.form.k.iter().zip(k) {
        assert!(rel(*got, want) < 1e-7, "{:?} against {k:?}", fit.form.k);
    }
    let names: Vec<&str> = fit.constants.iter().map(|k| k.name).collect();
    assert_eq!(names, ["A", "b", "c", "gamma", "C", "e", "s"]);
    // The coefficient a bed is given: σ_d/⟨d⟩ = 1/2 enters squared.
    let bonded = inputs(2e-4, 1e-4, 5e-9);
    let x: f64 = 5e-9 / (918.4 * 9.81 * 2e-4f64.powi(4));
    let want = 6.5 * (1.0 + 0.03 * x.sqrt()) * (1.0 + 0.4 * 0.25);
    assert!(rel(fit.form.coefficient(&bonded), want) < 1e-7);
    let best = c.lobo.as_ref().unwrap().rmse_kg_m_s;
    for one_factor in ["duran_joint_shao_lu_cohesive", "duran_joint_shao_lu_sorted"] {
        let lobo = candidate(&p, one_factor).lobo.as_ref().unwrap().rmse_kg_m_s;
        assert!(lobo > 1e3 * best, "{one_factor}: {lobo} against {best}");
    }
}

/// A partial table, as an LES sweep in progress leaves it: every bed but the
/// first only at u* >= 0.6. The definition (u*,eq at 0.4) refuses it, naming
/// the way out; `ThresholdRule::Nearest` reads those beds' u*,it at 0.6 (here
/// the form's own threshold, as u*,eq is in the synthetic table), says so per
/// bed and in the provenance, and recovers the constants as from the full table.
#[test]
fn a_partial_table_is_parameterised_with_the_nearest_threshold_only_when_asked() {
    use saltation::fit::{ThresholdRule, ThresholdSource};
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    };
    let full = synthetic_table(&truth, &BEDS, "column");
    let mut lines = full.lines();
    let mut text = format!("{}\n", lines.next().unwrap());
    for (i, line) in lines.enumerate() {
        let u: f64 = line.split(',').nth(1).unwrap().parse().unwrap();
        if i < U_STARS.len() || u >= 0.6 {
            text.push_str(line);
            text.push('\n');
        }
    }
    let table = parse_table(&text, "partial.csv").unwrap();
    let e = parameterise::parameterise(&table, "partial.csv").unwrap_err();
    let message = e.to_string();
    assert!(
        message.contains("[0.6, 0.8]") && message.contains("--threshold nearest"),
        "{message}"
    );
    let p = parameterise::parameterise_with(&table, "partial.csv", ThresholdRule::Nearest).unwrap();
    assert_eq!(p.beds[0].u_star_it_source, ThresholdSource::Row);
    for bed in &p.beds[1..] {
        assert_eq!(
            bed.u_star_it_source,
            ThresholdSource::Nearest { u_star: 0.6 }
        );
    }
    assert_eq!(p.provenance.threshold_rule, ThresholdRule::Nearest);
    let fit = p.chosen_fit();
    assert_eq!(p.candidates[p.chosen].candidate.name, "duran_joint_shao_lu");
    for (k, want) in fit.form.k.iter().zip(TRUTH) {
        assert!(rel(*k, want) < 1e-7, "{:?} against {TRUTH:?}", fit.form.k);
    }
    let json = parameterise::parameterisation_json(&p);
    assert!(json.contains("--threshold nearest"), "{json}");
    assert!(json.contains("\"kind\": \"nearest\""), "{json}");
}

/// Cohesion only holds grains down: a table whose thresholds fall with the
/// bond strength (made from c < 0) is fitted with c fixed at 0, each form
/// that has c says why, and every fold of the cross-validation still
/// predicts every bed (a negative c would leave √(1 + c φ/(ρ_p g⟨d⟩⁴))
/// undefined for strong bonds). A flux that falls with the bonds (e < 0)
/// gets e fixed at 0 in the cohesive forms, said so.
#[test]
fn a_cohesion_coefficient_below_zero_is_fixed_at_zero() {
    let mut k = TRUTH;
    k[5] = -0.01;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::DuranCohesive,
        k,
    });
    for c in p
        .candidates
        .iter()
        .filter(|c| c.candidate.name.ends_with("_cohesive"))
    {
        let fit = c.fit.as_ref().unwrap();
        assert_eq!(fit.form.k[5], 0.0, "{}", c.candidate.name);
        assert!(
            fit.notes
                .iter()
                .any(|n| n.starts_with("e fixed at 0: fitted freely it was -")),
            "{}: {:?}",
            c.candidate.name,
            fit.notes
        );
        assert!(c.lobo.as_ref().unwrap().rmse_kg_m_s.is_finite());
    }
    let mut k = TRUTH;
    k[2] = -1e-3;
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::Duran,
        k,
    });
    for c in &p.candidates {
        let fit = c.fit.as_ref().unwrap();
        if c.candidate.name == "duran_joint_scaling" {
            continue;
        }
        assert_eq!(fit.form.k[2], 0.0, "{}", c.candidate.name);
        assert!(
            fit.notes
                .iter()
                .any(|n| n.starts_with("c fixed at 0: fitted freely it was -")),
            "{}: {:?}",
            c.candidate.name,
            fit.notes
        );
        let lobo = c.lobo.as_ref().expect("every fold predicts its bed");
        assert!(lobo.rmse_kg_m_s.is_finite());
    }
}

#[test]
fn leave_one_bed_out_predicts_each_bed_from_the_others() {
    // Three beds, Q of the middle one 10 % above the form: its fold must carry
    // that error and every fold must be the fit to the other two beds.
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: [0.12, 0.0, 0.0, 6.0, 0.0, 0.0, 0.0],
    };
    let beds = [(1e-4, 0.0, 0.0), (2e-4, 0.0, 0.0), (4e-4, 0.0, 0.0)];
    let text = synthetic_table(&truth, &beds, "column");
    let lines: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if (7..=12).contains(&i) {
                let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
                let q: f64 = f[7].parse().unwrap();
                f[7] = format!("{:e}", 1.1 * q);
                f.join(",")
            } else {
                l.to_string()
            }
        })
        .collect();
    let table = parse_table(&(lines.join("\n") + "\n"), "three.csv").unwrap();
    let (beds, _, _) = parameterise::beds_of(
        &table,
        "three.csv",
        saltation::fit::ThresholdRule::Reference,
    )
    .unwrap();
    let cand = CANDIDATES
        .iter()
        .find(|c| c.name == "duran_joint_scaling")
        .unwrap();
    let lobo = parameterise::lobo(cand, &beds).unwrap();
    let mut pooled = 0.0;
    for (i, fold) in lobo.folds.iter().enumerate() {
        let others: Vec<_> = beds
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, b)| b)
            .collect();
        let f = fit_candidate(cand, &others).unwrap();
        assert_eq!(f.form.k, fold.constants, "fold {i}");
        for (pt, q) in beds[i].points.iter().zip(&fold.q) {
            assert_eq!(f.form.flux(pt.u_star, &beds[i].inputs), *q);
            pooled += (q - pt.q).powi(2);
        }
        // b and c cannot be fitted: every bed is uniform and loose.
        assert!(fold.notes.is_empty(), "scaling form fixes b, c by design");
    }
    assert!(rel(lobo.rmse_kg_m_s, (pooled / 18.0).sqrt()) < 1e-14);
    // Beds 1 and 3 are exact: the fold leaving out bed 2 reproduces the truth.
    assert!(rel(lobo.folds[1].constants[0], 0.12) < 1e-8);
    assert!(rel(lobo.folds[1].constants[3], 6.0) < 1e-8);
    // and bed 2's residuals are its 10 %.
    let rms_q2 = (beds[1].points.iter().map(|p| p.q * p.q).sum::<f64>() / 6.0).sqrt();
    assert!(rel(lobo.folds[1].rmse_kg_m_s, rms_q2 / 11.0) < 1e-6);
    // The folds that keep bed 2 are pulled off and err on their bed.
    assert!(lobo.folds[0].rmse_kg_m_s > 1e-4 && lobo.folds[2].rmse_kg_m_s > 1e-4);
}

/// A table with `Q_se_kg_m_s` (as `saltation merge --window` writes it) gets
/// its residuals in units of each row's standard error, for the full fit
/// and for the left-out predictions, pairing every row with its own; a
/// table without the column gets none.
#[test]
fn residuals_are_measured_in_standard_errors_when_the_table_has_them() {
    let mut k = TRUTH;
    k[5] = 0.03; // a raise by the bonds that the plain forms miss
    let text = synthetic_table(
        &ClosedForm {
            flux: FluxForm::DuranCohesive,
            k,
        },
        &BEDS,
        "column",
    );
    assert!(run_synthetic(ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH
    })
    .candidates
    .iter()
    .all(|c| c.lobo.as_ref().unwrap().rms_in_standard_errors.is_none()));
    // Q_se = 1 % of Q, but 2 % on every third row.
    let mut lines = text.lines();
    let mut with_se = format!("{},Q_se_kg_m_s\n", lines.next().unwrap());
    let mut se = Vec::new();
    for (i, line) in lines.enumerate() {
        let q: f64 = line.split(',').nth(7).unwrap().parse().unwrap();
        let s = if i % 3 == 0 { 0.02 } else { 0.01 } * q;
        se.push(s);
        with_se.push_str(&format!("{line},{s:e}\n"));
    }
    let table = parse_table(&with_se, "se.csv").unwrap();
    let p = parameterise::parameterise(&table, "se.csv").unwrap();
    let c = candidate(&p, "duran_joint_shao_lu");
    let lobo = c.lobo.as_ref().unwrap();
    let fit = c.fit.as_ref().unwrap();
    // Rows in table order are the beds' points in order (u* ascending).
    let (mut s_lobo, mut s_fit, mut n) = (0.0, 0.0, 0usize);
    for (bed, fold) in p.beds.iter().zip(&lobo.folds) {
        for (pt, q) in bed.points.iter().zip(&fold.q) {
            let s = se[n];
            assert_eq!(pt.q_se, Some(s));
            s_lobo += ((q - pt.q) / s).powi(2);
            s_fit += ((fit.form.flux(pt.u_star, &bed.inputs) - pt.q) / s).powi(2);
            n += 1;
        }
    }
    let want_lobo = (s_lobo / n as f64).sqrt();
    let want_fit = (s_fit / n as f64).sqrt();
    assert!(rel(lobo.rms_in_standard_errors.unwrap(), want_lobo) < 1e-12);
    assert!(rel(fit.rms_in_standard_errors.unwrap(), want_fit) < 1e-12);
    // The plain form misses the bonds' raise by many standard errors; the
    // cohesive one, exact, by none.
    assert!(want_lobo > 10.0, "{want_lobo}");
    let exact = candidate(&p, "duran_joint_shao_lu_cohesive");
    assert!(exact.lobo.as_ref().unwrap().rms_in_standard_errors.unwrap() < 1e-6);
}

/// LOBO with the choice of form inside each fold: each fold's prediction is
/// that of the candidate chosen from the other beds, fitted to them, which
/// is the same fit as that candidate's own LOBO fold, so its RMSE is that
/// fold's to the bit; the pooled RMSE pools those folds. On exact data every
/// fold chooses an exact form and the estimate vanishes; on noisy data it is
/// not below the smallest fold-wise error the candidates offer.
#[test]
fn the_cross_validation_with_the_choice_inside_each_fold_is_what_it_says() {
    let p = run_synthetic(ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    });
    let sel = p.selection_lobo.as_ref().unwrap();
    assert!(sel.rmse_kg_m_s < 1e-9, "{}", sel.rmse_kg_m_s);
    // Noisy: Q times 1 ± 6 % in a fixed, irregular pattern.
    let mut k = TRUTH;
    k[5] = 0.03;
    let text = synthetic_table(
        &ClosedForm {
            flux: FluxForm::DuranCohesive,
            k,
        },
        &BEDS,
        "column",
    );
    let mut lines = text.lines();
    let mut noisy = format!("{}\n", lines.next().unwrap());
    for (i, line) in lines.enumerate() {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        let q: f64 = f[7].parse().unwrap();
        f[7] = format!("{:e}", q * (1.0 + 0.06 * (2.7 * i as f64).sin()));
        noisy.push_str(&(f.join(",") + "\n"));
    }
    let table = parse_table(&noisy, "noisy.csv").unwrap();
    let p = parameterise::parameterise(&table, "noisy.csv").unwrap();
    let sel = p.selection_lobo.as_ref().unwrap();
    assert_eq!(sel.folds.len(), BEDS.len());
    let (mut ssr, mut sq, mut n) = (0.0, 0.0, 0usize);
    for (i, (fold, bed)) in sel.folds.iter().zip(&p.beds).enumerate() {
        assert_eq!(fold.bed, bed.label);
        let own = &candidate(&p, fold.chosen).lobo.as_ref().unwrap().folds[i];
        assert_eq!(
            fold.rmse_kg_m_s, own.rmse_kg_m_s,
            "fold {i} ({})",
            fold.chosen
        );
        let best = p
            .candidates
            .iter()
            .filter_map(|c| c.lobo.as_ref().map(|l| l.folds[i].rmse_kg_m_s))
            .fold(f64::INFINITY, f64::min);
        assert!(fold.rmse_kg_m_s >= best);
        ssr += own
            .q
            .iter()
            .zip(&bed.points)
            .map(|(q, pt)| (q - pt.q).powi(2))
            .sum::<f64>();
        sq += bed.points.iter().map(|pt| pt.q * pt.q).sum::<f64>();
        n += bed.points.len();
    }
    assert!(rel(sel.rmse_kg_m_s, (ssr / n as f64).sqrt()) < 1e-12);
    assert!(rel(sel.relative_rmse, (ssr / sq).sqrt()) < 1e-12);
    // Fewer than three beds: no inner cross-validation, so no estimate.
    let two = synthetic_table(
        &ClosedForm {
            flux: FluxForm::Duran,
            k: TRUTH,
        },
        &BEDS[..2],
        "column",
    );
    let table = parse_table(&two, "two.csv").unwrap();
    let p = parameterise::parameterise(&table, "two.csv").unwrap();
    assert!(p.selection_lobo.is_none());
}

/// The per-bed fits' residual standard error counts degrees of freedom: a
/// bed with no more u\* than the per-bed law has constants adds nothing (a
/// joint Durán fit, two constants, passes through two points, and a bed of
/// one point has no joint fit at all, which leaves the in-sample per-bed
/// RMSE undefined but not this), the others add SSR_b and n_b − p, pooled;
/// and with two u\* in every bed the joint law has none while the
/// one-constant Durán law still has one.
#[test]
fn the_per_bed_residual_standard_error_counts_degrees_of_freedom() {
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    };
    let beds = [
        (1e-4, 0.0, 0.0),
        (2e-4, 0.0, 0.0),
        (4e-4, 0.0, 0.0),
        (3e-4, 0.0, 0.0),
    ];
    let text = synthetic_table(&truth, &beds, "column");
    // Bed 1 keeps its six u*, bed 2 only 0.4 and 0.8, bed 3 0.4, 0.6, 0.8,
    // bed 4 only 0.4; Q off the form by ±4 % (alternating), so no per-bed
    // fit with fewer constants than rows is exact by construction.
    let keep = |bed: usize, u: f64| match bed {
        0 => true,
        1 => u == 0.4 || u == 0.8,
        2 => u >= 0.4 && (u * 10.0).round() as i64 % 2 == 0,
        _ => u == 0.4,
    };
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    let mut two_each = out.clone();
    for (i, line) in lines.enumerate() {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        let u: f64 = f[1].parse().unwrap();
        let q: f64 = f[7].parse().unwrap();
        f[7] = format!("{:e}", q * if i % 2 == 0 { 1.04 } else { 0.96 });
        let row = f.join(",") + "\n";
        if keep(i / U_STARS.len(), u) {
            out.push_str(&row);
        }
        if (u == 0.4 || u == 0.8) && i / U_STARS.len() < 3 {
            two_each.push_str(&row);
        }
    }
    let table = parse_table(&out, "dof.csv").unwrap();
    let p = parameterise::parameterise(&table, "dof.csv").unwrap();
    for c in &p.candidates {
        let law = c.candidate.per_bed_law;
        let n_constants = law.parameters().len();
        let lobo = c.lobo.as_ref().unwrap();
        let (mut ssr_all, mut n_all, mut ssr, mut dof) = (0.0, 0usize, 0.0, 0usize);
        let mut all_fitted = true;
        for b in &p.beds {
            let q: Option<Vec<f64>> = b
                .points
                .iter()
                .map(|pt| b.per_bed_q(law, pt.u_star))
                .collect();
            let Some(q) = q else {
                all_fitted = false;
                assert!(b.points.len() <= n_constants, "{}", c.candidate.name);
                continue;
            };
            let s: f64 = b
                .points
                .iter()
                .zip(&q)
                .map(|(pt, q)| (q - pt.q).powi(2))
                .sum();
            ssr_all += s;
            n_all += b.points.len();
            if b.points.len() > n_constants {
                ssr += s;
                dof += b.points.len() - n_constants;
            }
        }
        let name = c.candidate.name;
        // The one-point bed has a Durán fit (one constant) but no joint fit.
        assert_eq!(all_fitted, n_constants == 1, "{name}");
        let want = (ssr / dof as f64).sqrt();
        assert!(
            rel(lobo.per_bed_residual_se_kg_m_s.unwrap(), want) < 1e-12,
            "{name}"
        );
        assert!(
            rel(
                lobo.ratio_to_per_bed_residual_se.unwrap(),
                lobo.rmse_kg_m_s / want
            ) < 1e-12
        );
        if all_fitted {
            let rmse = (ssr_all / n_all as f64).sqrt();
            assert!(rel(lobo.per_bed_fit_rmse_kg_m_s.unwrap(), rmse) < 1e-12);
            // With fewer residual degrees of freedom than rows the
            // yardstick is larger than the in-sample RMSE.
            assert!(want > rmse, "{name}");
        } else {
            assert_eq!(lobo.per_bed_fit_rmse_kg_m_s, None, "{name}");
            assert_eq!(lobo.ratio_to_per_bed, None, "{name}");
        }
    }
    let table = parse_table(&two_each, "two.csv").unwrap();
    let p = parameterise::parameterise(&table, "two.csv").unwrap();
    for c in &p.candidates {
        let lobo = c.lobo.as_ref().unwrap();
        let joint = c.candidate.per_bed_law.parameters().len() == 2;
        assert_eq!(
            lobo.per_bed_residual_se_kg_m_s.is_none(),
            joint,
            "{}",
            c.candidate.name
        );
        assert_eq!(lobo.ratio_to_per_bed_residual_se.is_none(), joint);
    }
}

/// The grid the exports are checked on: below, at and above the threshold,
/// inside and outside the fitted range, and invalid inputs.
fn grid(form: &ClosedForm) -> Vec<[f64; 7]> {
    let mut g = Vec::new();
    let nan = f64::NAN;
    let dens = [
        [1.34, 918.4, 9.81],
        [1.0, 917.0, 9.80665],
        [1.34, 1.0, 9.81],
        [-1.0, 918.4, 9.81],
        [1.34, 918.4, 0.0],
        [nan, 918.4, 9.81],
    ];
    for d in [
        5e-5,
        1e-4,
        2.5e-4,
        4e-4,
        1e-3,
        0.0,
        -1e-4,
        nan,
        f64::INFINITY,
    ] {
        for sd in [0.0, 1e-4, 3e-4, -1e-5] {
            for phi in [0.0, 1e-10, 5e-9, 1e-7, -1e-10] {
                for (n, rho) in dens.iter().enumerate() {
                    if n > 0 && !(sd == 1e-4 && phi == 1e-10) {
                        continue;
                    }
                    let b = BedInputs {
                        mean_diameter: d,
                        diameter_sd: sd,
                        cohesion_energy: phi,
                        air_density: rho[0],
                        particle_density: rho[1],
                        gravity: rho[2],
                    };
                    let ut = form.threshold(&b);
                    for u in [0.0, 0.05, 0.2, ut, 0.3, 0.5, 0.8, 1.5, -0.1, nan] {
                        g.push([u, d, sd, phi, rho[0], rho[1], rho[2]]);
                    }
                }
            }
        }
    }
    g
}

fn field(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:e}")
    }
}

fn parse(s: &str) -> f64 {
    let t = s.trim().to_ascii_lowercase();
    if t.contains("nan") {
        f64::NAN
    } else {
        t.parse().unwrap_or_else(|_| panic!("not a number: {s:?}"))
    }
}

/// Feed `input` to `cmd` and return its stdout, or panic with its stderr.
fn pipe(cmd: &mut Command, input: &str, what: &str) -> String {
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn compile(cmd: &mut Command, what: &str) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    assert!(
        out.status.success(),
        "{what} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

const C_DRIVER: &str = r#"#include <stdio.h>
#include "saltation_flux.h"
int main(void) {
    double u, d, sd, phi, ra, rp, g;
    while (scanf("%lf %lf %lf %lf %lf %lf %lf", &u, &d, &sd, &phi, &ra, &rp, &g) == 7) {
        printf("%.17e %.17e %.17e %d\n", saltation_flux(u, d, sd, phi, ra, rp, g),
               saltation_threshold(d, sd, phi, ra, rp, g),
               saltation_flux(u, d, sd, phi, SALTATION_DEFAULT_AIR_DENSITY,
                              SALTATION_DEFAULT_PARTICLE_DENSITY, SALTATION_DEFAULT_GRAVITY),
               saltation_in_range(d, sd, phi));
    }
    return 0;
}
"#;

const F_DRIVER: &str = r#"program driver
  use saltation_flux_mod
  use, intrinsic :: iso_fortran_env, only: real64
  implicit none
  real(real64) :: v(7)
  integer :: ios
  do
    read(*, *, iostat=ios) v
    if (ios /= 0) exit
    write(*, '(3(es26.17e3,1x),i1)') saltation_flux(v(1), v(2), v(3), v(4), v(5), v(6), v(7)), &
      saltation_threshold(v(2), v(3), v(4), v(5), v(6), v(7)), &
      saltation_flux(v(1), v(2), v(3), v(4)), merge(1, 0, saltation_in_range(v(2), v(3), v(4)))
  end do
end program driver
"#;

const PY_DRIVER: &str = r#"import sys
sys.path.insert(0, sys.argv[1])
from saltation_flux import saltation_flux, saltation_threshold, saltation_in_range
for line in sys.stdin:
    v = [float(x) for x in line.split()]
    if len(v) != 7:
        continue
    print(repr(saltation_flux(*v)), repr(saltation_threshold(*v[1:])),
          repr(saltation_flux(*v[:4])), int(saltation_in_range(*v[1:4])))
"#;

fn check(lang: &str, out: &str, rows: &[[f64; 7]], form: &ClosedForm, p: &Parameterisation) {
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), rows.len(), "{lang}: one line per input row");
    let same = |a: f64, b: f64| {
        (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
    };
    let mut zero = 0;
    for (row, line) in rows.iter().zip(lines) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let b = BedInputs {
            mean_diameter: row[1],
            diameter_sd: row[2],
            cohesion_energy: row[3],
            air_density: row[4],
            particle_density: row[5],
            gravity: row[6],
        };
        let defaults = BedInputs {
            air_density: 1.34,
            particle_density: 918.4,
            gravity: 9.81,
            ..b
        };
        let want = [
            form.flux(row[0], &b),
            form.threshold(&b),
            form.flux(row[0], &defaults),
        ];
        for (k, w) in want.iter().enumerate() {
            let got = parse(f[k]);
            assert!(
                same(got, *w),
                "{lang}: column {k} at {row:?}: {got:e} against Rust {w:e}"
            );
        }
        let flag = ClosedForm::in_range(&p.range, &b);
        assert_eq!(f[3] == "1", flag, "{lang}: in_range at {row:?}");
        if want[0] == 0.0 {
            zero += 1;
        }
    }
    assert!(zero > 50, "{lang}: the grid holds below-threshold points");
}

#[test]
fn exports_compile_run_and_match_rust_to_1e_12() {
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut forms = vec![run_synthetic(truth)];
    // Bagnold's flux branch too.
    let mut bag = run_synthetic(ClosedForm {
        flux: FluxForm::Bagnold,
        k: TRUTH,
    });
    bag.chosen = bag
        .candidates
        .iter()
        .position(|c| c.candidate.name == "bagnold")
        .unwrap();
    forms.push(bag);
    // The cohesive flux coefficient's branch (chosen on its own table).
    let mut k = TRUTH;
    k[5] = 0.03;
    let cohesive = run_synthetic(ClosedForm {
        flux: FluxForm::DuranCohesive,
        k,
    });
    assert_eq!(cohesive.chosen_form().flux, FluxForm::DuranCohesive);
    forms.push(cohesive);
    // And the sorted one's.
    let mut k = TRUTH;
    k[6] = 0.4;
    let sorted = run_synthetic(ClosedForm {
        flux: FluxForm::DuranSorted,
        k,
    });
    assert_eq!(sorted.chosen_form().flux, FluxForm::DuranSorted);
    forms.push(sorted);
    // And the one with both raises.
    let mut k = TRUTH;
    k[5] = 0.03;
    k[6] = 0.4;
    let both = run_synthetic(ClosedForm {
        flux: FluxForm::DuranCohesiveSorted,
        k,
    });
    assert_eq!(both.chosen_form().flux, FluxForm::DuranCohesiveSorted);
    forms.push(both);
    let fortran = match Command::new("gfortran").arg("--version").output() {
        Ok(o) if o.status.success() => true,
        _ => {
            assert!(
                std::env::var("SALTATION_REQUIRE_FORTRAN").as_deref() != Ok("1"),
                "SALTATION_REQUIRE_FORTRAN=1 but gfortran is not installed: the Fortran export \
                 cannot be tested (Debian: apt-get install -y gfortran)"
            );
            eprintln!(
                "gfortran not found: the Fortran export is NOT tested (C and Python are); \
                 `bash .ci/run` installs it and requires the check"
            );
            false
        }
    };
    for (n, p) in forms.iter().enumerate() {
        let sub = d.join(format!("f{n}"));
        std::fs::create_dir_all(&sub).unwrap();
        for (name, text) in export::all(p) {
            std::fs::write(sub.join(name), text).unwrap();
        }
        let form = p.chosen_form();
        let rows = grid(&form);
        let input: String = rows
            .iter()
            .map(|r| r.iter().map(|x| field(*x)).collect::<Vec<_>>().join(" ") + "\n")
            .collect();
        // C
        std::fs::write(sub.join("driver.c"), C_DRIVER).unwrap();
        compile(
            Command::new("cc")
                .current_dir(&sub)
                .args([
                    "-std=c99",
                    "-O2",
                    "-ffp-contract=off",
                    "-Wall",
                    "-Wextra",
                    "-Werror",
                ])
                .args(["driver.c", "saltation_flux.c", "-lm", "-o", "c_driver"]),
            "cc",
        );
        let out = pipe(&mut Command::new(sub.join("c_driver")), &input, "C driver");
        check("C", &out, &rows, &form, p);
        // Python
        std::fs::write(sub.join("driver.py"), PY_DRIVER).unwrap();
        let out = pipe(
            Command::new("python3").arg(sub.join("driver.py")).arg(&sub),
            &input,
            "Python driver",
        );
        check("Python", &out, &rows, &form, p);
        // Fortran
        if fortran {
            std::fs::write(sub.join("driver.f90"), F_DRIVER).unwrap();
            compile(
                Command::new("gfortran")
                    .current_dir(&sub)
                    .args(["-std=f2008", "-O2", "-ffp-contract=off", "-Wall", "-Werror"])
                    .args(["saltation_flux.f90", "driver.f90", "-o", "f_driver"]),
                "gfortran",
            );
            let out = pipe(
                &mut Command::new(sub.join("f_driver")),
                &input,
                "Fortran driver",
            );
            check("Fortran", &out, &rows, &form, p);
        }
    }
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn run(args: &[&str]) -> (bool, String, String) {
    let o = saltation().args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn bad_tables_get_one_clear_line() {
    let truth = ClosedForm {
        flux: FluxForm::Duran,
        k: TRUTH,
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    // One bed.
    let one = write(
        dir.path(),
        "one.csv",
        &synthetic_table(&truth, &BEDS[..1], "column"),
    );
    let (ok, _, err) = run(&["parameterise", &one, "--out", o]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("only one bed") && err.contains("bed.mean_diameter=0.0002"),
        "{err}"
    );
    // Column and LES rows in one table.
    let mut mixed = synthetic_table(&truth, &BEDS[..3], "column");
    mixed.push_str(
        &synthetic_table(&truth, &BEDS[3..4], "les")
            .lines()
            .skip(1)
            .map(|l| l.to_string() + "\n")
            .collect::<String>(),
    );
    let mixed = write(dir.path(), "mixed.csv", &mixed);
    let (ok, _, err) = run(&["parameterise", &mixed, "--out", o]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("column \"model\" mixes column (line(s) 2, 3")
            && err.contains("les (line(s) 20, 21"),
        "{err}"
    );
    // Rows that differ in a grid, not a bed: the same beds on two column grids.
    let grid_text: String = synthetic_table(&truth, &BEDS[..4], "column")
        .lines()
        .enumerate()
        .map(|(i, l)| {
            // A column after fluid.gravity (the seventh), alternating row by row.
            let extra = match i {
                0 => "column.first_cell",
                _ if i % 2 == 1 => "3.059e-2",
                _ => "1e-3",
            };
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.insert(7, extra);
            cells.join(",") + "\n"
        })
        .collect();
    let grids = write(dir.path(), "grids.csv", &grid_text);
    let (ok, _, err) = run(&["parameterise", &grids, "--out", o]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("column \"column.first_cell\" varies (0.03059, 0.001)")
            && err.contains("describes neither the bed nor the air"),
        "{err}"
    );
    // Beds that do not vary sorting or cohesion: b and c are fixed, and said so.
    let loose = write(
        dir.path(),
        "loose.csv",
        &synthetic_table(&truth, &BEDS[..4], "column"),
    );
    let (ok, stdout, err) = run(&["parameterise", &loose, "--out", o]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("note: b fixed at 0: bed.diameter_sd / bed.mean_diameter takes one value (0) in all 4 bed(s)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("note: c fixed at 0: bed.cohesion_energy"),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("parameterisation.json")).unwrap())
            .unwrap();
    let consts = json["chosen"]["constants"].as_array().unwrap();
    let b = consts.iter().find(|c| c["name"] == "b").unwrap();
    assert_eq!(b["value"], 0.0);
    assert!(b["fixed"].as_str().unwrap().contains("diameter_sd"));
    assert!(b["standard_error"].is_null());
    for f in [
        "residuals.csv",
        "saltation_flux.f90",
        "saltation_flux.c",
        "saltation_flux.h",
        "saltation_flux.py",
    ] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    let residuals = std::fs::read_to_string(out.join("residuals.csv")).unwrap();
    assert_eq!(residuals.lines().count(), 1 + 24);
    assert!(residuals.starts_with(
        "bed,case,line,mean_diameter_m,diameter_sd_m,cohesion_energy_J,u_star_m_s,Q_kg_m_s"
    ));
}
