//! The sweep table (`table.csv`, and each finished case's `cases/<id>.csv`):
//! one row per case, its id, its inputs (the swept scene keys, as the sweep
//! file wrote them) and its outputs, the typed [`CaseOutputs`]. The sweep
//! writes rows through it and the report reads them back through it, so the
//! columns are named once.

use crate::io::IoError;
use crate::sim::Summary;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A column of the sweep table after the inputs: its header name and the
/// `summary.json` field it holds (whose unit and meaning it shares).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputColumn {
    pub name: &'static str,
    pub summary_key: &'static str,
}

const fn col(name: &'static str, summary_key: &'static str) -> OutputColumn {
    OutputColumn { name, summary_key }
}

/// Output columns of a sweep table, after the inputs, in the order of
/// [`CaseOutputs`]'s fields (a test holds the two together). New columns go
/// at the end, so readers of older tables (which lack them) keep working.
/// `turbulence` is whether the run's grains felt the column's stochastic
/// turbulence (`true`/`false`, [`Summary::turbulence`]).
pub const OUTPUT_COLUMNS: &[OutputColumn] = &[
    col("Q_kg_m_s", "Q"),
    col("Q_sd_kg_m_s", "Q_sd"),
    col("u_star_eq_m_s", "u_star_eq"),
    col("u_star_eq_sd_m_s", "u_star_eq_sd"),
    col("mass_aloft_kg_m2", "mass_aloft"),
    col("z50_m", "z50_m"),
    col("z95_m", "z95_m"),
    col("near_bed_speed_m_s", "near_bed_speed"),
    col("steady", "steady"),
    col("time_to_steady_s", "time_to_steady_s"),
    col("simulated_s", "simulated_s"),
    col("wall_time_s", "wall_time_s"),
    col("model", "model"),
    col("version", "version"),
    col("seed", "seed"),
    col("u_star_eq_log_m_s", "u_star_eq_log"),
    col("u_star_eq_log_sd_m_s", "u_star_eq_log_sd"),
    col("log_law_height_m", "log_law_height_m"),
    col("turbulence", "turbulence"),
    col("Q_total_kg_m_s", "q_total"),
    col("suspended_fraction", "suspended_fraction"),
    col("parcel_mass_kg", "parcel_mass"),
    col("Q_se_kg_m_s", "Q_se"),
    col("u_star_eq_se_m_s", "u_star_eq_se"),
    col("window_start_s", "window_start_s"),
];

/// The outputs of one case as the sweep table holds them ([`OUTPUT_COLUMNS`];
/// units and meanings as in [`Summary`]). Numbers are written `{:e}` (exact
/// round trip), the wall time to the millisecond. Read back, a column that
/// an older or hand-made table lacks is NaN (numbers), empty (text) or `None`
/// — except Q and u\*,eq, without which a row means nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseOutputs {
    #[serde(rename = "Q_kg_m_s", with = "crate::io::sci")]
    pub q: f64,
    #[serde(rename = "Q_sd_kg_m_s", with = "sci_or_nan", default = "nan")]
    pub q_sd: f64,
    #[serde(rename = "u_star_eq_m_s", with = "crate::io::sci")]
    pub u_star_eq: f64,
    #[serde(rename = "u_star_eq_sd_m_s", with = "sci_or_nan", default = "nan")]
    pub u_star_eq_sd: f64,
    #[serde(rename = "mass_aloft_kg_m2", with = "sci_or_nan", default = "nan")]
    pub mass_aloft: f64,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub z50_m: f64,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub z95_m: f64,
    #[serde(rename = "near_bed_speed_m_s", with = "sci_or_nan", default = "nan")]
    pub near_bed_speed: f64,
    #[serde(default)]
    pub steady: Option<bool>,
    /// Empty where the run never became steady.
    #[serde(with = "sci_option", default)]
    pub time_to_steady_s: Option<f64>,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub simulated_s: f64,
    #[serde(
        serialize_with = "millis",
        deserialize_with = "sci_or_nan::deserialize"
    )]
    #[serde(default = "nan")]
    pub wall_time_s: f64,
    #[serde(default)]
    pub model: String,
    #[serde(default)]
    pub version: String,
    #[serde(default)]
    pub seed: Option<i64>,
    #[serde(rename = "u_star_eq_log_m_s", with = "sci_or_nan", default = "nan")]
    pub u_star_eq_log: f64,
    #[serde(rename = "u_star_eq_log_sd_m_s", with = "sci_or_nan", default = "nan")]
    pub u_star_eq_log_sd: f64,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub log_law_height_m: f64,
    #[serde(default)]
    pub turbulence: Option<bool>,
    #[serde(rename = "Q_total_kg_m_s", with = "sci_or_nan", default = "nan")]
    pub q_total: f64,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub suspended_fraction: f64,
    #[serde(rename = "parcel_mass_kg", with = "sci_or_nan", default = "nan")]
    pub parcel_mass: f64,
    #[serde(rename = "Q_se_kg_m_s", with = "sci_or_nan", default = "nan")]
    pub q_se: f64,
    #[serde(rename = "u_star_eq_se_m_s", with = "sci_or_nan", default = "nan")]
    pub u_star_eq_se: f64,
    #[serde(with = "sci_or_nan", default = "nan")]
    pub window_start_s: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// A number in the `{:e}` format; read back, an empty cell is NaN, as a
