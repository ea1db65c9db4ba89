//! Reading a sweep table (`table.csv`) into validated rows.
//!
//! Columns used: `case` (optional string id), every *dotted* column (scene keys
//! such as `bed.mean_diameter`: the inputs), `Q_kg_m_s`, `Q_sd_kg_m_s`
//! (optional), `u_star_eq_m_s`, and the provenance columns `model`, `version`
//! and `turbulence` (optional; `true` or `false`, tables written before it
//! existed lack it). Every other column is ignored and never parsed.

use std::fmt;
use std::path::Path;

use serde::Serialize;

use super::FitError;
use crate::models::{DEFAULT_AIR_DENSITY, DEFAULT_GRAVITY};

/// Column of the imposed friction velocity u\* [m s⁻¹].
pub const U_STAR: &str = "forcing.u_star";
/// Column of the integrated mass flux Q [kg m⁻¹ s⁻¹].
pub const Q: &str = "Q_kg_m_s";
/// Column of the standard deviation of Q [kg m⁻¹ s⁻¹].
pub const Q_SD: &str = "Q_sd_kg_m_s";
/// Column of the standard error of Q [kg m⁻¹ s⁻¹] (`saltation merge --window`).
pub const Q_SE: &str = "Q_se_kg_m_s";
/// Column of the equilibrium surface friction velocity u\*,eq [m s⁻¹].
pub const U_STAR_EQ: &str = "u_star_eq_m_s";
/// The log-law friction velocity of the mean wind at the reference height
/// (docs/model.md (7.2)): optional.
pub const U_STAR_EQ_LOG: &str = "u_star_eq_log_m_s";
/// Column of the mean grain diameter ⟨d⟩ \[m\].
pub const DIAMETER: &str = "bed.mean_diameter";
/// Column of the grain-diameter standard deviation σ_d \[m\].
pub const DIAMETER_SD: &str = "bed.diameter_sd";
/// Column of the air density ρ_f [kg m⁻³].
pub const AIR_DENSITY: &str = "fluid.density";
/// Column of gravity g [m s⁻²].
pub const GRAVITY: &str = "fluid.gravity";
/// Column of whether the run's grains felt the column's stochastic turbulence.
pub const TURBULENCE: &str = "turbulence";

/// The value of one input (dotted) column in one row.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum KeyValue {
    /// A number (compared exactly).
    Number(f64),
    /// Anything that does not parse as a number (e.g. `auto`).
    Text(String),
}

impl fmt::Display for KeyValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyValue::Number(x) => write!(f, "{x}"),
            KeyValue::Text(s) => write!(f, "{s}"),
        }
    }
}

/// One validated row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    /// Line of the row in the file (the header is line 1).
    pub line: u64,
    /// The `case` id, when the table has one.
    pub case: Option<String>,
    /// Values of [`Table::key_columns`], in that order.
    pub key: Vec<KeyValue>,
    /// u\* [m s⁻¹] (> 0).
    pub u_star: f64,
    /// Q [kg m⁻¹ s⁻¹] (finite).
    pub q: f64,
    /// Standard deviation of Q [kg m⁻¹ s⁻¹] (≥ 0), when the table has the column
    /// and the field is not empty.
    pub q_sd: Option<f64>,
    /// Standard error of Q [kg m⁻¹ s⁻¹] (≥ 0), counting the record's
    /// correlation, when the table has the column (`saltation merge
    /// --window`) and the field is not empty.
    pub q_se: Option<f64>,
    /// u\*,eq [m s⁻¹] (≥ 0).
    pub u_star_eq: f64,
    /// u\*,eq,log, the log-law friction velocity of the mean wind at the
    /// reference height [m s⁻¹] (≥ 0), when the table has the column and
    /// the field is not empty.
    pub u_star_eq_log: Option<f64>,
    /// ⟨d⟩ \[m\] (> 0).
    pub diameter: f64,
    /// σ_d \[m\] (≥ 0; 0 when the table has no such column).
    pub diameter_sd: f64,
    /// ρ_f [kg m⁻³] (> 0; 1.34 when the table has no such column).
    pub air_density: f64,
    /// g [m s⁻²] (> 0; 9.81 when the table has no such column).
    pub gravity: f64,
    /// The `model` column (provenance).
    pub model: Option<String>,
    /// The `version` column (provenance).
    pub version: Option<String>,
    /// The `turbulence` column: whether the run's grains felt the column's
    /// stochastic turbulence (`None` when the table has no such column).
    pub turbulence: Option<bool>,
}

