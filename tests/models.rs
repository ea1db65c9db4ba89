//! The mass-flux laws against hand-computed values, their thresholds, the table
//! they tabulate into, and the Doorschot & Lehning (2002) reference model.

use approx::assert_relative_eq;
use saltation::models::{
    literature_laws, tabulate, Bagnold, DoorschotLehning, Duran, FluxConditions, MassFluxLaw,
    ModelError, PomeroyGray, Regime, Sorensen,
};

/// ⟨d⟩ = 200 µm, u*,it = 0.175 m s⁻¹, ρ = 1.34 kg m⁻³, g = 9.81 m s⁻².
fn s1() -> FluxConditions {
    FluxConditions {
        u_star_it: 0.175,
        diameter: 200e-6,
        air_density: 1.34,
        gravity: 9.81,
    }
}

/// ⟨d⟩ = 300 µm, u*,it = 0.25 m s⁻¹, ρ = 1.2 kg m⁻³, g = 9.8 m s⁻².
fn other() -> FluxConditions {
    FluxConditions {
        u_star_it: 0.25,
        diameter: 300e-6,
        air_density: 1.2,
        gravity: 9.8,
    }
}

// Hand computation at u* = 0.5, S1 conditions (r = u*,it/u* = 0.35, ρ/g = 0.136595...):
//   Bagnold   1.5 √0.8 (1.34/9.81) 0.125                      = 0.022907730044722616
//   Bagnold   2.8 √0.8 (1.34/9.81) 0.125                      = 0.04276109608348221
//   P & G     0.68 (1.34/9.81) 0.175 · 0.5 (1 − 0.1225)       = 0.007131811926605505
//   Sørensen  (1.34/9.81) 0.125 (1 − 0.1225)(2.6 + 2.5·0.1225 + 2·0.35) = 0.05403171588302752
//   Durán     8.5 (1.34/9.81) 0.175 · 0.25 (1 − 0.1225)       = 0.044573824541284404
// and at u* = 0.7 with the other conditions (r = 0.25/0.7):
//   Bagnold 0.0690130422456509, P & G 0.012712827988338192,
//   Sørensen 0.1331294825072886, Durán 0.11123724489795916.
#[test]
fn laws_match_hand_computed_values() {
    let c = s1();
    assert_relative_eq!(
        Bagnold::uniform().flux(0.5, &c),
        0.022907730044722616,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        Bagnold::non_uniform().flux(0.5, &c),
        0.04276109608348221,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        PomeroyGray::default().flux(0.5, &c),
        0.007131811926605505,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        Sorensen::default().flux(0.5, &c),
        0.05403171588302752,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        Duran::default().flux(0.5, &c),
        0.044573824541284404,
        max_relative = 1e-13
    );
    let c = other();
    assert_relative_eq!(
        Bagnold::uniform().flux(0.7, &c),
        0.0690130422456509,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        PomeroyGray::default().flux(0.7, &c),
        0.012712827988338192,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        Sorensen::default().flux(0.7, &c),
        0.1331294825072886,
        max_relative = 1e-13
    );
    assert_relative_eq!(
        Duran::default().flux(0.7, &c),
        0.11123724489795916,
        max_relative = 1e-13
    );
}

#[test]
fn laws_are_linear_in_their_coefficients() {
    let c = s1();
    let one = Duran::new(1.0).flux(0.6, &c);
    assert_relative_eq!(
        Duran::new(3.0).flux(0.6, &c),
        3.0 * one,
        max_relative = 1e-14
    );
    let s = |a, b, g| Sorensen::new(a, b, g).flux(0.6, &c);
    assert_relative_eq!(
        s(2.6, 2.5, 2.0),
        2.6 * s(1.0, 0.0, 0.0) + 2.5 * s(0.0, 1.0, 0.0) + 2.0 * s(0.0, 0.0, 1.0),
        max_relative = 1e-14
    );
}

#[test]
fn threshold_laws_are_zero_at_and_below_threshold() {
    let c = s1();
    let laws: [&dyn MassFluxLaw; 3] = [
        &PomeroyGray::default(),
        &Sorensen::default(),
        &Duran::default(),
    ];
    for law in laws {
        for u in [0.0, 0.05, 0.17, 0.175] {
            assert_eq!(law.flux(u, &c), 0.0, "{} at u* = {u}", law.name());
        }
        assert!(
            law.flux(0.176, &c) > 0.0,
            "{} just above threshold",
            law.name()
        );
    }
    // Bagnold has no threshold: zero only without wind.
    assert_eq!(Bagnold::uniform().flux(0.0, &c), 0.0);
    assert_eq!(Bagnold::uniform().flux(-0.3, &c), 0.0);
    assert!(Bagnold::uniform().flux(0.1, &c) > 0.0);
}