/// missing column is (a case written before its column existed, assembled
/// into a newer table: `sweep::dir::done_cases`).
mod sci_or_nan {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        crate::io::sci::serialize(x, s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        let text = String::deserialize(d)?;
        if text.trim().is_empty() {
            return Ok(f64::NAN);
        }
        text.trim()
            .parse()
            .map_err(|_| serde::de::Error::custom(format!("`{text}` is not a number")))
    }
}

/// Wall time to the millisecond: more digits would only be noise.
fn millis<S: serde::Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{x:.3}"))
}

/// An optional number in the `{:e}` format, empty for none.
mod sci_option {
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match x {
            Some(t) => s.serialize_str(&crate::io::num(*t)),
            None => s.serialize_str(""),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        let text = String::deserialize(d)?;
        match text.trim() {
            "" => Ok(None),
            t => t
                .parse()
                .map(Some)
                .map_err(|_| D::Error::custom(format!("`{text}` is not a number"))),
        }
    }
}

impl CaseOutputs {
    /// The outputs of a finished run.
    pub fn of(s: &Summary) -> Self {
        CaseOutputs {
            q: s.q,
            q_sd: s.q_sd,
            u_star_eq: s.u_star_eq,
            u_star_eq_sd: s.u_star_eq_sd,
            mass_aloft: s.mass_aloft,
            z50_m: s.z50_m,
            z95_m: s.z95_m,
            near_bed_speed: s.near_bed_speed,
            steady: Some(s.steady),
            time_to_steady_s: s.time_to_steady_s,
            simulated_s: s.simulated_s,
            wall_time_s: s.wall_time_s,
            model: s.model.clone(),
            version: s.version.clone(),
            seed: Some(s.seed),
            u_star_eq_log: s.u_star_eq_log,
            u_star_eq_log_sd: s.u_star_eq_log_sd,
            log_law_height_m: s.log_law_height_m,
            turbulence: Some(s.turbulence),
            q_total: s.q_total,
            suspended_fraction: s.suspended_fraction,
            parcel_mass: s.parcel_mass,
            q_se: s.q_se,
            u_star_eq_se: s.u_star_eq_se,
            window_start_s: s.window_start_s,
        }
    }

    /// The table's cells of these outputs, in [`OUTPUT_COLUMNS`] order.
    pub fn fields(&self) -> Vec<String> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        // Into memory, from plain numbers and strings: cannot fail.
        w.serialize(self).expect("serialize to memory");
        let bytes = w.into_inner().expect("flush to memory");
        let record = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(&bytes[..])
            .into_records()
            .next()
            .expect("one record written")
            .expect("the csv crate reads what it wrote");
        record.iter().map(str::to_string).collect()
    }
}

/// One row of a sweep table, read back.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseRow {
    /// The case id (`c0007`), empty where the table has no `case` column.
    pub case: String,
    /// The input columns (every column neither `case` nor an output), as
    /// (scene key, text), in file order.
    pub inputs: Vec<(String, String)>,
    pub outputs: CaseOutputs,
}

impl CaseRow {
    /// The number given for the scene key `key`, or `default` where the
    /// table does not sweep it (then the case had the scene's value).
    pub fn input_or(&self, key: &str, default: f64) -> f64 {
        self.inputs
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.trim().parse().ok())
            .unwrap_or(default)
    }
}

