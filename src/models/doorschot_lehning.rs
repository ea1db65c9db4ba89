//! The steady-state saltation model of Doorschot & Lehning (2002), carried as a
//! reference curve Q(u\*) (Doorschot & Lehning 2002; docs/model.md §7.6).
//!
//! J. J. J. Doorschot and M. Lehning (2002), Equilibrium saltation: mass fluxes,
//! aerodynamic entrainment, and dependence on grain properties,
//! *Boundary-Layer Meteorology* 104, 111–130.
//!
//! # The algorithm, and the choices made here
//!
//! The model follows one **representative trajectory** through a wind profile
//! that the grains themselves have slowed, and closes the momentum budget of the
//! saltation layer:
//!
//! 1. **Stresses.** τ_s = ρ_f u\*² is the total stress, τ_t = ρ_f u\*,it² the
//!    threshold stress; τ_a is the air-borne stress left at the bed. For
//!    u\* ≤ u\*,it there is no saltation and Q = 0.
//! 2. **Saltation-modified wind profile.** Between z₀ and the saltation-layer
//!    height h_s the air-borne stress grows linearly in ln z, τ(z) = τ_a + B ln(z/z₀)
//!    with B = (τ_s − τ_a)/ln(h_s/z₀), and du/dz = √(τ(z)/ρ_f)/(κ z), which
//!    integrates to u(z) = 2[(τ_a + B ln(z/z₀))^{3/2} − τ_a^{3/2}]/(3 B κ √ρ_f)
//!    (Doorschot & Lehning 2002, sect. 2). *Choice:* above h_s the stress is
//!    τ_s and the profile continues as u(h_s) + (u\*/κ) ln(z/h_s), so it joins
//!    the undisturbed log law with a continuous gradient. *Choice:* h_s is the
//!    drag-reduced apex of the ejection, h_s = z₀ + f_h (u₀ sin α_e)²/(2g) with
//!    f_h = 0.6 ([`DoorschotLehning::layer_height_factor`]), the factor of the
//!    SNOWPACK implementation of the model.
//! 3. **Trajectories.** A grain leaves the bed (z = z₀) at the ejection angle
//!    α_e = 25° with the ejection speed u₀ = c_u √((τ_s − τ_a)/ρ_f), c_u = 2.9
//!    (Doorschot & Lehning's value; values of 2.9–3.1 are in use; SNOWPACK now
//!    uses 3.1). It moves under drag and gravity, integrated by **forward Euler**
//!    (position and velocity both advanced with the old values), with the drag
//!    coefficient C_D = 24/Re + 6/(1 + √Re) + 0.4 (White 1991, *Viscous Fluid
//!    Flow*, eq. 3-225), Re = U_r d/ν_f. *Choice:* the time step is the smallest
//!    of [`DoorschotLehning::max_time_step`] (10⁻⁴ s), 1/20 of the Stokes
//!    response time and 1/400 of the drag-free flight time 2u₀ sin α_e/g, so
//!    even the short hops near threshold are resolved; the impact (return to
//!    z₀) is located by linear interpolation inside the last step. The hop
//!    gives the flight time t_i, the impact velocity (u_i, α_i) and the mean
//!    horizontal grain speed ū = hop length / t_i.
//! 4. **Momentum budget.** Each grain takes τ₁ = m (u_i cos α_i − u₀ cos α_e)/t_i
//!    from the air; N = (τ_s − τ_a)/τ₁ grains per unit area carry the
//!    grain-borne stress, and Q = m N ū, with m = ρ_p π d³/6.
//! 5. **Bed stress by bisection.** Saltation at bed stress τ_a is
//!    *self-sustaining* when a grain launched at u₀(τ_a) and re-launched after
//!    each impact with the speed e u_i (e = 0.5, Doorschot & Lehning's
//!    elasticity; also √ε_r of docs/model.md §3.1) at α_e does not decay: after
//!    [`DoorschotLehning::rebounds_tested`] (3) rebounds its apex exceeds that
//!    of the first hop. τ_a is the smallest self-sustaining value, found by
//!    bisection. *Choice:* the bracket starts at τ_t, not at 0: the u\*,it given
//!    here is by definition (docs/model.md §7.6) the bed friction velocity during
//!    steady saltation, so the bed stress does not drop below it (Owen 1964,
//!    *J. Fluid Mech.* 20, 225–242, second hypothesis). When saltation
//!    sustains itself at τ_t, τ_a = τ_t ([`Regime::Rebound`]); otherwise the
//!    bracket is located by scanning (τ_t, τ_s) in 16 steps and refined by
//!    bisection.
//! 6. **Aerodynamic entrainment.** When no τ_a below τ_s is self-sustaining
//!    (weak saltation), grains are lifted by the air alone: N = η (τ_a − τ_t) t_i
//!    grains per unit area, with η = C_ae/(8π d²) (docs/model.md §3.3, C_ae = 1.5),
//!    and τ_a is the fixed point of τ_a = τ_s − N τ₁, found by the damped
//!    iteration of the paper (mean of the old and new value) to 10⁻⁶ τ_s
//!    ([`Regime::Aerodynamic`]). *Choice:* the entrainment threshold is the same
//!    τ_t, since the model is given one threshold.
//! 7. **Shear-stress distribution (optional).** The published model averages Q
//!    over an exponential distribution of the surface stress with mean τ_s,
//!    p(τ) = e^{−τ/τ_s}/τ_s. With [`DoorschotLehning::stress_classes`] = k > 0 the
//!    flux is the midpoint-rule mean over k classes of τ in [τ_t, 15 τ_s]; then
//!    Q > 0 also below u\*,it (gusts exceed it). The default, k = 0, uses the
//!    representative stress alone, so Q = 0 at or below u\*,it like the other
//!    laws.
//!
//! *Choice:* the viscosity in Re is the kinematic viscosity ν_f of the scene
//! (the scene default, docs/model.md §8), 1.24×10⁻⁵ m² s⁻¹.
//!
//! **In practice**, with the defaults and the reference study's beds (100–400 µm,
//! u\*,it 0.15–0.3 m s⁻¹), the rebound test already succeeds at τ_t once u\*
//! exceeds u\*,it by a few per cent, so τ_a = τ_t — Owen's closure — and
//! Q = (τ_s − τ_t) L/Δu_x with L the hop length and Δu_x the horizontal speed
//! gained in flight; the bisection and the aerodynamic branch act only just
//! above threshold, where Q is tiny. One evaluation takes well under a
//! millisecond.

