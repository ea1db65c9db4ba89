//! The binary end to end: bad input gets one clear line, runs are
//! deterministic whatever the thread count, run directories are complete.

use std::path::Path;
use std::process::Command;

fn saltation() -> Command {
    Command::new(env!("CARGO_BIN_EXE_saltation"))
}

/// Run the binary; return (exit success, stdout, stderr).
fn run(args: &[&str]) -> (bool, String, String) {
    let out = saltation()
        .args(args)
        .env("CI", "1")
        .output()
        .expect("binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn malformed_inputs_fail_with_one_line_naming_key_value_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let not_toml = dir.path().join("broken.toml");
    std::fs::write(&not_toml, "this is [not toml\n").unwrap();
    let unknown_in_file = dir.path().join("unknown.toml");
    std::fs::write(&unknown_in_file, "[bed]\ncolour = 3\n").unwrap();
    let wrong_type_in_file = dir.path().join("type.toml");
    std::fs::write(&wrong_type_in_file, "[forcing]\nu_star = \"fast\"\n").unwrap();
    let duplicate_in_file = dir.path().join("duplicate.toml");
    std::fs::write(
        &duplicate_in_file,
        "[bed]\nmean_diameter = 2e-4\ndiameter_sd = 0.0\nmean_diameter = 3e-4\n",
    )
    .unwrap();
    let bad_section_in_file = dir.path().join("section.toml");
    std::fs::write(&bad_section_in_file, "[wind]\nspeed = 3.0\n").unwrap();
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    let p = |path: &Path| path.to_str().unwrap().to_string();
    // (extra arguments, words the one-line message must contain)
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (
            vec!["--set".into(), "bed.mean_diameter=-1e-4".into()],
            vec!["bed.mean_diameter", "-1e-4", "(0, 0.01] m"],
        ),
        (
            vec!["--set".into(), "bed.mean_diameter=0".into()],
            vec!["bed.mean_diameter", "= 0", "(0, 0.01]"],
        ),
        (
            vec!["--set".into(), "bed.diameter_sd=-1e-5".into()],
            vec!["bed.diameter_sd", "-1e-5", "[0, 0.01]"],
        ),
        (
            // Inside the key's own range, but a spread no snow bed has: refused
            // before the run (it used to run 112 s to Q = 95 kg m-1 s-1).
            vec!["--set".into(), "bed.diameter_sd=0.01".into()],
            vec![
                "bed.diameter_sd = 0.01",
                "bed.mean_diameter = 2e-4 m",
                "sigma_d/<d> <= 1.5",
                "ratio is 50",
            ],
        ),
        (
            vec!["--set".into(), "forcing.u_star=nan".into()],
            vec!["forcing.u_star", "NaN", "(0, 5]"],
        ),
        (
            vec!["--set".into(), "forcing.u_star=0".into()],
            vec!["forcing.u_star", "= 0", "(0, 5]"],
        ),
        (
            vec!["--set".into(), "forcing.u_star=-0.3".into()],
            vec!["forcing.u_star", "-0.3", "(0, 5]"],
        ),
        (
            vec!["--set".into(), "forcing.u_star=\"fast\"".into()],
            vec!["forcing.u_star", "fast", "a number"],
        ),
        (
            vec!["--set".into(), "bed.colour=1".into()],
            vec!["bed.colour", "mean_diameter"],
        ),
        (
            vec!["--set".into(), "wind.speed=3".into()],
            vec!["wind", "forcing"],
        ),
        (
            vec!["--set".into(), "u_star=0.4".into()],
            vec!["u_star=0.4", "section.key=value"],
        ),
        (
            vec!["--set".into(), "forcing.u_star=".into()],
            vec!["forcing.u_star=", "section.key=value"],
        ),
        (
            vec!["--set".into(), "run.window=500".into()],
            vec!["run.window", "500", "run.duration"],
        ),
        (
            vec![
                "--set".into(),
                "run.averaging=record".into(),
                "--set".into(),
                "run.duration=8".into(),
                "--set".into(),
                "run.window=2".into(),
            ],
            vec!["run.duration", "8", "at least 10 s", "run.averaging"],
        ),
        (
            vec!["--set".into(), "run.averaging=tail".into()],
            vec!["run.averaging", "tail", "window", "record"],
        ),
        (
            vec![
                "--set".into(),
                "bed.diameter_sd=1e-4".into(),
                "--set".into(),
                "bed.min_diameter=3e-4".into(),
            ],
            vec!["bed.min_diameter", "3e-4", "bed.mean_diameter"],
        ),
        (
            vec!["--set".into(), "flow.model=quantum".into()],
            vec!["flow.model", "quantum", "column"],
        ),
        (
            vec!["--set".into(), "numerics.dt=1".into()],
            vec!["numerics.dt", "= 1", "[1e-7, 0.1] s"],
        ),
        (
            vec!["--set".into(), "column.nz=2.5".into()],
            vec!["column.nz", "2.5", "an integer"],
        ),
        (
            vec!["--set".into(), "run.stop_when_steady=maybe".into()],
            vec!["run.stop_when_steady", "maybe", "true or false"],
        ),
        (
            vec![p(&dir.path().join("missing.toml"))],
            vec!["missing.toml", "No such file"],
        ),
        (vec![p(&not_toml)], vec!["not valid TOML"]),
        (
            vec![p(&unknown_in_file)],
            vec!["bed.colour", "accepted keys"],
        ),
        (
            vec![p(&wrong_type_in_file)],
            vec!["forcing.u_star", "fast", "a number"],
        ),
        (
            vec![p(&duplicate_in_file)],
            vec!["line 4", "duplicate key `bed.mean_diameter`"],
        ),
        (
            vec![p(&bad_section_in_file)],
            vec!["[wind]", "accepted sections"],
        ),
    ];
    assert!(cases.len() >= 15);
    for (extra, words) in cases {
        let mut args = vec!["run", "--quiet", "--out", out];
        args.extend(extra.iter().map(|s| s.as_str()));
        let (ok, _, err) = run(&args);
        assert!(!ok, "{extra:?} should fail");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{extra:?}: expected one line, got {err:?}");
        for w in words {
            assert!(
                lines[0].contains(w),
                "{extra:?}: message {:?} lacks {w:?}",
                lines[0]
            );
        }
        assert!(!err.contains("panicked"), "{extra:?} panicked");
    }
}

