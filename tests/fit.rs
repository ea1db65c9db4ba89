//! Fits of the mass-flux laws to sweep tables: exact recovery without noise,
//! recovery within two standard errors with seeded noise, argmin against the
//! closed form, fitted misfit never above the published constants', the
//! quadratic-versus-cubic choice, the outputs, and clear errors for malformed
//! tables.

use approx::assert_relative_eq;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use saltation::fit::{
    closed_form, coefficients_csv, coefficients_json, fit_law, fit_table, fit_table_with,
    parse_table, read_table, FitError, FitLaw, FitOptions, FitReport, KeyValue, Observations,
    ThresholdRule, ThresholdSource,
};
use saltation::models::FluxConditions;

const HEADER: &str = "case,forcing.u_star,bed.mean_diameter,bed.diameter_sd,bed.cohesion_energy,\
Q_kg_m_s,Q_sd_kg_m_s,u_star_eq_m_s,u_star_eq_sd_m_s,mass_aloft_kg_m2,z50_m,z95_m,\
near_bed_speed_m_s,wall_time_s,steady,model,version,seed";

const U_STARS: [f64; 11] = [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8];

/// The S1 bed: ⟨d⟩ = 200 µm, uniform, loose, with u*,eq(0.4) = 0.175 m s⁻¹.
fn s1_conditions() -> FluxConditions {
    FluxConditions {
        u_star_it: 0.175,
        diameter: 200e-6,
        air_density: 1.34,
        gravity: 9.81,
    }
}

/// u*,eq of the S1-like bed: 0.175 at u* = 0.4, falling slightly with u*.
fn u_star_eq(u: f64) -> f64 {
    0.175 - 0.02 * (u - 0.4)
}

/// One table row; `q_sd` empty when `None`.
fn row(case: &str, u: f64, d: f64, sd_d: f64, q: f64, q_sd: f64) -> String {
    format!(
        "{case},{u},{d},{sd_d},0,{q},{q_sd},{},0.001,0.0123,0.011,0.05,1.2,345.6,true,column,0.1.0-test,7",
        u_star_eq(u)
    )
}

/// A one-bed table of Q = `f(u*)` exactly, with Q_sd = 5 % of Q.
fn exact_table(f: impl Fn(f64) -> f64) -> String {
    let mut t = String::from(HEADER);
    for (i, u) in U_STARS.iter().enumerate() {
        let q = f(*u);
        t.push('\n');
        t.push_str(&row(
            &format!("c{i}"),
            *u,
            200e-6,
            0.0,
            q,
            0.05 * q.abs().max(1e-6),
        ));
    }
    t.push('\n');
    t
}

fn fit_text(text: &str) -> FitReport {
    let table = parse_table(text, "synthetic.csv").unwrap();
    fit_table(&table, "synthetic.csv").unwrap()
}

fn values(report: &FitReport, law: FitLaw) -> Vec<f64> {
    report.beds[0]
        .fit(law)
        .unwrap_or_else(|| panic!("{law:?} not fitted"))
        .coefficients
        .iter()
        .map(|c| c.value)
        .collect()
}

fn assert_all_close(got: &[f64], want: &[f64], rel: f64, what: &str) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert!(
            ((g - w) / w).abs() <= rel,
            "{what}: got {got:?}, want {want:?}"
        );
    }
}

#[test]
fn exact_data_recovers_every_law_to_1e_8() {
    let c = s1_conditions();
    let cases: [(FitLaw, Vec<f64>); 7] = [
        (FitLaw::Bagnold, vec![2.1]),
        (FitLaw::PomeroyGray, vec![0.9]),
        (FitLaw::Sorensen, vec![3.1, 1.7, 2.4]),
        (FitLaw::Duran, vec![6.3]),
        // The curve's own threshold (0.21) differs from the table's (0.175):
        // only the joint fit can find it.
        (FitLaw::DuranJoint, vec![6.3, 0.21]),
        (FitLaw::Quadratic, vec![0.094, -0.006]),
        (FitLaw::Cubic, vec![0.11, 0.004]),
    ];
    for (law, truth) in cases {
        let report = fit_text(&exact_table(|u| law.value(&truth, u, &c)));
        let bed = &report.beds[0];
        assert!(bed.weighted);
        assert_eq!(bed.u_star_it_m_s, 0.175);
        assert_all_close(&values(&report, law), &truth, 1e-8, law.name());
        let fit = bed.fit(law).unwrap();
        assert!(
            fit.fitted.rmse_kg_m_s <= 1e-10,
            "{}: rmse {}",
            law.name(),
            fit.fitted.rmse_kg_m_s
        );
        assert!(fit.solver.starts_with("argmin"));
    }
}

/// Data from `law` with `truth`, noise of sd 4 % of Q (given as Q_sd), seeded.
fn noisy_table(law: FitLaw, truth: &[f64], seed: u64) -> String {
    let c = s1_conditions();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut t = String::from(HEADER);
    for (i, u) in U_STARS.iter().enumerate() {
        let q = law.value(truth, *u, &c);
        let sd = 0.04 * q;
        let noisy = q + sd * unit.sample(&mut rng);
        t.push('\n');
        t.push_str(&row(&format!("c{i}"), *u, 200e-6, 0.0, noisy, sd));
    }
    t.push('\n');
    t
}

