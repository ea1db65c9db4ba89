//! The column model: the particle-free log law, the momentum budget of steady
//! saltation, the reference study's S1 trends and stability at the extremes.

use saltation::column::ColumnFlow;
use saltation::flow::{Flow, KARMAN};
use saltation::scene::Scene;
use saltation::sim::{run_scene, Summary};

fn scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::default().with_overrides(&o).unwrap()
}

fn run(overrides: &[&str]) -> Summary {
    run_scene(&scene(overrides), &mut |_| {}).unwrap().summary
}

/// [`run`] with the overrides `base` and one more.
fn run_with(base: &[&str], extra: &str) -> Summary {
    let mut o = base.to_vec();
    o.push(extra);
    run(&o)
}

fn assert_log_law(flow: &ColumnFlow, u_star: f64, z0: f64) {
    for (z, u) in flow.levels().iter().zip(flow.wind()) {
        if *z < 1.0 {
            let log = u_star / KARMAN * (z / z0).ln();
            assert!(
                (u / log - 1.0).abs() < 0.01,
                "z = {z}: u = {u}, log law {log}"
            );
        }
    }
    let us = flow.mean_surface_friction_velocity();
    assert!((us / u_star - 1.0).abs() < 0.005, "u*,s = {us}");
}

#[test]
fn without_grains_both_schemes_hold_the_log_law() {
    for scheme in ["quasi-steady", "transient"] {
        let sc = scene(&[&format!("column.scheme={scheme}")]);
        let mut flow = ColumnFlow::from_scene(&sc);
        // Start 30 % slow: each scheme must find the log law itself. The
        // transient column relaxes with an e-folding time of about 250 s
        // (L_z = 6.4 m), so it is stepped for 4000 s with its implicit 0.2 s step.
        let slow: Vec<f64> = flow.wind().iter().map(|u| 0.7 * u).collect();
        flow.set_wind(&slow);
        for _ in 0..20_000 {
            flow.step(0.2).unwrap();
        }
        assert_log_law(&flow, 0.4, 1e-5);
    }
}

/// The bed momentum balance of steady saltation: the air stress at the bed plus
/// the grains' stress there carry the imposed ρ u*² (Kok & Renno 2009, the
/// steady-state condition of COMSALT). The grain step hands the air exactly the
/// momentum the grains gain, so the balance closes to the window's noise; a
/// reaction of the whole step for an impacting grain (not only its part before
/// the crossing) put it 1 % (S1, u* = 0.4) and 4 % (100 µm, u* = 0.8) high.
#[test]
fn steady_saltation_carries_the_imposed_stress_to_the_bed() {
    for (overrides, u_star) in [
        (vec!["run.window=4"], 0.4),
        (
            vec![
                "run.window=4",
                "bed.mean_diameter=100e-6",
                "forcing.u_star=0.8",
            ],
            0.8,
        ),
    ] {
        let s = run(&overrides);
        assert!(s.steady, "{overrides:?}: not steady");
        let rho = 1.34;
        let imposed = rho * u_star * u_star;
        let air = rho * (s.u_star_eq.powi(2) + s.u_star_eq_sd.powi(2));
        let carried = air + s.grain_stress_bed;
        assert!(
            (carried / imposed - 1.0).abs() < 0.003,
            "{overrides:?}: air {air} + grains {} = {carried} vs {imposed}",
            s.grain_stress_bed
        );
        // Grains carry most of it: the air stress at the bed is near the impact threshold.
        assert!(s.grain_stress_bed > air, "{overrides:?}");
        assert!(s.mass_budget_residual.abs() < 1e-12, "{overrides:?}");
    }
}

#[test]
fn s1_flux_rises_u_star_eq_falls_and_u_star_log_is_the_reference_studys() {
    let mut last = 0.0;
    let mut table = Vec::new();
    for u in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8] {
        let s = run(&[
            &format!("forcing.u_star={u}"),
            "run.window=3",
            "numerics.parcel_mass=4e-4",
        ]);
        assert!(s.q > last, "Q({u}) = {} not above {last}", s.q);
        last = s.q;
        if u == 0.4 {
            // On the reference LES's own definition (the log-law u* of the
            // wind at the first LES node, docs/model.md §7.4) the column
            // matches the study's 0.175 m/s within 10 %.
            assert!(
                (s.u_star_eq_log / 0.175 - 1.0).abs() < 0.1,
                "u*,log(0.4) = {}",
                s.u_star_eq_log
            );
        }
        // The air stress at the bed falls as the grains carry more of the
        // imposed stress (COMSALT; Kok & Renno 2009).
        if let Some((_, _, previous)) = table.last() {
            assert!(
                s.u_star_eq < *previous,
                "u*,eq({u}) = {} not below {previous}",
                s.u_star_eq
            );
        }
        table.push((u, s.q, s.u_star_eq));
        assert!(s.u_star_eq < u);
    }
    eprintln!("S1 column: (u*, Q, u*,eq) = {table:?}");
}