#[test]
fn derivative_of_duran_in_threshold_matches_finite_difference() {
    let c = s1();
    let d = Duran::default();
    let h = 1e-6;
    let up = d.flux(
        0.5,
        &FluxConditions {
            u_star_it: c.u_star_it + h,
            ..c
        },
    );
    let down = d.flux(
        0.5,
        &FluxConditions {
            u_star_it: c.u_star_it - h,
            ..c
        },
    );
    assert_relative_eq!(
        d.d_flux_d_threshold(0.5, &c),
        (up - down) / (2.0 * h),
        max_relative = 1e-7
    );
    assert_eq!(d.d_flux_d_threshold(0.1, &c), 0.0);
}

#[test]
fn parameters_and_literature_laws() {
    assert_eq!(Bagnold::for_bed(0.0).parameters(), vec![("C", 1.5)]);
    assert_eq!(Bagnold::for_bed(1e-4).parameters(), vec![("C", 2.8)]);
    assert_eq!(PomeroyGray::default().parameters(), vec![("C_m_s", 0.68)]);
    assert_eq!(
        Sorensen::default().parameters(),
        vec![("alpha", 2.6), ("beta", 2.5), ("gamma", 2.0)]
    );
    assert_eq!(Duran::default().parameters(), vec![("C", 8.5)]);
    let names: Vec<String> = literature_laws(false)
        .iter()
        .map(|l| l.name().to_string())
        .collect();
    assert_eq!(names, ["bagnold", "pomeroy_gray", "sorensen", "duran"]);
    assert_eq!(literature_laws(true)[0].parameters(), vec![("C", 2.8)]);
    for l in literature_laws(false) {
        assert!(!l.reference().is_empty());
    }
}

#[test]
fn tabulate_writes_one_column_per_law() {
    let laws = literature_laws(false);
    let refs: Vec<&dyn MassFluxLaw> = laws.iter().map(|b| b.as_ref()).collect();
    let t = tabulate(&refs, &[0.1, 0.5, 0.8], &s1()).unwrap();
    assert_eq!(
        t.header(),
        [
            "u_star_m_s",
            "Q_bagnold_kg_m_s",
            "Q_pomeroy_gray_kg_m_s",
            "Q_sorensen_kg_m_s",
            "Q_duran_kg_m_s"
        ]
    );
    assert_eq!(t.rows.len(), 3);
    assert_eq!(t.rows[0].q_kg_m_s[3], 0.0); // Durán below threshold
    assert_relative_eq!(
        t.rows[1].q_kg_m_s[0],
        0.022907730044722616,
        max_relative = 1e-13
    );
    // CSV round trip: numbers parse back exactly.
    let csv = t.to_csv();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0], t.header().join(","));
    let second: Vec<f64> = lines[2].split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(second[0], 0.5);
    assert_eq!(second[1..], t.rows[1].q_kg_m_s[..]);
}

#[test]
fn tabulate_rejects_bad_input() {
    let d = Duran::default();
    let laws: [&dyn MassFluxLaw; 1] = [&d];
    assert!(matches!(
        tabulate(&laws, &[f64::NAN], &s1()),
        Err(ModelError::InvalidInput { .. })
    ));
    assert!(matches!(
        tabulate(&laws, &[-0.1], &s1()),
        Err(ModelError::InvalidInput { .. })
    ));
    let bad = FluxConditions {
        diameter: 0.0,
        ..s1()
    };
    let e = tabulate(&laws, &[0.5], &bad).unwrap_err();
    assert!(e.to_string().contains("diameter"), "{e}");
    let dup: [&dyn MassFluxLaw; 2] = [&d, &d];
    assert!(matches!(
        tabulate(&dup, &[0.5], &s1()),
        Err(ModelError::DuplicateLaw(_))
    ));
}

#[test]
fn doorschot_lehning_is_zero_at_and_below_threshold() {
    let m = DoorschotLehning::default();
    let c = s1();
    for u in [0.0, 0.1, 0.175] {
        assert_eq!(m.flux(u, &c), 0.0, "u* = {u}");
        assert_eq!(m.steady_state(u, &c).unwrap().regime, Regime::None);
    }
}

#[test]
fn doorschot_lehning_flux_is_positive_and_rises_with_u_star() {
    let m = DoorschotLehning::default();
    let c = s1();
    let u_stars = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
    let mut last = 0.0;
    for u in u_stars {
        let s = m.steady_state(u, &c).unwrap();
        let q = s.flux_kg_m_s;
        assert!(q.is_finite() && q > 0.0, "u* = {u}: Q = {q}");
        assert!(q > last, "u* = {u}: Q = {q} not above {last}");
        assert_eq!(m.flux(u, &c), q);
        // The bed stress lies between the threshold stress and the surface stress.
        let tau_t = c.air_density * c.u_star_it * c.u_star_it;
        assert!(s.bed_stress_pa >= tau_t * (1.0 - 1e-12) && s.bed_stress_pa < s.surface_stress_pa);
        let hop = s.hop.unwrap();
        assert!(hop.flight_time > 0.0 && hop.hop_length > 0.0 && hop.apex > m.roughness_length);
        assert!(s.grains_per_m2 > 0.0);
        // Q = m N ū exactly.
        assert_relative_eq!(
            q,
            m.grain_mass(c.diameter) * s.grains_per_m2 * hop.mean_speed,
            max_relative = 1e-12
        );
        last = q;
    }
    // Same order of magnitude as the analytic laws at u* = 0.5.
    let duran = Duran::default().flux(0.5, &c);
    let q = m.flux(0.5, &c);
    assert!(
        q > 0.1 * duran && q < 10.0 * duran,
        "DL {q} vs Durán {duran}"
    );
}