fn short_run(dir: &Path, threads: &str, extra: &[&str]) -> String {
    let out = dir.join(format!("run{threads}"));
    let mut args = vec![
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "run.duration=1.5",
        "--set",
        "run.window=1",
        "--set",
        "run.stop_when_steady=false",
        "--set",
        "numerics.parcel_mass=4e-5",
    ];
    args.extend_from_slice(extra);
    let status = saltation()
        .args(&args)
        .env("RAYON_NUM_THREADS", threads)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    out.to_str().unwrap().to_string()
}

fn summary_without_wall_time(dir: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(Path::new(dir).join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_object_mut().unwrap().remove("wall_time_s");
    v.as_object_mut()
        .unwrap()
        .remove("wall_time_last_segment_s");
    v
}

#[test]
fn same_scene_and_seed_give_identical_outputs_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let a = short_run(dir.path(), "1", &[]);
    let b = short_run(dir.path(), "2", &[]);
    let s = summary_without_wall_time(&a);
    // Enough parcels for several parallel chunks.
    assert!(s["parcels"].as_f64().unwrap() > 4096.0, "{s}");
    for f in [
        "profiles.csv",
        "timeseries.csv",
        "wind_profile.csv",
        "flow_profile.csv",
        "scene.toml",
    ] {
        let fa = std::fs::read(Path::new(&a).join(f)).unwrap();
        let fb = std::fs::read(Path::new(&b).join(f)).unwrap();
        assert!(fa == fb, "{f} differs between 1 and 2 threads");
    }
    assert_eq!(s, summary_without_wall_time(&b));
    // A different seed gives a different run.
    let c = short_run(dir.path(), "3", &["--set", "numerics.seed=2"]);
    assert_ne!(
        std::fs::read(Path::new(&a).join("timeseries.csv")).unwrap(),
        std::fs::read(Path::new(&c).join("timeseries.csv")).unwrap()
    );
}