/// A validated sweep table.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Where it came from (for messages and provenance).
    pub source: String,
    /// The dotted input columns except `forcing.u_star`, in file order: the
    /// distinct combinations of their values are the beds.
    pub key_columns: Vec<String>,
    /// Whether the table has a `Q_sd_kg_m_s` column.
    pub has_q_sd: bool,
    /// The rows, in file order.
    pub rows: Vec<TableRow>,
}

/// Read and validate the sweep table at `path`.
pub fn read_table(path: &Path) -> Result<Table, FitError> {
    let source = path.display().to_string();
    let text = std::fs::read(path).map_err(|e| FitError::Io {
        path: source.clone(),
        reason: e.to_string(),
    })?;
    let text = String::from_utf8(text).map_err(|e| FitError::Io {
        path: source.clone(),
        reason: format!("not UTF-8 text: {e}"),
    })?;
    parse_table(&text, &source)
}

/// Read the sweep tables at `paths` as one table: every row of each, in
/// order, its key cells in the first table's column order. This is how the
/// cases of two sweeps (say a bed added after a sweep started, whose
/// directory is fingerprinted by its cases and takes no new one) are fitted
/// together. The tables must vary the same scene keys, because a bed is a
/// combination of their values; a bed at a u\* that an earlier table already
/// holds is refused (the same case given twice would count twice). With two
/// tables or more each case id is prefixed by its table's directory name
/// (`les-bonds-long/c0000`), so ids stay unique and name their source; the
/// line numbers stay those of each row's own file.
pub fn read_tables(paths: &[std::path::PathBuf]) -> Result<Table, FitError> {
    let (first, rest) = paths.split_first().ok_or_else(|| FitError::Empty {
        path: String::new(),
        what: "no table named".into(),
    })?;
    let mut table = read_table(first)?;
    if rest.is_empty() {
        return Ok(table);
    }
    let prefix = |path: &Path, rows: &mut [TableRow]| {
        let name = table_label(path);
        for r in rows {
            if let Some(c) = &mut r.case {
                *c = format!("{name}/{c}");
            }
        }
    };
    prefix(first, &mut table.rows);
    let mut sources = vec![table.source.clone()];
    for path in rest {
        let mut next = read_table(path)?;
        let mut mine = table.key_columns.clone();
        let mut theirs = next.key_columns.clone();
        mine.sort();
        theirs.sort();
        if mine != theirs {
            return Err(FitError::KeysDiffer {
                path: next.source.clone(),
                columns: next.key_columns.join(", "),
                first: table.source.clone(),
                first_columns: table.key_columns.join(", "),
            });
        }
        let order: Vec<usize> = table
            .key_columns
            .iter()
            .map(|k| next.key_columns.iter().position(|n| n == k).unwrap_or(0))
            .collect();
        prefix(path, &mut next.rows);
        for mut r in next.rows {
            r.key = order.iter().map(|&i| r.key[i].clone()).collect();
            if let Some(prev) = table
                .rows
                .iter()
                .find(|p| p.key == r.key && p.u_star == r.u_star)
            {
                return Err(FitError::DuplicateCase {
                    path: next.source.clone(),
                    line: r.line,
                    u_star: r.u_star,
                    earlier: prev
                        .case
                        .clone()
                        .unwrap_or_else(|| format!("line {}", prev.line)),
                });
            }
            table.rows.push(r);
        }
        table.has_q_sd &= next.has_q_sd;
        sources.push(next.source);
    }
    table.source = sources.join(" + ");
    Ok(table)
}

/// The name [`read_tables`] gives a table's cases (`les-bonds-long` for
/// `data/les-bonds-long/table.csv`): its directory's name, else its file
/// stem, else the path.
pub fn table_label(path: &Path) -> String {
    path.parent()
        .and_then(|d| d.file_name())
        .or_else(|| path.file_stem())
        .map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().to_string(),
        )
}

