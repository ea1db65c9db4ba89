//! Regression against the committed outputs: the shipped column table is what
//! the code computes today, and its shipped fit is what `fit` makes of it.

use saltation::sweep::Sweep;
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_rerun_reproduces_shipped_column_rows_bit_for_bit() {
    let dir = root().join("validation/sweeps");
    let text = std::fs::read_to_string(dir.join("all.toml")).unwrap();
    let sweep = Sweep::parse(&text, "validation/sweeps/all.toml", &dir, &[]).unwrap();
    let table = std::fs::read_to_string(root().join("data/column-sweep/table.csv")).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // S1 at u* = 0.4 (case 1) and a cohesive, poly-disperse bed (case 40).
    for index in [1usize, 40] {
        let case = &sweep.cases[index];
        let row = rows
            .iter()
            .find(|r| r[0] == case.id)
            .expect("row of the case");
        let s = saltation::sim::run_scene(&case.scene, &mut |_| {}).unwrap();
        for (name, value) in [
            ("Q_kg_m_s", s.summary.q),
            ("u_star_eq_m_s", s.summary.u_star_eq),
            ("u_star_eq_log_m_s", s.summary.u_star_eq_log),
            ("mass_aloft_kg_m2", s.summary.mass_aloft),
        ] {
            assert_eq!(
                row[col(name)],
                format!("{value:e}"),
                "case {} column {name}",
                case.id
            );
        }
    }
}

#[test]
fn fit_on_the_shipped_table_reproduces_the_shipped_coefficients() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_saltation"))
        .current_dir(root())
        .args(["fit", "data/column-sweep/table.csv", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in ["coefficients.csv", "coefficients.json"] {
        let made = std::fs::read_to_string(out.path().join(file)).unwrap();
        let shipped = std::fs::read_to_string(root().join("data/column-fit").join(file)).unwrap();
        assert!(
            made == shipped,
            "{file} differs from data/column-fit/{file}"
        );
    }
}