fn noisy_cases() -> Vec<(FitLaw, Vec<f64>)> {
    vec![
        (FitLaw::Bagnold, vec![2.1]),
        (FitLaw::PomeroyGray, vec![0.9]),
        (FitLaw::Sorensen, vec![3.1, 1.7, 2.4]),
        (FitLaw::Duran, vec![6.3]),
        (FitLaw::DuranJoint, vec![6.3, 0.21]),
        (FitLaw::Quadratic, vec![0.094, -0.006]),
        (FitLaw::Cubic, vec![0.11, 0.004]),
    ]
}

#[test]
fn noisy_data_recovers_every_law_within_two_standard_errors() {
    // One seeded draw (seed 1): every coefficient of every law lies within two
    // of its standard errors of the truth. (A given draw can miss by chance —
    // about 1 in 5 seeds does for one of the 12 coefficients; the coverage test
    // below checks the rate itself.)
    for (law, truth) in noisy_cases() {
        let report = fit_text(&noisy_table(law, &truth, 1));
        let fit = report.beds[0].fit(law).unwrap();
        for (c, t) in fit.coefficients.iter().zip(&truth) {
            let se = c.standard_error.unwrap();
            assert!(se > 0.0 && se.is_finite());
            assert!(
                (c.value - t).abs() <= 2.0 * se,
                "{} {}: {} vs {t} ± {se}",
                law.name(),
                c.spec.name,
                c.value
            );
        }
    }
}

#[test]
fn standard_errors_cover_the_truth_at_the_expected_rate() {
    // Over many seeds P(|t| < 2) of the estimates lie within 2 standard errors:
    // 0.919-0.927 for 8-10 degrees of freedom (s² is estimated). Measured over
    // 1000 seeds: 0.912 (joint Durán) to 0.930. Sørensen's three coefficients
    // are strongly correlated, so they count as about one: hence the band.
    let seeds = 300;
    for (law, truth) in noisy_cases() {
        let mut inside = 0;
        let mut total = 0;
        for seed in 0..seeds {
            let report = fit_text(&noisy_table(law, &truth, seed));
            let fit = report.beds[0].fit(law).unwrap();
            for (c, t) in fit.coefficients.iter().zip(&truth) {
                total += 1;
                if (c.value - t).abs() <= 2.0 * c.standard_error.unwrap() {
                    inside += 1;
                }
            }
        }
        let rate = inside as f64 / total as f64;
        assert!(
            (0.87..=0.97).contains(&rate),
            "{}: coverage {rate}",
            law.name()
        );
    }
}

#[test]
fn argmin_agrees_with_the_closed_form() {
    let c = s1_conditions();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let u: Vec<f64> = U_STARS.to_vec();
    let q: Vec<f64> = u
        .iter()
        .map(|u| 0.09 * u * u - 0.005 + 0.002 * unit.sample(&mut rng))
        .collect();
    let sd: Vec<f64> = u.iter().map(|u| 0.001 + 0.004 * u).collect();
    for obs in [
        Observations::unweighted(u.clone(), q.clone()),
        Observations::with_sd(u.clone(), q.clone(), &sd),
    ] {
        for law in FitLaw::ALL.into_iter().filter(|l| l.is_linear()) {
            let exact = closed_form(law, &c, &obs).unwrap();
            let fit = fit_law(law, &c, false, &obs).unwrap();
            let got: Vec<f64> = fit.coefficients.iter().map(|c| c.value).collect();
            assert_all_close(&got, &exact, 1e-9, law.name());
        }
        // The joint Durán law is a u*² + b with a = C (ρ/g) u*,it and
        // b = −C (ρ/g) u*,it³ while u*,it stays below every u*: its optimum is the
        // quadratic's, transformed.
        let quad = closed_form(FitLaw::Quadratic, &c, &obs).unwrap();
        let (a, b) = (quad[0], quad[1]);
        assert!(b < 0.0);
        let u_it = (-b / a).sqrt();
        let c_duran = a / (c.density_over_gravity() * u_it);
        let joint = fit_law(FitLaw::DuranJoint, &c, false, &obs).unwrap();
        assert_all_close(
            &[joint.coefficients[0].value, joint.coefficients[1].value],
            &[c_duran, u_it],
            1e-7,
            "duran_joint",
        );
        assert!(joint.solver.starts_with("argmin"));
        assert_eq!(joint.u_star_it_m_s, Some(joint.coefficients[1].value));
    }
}

#[test]
fn joint_fit_without_a_finite_optimum_is_reported_not_fatal() {
    // Q like a u*² + b with b > 0 has no Durán optimum with u*,it > 0: the
    // solvers drift towards u*,it -> 0, C -> infinity and are stopped.
    let report = fit_text(&exact_table(|u| 0.09 * u * u + 0.01));
    let bed = &report.beds[0];
    assert!(bed.fit(FitLaw::DuranJoint).is_none());
    assert_eq!(bed.failures.len(), 1);
    assert_eq!(bed.failures[0].law, FitLaw::DuranJoint);
    assert!(bed.fit(FitLaw::Quadratic).is_some());
    assert!(coefficients_csv(&report).contains("duran_joint:"));
}