struct Columns {
    case: Option<usize>,
    u_star: usize,
    q: usize,
    q_sd: Option<usize>,
    q_se: Option<usize>,
    u_star_eq: usize,
    u_star_eq_log: Option<usize>,
    diameter: usize,
    diameter_sd: Option<usize>,
    air_density: Option<usize>,
    gravity: Option<usize>,
    model: Option<usize>,
    version: Option<usize>,
    turbulence: Option<usize>,
    keys: Vec<usize>,
}

/// Parse and validate a sweep table from CSV text; `source` names it in errors.
pub fn parse_table(text: &str, source: &str) -> Result<Table, FitError> {
    let path = source.to_string();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| csv_error(&path, &e))?.clone();
    if headers.iter().all(|h| h.is_empty()) {
        return Err(FitError::Empty {
            path,
            what: "no header line".into(),
        });
    }
    let names: Vec<String> = headers.iter().map(str::to_string).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(FitError::DuplicateColumn {
                path,
                column: n.clone(),
            });
        }
    }
    let find = |c: &str| names.iter().position(|n| n == c);
    let need = |c: &'static str, purpose: &'static str| {
        find(c).ok_or_else(|| FitError::MissingColumn {
            path: path.clone(),
            column: c.to_string(),
            purpose,
        })
    };
    let cols = Columns {
        case: find("case"),
        u_star: need(U_STAR, "the friction velocity u* of each run")?,
        q: need(Q, "the mass flux Q that is fitted")?,
        q_sd: find(Q_SD),
        q_se: find(Q_SE),
        u_star_eq: need(U_STAR_EQ, "the threshold u*,it = u*,eq at u* = 0.4 m s-1")?,
        u_star_eq_log: find(U_STAR_EQ_LOG),
        diameter: need(DIAMETER, "the grain diameter of Bagnold's law")?,
        diameter_sd: find(DIAMETER_SD),
        air_density: find(AIR_DENSITY),
        gravity: find(GRAVITY),
        model: find("model"),
        version: find("version"),
        turbulence: find(TURBULENCE),
        keys: names
            .iter()
            .enumerate()
            .filter(|(_, n)| n.contains('.') && n.as_str() != U_STAR)
            .map(|(i, _)| i)
            .collect(),
    };
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(&path, &e))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.iter().all(str::is_empty) {
            continue; // a blank line
        }
        rows.push(parse_row(&record, line, &cols, &names, &path)?);
    }
    if rows.is_empty() {
        return Err(FitError::Empty {
            path,
            what: "no data rows below the header".into(),
        });
    }
    Ok(Table {
        source: path,
        key_columns: cols.keys.iter().map(|&i| names[i].clone()).collect(),
        has_q_sd: cols.q_sd.is_some(),
        rows,
    })
}

fn csv_error(path: &str, e: &csv::Error) -> FitError {
    let line = e.position().map_or(0, |p| p.line());
    let reason = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("{len} field(s) where the header has {expected_len}")
        }
        csv::ErrorKind::Utf8 { .. } => "not UTF-8 text".to_string(),
        _ => e.to_string(),
    };
    FitError::Csv {
        path: path.to_string(),
        line,
        reason,
    }
}

/// The largest mass flux a table may hold [kg m⁻¹ s⁻¹]. The strongest
/// measured drifting-snow and sand fluxes are of order 1; a thousand times
/// that is no physical saltation, and the fits' sums of squares would lose
/// all precision (or overflow) long before 1e300.
const MAX_MASS_FLUX: f64 = 1e3;

/// Which values a numeric column accepts.
#[derive(Clone, Copy)]
enum Range {
    /// A mass flux [kg m⁻¹ s⁻¹]: |x| ≤ [`MAX_MASS_FLUX`].
    MassFlux,
    Positive,
    NonNegative,
}

fn number(
    record: &csv::StringRecord,
    i: usize,
    range: Range,
    line: u64,
    names: &[String],
    path: &str,
) -> Result<f64, FitError> {
    let field = record.get(i).unwrap_or("");
    let column = names[i].clone();
    let x: f64 = field.parse().map_err(|_| FitError::NotANumber {
        path: path.to_string(),
        line,
        column: column.clone(),
        value: field.to_string(),
    })?;
    if !x.is_finite() {
        return Err(FitError::NonFinite {
            path: path.to_string(),
            line,
            column,
            value: field.to_string(),
        });
    }
    let (ok, expected) = match range {
        Range::MassFlux => (
            x.abs() <= MAX_MASS_FLUX,
            "|value| <= 1e3 kg m-1 s-1 (no saltation carries more: a larger value is corrupt or in another unit)",
        ),
        Range::Positive => (x > 0.0, "a value > 0"),
        Range::NonNegative => (x >= 0.0, "a value >= 0"),
    };
    if ok {
        Ok(x)
    } else {
        Err(FitError::OutOfRange {
            path: path.to_string(),
            line,
            column,
            value: x,
            expected,
        })
    }
}