/// Every row of the sweep table at `path`, typed; an error names the file,
/// the line and the column.
pub fn read_case_rows(path: &Path) -> Result<Vec<CaseRow>, IoError> {
    let format = |reason: String| IoError::Format {
        path: path.display().to_string(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(crate::io::io_err(path))?;
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().map_err(|e| format(e.to_string()))?.clone();
    let is_output = |h: &str| OUTPUT_COLUMNS.iter().any(|c| c.name == h);
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let record = record.map_err(|e| format(format!("line {line}: {e}")))?;
        let outputs: CaseOutputs = record
            .deserialize(Some(&header))
            .map_err(|e| format(format!("line {line}: {e}")))?;
        let mut case = String::new();
        let mut inputs = Vec::new();
        for (h, v) in header.iter().zip(record.iter()) {
            if h == "case" {
                case = v.to_string();
            } else if !is_output(h) {
                inputs.push((h.to_string(), v.to_string()));
            }
        }
        rows.push(CaseRow {
            case,
            inputs,
            outputs,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outputs() -> CaseOutputs {
        CaseOutputs {
            q: 0.01415,
            q_sd: 2.26e-3,
            u_star_eq: 0.1782,
            u_star_eq_sd: 3.3e-3,
            mass_aloft: 0.0121,
            z50_m: 0.0061,
            z95_m: 0.0305,
            near_bed_speed: 1.041,
            steady: Some(true),
            time_to_steady_s: None,
            simulated_s: 480.0,
            wall_time_s: 5608.123456,
            model: "les".into(),
            version: "0.1.0".into(),
            seed: Some(7),
            u_star_eq_log: 0.1704,
            u_star_eq_log_sd: 2e-3,
            log_law_height_m: 0.0076,
            turbulence: Some(false),
            q_total: 0.0142,
            suspended_fraction: 0.0,
            parcel_mass: 1.4e-5,
            q_se: 4.1e-4,
            u_star_eq_se: 2e-4,
            window_start_s: 420.0,
        }
    }

    #[test]
    fn the_fields_follow_output_columns_in_name_and_order() {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(outputs()).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let names: Vec<&str> = OUTPUT_COLUMNS.iter().map(|c| c.name).collect();
        assert_eq!(header, names);
        assert_eq!(outputs().fields().len(), names.len());
    }

    #[test]
    fn numbers_round_trip_exactly_and_wall_time_keeps_milliseconds() {
        let o = outputs();
        let f = o.fields();
        assert_eq!(f[0], "1.415e-2");
        assert_eq!(f[9], "", "never steady: an empty cell");
        assert_eq!(f[11], "5608.123");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table.csv");
        let mut text = String::from("case,forcing.u_star,");
        text.push_str(
            &OUTPUT_COLUMNS
                .iter()
                .map(|c| c.name)
                .collect::<Vec<_>>()
                .join(","),
        );
        text.push_str(&format!("\nc0001,0.4,{}\n", f.join(",")));
        std::fs::write(&path, text).unwrap();
        let rows = read_case_rows(&path).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].case, "c0001");
        assert_eq!(
            rows[0].inputs,
            vec![("forcing.u_star".into(), "0.4".into())]
        );
        assert_eq!(rows[0].input_or("forcing.u_star", 0.0), 0.4);
        assert_eq!(rows[0].input_or("bed.diameter_sd", 1e-4), 1e-4);
        let back = &rows[0].outputs;
        assert_eq!(back.wall_time_s, 5608.123);
        assert_eq!(
            CaseOutputs {
                wall_time_s: o.wall_time_s,
                ..back.clone()
            },
            o
        );
    }

    #[test]
    fn a_table_without_optional_columns_reads_with_nan_and_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table.csv");
        std::fs::write(
            &path,
            "case,forcing.u_star,Q_kg_m_s,u_star_eq_m_s,model\nc0,0.4,1e-2,0.2,column\n",
        )
        .unwrap();
        let rows = read_case_rows(&path).unwrap();
        let o = &rows[0].outputs;
        assert_eq!((o.q, o.u_star_eq, o.model.as_str()), (1e-2, 0.2, "column"));
        assert!(o.z95_m.is_nan() && o.u_star_eq_log.is_nan());
        assert_eq!((o.steady, o.seed, o.turbulence), (None, None, None));
    }

    #[test]
    fn a_bad_cell_names_the_file_line_and_value() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table.csv");
        std::fs::write(
            &path,
            "case,Q_kg_m_s,u_star_eq_m_s\nc0,1e-2,0.2\nc1,lots,0.2\n",
        )
        .unwrap();
        let e = read_case_rows(&path).unwrap_err().to_string();
        assert!(
            e.contains("table.csv") && e.contains("line 3") && e.contains("`lots`"),
            "{e}"
        );
    }
}
