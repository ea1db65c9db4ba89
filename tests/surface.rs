//! Surface laws: splash bounds, cohesion, integer draws, rebound probability,
//! entrainment rate, launch angles.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use saltation::bed::Bed;
use saltation::flow::{Domain, PrescribedFlow};
use saltation::grains::{Impact, Launch};
use saltation::random::Draws;
use saltation::scene::Scene;
use saltation::surface::{stochastic_round, Surface, SurfaceTally};

fn scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::default().with_overrides(&o).unwrap()
}

fn impact(bed: &Bed, speed: f64, angle_deg: f64) -> Impact {
    let a = angle_deg.to_radians();
    Impact {
        position: [1.0, 1.0],
        velocity: [speed * a.cos(), 0.0, -speed * a.sin()],
        diameter: bed.mean_diameter,
        count: 1.0,
        grain_mass: bed.mean_mass,
        id: 0,
    }
}

/// Surface with one grain per parcel, so parcels are grains.
fn single_grain_surface(scene: &Scene, bed: &Bed) -> Surface {
    let mut s = Surface::from_scene(scene, bed).unwrap();
    s.grains_per_parcel = 1.0;
    s
}

fn flow(scene: &Scene) -> PrescribedFlow {
    PrescribedFlow::new(
        Domain {
            lx: 6.4,
            ly: 6.4,
            lz: 6.4,
        },
        scene.forcing.u_star,
        scene.bed.roughness_length,
    )
}

struct SplashTotals {
    energy: f64,
    energy_sq: f64,
    momentum: f64,
    momentum_sq: f64,
    grains: f64,
}

/// Splash `n` identical impacts; totals of ejected kinetic plus bond energy,
/// streamwise momentum, and count, per impact.
fn splash_many(scene: &Scene, speed: f64, angle: f64, n: usize) -> SplashTotals {
    let bed = Bed::from_scene(scene).unwrap();
    let surface = single_grain_surface(scene, &bed);
    let f = flow(scene);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let imp = impact(&bed, speed, angle);
    let mut out: Vec<Launch> = Vec::new();
    let mut tally = SurfaceTally::default();
    let mut t = SplashTotals {
        energy: 0.0,
        energy_sq: 0.0,
        momentum: 0.0,
        momentum_sq: 0.0,
        grains: 0.0,
    };
    for _ in 0..n {
        out.clear();
        let rebounds_before = tally.rebounds;
        surface.process_impacts(
            &f,
            &[imp],
            &bed,
            &mut Draws::sequential(&mut rng, 0),
            &mut out,
            &mut tally,
        );
        // A rebound, when there is one, is launched before the ejecta.
        let rebounded = tally.rebounds > rebounds_before;
        let (mut e, mut p) = (0.0, 0.0);
        for l in out.iter().skip(usize::from(rebounded)) {
            let m = bed.grain_mass(l.diameter) * l.count;
            let v2: f64 = l.velocity.iter().map(|v| v * v).sum();
            e += 0.5 * m * v2 + scene.bed.cohesion_energy * l.count;
            p += m * l.velocity[0];
            t.grains += l.count;
        }
        t.energy += e;
        t.energy_sq += e * e;
        t.momentum += p;
        t.momentum_sq += p * p;
    }
    let k = n as f64;
    t.energy /= k;
    t.energy_sq /= k;
    t.momentum /= k;
    t.momentum_sq /= k;
    t.grains /= k;
    t
}