use super::{FluxConditions, MassFluxLaw, ModelError};

/// Which closure set the bed stress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// u\* ≤ u\*,it (or no hop possible): no saltation.
    None,
    /// Self-sustaining saltation: τ_a from the rebound bisection.
    Rebound,
    /// Weak saltation fed by aerodynamic entrainment: τ_a from its fixed point.
    Aerodynamic,
}

/// One computed hop of the representative grain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hop {
    /// Launch speed [m s⁻¹].
    pub launch_speed: f64,
    /// Flight time t_i \[s\].
    pub flight_time: f64,
    /// Horizontal hop length \[m\].
    pub hop_length: f64,
    /// Mean horizontal grain speed ū = hop length / t_i [m s⁻¹].
    pub mean_speed: f64,
    /// Impact speed |u_i| [m s⁻¹].
    pub impact_speed: f64,
    /// Horizontal impact velocity u_i cos α_i [m s⁻¹].
    pub impact_horizontal_speed: f64,
    /// Impact angle α_i below the horizontal \[rad\].
    pub impact_angle: f64,
    /// Highest point of the hop \[m\].
    pub apex: f64,
}

/// The steady state the model finds at one surface stress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyState {
    /// Which closure set τ_a.
    pub regime: Regime,
    /// Total (surface) stress τ_s = ρ_f u\*² \[Pa\].
    pub surface_stress_pa: f64,
    /// Air-borne stress at the bed τ_a \[Pa\].
    pub bed_stress_pa: f64,
    /// Ejection speed u₀ [m s⁻¹].
    pub ejection_speed_m_s: f64,
    /// The representative hop (none without saltation).
    pub hop: Option<Hop>,
    /// Saltating grains per unit bed area N \[m⁻²\].
    pub grains_per_m2: f64,
    /// Stress carried by one grain τ₁ [Pa m²] (momentum per unit time).
    pub stress_per_grain: f64,
    /// Integrated mass flux Q [kg m⁻¹ s⁻¹].
    pub flux_kg_m_s: f64,
}

