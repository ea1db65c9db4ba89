//! Checkpoints: a run resumed from any checkpoint ends exactly as the
//! uninterrupted run (column and LES), and a killed `saltation run` resumes.

use saltation::scene::Scene;
use saltation::sim::{run_scene, run_scene_with_checkpoints, Checkpointing, RunOutput};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::default().with_overrides(&o).unwrap()
}

fn same(a: &RunOutput, b: &RunOutput) {
    let mut sa = a.summary.clone();
    let mut sb = b.summary.clone();
    sa.wall_time_s = 0.0;
    sb.wall_time_s = 0.0;
    assert_eq!(sa, sb);
    assert_eq!(a.series, b.series);
    assert_eq!(a.profiles, b.profiles);
    assert_eq!(a.wind_profile, b.wind_profile);
}

fn resume_matches(sc: &Scene, interval: f64) {
    let reference = run_scene(sc, &mut |_| {}).unwrap();
    let mut saved: Vec<Vec<u8>> = Vec::new();
    let mut sink = |b: &[u8]| {
        saved.push(b.to_vec());
        Ok(())
    };
    let with = run_scene_with_checkpoints(
        sc,
        &mut |_| {},
        Some(Checkpointing {
            interval,
            resume: None,
            sink: &mut sink,
        }),
    )
    .unwrap();
    same(&with, &reference);
    assert!(saved.len() >= 3, "{} checkpoints", saved.len());
    // Resume from one taken during spin-up (if any) and one mid-erosion.
    for pick in [0, saved.len() / 2] {
        let mut ignore = |_: &[u8]| Ok(());
        let resumed = run_scene_with_checkpoints(
            sc,
            &mut |_| {},
            Some(Checkpointing {
                interval,
                resume: Some(saved[pick].clone()),
                sink: &mut ignore,
            }),
        )
        .unwrap();
        same(&resumed, &reference);
    }
    // A checkpoint of another scene is refused.
    let other = sc
        .with_overrides(&["numerics.seed=99".to_string()])
        .unwrap();
    let mut ignore = |_: &[u8]| Ok(());
    let e = run_scene_with_checkpoints(
        &other,
        &mut |_| {},
        Some(Checkpointing {
            interval,
            resume: Some(saved[0].clone()),
            sink: &mut ignore,
        }),
    )
    .unwrap_err();
    assert!(e.to_string().contains("another scene"), "{e}");
}

#[test]
fn column_run_resumes_bit_identically() {
    let sc = scene(&[
        "run.spinup=0.2",
        "run.duration=3",
        "run.window=1",
        "run.stop_when_steady=false",
        "numerics.parcel_mass=1e-4",
    ]);
    resume_matches(&sc, 0.5);
}

#[test]
fn les_run_resumes_bit_identically() {
    let sc = scene(&[
        "flow.model=les",
        "les.precursor=none",
        "les.nx=8",
        "les.ny=8",
        "les.nz=12",
        "run.spinup=0.1",
        "run.duration=0.4",
        "run.window=0.2",
        "output.sample_interval=0.01",
        "run.stop_when_steady=false",
        "numerics.parcel_mass=1e-3",
    ]);
    resume_matches(&sc, 0.1);
}

#[test]
fn a_killed_run_resumes_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| {
        vec![
            "run".to_string(),
            "--quiet".into(),
            "--out".into(),
            out.display().to_string(),
            "--set".into(),
            "run.duration=3".into(),
            "--set".into(),
            "run.window=1".into(),
            "--set".into(),
            "run.stop_when_steady=false".into(),
            "--set".into(),
            "numerics.parcel_mass=5e-5".into(),
            "--set".into(),
            "run.checkpoint_interval=0.2".into(),
        ]
    };
    let bin = env!("CARGO_BIN_EXE_saltation");
    let full = dir.path().join("full");
    assert!(Command::new(bin)
        .args(args(&full))
        .env("CI", "1")
        .status()
        .unwrap()
        .success());
    let killed = dir.path().join("killed");
    let mut child = Command::new(bin)
        .args(args(&killed))
        .env("CI", "1")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !killed.join("checkpoint.bin").exists() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("summary.json").exists(),
        "the run finished before it was killed"
    );
    let mut resume = args(&killed);
    resume.push("--resume".into());
    let o = Command::new(bin)
        .args(&resume)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["timeseries.csv", "profiles.csv", "wind_profile.csv"] {
        assert_eq!(
            std::fs::read(full.join(f)).unwrap(),
            std::fs::read(killed.join(f)).unwrap(),
            "{f}"
        );
    }
}
