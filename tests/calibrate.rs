//! `saltation calibrate`: the column calibrated against an LES table. The end
//! to end test calibrates against a table the column itself wrote at a known
//! value of the key (relabelled as LES), so the calibration must recover that
//! value exactly with zero error, and must not when the key does nothing.

use saltation::calibrate::{self, search::SearchSettings, Role, SweepRunner};
use saltation::fit::{parse_table, Table};
use saltation::sweep::Sweep;
use std::path::Path;

/// Three cheap column cases that feel the stochastic turbulence: two uniform
/// beds (trained) and one with a size spread (held back).
const SWEEP: &str = r#"
set = ["run.window=0.5", "run.duration=1", "numerics.parcel_mass=2e-3", "numerics.dt=4e-3", "flow.turbulence=on"]
seed = 3
[[beds]]
"forcing.u_star" = 0.4
[[beds]]
"forcing.u_star" = 0.5
[[beds]]
"forcing.u_star" = 0.45
"bed.diameter_sd" = 50e-6
"#;

fn runner(dir: &Path, out: &str) -> SweepRunner {
    SweepRunner {
        text: SWEEP.to_string(),
        source: "calibration test sweep".into(),
        dir: dir.to_path_buf(),
        set: vec![],
        key: "flow.turbulence_intensity".into(),
        out: dir.join(out),
        friction: calibrate::Friction::Surface,
    }
}

/// An LES table from column results (the `model` column says les).
fn les_table(sweep: &Sweep, results: &[calibrate::CaseResult], model: &str) -> String {
    let mut text = String::from(
        "case,forcing.u_star,bed.mean_diameter,bed.diameter_sd,bed.cohesion_energy,fluid.density,fluid.gravity,Q_kg_m_s,Q_sd_kg_m_s,u_star_eq_m_s,model\n",
    );
    for (c, r) in sweep.cases.iter().zip(results) {
        text.push_str(&format!(
            "l{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{model}\n",
            c.index,
            c.scene.forcing.u_star,
            c.scene.bed.mean_diameter,
            c.scene.bed.diameter_sd,
            c.scene.bed.cohesion_energy,
            c.scene.fluid.density,
            c.scene.fluid.gravity,
            r.q,
            0.1 * r.q,
            r.u_star_eq
        ));
    }
    text
}

fn settings() -> SearchSettings {
    SearchSettings {
        lower: 0.0,
        upper: 1.0,
        scan_points: 3,
        tolerance: 0.1,
        max_refinements: 2,
    }
}

#[test]
fn calibrating_against_the_columns_own_output_recovers_its_value_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let truth = runner(tmp.path(), "truth");
    let sweep = truth.sweep(None).unwrap();
    let ids: Vec<&str> = sweep.cases.iter().map(|c| c.id.as_str()).collect();
    let at_half = truth.run(0.5, &ids).unwrap();
    let table = parse_table(&les_table(&sweep, &at_half, "les"), "synthetic LES").unwrap();

    let r = runner(tmp.path(), "cal");
    let mut heard = Vec::new();
    let c = calibrate::calibrate(
        &r,
        &table,
        &settings(),
        &calibrate::default_train_filters(),
        &[],
        &mut |e, s| heard.push((e.value, s.objective)),
    )
    .unwrap();
    // 0.5 is a scan point: there the column is its own "LES", bit for bit.
    assert_eq!(c.value, 0.5);
    assert_eq!(c.train.objective, 0.0);
    assert_eq!(c.train.cases, 2);
    let held = c.held_back.expect("the spread bed is held back");
    assert_eq!((held.cases, held.objective), (1, 0.0));
    assert_eq!(
        c.targets.iter().map(|t| t.role).collect::<Vec<_>>(),
        [Role::Train, Role::Train, Role::HeldBack]
    );
    // The intensity matters: at the scene's value (1) the column differs.
    assert_eq!(c.reference_value, Some(1.0));
    let off = c.train_at_reference.unwrap();
    assert!(off.objective > 1e-6, "{off:?}");
    assert_eq!(heard.len(), c.evaluations);
    // The cost: every column run used, once (3 cases at 0.5 and at 1, the
    // two trained ones at each other value).
    let runs = 3 * 2 + 2 * (c.evaluations - 2);
    let sum: f64 = walk(&r.out.join("evaluations"))
        .iter()
        .map(|p| wall_time_of(p))
        .sum();
    assert_eq!(walk(&r.out.join("evaluations")).len(), runs);
    assert!(
        (c.column_runs_wall_time_s - sum).abs() <= 1e-9 * sum,
        "{} vs {sum}",
        c.column_runs_wall_time_s
    );
    assert!(
        c.evaluations >= 3 && c.evaluations <= 5,
        "{}",
        c.evaluations
    );
    calibrate::write(&r.out, &c).unwrap();
    let cases = std::fs::read_to_string(r.out.join("cases.csv")).unwrap();
    assert_eq!(cases.lines().count(), 1 + 3);
    assert!(cases.lines().nth(3).unwrap().contains(",held-back,"));
    let evaluations = std::fs::read_to_string(r.out.join("evaluations.csv")).unwrap();
    assert_eq!(evaluations.lines().count(), 1 + c.evaluations);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.out.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(json["value"], 0.5);
    assert_eq!(json["key"], "flow.turbulence_intensity");

    // A rerun finds every run it needs on disk: same answer, nothing rerun.
    let stamp = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let case_files: Vec<_> = walk(&r.out.join("evaluations"));
    let before: Vec<_> = case_files.iter().map(|p| stamp(p)).collect();
    let again = fit_by_default(&r, &table);
    assert_eq!(again.search, c.search);
    assert_eq!(again.at_value, c.at_value);
    assert_eq!(walk(&r.out.join("evaluations")), case_files);
    assert_eq!(
        case_files.iter().map(|p| stamp(p)).collect::<Vec<_>>(),
        before
    );
}