/// Doorschot & Lehning's (2002) steady-state saltation model (see the module docs
/// for each step and each choice).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoorschotLehning {
    /// Grain (ice) density ρ_p [kg m⁻³].
    pub grain_density: f64,
    /// Air kinematic viscosity ν_f [m² s⁻¹].
    pub kinematic_viscosity: f64,
    /// Aerodynamic roughness length of the bed z₀ \[m\]; grains leave and land at z₀.
    pub roughness_length: f64,
    /// von Kármán constant κ.
    pub von_karman: f64,
    /// Ejection angle α_e \[degrees\].
    pub ejection_angle_deg: f64,
    /// c_u in u₀ = c_u √((τ_s − τ_a)/ρ_f).
    pub ejection_speed_ratio: f64,
    /// Rebound speed over impact speed e.
    pub restitution: f64,
    /// f_h in h_s = z₀ + f_h (u₀ sin α_e)²/(2g).
    pub layer_height_factor: f64,
    /// Rebounds followed by the self-sustaining test.
    pub rebounds_tested: usize,
    /// Aerodynamic entrainment coefficient C_ae [grains m² N⁻¹ s⁻¹].
    pub entrainment_coefficient: f64,
    /// Classes of the surface-stress distribution (0: representative stress only).
    pub stress_classes: usize,
    /// Largest forward-Euler time step \[s\].
    pub max_time_step: f64,
}

impl Default for DoorschotLehning {
    /// The scene defaults (docs/model.md §8) (ρ_p, ν_f, z₀, κ, C_ae) and of the paper.
    fn default() -> DoorschotLehning {
        DoorschotLehning {
            grain_density: 918.4,
            kinematic_viscosity: 1.24e-5,
            roughness_length: 1e-5,
            von_karman: 0.4,
            ejection_angle_deg: 25.0,
            ejection_speed_ratio: 2.9,
            restitution: 0.5,
            layer_height_factor: 0.6,
            rebounds_tested: 3,
            entrainment_coefficient: 1.5,
            stress_classes: 0,
            max_time_step: 1e-4,
        }
    }
}

/// Most forward-Euler steps of one hop before it is declared lost.
const MAX_STEPS: usize = 2_000_000;
/// Relative tolerance of the bisection and of the fixed point, in units of τ_s.
const STRESS_TOL: f64 = 1e-6;
/// Top of the stress distribution in units of its mean.
const STRESS_MAX_FACTOR: f64 = 15.0;

/// The saltation-modified wind profile of step 2.
#[derive(Debug, Clone, Copy)]
struct Profile {
    z0: f64,
    tau_a: f64,
    tau_s: f64,
    hs: f64,
    kappa: f64,
    rho: f64,
    b: f64,
    u_hs: f64,
}

impl Profile {
    fn new(z0: f64, tau_a: f64, tau_s: f64, hs: f64, kappa: f64, rho: f64) -> Profile {
        let span = (hs / z0).ln();
        let b = if span > 1e-12 {
            (tau_s - tau_a).max(0.0) / span
        } else {
            0.0
        };
        let mut p = Profile {
            z0,
            tau_a,
            tau_s,
            hs,
            kappa,
            rho,
            b,
            u_hs: 0.0,
        };
        p.u_hs = p.inner(hs);
        p
    }

