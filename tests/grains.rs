//! Grain physics: drag law limits, terminal settling, integrator order and
//! stability, bed-size moments against Monte Carlo.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use saltation::bed::{Bed, SizeLaw};
use saltation::grains::{advance_grain, drag_coefficient, terminal_velocity, DragParams};
use saltation::scene::{Integrator, Scene};

fn air() -> DragParams {
    DragParams {
        fluid_density: 1.34,
        viscosity: 1.24e-5,
        grain_density: 918.4,
        gravity: 9.81,
    }
}

#[test]
fn drag_coefficient_stokes_limit_and_high_reynolds() {
    // Stokes: C_D → 24/Re.
    for re in [1e-8, 1e-6] {
        approx::assert_relative_eq!(drag_coefficient(re) * re / 24.0, 1.0, max_relative = 1e-3);
    }
    // Re = 500: 24/500 (1 + 0.15 · 500^0.687) = 0.56267 (hand value).
    let expected = 24.0 / 500.0 * (1.0 + 0.15 * (500f64.ln() * 0.687).exp());
    approx::assert_relative_eq!(drag_coefficient(500.0), expected, max_relative = 1e-12);
    approx::assert_relative_eq!(drag_coefficient(500.0), 0.56267, max_relative = 1e-4);
}

/// Integrate a grain at rest in still air until it stops accelerating.
fn settle(scheme: Integrator, d: f64, dt: f64, steps: usize) -> f64 {
    let p = air();
    let mut pos = [0.0, 0.0, 100.0];
    let mut vel = [0.0; 3];
    for _ in 0..steps {
        advance_grain(
            scheme,
            &mut pos,
            &mut vel,
            [0.0; 3],
            p.stokes_rate(d),
            d,
            p.viscosity,
            p.gravity,
            dt,
        );
    }
    -vel[2]
}

#[test]
fn settling_reaches_the_terminal_velocity() {
    let p = air();
    for d in [20e-6, 200e-6, 1e-3] {
        let wt = terminal_velocity(&p, d);
        // The fixed point of the drag law: g = k(w) w.
        let k = p.stokes_rate(d) * (1.0 + 0.15 * (wt * d / p.viscosity).powf(0.687));
        approx::assert_relative_eq!(p.gravity / k, wt, max_relative = 1e-9);
        for scheme in [Integrator::Exponential, Integrator::Euler] {
            let tau = 1.0 / p.stokes_rate(d);
            let w = settle(scheme, d, 0.05 * tau, 2000);
            approx::assert_relative_eq!(w, wt, max_relative = 1e-6);
        }
    }
    // Small grains settle at the Stokes velocity ρ_p d² g / (18 ρ_f ν).
    let d = 10e-6;
    let stokes = 918.4 * d * d * 9.81 / (18.0 * 1.34 * 1.24e-5);
    approx::assert_relative_eq!(terminal_velocity(&p, d), stokes, max_relative = 0.01);
}

/// Velocity after time `t` of a 200 µm grain launched into a uniform wind.
fn launch_into_wind(scheme: Integrator, t: f64, steps: usize) -> [f64; 3] {
    let p = air();
    let d = 200e-6;
    let mut pos = [0.0, 0.0, 0.0];
    let mut vel = [0.5, 0.0, 2.0];
    let dt = t / steps as f64;
    for _ in 0..steps {
        advance_grain(
            scheme,
            &mut pos,
            &mut vel,
            [6.0, 0.5, 0.0],
            p.stokes_rate(d),
            d,
            p.viscosity,
            p.gravity,
            dt,
        );
    }
    [pos[0], pos[2], vel[0]]
}

fn observed_order(scheme: Integrator) -> f64 {
    let t = 0.1;
    let reference = launch_into_wind(scheme, t, 1 << 16);
    let err = |steps: usize| {
        let s = launch_into_wind(scheme, t, steps);
        (0..3)
            .map(|i| (s[i] - reference[i]).abs())
            .fold(0.0, f64::max)
    };
    let (e1, e2) = (err(40), err(80));
    (e1 / e2).log2()
}

