//! The Slurm recipes of validation/cluster, run as Slurm would run them: the
//! array script once per task with the SLURM_* variables a task sees, then
//! the merge script. Their merged table equals the table of the same sweep
//! run in one piece.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

const SWEEP: &str = r#"
set = ["run.window=1", "run.duration=2", "numerics.parcel_mass=2e-3", "numerics.dt=2e-3"]
seed = 3
[[beds]]
"bed.mean_diameter" = 200e-6
[[beds]]
"bed.mean_diameter" = 300e-6
[axes]
"forcing.u_star" = [0.4, 0.5]
"#;

fn recipe(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("validation/cluster")
        .join(name)
}

/// `bash script` with SWEEP, OUT, SALTATION and the given Slurm variables.
fn run_script(name: &str, sweep: &Path, out: &Path, slurm: &[(&str, &str)]) -> Output {
    let mut c = Command::new("bash");
    c.arg(recipe(name))
        .env("SWEEP", sweep)
        .env("OUT", out)
        .env("SALTATION", env!("CARGO_BIN_EXE_saltation"))
        .env("CI", "1");
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_STEP",
        "SLURM_CPUS_PER_TASK",
    ] {
        c.env_remove(v);
    }
    for (k, v) in slurm {
        c.env(k, v);
    }
    c.output().unwrap()
}

#[test]
fn the_slurm_array_recipe_shards_a_sweep_and_merges_it_to_the_unsharded_table() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("sweep.toml");
    std::fs::write(&sweep, SWEEP).unwrap();
    let whole = dir.path().join("whole");
    let o = common::saltation()
        .env("CI", "1")
        .arg("sweep")
        .arg(&sweep)
        .arg("--out")
        .arg(&whole)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // An array --array=1-3 (three tasks, numbered from 1), two CPUs each.
    let out = dir.path().join("cluster");
    for task in ["1", "2", "3"] {
        let o = run_script(
            "sweep-array.sbatch",
            &sweep,
            &out,
            &[
                ("SLURM_ARRAY_TASK_ID", task),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "3"),
                ("SLURM_ARRAY_TASK_STEP", "1"),
                ("SLURM_CPUS_PER_TASK", "2"),
            ],
        );
        assert!(
            o.status.success(),
            "task {task}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(said.contains("with 2 threads"), "{said}");
    }
    for shard in 0..3 {
        assert!(out.join(format!("shard-{shard}")).is_dir(), "shard {shard}");
    }
    let o = run_script("merge.sbatch", &sweep, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = common::table_without_wall_time(&out.join("table/table.csv"));
    assert_eq!(merged.len(), 1 + 4);
    assert_eq!(
        merged,
        common::table_without_wall_time(&whole.join("table.csv"))
    );
}

#[test]
fn the_slurm_recipes_refuse_what_they_cannot_run_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("sweep.toml");
    std::fs::write(&sweep, SWEEP).unwrap();
    let out = dir.path().join("cluster");
    // Outside an array job.
    let o = run_script("sweep-array.sbatch", &sweep, &out, &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("not a task of a Slurm array job"), "{e}");
    // An array with a step leaves gaps the shard numbers cannot have.
    let o = run_script(
        "sweep-array.sbatch",
        &sweep,
        &out,
        &[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ],
    );
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("contiguous"), "{e}");
    // Merge before any shard ran.
    let o = run_script("merge.sbatch", &sweep, &out, &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no shard directories"), "{e}");
    // The submitter checks its arguments before calling sbatch.
    let o = Command::new("bash")
        .arg(recipe("submit-sweep.sh"))
        .args(["sweep.toml", "out", "zero"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("SHARDS must be a positive integer"), "{e}");
}
