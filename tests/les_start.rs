//! Tests of the fast LES start: the column-primed state, precursors (exact
//! rescaling, file integrity, grid checks) and the errors a user can meet.

use saltation::column::ColumnFlow;
use saltation::flow::Flow;
use saltation::les::precursor::{self, Precursor, PrecursorError};
use saltation::les::{LesConfig, LesFlow};
use saltation::scene::Scene;
use saltation::sim::{driver, Simulation};

mod common;
use common::{saltation, scene};

/// A small saltation LES: 8 × 8 × 16 cells over the default 6.4 m cube.
fn small_les(extra: &[&str]) -> Scene {
    let mut o = vec![
        "flow.model=les",
        "les.nx=8",
        "les.ny=8",
        "les.nz=16",
        "les.precursor=none",
    ];
    o.extend_from_slice(extra);
    scene(&o)
}

fn tiny_precursor(extra: &[&str]) -> (LesConfig, Precursor) {
    let s = small_les(extra);
    let cfg = LesConfig::from_scene(&s).unwrap();
    let p = Precursor::build(&cfg, 1.0, &mut |_| {}).unwrap();
    (cfg, p)
}

#[test]
fn the_primed_les_holds_the_column_state() {
    let s = small_les(&[]);
    let (column, steady_window) = driver::column_steady_state(&s).unwrap();
    assert_eq!(
        steady_window,
        Some(driver::PRIMING_WINDOWS[0]),
        "the default column is steady with the first priming window"
    );
    let mut sim = Simulation::new(&s, LesFlow::from_scene(&s).unwrap()).unwrap();
    let (z, before, v_before) = sim.flow.mean_velocity_profile();
    driver::prime_from_column(&s, &mut sim).unwrap();
    // Mass per bed area: the column's parcels, bit for bit (one domain).
    assert!(column.parcels.len() > 100);
    assert_eq!(
        sim.parcels.total_mass().to_bits(),
        column.parcels.total_mass().to_bits()
    );
    assert_eq!(sim.parcels.x, column.parcels.x);
    assert_eq!(sim.parcels.u, column.parcels.u);
    assert!(sim.parcels.turb_w.iter().all(|&w| w == 0.0));
    // The LES's mean wind changed at its levels by what saltation changes in
    // the column's (steady minus particle-free), to round-off; v is kept.
    let particle_free = ColumnFlow::from_scene(&s);
    let change = |z: f64| column.flow.wind_at(z) - particle_free.wind_at(z);
    let (_, u, v) = sim.flow.mean_velocity_profile();
    for k in 0..z.len() {
        let want = before[k] + change(z[k]);
        assert!(
            (u[k] - want).abs() <= 1e-12 * before[k].abs(),
            "level {k}: {} vs {want}",
            u[k]
        );
        assert_eq!(v[k], v_before[k]);
    }
    // Saltation slows the wind at every level, most near the bed in absolute
    // terms, and the LES keeps its own outer profile: aloft the primed wind
    // is the LES's, not the column's, which differ there before priming.
    assert!((0..z.len()).all(|k| change(z[k]) < 0.0));
    let top = z.len() - 1;
    assert!(
        ((u[top] - column.flow.wind_at(z[top])) - (before[top] - particle_free.wind_at(z[top])))
            .abs()
            < 1e-9
    );
    // In between the LES levels its mean wind is the linear interpolation of
    // the levels' (the sampling the grains see): the change there is the mean
    // of the two levels' changes, off the column's change at that height by at
    // most the curvature of that profile over one LES cell.
    let mut mid = vec![0.0; z.len() - 1];
    let zm: Vec<f64> = z.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
    sim.flow.mean_wind(&zm, &mut mid);
    for (k, (&zk, &m)) in zm.iter().zip(&mid).enumerate() {
        let base = 0.5 * (before[k] + before[k + 1]);
        let (a, b) = (change(z[k]), change(z[k + 1]));
        let c = change(zk);
        let bound = (0.5 * (a + b) - c).abs() + 1e-12 * base.abs();
        assert!(
            (m - base - c).abs() <= bound + 1e-12,
            "z = {zk}: {} vs {c}",
            m - base
        );
    }
    // Imposing the mean kept the field divergence-free.
    assert!(sim.flow.divergence() < 1e-12, "{}", sim.flow.divergence());
}

