//! The validation report is built from written outputs alone and shows every plot.

use std::process::Command;

fn saltation(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_saltation"))
        .args(args)
        .env("CI", "1")
        .output()
        .unwrap()
}

/// The body of the report's `## HEADING` section, up to the next `## `.
fn md_section<'a>(md: &'a str, heading: &str) -> &'a str {
    md.split(&format!("## {heading}"))
        .nth(1)
        .unwrap_or_else(|| panic!("no section {heading}"))
        .split("\n## ")
        .next()
        .unwrap()
}

#[test]
fn report_from_runs_and_a_sweep_has_every_plot_and_the_reference_checks() {
    let dir = tempfile::tempdir().unwrap();
    let d = |s: &str| dir.path().join(s).display().to_string();
    let short = [
        "--set",
        "run.window=2",
        "--set",
        "numerics.parcel_mass=1e-3",
    ];
    for u in ["0.4", "0.6"] {
        let mut args = vec!["run", "--quiet", "--out"];
        let out = d(&format!("run{u}"));
        args.push(&out);
        let set = format!("forcing.u_star={u}");
        args.extend_from_slice(&["--set", &set]);
        args.extend_from_slice(&short);
        let o = saltation(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        "set = [\"run.window=1\", \"numerics.parcel_mass=1e-3\"]\n[axes]\n\"forcing.u_star\" = [0.3, 0.4, 0.5, 0.6]\n",
    )
    .unwrap();
    let sw = d("sweep");
    assert!(saltation(&["sweep", sweep.to_str().unwrap(), "--out", &sw])
        .status
        .success());
    let rep = d("report");
    let o = saltation(&["report", &d("run0.4"), &d("run0.6"), &sw, "--out", &rep]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("focus point"), "{stdout}");
    let html = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    let svgs = html.matches("<svg").count();
    assert!(svgs >= 9, "{svgs} plots in the HTML");
    assert!(!html.contains("NaN"), "a plot holds NaN");
    for id in [
        "wind_profiles",
        "mass_flux_profiles",
        "surface_friction_velocity",
        "vertical_fluxes",
        "sweep_flux",
        "sweep_u_star_eq",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "missing plot {id}");
    }
    assert!(html.contains("reference study"));
    let md = std::fs::read_to_string(dir.path().join("report/report.md")).unwrap();
    assert!(md.contains("| u*,eq at u* = 0.4 m/s (S1) is about 0.175 m/s |"));
    for line in md.lines().filter(|l| l.starts_with("![")) {
        let file = line.split("](").nth(1).unwrap().trim_end_matches(')');
        assert!(dir.path().join("report").join(file).exists(), "{file}");
    }
    // Something that is neither a run nor a sweep is refused clearly.
    let o = saltation(&["report", dir.path().to_str().unwrap(), "--out", &rep]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("neither a run directory"));
    // A table of one bed has no closed-form section; the shipped table of
    // nine beds has one, with its plots.
    assert!(!md.contains("Closed forms across beds"));
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/data/column-sweep");
    let rep2 = d("report2");
    let o = saltation(&["report", shipped, "--out", &rep2]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md2 = std::fs::read_to_string(dir.path().join("report2/report.md")).unwrap();
    assert!(
        md2.contains("## Closed forms across beds: column-sweep"),
        "{md2}"
    );
    assert!(md2.contains("duran_joint_shao_lu"));
    for f in [
        "parameterisation_threshold_0.svg",
        "parameterisation_lobo_0.svg",
        "parameterisation_coefficient_0.svg",
    ] {
        let svg = std::fs::read_to_string(dir.path().join("report2/plots").join(f)).unwrap();
        assert!(svg.contains("<svg") && !svg.contains("NaN"), "{f}");
    }
    // A partial table, as an LES sweep in progress leaves it: the shipped
    // column table with every bed but the first (S1) only at u* >= 0.6.
    // Parameterised with those beds' nearest u*,eq, and said so; S1's
    // quadratic-against-cubic check is made, not dropped.
    let text = std::fs::read_to_string(format!("{shipped}/table.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let column = |name: &str| header.split(',').position(|h| h == name).unwrap();
    let (u, diameter, sd) = (
        column("forcing.u_star"),
        column("bed.mean_diameter"),
        column("bed.diameter_sd"),
    );
    let mut partial = vec![header.to_string()];
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let s1 =
            f[diameter].parse::<f64>().unwrap() == 2e-4 && f[sd].parse::<f64>().unwrap() == 0.0;
        if s1 || f[u].parse::<f64>().unwrap() >= 0.6 {
            partial.push(line.to_string());
        }
    }
    let partial_dir = dir.path().join("partial");
    std::fs::create_dir_all(&partial_dir).unwrap();
    std::fs::write(partial_dir.join("table.csv"), partial.join("\n")).unwrap();
    let rep3 = d("report3");
    let o = saltation(&["report", partial_dir.to_str().unwrap(), "--out", &rep3]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md3 = std::fs::read_to_string(dir.path().join("report3/report.md")).unwrap();
    assert!(
        md3.contains("## Closed forms across beds: partial")
            && md3.contains("**A partial table:** 8 of its beds")
            && md3.contains("bed 2 (at 0.6 m/s)"),
        "{md3}"
    );
    assert!(!md3.contains("no S1 sweep table"), "{md3}");
    // A sweep still running (a manifest, no table) is told how to get a table.
    let unfinished = dir.path().join("unfinished");
    std::fs::create_dir_all(unfinished.join("cases")).unwrap();
    std::fs::write(unfinished.join("sweep.json"), "{}").unwrap();
    let o = saltation(&["report", unfinished.to_str().unwrap(), "--out", &rep]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("not all its cases have finished") && err.contains("--partial"),
        "{err}"
    );
}

#[test]
fn the_report_compares_every_les_case_with_the_column_case_of_its_bed_and_u_star() {
    // An LES table made from the shipped column table's S1 rows with Q and
    // u*,log scaled by 0.8: the report must pair each of them with its column
    // row and show the column 25 % above the LES.
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("data/column-sweep/table.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut les = vec![header.join(",")];
    for line in lines.take(6) {
        let mut r: Vec<String> = line.split(',').map(String::from).collect();
        for name in ["Q_kg_m_s", "u_star_eq_log_m_s"] {
            let v: f64 = r[col(name)].parse().unwrap();
            r[col(name)] = format!("{:e}", 0.8 * v);
        }
        r[col("model")] = "les".into();
        les.push(r.join(","));
    }
    let les_dir = dir.path().join("les-sweep");
    std::fs::create_dir_all(&les_dir).unwrap();
    std::fs::write(les_dir.join("table.csv"), les.join("\n") + "\n").unwrap();
    let out = dir.path().join("report");
    let o = saltation(&[
        "report",
        les_dir.to_str().unwrap(),
        root.join("data/column-sweep").to_str().unwrap(),
        root.join("data/column-on-les-grid").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let section = md_section(&md, "LES against column, every case");
    // One group per column table, in the order given.
    let groups: Vec<&str> = section.split("### Column table").skip(1).collect();
    assert_eq!(groups.len(), 2, "{section}");
    assert!(groups[0].starts_with(" `column-sweep`"), "{}", groups[0]);
    assert!(
        groups[1].starts_with(" `column-on-les-grid`"),
        "{}",
        groups[1]
    );
    let rows = |g: &str| -> Vec<String> {
        g.lines()
            .filter(|l| l.starts_with("| 0."))
            .map(String::from)
            .collect()
    };
    let fine = rows(groups[0]);
    assert_eq!(fine.len(), 6, "{section}");
    for r in &fine {
        assert_eq!(r.matches("+25.0 %").count(), 2, "ΔQ and Δu*,log: {r}");
        // Same u*,eq in both: the grains' share of the stress is the same, and
        // is 1 − (u*,eq/u*)² (the steady bed balance), with A = ½ (1 − s)/s.
        let cells: Vec<&str> = r.split('|').map(str::trim).collect();
        let (u_star, u_eq): (f64, f64) = (cells[1].parse().unwrap(), cells[9].parse().unwrap());
        let air = (u_eq / u_star).powi(2);
        let share: f64 = cells[15].parse().unwrap();
        assert!((share - (1.0 - air)).abs() < 1e-3, "{r}");
        assert_eq!(cells[16], "+0.0", "Δshare: {r}");
        // These LES rows come from runs' own windows: no standard error of Q.
        assert_eq!(cells[6], "–", "se(Q): {r}");
        let a: f64 = cells[17].parse().unwrap();
        assert!((a - 0.5 * (1.0 - air) / air).abs() < 0.06, "{r}");
    }
    assert!(
        groups[0].contains("Δshare 0.0 percentage points"),
        "{section}"
    );
    assert!(
        groups[0].contains("RMS over 6 cases: ΔQ 25.0 %"),
        "{section}"
    );
    // The second group's column Q is the LES-grid table's Q of the same case.
    let grid = std::fs::read_to_string(root.join("data/column-on-les-grid/table.csv")).unwrap();
    let mut grid_lines = grid.lines();
    let gh: Vec<&str> = grid_lines.next().unwrap().split(',').collect();
    let gcol = |name: &str| gh.iter().position(|h| *h == name).unwrap();
    let on_grid = rows(groups[1]);
    assert_eq!(on_grid.len(), 6, "{section}");
    for r in &on_grid {
        let cells: Vec<&str> = r.split('|').map(str::trim).collect();
        let u_star: f64 = cells[1].parse().unwrap();
        let expected = grid_lines
            .clone()
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|g| {
                (g[gcol("forcing.u_star")].parse::<f64>().unwrap() - u_star).abs() < 1e-9
                    && g[gcol("bed.mean_diameter")] == "2e-4"
                    && g[gcol("bed.diameter_sd")] == "0e0"
                    && g[gcol("bed.cohesion_energy")] == "0e0"
            })
            .map(|g| g[gcol("Q_kg_m_s")].parse::<f64>().unwrap())
            .expect("the LES-grid row of the case");
        assert_eq!(cells[7], format!("{expected:.5}"), "{r}");
    }
    assert!(out.join("plots/les_vs_column_cases.svg").exists());
    let share = std::fs::read_to_string(out.join("plots/les_vs_column_share.svg")).unwrap();
    assert!(share.contains("<svg") && !share.contains("NaN"));
}

#[test]
fn the_report_tabulates_an_les_case_against_its_near_bed_resolution() {
    // The shipped LES case S1 at u* = 0.4 (first u-node 15.3 mm), and the
    // same case as if run on two finer grids (first node 7.6 and 3.5 mm, Q
    // 1.1 and 1.3 times larger), in another table given first: the report
    // must group the three and list them coarsest first, ΔQ against the
    // coarsest. A column row whose table sets no grid and a case of another
    // u* stay out.
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("data/les-sweep/cases/c0001.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let coarse = dir.path().join("coarse");
    std::fs::create_dir_all(&coarse).unwrap();
    let mut other_u = row.clone();
    other_u[col("forcing.u_star")] = "5e-1".into();
    other_u[col("log_law_height_m")] = "1e-3".into();
    let mut column = row.clone();
    column[col("model")] = "column".into();
    column[col("log_law_height_m")] = "2e-3".into();
    std::fs::write(
        coarse.join("table.csv"),
        [
            header.join(","),
            row.join(","),
            other_u.join(","),
            column.join(","),
        ]
        .join("\n")
            + "\n",
    )
    .unwrap();
    let fine = dir.path().join("fine");
    std::fs::create_dir_all(&fine).unwrap();
    let q: f64 = row[col("Q_kg_m_s")].parse().unwrap();
    let mut fine_rows = vec![header.join(",")];
    // finest first, to see the sorting
    for (z1, factor) in [(3.5e-3, 1.3), (7.6e-3, 1.1)] {
        let mut r = row.clone();
        r[col("log_law_height_m")] = format!("{z1:e}");
        r[col("Q_kg_m_s")] = format!("{:e}", factor * q);
        fine_rows.push(r.join(","));
    }
    std::fs::write(fine.join("table.csv"), fine_rows.join("\n") + "\n").unwrap();
    // The column on the grids of the coarsest and the finest LES (first cells
    // twice their first nodes) and on its own 1 mm grid, with Q 1.2, 1.25 and
    // 1.5 times the coarse LES's; its table names `column.first_cell`. A
    // column row of another u* stays out.
    let columns = dir.path().join("columns");
    std::fs::create_dir_all(&columns).unwrap();
    let at = col("fluid.gravity") + 1;
    let mut column_header: Vec<&str> = header.clone();
    column_header.insert(at, "column.first_cell");
    let mut column_rows = vec![column_header.join(",")];
    let z1_coarse: f64 = row[col("log_law_height_m")].parse().unwrap();
    for (first_cell, factor, u_star) in [
        (1e-3, 1.5, "4e-1"),
        (2.0 * z1_coarse, 1.2, "4e-1"),
        (2.0 * 3.5e-3, 1.25, "4e-1"),
        (2.0 * z1_coarse, 9.0, "5e-1"),
    ] {
        let mut r = row.clone();
        r[col("model")] = "column".into();
        r[col("forcing.u_star")] = u_star.into();
        r[col("Q_kg_m_s")] = format!("{:e}", factor * q);
        r.insert(at, format!("{first_cell:e}"));
        column_rows.push(r.join(","));
    }
    std::fs::write(columns.join("table.csv"), column_rows.join("\n") + "\n").unwrap();
    let out = dir.path().join("report");
    let o = saltation(&[
        "report",
        fine.to_str().unwrap(),
        coarse.to_str().unwrap(),
        columns.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let section = md_section(&md, "LES near-bed resolution");
    let groups: Vec<&str> = section.split("### ").skip(1).collect();
    assert_eq!(groups.len(), 1, "{section}");
    assert!(
        groups[0].starts_with("u* = 0.40 m/s, ⟨d⟩ = 200 µm"),
        "{section}"
    );
    let rows: Vec<Vec<&str>> = groups[0]
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| model"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{section}");
    // One column of the table, top to bottom.
    let column = |i: usize| -> Vec<&str> { rows.iter().map(|r| r[i]).collect() };
    let models = ["les", "les", "les", "column", "column", "column"];
    assert_eq!(column(1), models, "{section}");
    let heights = ["15.29", "7.60", "3.50", "15.29", "3.50", "0.50"];
    assert_eq!(column(2), heights, "{section}");
    // ΔQ against the coarsest grid of the same model.
    let delta = [
        "+0.0 %", "+10.0 %", "+30.0 %", "+0.0 %", "+4.2 %", "+25.0 %",
    ];
    assert_eq!(column(4), delta, "{section}");
    // LES over column on the same grid: 1/1.2 and 1.3/1.25; no column on 7.6 mm.
    let paired = ["0.833", "–", "1.040", "–", "–", "–"];
    assert_eq!(column(5), paired, "{section}");
    assert_eq!(rows[0][10], "coarse");
    assert_eq!(rows[2][10], "fine");
    assert_eq!(rows[3][10], "columns");
    // Case by case, the column resolution table pairs each LES row with its
    // row on the LES's own grid (none for 7.6 mm), and u*,log compares only
    // where both took it at the same height: the column's 15.3 mm, not the
    // finer LES's 3.5 mm.
    let cases = md_section(&md, "LES against column, every case");
    let group = |table: &str| -> &str {
        cases
            .split("### Column table ")
            .find(|g| g.starts_with(&format!("`{table}`")))
            .unwrap_or_else(|| panic!("no group for {table}: {cases}"))
    };
    let cells = |g: &str| -> Vec<Vec<String>> {
        g.lines()
            .filter(|l| l.starts_with("| 0."))
            .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
            .collect()
    };
    // In the order of the LES tables: 3.5 mm (fine), then c0001 and the
    // u* = 0.5 row (coarse), whose column is the table's only row of it.
    let paired = cells(group("columns"));
    assert_eq!(paired.len(), 3, "{cases}");
    assert_eq!([&paired[0][8], &paired[0][14]], ["-3.8 %", "–"], "{cases}");
    assert_eq!(
        [&paired[1][8], &paired[1][14]],
        ["+20.0 %", "+0.0 %"],
        "{cases}"
    );
    assert_eq!(
        [&paired[2][8], &paired[2][14]],
        ["+800.0 %", "–"],
        "{cases}"
    );
    assert!(
        group("columns")
            .contains("Δu*,log 0.0 % (over 1 of the 3 cases, those with both at the same height)"),
        "{cases}"
    );
    // The coarse table's column row took u*,log at 2 mm, no LES row did.
    assert_eq!(cells(group("coarse")).len(), 3, "{cases}");
    assert!(
        group("coarse").contains("Δu*,log – (no case has both at the same height)"),
        "{cases}"
    );
}

/// `A+B` reads two sweep directories as one table: the shipped column table
/// cut in two gives the closed-form section of the whole, under the joined
/// name, with its case ids named by directory; a part without a table is
/// refused in one line.
#[test]
fn sweeps_joined_by_plus_are_parameterised_as_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/data/column-sweep");
    let text = std::fs::read_to_string(format!("{shipped}/table.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let rows: Vec<&str> = lines.collect();
    let (a, b) = (dir.path().join("first"), dir.path().join("second"));
    for (d, part) in [(&a, &rows[..25]), (&b, &rows[25..])] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(
            d.join("table.csv"),
            format!("{header}\n{}\n", part.join("\n")),
        )
        .unwrap();
    }
    let joined = format!("{}+{}", a.display(), b.display());
    let out = |n: &str| dir.path().join(n).display().to_string();
    let o = saltation(&["report", &joined, "--out", &out("joined")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = saltation(&["report", shipped, "--out", &out("whole")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = |n: &str| std::fs::read_to_string(dir.path().join(n).join("report.md")).unwrap();
    let (joined_md, whole_md) = (md("joined"), md("whole"));
    let section = md_section(&joined_md, "Closed forms across beds: first + second");
    // Every bed has more u* than the per-bed Durán law's two constants, so s
    // pools them all and s / per-bed RMSE is √(n / (n − 2 × beds)) exactly:
    // the least the target's ratio can be expected to be for independent noise.
    let beds: std::collections::BTreeSet<String> = rows
        .iter()
        .map(|r| r.split(',').skip(2).take(3).collect::<Vec<_>>().join(","))
        .collect();
    let n = rows.len() as f64;
    let floor = (n / (n - 2.0 * beds.len() as f64)).sqrt();
    assert!(
        section.contains(&format!("s / per-bed RMSE = {floor:.2} ")),
        "{floor} {section}"
    );
    assert_eq!(
        section,
        md_section(&whole_md, "Closed forms across beds: column-sweep")
            .replace("column-sweep", "first + second")
    );
    let o = saltation(&[
        "report",
        &format!("{}+{}", a.display(), dir.path().join("absent").display()),
        "--out",
        &out("bad"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("absent") && err.trim().lines().count() == 1,
        "{err}"
    );
}