#[test]
fn splash_never_exceeds_its_energy_or_momentum_budget() {
    let n = 100_000;
    for (phi, speed, angle) in [
        (0.0, 3.0, 12.0),
        (5e-9, 3.0, 12.0),
        (0.0, 1.0, 40.0),
        (1e-10, 5.0, 8.0),
    ] {
        let sc = scene(&[&format!("bed.cohesion_energy={phi:e}")]);
        let bed = Bed::from_scene(&sc).unwrap();
        let surface = single_grain_surface(&sc, &bed);
        let imp = impact(&bed, speed, angle);
        let pr = surface.rebound.probability(speed);
        let er = surface.rebound.energy_fraction;
        let available_e = surface.splash.available_energy(&imp, pr, er);
        let available_p = surface.splash.available_momentum(&imp, pr, er);
        let t = splash_many(&sc, speed, angle, n);
        let se_e = ((t.energy_sq - t.energy * t.energy) / n as f64).sqrt();
        let se_p = ((t.momentum_sq - t.momentum * t.momentum) / n as f64).sqrt();
        assert!(
            t.energy <= available_e + 3.0 * se_e,
            "φ={phi}: ejected energy {} > available {available_e}",
            t.energy
        );
        assert!(
            t.momentum <= available_p + 3.0 * se_p,
            "φ={phi}: ejected momentum {} > available {available_p}",
            t.momentum
        );
        // The mean number ejected is the law's N = min(N_E, N_M).
        let expected = surface
            .splash
            .expected_ejections(&imp, pr, er, &bed)
            .count();
        let se_n = (expected / n as f64).sqrt().max(1e-3);
        assert!(
            (t.grains - expected).abs() < 4.0 * se_n,
            "φ={phi}: mean ejecta {} vs N = {expected}",
            t.grains
        );
        // When energy limits the splash, the energy budget is spent in full.
        if surface
            .splash
            .expected_ejections(&imp, pr, er, &bed)
            .energy_limited()
        {
            assert!(
                (t.energy - available_e).abs() < 3.0 * se_e + 1e-3 * available_e,
                "φ={phi}: {} vs {available_e}",
                t.energy
            );
        }
    }
}

#[test]
fn cohesion_lowers_the_splash_and_switches_the_limiting_bound() {
    let base = scene(&[]);
    let bed0 = Bed::from_scene(&base).unwrap();
    let surface = single_grain_surface(&base, &bed0);
    // With the default constants energy limits every splash below ~15 m s-1
    // (N_E/N_M ≈ 0.15 u_I^0.7 / cos α_I); a fast, shallow impact is
    // momentum-limited when loose, and cohesion must flip it to energy.
    let speed = 30.0;
    let imp = impact(&bed0, speed, 10.0);
    let pr = surface.rebound.probability(speed);
    let er = surface.rebound.energy_fraction;
    let loose = surface.splash.expected_ejections(&imp, pr, er, &bed0);
    assert!(!loose.energy_limited());
    // φ* where N_E = N_M: 2 E_avail / (⟨m⟩⟨u²⟩ + 2φ) = N_M.
    let u_o = surface.splash.mean_ejection_speed(speed);
    let e_avail = surface.splash.available_energy(&imp, pr, er);
    let phi_star = (2.0 * e_avail / loose.momentum - bed0.mean_mass * 2.0 * u_o * u_o) / 2.0;
    let mut last = f64::INFINITY;
    for phi in [0.0, 1e-10, 5e-10, 1e-9, 2e-9, 5e-9, 1e-8, 1e-7] {
        let mut bed = bed0.clone();
        bed.cohesion_energy = phi;
        let b = surface.splash.expected_ejections(&imp, pr, er, &bed);
        assert!(b.count() <= last, "N rose with φ");
        last = b.count();
        // The momentum bound does not see cohesion.
        approx::assert_relative_eq!(b.momentum, loose.momentum, max_relative = 1e-14);
        assert_eq!(
            b.energy_limited(),
            phi > phi_star,
            "φ = {phi:e}, φ* = {phi_star:e}"
        );
    }
    assert!(
        phi_star > 0.0 && phi_star < 1e-7,
        "switch inside the tested range: φ* = {phi_star:e}"
    );
}

#[test]
fn stochastic_rounding_is_unbiased() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for x in [0.0, 0.3, 1.7, 12.25] {
        let n = 100_000;
        let sum: u64 = (0..n).map(|_| stochastic_round(x, &mut rng)).sum();
        let mean = sum as f64 / n as f64;
        let frac = x - f64::floor(x);
        let se = (frac * (1.0 - frac) / n as f64).sqrt();
        assert!((mean - x).abs() <= 3.0 * se + 1e-12, "x = {x}: mean {mean}");
    }
}

