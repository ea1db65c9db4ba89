//! Regression against the committed outputs: the shipped column table is what
//! the code computes today, and its shipped fit is what `fit` makes of it.

use saltation::sweep::Sweep;
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A sweep file of validation/sweeps and the shipped table it made.
struct ShippedSweep {
    sweep: Sweep,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl ShippedSweep {
    fn load(sweep_file: &str, table: &str) -> ShippedSweep {
        let dir = root().join("validation/sweeps");
        let text = std::fs::read_to_string(dir.join(sweep_file)).unwrap();
        let name = format!("validation/sweeps/{sweep_file}");
        let sweep = Sweep::parse(&text, &name, &dir, &[]).unwrap();
        let table = std::fs::read_to_string(root().join(table)).unwrap();
        let split = |l: &str| l.split(',').map(String::from).collect::<Vec<_>>();
        let mut lines = table.lines();
        let header = split(lines.next().unwrap());
        let rows = lines.map(split).collect();
        ShippedSweep {
            sweep,
            header,
            rows,
        }
    }

    /// Rerun `case` and require its shipped Q, u*,eq, u*,log, mass aloft and
    /// z95 to the bit.
    fn rerun(&self, case: &saltation::sweep::Case) -> saltation::sim::Summary {
        let row = self
            .rows
            .iter()
            .find(|r| r[0] == case.id)
            .expect("row of the case");
        let s = saltation::sim::run_scene(&case.scene, &mut |_| {})
            .unwrap()
            .summary;
        for (name, value) in [
            ("Q_kg_m_s", s.q),
            ("u_star_eq_m_s", s.u_star_eq),
            ("u_star_eq_log_m_s", s.u_star_eq_log),
            ("mass_aloft_kg_m2", s.mass_aloft),
            ("z95_m", s.z95_m),
        ] {
            let col = self.header.iter().position(|h| h == name).unwrap();
            assert_eq!(
                row[col],
                format!("{value:e}"),
                "case {} column {name}",
                case.id
            );
        }
        s
    }
}

#[test]
fn a_rerun_reproduces_shipped_column_rows_bit_for_bit() {
    let shipped = ShippedSweep::load("all.toml", "data/column-sweep/table.csv");
    // S1 at u* = 0.4 (case 1) and a cohesive, poly-disperse bed (case 40).
    for index in [1usize, 40] {
        shipped.rerun(&shipped.sweep.cases[index]);
    }
    // The calibrated column (the fitted flow.turbulence_intensity, set in the
    // sweep file) on the LES's grid: φ = 10⁻¹⁰ J at u* = 0.6.
    let calibrated = ShippedSweep::load(
        "column-calibrated-new-cases-on-les-grid.toml",
        "data/column-calibrated-new-cases-on-les-grid/table.csv",
    );
    calibrated.rerun(&calibrated.sweep.cases[2]);
}

/// The shipped study of the grains' Lagrangian time scale
/// (`data/column-time-scale`, `flow.turbulence_time_scale`): two of its rows,
/// S1 at u* = 0.4 at the default factor 1 and at Hanna's 1.75, rerun bit for
/// bit, and the longer-lived fluctuations lift the hops (z95) and the flux.
#[test]
fn the_shipped_time_scale_study_is_reproduced_and_longer_eddies_lift_the_grains() {
    let shipped = ShippedSweep::load("column-time-scale.toml", "data/column-time-scale/table.csv");
    let runs: Vec<_> = [1.0, 1.75]
        .iter()
        .map(|&factor| {
            let case = shipped
                .sweep
                .cases
                .iter()
                .find(|c| {
                    c.scene.forcing.u_star == 0.4 && c.scene.flow.turbulence_time_scale == factor
                })
                .expect("case of the study");
            shipped.rerun(case)
        })
        .collect();
    // Shipped: z95 3.02 -> 3.60 cm, Q 0.0149 -> 0.0157 kg m-1 s-1; a factor
    // that did nothing would leave both unchanged to the bit.
    assert!(
        runs[1].z95_m > 1.1 * runs[0].z95_m,
        "z95 {} -> {}",
        runs[0].z95_m,
        runs[1].z95_m
    );
    assert!(runs[1].q > runs[0].q, "Q {} -> {}", runs[0].q, runs[1].q);
}

/// `saltation COMMAND TABLE... ARGS --out DIR` from the repository root, into
/// a fresh directory (returned); it must succeed.
fn run_on_shipped_table(command: &str, tables: &[&str], args: &[&str]) -> tempfile::TempDir {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_saltation"))
        .current_dir(root())
        .arg(command)
        .args(tables)
        .args(args)
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// The shipped LES table: the 27 cases of the reference study
/// (`les-table-long`), the fourth cohesion (`les-bonds-long`), the bonded
/// beds at u* = 0.6 (`les-cohesion-u06-long`) and the third sorting
/// (`les-sorting-long`), each run in a sweep of its own, read as one.
const LES_TABLES: [&str; 4] = [
    "data/les-table-long/table.csv",
    "data/les-bonds-long/table.csv",
    "data/les-cohesion-u06-long/table.csv",
    "data/les-sorting-long/table.csv",
];

/// The column on the LES's grid for every case of [`LES_TABLES`], in the same
/// order of sweeps.
const COLUMN_ON_LES_GRID_TABLES: [&str; 4] = [
    "data/column-on-les-grid",
    "data/column-bonds-on-les-grid",
    "data/column-cohesion-u06-on-les-grid",
    "data/column-sorting-on-les-grid",
];

/// `saltation report LES COLUMN --out TMP` from the repository root; its
/// report.md's section "LES against column, every case".
fn les_against_column_section(les: &str, column: &str) -> String {
    let out = run_on_shipped_table("report", &[les, column], &[]);
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    let start = md
        .find("LES against column, every case")
        .expect("the section");
    let section = &md[start..];
    section[..section[1..].find("\n## ").map_or(section.len(), |i| i + 1)].to_string()
}

/// The report of the shipped LES tables against the column on their grid
/// (each side read as one table, `A+B+C+D`) has a row for every LES case,
/// each paired with a column Q, and its RMS counts them all; without the
/// column's sorting table, the two cases it holds are named as unpaired.
#[test]
fn the_report_of_the_shipped_les_tables_pairs_every_case_with_the_column() {
    let les_cases: usize = LES_TABLES
        .iter()
        .map(|t| {
            let text = std::fs::read_to_string(root().join(t)).unwrap();
            text.lines()
                .skip(1)
                .filter(|l| !l.trim().is_empty())
                .count()
        })
        .sum();
    let dir = |t: &str| t.trim_end_matches("/table.csv").to_string();
    let les = LES_TABLES.map(dir).join("+");
    let column = COLUMN_ON_LES_GRID_TABLES.join("+");
    let section = les_against_column_section(&les, &column);
    let rows: Vec<&str> = section.lines().filter(|l| l.starts_with("| 0.")).collect();
    assert_eq!(rows.len(), les_cases, "{section}");
    for r in &rows {
        let cells: Vec<&str> = r.split('|').map(str::trim).collect();
        let q_column: f64 = cells[7]
            .parse()
            .unwrap_or_else(|_| panic!("no column Q: {r}"));
        assert!(q_column > 0.0, "{r}");
    }
    assert!(
        section.contains(&format!("RMS over {les_cases} cases: ΔQ")),
        "{section}"
    );
    assert!(!section.contains("have no row"), "{section}");

    let without_sorting = COLUMN_ON_LES_GRID_TABLES[..3].join("+");
    let section = les_against_column_section(&les, &without_sorting);
    let paired = section.lines().filter(|l| l.starts_with("| 0.")).count();
    assert_eq!(paired, les_cases - 2, "{section}");
    let unpaired = section
        .lines()
        .find(|l| l.starts_with("2 LES case(s) have no row in this column table"))
        .unwrap_or_else(|| panic!("{section}"));
    for u in ["u* = 0.40", "u* = 0.80"] {
        assert!(
            unpaired.contains(&format!("{u}, ⟨d⟩ = 200 µm, σ_d = 150 µm, φ = 0e0 J")),
            "{unpaired}"
        );
    }
}

/// `fit` of each shipped table gives its shipped coefficients byte for byte:
/// the column table and the LES tables.
#[test]
fn fit_on_the_shipped_table_reproduces_the_shipped_coefficients() {
    for (tables, dir) in [
        (&["data/column-sweep/table.csv"][..], "data/column-fit"),
        (&LES_TABLES[..], "data/les-fit"),
    ] {
        let out = run_on_shipped_table("fit", tables, &[]);
        for file in ["coefficients.csv", "coefficients.json"] {
            let made = std::fs::read_to_string(out.path().join(file)).unwrap();
            let shipped = std::fs::read_to_string(root().join(dir).join(file)).unwrap();
            assert!(made == shipped, "{file} differs from {dir}/{file}");
        }
    }
}

/// `parameterise` of each shipped table gives its shipped constants and
/// LOBO errors (to 1e-9) and exports: the column table and the LES tables.
#[test]
fn parameterise_on_the_shipped_table_reproduces_the_shipped_constants() {
    check_shipped_parameterisation(
        &["data/column-sweep/table.csv"],
        &[],
        "data/column-parameterisation",
    );
    check_shipped_parameterisation(&LES_TABLES, &[], "data/les-parameterisation");
}

fn check_shipped_parameterisation(table: &[&str], args: &[&str], dir: &str) {
    let out = run_on_shipped_table("parameterise", table, args);
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let made = read(&out.path().join("parameterisation.json"));
    let shipped = read(&root().join(dir).join("parameterisation.json"));
    assert_eq!(made["chosen"]["name"], shipped["chosen"]["name"]);
    let made_c = made["candidates"].as_array().unwrap();
    let shipped_c = shipped["candidates"].as_array().unwrap();
    assert_eq!(made_c.len(), shipped_c.len());
    for (m, s) in made_c.iter().zip(shipped_c) {
        let (mk, sk) = (&m["fit"]["constants"], &s["fit"]["constants"]);
        for (a, b) in mk.as_array().unwrap().iter().zip(sk.as_array().unwrap()) {
            assert_eq!(a["name"], b["name"]);
            let (x, y) = (a["value"].as_f64().unwrap(), b["value"].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * y.abs(),
                "{} {}: {x} against shipped {y}",
                m["name"],
                a["name"]
            );
        }
        let (x, y) = (
            m["lobo"]["rmse_kg_m_s"].as_f64().unwrap(),
            s["lobo"]["rmse_kg_m_s"].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 1e-9 * y, "{} LOBO RMSE", m["name"]);
    }
    for f in [
        "saltation_flux.f90",
        "saltation_flux.c",
        "saltation_flux.h",
        "saltation_flux.py",
    ] {
        assert!(root().join(dir).join(f).is_file(), "shipped {dir}/{f}");
    }
}

/// The shipped calibrations are what `calibrate` makes of their shipped LES
/// tables and column runs (found on disk: a rerun runs nothing new), and one
/// of each one's column runs at the calibrated value is what the code
/// computes today: the heavy-parcel fit of the isotropic intensity, the
/// light-parcel fit of the vertical share, and the light-parcel fits of the
/// isotropic intensity on the log-law friction velocity (LES windows from
/// their `auto` start, and from 150 s).
#[test]
fn the_shipped_calibration_is_reproduced_by_the_search_and_its_runs() {
    check_shipped_calibration(
        "column-calibration",
        &["--exclude", "c0000"],
        "flow.turbulence_intensity",
    );
    check_shipped_calibration(
        "column-calibration-light-vertical",
        &["--key", "flow.turbulence_vertical_share"],
        "flow.turbulence_vertical_share",
    );
    check_shipped_calibration(
        "column-calibration-light-log",
        &["--friction", "log-law"],
        "flow.turbulence_intensity",
    );
    check_shipped_calibration(
        "column-calibration-light-late",
        &["--friction", "log-law"],
        "flow.turbulence_intensity",
    );
}

fn check_shipped_calibration(name: &str, args: &[&str], key: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let shipped = root().join("data").join(name);
    let copy = tmp.path().join("cal");
    let o = Command::new("cp")
        .arg("-r")
        .arg(&shipped)
        .arg(&copy)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = Command::new(env!("CARGO_BIN_EXE_saltation"))
        .current_dir(root())
        .env("CI", "1")
        .arg("calibrate")
        .arg(copy.join("les-table.csv"))
        .args(["--sweep", "validation/sweeps/column-on-les-grid.toml"])
        .args(args)
        .arg("--out")
        .arg(&copy)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("calibration.json")).unwrap())
            .unwrap()
    };
    let (a, b) = (json(&shipped), json(&copy));
    for key in [
        "value",
        "train",
        "held_back",
        "train_at_reference",
        "held_back_at_reference",
        "evaluations",
        "column_runs_wall_time_s",
    ] {
        assert_eq!(a[key], b[key], "{name}: {key}");
    }
    for file in ["cases.csv", "evaluations.csv"] {
        assert_eq!(
            std::fs::read_to_string(shipped.join(file)).unwrap(),
            std::fs::read_to_string(copy.join(file)).unwrap(),
            "{name}: {file}"
        );
    }
    // One held-back case rerun at the calibrated value, bit for bit.
    let value = a["value"].as_f64().unwrap();
    let dir = root().join("validation/sweeps");
    let text = std::fs::read_to_string(dir.join("column-on-les-grid.toml")).unwrap();
    let set = [format!("{key}={value:e}")];
    let sweep = Sweep::parse(&text, "column-on-les-grid.toml", &dir, &set).unwrap();
    let cases = std::fs::read_to_string(shipped.join("cases.csv")).unwrap();
    let mut lines = cases.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row: Vec<&str> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|r| r[col("role")] == "held-back")
        .expect("a held-back case");
    let case = sweep
        .cases
        .iter()
        .find(|c| c.id == row[col("column_case")])
        .unwrap();
    let s = saltation::sim::run_scene(&case.scene, &mut |_| {}).unwrap();
    assert_eq!(row[col("Q_column_kg_m_s")], format!("{:e}", s.summary.q));
    // A log-law calibration names its friction columns u_star_eq_log_*.
    let (header_u, u_star_eq) = if args.contains(&"log-law") {
        ("u_star_eq_log_column_m_s", s.summary.u_star_eq_log)
    } else {
        ("u_star_eq_column_m_s", s.summary.u_star_eq)
    };
    assert_eq!(row[col(header_u)], format!("{u_star_eq:e}"));
}

