//! Run directories stay whole: a failed write never leaves a mixture that
//! `report` accepts, and the reader refuses files of two different runs.

use std::path::Path;
use std::process::Command;

fn saltation() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_saltation"));
    c.env("CI", "1");
    c
}

/// Run the binary; return (exit success, stdout, stderr).
fn run(args: &[&str]) -> (bool, String, String) {
    let out = saltation().args(args).output().expect("binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A short column run into `out` with extra `--set`s; returns the outcome.
fn short_run(out: &Path, extra: &[&str]) -> (bool, String, String) {
    let mut args = vec![
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "run.duration=1",
        "--set",
        "run.window=0.5",
        "--set",
        "numerics.parcel_mass=2e-3",
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn a_run_that_fails_while_writing_over_an_earlier_run_is_not_reported_as_complete() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (ok, _, err) = short_run(&out, &[]);
    assert!(ok, "{err}");
    // Make the second run's write fail after scene.toml, profiles.csv and
    // timeseries.csv: wind_profile.csv cannot be replaced by a file.
    std::fs::remove_file(out.join("wind_profile.csv")).unwrap();
    std::fs::create_dir(out.join("wind_profile.csv")).unwrap();
    let (ok, _, err) = short_run(&out, &["--set", "forcing.u_star=0.5"]);
    assert!(!ok, "the write should have failed");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("wind_profile.csv"), "{err}");
    // The cause once, not repeated by the wrapping error.
    assert_eq!(err.matches("Is a directory").count(), 1, "{err}");
    // The failed atomic write removed its temporary file.
    let debris: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(debris.is_empty(), "temporary files left: {debris:?}");
    let report = dir.path().join("report");
    let (ok, _, err) = run(&[
        "report",
        out.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    assert!(!ok, "report accepted a mixture of two runs");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("summary.json"), "{err}");
}

#[test]
fn report_refuses_a_summary_and_scene_of_different_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert!(short_run(&a, &[]).0);
    assert!(short_run(&b, &["--set", "numerics.seed=5"]).0);
    std::fs::copy(b.join("scene.toml"), a.join("scene.toml")).unwrap();
    let report = dir.path().join("report");
    let (ok, _, err) = run(&[
        "report",
        a.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    assert!(!ok, "report accepted files of two runs");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("different runs"), "{err}");
}

#[test]
fn report_on_a_missing_path_says_it_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let absent = dir.path().join("absent");
    let report = dir.path().join("report");
    let (ok, _, err) = run(&[
        "report",
        absent.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("absent") && err.contains("does not exist"),
        "{err}"
    );
}

#[test]
fn an_unwritable_output_directory_stops_a_run_before_it_simulates() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let out = file.join("run");
    let started = std::time::Instant::now();
    // Minutes of simulation if it were run.
    let (ok, _, err) = short_run(
        &out,
        &[
            "--set",
            "run.duration=3000",
            "--set",
            "run.window=10",
            "--set",
            "run.stop_when_steady=false",
        ],
    );
    assert!(!ok);
    assert!(
        started.elapsed() < std::time::Duration::from_secs(10),
        "it simulated first"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("a-file") && err.contains("not writable"),
        "{err}"
    );
}

#[test]
fn too_many_parcels_on_a_column_run_does_not_blame_a_prescribed_flow() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, _, err) = short_run(
        &dir.path().join("run"),
        &[
            "--set",
            "run.max_parcels=5",
            "--set",
            "numerics.parcel_mass=1e-5",
        ],
    );
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("run.max_parcels = 5"), "{err}");
    assert!(!err.contains("prescribed"), "{err}");
}

#[test]
fn an_les_grid_too_large_for_the_machine_is_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let mut set = vec!["--set", "flow.model=les"];
    for k in ["les.nx=4096", "les.ny=4096", "les.nz=4096"] {
        set.extend(["--set", k]);
    }
    let (ok, _, err) = short_run(&dir.path().join("run"), &set);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    for w in ["GiB", "available", "4096 × 4096 × 4096", "smaller grid"] {
        assert!(err.contains(w), "{err} lacks {w}");
    }
    // An ordinary run names its estimate on its first line.
    let (ok, said, err) = short_run(&dir.path().join("small"), &[]);
    assert!(ok, "{err}");
    assert!(said.lines().next().unwrap().starts_with("memory"), "{said}");
}