#[test]
fn a_light_parcel_les_primes_from_a_heavy_column_split_into_its_parcels() {
    // 1e-5 kg parcels prime from the column of 4e-4 kg ones, each as 40.
    let light = small_les(&["numerics.parcel_mass=1e-5"]);
    let heavy = small_les(&["numerics.parcel_mass=4e-4"]);
    assert_eq!(driver::PRIMING_PARCEL_MASS, 4e-4);
    let (column, _) = driver::column_steady_state(&heavy).unwrap();
    let mut sim = Simulation::new(&light, LesFlow::from_scene(&light).unwrap()).unwrap();
    driver::prime_from_column(&light, &mut sim).unwrap();
    let (c, p) = (&column.parcels, &sim.parcels);
    assert!(c.len() > 100);
    assert_eq!(p.len(), 40 * c.len());
    // Mass per bed area to round-off; each copy a 40th of its parent's
    // grains, at its height, with its velocity and size.
    let (m_c, m_p) = (c.total_mass(), p.total_mass());
    assert!((m_p - m_c).abs() <= 1e-12 * m_c, "{m_p} against {m_c}");
    for i in 0..c.len() {
        for j in 40 * i..40 * (i + 1) {
            assert_eq!(
                [p.z[j], p.u[j], p.v[j], p.w[j], p.diameter[j]],
                [c.z[i], c.u[i], c.v[i], c.w[i], c.diameter[i]]
            );
            assert_eq!(p.count[j], c.count[i] / 40.0);
            assert!(p.mass(j) <= 1.0001e-5, "a copy of the scene's parcel mass");
        }
    }
    // Scattered over the bed: inside it, uniform (the mean within 4 standard
    // errors of the middle), each with an id of its own.
    let (lx, ly) = (light.domain.lx, light.domain.ly);
    assert!(p.x.iter().all(|x| (0.0..lx).contains(x)));
    assert!(p.y.iter().all(|y| (0.0..ly).contains(y)));
    let mut parents = c.id.clone();
    parents.sort_unstable();
    parents.dedup();
    assert_eq!(
        parents.len(),
        c.len(),
        "the column's parcels have ids of their own"
    );
    let n = p.len() as f64;
    let se = lx / (12.0 * n).sqrt();
    let mean_x = p.x.iter().sum::<f64>() / n;
    let mean_y = p.y.iter().sum::<f64>() / n;
    assert!(
        (mean_x - 0.5 * lx).abs() < 4.0 * se,
        "{mean_x} ± {se} over {n}"
    );
    assert!(
        (mean_y - 0.5 * ly).abs() < 4.0 * ly / (12.0 * n).sqrt(),
        "{mean_y}"
    );
    let mut ids = p.id.clone();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), p.len());
    // Parcels as heavy as the priming column's are not split.
    let mut same = Simulation::new(&heavy, LesFlow::from_scene(&heavy).unwrap()).unwrap();
    driver::prime_from_column(&heavy, &mut same).unwrap();
    assert_eq!(same.parcels.x, c.x);
}

#[test]
fn precursor_rescaling_is_exact() {
    let (cfg, p) = tiny_precursor(&[]);
    assert!(p.spinup.len() >= 2 && p.steps > 10);
    // u* = 0.8 is twice the reference: seed 0 means no shift.
    let s = small_les(&["forcing.u_star=0.8", "numerics.seed=0"]);
    assert_eq!(precursor::seed_shift(0, cfg.nx, cfg.ny), (0, 0));
    let mut f = LesFlow::from_scene(&s).unwrap();
    p.apply(&mut f, 0).unwrap();
    let (u, v, w) = f.spectral_velocity();
    for (a, b) in [(u, &p.u), (v, &p.v), (w, &p.w)] {
        for (x, y) in a.iter().zip(b.iter()) {
            assert_eq!(*x, y * 2.0, "velocity is the precursor's times u*/u*_ref");
        }
    }
    let mut reference = LesFlow::new(LesConfig {
        u_star: precursor::U_STAR_REF,
        ..cfg.clone()
    });
    p.apply(&mut reference, 0).unwrap();
    let (d0, d1) = (reference.divergence(), f.divergence());
    assert!(d0 < 1e-13 && d1 < 1e-13, "divergence {d0}, {d1}");
    assert!((f.resolved_tke() / reference.resolved_tke() - 4.0).abs() < 1e-12);
    // A seed's periodic shift moves the field and keeps its energy and divergence.
    let mut shifted = LesFlow::from_scene(&s).unwrap();
    let seed = 7;
    assert_ne!(precursor::seed_shift(seed, cfg.nx, cfg.ny), (0, 0));
    p.apply(&mut shifted, seed).unwrap();
    assert!((shifted.resolved_tke() / f.resolved_tke() - 1.0).abs() < 1e-12);
    assert!(shifted.divergence() < 1e-13);
    let (us, _, _) = shifted.physical_velocity();
    let (u0, _, _) = f.physical_velocity();
    assert_ne!(us, u0, "the shift moved the field");
}