#[test]
fn exponential_scheme_is_second_order_euler_first() {
    let exp_order = observed_order(Integrator::Exponential);
    let euler_order = observed_order(Integrator::Euler);
    assert!(
        (exp_order - 2.0).abs() < 0.2,
        "exponential order {exp_order}"
    );
    assert!((euler_order - 1.0).abs() < 0.2, "Euler order {euler_order}");
}

#[test]
fn exponential_stays_bounded_at_100_response_times_where_euler_blows_up() {
    let p = air();
    let d = 50e-6;
    let tau = 1.0 / p.stokes_rate(d);
    let wind = [8.0, 0.0, 0.0];
    let wt = terminal_velocity(&p, d);
    for scheme in [Integrator::Exponential, Integrator::Euler] {
        let mut pos = [0.0, 0.0, 1.0];
        let mut vel = [0.0, 0.0, 1.0];
        let mut max_speed: f64 = 0.0;
        for _ in 0..50 {
            advance_grain(
                scheme,
                &mut pos,
                &mut vel,
                wind,
                p.stokes_rate(d),
                d,
                p.viscosity,
                p.gravity,
                100.0 * tau,
            );
            max_speed = max_speed.max((vel[0].powi(2) + vel[2].powi(2)).sqrt());
        }
        match scheme {
            Integrator::Exponential => {
                // Bounded, and at the end exactly the wind plus settling.
                assert!(max_speed < 8.0 + wt + 1.0, "max speed {max_speed}");
                approx::assert_relative_eq!(vel[0], 8.0, max_relative = 1e-6);
                approx::assert_relative_eq!(-vel[2], wt, max_relative = 1e-3);
            }
            Integrator::Euler => assert!(
                max_speed >= 1e6 || max_speed.is_nan(),
                "Euler stayed bounded: {max_speed}"
            ),
        }
    }
}

/// Monte Carlo mean of f(d) and its standard error over `n` draws.
fn monte_carlo(law: &SizeLaw, n: usize, f: impl Fn(f64) -> f64) -> (f64, f64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(42);
    let (mut s, mut s2) = (0.0, 0.0);
    for _ in 0..n {
        let x = f(law.sample(&mut rng));
        s += x;
        s2 += x * x;
    }
    let mean = s / n as f64;
    let var = s2 / n as f64 - mean * mean;
    (mean, (var / n as f64).sqrt())
}

#[test]
fn truncated_lognormal_moments_match_monte_carlo() {
    // A strongly truncated bed (σ_d = ⟨d⟩ = 100 µm, d_min = 50 µm keeps ~70 %).
    let mut scene = Scene::default();
    scene.bed.mean_diameter = 100e-6;
    scene.bed.diameter_sd = 100e-6;
    let scene = scene.with_overrides(&[]).unwrap();
    let bed = Bed::from_scene(&scene).unwrap();
    assert!(bed.law.kept_fraction() < 0.9);
    let n = 1_000_000;
    for k in [1.0, 2.0, 3.0] {
        let (mean, se) = monte_carlo(&bed.law, n, |d| (d * 1e4).powf(k));
        let analytic = bed.law.moment(k) * 1e4f64.powf(k);
        assert!(
            (mean - analytic).abs() < 3.0 * se,
            "<d^{k}>: MC {mean} ± {se}, analytic {analytic}"
        );
    }
    // Mass moments used by the splash law.
    let (m_mc, m_se) = monte_carlo(&bed.law, n, |d| bed.grain_mass(d));
    assert!(
        (m_mc - bed.mean_mass).abs() < 3.0 * m_se,
        "<m>: {m_mc} ± {m_se} vs {}",
        bed.mean_mass
    );
    let (m2_mc, m2_se) = monte_carlo(&bed.law, n, |d| bed.grain_mass(d).powi(2));
    let m2 = bed.mass_sd.powi(2) + bed.mean_mass.powi(2);
    assert!(
        (m2_mc - m2).abs() < 3.0 * m2_se,
        "<m²>: {m2_mc} ± {m2_se} vs {m2}"
    );
    // Every draw respects the truncation.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    assert!((0..100_000).all(|_| bed.law.sample(&mut rng) >= 50e-6));
}