    /// u(z) for z₀ ≤ z ≤ h_s.
    fn inner(&self, z: f64) -> f64 {
        let s = (z / self.z0).ln().max(0.0);
        if self.b * s <= 1e-12 * self.tau_s.max(f64::MIN_POSITIVE) {
            // τ(z) ≈ τ_a over the layer: plain log law with √(τ_a/ρ).
            return (self.tau_a / self.rho).sqrt() / self.kappa * s;
        }
        2.0 * ((self.tau_a + self.b * s).powf(1.5) - self.tau_a.powf(1.5))
            / (3.0 * self.b * self.kappa * self.rho.sqrt())
    }

    fn speed(&self, z: f64) -> f64 {
        if z <= self.z0 {
            0.0
        } else if z <= self.hs {
            self.inner(z)
        } else {
            self.u_hs + (self.tau_s / self.rho).sqrt() / self.kappa * (z / self.hs).ln()
        }
    }
}

impl DoorschotLehning {
    /// Check the model's own parameters (all finite; densities, viscosity, z₀,
    /// κ, c_u, f_h, C_ae and the time step > 0; 0° < α_e < 90°; 0 < e ≤ 1;
    /// at least one rebound tested).
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            ("grain density [kg m-3]", self.grain_density),
            ("kinematic viscosity [m2 s-1]", self.kinematic_viscosity),
            ("roughness length [m]", self.roughness_length),
            ("von Karman constant", self.von_karman),
            ("ejection speed ratio", self.ejection_speed_ratio),
            ("layer height factor", self.layer_height_factor),
            (
                "entrainment coefficient [m2 N-1 s-1]",
                self.entrainment_coefficient,
            ),
            ("max time step [s]", self.max_time_step),
        ];
        for (quantity, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ModelError::InvalidInput {
                    quantity,
                    value,
                    expected: "a finite value > 0",
                });
            }
        }
        let a = self.ejection_angle_deg;
        if !(a > 0.0 && a < 90.0) {
            return Err(ModelError::InvalidInput {
                quantity: "ejection angle [deg]",
                value: a,
                expected: "a value in (0, 90)",
            });
        }
        let e = self.restitution;
        if !(e > 0.0 && e <= 1.0) {
            return Err(ModelError::InvalidInput {
                quantity: "restitution",
                value: e,
                expected: "a value in (0, 1]",
            });
        }
        if self.rebounds_tested == 0 {
            return Err(ModelError::InvalidInput {
                quantity: "rebounds tested",
                value: 0.0,
                expected: "at least 1",
            });
        }
        Ok(())
    }

    /// Grain mass m = ρ_p π d³/6 \[kg\].
    pub fn grain_mass(&self, diameter: f64) -> f64 {
        self.grain_density * std::f64::consts::PI * diameter.powi(3) / 6.0
    }

    /// Ejection speed u₀ = c_u √((τ_s − τ_a)/ρ_f) [m s⁻¹] (0 when τ_a ≥ τ_s).
    pub fn ejection_speed(&self, surface_stress: f64, bed_stress: f64, air_density: f64) -> f64 {
        self.ejection_speed_ratio * ((surface_stress - bed_stress).max(0.0) / air_density).sqrt()
    }

    /// Saltation-layer height h_s = z₀ + f_h (u₀ sin α_e)²/(2g) \[m\].
    pub fn layer_height(&self, ejection_speed: f64, gravity: f64) -> f64 {
        let w0 = ejection_speed * self.ejection_angle_deg.to_radians().sin();
        self.roughness_length + self.layer_height_factor * w0 * w0 / (2.0 * gravity)
    }

    /// Wind speed u(z) [m s⁻¹] of the saltation-modified profile with bed stress
    /// `bed_stress`, surface stress `surface_stress` \[Pa\] and layer height
    /// `layer_height` \[m\].
    pub fn wind_speed(
        &self,
        z: f64,
        bed_stress: f64,
        surface_stress: f64,
        layer_height: f64,
        air_density: f64,
    ) -> f64 {
        Profile::new(
            self.roughness_length,
            bed_stress,
            surface_stress,
            layer_height,
            self.von_karman,
            air_density,
        )
        .speed(z)
    }

    /// Follow one hop launched from z₀ at `launch_speed` [m s⁻¹] and the ejection
    /// angle through the profile set by `bed_stress`, `surface_stress` \[Pa\] and
    /// the ejection speed `ejection_speed` (which fixes h_s). `None` when the grain
    /// cannot leave the bed or does not land within the step budget.
    pub fn hop(
        &self,
        launch_speed: f64,
        ejection_speed: f64,
        bed_stress: f64,
        surface_stress: f64,
        c: &FluxConditions,
    ) -> Option<Hop> {
        let hs = self.layer_height(ejection_speed, c.gravity);
        let profile = Profile::new(
            self.roughness_length,
            bed_stress,
            surface_stress,
            hs,
            self.von_karman,
            c.air_density,
        );
        self.fly(launch_speed, &profile, c)
    }

    fn fly(&self, launch_speed: f64, profile: &Profile, c: &FluxConditions) -> Option<Hop> {
        if !(launch_speed.is_finite() && launch_speed > 0.0) {
            return None;
        }
        let d = c.diameter;
        let nu = self.kinematic_viscosity;
        let g = c.gravity;
        let z0 = self.roughness_length;
        let (sa, ca) = self.ejection_angle_deg.to_radians().sin_cos();
        // (3/4)(ρ_f/ρ_p)/d: the drag acceleration is this times C_D U_r U_r,vec.
        let k0 = 0.75 * c.air_density / (self.grain_density * d);
        let stokes_time = self.grain_density * d * d / (18.0 * c.air_density * nu);
        let flight_estimate = 2.0 * launch_speed * sa / g;
        let dt = self
            .max_time_step
            .min(stokes_time / 20.0)
            .min(flight_estimate / 400.0)
            .max(1e-12);
        let (mut x, mut z, mut u, mut w, mut t, mut apex) =
            (0.0, z0, launch_speed * ca, launch_speed * sa, 0.0, z0);
        for _ in 0..MAX_STEPS {
            let ur_x = u - profile.speed(z);
            let ur = (ur_x * ur_x + w * w).sqrt();
            let re = ur * d / nu;
            // C_D U_r = 24 ν/d + (6/(1+√Re) + 0.4) U_r: finite as U_r → 0.
            let cd_ur = 24.0 * nu / d + (6.0 / (1.0 + re.sqrt()) + 0.4) * ur;
            let k = k0 * cd_ur;
            let ax = -k * ur_x;
            let az = -k * w - g;
            let (x1, z1, u1, w1) = (x + u * dt, z + w * dt, u + ax * dt, w + az * dt);
            if z1 <= z0 {
                let f = (z - z0) / (z - z1);
                let ti = t + f * dt;
                let xi = x + f * (x1 - x);
                let ui = u + f * (u1 - u);
                let wi = w + f * (w1 - w);
                if !(ti > 0.0 && xi.is_finite()) {
                    return None;
                }
                return Some(Hop {
                    launch_speed,
                    flight_time: ti,
                    hop_length: xi,
                    mean_speed: xi / ti,
                    impact_speed: (ui * ui + wi * wi).sqrt(),
                    impact_horizontal_speed: ui,
                    impact_angle: (-wi).atan2(ui),
                    apex,
                });
            }
            x = x1;
            z = z1;
            u = u1;
            w = w1;
            t += dt;
            apex = apex.max(z);
            if !z.is_finite() {
                return None;
            }
        }
        None
    }

    /// The first hop at bed stress `tau_a` and whether saltation sustains itself
    /// there (step 5).
    fn test(&self, tau_a: f64, tau_s: f64, c: &FluxConditions) -> (Option<Hop>, bool) {
        let u0 = self.ejection_speed(tau_s, tau_a, c.air_density);
        let hs = self.layer_height(u0, c.gravity);
        let profile = Profile::new(
            self.roughness_length,
            tau_a,
            tau_s,
            hs,
            self.von_karman,
            c.air_density,
        );
        let Some(first) = self.fly(u0, &profile, c) else {
            return (None, false);
        };
        let mut last = first;
        for _ in 0..self.rebounds_tested {
            match self.fly(self.restitution * last.impact_speed, &profile, c) {
                Some(h) => last = h,
                None => return (Some(first), false),
            }
        }
        (Some(first), last.apex > first.apex)
    }

    /// The steady state at the single (representative) surface stress ρ_f u\*².
    pub fn steady_state(&self, u_star: f64, c: &FluxConditions) -> Result<SteadyState, ModelError> {
        self.validate()?;
        c.validate()?;
        if !(u_star.is_finite() && u_star >= 0.0) {
            return Err(ModelError::InvalidInput {
                quantity: "u* [m s-1]",
                value: u_star,
                expected: "a finite value >= 0",
            });
        }
        let tau_s = c.air_density * u_star * u_star;
        let tau_t = c.air_density * c.u_star_it * c.u_star_it;
        let none = SteadyState {
            regime: Regime::None,
            surface_stress_pa: tau_s,
            bed_stress_pa: tau_s,
            ejection_speed_m_s: 0.0,
            hop: None,
            grains_per_m2: 0.0,
            stress_per_grain: 0.0,
            flux_kg_m_s: 0.0,
        };
        if u_star <= c.u_star_it {
            return Ok(none);
        }
        let m = self.grain_mass(c.diameter);
        // Step 5: smallest self-sustaining τ_a in [τ_t, τ_s).
        let (first, sustained) = self.test(tau_t, tau_s, c);
        let rebound = if sustained {
            Some((tau_t, first))
        } else {
            self.bisect(tau_t, tau_s, c)
        };
        if let Some((tau_a, hop)) = rebound {
            let u0 = self.ejection_speed(tau_s, tau_a, c.air_density);
            let Some(hop) = hop else { return Ok(none) };
            let tau1 = m
                * (hop.impact_horizontal_speed - u0 * self.ejection_angle_deg.to_radians().cos())
                / hop.flight_time;
            if tau1.is_nan() || tau1 <= 0.0 {
                return Ok(SteadyState {
                    bed_stress_pa: tau_a,
                    ejection_speed_m_s: u0,
                    hop: Some(hop),
                    ..none
                });
            }
            let n = (tau_s - tau_a) / tau1;
            return Ok(SteadyState {
                regime: Regime::Rebound,
                surface_stress_pa: tau_s,
                bed_stress_pa: tau_a,
                ejection_speed_m_s: u0,
                hop: Some(hop),
                grains_per_m2: n,
                stress_per_grain: tau1,
                flux_kg_m_s: m * n * hop.mean_speed,
            });
        }
        Ok(self.aerodynamic(tau_s, tau_t, m, c).unwrap_or(none))
    }

    /// Scan (τ_t, τ_s) for a self-sustaining τ_a, then bisect to the smallest.
    fn bisect(&self, tau_t: f64, tau_s: f64, c: &FluxConditions) -> Option<(f64, Option<Hop>)> {
        const SCAN: usize = 16;
        let span = tau_s - tau_t;
        let mut lo = tau_t;
        let mut found = None;
        for k in 1..SCAN {
            let tau = tau_t + span * k as f64 / SCAN as f64;
            let (hop, ok) = self.test(tau, tau_s, c);
            if ok {
                found = Some((tau, hop));
                break;
            }
            lo = tau;
        }
        let (mut hi, mut hop_hi) = found?;
        while hi - lo > STRESS_TOL * tau_s {
            let mid = 0.5 * (lo + hi);
            let (hop, ok) = self.test(mid, tau_s, c);
            if ok {
                hi = mid;
                hop_hi = hop;
            } else {
                lo = mid;
            }
        }
        Some((hi, hop_hi))
    }

    /// Step 6: the fixed point τ_a = τ_s − η (τ_a − τ_t) m Δu_x of weak,
    /// entrainment-fed saltation.
    fn aerodynamic(
        &self,
        tau_s: f64,
        tau_t: f64,
        m: f64,
        c: &FluxConditions,
    ) -> Option<SteadyState> {
        let eta =
            self.entrainment_coefficient / (8.0 * std::f64::consts::PI * c.diameter * c.diameter);
        let cos_e = self.ejection_angle_deg.to_radians().cos();
        let mut tau_a = 0.5 * (tau_s + tau_t);
        let mut state = None;
        for _ in 0..200 {
            let u0 = self.ejection_speed(tau_s, tau_a, c.air_density);
            let hop = self.hop(u0, u0, tau_a, tau_s, c)?;
            let n = eta * (tau_a - tau_t) * hop.flight_time;
            let tau1 = m * (hop.impact_horizontal_speed - u0 * cos_e) / hop.flight_time;
            let target = (tau_s - n * tau1).clamp(tau_t, tau_s);
            state = Some(SteadyState {
                regime: Regime::Aerodynamic,
                surface_stress_pa: tau_s,
                bed_stress_pa: tau_a,
                ejection_speed_m_s: u0,
                hop: Some(hop),
                grains_per_m2: n,
                stress_per_grain: tau1,
                flux_kg_m_s: m * n * hop.mean_speed,
            });
            let next = 0.5 * (tau_a + target);
            let converged = (next - tau_a).abs() <= STRESS_TOL * tau_s;
            tau_a = next;
            if converged {
                break;
            }
        }
        state
    }

    /// Q [kg m⁻¹ s⁻¹] averaged over the exponential stress distribution (step 7)
    /// with `classes` classes.
    fn distributed_flux(
        &self,
        u_star: f64,
        c: &FluxConditions,
        classes: usize,
    ) -> Result<f64, ModelError> {
        let mean = c.air_density * u_star * u_star;
        let tau_t = c.air_density * c.u_star_it * c.u_star_it;
        let top = STRESS_MAX_FACTOR * mean;
        if mean.is_nan() || mean <= 0.0 || top <= tau_t {
            return Ok(0.0);
        }
        let step = (top - tau_t) / classes as f64;
        let mut q = 0.0;
        for j in 0..classes {
            let tau = tau_t + (j as f64 + 0.5) * step;
            let s = self.steady_state((tau / c.air_density).sqrt(), c)?;
            q += s.flux_kg_m_s * (-tau / mean).exp() / mean * step;
        }
        Ok(q)
    }
}