#[test]
fn precursor_files_are_checked() {
    let (cfg, p) = tiny_precursor(&[]);
    let bytes = p.to_bytes();
    assert_eq!(Precursor::from_bytes(&bytes).unwrap(), p);
    // One flipped bit in the velocities, one changed digit in the header.
    let mut flipped = bytes.clone();
    let n = flipped.len();
    flipped[n - 100] ^= 0x04;
    let e = Precursor::from_bytes(&flipped).unwrap_err();
    assert_eq!(e, PrecursorError::Checksum);
    assert!(e.to_string().contains("checksum"), "{e}");
    let mut digit = bytes.clone();
    let at = 24
        + digit[24..]
            .iter()
            .position(|&b| b.is_ascii_digit())
            .unwrap();
    digit[at] = if digit[at] == b'1' { b'2' } else { b'1' };
    assert_eq!(
        Precursor::from_bytes(&digit).unwrap_err(),
        PrecursorError::Checksum
    );
    let e = Precursor::from_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(
        matches!(
            e,
            PrecursorError::Checksum | PrecursorError::Truncated { .. }
        ),
        "{e}"
    );
    let e = Precursor::from_bytes(b"not a file at all, no").unwrap_err();
    assert_eq!(e, PrecursorError::BadMagic);
    assert!(e.to_string().contains("magic"), "{e}");
    // A precursor of another grid is refused, naming both grids.
    let other = small_les(&["les.nz=12"]);
    let mut f = LesFlow::from_scene(&other).unwrap();
    let e = p.apply(&mut f, 1).unwrap_err();
    assert!(matches!(e, PrecursorError::WrongGrid { .. }), "{e}");
    let e = e.to_string();
    assert!(e.contains("8x8x16") && e.contains("8x8x12"), "{e}");
    let _ = cfg;
}

#[test]
fn a_precursor_started_les_needs_no_spin_up() {
    // The particle-free LES started from a developed precursor at another u*
    // has, from its first steps, the TKE of the developed field rescaled.
    let (_, p) = tiny_precursor(&[]);
    let s = small_les(&["forcing.u_star=0.6"]);
    let mut f = LesFlow::from_scene(&s).unwrap();
    p.apply(&mut f, 3).unwrap();
    let tke0 = f.resolved_tke();
    let last = p.spinup.last().unwrap().resolved_tke * (0.6f64 / 0.4).powi(2);
    assert!((tke0 / last - 1.0).abs() < 1e-9, "{tke0} vs {last}");
    for _ in 0..20 {
        let dt = f.max_stable_dt();
        f.step(dt).unwrap();
    }
    assert!(
        f.resolved_tke() > 0.5 * tke0,
        "turbulence survives the restart"
    );
}

#[test]
fn bad_precursors_and_unprimable_scenes_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let les = [
        "--set",
        "flow.model=les",
        "--set",
        "les.nx=8",
        "--set",
        "les.ny=8",
        "--set",
        "les.nz=16",
    ];
    let check = |extra: &[&str], needle: &str| {
        let o = saltation()
            .args(["run", "--quiet", "--out"])
            .arg(&out)
            .args(les)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(err.contains(needle), "{needle:?} not in {err}");
        assert!(!out.join("summary.json").exists(), "nothing written");
    };
    let missing = dir.path().join("absent.bin");
    check(
        &["--set", &format!("les.precursor={}", missing.display())],
        "cannot read",
    );
    // A truncated file and a file of another grid.
    let (_, p) = tiny_precursor(&[]);
    let bytes = p.to_bytes();
    let truncated = dir.path().join("truncated.bin");
    std::fs::write(&truncated, &bytes[..bytes.len() - 9]).unwrap();
    check(
        &["--set", &format!("les.precursor={}", truncated.display())],
        "damaged",
    );
    let good = dir.path().join("good.bin");
    std::fs::write(&good, &bytes).unwrap();
    check(
        &[
            "--set",
            &format!("les.precursor={}", good.display()),
            "--set",
            "les.nz=12",
        ],
        "8x8x16",
    );
    // A column held to a tolerance no noisy run meets is never steady, with
    // any window of the priming ladder (on a small bed: the ladder runs the
    // column for 1800 s in all).
    check(
        &[
            "--set",
            "les.precursor=none",
            "--set",
            "run.steady_tolerance=1e-9",
            "--set",
            "domain.lx=0.4",
            "--set",
            "domain.ly=0.4",
        ],
        "les.initial",
    );
}