/// The shipped LES table (data/les-table, run by its pinned binary) is what
/// this code computes: the first half second of a shipped case (about 180
/// steps), rerun from its sweep file, gives the samples of its committed
/// series bit for bit. The case is a cohesive, poly-disperse bed (S4:
/// σ_d = 100 µm, φ = 1e-10 J, u* = 0.4), so sampling, spreading, the LASD
/// closure, the size draws and the cohesive splash all take part. A change of the LES's numerics that
/// is meant to change its bits fails here: the table then belongs to its
/// pinned commit only, which the change must say (data/README.md), and this
/// test moves to a case that the new code made.
#[test]
fn the_start_of_a_shipped_les_case_is_reproduced_bit_for_bit() {
    let dir = root().join("validation/sweeps");
    let file = "les-table.toml";
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let sweep = Sweep::parse(&text, &format!("validation/sweeps/{file}"), &dir, &[]).unwrap();
    let case = sweep.cases.iter().find(|c| c.id == "c0003").unwrap();
    let scene = case
        .scene
        .with_overrides(&[
            "run.duration=0.55".to_string(),
            "run.window=0.5".to_string(),
            "run.checkpoint_interval=0".to_string(),
            "run.stop_when_steady=false".to_string(),
        ])
        .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let scene_file = tmp.path().join("scene.toml");
    std::fs::write(&scene_file, scene.to_toml()).unwrap();
    let made = rerun_series(&scene_file, &[]);
    let shipped = std::fs::read_to_string(root().join("data/les-table/series/c0003.csv")).unwrap();
    let compared = assert_series_start(&made, &shipped, 0.55);
    assert!(compared >= 2, "compared {compared} samples");
}