impl MassFluxLaw for DoorschotLehning {
    fn name(&self) -> &str {
        "doorschot_lehning"
    }

    fn reference(&self) -> &str {
        "Doorschot, J. J. J. and Lehning, M. (2002). Equilibrium saltation: mass fluxes, \
         aerodynamic entrainment, and dependence on grain properties. Boundary-Layer \
         Meteorology 104, 111-130."
    }

    /// Q of the steady state; NaN for invalid inputs (see [`DoorschotLehning::steady_state`]
    /// for the error itself).
    fn flux(&self, u_star: f64, c: &FluxConditions) -> f64 {
        let q = if self.stress_classes == 0 {
            self.steady_state(u_star, c).map(|s| s.flux_kg_m_s)
        } else {
            self.distributed_flux(u_star, c, self.stress_classes)
        };
        q.unwrap_or(f64::NAN)
    }

    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![
            ("grain_density_kg_m3", self.grain_density),
            ("kinematic_viscosity_m2_s", self.kinematic_viscosity),
            ("roughness_length_m", self.roughness_length),
            ("von_karman", self.von_karman),
            ("ejection_angle_deg", self.ejection_angle_deg),
            ("ejection_speed_ratio", self.ejection_speed_ratio),
            ("restitution", self.restitution),
            ("layer_height_factor", self.layer_height_factor),
            ("rebounds_tested", self.rebounds_tested as f64),
            (
                "entrainment_coefficient_m2_N_s",
                self.entrainment_coefficient,
            ),
            ("stress_classes", self.stress_classes as f64),
            ("max_time_step_s", self.max_time_step),
        ]
    }
}