/// With `Friction::LogLaw` the fit compares the log-law friction velocity
/// (`u_star_eq_log_m_s`) and ignores `u_star_eq_m_s`: against a synthetic
/// LES whose u*,eq,log is the column's own at 0.5 and whose u*,eq is twice
/// it, the fit still finds 0.5 exactly, and says which it compared. A table
/// without the column is refused, naming it.
#[test]
fn a_log_law_calibration_compares_the_log_law_friction_velocity() {
    let tmp = tempfile::tempdir().unwrap();
    let mut truth = runner(tmp.path(), "truth");
    truth.friction = calibrate::Friction::LogLaw;
    let sweep = truth.sweep(None).unwrap();
    let ids: Vec<&str> = sweep.cases.iter().map(|c| c.id.as_str()).collect();
    let at_half = truth.run(0.5, &ids).unwrap();
    let doubled: Vec<calibrate::CaseResult> = at_half
        .iter()
        .map(|r| calibrate::CaseResult {
            u_star_eq: 2.0 * r.u_star_eq,
            ..*r
        })
        .collect();
    let surface_only = les_table(&sweep, &doubled, "les");
    let mut text = String::new();
    for (i, line) in surface_only.lines().enumerate() {
        let extra = if i == 0 {
            "u_star_eq_log_m_s".to_string()
        } else {
            format!("{:e}", at_half[i - 1].u_star_eq)
        };
        text.push_str(&format!("{line},{extra}\n"));
    }
    let table = parse_table(&text, "synthetic LES").unwrap();
    let mut r = runner(tmp.path(), "cal");
    r.friction = calibrate::Friction::LogLaw;
    let c = fit_by_default(&r, &table);
    assert_eq!(c.value, 0.5);
    assert_eq!(c.train.objective, 0.0);
    calibrate::write(&r.out, &c).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.out.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(json["friction"], "log-law");
    let cases = std::fs::read_to_string(r.out.join("cases.csv")).unwrap();
    let header = cases.lines().next().unwrap();
    assert!(
        header.contains(",u_star_eq_log_les_m_s,") && !header.contains(",u_star_eq_les_m_s,"),
        "{header}"
    );
    // The same fit on the surface definition sees the doubled u*,eq.
    let mut s = runner(tmp.path(), "cal-surface");
    s.friction = calibrate::Friction::Surface;
    let on_surface = fit_by_default(&s, &table);
    assert!(
        on_surface.train.rms_u_star_eq > 0.3,
        "{:?}",
        on_surface.train
    );
    // No u_star_eq_log_m_s: refused, with the column named.
    let bare = parse_table(&surface_only, "bare LES").unwrap();
    let e = error_of(calibrate::targets_for(
        &bare,
        &sweep,
        &calibrate::default_train_filters(),
        &[],
        calibrate::Friction::LogLaw,
    ));
    assert!(
        e.contains("u_star_eq_log_m_s") && e.contains("bare LES"),
        "{e}"
    );
}

/// The calibration of `table` by `runner` with the default search, training
/// cases and nothing excluded.
fn fit_by_default(runner: &SweepRunner, table: &Table) -> calibrate::Calibration {
    calibrate::calibrate(
        runner,
        table,
        &settings(),
        &calibrate::default_train_filters(),
        &[],
        &mut |_, _| {},
    )
    .unwrap()
}