/// The truncated law's CDF, P(d ≤ x | d ≥ d_min), from its parameters.
fn truncated_cdf(law: &SizeLaw, x: f64) -> f64 {
    let SizeLaw::TruncatedLognormal { mu, s, d_min } = *law else {
        panic!("not a lognormal law");
    };
    let phi = |d: f64| saltation::bed::normal_cdf((d.ln() - mu) / s);
    ((phi(x) - phi(d_min)) / (1.0 - phi(d_min))).max(0.0)
}

#[test]
fn sampled_diameters_follow_the_truncated_law_and_stay_inside_it() {
    // The study's beds (sigma_d/<d> = 0.5 and 1), the widest accepted (1.5)
    // and a hard truncation (d_min at 80 % of <d>), 1e5 draws each.
    for (mean, sd, d_min) in [
        (200e-6, 100e-6, 50e-6),
        (200e-6, 200e-6, 50e-6),
        (200e-6, 300e-6, 50e-6),
        (100e-6, 100e-6, 80e-6),
    ] {
        let scene = Scene::default()
            .with_overrides(&[
                format!("bed.mean_diameter={mean}"),
                format!("bed.diameter_sd={sd}"),
                format!("bed.min_diameter={d_min}"),
            ])
            .unwrap();
        let bed = Bed::from_scene(&scene).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let n = 100_000;
        let mut d: Vec<f64> = (0..n).map(|_| bed.law.sample(&mut rng)).collect();
        assert!(
            d.iter().all(|x| x.is_finite() && *x >= d_min),
            "a draw below d_min = {d_min} (sd {sd})"
        );
        d.sort_by(f64::total_cmp);
        // The lower edge is populated (the truncation cuts, it does not shift)
        // and the empirical CDF is the truncated law's, within 4.5 binomial
        // standard errors, at the edge and through the body and tail.
        for x in [1.02 * d_min, 0.5 * mean, mean, 2.0 * mean, 4.0 * mean] {
            let p = truncated_cdf(&bed.law, x);
            let got = d.partition_point(|y| *y <= x) as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt().max(1.0 / n as f64);
            assert!(
                (got - p).abs() < 4.5 * se,
                "sd {sd}, d_min {d_min}: P(d <= {x:e}) = {got}, law {p} ± {se}"
            );
        }
    }
}

#[test]
fn a_spread_beyond_any_snow_bed_is_refused_naming_both_keys() {
    let bed = |sd: &str, mean: &str| {
        Scene::default()
            .with_overrides(&[
                format!("bed.diameter_sd={sd}"),
                format!("bed.mean_diameter={mean}"),
            ])
            .map(|s| Bed::from_scene(&s))
            .unwrap()
    };
    // Inside bed.diameter_sd's own range [0, 0.01] m, 50 times <d>.
    let e = bed("0.01", "200e-6").unwrap_err().to_string();
    for w in [
        "bed.diameter_sd = 0.01",
        "bed.mean_diameter = 2e-4 m",
        "sigma_d/<d> <= 1.5",
        "bed.diameter_sd <= 3e-4 m",
        "ratio is 50",
    ] {
        assert!(e.contains(w), "{e} lacks {w}");
    }
    assert!(!e.contains('\n'), "{e}");
    // The bound itself, in other digits, and the study's beds are accepted.
    assert!(bed("3e-4", "2e-4").is_ok());
    assert!(bed("1.5e-4", "1e-4").is_ok());
    assert!(bed("200e-6", "200e-6").is_ok());
    assert!(bed("3.01e-4", "2e-4").is_err());
}