#[test]
fn a_run_directory_holds_the_product_outputs_with_units() {
    let dir = tempfile::tempdir().unwrap();
    let a = short_run(dir.path(), "2", &[]);
    let s = summary_without_wall_time(&a);
    for key in [
        "Q",
        "Q_sd",
        "Q_se",
        "u_star",
        "u_star_eq",
        "u_star_eq_sd",
        "u_star_eq_se",
        "mass_aloft",
        "steady",
        "model",
        "seed",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
    // The standard error of a window mean (batch means of its 10 blocks) is
    // far below the spread of the samples it averages.
    for (se, sd) in [("Q_se", "Q_sd"), ("u_star_eq_se", "u_star_eq_sd")] {
        let (se, sd) = (s[se].as_f64().unwrap(), s[sd].as_f64().unwrap());
        assert!(se > 0.0 && se < 0.7 * sd, "{se} against {sd}");
    }
    assert_eq!(s["model"], "column");
    // The whole run's mass budget closes to round-off.
    assert!(
        s["mass_budget_residual"].as_f64().unwrap().abs() < 1e-12,
        "{s}"
    );
    let profiles = std::fs::read_to_string(Path::new(&a).join("profiles.csv")).unwrap();
    assert!(profiles
        .starts_with("z_m,dz_m,concentration_kg_m3,particle_velocity_m_s,mass_flux_kg_m2_s"));
    let series = std::fs::read_to_string(Path::new(&a).join("timeseries.csv")).unwrap();
    assert!(series.starts_with("t_s,mass_aloft_kg_m2,Q_kg_m_s,u_star_s_m_s"));
    // Q equals the integral of the q profile up to H_Q (same window samples).
    let mut integral = 0.0;
    for line in profiles.lines().skip(1) {
        let c: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        if c[0] < 0.15 {
            integral += c[4] * c[1];
        }
    }
    let q = s["Q"].as_f64().unwrap();
    approx::assert_relative_eq!(integral, q, max_relative = 1e-9);
}

#[test]
fn scene_command_prints_a_documented_scene_that_runs() {
    use saltation::scene::Scene;
    let (ok, text, _) = run(&["scene"]);
    assert!(ok);
    assert!(text.contains("u_star = 0.4") && text.contains("[m s-1]"));
    // The printed scene, comments and all, is the built-in default.
    assert_eq!(Scene::from_toml_str(&text, &[]).unwrap(), Scene::default());
    // `--set` lands in the printed scene, and that scene runs with it.
    let (ok, text, err) = run(&["scene", "--set", "forcing.u_star=0.55"]);
    assert!(ok, "{err}");
    let printed = Scene::from_toml_str(&text, &[]).unwrap();
    assert_eq!(printed.forcing.u_star, 0.55);
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("printed.toml");
    std::fs::write(&f, &text).unwrap();
    let out = dir.path().join("out");
    let (ok, _, err) = run(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "run.duration=2",
        "--set",
        "run.window=0.5",
    ]);
    assert!(ok, "{err}");
    let ran = Scene::from_toml_str(
        &std::fs::read_to_string(out.join("scene.toml")).unwrap(),
        &[],
    )
    .unwrap();
    assert_eq!(ran.forcing.u_star, 0.55, "the printed file's value");
    assert_eq!(
        (ran.run.duration, ran.run.window),
        (2.0, 0.5),
        "the --set values"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["u_star"], 0.55);
    let simulated = summary["simulated_s"].as_f64().unwrap();
    assert!(
        (simulated - 2.0).abs() < 0.01,
        "simulated {simulated} s, run.duration = 2"
    );
}

#[test]
fn fit_refuses_a_bed_of_mixed_turbulence_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("table.csv");
    let mut text = String::from(
        "case,forcing.u_star,bed.mean_diameter,Q_kg_m_s,u_star_eq_m_s,model,turbulence\n",
    );
    for (i, u) in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8].iter().enumerate() {
        let on = *u >= 0.5;
        text.push_str(&format!(
            "c{i},{u},2e-4,{},0.15,column,{on}\n",
            0.09 * u * u - 0.005
        ));
    }
    std::fs::write(&table, text).unwrap();
    let out = dir.path().join("fit");
    let (t, o) = (table.to_str().unwrap(), out.to_str().unwrap());
    let (ok, _, err) = run(&["fit", t, "--out", o]);
    assert!(!ok, "a mixed bed was fitted");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for w in ["mixes turbulence", "false (line(s) 2, 3)", "--allow-mixed"] {
        assert!(err.contains(w), "{err} lacks {w}");
    }
    assert!(!out.join("coefficients.csv").exists());
    let (ok, _, err) = run(&["fit", t, "--out", o, "--allow-mixed"]);
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(out.join("coefficients.csv")).unwrap();
    assert!(
        csv.lines().nth(1).unwrap().ends_with(",false;true"),
        "{csv}"
    );
}

/// `precursor --mpi` from a binary built without the mpi feature says how to
/// get one, in one line, before any work.
#[cfg(not(feature = "mpi"))]
#[test]
fn the_mpi_precursor_without_the_mpi_feature_says_how_to_build_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("not-yet").join("p.bin");
    let (ok, _, err) = run(&[
        "precursor",
        "--mpi",
        "--set",
        "les.nx=8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--features mpi"), "{err}");
    assert!(
        !out.parent().unwrap().exists(),
        "nothing made before the refusal"
    );
}
