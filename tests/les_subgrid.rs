//! The grains' sub-grid velocity in the LES (`les.grain_subgrid_turbulence`):
//! the spread of the resolved velocity the grains sample, height by height,
//! and the stochastic velocity that tops it up to the surface layer's.

use rand::SeedableRng;
use saltation::flow::Flow;
use saltation::grains::turbulence::{update_fluctuations, SIGMA_U, SIGMA_V, SIGMA_W};
use saltation::grains::{DragParams, Launch, Parcels};
use saltation::les::LesFlow;
use saltation::random::{placed_id, Draws};
use saltation::scene::Scene;

mod common;
use common::{on_threads, scene, STRETCHED_TEST_LES};

fn small(extra: &[&str]) -> Scene {
    let mut o = STRETCHED_TEST_LES.to_vec();
    o.extend_from_slice(&["les.cfl=0.2", "flow.model=les"]);
    o.extend_from_slice(extra);
    scene(&o)
}

/// A noisy LES `steps` steps on, with the sub-grid velocity on and the
/// scene keys `extra`.
fn developed_with(extra: &[&str], steps: usize) -> LesFlow {
    let mut keys = vec!["les.grain_subgrid_turbulence=true"];
    keys.extend_from_slice(extra);
    let mut f = LesFlow::from_scene(&small(&keys)).unwrap();
    for _ in 0..steps {
        let dt = f.max_stable_dt().min(5e-3);
        f.step(dt).unwrap();
    }
    f
}

/// A noisy LES a few steps on, with the sub-grid velocity on.
fn developed() -> LesFlow {
    developed_with(&[], 4)
}

/// Plane variance of `x` about its mean.
fn variance(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64
}

