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
    sa.wall_time_last_segment_s = 0.0;
    sb.wall_time_last_segment_s = 0.0;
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
    // Resume from one taken during spin-up (if any), one mid-erosion and the
    // last (at the run's final step: it must end there, without an extra step).
    for pick in [0, saved.len() / 2, saved.len() - 1] {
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
        // The wall time counts the segments before the checkpoint too.
        let s = &resumed.summary;
        assert!(s.wall_time_s > s.wall_time_last_segment_s, "{s:?}");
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
    // 0.4 s divides spin-up + duration: the last checkpoint is the last step.
    resume_matches(&sc, 0.4);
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

/// An LES whose parcel mass follows its grid columns
/// (`numerics.parcels_per_column`) resolves the same mass when resumed, so
/// it resumes bit for bit too.
#[test]
fn an_les_with_parcels_per_column_resumes_bit_identically() {
    let sc = scene(&[
        "flow.model=les",
        "les.precursor=none",
        "les.nx=8",
        "les.ny=8",
        "les.nz=12",
        "run.duration=0.3",
        "run.window=0.1",
        "output.sample_interval=0.01",
        "run.stop_when_steady=false",
        "numerics.parcels_per_column=20",
    ]);
    resume_matches(&sc, 0.1);
}

/// The arguments of a 3 s column `saltation run --quiet` into `out` with
/// small parcels and no steady stop, plus `--set` of each of `extra`.
/// Run `saltation` with `args` uninterrupted; it must succeed.
fn run_to_the_end(args: &[String]) {
    let status = Command::new(env!("CARGO_BIN_EXE_saltation"))
        .args(args)
        .env("CI", "1")
        .status()
        .unwrap();
    assert!(status.success(), "saltation {args:?}: {status}");
}

fn short_run_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["run", "--quiet", "--out"].map(String::from).to_vec();
    a.push(out.display().to_string());
    for set in [
        "run.duration=3",
        "run.window=1",
        "run.stop_when_steady=false",
        "numerics.parcel_mass=5e-5",
    ]
    .iter()
    .chain(extra)
    {
        a.push("--set".into());
        a.push(set.to_string());
    }
    a
}

/// The time series and profiles of two run directories are byte-identical.
fn assert_same_run_files(a: &Path, b: &Path) {
    for f in [
        "timeseries.csv",
        "profiles.csv",
        "wind_profile.csv",
        "flow_profile.csv",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn a_killed_run_resumes_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| short_run_args(out, &["run.checkpoint_interval=0.2"]);
    let bin = env!("CARGO_BIN_EXE_saltation");
    let full = dir.path().join("full");
    run_to_the_end(&args(&full));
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
    assert_same_run_files(&full, &killed);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(killed.join("summary.json")).unwrap())
            .unwrap();
    let (total, last) = (
        summary["wall_time_s"].as_f64().unwrap(),
        summary["wall_time_last_segment_s"].as_f64().unwrap(),
    );
    assert!(total > last && last > 0.0, "{summary}");
}

#[test]
fn a_run_asked_to_stop_checkpoints_its_last_step_and_resumes_bit_identically() {
    // SIGTERM (what a scheduler sends at its time limit) mid-run, with no
    // periodic checkpoint due: the run must write one of its last step, stop
    // with a message naming --resume, and resume to the uninterrupted result.
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| {
        short_run_args(
            out,
            &[
                "run.checkpoint_interval=1000",
                "output.snapshot_interval=0.2",
            ],
        )
    };
    let bin = env!("CARGO_BIN_EXE_saltation");
    let full = dir.path().join("full");
    run_to_the_end(&args(&full));
    let stopped = dir.path().join("stopped");
    let child = Command::new(bin)
        .args(args(&stopped))
        .env("CI", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The second snapshot (0.4 s after erosion) says the run is under way.
    let start = Instant::now();
    let marker = stopped.join("snapshots/snapshot_0002.nc");
    while !marker.exists() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "the run finished before it was stopped"
    );
    assert!(
        err.contains("interrupted at t =") && err.contains("--resume"),
        "{err}"
    );
    assert!(stopped.join("checkpoint.bin").exists(), "{err}");
    assert!(!stopped.join("summary.json").exists());
    let mut resume = args(&stopped);
    resume.push("--resume".into());
    let o = Command::new(bin)
        .args(&resume)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_run_files(&full, &stopped);
}

/// A short column scene and the checkpoints it writes.
fn checkpoints_of(sc: &Scene, interval: f64) -> Vec<Vec<u8>> {
    let mut saved: Vec<Vec<u8>> = Vec::new();
    let mut sink = |b: &[u8]| {
        saved.push(b.to_vec());
        Ok(())
    };
    run_scene_with_checkpoints(
        sc,
        &mut |_| {},
        Some(Checkpointing {
            interval,
            resume: None,
            sink: &mut sink,
        }),
    )
    .unwrap();
    saved
}