fn assert_bounded(s: &Summary, u_star: f64) {
    for (name, v) in [
        ("Q", s.q),
        ("Q_sd", s.q_sd),
        ("u_star_eq", s.u_star_eq),
        ("mass_aloft", s.mass_aloft),
    ] {
        assert!(v.is_finite() && v >= 0.0, "{name} = {v}");
    }
    assert!(
        s.u_star_eq <= u_star * (1.0 + 1e-9),
        "u*,eq {} above u* {u_star}",
        s.u_star_eq
    );
    assert!(
        s.mass_budget_residual.abs() < 1e-12,
        "mass budget {}",
        s.mass_budget_residual
    );
}

#[test]
fn below_the_fluid_threshold_nothing_moves() {
    // u*,ft = √(A²(ρ_p − ρ_f) g ⟨d⟩/ρ_f) = 0.116 m s-1 for 200 µm grains.
    let s = run(&["forcing.u_star=0.11", "run.window=1"]);
    assert_eq!(s.q, 0.0);
    assert_eq!(s.mass_aloft, 0.0);
    approx::assert_relative_eq!(s.u_star_eq, 0.11, max_relative = 1e-3);
}

#[test]
fn extremes_finish_finite_and_bounded() {
    let common = [
        "run.window=2",
        "run.duration=6",
        "numerics.parcel_mass=1e-3",
    ];
    let cases: &[(&[&str], f64)] = &[
        (&["forcing.u_star=0.2"], 0.2),
        (&["forcing.u_star=1.2"], 1.2),
        (&["bed.mean_diameter=50e-6", "bed.min_diameter=10e-6"], 0.4),
        (&["bed.mean_diameter=1e-3"], 0.4),
        (&["bed.cohesion_energy=1e-8"], 0.4),
    ];
    for (extra, u_star) in cases {
        let mut o: Vec<&str> = common.to_vec();
        o.extend_from_slice(extra);
        let s = run(&o);
        assert_bounded(&s, *u_star);
        eprintln!(
            "{extra:?}: Q = {:.4e}, u*,eq = {:.4}, steady = {}",
            s.q, s.u_star_eq, s.steady
        );
    }
}

#[test]
fn auto_picks_the_les_only_for_grains_held_in_suspension() {
    use saltation::scene::FlowModel;
    use saltation::sim::driver::resolve_model;
    // 200 µm grains settle at ~0.8 m/s: Rouse number ≈ 5 at u* = 0.4.
    assert_eq!(
        resolve_model(&scene(&["flow.model=auto"])),
        FlowModel::Column
    );
    // 30 µm grains settle at ~0.07 m/s < κ u* = 0.16.
    let fine = scene(&[
        "flow.model=auto",
        "bed.mean_diameter=30e-6",
        "bed.min_diameter=10e-6",
    ]);
    assert_eq!(resolve_model(&fine), FlowModel::Les);
    assert_eq!(
        resolve_model(&scene(&["flow.model=column", "bed.mean_diameter=30e-6"])),
        FlowModel::Column
    );
}

#[test]
fn a_stiff_grain_load_does_not_flip_the_quasi_steady_wind() {
    // 50 µm grains at u* = 1.2 with grain turbulence: the drag conductance of
    // the grains is so large that relaxing the grain force at dt/T alone
    // alternated the wind step by step from t ≈ 2.7 s and the parcels ran away
    // (1.6 k → 518 k in 20 steps). With the weight capped at 1/(1 + ρ(J)) the
    // run stays bounded and the step matters little: the default 2 ms and 1 ms
    // give the same Q and u*,eq within the noise of a 1 s window.
    let base = [
        "bed.mean_diameter=50e-6",
        "bed.min_diameter=10e-6",
        "forcing.u_star=1.2",
        "flow.turbulence=on",
        "numerics.parcel_mass=4e-3",
        "run.window=1",
        "run.duration=4",
        "output.sample_interval=0.01",
    ];
    let coarse = run_with(&base, "numerics.dt=2e-3");
    let fine = run_with(&base, "numerics.dt=1e-3");
    for s in [&coarse, &fine] {
        assert_bounded(s, 1.2);
        // No period-2 flip: u*,s varies by a few per cent over the window.
        assert!(
            s.u_star_eq_sd < 0.1 * s.u_star_eq,
            "u*,s swings: {} ± {}",
            s.u_star_eq,
            s.u_star_eq_sd
        );
    }
    eprintln!(
        "dt 2 ms: Q {:.4} u*,eq {:.4}; dt 1 ms: Q {:.4} u*,eq {:.4}",
        coarse.q, coarse.u_star_eq, fine.q, fine.u_star_eq
    );
    approx::assert_relative_eq!(coarse.q, fine.q, max_relative = 0.15);
    approx::assert_relative_eq!(coarse.u_star_eq, fine.u_star_eq, max_relative = 0.1);
}