/// At the horizontal nodes the grains' sampling is the nodes' values
/// interpolated in z only, so the plane variance of what they sample at a
/// height is the flow's answer exactly: below the first centre (the wall
/// model's wind times the log factor), at a centre and a face, between
/// levels (where the covariance of the two levels enters), above the last
/// centre, and at the bed (w = 0 there).
#[test]
fn the_resolved_spread_is_that_of_the_velocity_the_grains_sample() {
    let f = developed();
    let g = f.grid().clone();
    let heights = [
        0.0,
        0.3 * g.z_c[0],
        g.z_c[0],
        0.5 * (g.z_w[1] + g.z_c[1]),
        g.z_w[2],
        0.37 * g.z_c[4] + 0.63 * g.z_c[5],
        0.5 * (g.z_c[g.nz - 1] + g.lz),
    ];
    let n = g.nx * g.ny;
    let (mut x, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for j in 0..g.ny {
        for i in 0..g.nx {
            x.push((i as f64 + 0.5) * g.dx);
            y.push((j as f64 + 0.5) * g.dy);
        }
    }
    let mut some_w = false;
    for z in heights {
        let zs = vec![z; n];
        let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        f.sample_velocity(&x, &y, &zs, &mut u, &mut v, &mut w);
        let sd = f
            .resolved_velocity_sd(z)
            .expect("the sub-grid velocity is on");
        for (name, field, s) in [("u", &u, sd[0]), ("v", &v, sd[1]), ("w", &w, sd[2])] {
            let want = variance(field);
            let got = s * s;
            assert!(
                (got - want).abs() <= 1e-10 * want.max(1e-12),
                "z = {z}: {name}: the flow says variance {got:e}, the samples have {want:e}"
            );
        }
        some_w |= sd[2] > 0.0;
        if z == 0.0 {
            assert_eq!(sd[2], 0.0, "w is zero at the bed");
        }
    }
    assert!(some_w, "the noisy field has a resolved w somewhere");
    // Off, the flow resolves everything it is asked about: no answer, and
    // the grains get no model.
    let off = LesFlow::from_scene(&small(&[])).unwrap();
    assert!(off.resolved_velocity_sd(0.01).is_none());
    assert!(!off.needs_grain_turbulence_model());
    assert!(f.needs_grain_turbulence_model());
}

/// `n` = 20 000 parcels of 200 µm spread over the plane at height `z`,
/// their stochastic velocity advanced 20 steps of one Lagrangian time
/// κ z u*,loc / σ_w² (many of its correlation times, so the draws are
/// stationary) with `intensity`, each parcel moving with the air it is given
/// (no crossing trajectory).
fn stationary_parcels_at(f: &LesFlow, z: f64, intensity: [f64; 3]) -> Parcels {
    let g = f.grid();
    let drag = DragParams::from_scene(&small(&["les.grain_subgrid_turbulence=true"]));
    let n = 20_000;
    let mut p = Parcels::default();
    for i in 0..n {
        let l = Launch {
            position: [
                (i as f64 * 0.618_033_988_7).fract() * g.lx,
                (i as f64 * 0.414_213_562_4).fract() * g.ly,
                z,
            ],
            velocity: [0.0; 3],
            diameter: 200e-6,
            count: 1.0,
            id: placed_id(i as u64),
        };
        p.push(&l, 1e-9, &drag);
    }
    let u_loc = f.local_friction_velocity(z);
    let h = 0.41 * z * u_loc / (SIGMA_W * u_loc).powi(2);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
    for step in 0..20 {
        p.w.clone_from(&p.turb_w);
        let mut draws = Draws::keyed(&mut rng, 5, step);
        update_fluctuations(f, &mut p, h, intensity, 1.0, &mut draws);
    }
    p
}

/// Parcels held at one height with the LES frozen: after a burn-in of many
/// Lagrangian times each component of their stochastic velocity has the
/// surface layer's variance (σ_u, σ_v, σ_w = 2.5, 1.9, 1.4 u*,loc, times the
/// intensities) less the resolved variance at that height, and a resolved
/// spread beyond the surface layer's leaves that component at zero.
#[test]
fn the_sub_grid_velocity_tops_the_resolved_spread_up_to_the_surface_layers() {
    let f = developed();
    let g = f.grid().clone();
    // Below the first face, where the resolved w is a fraction of its value there.
    let z = 0.4 * g.z_w[1];
    let u_loc = f.local_friction_velocity(z);
    let resolved = f.resolved_velocity_sd(z).unwrap();
    // Intensities that make the resolved share large in u and v, and larger
    // than the whole in w (the young noisy field's stress makes u*,loc big).
    let intensity = [0.2, 0.3, 0.03];
    let full = [
        intensity[0] * SIGMA_U * u_loc,
        intensity[1] * SIGMA_V * u_loc,
        intensity[2] * SIGMA_W * u_loc,
    ];
    assert!(resolved[2] > full[2], "{resolved:?} {full:?}");
    let p = stationary_parcels_at(&f, z, intensity);
    println!("u*,loc {u_loc:.4}, resolved {resolved:?}, surface layer {full:?}");
    let mut taken_off = 0;
    for (c, (name, x)) in [("u", &p.turb_u), ("v", &p.turb_v), ("w", &p.turb_w)]
        .into_iter()
        .enumerate()
    {
        let want = (full[c] * full[c] - resolved[c] * resolved[c]).max(0.0);
        let got = variance(x);
        if want == 0.0 {
            assert_eq!(got, 0.0, "{name}: the grid resolves all of it");
        } else {
            // n Gaussian draws: relative SE of the variance √(2/n) = 1 %.
            assert!(
                (got / want - 1.0).abs() < 0.05,
                "{name}: variance {got:e}, want {want:e} (full {:e}, resolved {:e})",
                full[c] * full[c],
                resolved[c] * resolved[c]
            );
            // Where the grid resolves a tenth of the variance or more, the
            // model's share is measurably less than the whole.
            if resolved[c] * resolved[c] > 0.1 * full[c] * full[c] {
                taken_off += 1;
                assert!(
                    got < 0.95 * full[c] * full[c],
                    "{name}: the resolved part was not taken off"
                );
            }
        }
    }
    assert!(taken_off > 0, "no component tested with a resolved share");
}

/// A short saltation LES with the sub-grid velocity gives the same bits on
/// one thread and on three, and its grains do get a vertical sub-grid
/// velocity, with `flow.turbulence = "auto"` (whose rule would keep the
/// column's 200 µm grains at u* = 0.45 without turbulence): the key asks for it.
#[test]
fn a_saltation_les_with_the_sub_grid_velocity_does_not_depend_on_the_thread_count() {
    let s = small(&[
        "les.grain_subgrid_turbulence=true",
        "forcing.u_star=0.45",
        "run.spinup=0",
        "numerics.parcel_mass=2e-6",
    ]);
    let go = |threads: usize| {
        on_threads(threads, || {
            let mut sim =
                saltation::sim::Simulation::new(&s, LesFlow::from_scene(&s).unwrap()).unwrap();
            assert!(sim.turbulence);
            for _ in 0..150 {
                sim.step().unwrap();
            }
            (
                sim.parcels.len(),
                sim.parcels.turb_w.clone(),
                sim.flow.save_state(),
            )
        })
    };
    let (a, b) = (go(1), go(3));
    assert!(a.0 > 100, "grains were entrained: {}", a.0);
    assert!(a.1.iter().any(|&w| w != 0.0), "no sub-grid velocity");
    assert!(a == b, "1 and 3 threads differ");
}

/// `les.grain_air = "mean"`: wherever a grain is, it samples the plane-mean
/// wind of its height, which is [`Flow::mean_wind`] bit for bit (the log law
/// below the first centre), with no w, and the flow reports no resolved
/// spread, so that the sub-grid velocity gives the surface layer's whole σ.
/// The same developed LES sampled as resolved does vary across the plane.
#[test]
fn grains_that_sample_the_mean_air_see_the_mean_wind_and_no_resolved_spread() {
    let (mean, resolved) = (
        developed_with(&["les.grain_air=mean"], 4),
        developed_with(&["les.grain_air=resolved"], 4),
    );
    let g = mean.grid().clone();
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    use rand::Rng;
    let n = 400;
    let x: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * g.lx).collect();
    let y: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * g.ly).collect();
    let z: Vec<f64> = (0..n)
        .map(|i| match i % 4 {
            0 => rng.random::<f64>() * g.z_c[0],
            1 => rng.random::<f64>() * g.z_w[2],
            _ => rng.random::<f64>() * g.lz,
        })
        .collect();
    let sample = |f: &LesFlow| {
        let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        f.sample_velocity(&x, &y, &z, &mut u, &mut v, &mut w);
        (u, v, w)
    };
    let (u, _, w) = sample(&mean);
    let mut want = vec![0.0; n];
    mean.mean_wind(&z, &mut want);
    assert_eq!(u, want);
    assert!(w.iter().all(|&w| w == 0.0));
    for h in [0.0, 0.5 * g.z_c[0], g.z_w[1], 0.5 * g.lz] {
        assert_eq!(mean.resolved_velocity_sd(h), Some([0.0; 3]), "z = {h}");
    }
    let (u, _, w) = sample(&resolved);
    let mut want = vec![0.0; n];
    resolved.mean_wind(&z, &mut want);
    assert!(u.iter().zip(&want).any(|(a, b)| (a - b).abs() > 1e-6));
    assert!(w.iter().any(|&w| w.abs() > 1e-6));
}