#[test]
fn uniform_bed_and_fluid_threshold() {
    let bed = Bed::from_scene(&Scene::default()).unwrap();
    let m = 918.4 * std::f64::consts::PI / 6.0 * 200e-6f64.powi(3);
    approx::assert_relative_eq!(bed.mean_mass, m, max_relative = 1e-12);
    assert_eq!(bed.mass_sd, 0.0);
    // τ_ft = A² (ρ_p − ρ_f) g ⟨d⟩ = 0.01 · 917.06 · 9.81 · 2e-4.
    approx::assert_relative_eq!(
        bed.threshold_stress,
        0.01 * (918.4 - 1.34) * 9.81 * 200e-6,
        max_relative = 1e-12
    );
    approx::assert_relative_eq!(
        bed.threshold_u_star,
        (bed.threshold_stress / 1.34).sqrt(),
        max_relative = 1e-12
    );
}

/// Newton's third law across the grain step: over whole hops, launch to impact,
/// the horizontal momentum the parcels gain from the air equals what the air is
/// handed as reaction, to round-off. An impacting parcel keeps only the part of
/// its last step before the bed crossing (its state is interpolated there), so
/// the air must be handed only that part of the last step's drag; handing it
/// the whole step's breaks the balance at first order in dt.
#[test]
fn air_and_parcels_exchange_streamwise_momentum_exactly_up_to_the_impact() {
    use saltation::flow::{Domain, Flow, PrescribedFlow};
    use saltation::grains::{step_parcels, GrainStep, Launch, Parcels, StepEvents, StepScratch};
    let drag = air();
    let domain = Domain {
        lx: 1.0,
        ly: 1.0,
        lz: 1.0,
    };
    let mut flow = PrescribedFlow::new(domain, 0.4, 1e-4);
    let mut parcels = Parcels::default();
    let mut launched = [0.0; 2];
    for k in 0..40 {
        let d = 100e-6 + 5e-6 * k as f64;
        let grain_mass = drag.grain_density * std::f64::consts::PI / 6.0 * d.powi(3);
        let launch = Launch {
            position: [0.025 * k as f64, 0.5, 1e-4 * (1 + k % 3) as f64],
            // Some slower than the wind, some faster, some across it.
            velocity: [
                0.2 + 0.15 * k as f64,
                0.3 - 0.02 * k as f64,
                0.4 + 0.03 * k as f64,
            ],
            diameter: d,
            count: 1.0 + k as f64,
            id: k as u64,
        };
        launched[0] += launch.count * grain_mass * launch.velocity[0];
        launched[1] += launch.count * grain_mass * launch.velocity[1];
        parcels.push(&launch, grain_mass, &drag);
    }
    let cfg = GrainStep {
        scheme: Integrator::Exponential,
        drag,
        dt: 2e-3,
    };
    let (mut scratch, mut events) = (StepScratch::default(), StepEvents::default());
    let (mut to_air, mut landed) = ([0.0; 2], [0.0; 2]);
    let mut steps = 0;
    while !parcels.is_empty() {
        step_parcels(&mut flow, &mut parcels, &mut scratch, &mut events, &cfg);
        let force = flow.particle_force_total();
        for (total, f) in to_air.iter_mut().zip(force) {
            *total += f * cfg.dt;
        }
        for impact in &events.impacts {
            let mass = impact.count * impact.grain_mass;
            for (total, u) in landed.iter_mut().zip(impact.velocity) {
                *total += mass * u;
            }
        }
        assert_eq!(events.exited_mass, 0.0, "a parcel left through the top");
        flow.step(cfg.dt).unwrap();
        steps += 1;
        assert!(steps < 100_000, "the parcels never landed");
    }
    for a in 0..2 {
        let gained = landed[a] - launched[a];
        assert!(
            gained.abs() > 1e-7,
            "axis {a}: the test exchanges no momentum"
        );
        approx::assert_relative_eq!(gained, -to_air[a], max_relative = 1e-12);
    }
}
