//! NetCDF outputs read back exactly what the CSV and JSON outputs hold, with
//! units on every number (`run.nc` of a run, `table.nc` of a sweep).

mod common;

use saltation::io::netcdf::{self, Attribute, Data};
use std::path::Path;

fn numbers(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let (header, rows) = saltation::io::read_csv(path).unwrap();
    let cols = (0..header.len())
        .map(|j| rows.iter().map(|r| r[j].parse::<f64>().unwrap()).collect())
        .collect();
    (header, cols)
}

fn f64s<'a>(nc: &'a netcdf::ReadBack, name: &str) -> &'a [f64] {
    match nc.data(name) {
        Some(Data::F64(x)) => x,
        other => panic!("{name}: {other:?}"),
    }
}

fn text_attr(nc: &netcdf::ReadBack, var: &str, name: &str) -> String {
    match nc.attribute(var, name) {
        Some(Attribute::Text(t)) => t.clone(),
        other => panic!("{var}.{name}: {other:?}"),
    }
}

#[test]
fn run_nc_holds_the_run_directory_exactly_with_units() {
    let scene = common::scene(&[
        "run.duration=1",
        "run.window=0.5",
        "numerics.parcel_mass=2e-3",
    ]);
    let out = saltation::sim::run_scene(&scene, &mut |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    saltation::run_files::write_run(dir.path(), &scene, &out).unwrap();
    let nc = netcdf::read(&dir.path().join("run.nc")).unwrap();
    // Profiles: every CSV column, bit for bit, on the coordinate z.
    let (header, cols) = numbers(&dir.path().join("profiles.csv"));
    for (h, col) in header.iter().zip(&cols) {
        let name = h
            .strip_suffix("_kg_m3")
            .or(h.strip_suffix("_kg_m2_s"))
            .or(h.strip_suffix("_m_s"))
            .or(h.strip_suffix("_m"))
            .unwrap();
        assert_eq!(f64s(&nc, name), &col[..], "{h}");
    }
    assert_eq!(text_attr(&nc, "z", "units"), "m");
    assert_eq!(text_attr(&nc, "z", "axis"), "Z");
    assert_eq!(text_attr(&nc, "concentration", "units"), "kg m-3");
    // The time series on t.
    let (header, cols) = numbers(&dir.path().join("timeseries.csv"));
    assert_eq!(header[0], "t_s");
    assert_eq!(f64s(&nc, "t"), &cols[0][..]);
    assert_eq!(
        f64s(&nc, "series_Q"),
        &cols[header.iter().position(|h| h == "Q_kg_m_s").unwrap()][..]
    );
    assert_eq!(text_attr(&nc, "series_Q", "units"), "kg m-1 s-1");
    // Every number of summary.json is a scalar with a unit; texts are global.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    for (key, value) in summary.as_object().unwrap() {
        match value {
            serde_json::Value::Number(x) => {
                assert_eq!(f64s(&nc, key), [x.as_f64().unwrap()], "{key}");
                let (units, _) = saltation::sim::summary_field(key)
                    .unwrap_or_else(|| panic!("summary field {key} has no unit"));
                assert_eq!(
                    text_attr(&nc, key, "units"),
                    saltation::io::netcdf::cf_units(units),
                    "{key}"
                );
            }
            serde_json::Value::Bool(b) => {
                assert_eq!(nc.data(key), Some(&Data::Flag(vec![*b])), "{key}")
            }
            serde_json::Value::String(t) => assert!(
                nc.global
                    .contains(&(key.clone(), Attribute::Text(t.clone()))),
                "{key}"
            ),
            serde_json::Value::Null => assert_eq!(f64s(&nc, key), [netcdf::FILL], "{key}"),
            _ => {}
        }
    }
    assert!(nc
        .global
        .contains(&("Conventions".into(), Attribute::Text("CF-1.8".into()))));
}

#[test]
fn table_nc_holds_the_sweep_table_cell_by_cell() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sweep.toml");
    std::fs::write(
        &file,
        "set = [\"run.window=0.5\", \"run.duration=1\", \"numerics.parcel_mass=2e-3\", \"numerics.dt=4e-3\"]\n\
         [axes]\n\"forcing.u_star\" = [0.35, 0.5]\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = common::saltation()
        .arg("sweep")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .env("CI", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = saltation::io::read_csv(&out.join("table.csv")).unwrap();
    let nc = netcdf::read(&out.join("table.nc")).unwrap();
    for (j, h) in header.iter().enumerate() {
        let cells: Vec<&str> = rows.iter().map(|r| r[j].as_str()).collect();
        match nc.data(h).unwrap_or_else(|| panic!("{h} missing")) {
            Data::F64(x) => {
                let expected: Vec<f64> = cells
                    .iter()
                    .map(|c| {
                        if c.is_empty() {
                            netcdf::FILL
                        } else {
                            c.parse().unwrap()
                        }
                    })
                    .collect();
                assert_eq!(x, &expected, "{h}");
                assert!(nc.attribute(h, "units").is_some(), "{h} has no unit");
            }
            Data::Flag(b) => assert_eq!(
                b,
                &cells.iter().map(|c| *c == "true").collect::<Vec<_>>(),
                "{h}"
            ),
            Data::Text(t) => assert_eq!(t, &cells, "{h}"),
        }
    }
    assert_eq!(text_attr(&nc, "forcing.u_star", "units"), "m s-1");
    assert_eq!(text_attr(&nc, "Q_kg_m_s", "units"), "kg m-1 s-1");
}

#[test]
fn every_output_column_and_summary_field_has_its_metadata() {
    for c in saltation::sweep::OUTPUT_COLUMNS {
        assert!(
            saltation::sweep::column_meta(c.name).is_some(),
            "{} (summary field {}) has no unit",
            c.name,
            c.summary_key
        );
    }
    let summary = serde_json::to_value(
        saltation::sim::run_scene(
            &common::scene(&["run.duration=0.2", "run.window=0.1"]),
            &mut |_| {},
        )
        .unwrap()
        .summary,
    )
    .unwrap();
    for key in summary.as_object().unwrap().keys() {
        assert!(
            saltation::sim::summary_field(key).is_some(),
            "summary field {key} has no unit"
        );
    }
}
