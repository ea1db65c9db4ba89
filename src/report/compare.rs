//! LES against column: every LES case of the sweep tables paired with the
//! column case of the same bed and u*, and LES runs paired with column runs.

use super::{bed_label, RunData, SweepData};
use crate::run_files::table::CaseRow;

/// What makes two rows the same case: u*, ⟨d⟩, σ_d, φ (the bed keys a table
/// omits take the default scene's values).
fn case_key(row: &CaseRow) -> [f64; 4] {
    [
        row.input_or("forcing.u_star", f64::NAN),
        row.input_or("bed.mean_diameter", 200e-6),
        row.input_or("bed.diameter_sd", 0.0),
        row.input_or("bed.cohesion_energy", 0.0),
    ]
}

/// The height of a row's first u-node \[m\]: the LES's wall-model height
/// (`log_law_height_m`); for a column, its first cell centre
/// (`column.first_cell`/2, docs/model.md §4.1), NaN where its table sets no
/// grid (it then says nothing of resolution).
fn first_node(row: &CaseRow) -> f64 {
    if row.outputs.model == "les" {
        row.outputs.log_law_height_m
    } else {
        0.5 * row.input_or("column.first_cell", f64::NAN)
    }
}

/// Whether two case keys agree to round-off.
fn same_case(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-30))
}

/// One LES case of a sweep table and the column case of the same bed and u*.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseComparison {
    pub u_star: f64,
    pub diameter: f64,
    pub diameter_sd: f64,
    pub cohesion: f64,
    /// (Q, u*,eq, u*,log) of each model; u*,log is NaN where a table lacks it.
    pub les: [f64; 3],
    pub column: [f64; 3],
    /// The heights each model took its u*,log at \[m\] (`log_law_height_m`;
    /// NaN where a table lacks it): the two compare only where they agree.
    pub log_heights: [f64; 2],
    /// The sweep table the column row comes from (several column tables, e.g.
    /// on the column's own grid and on the LES's, are each compared).
    pub column_table: String,
    /// The standard error of the LES's Q (`Q_se_kg_m_s`, e.g. of a table
    /// re-averaged by `merge --window`), NaN where its table lacks it: a ΔQ
    /// within about two of it is no evidence of a difference.
    pub les_q_se: f64,
    /// Whether the LES row is steady (`None` where its table does not say).
    pub les_steady: Option<bool>,
}

/// An LES case that a column table holds no row for (its column table, then
/// u*, ⟨d⟩, σ_d, φ): the report names it rather than leave it out silently.
#[derive(Debug, Clone, PartialEq)]
pub struct UnpairedCase {
    pub column_table: String,
    pub key: [f64; 4],
}

/// Every LES row of the sweep tables paired with the column row of the same
/// bed and u* from each column table given: grouped by column table (in the
/// order given), each group in the order of the LES tables.
pub fn case_comparison(sweeps: &[SweepData]) -> Vec<CaseComparison> {
    case_comparison_and_unpaired(sweeps).0
}

/// [`case_comparison`], and the LES cases each column table has no row for.
pub fn case_comparison_and_unpaired(
    sweeps: &[SweepData],
) -> (Vec<CaseComparison>, Vec<UnpairedCase>) {
    struct Row {
        key: [f64; 4],
        model: String,
        values: [f64; 3],
        q_se: f64,
        steady: Option<bool>,
        log_height: f64,
        /// [`first_node`] of the row.
        first_node: f64,
        table: String,
    }
    let mut rows = Vec::new();
    for sw in sweeps {
        for row in &sw.rows {
            let o = &row.outputs;
            let first_node = first_node(row);
            rows.push(Row {
                key: case_key(row),
                model: o.model.clone(),
                values: [o.q, o.u_star_eq, o.u_star_eq_log],
                q_se: o.q_se,
                steady: o.steady,
                log_height: o.log_law_height_m,
                first_node,
                table: sw.name.clone(),
            });
        }
    }
    let mut column_tables: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.model == "column") {
        if !column_tables.contains(&r.table.as_str()) {
            column_tables.push(&r.table);
        }
    }
    let mut out = Vec::new();
    let mut unpaired = Vec::new();
    for table in column_tables {
        for l in rows.iter().filter(|r| r.model == "les") {
            let same: Vec<&Row> = rows
                .iter()
                .filter(|r| r.model == "column" && r.table == table && same_case(&r.key, &l.key))
                .collect();
            // A table with the case on several grids (a resolution series)
            // pairs the LES with the row on its own grid, or not at all.
            let column = match same.as_slice() {
                [one] => Some(*one),
                _ => same
                    .iter()
                    .find(|c| same_height(c.first_node, l.first_node))
                    .copied(),
            };
            if let Some(c) = column {
                out.push(CaseComparison {
                    u_star: l.key[0],
                    diameter: l.key[1],
                    diameter_sd: l.key[2],
                    cohesion: l.key[3],
                    les: l.values,
                    column: c.values,
                    log_heights: [l.log_height, c.log_height],
                    column_table: table.to_string(),
                    les_q_se: l.q_se,
                    les_steady: l.steady,
                });
            } else {
                unpaired.push(UnpairedCase {
                    column_table: table.to_string(),
                    key: l.key,
                });
            }
        }
    }
    (out, unpaired)
}