/// A sample table in the shape of the reference study: S1 (200 µm, u* 0.3-0.8,
/// weighted), S2 (300 µm, unweighted: one run has Q_sd = 0), S3 (σ_d = 100 µm,
/// no row at u* = 0.4: u*,it interpolated).
const SAMPLE: &str = "\
case,forcing.u_star,bed.mean_diameter,bed.diameter_sd,bed.cohesion_energy,Q_kg_m_s,Q_sd_kg_m_s,u_star_eq_m_s,u_star_eq_sd_m_s,mass_aloft_kg_m2,z50_m,wall_time_s,steady,model,version,seed
s1-30,0.30,0.0002,0,0,0.0021,0.0004,0.181,0.004,0.0011,0.012,301.5,true,column,0.1.0,1
s1-40,0.40,0.0002,0,0,0.0089,0.0007,0.175,0.003,0.0031,0.013,322.0,true,column,0.1.0,1
s1-50,0.50,0.0002,0,0,0.0178,0.0011,0.172,0.003,0.0052,0.015,340.2,true,column,0.1.0,1
s1-60,0.60,0.0002,0,0,0.0279,0.0016,0.170,0.004,0.0070,0.016,351.9,true,column,0.1.0,1
s1-70,0.70,0.0002,0,0,0.0402,0.0021,0.168,0.004,0.0091,0.018,362.3,true,column,0.1.0,1
s1-80,0.80,0.0002,0,0,0.0541,0.0030,0.166,0.005,0.0112,0.019,377.8,true,column,0.1.0,1
s2-40,0.40,0.0003,0,0,0.0072,0.0000,0.201,0.004,0.0029,0.014,330.1,true,column,0.1.0,1
s2-50,0.50,0.0003,0,0,0.0169,0.0012,0.197,0.003,0.0055,0.016,344.4,true,column,0.1.0,1
s2-60,0.60,0.0003,0,0,0.0283,0.0017,0.194,0.004,0.0077,0.017,356.0,true,column,0.1.0,1
s2-70,0.70,0.0003,0,0,0.0417,0.0024,0.192,0.004,0.0098,0.019,366.7,true,column,0.1.0,1
s2-80,0.80,0.0003,0,0,0.0575,0.0033,0.190,0.005,0.0120,0.020,380.9,true,column,0.1.0,1
s3-35,0.35,0.0002,0.0001,0,0.0048,0.0006,0.170,0.004,0.0020,0.012,310.0,true,column,0.1.0,1
s3-45,0.45,0.0002,0.0001,0,0.0126,0.0009,0.166,0.003,0.0041,0.014,333.3,true,column,0.1.0,1
s3-55,0.55,0.0002,0.0001,0,0.0215,0.0013,0.163,0.004,0.0062,0.015,345.5,true,column,0.1.0,1
s3-65,0.65,0.0002,0.0001,0,0.0330,0.0019,0.161,0.004,0.0083,0.017,357.1,true,column,0.1.0,1
s3-75,0.75,0.0002,0.0001,0,0.0468,0.0026,0.159,0.005,0.0104,0.018,371.2,true,column,0.1.0,1
";

#[test]
fn sample_table_beds_thresholds_and_weights() {
    let report = fit_text(SAMPLE);
    assert_eq!(
        report.key_columns,
        [
            "bed.mean_diameter",
            "bed.diameter_sd",
            "bed.cohesion_energy"
        ]
    );
    assert_eq!(report.beds.len(), 3);
    let s1 = &report.beds[0];
    assert_eq!(s1.points, 6);
    assert!(s1.weighted);
    assert_eq!(s1.u_star_it_m_s, 0.175);
    assert_eq!(s1.u_star_it_source, ThresholdSource::Row);
    assert_eq!(
        s1.key[0],
        ("bed.mean_diameter".to_string(), KeyValue::Number(0.0002))
    );
    assert_eq!(s1.model.as_deref(), Some("column"));
    assert_eq!(s1.version.as_deref(), Some("0.1.0"));
    let s2 = &report.beds[1];
    assert!(
        !s2.weighted,
        "one run with Q_sd = 0 makes the bed unweighted"
    );
    let s3 = &report.beds[2];
    assert_eq!(
        s3.u_star_it_source,
        ThresholdSource::Interpolated {
            below: 0.35,
            above: 0.45
        }
    );
    assert_relative_eq!(s3.u_star_it_m_s, 0.168, max_relative = 1e-12);
    // Bagnold's published C follows the size spread.
    assert_eq!(
        s1.fit(FitLaw::Bagnold).unwrap().coefficients[0].literature,
        Some(1.5)
    );
    assert_eq!(
        s3.fit(FitLaw::Bagnold).unwrap().coefficients[0].literature,
        Some(2.8)
    );
    assert!(s1.failures.is_empty() && s2.failures.is_empty() && s3.failures.is_empty());
}