/// The `wall_time_s` of a finished case file.
fn wall_time_of(path: &Path) -> f64 {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == "wall_time_s").unwrap();
    row[i].parse().unwrap()
}

/// The finished case files under `dir`, sorted.
fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let cases = e.unwrap().path().join("cases");
        for f in std::fs::read_dir(cases).unwrap() {
            out.push(f.unwrap().path());
        }
    }
    out.sort();
    out
}

fn error_of<T: std::fmt::Debug>(r: Result<T, calibrate::CalibrateError>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn keys_the_column_shares_with_the_les_and_bounds_out_of_range_are_refused() {
    let e = error_of(calibrate::check_key("bed.grain_density", 100.0, 900.0));
    assert!(
        e.contains("bed.grain_density") && e.contains("shared with the LES"),
        "{e}"
    );
    assert!(e.contains("flow.turbulence_intensity"), "{e}");
    let e = error_of(calibrate::check_key("flow.turbulence_intensity", 0.0, 3.0));
    assert!(
        e.contains("outside the accepted range") && e.contains('2'),
        "{e}"
    );
    let e = error_of(calibrate::check_key("column.max_mixing_length", 1.0, 1.0));
    assert!(e.contains("LOWER < UPPER"), "{e}");
    let e = error_of(calibrate::check_key("column.no_such_key", 0.0, 1.0));
    assert!(e.contains("no such scene key"), "{e}");
    // An integer key is not a continuous parameter.
    let e = error_of(calibrate::check_key("column.nz", 10.0, 100.0));
    assert!(e.contains("column.nz"), "{e}");
    calibrate::check_key("column.max_mixing_length", 0.0, 1.0).unwrap();
    let e = error_of(calibrate::Filter::parse("bed.diameter_sd"));
    assert!(e.contains("KEY=NUMBER"), "{e}");
}

#[test]
fn tables_and_sweeps_that_cannot_be_paired_are_refused_with_the_case_named() {
    let tmp = tempfile::tempdir().unwrap();
    let r = runner(tmp.path(), "x");
    let sweep = r.sweep(None).unwrap();
    let fake = vec![
        calibrate::CaseResult {
            q: 0.01,
            u_star_eq: 0.15,
            wall_time_s: 1.0,
        };
        3
    ];
    let train = calibrate::default_train_filters();
    // Not an LES table.
    let t = parse_table(&les_table(&sweep, &fake, "column"), "t.csv").unwrap();
    let e = error_of(calibrate::targets(&t, &sweep, &train, &[]));
    assert!(e.contains("case l0 has model column"), "{e}");
    let les = les_table(&sweep, &fake, "les");
    let t = parse_table(&les, "t.csv").unwrap();
    // An excluded case that is not there; a filter on a column it lacks.
    let e = error_of(calibrate::targets(&t, &sweep, &train, &["l9".into()]));
    assert!(e.contains("--exclude l9"), "{e}");
    let bad = [calibrate::Filter::parse("les.nz=64").unwrap()];
    let e = error_of(calibrate::targets(&t, &sweep, &bad, &[]));
    assert!(e.contains("les.nz is not an input column"), "{e}");
    // Excluding both uniform beds leaves nothing to train on.
    let e = error_of(calibrate::targets(
        &t,
        &sweep,
        &train,
        &["l0".into(), "l1".into()],
    ));
    assert!(e.contains("no LES case"), "{e}");
    let ok = calibrate::targets(&t, &sweep, &train, &["l0".into()]).unwrap();
    assert_eq!(ok[0].role, Role::Excluded);
    // An LES case at a u* the sweep does not run.
    let t = parse_table(&les.replacen("4e-1", "4.2e-1", 1), "t.csv").unwrap();
    let e = error_of(calibrate::targets(&t, &sweep, &train, &[]));
    assert!(
        e.contains("LES case l0") && e.contains("forcing.u_star=0.42") && e.contains("no case"),
        "{e}"
    );
    // A sweep that runs the LES.
    let les_sweep = Sweep::parse(
        "set = [\"flow.model=les\"]\n[[beds]]\n\"forcing.u_star\" = 0.4\n",
        "les sweep",
        tmp.path(),
        &[],
    )
    .unwrap();
    let e = error_of(calibrate::targets(&t, &les_sweep, &train, &[]));
    assert!(e.contains("must run the column model"), "{e}");
}