/// `les.grain_subgrid_split = "flux"`: the flow reports the share of the
/// plane-mean shear stress that its resolved eddies carry, the resolved
/// stress along the total over the total at each face, interpolated
/// linearly between faces (0 at the bed, where the wall model carries all
/// of it), and the grains' sub-grid variance is then at most 1 − that share
/// of the surface layer's, as well as at most the surface layer's less the
/// resolved variance. Held at a height where the share is large, the
/// parcels' stochastic velocity has exactly that variance, measurably below
/// the variance split's there.
/// With the variance split the flow reports no share.
#[test]
fn the_flux_split_leaves_the_resolved_eddies_their_share_of_the_stress() {
    // Long enough for the noise to organise into eddies that carry stress.
    const STEPS: usize = 40;
    let by_variance = developed_with(&["les.grain_subgrid_split=variance"], STEPS);
    assert_eq!(by_variance.resolved_stress_share(0.01), None);
    let f = developed_with(&["les.grain_subgrid_split=flux"], STEPS);
    let g = f.grid().clone();
    let stress = f.stress_profile().clone();
    let share_at_face = |k: usize| {
        let (r, s) = (stress.resolved[k], stress.sgs[k]);
        let t = [r[0] + s[0], r[1] + s[1]];
        ((r[0] * t[0] + r[1] * t[1]) / (t[0] * t[0] + t[1] * t[1])).clamp(0.0, 1.0)
    };
    assert_eq!(share_at_face(0), 0.0, "the wall stress is not resolved");
    assert_eq!(f.resolved_stress_share(0.0), Some(0.0), "the bed");
    for k in 0..g.nz / 2 {
        let got = f.resolved_stress_share(g.z_w[k]).unwrap();
        assert!(
            (got - share_at_face(k)).abs() < 1e-12,
            "face {k}: {got} against {}",
            share_at_face(k)
        );
        // A third of the way up to the next face (below the first face:
        // a third of its share).
        let z = g.z_w[k] + (g.z_w[k + 1] - g.z_w[k]) / 3.0;
        let want = (2.0 * share_at_face(k) + share_at_face(k + 1)) / 3.0;
        let got = f.resolved_stress_share(z).unwrap();
        assert!((got - want).abs() < 1e-12, "z = {z}: {got} against {want}");
    }

    // The face of the largest share below the middle holds the parcels.
    let (k, share) = (1..g.nz / 2)
        .map(|k| (k, f.resolved_stress_share(g.z_w[k]).unwrap()))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    assert!(
        share > 0.2,
        "no face with a sizeable resolved share: {share} at {k}"
    );
    let z = g.z_w[k];
    let u_loc = f.local_friction_velocity(z);
    let resolved = f.resolved_velocity_sd(z).unwrap();
    // An intensity that makes the surface layer's variance large against the
    // resolved (this young field's stress is small), so that the flux cap,
    // not the variance split, decides.
    let a = 4.0;
    let full = [SIGMA_U * u_loc, SIGMA_V * u_loc, SIGMA_W * u_loc].map(|s| a * s);
    let p = stationary_parcels_at(&f, z, [a; 3]);
    println!("z {z:.4}: share {share:.3}, u*,loc {u_loc:.4}, resolved {resolved:?}, surface layer {full:?}");
    let mut capped = 0;
    for (c, (name, x)) in [("u", &p.turb_u), ("v", &p.turb_v), ("w", &p.turb_w)]
        .into_iter()
        .enumerate()
    {
        let by_variance = (full[c] * full[c] - resolved[c] * resolved[c]).max(0.0);
        let want = by_variance.min(full[c] * full[c] * (1.0 - share));
        let got = variance(x);
        if want == 0.0 {
            assert_eq!(got, 0.0, "{name}: nothing is left to the model");
            continue;
        }
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "{name}: variance {got:e}, want {want:e} (by variance alone {by_variance:e})"
        );
        if want < 0.9 * by_variance {
            capped += 1;
            assert!(got < 0.95 * by_variance, "{name}: the flux did not cap it");
        }
    }
    assert!(
        capped > 0,
        "no component where the flux caps the variance split"
    );
}