#[test]
fn fitted_curves_are_never_worse_than_the_published_constants() {
    let text = SAMPLE.to_string();
    let report = fit_text(&text);
    for bed in &report.beds {
        for fit in &bed.fits {
            let Some(lit) = fit.literature else { continue };
            // The fit minimises the weighted RMSE; on an unweighted bed that is the RMSE.
            assert!(
                fit.fitted.weighted_rmse_kg_m_s <= lit.weighted_rmse_kg_m_s * (1.0 + 1e-12),
                "{} [{}]: {} > {}",
                fit.law.name(),
                bed.describe(),
                fit.fitted.weighted_rmse_kg_m_s,
                lit.weighted_rmse_kg_m_s
            );
            if !bed.weighted {
                assert!(fit.fitted.rmse_kg_m_s <= lit.rmse_kg_m_s * (1.0 + 1e-12));
            }
        }
    }
    // And with no Q_sd column at all, the plain RMSE for every bed.
    let unweighted: String = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!("{},{}\n", f[..6].join(","), f[7..].join(","))
        })
        .collect();
    let report = fit_text(&unweighted);
    for bed in &report.beds {
        assert!(!bed.weighted);
        for fit in &bed.fits {
            if let Some(lit) = fit.literature {
                assert!(
                    fit.fitted.rmse_kg_m_s <= lit.rmse_kg_m_s * (1.0 + 1e-12),
                    "{}",
                    fit.law.name()
                );
            }
        }
    }
}

#[test]
fn quadratic_versus_cubic_picks_the_generating_form() {
    for (law, truth) in [
        (FitLaw::Quadratic, [0.094, -0.006]),
        (FitLaw::Cubic, [0.11, 0.002]),
    ] {
        for seed in 0..5 {
            let report = fit_text(&noisy_table(law, &truth, 100 + seed));
            let cmp = report.beds[0].power_comparison.unwrap();
            assert_eq!(cmp.preferred, law, "seed {seed}: {cmp:?}");
            let other = if law == FitLaw::Quadratic {
                cmp.cubic
            } else {
                cmp.quadratic
            };
            let own = if law == FitLaw::Quadratic {
                cmp.quadratic
            } else {
                cmp.cubic
            };
            assert!(own.weighted_rmse_kg_m_s < other.weighted_rmse_kg_m_s);
        }
    }
}

#[test]
fn fluid_columns_are_used_when_present() {
    // ρ = 1.1, g = 9.7 in the table: recovering C exactly needs both.
    let c = FluxConditions {
        u_star_it: 0.175,
        diameter: 250e-6,
        air_density: 1.1,
        gravity: 9.7,
    };
    let mut t = String::from(
        "case,forcing.u_star,fluid.density,fluid.gravity,bed.mean_diameter,Q_kg_m_s,u_star_eq_m_s",
    );
    for u in U_STARS {
        t.push_str(&format!(
            "\nc,{u},1.1,9.7,0.00025,{},{}",
            FitLaw::Bagnold.value(&[1.9], u, &c),
            u_star_eq(u)
        ));
    }
    let report = fit_text(&t);
    let bed = &report.beds[0];
    assert_eq!((bed.air_density_kg_m3, bed.gravity_m_s2), (1.1, 9.7));
    assert!(!bed.weighted);
    assert_all_close(&values(&report, FitLaw::Bagnold), &[1.9], 1e-10, "bagnold");
    assert_eq!(bed.model, None);
}

#[test]
fn outputs_carry_units_keys_and_provenance() {
    let text = SAMPLE.to_string();
    let report = fit_text(&text);
    let csv = coefficients_csv(&report);
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .unwrap()
        .iter()
        .map(str::to_string)
        .collect();
    for col in [
        "bed.mean_diameter",
        "bed.diameter_sd",
        "u_star_it_m_s",
        "bagnold_C",
        "bagnold_C_se",
        "pomeroy_gray_C_m_s",
        "pomeroy_gray_C_se_m_s",
        "sorensen_alpha",
        "sorensen_gamma_se",
        "duran_C",
        "duran_joint_u_star_it_m_s",
        "duran_joint_u_star_it_se_m_s",
        "quadratic_a_kg_s_m3",
        "quadratic_b_kg_m_s",
        "cubic_a_kg_s2_m4",
        "bagnold_rmse_kg_m_s",
        "bagnold_literature_rmse_kg_m_s",
        "cubic_weighted_rmse_kg_m_s",
        "preferred_power_law",
        "model",
        "version",
        "source",
    ] {
        assert!(
            header.iter().any(|h| h == col),
            "missing {col} in {header:?}"
        );
    }
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3);
    let get =
        |r: &csv::StringRecord, c: &str| r[header.iter().position(|h| h == c).unwrap()].to_string();
    assert_eq!(
        get(&rows[0], "bed.mean_diameter").parse::<f64>().unwrap(),
        0.0002
    );
    assert_eq!(get(&rows[0], "source"), "synthetic.csv");
    assert_eq!(get(&rows[0], "model"), "column");
    assert_eq!(get(&rows[0], "version"), "0.1.0");
    let c: f64 = get(&rows[0], "bagnold_C").parse().unwrap();
    assert_eq!(
        c,
        report.beds[0].fit(FitLaw::Bagnold).unwrap().coefficients[0].value
    );

    let json: serde_json::Value = serde_json::from_str(&coefficients_json(&report)).unwrap();
    assert_eq!(json["source"], "synthetic.csv");
    let bed = &json["beds"][2];
    assert_eq!(bed["key"]["bed.diameter_sd"], 0.0001);
    assert_eq!(bed["u_star_it_source"]["kind"], "interpolated");
    assert_eq!(bed["provenance"]["model"], "column");
    let duran = &bed["fits"]["duran"];
    assert_eq!(duran["coefficients"][0]["name"], "C");
    assert!(duran["coefficients"][0]["value"].as_f64().unwrap() > 0.0);
    assert!(duran["coefficients"][0]["standard_error"].as_f64().unwrap() > 0.0);
    assert!(duran["fitted"]["rmse_kg_m_s"].as_f64().is_some());
    assert_eq!(
        bed["fits"]["pomeroy_gray"]["coefficients"][0]["unit"],
        "m_s"
    );
}

