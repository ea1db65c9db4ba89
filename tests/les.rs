//! Tests of the 3-D LES (src/les): operators against exact results,
//! conservation to round-off, coupling, checkpoints and the neutral surface layer.

use rustfft::num_complex::Complex64;
use saltation::flow::{log_law, Flow, KARMAN};
use saltation::les::grid::Grid;
use saltation::les::pressure::Pressure;
use saltation::les::spectral::{ik, Spectral};
use saltation::les::LesFlow;
use saltation::scene::Scene;
use std::f64::consts::PI;

mod common;
use common::{on_threads, scene, STRETCHED_TEST_LES};

/// A small stretched LES scene: 16 × 12 × 20 cells over 2 × 1.5 × 1 m.
fn small(extra: &[&str]) -> Scene {
    let mut o = STRETCHED_TEST_LES.to_vec();
    o.push("les.cfl=0.2");
    o.extend_from_slice(extra);
    scene(&o)
}

fn run(flow: &mut LesFlow, steps: usize) {
    for _ in 0..steps {
        let dt = flow.max_stable_dt().min(5e-3);
        flow.step(dt).expect("stable step");
    }
}

#[test]
fn projection_leaves_no_divergence() {
    for closure in ["lasd", "smagorinsky"] {
        let mut f = LesFlow::from_scene(&small(&[&format!("les.closure={closure}")])).unwrap();
        let d0 = f.divergence();
        assert!(d0 <= 1e-10, "initial divergence {d0}");
        run(&mut f, 6);
        let d = f.divergence();
        println!("{closure}: relative divergence initial {d0:.2e}, after 6 steps {d:.2e}");
        assert!(d <= 1e-10, "divergence after steps {d}");
    }
    // a field that is far from divergence-free before projection
    let mut f = LesFlow::from_scene(&small(&[])).unwrap();
    f.set_velocity_with(
        |x, y, z| {
            [
                (2.0 * PI * x / 2.0).sin() * z,
                (2.0 * PI * y / 1.5).cos() * (1.0 + z),
                (2.0 * PI * (x / 2.0 + y / 1.5)).sin() * z * (1.0 - z),
            ]
        },
        false,
    );
    let before = f.divergence();
    assert!(before > 0.1, "{before}");
    f.set_velocity_with(
        |x, y, z| {
            [
                (2.0 * PI * x / 2.0).sin() * z,
                (2.0 * PI * y / 1.5).cos() * (1.0 + z),
                (2.0 * PI * (x / 2.0 + y / 1.5)).sin() * z * (1.0 - z),
            ]
        },
        true,
    );
    let after = f.divergence();
    println!(
        "analytic field: relative divergence {before:.2e} before, {after:.2e} after projection"
    );
    assert!(after <= 1e-10, "{after}");
}

