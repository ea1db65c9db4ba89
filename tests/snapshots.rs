//! Snapshots on a schedule: an LES run writes one NetCDF file per interval
//! with every parcel and the 3-D fields, consistent with the run's own
//! statistics at that step.

mod common;

use saltation::io::netcdf::{self, Data};

fn f64s(nc: &netcdf::ReadBack, name: &str) -> Vec<f64> {
    match nc.data(name) {
        Some(Data::F64(x)) => x.clone(),
        other => panic!("{name}: {other:?}"),
    }
}

#[test]
fn an_les_run_writes_snapshots_that_agree_with_its_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = common::saltation()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args([
            "--set",
            "flow.model=les",
            "--set",
            "les.nx=8",
            "--set",
            "les.ny=8",
            "--set",
            "les.nz=16",
            "--set",
            "les.initial=log-law",
            "--set",
            "les.precursor=none",
            "--set",
            "run.duration=0.6",
            "--set",
            "run.window=0.2",
            "--set",
            "output.snapshot_interval=0.2",
            "--set",
            "numerics.parcel_mass=1e-3",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = saltation::io::read_csv(&out.join("timeseries.csv")).unwrap();
    let col = |h: &str| header.iter().position(|x| x == h).unwrap();
    let series: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r[col("t_s")].parse().unwrap(),
                r[col("mass_aloft_kg_m2")].parse().unwrap(),
            )
        })
        .collect();
    let area = 6.4 * 6.4;
    let mut found = 0;
    let mut matched = 0;
    for k in 1..=3u64 {
        let path = saltation::run_files::snapshot_path(&out, k);
        let nc = netcdf::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        found += 1;
        let t = f64s(&nc, "time")[0];
        // Event k at the step nearest k * 0.2 s (the LES step is well below 0.1 s).
        assert!((t - 0.2 * k as f64).abs() < 0.05, "snapshot {k} at {t}");
        // The parcels' mass is the series' mass aloft at that step.
        let mass: f64 = f64s(&nc, "parcel_mass").iter().sum();
        assert!(mass > 0.0, "snapshot {k} holds no grains");
        let (ts, aloft) = series
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .copied()
            .unwrap();
        if (ts - t).abs() < 1e-9 {
            matched += 1;
            assert!(
                (mass / area - aloft).abs() <= 1e-12 * aloft.max(1e-30),
                "snapshot {k}: {} against {aloft}",
                mass / area
            );
        }
        // The concentration field holds that same mass.
        let c = f64s(&nc, "grain_concentration");
        let z_face = f64s(&nc, "z_face");
        let (nx, ny, nz) = (8, 8, 16);
        assert_eq!(c.len(), nx * ny * nz);
        let cell = 6.4 / nx as f64 * 6.4 / ny as f64;
        let held: f64 = (0..nz)
            .map(|kz| {
                let top = if kz + 1 < nz { z_face[kz + 1] } else { 6.4 };
                let layer: f64 = c[kz * nx * ny..(kz + 1) * nx * ny].iter().sum();
                layer * cell * (top - z_face[kz])
            })
            .sum();
        assert!(
            (held - mass).abs() <= 1e-12 * mass.max(1e-30),
            "{held} against {mass}"
        );
        // The velocity field: w vanishes at the bed, u is finite and streamwise.
        let (u, w) = (f64s(&nc, "u"), f64s(&nc, "w"));
        assert_eq!(u.len(), nx * ny * nz);
        assert!(w[..nx * ny].iter().all(|w| *w == 0.0));
        assert!(u.iter().all(|u| u.is_finite()) && u.iter().sum::<f64>() > 0.0);
    }
    assert_eq!(found, 3);
    // The series samples every 0.02 s, so its samples fall on the snapshots' steps.
    assert_eq!(matched, 3);
    assert!(!saltation::run_files::snapshot_path(&out, 4).exists());
}