#[test]
fn read_table_reads_a_file_and_names_it_in_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("table.csv");
    std::fs::write(&path, exact_table(|u| 0.09 * u * u - 0.005)).unwrap();
    let table = read_table(&path).unwrap();
    assert_eq!(table.rows.len(), U_STARS.len());
    assert_eq!(table.rows[0].line, 2);
    assert_eq!(table.rows[0].case.as_deref(), Some("c0"));
    let e = read_table(&dir.path().join("absent.csv")).unwrap_err();
    assert!(matches!(e, FitError::Io { .. }));
    assert!(e.to_string().contains("absent.csv"), "{e}");
}

/// Parse `text` as `bad.csv` and return the error (fitting too, if parsing passes).
fn error_of(text: &str) -> FitError {
    match parse_table(text, "bad.csv") {
        Err(e) => e,
        Ok(t) => fit_table(&t, "bad.csv").expect_err("a malformed table was accepted"),
    }
}

/// The message as the binary prints it: the error and its causes, each once.
fn chain(e: &FitError) -> String {
    let mut s = e.to_string();
    let mut cause = std::error::Error::source(e);
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

fn assert_one_line(e: &FitError, parts: &[&str]) {
    let s = chain(e);
    assert!(!s.contains('\n'), "not one line: {s}");
    assert!(s.starts_with("bad.csv: "), "{s}");
    for p in parts {
        assert!(s.contains(p), "{s:?} lacks {p:?}");
    }
}

#[test]
fn missing_column_is_named() {
    let text = exact_table(|u| u * u).replace("Q_kg_m_s,", "flux,");
    let e = error_of(&text);
    assert!(matches!(e, FitError::MissingColumn { .. }), "{e:?}");
    assert_one_line(&e, &["missing column", "\"Q_kg_m_s\""]);
    let text = exact_table(|u| u * u).replace("bed.mean_diameter", "bed.size");
    assert_one_line(&error_of(&text), &["\"bed.mean_diameter\"", "Bagnold"]);
}

#[test]
fn nan_is_named_with_line_and_column() {
    let mut lines: Vec<String> = exact_table(|u| u * u).lines().map(str::to_string).collect();
    lines[4] = lines[4].replacen(&format!(",{},", 0.45 * 0.45), ",NaN,", 1);
    let e = error_of(&lines.join("\n"));
    assert!(matches!(e, FitError::NonFinite { line: 5, .. }), "{e:?}");
    assert_one_line(
        &e,
        &["line 5", "column \"Q_kg_m_s\"", "\"NaN\"", "not finite"],
    );
}

#[test]
fn empty_tables_are_rejected() {
    let e = error_of("");
    assert!(matches!(e, FitError::Empty { .. }), "{e:?}");
    assert_one_line(&e, &["empty table", "no header"]);
    let e = error_of(&format!("{HEADER}\n"));
    assert!(matches!(e, FitError::Empty { .. }), "{e:?}");
    assert_one_line(&e, &["empty table", "no data rows"]);
}

#[test]
fn non_numeric_values_are_named() {
    let mut lines: Vec<String> = exact_table(|u| u * u).lines().map(str::to_string).collect();
    lines[3] = lines[3].replacen(",0.4,", ",fast,", 1);
    let e = error_of(&lines.join("\n"));
    assert!(matches!(e, FitError::NotANumber { line: 4, .. }), "{e:?}");
    assert_one_line(
        &e,
        &[
            "line 4",
            "column \"forcing.u_star\"",
            "\"fast\"",
            "not a number",
        ],
    );
    // An empty numeric field.
    let mut lines: Vec<String> = exact_table(|u| u * u).lines().map(str::to_string).collect();
    let f: Vec<&str> = lines[2].split(',').collect();
    let mut f: Vec<String> = f.iter().map(|s| s.to_string()).collect();
    f[7] = String::new(); // u_star_eq_m_s
    lines[2] = f.join(",");
    assert_one_line(
        &error_of(&lines.join("\n")),
        &["line 3", "\"u_star_eq_m_s\"", "an empty field"],
    );
}

#[test]
fn ignored_columns_may_hold_anything() {
    let text = exact_table(|u| 0.09 * u * u - 0.005).replace(",345.6,true,", ",n/a,maybe,");
    let report = fit_text(&text);
    assert_eq!(report.beds.len(), 1);
}

#[test]
fn other_malformed_tables() {
    // u* out of range.
    let text = exact_table(|u| u * u).replacen(",0.3,", ",-0.3,", 1);
    assert_one_line(
        &error_of(&text),
        &["line 2", "\"forcing.u_star\"", "out of range", "> 0"],
    );
    // A row with a missing field.
    let mut text = exact_table(|u| u * u);
    text.push_str("short,0.5,0.0002\n");
    let e = error_of(&text);
    assert!(matches!(e, FitError::Csv { line: 13, .. }), "{e:?}");
    assert_one_line(&e, &["line 13", "malformed CSV", "3 field(s)"]);
    // A duplicated column.
    let text = exact_table(|u| u * u).replacen("z50_m", "z95_m", 1);
    assert_one_line(&error_of(&text), &["\"z95_m\"", "more than once"]);
    // NaN in a bed key.
    let text = exact_table(|u| u * u).replacen(",0.0002,", ",nan,", 1);
    assert_one_line(
        &error_of(&text),
        &["line 2", "\"bed.mean_diameter\"", "not finite"],
    );
}

#[test]
fn too_few_points_for_a_law() {
    // Two distinct u* (one of them twice): fine for Bagnold and the polynomials,
    // too few for Sørensen's three coefficients. The table is fitted with what
    // is there; Sørensen is reported not fitted, naming the bed and its rows.
    let mut t = String::from(HEADER);
    for (u, q) in [(0.4, 0.009), (0.4, 0.0092), (0.6, 0.028)] {
        t.push('\n');
        t.push_str(&row("c", u, 200e-6, 0.0, q, 0.001));
    }
    let table = parse_table(&t, "bad.csv").unwrap();
    let report = fit_table(&table, "bad.csv").expect("fitted with what is there");
    let bed = &report.beds[0];
    assert!(bed.fits.iter().any(|f| f.law == FitLaw::Bagnold));
    let failure = bed
        .failures
        .iter()
        .find(|f| f.law == FitLaw::Sorensen)
        .expect("Sørensen cannot be fitted to two u*");
    for part in [
        "2 point(s)",
        "3 coefficient(s)",
        "bed [bed.mean_diameter=0.0002",
        "line(s) 2, 3, 4",
    ] {
        assert!(
            failure.reason.contains(part),
            "{:?} lacks {part:?}",
            failure.reason
        );
    }
    assert!(!bed.fits.iter().any(|f| f.law == FitLaw::Sorensen));
}

#[test]
fn an_all_zero_flux_is_not_presented_as_a_fit() {
    let report = fit_table(
        &parse_table(&exact_table(|_| 0.0), "zero.csv").unwrap(),
        "zero.csv",
    )
    .unwrap();
    let bed = &report.beds[0];
    assert!(bed.fits.is_empty(), "{:?}", bed.fits);
    assert_eq!(bed.failures.len(), FitLaw::ALL.len());
    for f in &bed.failures {
        assert!(
            f.reason.contains("every Q of this bed is 0"),
            "{}",
            f.reason
        );
    }
}

#[test]
fn an_absurd_flux_is_refused_by_value_not_blamed_on_the_design() {
    let e = error_of(&exact_table(|u| if u == 0.5 { 1e300 } else { 0.1 * u * u }));
    assert!(matches!(e, FitError::OutOfRange { .. }), "{e:?}");
    assert_one_line(&e, &["Q_kg_m_s", "1e300", "1e3 kg m-1 s-1"]);
    assert!(!chain(&e).contains("singular"), "{e}");
}

#[test]
fn threshold_that_cannot_be_determined() {
    let mut t = String::from(HEADER);
    for u in [0.5, 0.6, 0.7, 0.8] {
        t.push('\n');
        t.push_str(&row("c", u, 200e-6, 0.0, 0.09 * u * u - 0.005, 0.001));
    }
    let e = error_of(&t);
    assert!(matches!(e, FitError::Threshold { .. }), "{e:?}");
    assert_one_line(
        &e,
        &[
            "cannot determine u*,it",
            "0.4",
            "[0.5, 0.8]",
            "--threshold nearest",
        ],
    );
}

/// `--threshold nearest` takes a bed's u*,eq at the u* nearest 0.4 when its
/// rows neither hold nor bracket 0.4 (from below and from above), says so
/// in the bed's source, and changes nothing for a bed they do.
#[test]
fn threshold_nearest_reads_a_partial_bed_and_leaves_full_ones_alone() {
    let nearest = FitOptions {
        threshold: ThresholdRule::Nearest,
        ..FitOptions::default()
    };
    for (u_stars, expect) in [(&[0.8, 0.5, 0.6][..], 0.5), (&[0.25, 0.3][..], 0.3)] {
        let mut t = String::from(HEADER);
        for u in u_stars {
            t.push('\n');
            t.push_str(&row("c", *u, 200e-6, 0.0, 0.09 * u * u - 0.005, 0.001));
        }
        let table = parse_table(&t, "partial.csv").unwrap();
        let bed = &fit_table_with(&table, "partial.csv", nearest).unwrap().beds[0];
        assert_eq!(
            bed.u_star_it_source,
            ThresholdSource::Nearest { u_star: expect }
        );
        assert_eq!(bed.u_star_it_m_s, u_star_eq(expect));
        assert_eq!(bed.u_star_it_source.label(), "nearest");
        let json = coefficients_json(&fit_table_with(&table, "partial.csv", nearest).unwrap());
        assert!(json.contains("\"kind\": \"nearest\""), "{json}");
    }
    let table = parse_table(SAMPLE, "synthetic.csv").unwrap();
    assert_eq!(
        fit_table_with(&table, "synthetic.csv", nearest).unwrap(),
        fit_table(&table, "synthetic.csv").unwrap()
    );
    assert_eq!(
        "nearest".parse::<ThresholdRule>(),
        Ok(ThresholdRule::Nearest)
    );
    let e = "closest".parse::<ThresholdRule>().unwrap_err();
    assert!(
        e.contains("\"closest\"") && e.contains("reference") && e.contains("nearest"),
        "{e}"
    );
}

#[test]
fn empty_q_sd_means_unweighted() {
    let mut lines: Vec<String> = exact_table(|u| 0.09 * u * u - 0.005)
        .lines()
        .map(str::to_string)
        .collect();
    let mut f: Vec<String> = lines[3].split(',').map(str::to_string).collect();
    f[6] = String::new(); // Q_sd_kg_m_s
    lines[3] = f.join(",");
    let report = fit_text(&lines.join("\n"));
    assert!(!report.beds[0].weighted);
    assert_all_close(
        &values(&report, FitLaw::Quadratic),
        &[0.09, -0.005],
        1e-8,
        "quadratic",
    );
}

#[test]
fn garbage_tables_give_errors_not_panics() {
    // Random fields from a pool of awkward values in every column, seeded:
    // parsing and fitting must return, Ok or Err, without panicking, and every
    // error is one line naming the file.
    use rand::seq::IndexedRandom;
    let pool = [
        "",
        "nan",
        "-inf",
        "-1",
        "0",
        "1e308",
        "1e-320",
        "abc",
        "0.4",
        "0.5",
        "0.0002",
        "\"q,uoted\"",
        "é",
    ];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let columns = HEADER.split(',').count();
    for _ in 0..300 {
        let mut t = String::from(HEADER);
        for _ in 0..(1 + rand::Rng::random_range(&mut rng, 0..6)) {
            let f: Vec<&str> = (0..columns)
                .map(|_| *pool.choose(&mut rng).unwrap())
                .collect();
            t.push('\n');
            t.push_str(&f.join(","));
        }
        let e = match parse_table(&t, "bad.csv") {
            Err(e) => Some(e),
            Ok(table) => fit_table(&table, "bad.csv").err(),
        };
        if let Some(e) = e {
            assert_one_line(&e, &[]);
        }
    }
    // Valid shape, absurd magnitudes.
    for q in ["1e308", "1e-320", "0"] {
        let mut t = String::from(HEADER);
        for u in U_STARS {
            t.push('\n');
            t.push_str(&row("c", u, 200e-6, 0.0, q.parse().unwrap(), 1e-300));
        }
        if let Ok(table) = parse_table(&t, "bad.csv") {
            if let Err(e) = fit_table(&table, "bad.csv") {
                assert_one_line(&e, &[]);
            }
        }
    }
}

/// `exact_table` with a `turbulence` column at the end: `on(u*)` per row.
fn table_with_turbulence(on: impl Fn(f64) -> bool) -> String {
    let mut lines: Vec<String> = exact_table(|u| 0.09 * u * u - 0.005)
        .lines()
        .map(str::to_string)
        .collect();
    lines[0].push_str(",turbulence");
    for (l, u) in lines[1..].iter_mut().zip(U_STARS) {
        l.push_str(if on(u) { ",true" } else { ",false" });
    }
    lines.join("\n") + "\n"
}

#[test]
fn a_bed_that_mixes_turbulence_on_and_off_is_refused_unless_allowed() {
    // What `flow.turbulence = "auto"` wrote before a sweep resolved it once:
    // off below u* = 0.5, on above, in one bed.
    let text = table_with_turbulence(|u| u >= 0.5);
    let e = error_of(&text);
    assert!(matches!(e, FitError::Mixed { .. }), "{e:?}");
    assert_one_line(
        &e,
        &[
            "bed [bed.mean_diameter=0.0002",
            "mixes turbulence",
            "false (line(s) 2, 3, 4, 5)",
            "true (line(s) 6, 7, 8, 9, 10, 11, ...)",
            "--allow-mixed",
        ],
    );
    let table = parse_table(&text, "mixed.csv").unwrap();
    let report = fit_table_with(
        &table,
        "mixed.csv",
        FitOptions {
            allow_mixed: true,
            ..FitOptions::default()
        },
    )
    .unwrap();
    assert_eq!(report.beds[0].turbulence.as_deref(), Some("false;true"));
    assert!(coefficients_json(&report).contains("\"turbulence\": \"false;true\""));
    // One value in the bed is no mixture; it is carried as provenance, last
    // in the CSV.
    let report = fit_text(&table_with_turbulence(|_| true));
    assert_eq!(report.beds[0].turbulence.as_deref(), Some("true"));
    let csv = coefficients_csv(&report);
    let mut lines = csv.lines();
    assert!(
        lines.next().unwrap().ends_with(",source,turbulence"),
        "{csv}"
    );
    assert!(
        lines.next().unwrap().ends_with(",synthetic.csv,true"),
        "{csv}"
    );
    // A table without the column (written before it existed) reads as before,
    // and its coefficients are written as before: no turbulence anywhere.
    let report = fit_text(&exact_table(|u| 0.09 * u * u - 0.005));
    assert_eq!(report.beds[0].turbulence, None);
    assert!(coefficients_csv(&report)
        .lines()
        .next()
        .unwrap()
        .ends_with(",source"));
    assert!(!coefficients_json(&report).contains("turbulence"));
}

#[test]
fn a_bed_that_mixes_models_is_refused_but_beds_may_differ() {
    let mut lines: Vec<String> = exact_table(|u| 0.09 * u * u - 0.005)
        .lines()
        .map(str::to_string)
        .collect();
    lines[11] = lines[11].replace(",column,", ",les,");
    let e = error_of(&lines.join("\n"));
    assert_one_line(
        &e,
        &["mixes model", "column (line(s) 2, 3", "les (line(s) 12)"],
    );
    // Two beds, each of one turbulence: nothing mixed within a bed.
    let mut t = String::from(HEADER) + ",turbulence";
    for (d, on) in [(200e-6, "false"), (100e-6, "true")] {
        for u in U_STARS {
            t.push('\n');
            t.push_str(&row("c", u, d, 0.0, 0.09 * u * u - 0.005, 0.001));
            t.push(',');
            t.push_str(on);
        }
    }
    let report = fit_text(&t);
    assert_eq!(report.beds.len(), 2);
    assert_eq!(report.beds[1].turbulence.as_deref(), Some("true"));
}

#[test]
fn a_turbulence_that_is_not_a_boolean_is_named() {
    let text = table_with_turbulence(|_| true).replacen(",true\n", ",maybe\n", 1);
    let e = error_of(&text);
    assert!(matches!(e, FitError::NotABoolean { line: 2, .. }), "{e:?}");
    assert_one_line(
        &e,
        &[
            "line 2",
            "column \"turbulence\"",
            "\"maybe\"",
            "true or false",
        ],
    );
}

/// Two tables fitted together are the one table they were cut from: the
/// shipped column table split between two directories (the second with two
/// key columns swapped) fits to the same bits, its case ids carry their
/// directory's name, and the same case given twice or tables of different
/// keys are refused in one line.
#[test]
fn tables_read_together_fit_as_the_table_they_were_cut_from() {
    use saltation::fit::read_tables;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let whole_path = root.join("data/column-sweep/table.csv");
    let text = std::fs::read_to_string(&whole_path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let rows: Vec<&str> = lines.collect();
    let swap = |line: &str| {
        // bed.diameter_sd and bed.cohesion_energy trade places (no field of
        // this table is quoted).
        let mut f: Vec<&str> = line.split(',').collect();
        f.swap(3, 4);
        f.join(",") + "\n"
    };
    assert!(header.split(',').nth(3) == Some("bed.diameter_sd"));
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("first"), dir.path().join("second"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let cut = 20; // inside the fourth bed: a bed may span both tables
    let mut first = format!("{header}\n");
    rows[..cut]
        .iter()
        .for_each(|r| first.push_str(&format!("{r}\n")));
    let mut second = swap(header);
    rows[cut..].iter().for_each(|r| second.push_str(&swap(r)));
    std::fs::write(a.join("table.csv"), first).unwrap();
    std::fs::write(b.join("table.csv"), second).unwrap();
    let paths = [a.join("table.csv"), b.join("table.csv")];

    let joined = read_tables(&paths).unwrap();
    let whole = read_table(&whole_path).unwrap();
    assert_eq!(joined.key_columns, whole.key_columns);
    assert_eq!(joined.rows.len(), whole.rows.len());
    assert_eq!(joined.rows[0].case.as_deref(), Some("first/c0000"));
    assert_eq!(
        joined.rows[cut].case.as_deref(),
        Some(format!("second/c{cut:04}").as_str())
    );
    for (j, w) in joined.rows.iter().zip(&whole.rows) {
        assert_eq!((&j.key, j.u_star, j.q), (&w.key, w.u_star, w.q));
    }
    let fj = fit_table(&joined, "joined").unwrap();
    let fw = fit_table(&whole, "joined").unwrap();
    assert_eq!(fj.beds.len(), 9);
    assert_eq!(format!("{:?}", fj.beds), format!("{:?}", fw.beds));

    let twice = read_tables(&[paths[0].clone(), paths[0].clone()]).unwrap_err();
    assert!(matches!(twice, FitError::DuplicateCase { .. }), "{twice}");
    assert!(twice.to_string().contains("first/c0000"), "{twice}");
    assert_eq!(twice.to_string().lines().count(), 1);

    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    let dropped: String = text
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(4); // no bed.cohesion_energy column
            f.join(",") + "\n"
        })
        .collect();
    std::fs::write(other.join("table.csv"), dropped).unwrap();
    let keys = read_tables(&[paths[0].clone(), other.join("table.csv")]).unwrap_err();
    assert!(matches!(keys, FitError::KeysDiffer { .. }), "{keys}");
    assert!(keys.to_string().contains("bed.cohesion_energy"), "{keys}");
}