#[test]
fn spectral_derivatives_are_exact_for_band_limited_fields() {
    let g = Grid::new(16, 12, 4, 2.0, 1.5, 1.0, 0.0);
    let sp = Spectral::new(&g);
    let mut ws = sp.fft.scratch();
    // every mode strictly below Nyquist: |mx| ≤ 7, |my| ≤ 5
    let modes = [
        (1, 0, 0.3, 1.0),
        (7, 0, 1.1, 0.5),
        (0, 5, -0.4, 0.7),
        (3, -5, 2.0, 0.2),
        (-7, 4, 0.1, 0.9),
    ];
    let (ax, ay) = (2.0 * PI / g.lx, 2.0 * PI / g.ly);
    let f = |x: f64, y: f64, d: usize| -> f64 {
        modes
            .iter()
            .map(|&(mx, my, ph, a)| {
                let (kx, ky) = (mx as f64 * ax, my as f64 * ay);
                let arg = kx * x + ky * y + ph;
                match d {
                    0 => a * arg.sin(),
                    1 => a * kx * arg.cos(),
                    _ => a * ky * arg.cos(),
                }
            })
            .sum()
    };
    let mut phys = vec![0.0; g.plane()];
    for j in 0..g.ny {
        for i in 0..g.nx {
            phys[i + g.nx * j] = f((i as f64 + 0.5) * g.dx, (j as f64 + 0.5) * g.dy, 0);
        }
    }
    let mut s = vec![Complex64::new(0.0, 0.0); g.splane()];
    sp.fft.forward(&mut phys, &mut s, g.nxh(), &mut ws);
    let mut worst: f64 = 0.0;
    for d in 1..=2 {
        let mut t: Vec<Complex64> = (0..g.splane())
            .map(|idx| {
                let (ix, jy) = (idx / g.ny, idx % g.ny);
                ik(if d == 1 { g.kx[ix] } else { g.ky[jy] }, s[idx])
            })
            .collect();
        let mut out = vec![0.0; g.plane()];
        sp.fft.inverse(&mut t, &mut out, g.nxh(), &mut ws);
        for j in 0..g.ny {
            for i in 0..g.nx {
                let e = f((i as f64 + 0.5) * g.dx, (j as f64 + 0.5) * g.dy, d);
                worst = worst.max((out[i + g.nx * j] - e).abs());
            }
        }
    }
    println!("max error of spectral d/dx, d/dy: {worst:.2e} (derivatives of size ~20)");
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn rotational_advection_conserves_kinetic_energy() {
    for (stretch, noise) in [("0", "0.5"), ("2.5", "0.5"), ("2.5", "1.0")] {
        let mut f = LesFlow::from_scene(&small(&[
            &format!("les.stretching={stretch}"),
            &format!("les.noise={noise}"),
            "les.closure=smagorinsky",
        ]))
        .unwrap();
        let (p, scale) = f.advection_energy_balance();
        let rel = p.abs() / scale;
        println!("stretching {stretch}, noise {noise}: Σ V u·N = {p:.3e}, ‖u‖‖N‖ = {scale:.3e}, ratio {rel:.2e}");
        assert!(scale > 0.0);
        assert!(rel < 1e-13, "{rel}");
    }
}

#[test]
fn pressure_poisson_converges_at_second_order_on_stretched_grid() {
    // p = cos(2πx/lx) cos(2πy/ly) cos(πz/lz) + ½ cos(4πx/lx) cos(2πz/lz):
    // Neumann at bed and top, ∇²p known exactly.
    let (lx, ly, lz) = (2.0, 1.5, 1.0);
    let exact = |x: f64, y: f64, z: f64| {
        (2.0 * PI * x / lx).cos() * (2.0 * PI * y / ly).cos() * (PI * z / lz).cos()
            + 0.5 * (4.0 * PI * x / lx).cos() * (2.0 * PI * z / lz).cos()
    };
    let lap = |x: f64, y: f64, z: f64| {
        let k1 = (2.0 * PI / lx).powi(2) + (2.0 * PI / ly).powi(2) + (PI / lz).powi(2);
        let k2 = (4.0 * PI / lx).powi(2) + (2.0 * PI / lz).powi(2);
        -k1 * (2.0 * PI * x / lx).cos() * (2.0 * PI * y / ly).cos() * (PI * z / lz).cos()
            - 0.5 * k2 * (4.0 * PI * x / lx).cos() * (2.0 * PI * z / lz).cos()
    };
    let mut errs = Vec::new();
    for nz in [16, 32, 64, 128] {
        let g = Grid::new(8, 8, nz, lx, ly, lz, 2.5);
        let sp = Spectral::new(&g);
        let mut ws = sp.fft.scratch();
        let (ns, pp) = (g.splane(), g.plane());
        let mut rhs = vec![Complex64::new(0.0, 0.0); nz * ns];
        let mut phys = vec![0.0; pp];
        for k in 0..nz {
            for j in 0..g.ny {
                for i in 0..g.nx {
                    phys[i + g.nx * j] =
                        lap((i as f64 + 0.5) * g.dx, (j as f64 + 0.5) * g.dy, g.z_c[k]);
                }
            }
            sp.fft
                .forward(&mut phys, &mut rhs[k * ns..(k + 1) * ns], g.nxh(), &mut ws);
        }
        Pressure::new(&g).solve(&g, &mut rhs);
        let mut err: f64 = 0.0;
        for k in 0..nz {
            sp.fft
                .inverse(&mut rhs[k * ns..(k + 1) * ns], &mut phys, g.nxh(), &mut ws);
            for j in 0..g.ny {
                for i in 0..g.nx {
                    let e = exact((i as f64 + 0.5) * g.dx, (j as f64 + 0.5) * g.dy, g.z_c[k]);
                    err = err.max((phys[i + g.nx * j] - e).abs());
                }
            }
        }
        errs.push(err);
    }
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("pressure max errors {errs:?}, observed orders {orders:.3?}");
    for o in &orders {
        assert!((1.8..2.3).contains(o), "order {o}");
    }
    assert!(errs[3] < 1e-3);
}

#[test]
fn adams_bashforth_with_variable_steps_is_second_order() {
    // Smagorinsky (instantaneous in the state, unlike the LASD coefficient
    // held between updates), a smooth initial field, steps alternating
    // between 0.6 and 1.4 times the mean: the error at t = 0.02 s falls 4× per halving.
    let t_end = 0.02;
    let final_state = |n: usize| {
        let mut f =
            LesFlow::from_scene(&small(&["les.closure=smagorinsky", "les.noise=0"])).unwrap();
        f.set_velocity_with(
            |x, y, z| {
                let (a, b) = (2.0 * PI * x / 2.0, 2.0 * PI * y / 1.5);
                [
                    log_law(0.4, z, 1e-5) + 0.8 * a.sin() * b.cos() * (PI * z).sin(),
                    0.5 * a.cos() * b.sin() * (PI * z).cos(),
                    0.6 * (a + b).cos() * (PI * z).sin(),
                ]
            },
            true,
        );
        let mean = t_end / n as f64;
        for i in 0..n {
            let dt = mean * if i % 2 == 0 { 0.6 } else { 1.4 };
            f.step(dt).unwrap();
        }
        assert!((f.time() - t_end).abs() < 1e-15);
        let (u, v, w) = f.physical_velocity();
        [u.to_vec(), v.to_vec(), w.to_vec()]
    };
    let reference = final_state(256);
    let errs: Vec<f64> = [8, 16, 32, 64]
        .iter()
        .map(|&n| {
            let s = final_state(n);
            (0..3)
                .flat_map(|c| s[c].iter().zip(&reference[c]).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max)
        })
        .collect();
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("AB2 max errors {errs:?}, observed orders {orders:.3?}");
    for o in &orders {
        assert!((1.8..2.4).contains(o), "order {o}");
    }
}

#[test]
fn particle_forces_give_the_air_exactly_their_momentum() {
    let s = small(&["les.closure=lasd"]);
    let mut a = LesFlow::from_scene(&s).unwrap();
    run(&mut a, 3);
    let mut b = LesFlow::from_scene(&s).unwrap();
    b.restore_state(&a.save_state()).unwrap();
    // forces anywhere: below z1, near the bed, mid-domain, above the top node, across the periodic edges
    let x = [0.01, 1.99, 0.7, 1.3, -0.2, 2.3, 0.5];
    let y = [0.01, 1.49, 0.3, 1.0, 0.7, -0.4, 1.6];
    let z = [1e-4, 0.01, 0.4, 0.999, 0.2, 0.05, 0.7];
    let fx = [0.3, -0.1, 0.7, 0.2, 1.1, -0.4, 0.05];
    let fy = [-0.2, 0.4, 0.1, 0.0, 0.3, 0.6, -0.5];
    let fz = [0.5, -0.3, 0.2, 0.1, -0.2, 0.05, 0.3];
    a.add_particle_forces(&x[..4], &y[..4], &z[..4], &fx[..4], &fy[..4], &fz[..4]);
    a.add_particle_forces(&x[4..], &y[4..], &z[4..], &fx[4..], &fy[4..], &fz[4..]);
    let total = a.particle_force_total();
    let inputs = [
        fx.iter().sum::<f64>(),
        fy.iter().sum::<f64>(),
        fz.iter().sum::<f64>(),
    ];
    let src = a.particle_source_integral();
    for c in 0..3 {
        assert!(
            (total[c] - inputs[c]).abs() <= 1e-15 * inputs[c].abs().max(1.0),
            "{c}"
        );
        assert!(
            (src[c] - total[c]).abs() <= 1e-13 * total[c].abs().max(1.0),
            "{c}: {} vs {}",
            src[c],
            total[c]
        );
    }
    let dt = a.max_stable_dt().min(5e-3);
    let (ma, mb) = (a.air_momentum(), b.air_momentum());
    a.step(dt).unwrap();
    b.step(dt).unwrap();
    let (ma1, mb1) = (a.air_momentum(), b.air_momentum());
    for c in 0..2 {
        let gained = (ma1[c] - ma[c]) - (mb1[c] - mb[c]);
        let expected = total[c] * dt;
        let rel = (gained - expected).abs() / expected.abs();
        println!("component {c}: momentum given {gained:.12e}, Σ F dt {expected:.12e}, rel. diff {rel:.1e}");
        assert!(rel < 1e-9, "{rel}");
    }
    assert_eq!(
        a.particle_force_total(),
        [0.0; 3],
        "forces are cleared by the step"
    );
    assert_eq!(a.particle_source_integral(), [0.0; 3]);
    // The vertical source is balanced by the pressure on the rigid bed and
    // top: the mean w stays zero.
    assert!(a.air_momentum()[2].abs() < 1e-12);
}

#[test]
fn checkpoint_restore_continues_bit_identically() {
    for closure in ["lasd", "smagorinsky"] {
        let s = small(&[&format!("les.closure={closure}"), "les.closure_interval=3"]);
        let mut a = LesFlow::from_scene(&s).unwrap();
        run(&mut a, 4);
        a.add_particle_forces(&[0.3], &[0.2], &[0.05], &[0.5], &[0.1], &[0.2]);
        let saved = a.save_state();
        let mut b = LesFlow::from_scene(&s).unwrap();
        run(&mut b, 1); // a different state, to be overwritten
        b.restore_state(&saved).unwrap();
        assert_eq!(b.save_state(), saved);
        for _ in 0..5 {
            let dt = a.max_stable_dt().min(5e-3);
            assert_eq!(dt.to_bits(), b.max_stable_dt().min(5e-3).to_bits());
            a.step(dt).unwrap();
            b.step(dt).unwrap();
        }
        assert!(
            a.save_state() == b.save_state(),
            "{closure}: states differ after restore"
        );
        let (x, y, z) = ([0.3, 1.7], [0.2, 0.9], [0.004, 0.6]);
        let (mut u1, mut v1, mut w1) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let (mut u2, mut v2, mut w2) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        a.sample_velocity(&x, &y, &z, &mut u1, &mut v1, &mut w1);
        b.sample_velocity(&x, &y, &z, &mut u2, &mut v2, &mut w2);
        assert_eq!((u1, v1, w1), (u2, v2, w2));
        assert_eq!(
            a.local_friction_velocity(0.3),
            b.local_friction_velocity(0.3)
        );
    }
    let a = LesFlow::from_scene(&small(&[])).unwrap();
    let mut c = LesFlow::from_scene(&small(&["les.nz=16"])).unwrap();
    // Typed refusals, each naming what is wrong.
    use saltation::flow::StateError;
    let e = c.restore_state(&a.save_state()).unwrap_err();
    assert!(
        matches!(&e, StateError::Mismatch { what: "grid", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("this flow's is 16x12x16"), "{e}");
    let e = c.restore_state(b"nonsense").unwrap_err();
    assert_eq!(e, StateError::NotThisFlow { flow: "LES" });
    assert!(e.to_string().contains("magic"), "{e}");
    let mut d = LesFlow::from_scene(&small(&[])).unwrap();
    let saved = a.save_state();
    let e = d.restore_state(&saved[..saved.len() - 8]).unwrap_err();
    assert!(matches!(e, StateError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");
}

#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let s = small(&["les.closure_interval=2"]);
    let go = |threads: usize| {
        on_threads(threads, || {
            let mut f = LesFlow::from_scene(&s).unwrap();
            run(&mut f, 4);
            f.save_state()
        })
    };
    assert!(go(1) == go(3));
}

#[test]
fn quiet_log_profile_gives_the_log_law_everywhere() {
    let us = 0.35;
    let s = small(&[
        "les.noise=0",
        &format!("forcing.u_star={us}"),
        "bed.roughness_length=1e-4",
    ]);
    let f = LesFlow::from_scene(&s).unwrap();
    let z0 = 1e-4;
    let g = f.grid().clone();
    assert_eq!(f.bed_patches().count(), 16 * 12);
    let mut patches = vec![0.0; 16 * 12];
    f.surface_friction_velocity(&mut patches);
    for p in &patches {
        assert!((p - us).abs() < 1e-12, "{p}");
    }
    assert!((f.mean_surface_friction_velocity() - us).abs() < 1e-12);
    // below z1 and at the uvp nodes the wind is the log law; between nodes linear
    let zs = [
        2e-4,
        0.5 * g.z_c[0],
        g.z_c[0],
        g.z_c[3],
        g.z_c[10],
        0.5 * (g.z_c[5] + g.z_c[6]),
    ];
    let mut mean = vec![0.0; zs.len()];
    f.mean_wind(&zs, &mut mean);
    let n = zs.len();
    let xs = vec![0.37; n];
    let ys = vec![1.1; n];
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    f.sample_velocity(&xs, &ys, &zs, &mut u, &mut v, &mut w);
    for i in 0..n {
        let e = if i == n - 1 {
            0.5 * (log_law(us, g.z_c[5], z0) + log_law(us, g.z_c[6], z0))
        } else {
            log_law(us, zs[i], z0)
        };
        assert!(
            (u[i] - e).abs() < 1e-12 * e,
            "z = {}: {} vs {e}",
            zs[i],
            u[i]
        );
        assert!((mean[i] - e).abs() < 1e-12 * e);
        assert!(v[i].abs() < 1e-12 && w[i].abs() < 1e-12);
    }
    assert_eq!(f.model_name(), "les");
    assert_eq!(f.domain().lx, 2.0);
    // the wall stress of the log profile is u*², and the initial SGS stress is finite
    assert!((f.local_friction_velocity(0.0) - us).abs() < 1e-12);
    // the CFL step
    let umax = log_law(us, g.z_c[19], z0);
    let dt_cfl = 0.2 * g.dx / umax;
    assert!(f.max_stable_dt() <= dt_cfl * (1.0 + 1e-12));
    assert!(f.max_stable_dt() > 0.0);
    let _ = KARMAN;
}

#[test]
fn sampling_is_safe_from_many_threads() {
    use rayon::prelude::*;
    let mut f = LesFlow::from_scene(&small(&[])).unwrap();
    run(&mut f, 2);
    let n = 4000;
    let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.618) % 2.0).collect();
    let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.377) % 1.5).collect();
    let z: Vec<f64> = (0..n).map(|i| (i as f64 * 0.0123) % 1.0).collect();
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    f.sample_velocity(&x, &y, &z, &mut u, &mut v, &mut w);
    let (mut u2, mut v2, mut w2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let fr = &f;
    u2.par_chunks_mut(100)
        .zip(v2.par_chunks_mut(100))
        .zip(w2.par_chunks_mut(100))
        .enumerate()
        .for_each(|(c, ((a, b), d))| {
            let r = c * 100..(c + 1) * 100;
            fr.sample_velocity(&x[r.clone()], &y[r.clone()], &z[r], a, b, d);
        });
    assert!(u == u2 && v == v2 && w == w2);
    assert!(u.iter().chain(&v).chain(&w).all(|x| x.is_finite()));
}

#[test]
fn scene_errors_name_key_value_and_range() {
    use saltation::scene::SceneError;
    // the default scene (32 × 32 × 64 over a 6.4 m cube) builds
    assert!(LesFlow::from_scene(&Scene::default()).is_ok());
    let invalid = |s: &Scene| match LesFlow::from_scene(s).unwrap_err() {
        SceneError::Invalid {
            key,
            value,
            expected,
        } => (key, value, expected),
        other => panic!("not a key error: {other}"),
    };
    let mut s = small(&[]);
    s.les.nx = 7;
    let (key, value, expected) = invalid(&s);
    assert_eq!((key.as_str(), value.as_str()), ("les.nx", "7"));
    assert!(expected.contains("even"), "{expected}");
    let mut s = small(&[]);
    s.les.cfl = 1.5;
    let (key, value, expected) = invalid(&s);
    assert_eq!((key.as_str(), value.as_str()), ("les.cfl", "1.5"));
    assert!(expected.contains("(0, 1]"), "{expected}");
    // a first level below 10 z0
    let s = small(&[
        "bed.roughness_length=0.001",
        "column.first_cell=0.01",
        "les.nz=200",
        "les.stretching=4",
    ]);
    let (key, value, expected) = invalid(&s);
    assert_eq!(key, "les.nz");
    assert!(
        value.contains("les.stretching") && expected.contains("roughness"),
        "{value}: {expected}"
    );
}

#[test]
fn step_reports_cfl_violation_and_bad_dt() {
    let mut f = LesFlow::from_scene(&small(&[])).unwrap();
    let e = f.step(1.0).unwrap_err().to_string();
    assert!(e.contains("CFL"), "{e}");
    let e = f.step(f64::NAN).unwrap_err().to_string();
    assert!(e.contains("dt"), "{e}");
    assert_eq!(f.steps(), 0);
}

/// Time averages of a neutral surface-layer run (2 × 2 × 1 m, 16 × 16 × 24
/// cells, stretching 1.5, z0 = 1e-5 m, u* = 0.4 m/s).
struct LayerStats {
    z_c: Vec<f64>,
    z_w: Vec<f64>,
    /// ⟨u⟩ / log law at the uvp levels.
    u_ratio: Vec<f64>,
    /// total stress / u*²(1 − z/lz) at the faces (0..nz−1).
    stress_ratio: Vec<f64>,
    /// resolved part of the total stress at the faces.
    resolved_fraction: Vec<f64>,
    /// √⟨C²_Δ⟩ at the closure levels.
    cs: Vec<f64>,
    /// ⟨u*,s²⟩ / u*².
    wall_ratio: f64,
    /// Change of the air's streamwise momentum over the averaging time, and
    /// its budget: the pressure-gradient forcing ρ u*²/L_z over the volume
    /// minus the wall stress over the bed, summed over the steps [kg m s⁻¹].
    momentum_change: f64,
    momentum_budget: f64,
    steps: u64,
}

fn neutral_layer(closure: &str, t_start: f64, t_end: f64) -> LayerStats {
    let (us, z0) = (0.4, 1e-5);
    let s = scene(&[
        "domain.lx=2.0",
        "domain.ly=2.0",
        "domain.lz=1.0",
        "les.nx=16",
        "les.ny=16",
        "les.nz=24",
        "les.stretching=1.5",
        "les.noise=0.1",
        "les.cfl=0.3",
        &format!("les.closure={closure}"),
    ]);
    let mut f = LesFlow::from_scene(&s).unwrap();
    let g = f.grid().clone();
    let nz = g.nz;
    let (mut um, mut tm, mut rm, mut cm) =
        (vec![0.0; nz], vec![0.0; nz], vec![0.0; nz], vec![0.0; nz]);
    let (mut wall, mut total_t) = (0.0, 0.0);
    let rho_area = s.fluid.density * g.lx * g.ly;
    let (mut p_start, mut budget) = (None, 0.0);
    while f.time() < t_end {
        let dt = f.max_stable_dt().min(0.01);
        // The wall stress the step applies is the one of its starting state.
        let wall_stress = if f.time() >= t_start {
            -(f.stress_profile().resolved[0][0] + f.stress_profile().sgs[0][0])
        } else {
            0.0
        };
        if f.time() >= t_start && p_start.is_none() {
            p_start = Some(f.air_momentum()[0]);
        }
        f.step(dt).unwrap();
        if p_start.is_some() {
            budget += dt * rho_area * (us * us - wall_stress);
        }
        if f.time() <= t_start {
            continue;
        }
        let (_, u, _) = f.mean_velocity_profile();
        let sp = f.stress_profile();
        let (_, c2) = f.closure_coefficient_profile();
        for k in 0..nz {
            um[k] += dt * u[k];
            tm[k] += dt * -(sp.resolved[k][0] + sp.sgs[k][0]);
            rm[k] += dt * -sp.resolved[k][0];
            cm[k] += dt * c2[k];
        }
        wall += dt * f.mean_surface_friction_velocity().powi(2);
        total_t += dt;
    }
    assert!(f.divergence() < 1e-10);
    LayerStats {
        u_ratio: (0..nz)
            .map(|k| um[k] / total_t / log_law(us, g.z_c[k], z0))
            .collect(),
        stress_ratio: (0..nz)
            .map(|k| tm[k] / total_t / (us * us * (1.0 - g.z_w[k] / g.lz)))
            .collect(),
        resolved_fraction: (0..nz).map(|k| rm[k] / tm[k]).collect(),
        cs: cm.iter().map(|c| (c / total_t).sqrt()).collect(),
        wall_ratio: wall / total_t / (us * us),
        momentum_change: f.air_momentum()[0] - p_start.unwrap_or(f64::NAN),
        momentum_budget: budget,
        z_c: g.z_c.clone(),
        z_w: g.z_w[..nz].to_vec(),
        steps: f.steps(),
    }
}

fn report(name: &str, r: &LayerStats, lz: f64) {
    println!(
        "{name}: {} steps, <u*s^2>/u*^2 = {:.3}, momentum change {:.5e} against its budget {:.5e} kg m/s",
        r.steps, r.wall_ratio, r.momentum_change, r.momentum_budget
    );
    for k in 0..r.z_c.len() {
        println!(
            "  z_c = {:.4} m  <u>/log = {:.3}   z_w = {:.4} m  stress/(u*^2(1-z/lz)) = {:.3} (resolved {:.2})  Cs = {:.3}",
            r.z_c[k], r.u_ratio[k], r.z_w[k], r.stress_ratio[k], r.resolved_fraction[k], r.cs[k]
        );
    }
    let third: Vec<usize> = (0..r.z_c.len()).filter(|&k| r.z_c[k] <= lz / 3.0).collect();
    let bulk =
        |ks: &[usize]| (ks.iter().map(|&k| r.cs[k].powi(2)).sum::<f64>() / ks.len() as f64).sqrt();
    let all: Vec<usize> = (0..r.cs.len()).collect();
    println!(
        "  bulk coefficient sqrt<C^2>: lowest third {:.3}, whole depth {:.3}",
        bulk(&third),
        bulk(&all)
    );
}

/// A short spin-up (6 s): the flow becomes turbulent (most of the stress
/// resolved away from the wall), stays close to the log law near the bed and
/// the dynamic coefficient takes sensible values. The equilibrium check is
/// [`neutral_surface_layer_equilibrium`] (ignored: minutes).
///
/// The log-law check alone would pass for a field that never moved (its
/// start is the log law), so the spin-up is also held to its momentum budget:
/// while the wall takes less than the forcing (⟨u*,s²⟩ ≈ 0.9 u*²) the air
/// gains streamwise momentum, and the gain over 2–6 s must equal the forcing
/// minus the wall stress summed over the steps (measured: 0.06 % apart).
#[test]
fn neutral_surface_layer_spin_up() {
    let r = neutral_layer("lasd", 2.0, 6.0);
    report("LASD, t in [2, 6] s", &r, 1.0);
    assert!(r.momentum_change > 0.0, "{}", r.momentum_change);
    assert!(
        (r.momentum_change / r.momentum_budget - 1.0).abs() < 5e-3,
        "momentum change {} against its budget {}",
        r.momentum_change,
        r.momentum_budget
    );
    for k in 0..r.z_c.len() {
        if r.z_c[k] <= 1.0 / 3.0 {
            assert!(
                (r.u_ratio[k] - 1.0).abs() < 0.1,
                "level {k}: {}",
                r.u_ratio[k]
            );
        }
    }
    assert!((r.wall_ratio - 1.0).abs() < 0.2, "{}", r.wall_ratio);
    let mid = r.z_w.iter().position(|&z| z > 0.3).unwrap();
    assert!(
        r.resolved_fraction[mid] > 0.5,
        "resolved fraction {}",
        r.resolved_fraction[mid]
    );
    assert!(r.cs[mid] > 0.05 && r.cs[mid] < 0.3, "Cs {}", r.cs[mid]);
    assert!(
        r.cs[0] < r.cs[mid],
        "the dynamic coefficient decreases towards the wall"
    );
}

/// The neutral surface layer in equilibrium (averaged over 60–120 s, about
/// 70 000 steps): mean wind within 10 % of the log law over the lowest third,
/// total stress within 10 % of u*²(1 − z/lz) at every face.
#[test]
#[ignore]
fn neutral_surface_layer_equilibrium() {
    let t_end: f64 = std::env::var("LES_EQ_T_END")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120.0);
    for closure in ["lasd", "smagorinsky"] {
        let r = neutral_layer(closure, t_end / 2.0, t_end);
        report(
            &format!("{closure}, t in [{}, {t_end}] s", t_end / 2.0),
            &r,
            1.0,
        );
        if closure != "lasd" {
            continue;
        }
        for k in 0..r.z_c.len() {
            if r.z_c[k] <= 1.0 / 3.0 {
                assert!(
                    (r.u_ratio[k] - 1.0).abs() < 0.1,
                    "level {k}: {}",
                    r.u_ratio[k]
                );
            }
            assert!(
                (r.stress_ratio[k] - 1.0).abs() < 0.1,
                "face {k}: {}",
                r.stress_ratio[k]
            );
        }
    }
}