/// The shipped reference column of `validation/grain-diffusivity.py`
/// (data/column-d100-u08-7mm-240s, a `saltation run` with its command in
/// data/README.md) is what this code computes: its first 3 s, rerun from
/// its own scene.toml, give the rows of its committed series bit for bit.
#[test]
fn the_start_of_the_shipped_reference_column_run_is_reproduced_bit_for_bit() {
    let dir = root().join("data/column-d100-u08-7mm-240s");
    let made = rerun_series(&dir.join("scene.toml"), &["run.duration=3", "run.window=1"]);
    let shipped = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let compared = assert_series_start(&made, &shipped, 3.0);
    assert!(compared >= 100, "compared {compared} samples");
}

/// `saltation run SCENE --set KEY=VALUE...` into a scratch directory; its
/// timeseries.csv.
fn rerun_series(scene_file: &Path, sets: &[&str]) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut command = Command::new(env!("CARGO_BIN_EXE_saltation"));
    command
        .current_dir(root())
        .env("CI", "1")
        .arg("run")
        .arg(scene_file)
        .arg("--out")
        .arg(&out);
    for set in sets {
        command.args(["--set", set]);
    }
    let o = command.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out.join("timeseries.csv")).unwrap()
}

/// Every sample of the `shipped` series up to `t_end` [s] is a row of the
/// rerun's series `made` at the same time, the same text (a sweep's shipped
/// series keeps every 0.5 s, a run's every step); how many were compared.
fn assert_series_start(made: &str, shipped: &str, t_end: f64) -> usize {
    let (mut made_lines, mut shipped_lines) = (made.lines(), shipped.lines());
    assert_eq!(made_lines.next(), shipped_lines.next(), "series header");
    let made_rows: Vec<&str> = made_lines.collect();
    let mut compared = 0;
    for row in shipped_lines {
        let time = row.split(',').next().unwrap();
        if time.parse::<f64>().unwrap() > t_end {
            break;
        }
        let mine = made_rows
            .iter()
            .find(|r| r.split(',').next() == Some(time))
            .unwrap_or_else(|| panic!("no sample at t = {time} s in the rerun"));
        assert_eq!(*mine, row, "the sample at t = {time} s");
        compared += 1;
    }
    compared
}