#[test]
fn rebound_probability_follows_its_law_and_every_launch_rises() {
    let sc = scene(&[]);
    let bed = Bed::from_scene(&sc).unwrap();
    let surface = single_grain_surface(&sc, &bed);
    let f = flow(&sc);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    for speed in [0.3f64, 1.0, 4.0] {
        let p = 0.9 * (1.0 - (-2.0 * speed).exp());
        approx::assert_relative_eq!(surface.rebound.probability(speed), p, max_relative = 1e-14);
        let mut tally = SurfaceTally::default();
        let mut out = Vec::new();
        let n = 50_000;
        for _ in 0..n {
            surface.process_impacts(
                &f,
                &[impact(&bed, speed, 15.0)],
                &bed,
                &mut Draws::sequential(&mut rng, 0),
                &mut out,
                &mut tally,
            );
        }
        let frac = tally.rebounds as f64 / n as f64;
        let se = (p * (1.0 - p) / n as f64).sqrt();
        assert!(
            (frac - p).abs() < 3.0 * se,
            "speed {speed}: rebound fraction {frac} vs {p}"
        );
        assert!(
            out.iter()
                .all(|l| l.velocity[2] > 0.0 && l.position[2] > 0.0),
            "a launched grain does not rise"
        );
        // Launch angles are clipped to [1°, 179°].
        let min = 1f64.to_radians().sin() * 0.999;
        assert!(out.iter().all(|l| {
            let s: f64 = l.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            l.velocity[2] / s >= min
        }));
    }
}

#[test]
fn entrainment_rate_is_zero_below_threshold_and_linear_above() {
    let sc = scene(&[]);
    let bed = Bed::from_scene(&sc).unwrap();
    let surface = Surface::from_scene(&sc, &bed).unwrap();
    let e = &surface.entrainment;
    let tft = bed.threshold_stress;
    assert_eq!(e.rate(0.5 * tft), 0.0);
    assert_eq!(e.rate(tft), 0.0);
    let eta = 1.5 / (8.0 * std::f64::consts::PI * 200e-6f64.powi(2));
    approx::assert_relative_eq!(e.rate(2.0 * tft), eta * tft, max_relative = 1e-12);
    // Monte Carlo over steps at u* = 0.4: launched grains per area and time.
    let f = flow(&sc);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let (mut out, mut tally, mut scratch) = (Vec::new(), SurfaceTally::default(), Vec::new());
    let dt = 1e-3;
    let steps = 20_000;
    for _ in 0..steps {
        out.clear();
        surface.entrain(
            &f,
            &bed,
            dt,
            &mut Draws::sequential(&mut rng, 0),
            &mut scratch,
            &mut out,
            &mut tally,
        );
    }
    let tau = 1.34 * 0.4 * 0.4;
    let expected_parcels = e.rate(tau) * 6.4 * 6.4 * dt * steps as f64 / surface.grains_per_parcel;
    let got = tally.entrained_parcels as f64;
    assert!(
        (got - expected_parcels).abs() < 4.0 * expected_parcels.sqrt(),
        "{got} parcels vs {expected_parcels}"
    );
    // Below the threshold nothing is entrained.
    let still = PrescribedFlow::new(
        Domain {
            lx: 6.4,
            ly: 6.4,
            lz: 6.4,
        },
        0.9 * bed.threshold_u_star,
        1e-5,
    );
    let mut t2 = SurfaceTally::default();
    for _ in 0..1000 {
        surface.entrain(
            &still,
            &bed,
            dt,
            &mut Draws::sequential(&mut rng, 0),
            &mut scratch,
            &mut out,
            &mut t2,
        );
    }
    assert_eq!(t2.entrained_parcels, 0);
}