/// The 16 × 12 × 20 stretched test LES of tests/les.rs, developed for 2 s.
fn developed(cfl: f64, diffusion: f64) -> LesFlow {
    let (cfl, diffusion) = (
        format!("les.cfl={cfl}"),
        format!("les.diffusion_number={diffusion}"),
    );
    let mut o = common::STRETCHED_TEST_LES.to_vec();
    o.extend([cfl.as_str(), diffusion.as_str()]);
    let s = scene(&o);
    LesFlow::from_scene(&s).unwrap()
}

#[test]
fn the_les_is_stable_at_the_edge_of_its_accepted_steps() {
    // CFL 1 and diffusion number 1 are the largest values the scene accepts:
    // many steps there stay bounded (the step is the smaller of the two limits).
    let mut f = developed(1.0, 1.0);
    let e0 = f.kinetic_energy();
    for _ in 0..1500 {
        let dt = f.max_stable_dt();
        f.step(dt)
            .expect("stable at the edge of the accepted range");
    }
    let e1 = f.kinetic_energy();
    assert!(e1.is_finite() && e1 < 4.0 * e0, "energy {e0} -> {e1}");
    assert!(f.divergence() < 1e-12);
}

#[test]
fn a_step_beyond_the_stable_range_stops_with_a_diagnosis() {
    let mut f = developed(0.3, 0.5);
    for _ in 0..20 {
        let dt = f.max_stable_dt();
        f.step(dt).unwrap();
    }
    let advective = 1.0 / f.cfl_rate();
    let diffusive = 1.0 / f.diffusion_rate();
    let e = f
        .step(1.5 * advective.max(diffusive))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("exceeds 1") && (e.contains("CFL") || e.contains("diffusion")),
        "{e}"
    );
    let e = f.step(1.5 * diffusive).unwrap_err().to_string();
    assert!(e.contains("exceeds 1"), "{e}");
}

#[test]
fn the_primed_state_does_not_depend_on_the_les_window_or_duration() {
    let (a, _) = driver::column_steady_state(&small_les(&["run.window=20"])).unwrap();
    let (b, _) =
        driver::column_steady_state(&small_les(&["run.window=60", "run.duration=360"])).unwrap();
    assert_eq!(a.parcels.x, b.parcels.x);
    assert_eq!(a.flow.wind(), b.flow.wind());
}

/// Case c0018 of the LES sweep (σ_d = 200 µm, u* = 0.4, the laptop LES's
/// 10 ms step): the few coarse parcels of so wide a bed make 5 s means of Q
/// too noisy to be called steady within the first rung's 120 s, which once
/// failed the case; a longer window judges the drift and the case primes.
#[test]
fn a_widely_spread_bed_primes_with_a_longer_window() {
    let s = scene(&[
        "numerics.dt=0.01",
        "forcing.u_star=0.4",
        "bed.mean_diameter=200e-6",
        "bed.diameter_sd=200e-6",
    ]);
    let (column, steady_window) = driver::column_steady_state(&s).unwrap();
    let window = steady_window.expect("a rung of the ladder is steady");
    assert!(
        window > driver::PRIMING_WINDOWS[0],
        "the 5 s window was steady ({window} s): this bed no longer tests the ladder"
    );
    assert!(column.parcels.len() > 100);
}