fn resume_error(sc: &Scene, bytes: Vec<u8>) -> String {
    let mut ignore = |_: &[u8]| Ok(());
    match run_scene_with_checkpoints(
        sc,
        &mut |_| {},
        Some(Checkpointing {
            interval: 0.5,
            resume: Some(bytes),
            sink: &mut ignore,
        }),
    ) {
        Ok(_) => "resumed".into(),
        Err(e) => e.to_string(),
    }
}

/// The checkpoint layout (sim/checkpoint.rs): magic, version, JSON length,
/// flow length, JSON, flow, FNV-1a 64 of everything before it.
fn word(b: &[u8], at: usize) -> usize {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap()) as usize
}

fn reseal(b: &mut [u8]) {
    let body = b.len() - 8;
    let h = b[..body].iter().fold(0xcbf2_9ce4_8422_2325u64, |h, x| {
        (h ^ *x as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    b[body..].copy_from_slice(&h.to_le_bytes());
}

#[test]
fn damaged_checkpoints_are_refused_at_load() {
    let sc = scene(&[
        "run.spinup=0.1",
        "run.duration=1",
        "run.window=0.5",
        "run.stop_when_steady=false",
        "numerics.parcel_mass=1e-3",
    ]);
    let saved = checkpoints_of(&sc, 0.5);
    let good = saved[saved.len() / 2].clone();
    assert_eq!(resume_error(&sc, good.clone()), "resumed");
    let json_len = word(&good, 16);
    let flow_start = 32 + json_len;
    // One bit of the flow part.
    let mut b = good.clone();
    b[flow_start + 12] ^= 0x10;
    let e = resume_error(&sc, b);
    assert!(e.contains("damaged (checksum mismatch)"), "{e}");
    assert!(e.contains("rerun without --resume"), "{e}");
    // One digit of the JSON part.
    let mut b = good.clone();
    let at = 32
        + b[32..flow_start]
            .iter()
            .position(|c| c.is_ascii_digit() && *c != b'9')
            .unwrap();
    b[at] += 1;
    let e = resume_error(&sc, b);
    assert!(e.contains("damaged (checksum mismatch)"), "{e}");
    // Truncated.
    for keep in [good.len() - 1, flow_start, 20, 3] {
        let e = resume_error(&sc, good[..keep].to_vec());
        assert!(
            e.contains("damaged") || e.contains("not a saltation checkpoint"),
            "{keep}: {e}"
        );
    }
    // A NaN in the flow with a valid checksum (a run that had already gone
    // wrong when it saved): refused at load, named as such.
    let mut b = good.clone();
    b[flow_start + 8..flow_start + 16].copy_from_slice(&f64::NAN.to_le_bytes());
    reseal(&mut b);
    let e = resume_error(&sc, b);
    assert!(e.contains("non-finite") && e.contains("flow"), "{e}");
}

#[test]
fn resuming_a_finished_run_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let bin = env!("CARGO_BIN_EXE_saltation");
    let mut args: Vec<String> = [
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "run.duration=1",
        "--set",
        "run.window=0.5",
        "--set",
        "run.stop_when_steady=false",
        "--set",
        "numerics.parcel_mass=1e-3",
        "--set",
        "run.checkpoint_interval=0.3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let o = Command::new(bin)
        .args(&args)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let files = [
        "summary.json",
        "wind_profile.csv",
        "timeseries.csv",
        "profiles.csv",
        "scene.toml",
        "checkpoint.bin",
    ];
    let before: Vec<(Vec<u8>, std::time::SystemTime)> = files
        .iter()
        .map(|f| {
            let p = out.join(f);
            (
                std::fs::read(&p).unwrap(),
                std::fs::metadata(&p).unwrap().modified().unwrap(),
            )
        })
        .collect();
    std::thread::sleep(Duration::from_millis(20));
    args.push("--resume".into());
    let o = Command::new(bin)
        .args(&args)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("complete") && said.contains("nothing changed"),
        "{said}"
    );
    for (f, (bytes, mtime)) in files.iter().zip(&before) {
        let p = out.join(f);
        assert_eq!(&std::fs::read(&p).unwrap(), bytes, "{f} changed");
        assert_eq!(
            &std::fs::metadata(&p).unwrap().modified().unwrap(),
            mtime,
            "{f} rewritten"
        );
    }
}

#[test]
fn resume_of_a_damaged_checkpoint_file_says_so_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let bin = env!("CARGO_BIN_EXE_saltation");
    let args = |extra: &[&str]| {
        let mut a: Vec<String> = [
            "run",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "run.duration=1",
            "--set",
            "run.window=0.5",
            "--set",
            "numerics.parcel_mass=1e-3",
            "--set",
            "run.checkpoint_interval=0.3",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let o = Command::new(bin)
        .args(args(&[]))
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success());
    std::fs::remove_file(out.join("summary.json")).unwrap();
    let ck = out.join("checkpoint.bin");
    let mut b = std::fs::read(&ck).unwrap();
    let n = b.len();
    b[n - 100] ^= 1;
    std::fs::write(&ck, b).unwrap();
    let o = Command::new(bin)
        .args(args(&["--resume"]))
        .env("CI", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("checkpoint.bin") && err.contains("damaged (checksum mismatch)"),
        "{err}"
    );
}
