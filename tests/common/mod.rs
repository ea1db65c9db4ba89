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

/// The `saltation` binary of this build.
pub fn saltation() -> Command {
    Command::new(env!("CARGO_BIN_EXE_saltation"))
}