/// A column-primed LES with few parcels per grid column is warned about,
/// with the parcel mass that gives enough; one with enough, a log-law start
/// and the column model are not.
#[test]
fn too_few_parcels_per_grid_column_are_warned_about_with_the_mass_that_suffices() {
    use saltation::sim::les_parcel_warning;
    let base = ["flow.model=les", "run.window=0.5", "run.duration=2"];
    let with = |extra: &[&str]| scene(&[&base[..], extra].concat());
    // 16 x 16 columns: the default parcels (4e-4 kg) are well under 30 each.
    let fine = with(&["les.nx=16", "les.ny=16"]);
    let w = les_parcel_warning(&fine).unwrap().expect("a warning");
    assert!(w.contains("numerics.parcel_mass = 4e-4 kg"), "{w}");
    assert!(w.contains("over 16 x 16 columns"), "{w}");
    // The mass it proposes gives the bound: with it, no warning.
    let proposed = w
        .rsplit("numerics.parcel_mass <= ")
        .next()
        .and_then(|t| t.split_whitespace().next())
        .unwrap()
        .to_string();
    let mass: f64 = proposed.parse().unwrap();
    assert!(mass < 4e-4, "{mass}");
    let lighter = with(&[
        "les.nx=16",
        "les.ny=16",
        &format!("numerics.parcel_mass={:e}", 0.9 * mass),
    ]);
    assert_eq!(les_parcel_warning(&lighter).unwrap(), None);
    // Few grid columns hold many parcels each; other starts and flows: none.
    assert_eq!(
        les_parcel_warning(&with(&["les.nx=4", "les.ny=4"])).unwrap(),
        None
    );
    assert_eq!(
        les_parcel_warning(&with(&["les.nx=16", "les.ny=16", "les.initial=log-law"])).unwrap(),
        None
    );
    assert_eq!(les_parcel_warning(&scene(&[])).unwrap(), None);
}

/// `numerics.parcels_per_column = n` gives the LES about n parcels per grid
/// column at its column-primed start, whatever the bed carries aloft; the
/// mass it chose is what the run reports; other flows refuse it.
#[test]
fn parcels_per_column_sets_the_parcel_mass_from_the_grid_columns() {
    use saltation::scene::SceneError;
    use saltation::sim::resolve_parcel_mass;
    let short = [
        "run.window=0.5",
        "run.duration=0.5",
        "run.stop_when_steady=false",
    ];
    let with = |n: &str| small_les(&[&short[..], &[n]].concat());
    let twenty = resolve_parcel_mass(&with("numerics.parcels_per_column=20"))
        .unwrap()
        .into_owned();
    let forty = resolve_parcel_mass(&with("numerics.parcels_per_column=40"))
        .unwrap()
        .into_owned();
    // The same column estimate over twice the count: half the mass, exactly.
    let (m20, m40) = (twenty.numerics.parcel_mass, forty.numerics.parcel_mass);
    assert_eq!(m20, 2.0 * m40, "{m20} {m40}");
    assert_ne!(
        m20,
        with("numerics.parcels_per_column=20").numerics.parcel_mass
    );
    // Primed from the column's steady state (which the 2 s estimate
    // overshoots by 10-25 % on S1): somewhat under 20 parcels per column.
    let mut sim = Simulation::new(&twenty, LesFlow::from_scene(&twenty).unwrap()).unwrap();
    driver::prime_from_column(&twenty, &mut sim).unwrap();
    let per_column = sim.parcels.len() as f64 / 64.0;
    assert!(
        (12.0..=22.0).contains(&per_column),
        "{per_column} per column"
    );
    // A run resolves the same mass and reports it.
    let out =
        saltation::sim::run_scene(&with("numerics.parcels_per_column=20"), &mut |_| {}).unwrap();
    assert_eq!(out.summary.parcel_mass, m20);
    // Off (0): the scene's own parcel mass, reported as such.
    let off = small_les(&short);
    assert_eq!(
        resolve_parcel_mass(&off).unwrap().numerics.parcel_mass,
        4e-4
    );
    // The column and the prescribed flow have no grid columns: refused when
    // the scene is read, naming the key; `auto` that resolves to the column,
    // when the run starts.
    let err = Scene::default()
        .with_overrides(&["numerics.parcels_per_column=30".to_string()])
        .unwrap_err();
    assert!(
        matches!(&err, SceneError::Invalid { key, .. } if key == "numerics.parcels_per_column"),
        "{err}"
    );
    assert!(err.to_string().contains("flow.model = \"column\""), "{err}");
    let auto = scene(&["flow.model=auto", "numerics.parcels_per_column=30"]);
    let err = resolve_parcel_mass(&auto).unwrap_err().to_string();
    assert!(
        err.contains("numerics.parcels_per_column = 30") && err.contains("\"column\""),
        "{err}"
    );
}