/// Whether two heights agree within 5 % (the same grid node in both models).
pub(super) fn same_height(a: f64, b: f64) -> bool {
    (a / b - 1.0).abs() < 0.05
}

impl CaseComparison {
    /// Whether both models took u\*,log at the same height (within 5 %).
    pub fn log_heights_agree(&self) -> bool {
        same_height(self.log_heights[0], self.log_heights[1])
    }

    /// The share of the imposed stress ρu\*² that each model's grains carry
    /// to the bed, (LES, column): 1 − u\*,eq²/u\*², from the steady bed
    /// momentum balance ρu\*,s² + τ_g = ρu\*² (Owen 1964; docs/model.md §7.5),
    /// with the window mean of u\*,s (its window variance adds under 10⁻⁴).
    pub fn grain_share(&self) -> [f64; 2] {
        let share = |u_eq: f64| 1.0 - (u_eq / self.u_star).powi(2);
        [share(self.les[1]), share(self.column[1])]
    }

    /// How much a relative change of the grains' stress changes u\*,eq where
    /// the air carries the share s of the stress: δu\*,eq/u\*,eq =
    /// −½ (1 − s)/s · δτ_g/τ_g, the factor ½ (1 − s)/s at the LES's share.
    /// Where the grains carry nearly all of the stress, a small difference in
    /// their share is a large one in u\*,eq.
    pub fn u_star_eq_amplification(&self) -> f64 {
        let grains = self.grain_share()[0];
        0.5 * grains / (1.0 - grains)
    }
}

/// The column tables of a comparison, in order.
pub(super) fn comparison_tables(cases: &[CaseComparison]) -> Vec<&str> {
    let mut tables: Vec<&str> = Vec::new();
    for c in cases {
        if !tables.contains(&c.column_table.as_str()) {
            tables.push(&c.column_table);
        }
    }
    tables
}