#[test]
fn doorschot_lehning_ballistic_hop_without_drag() {
    // A grain so dense that drag is negligible, in still air: the hop is the
    // parabola, flight time 2 u0 sin α / g and length u0² sin 2α / g. Forward
    // Euler is first order: the error is about dt/t_i and falls tenfold with dt.
    let c = s1();
    let u0 = 1.0;
    let a = 25f64.to_radians();
    let t_exact = 2.0 * u0 * a.sin() / c.gravity;
    for (dt, tol) in [(1e-4, 2e-3), (1e-5, 2e-4)] {
        let m = DoorschotLehning {
            grain_density: 1e15,
            max_time_step: dt,
            ..DoorschotLehning::default()
        };
        let hop = m.hop(u0, u0, 0.0, 0.0, &c).unwrap();
        assert_relative_eq!(hop.flight_time, t_exact, max_relative = tol);
        assert_relative_eq!(
            hop.hop_length,
            u0 * u0 * (2.0 * a).sin() / c.gravity,
            max_relative = tol
        );
        assert_relative_eq!(hop.impact_speed, u0, max_relative = tol);
        assert_relative_eq!(hop.impact_angle, a, max_relative = 3.0 * tol);
        assert_relative_eq!(hop.mean_speed, u0 * a.cos(), max_relative = 1e-9);
        let apex = (u0 * a.sin()).powi(2) / (2.0 * c.gravity);
        assert_relative_eq!(
            hop.apex - m.roughness_length,
            apex,
            max_relative = 2.0 * tol
        );
    }
}

#[test]
fn doorschot_lehning_wind_profile() {
    let m = DoorschotLehning::default();
    let rho = 1.34;
    let (tau_s, z0) = (rho * 0.5f64.powi(2), m.roughness_length);
    // Without grain stress (τ_a = τ_s) it is the log law.
    let z = 0.05;
    assert_relative_eq!(
        m.wind_speed(z, tau_s, tau_s, 0.01, rho),
        0.5 / 0.4 * (z / z0).ln(),
        max_relative = 1e-12
    );
    // With grains it is slower inside the layer, continuous at h_s, and runs
    // parallel to the log law above it.
    let (tau_a, hs) = (0.3 * tau_s, 0.01);
    let below = m.wind_speed(hs * (1.0 - 1e-9), tau_a, tau_s, hs, rho);
    let above = m.wind_speed(hs * (1.0 + 1e-9), tau_a, tau_s, hs, rho);
    assert_relative_eq!(below, above, max_relative = 1e-6);
    assert!(m.wind_speed(0.005, tau_a, tau_s, hs, rho) < 0.5 / 0.4 * (0.005 / z0).ln());
    let log = |z: f64| 0.5 / 0.4 * (z / z0).ln();
    let gap = |z: f64| log(z) - m.wind_speed(z, tau_a, tau_s, hs, rho);
    assert_relative_eq!(gap(0.05), gap(0.1), max_relative = 1e-9);
    assert_eq!(m.wind_speed(z0 / 2.0, tau_a, tau_s, hs, rho), 0.0);
}

#[test]
fn doorschot_lehning_rejects_bad_parameters() {
    let c = s1();
    let bad = DoorschotLehning {
        restitution: 1.5,
        ..DoorschotLehning::default()
    };
    assert!(bad
        .steady_state(0.5, &c)
        .unwrap_err()
        .to_string()
        .contains("restitution"));
    assert!(bad.flux(0.5, &c).is_nan());
    let bad = DoorschotLehning {
        ejection_angle_deg: 95.0,
        ..DoorschotLehning::default()
    };
    assert!(bad.validate().is_err());
    assert!(DoorschotLehning::default()
        .steady_state(f64::NAN, &c)
        .is_err());
    // tabulate turns the NaN into an error rather than a silent column.
    let laws: [&dyn MassFluxLaw; 1] = [&bad];
    assert!(matches!(
        tabulate(&laws, &[0.5], &c),
        Err(ModelError::NonFinite { .. })
    ));
}

#[test]
fn doorschot_lehning_stress_distribution_average() {
    let m = DoorschotLehning {
        stress_classes: 8,
        ..DoorschotLehning::default()
    };
    let c = s1();
    let q = m.flux(0.4, &c);
    assert!(q.is_finite() && q > 0.0, "{q}");
    // Gusts above threshold give some flux below the mean-stress threshold.
    assert!(m.flux(0.15, &c) > 0.0);
}