#[test]
fn a_seeded_run_reaches_the_same_steady_state_and_below_threshold_its_grains_die_out() {
    // Above the fluid threshold the seed is only a start: the window (5 s,
    // from 10 s after erosion) sees the same saltation as a start from rest.
    let rest = run(&["run.stop_when_steady=false", "run.duration=15"]);
    let seeded = run(&[
        "run.stop_when_steady=false",
        "run.duration=15",
        "forcing.seed_u_star=0.6",
    ]);
    eprintln!(
        "u* 0.4: Q from rest {:.5} ± {:.5}, seeded from 0.6 {:.5} ± {:.5}",
        rest.q, rest.q_sd, seeded.q, seeded.q_sd
    );
    assert!(
        (rest.q - seeded.q).abs() < 3.0 * (rest.q_sd + seeded.q_sd),
        "seeded {} against {}",
        seeded.q,
        rest.q
    );
    // Below it (u*,ft = 0.116 m s-1) aerodynamic entrainment stops; the seed's
    // grains are lost to deposition within seconds: with these rebound and
    // splash constants an impact replaces less than one grain at the impact
    // speeds of near-threshold saltation, so the impact threshold of this
    // model is not below its fluid threshold (docs/model.md §7.6a).
    let out = run_scene(
        &scene(&[
            "forcing.u_star=0.11",
            "forcing.seed_u_star=0.3",
            "run.stop_when_steady=false",
            "run.duration=10",
        ]),
        &mut |_| {},
    )
    .unwrap();
    let first = out.series.first().unwrap();
    assert!(
        first.mass_aloft > 1e-3,
        "seeded with {} kg m-2",
        first.mass_aloft
    );
    assert_eq!(out.summary.q, 0.0);
    assert_eq!(out.summary.mass_aloft, 0.0);
    assert!(out.summary.mass_budget_residual.abs() < 1e-12);
}

#[test]
fn a_seed_that_moves_no_grains_or_has_no_column_is_refused_in_one_line() {
    for (overrides, says) in [
        (
            vec!["forcing.seed_u_star=0.1"],
            "forcing.seed_u_star = 0.1 m s-1 is at or below the fluid threshold",
        ),
        (
            vec!["forcing.seed_u_star=0.3", "flow.model=prescribed"],
            "set forcing.seed_u_star = 0",
        ),
        (
            vec![
                "forcing.seed_u_star=0.3",
                "flow.model=les",
                "les.initial=log-law",
                "les.nx=16",
                "les.ny=16",
                "les.nz=24",
            ],
            "set les.initial = \"column\"",
        ),
    ] {
        let mut o = overrides.clone();
        o.push("run.duration=2");
        o.push("run.window=1");
        let e = run_scene(&scene(&o), &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains(says), "{e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn sand_saltates_with_its_surface_stress_below_the_fluid_threshold() {
    // bed.material = "sand": quartz of 250 µm in air at 20 °C.
    let s = run(&["bed.material=sand", "forcing.u_star=0.4"]);
    // Bagnold's fluid threshold, A √((ρ_p − ρ_f)/ρ_f g d), A = 0.1.
    let ft = 0.1 * ((2650.0 - 1.2) / 1.2 * 9.81 * 2.5e-4_f64).sqrt();
    approx::assert_relative_eq!(s.u_star_ft, ft, max_relative = 1e-12);
    assert!(s.steady, "{s:?}");
    // Steady transport with u*,s below u*,ft (0.89 of it, measured): splash
    // sustains it, as wind tunnels find for sand (about 0.8).
    assert!(
        s.u_star_eq < 0.97 * ft && s.u_star_eq > 0.6 * ft,
        "u*,s = {} against u*,ft = {ft}",
        s.u_star_eq
    );
    // The 1 m flux top holds all of it: nothing saltates above.
    assert!(s.suspended_fraction < 1e-3, "{}", s.suspended_fraction);
    approx::assert_relative_eq!(s.q_total, s.q, max_relative = 1e-3);
}

#[test]
fn the_grains_turbulence_intensity_spans_off_to_the_surface_layers() {
    // flow.turbulence_intensity scales the grains' OU fluctuations: 0 is the
    // same run as no turbulence, bit for bit (nothing drawn, nothing added),
    // and ½ is a run of its own (the OU variance itself is tested in
    // grains::turbulence). Two seconds of the default scene, turbulence on.
    let base = [
        "flow.turbulence=on",
        "run.duration=2",
        "run.window=1",
        "run.stop_when_steady=false",
    ];
    let off = run_with(&base, "flow.turbulence=off");
    let zero = run_with(&base, "flow.turbulence_intensity=0");
    assert!(!off.turbulence && zero.turbulence);
    for (what, a, b) in [
        ("Q", off.q, zero.q),
        ("u*,eq", off.u_star_eq, zero.u_star_eq),
        ("mass aloft", off.mass_aloft, zero.mass_aloft),
    ] {
        assert_eq!(a.to_bits(), b.to_bits(), "{what}: off {a}, intensity 0 {b}");
    }
    let half = run_with(&base, "flow.turbulence_intensity=0.5");
    let full = run_with(&base, "flow.turbulence_intensity=1");
    assert_ne!(half.q, full.q);
    assert_ne!(half.q, zero.q);
}