fn parse_row(
    record: &csv::StringRecord,
    line: u64,
    cols: &Columns,
    names: &[String],
    path: &str,
) -> Result<TableRow, FitError> {
    let num = |i: usize, r: Range| number(record, i, r, line, names, path);
    let opt_num = |i: Option<usize>, r: Range, default: f64| i.map_or(Ok(default), |i| num(i, r));
    let text = |i: Option<usize>| i.and_then(|i| record.get(i)).map(str::to_string);
    let mut key = Vec::with_capacity(cols.keys.len());
    for &i in &cols.keys {
        let field = record.get(i).unwrap_or("");
        key.push(match field.parse::<f64>() {
            Ok(x) if x.is_finite() => KeyValue::Number(x),
            Ok(_) => {
                return Err(FitError::NonFinite {
                    path: path.to_string(),
                    line,
                    column: names[i].clone(),
                    value: field.to_string(),
                })
            }
            Err(_) => KeyValue::Text(field.to_string()),
        });
    }
    Ok(TableRow {
        line,
        case: text(cols.case),
        key,
        u_star: num(cols.u_star, Range::Positive)?,
        q: num(cols.q, Range::MassFlux)?,
        // An empty Q_sd field means "not known" (the bed is then fitted unweighted).
        q_sd: match cols.q_sd {
            Some(i) if !record.get(i).unwrap_or("").is_empty() => {
                let sd = num(i, Range::NonNegative)?;
                Some(num(i, Range::MassFlux).map(|_| sd)?)
            }
            _ => None,
        },
        q_se: match cols.q_se {
            Some(i) if !record.get(i).unwrap_or("").is_empty() => {
                let se = num(i, Range::NonNegative)?;
                Some(num(i, Range::MassFlux).map(|_| se)?)
            }
            _ => None,
        },
        u_star_eq: num(cols.u_star_eq, Range::NonNegative)?,
        u_star_eq_log: match cols.u_star_eq_log {
            Some(i) if !record.get(i).unwrap_or("").is_empty() => Some(num(i, Range::NonNegative)?),
            _ => None,
        },
        diameter: num(cols.diameter, Range::Positive)?,
        diameter_sd: opt_num(cols.diameter_sd, Range::NonNegative, 0.0)?,
        air_density: opt_num(cols.air_density, Range::Positive, DEFAULT_AIR_DENSITY)?,
        gravity: opt_num(cols.gravity, Range::Positive, DEFAULT_GRAVITY)?,
        model: text(cols.model),
        version: text(cols.version),
        turbulence: match cols.turbulence {
            Some(i) => {
                let field = record.get(i).unwrap_or("");
                Some(field.parse::<bool>().map_err(|_| FitError::NotABoolean {
                    path: path.to_string(),
                    line,
                    column: names[i].clone(),
                    value: field.to_string(),
                })?)
            }
            None => None,
        },
    })
}

/// The flow and grid that the `sweep.json` beside a sweep table records (its
/// `grid`), if the file is there and has one: provenance for `fit` and
/// `parameterise` (a table copied elsewhere without its manifest has none).
pub fn sweep_grid(table: &std::path::Path) -> Option<String> {
    let manifest = table.parent()?.join("sweep.json");
    let text = std::fs::read_to_string(manifest).ok()?;
    let value: serde_json::Value = serde_json::from_str(&text).ok()?;
    value.get("grid")?.as_str().map(str::to_string)
}

/// [`sweep_grid`] of several tables: the distinct grids they record, in
/// order, joined by " | " (`None` when none records one).
pub fn sweep_grids(tables: &[std::path::PathBuf]) -> Option<String> {
    let mut grids: Vec<String> = Vec::new();
    for g in tables.iter().filter_map(|t| sweep_grid(t)) {
        if !grids.contains(&g) {
            grids.push(g);
        }
    }
    (!grids.is_empty()).then(|| grids.join(" | "))
}
