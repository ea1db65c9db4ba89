//! Every shipped scene and sweep parses and validates, and the shipped table
//! is one the fit reads.

use saltation::sweep::Sweep;
use std::path::Path;

#[test]
fn shipped_scenes_and_sweeps_are_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut scenes = 0;
    for e in std::fs::read_dir(root.join("validation/scenes")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            saltation::run_files::load_scene(Some(&p), &[])
                .unwrap_or_else(|err| panic!("{}: {err}", p.display()));
            scenes += 1;
        }
    }
    assert!(scenes >= 9, "one scene per bed of S1-S4, found {scenes}");
    let dir = root.join("validation/sweeps");
    let mut cases = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            let s = Sweep::parse(&text, &p.display().to_string(), &dir, &[])
                .unwrap_or_else(|err| panic!("{}: {err}", p.display()));
            cases += s.cases.len();
        }
    }
    assert!(cases > 54);
    let table = saltation::fit::read_table(&root.join("data/column-sweep/table.csv")).unwrap();
    let report = saltation::fit::fit_table(&table, "data/column-sweep/table.csv").unwrap();
    assert_eq!(report.beds.len(), 9);
}
