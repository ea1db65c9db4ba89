//! Helpers shared by the integration tests (each test file that needs them
//! says `mod common;`).
#![allow(dead_code)]

use saltation::scene::Scene;
use std::process::Command;

/// The default scene with `section.key=value` overrides, validated like `--set`.
pub fn scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::default()
        .with_overrides(&o)
        .expect("valid test scene")
}

/// The stretched test LES: 16 × 12 × 20 cells over 2 × 1.5 × 1 m,
/// stretching 2, noisy start (the scene keys; add the closure, CFL...).
pub const STRETCHED_TEST_LES: [&str; 8] = [
    "domain.lx=2.0",
    "domain.ly=1.5",
    "domain.lz=1.0",
    "les.nx=16",
    "les.ny=12",
    "les.nz=20",
    "les.stretching=2.0",
    "les.noise=0.3",
];

/// The `saltation` binary of this build.
pub fn saltation() -> Command {
    Command::new(env!("CARGO_BIN_EXE_saltation"))
}

/// The rows of a sweep's `table.csv` (header first) without the wall-time
/// column, the one thing that differs between two runs of the same cases.
pub fn table_without_wall_time(table: &std::path::Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(table).unwrap();
    let header = r.headers().unwrap().clone();
    let wall = header.iter().position(|h| h == "wall_time_s").unwrap();
    let keep = |rec: &csv::StringRecord| -> Vec<String> {
        rec.iter()
            .enumerate()
            .filter(|(i, _)| *i != wall)
            .map(|(_, v)| v.to_string())
            .collect()
    };
    std::iter::once(keep(&header))
        .chain(r.records().map(|rec| keep(&rec.unwrap())))
        .collect()
}

/// `f` run on a fresh pool of `threads` threads (for the tests that results
/// do not depend on the thread count).
#[allow(dead_code)]
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}