/// Pairs of runs of the same bed and u* on different models: LES against column.
pub(super) fn model_comparison(runs: &[RunData]) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for (i, a) in runs.iter().enumerate() {
        for (j, b) in runs.iter().enumerate() {
            if a.summary.model == "les"
                && b.summary.model == "column"
                && (a.summary.u_star - b.summary.u_star).abs() < 1e-9
                && bed_label(&a.scene) == bed_label(&b.scene)
            {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

/// a relative to b, in % with its sign ("–" where b is 0).
pub(super) fn rel(a: f64, b: f64) -> String {
    if b == 0.0 {
        "–".into()
    } else {
        format!("{:+.1} %", 100.0 * (a / b - 1.0))
    }
}

/// One case of a near-bed resolution study, LES or column.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolutionRow {
    /// `les` or `column`.
    pub model: String,
    /// Height of the first u-node z₁ \[m\]: the LES's wall-model height
    /// (`log_law_height_m`), the column's first cell centre
    /// (`column.first_cell`/2, docs/model.md §4.1).
    pub first_node_m: f64,
    /// Q and its window standard deviation [kg m⁻¹ s⁻¹].
    pub q: [f64; 2],
    /// u\*,eq (the model's own u\*,s) and u\*,log (κU(z₁)/ln(z₁/z₀) at the
    /// height the table names) [m s⁻¹].
    pub u_star_eq: f64,
    pub u_star_log: f64,
    /// Height below which 95 % of the grain mass flux lies \[m\].
    pub z95_m: f64,
    /// Mean grain speed near the bed [m s⁻¹].
    pub near_bed_speed: f64,
    /// The sweep table it comes from.
    pub table: String,
}

/// The cases of one bed and u\* on two or more vertical grids: the LES rows
/// coarsest first, then the column rows coarsest first.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolutionGroup {
    pub u_star: f64,
    pub diameter: f64,
    pub diameter_sd: f64,
    pub cohesion: f64,
    pub rows: Vec<ResolutionRow>,
}

impl ResolutionGroup {
    /// The rows of one model, coarsest first.
    pub fn of_model<'a>(&'a self, model: &'a str) -> impl Iterator<Item = &'a ResolutionRow> {
        self.rows.iter().filter(move |r| r.model == model)
    }

    /// The column row on the grid of `les` (first nodes within 5 %), if any:
    /// the same vertical resolution in both models, so their ratio is what
    /// the models differ by, not what the grid does.
    pub fn column_on_grid_of(&self, les: &ResolutionRow) -> Option<&ResolutionRow> {
        self.of_model("column")
            .find(|c| same_height(c.first_node_m, les.first_node_m))
    }

    /// Whether the rows of `model` span more than one first-node height.
    fn spans(&self, model: &str) -> bool {
        let heights: Vec<f64> = self.of_model(model).map(|r| r.first_node_m).collect();
        let (hi, lo) = heights
            .iter()
            .fold((f64::MIN, f64::MAX), |(h, l), &z| (h.max(z), l.min(z)));
        heights.len() > 1 && hi > lo * (1.0 + 1e-6)
    }
}

/// Every bed and u\* that the LES rows of the sweep tables give on more than
/// one first-node height, or that an LES row and column rows on more than one
/// column grid give: how each model's answer moves as its near-bed grid is
/// refined (the tables may be different sweeps, e.g. the LES sweep,
/// `validation/sweeps/les-resolution.toml` and
/// `validation/sweeps/column-resolution.toml`). A column row counts only where
/// its table names `column.first_cell` (a column table that sets no grid is
/// on the default one, and says nothing of resolution).
pub fn resolution_study(sweeps: &[SweepData]) -> Vec<ResolutionGroup> {
    let mut groups: Vec<ResolutionGroup> = Vec::new();
    let mut columns: Vec<([f64; 4], ResolutionRow)> = Vec::new();
    for sw in sweeps {
        for row in &sw.rows {
            let o = &row.outputs;
            if o.model != "les" && o.model != "column" {
                continue;
            }
            let first_node_m = first_node(row);
            let key = case_key(row);
            let r = ResolutionRow {
                model: o.model.clone(),
                first_node_m,
                q: [o.q, o.q_sd],
                u_star_eq: o.u_star_eq,
                u_star_log: o.u_star_eq_log,
                z95_m: o.z95_m,
                near_bed_speed: o.near_bed_speed,
                table: sw.name.clone(),
            };
            if !(r.first_node_m.is_finite() && key[0].is_finite()) {
                continue;
            }
            if r.model == "column" {
                columns.push((key, r));
                continue;
            }
            let same = |g: &ResolutionGroup| {
                same_case(&[g.u_star, g.diameter, g.diameter_sd, g.cohesion], &key)
            };
            match groups.iter_mut().find(|g| same(g)) {
                Some(g) => g.rows.push(r),
                None => groups.push(ResolutionGroup {
                    u_star: key[0],
                    diameter: key[1],
                    diameter_sd: key[2],
                    cohesion: key[3],
                    rows: vec![r],
                }),
            }
        }
    }
    for (key, r) in columns {
        if let Some(g) = groups
            .iter_mut()
            .find(|g| same_case(&[g.u_star, g.diameter, g.diameter_sd, g.cohesion], &key))
        {
            g.rows.push(r);
        }
    }
    for g in &mut groups {
        // LES first (the study's subject), each model coarsest first.
        g.rows.sort_by(|a, b| {
            (a.model != "les")
                .cmp(&(b.model != "les"))
                .then(b.first_node_m.total_cmp(&a.first_node_m))
        });
    }
    groups.retain(|g| g.spans("les") || g.spans("column"));
    groups
}

#[cfg(test)]
mod tests {
    use super::CaseComparison;

    fn case(u_star: f64, les_eq: f64, column_eq: f64) -> CaseComparison {
        CaseComparison {
            u_star,
            diameter: 200e-6,
            diameter_sd: 0.0,
            cohesion: 0.0,
            les: [0.01, les_eq, f64::NAN],
            column: [0.01, column_eq, f64::NAN],
            log_heights: [f64::NAN; 2],
            column_table: String::new(),
            les_q_se: f64::NAN,
            les_steady: None,
        }
    }

    /// A is the sensitivity of u*,eq to the grains' stress: for a small change
    /// of τ_g the relative change of u*,eq is −A times that of τ_g, to second
    /// order in the change.
    #[test]
    fn the_amplification_is_the_sensitivity_of_u_star_eq_to_the_grain_stress() {
        for (u_star, les_eq) in [(0.4, 0.1747), (0.8, 0.1688), (0.3, 0.176)] {
            let a = case(u_star, les_eq, les_eq).u_star_eq_amplification();
            let share = case(u_star, les_eq, les_eq).grain_share()[0];
            for rel in [1e-3, -1e-3, 1e-4] {
                // The column's grains carry (1 + rel) times the LES's stress.
                let column_eq = u_star * (1.0 - share * (1.0 + rel)).sqrt();
                let c = case(u_star, les_eq, column_eq);
                let [s_les, s_col] = c.grain_share();
                assert!((s_col / s_les - 1.0 - rel).abs() < 1e-12);
                let du = column_eq / les_eq - 1.0;
                let bound = 4.0 * a * a * rel * rel + 1e-12;
                assert!(
                    (du + a * rel).abs() < bound,
                    "u* {u_star}: {du} vs {}",
                    -a * rel
                );
            }
        }
    }
}
