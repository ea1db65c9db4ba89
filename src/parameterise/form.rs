//! The closed forms of the parameterisation: the threshold u\*,it(⟨d⟩, σ_d, φ)
//! and the mass flux Q(u\*, ⟨d⟩, σ_d, φ), exactly as the exports evaluate them.
//!
//! **Threshold.** Bagnold's (1941, ch. 7) fluid-threshold scaling
//! u\*,t = A √((ρ_p − ρ_a)/ρ_a · g ⟨d⟩) — the stress that just lifts a grain of
//! submerged weight ∝ (ρ_p − ρ_a) g d³ against its projected area d² — with
//! two multiplicative corrections:
//!
//! u\*,it = A √((ρ_p − ρ_a)/ρ_a · g⟨d⟩) · (1 + b σ_d/⟨d⟩) · √(1 + c φ/(ρ_p g ⟨d⟩⁴))
//!
//! - the sorting term (1 + b σ_d/⟨d⟩): a wider bed holds grains much larger
//!   than ⟨d⟩ that dominate the momentum taken from the air, so the bed-level
//!   stress at which the grains are in equilibrium rises with the coefficient
//!   of variation;
//! - the cohesion term: Shao & Lu (2000, J. Geophys. Res. 105(D17), 22437)
//!   add an interparticle force to the grain's weight under the square root,
//!   u\*,t = √(A_N (ρ_p/ρ_a g d + γ/(ρ_a d))). Here the bond is an *energy* φ
//!   [J] to break per ejected grain (Comola & Lehning 2017), so the natural
//!   ratio is φ over the grain's potential energy on one diameter,
//!   ρ_p g d⁴ (up to π/6), which enters under the square root the same way.
//!
//! A, b and c are dimensionless. The "scaling" form fixes b = c = 0. The
//! "shao_lu" form adds Shao & Lu's small-grain term under the first root,
//! √((ρ_p − ρ_a)/ρ_a g⟨d⟩ + γ/(ρ_a⟨d⟩)), γ [kg s⁻²] (their fit to sand and dust:
//! 1.65–5 × 10⁻⁴ kg s⁻²), which lets the threshold level off (or rise again)
//! towards small grains instead of falling as √⟨d⟩.
//!
//! **Flux.** With u\* > u\*,it (else Q = 0), K = ρ_a/g:
//! - Bagnold (1941): Q = C √(⟨d⟩/d_R) K u\*³, d_R = 250 µm (cut at the threshold);
//! - Durán, Claudin & Andreotti (2011, Aeolian Res. 3, 243): Q = C K u\*,it (u\*² − u\*,it²);
//! - the same with a flux coefficient that grows with the bonds,
//!   Q = C (1 + e √x) K u\*,it (u\*² − u\*,it²), x = φ/(ρ_p g ⟨d⟩⁴), e
//!   dimensionless. Comola, Gaume, Kok & Lehning (2019, Geophys. Res. Lett. 46,
//!   5566) report that cohesion *raises* the saltation flux; in our LES and
//!   column tables the strongly bonded bed (x ≈ 350) carries 12–26 % more
//!   flux, relative to the loose bed of the same sizes, than Durán's law
//!   gives at the two beds' own thresholds (u\*,eq), which no threshold
//!   correction can produce (at u\* = 0.4 m s⁻¹ the law's Q falls once
//!   u\*,it passes u\*/√3). The term is ours and empirical: √x because
//!   it grows like the threshold's own bond term √(1 + c x) at strong bonds,
//!   and because against a term linear in x it cross-validated better on two
//!   of the three tables tried and about as well on the third
//!   (docs/model.md §7.7);
//! - the same with a flux coefficient that grows with the sorting,
//!   Q = C (1 + s σ_d/⟨d⟩) K u\*,it (u\*² − u\*,it²), s dimensionless:
//!   Bagnold (1941, ch. 7) found his flux coefficient rising from 1.5 for
//!   nearly uniform sand to 2.8 for poorly sorted sand, at a given u\*;
//! - the same with both raises, the sorting's in its square,
//!   Q = C (1 + e √x)(1 + s (σ_d/⟨d⟩)²) K u\*,it (u\*² − u\*,it²). On the LES
//!   table the widest bed (σ_d/⟨d⟩ = 1) carries 16–21 % more flux than the
//!   cohesive form gives it, while the bed at σ_d/⟨d⟩ = 0.5 carries little
//!   more, and the bonded beds need e. The square because the flux is a
//!   mass flux and a bed's mass sits in its large grains: for a size
//!   distribution of mean ⟨d⟩, standard deviation σ_d and no skew,
//!   ⟨d³⟩ = ⟨d⟩³ (1 + 3 (σ_d/⟨d⟩)²), so the moments that weigh grains by
//!   mass depart from ⟨d⟩ in the square of the coefficient of variation,
//!   not in its first power. A product, because the bonds' and the sorting's
//!   raises are independent to first order, and either factor at 0 leaves
//!   the one-factor form (docs/model.md §7.7).
//!
//! **Out-of-range inputs.** Invalid inputs give NaN: any non-finite input,
//! u\* < 0, ⟨d⟩ ≤ 0, σ_d < 0, φ < 0, ρ_a ≤ 0, ρ_p ≤ ρ_a, g ≤ 0, or a threshold
//! that is not > 0 (the fits keep b, c ≥ 0, so only a negative γ or A
//! could give one, far outside the fitted range). Valid inputs outside the fitted range of ⟨d⟩, σ_d, φ are evaluated
//! (extrapolated) and flagged only by [`ClosedForm::in_range`]. Every export
//! implements the same rules with the same operations in the same order.

use serde::Serialize;

use crate::models::REFERENCE_DIAMETER;

/// Which threshold form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdForm {
    /// u\*,it = A √((ρ_p − ρ_a)/ρ_a g⟨d⟩) (b = c = γ = 0).
    Scaling,
    /// With the sorting and cohesion corrections (b, c; γ = 0).
    Corrected,
    /// Shao & Lu's (2000) small-grain term γ/(ρ_a⟨d⟩) under the root as well
    /// (b, c, γ).
    ShaoLu,
}

/// Which flux form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FluxForm {
    /// Q = C √(⟨d⟩/d_R) (ρ_a/g) u\*³ above the threshold.
    Bagnold,
    /// Q = C (ρ_a/g) u\*,it (u\*² − u\*,it²) above the threshold.
    Duran,
    /// Q = C (1 + e √(φ/(ρ_p g⟨d⟩⁴))) (ρ_a/g) u\*,it (u\*² − u\*,it²) above
    /// the threshold: Durán's law with a flux coefficient raised by the bonds.
    DuranCohesive,
    /// Q = C (1 + s σ_d/⟨d⟩) (ρ_a/g) u\*,it (u\*² − u\*,it²) above the
    /// threshold: Durán's law with a flux coefficient raised by the sorting.
    DuranSorted,
    /// Q = C (1 + e √(φ/(ρ_p g⟨d⟩⁴))) (1 + s (σ_d/⟨d⟩)²) (ρ_a/g) u\*,it (u\*²
    /// − u\*,it²) above the threshold: Durán's law with a flux coefficient
    /// raised by the bonds and by the square of the sorting.
    DuranCohesiveSorted,
}

impl FluxForm {
    /// The formula in words, for outputs and comments.
    pub fn formula(self) -> &'static str {
        match self {
            FluxForm::Bagnold => {
                "Q = C sqrt(d/d_R) (rho_a/g) u*^3 for u* > u*,it, else 0; d_R = 2.5e-4 m (Bagnold 1941)"
            }
            FluxForm::Duran => {
                "Q = C (rho_a/g) u*,it (u*^2 - u*,it^2) for u* > u*,it, else 0 (Duran, Claudin & Andreotti 2011)"
            }
            FluxForm::DuranCohesive => {
                "Q = C (1 + e sqrt(phi/(rho_p g d^4))) (rho_a/g) u*,it (u*^2 - u*,it^2) for u* > u*,it, else 0 \
                 (Duran, Claudin & Andreotti 2011, with a flux coefficient raised by the bonds: e empirical, \
                 after the cohesion-enhanced flux of Comola et al. 2019)"
            }
            FluxForm::DuranSorted => {
                "Q = C (1 + s sd/d) (rho_a/g) u*,it (u*^2 - u*,it^2) for u* > u*,it, else 0 \
                 (Duran, Claudin & Andreotti 2011, with a flux coefficient raised by the sorting, \
                 as Bagnold's 1941 coefficient rises for poorly sorted sand)"
            }
            FluxForm::DuranCohesiveSorted => {
                "Q = C (1 + e sqrt(phi/(rho_p g d^4))) (1 + s (sd/d)^2) (rho_a/g) u*,it (u*^2 - u*,it^2) \
                 for u* > u*,it, else 0 (Duran, Claudin & Andreotti 2011, with a flux coefficient raised \
                 by the bonds, e empirical after Comola et al. 2019, and by the sorting's square, \
                 as the mass-weighted moments of a size distribution grow, after Bagnold 1941)"
            }
        }
    }
}

impl ThresholdForm {
    /// The formula in words, for outputs and comments.
    pub fn formula(self) -> &'static str {
        match self {
            ThresholdForm::Scaling => {
                "u*,it = A sqrt((rho_p - rho_a)/rho_a g d) (Bagnold 1941 scaling; b = c = 0)"
            }
            ThresholdForm::Corrected => {
                "u*,it = A sqrt((rho_p - rho_a)/rho_a g d) (1 + b sd/d) sqrt(1 + c phi/(rho_p g d^4)) \
                 (Bagnold 1941 scaling; cohesion under the root as in Shao & Lu 2000; gamma = 0)"
            }
            ThresholdForm::ShaoLu => {
                "u*,it = A sqrt((rho_p - rho_a)/rho_a g d + gamma/(rho_a d)) (1 + b sd/d) sqrt(1 + c phi/(rho_p g d^4)) \
                 (Shao & Lu 2000 with the sorting and bond-energy corrections)"
            }
        }
    }
}

/// One bed's inputs (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BedInputs {
    /// Mean grain diameter ⟨d⟩ \[m\].
    pub mean_diameter: f64,
    /// Grain-diameter standard deviation σ_d \[m\].
    pub diameter_sd: f64,
    /// Cohesive bond energy φ \[J\].
    pub cohesion_energy: f64,
    /// Air density ρ_a [kg m⁻³].
    pub air_density: f64,
    /// Grain (ice) density ρ_p [kg m⁻³].
    pub particle_density: f64,
    /// Gravity g [m s⁻²].
    pub gravity: f64,
}

impl BedInputs {
    /// Whether every input is valid (see the module docs).
    pub fn valid(&self) -> bool {
        let all = [
            self.mean_diameter,
            self.diameter_sd,
            self.cohesion_energy,
            self.air_density,
            self.particle_density,
            self.gravity,
        ];
        all.iter().all(|x| x.is_finite())
            && self.mean_diameter > 0.0
            && self.diameter_sd >= 0.0
            && self.cohesion_energy >= 0.0
            && self.air_density > 0.0
            && self.particle_density > self.air_density
            && self.gravity > 0.0
    }

    /// (ρ_p − ρ_a)/ρ_a g⟨d⟩ + γ/(ρ_a⟨d⟩) [m² s⁻²].
    fn scale2(&self, gamma: f64) -> f64 {
        (self.particle_density - self.air_density) / self.air_density
            * self.gravity
            * self.mean_diameter
            + gamma / (self.air_density * self.mean_diameter)
    }

    /// σ_d/⟨d⟩, the sorting (the regressor of b and s).
    pub fn sorting(&self) -> f64 {
        self.diameter_sd / self.mean_diameter
    }

    /// φ/(ρ_p g ⟨d⟩⁴), the bond number (the regressor of c, and of e under
    /// its root).
    pub fn bond(&self) -> f64 {
        let d = self.mean_diameter;
        self.cohesion_energy / (self.particle_density * self.gravity * d * d * d * d)
    }
}

/// The range of the fitted table's beds (the flag of [`ClosedForm::in_range`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedRange {
    /// Smallest and largest ⟨d⟩ \[m\].
    pub mean_diameter_m: [f64; 2],
    /// Smallest and largest σ_d \[m\].
    pub diameter_sd_m: [f64; 2],
    /// Smallest and largest φ \[J\].
    pub cohesion_energy_j: [f64; 2],
    /// Smallest and largest u\* of the table [m s⁻¹] (documentation only).
    pub u_star_m_s: [f64; 2],
}

/// Index of each constant in [`ClosedForm::k`].
pub const A: usize = 0;
/// Index of b.
pub const B: usize = 1;
/// Index of c.
pub const CC: usize = 2;
/// Index of the flux coefficient C.
pub const C_FLUX: usize = 3;

/// Index of Shao & Lu's γ [kg s⁻²].
pub const G: usize = 4;

/// Index of e, the bonds' raise of the flux coefficient
/// ([`FluxForm::DuranCohesive`], [`FluxForm::DuranCohesiveSorted`]).
pub const E: usize = 5;

/// Index of s, the sorting's raise of the flux coefficient
/// ([`FluxForm::DuranSorted`], [`FluxForm::DuranCohesiveSorted`]).
pub const S: usize = 6;

/// How many constants a closed form holds.
pub const N_CONSTANTS: usize = 7;

/// Names of the constants, in the order of [`ClosedForm::k`].
pub const NAMES: [&str; N_CONSTANTS] = ["A", "b", "c", "C", "gamma", "e", "s"];

/// Units of the constants.
pub const UNITS: [&str; N_CONSTANTS] = ["", "", "", "", "kg s-2", "", ""];

/// A parameterisation ready to evaluate: forms and constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClosedForm {
    /// The flux form.
    pub flux: FluxForm,
    /// A, b, c (threshold), C (flux), all dimensionless, γ [kg s⁻²]
    /// (threshold), e (flux; used by [`FluxForm::DuranCohesive`] and
    /// [`FluxForm::DuranCohesiveSorted`] only) and s (flux; used by
    /// [`FluxForm::DuranSorted`] and [`FluxForm::DuranCohesiveSorted`] only).
    pub k: [f64; N_CONSTANTS],
}

impl ClosedForm {
    /// u\*,it [m s⁻¹] of a bed, or NaN for invalid inputs.
    pub fn threshold(&self, bed: &BedInputs) -> f64 {
        if !bed.valid() {
            return f64::NAN;
        }
        let ut = threshold_value(&self.k, bed);
        if ut > 0.0 && ut.is_finite() {
            ut
        } else {
            f64::NAN
        }
    }

    /// Q [kg m⁻¹ s⁻¹] at `u_star` [m s⁻¹]: 0 at or below the threshold, NaN
    /// for invalid inputs.
    pub fn flux(&self, u_star: f64, bed: &BedInputs) -> f64 {
        if !(u_star.is_finite() && u_star >= 0.0) {
            return f64::NAN;
        }
        let ut = self.threshold(bed);
        if ut.is_nan() {
            return f64::NAN;
        }
        if u_star <= ut {
            return 0.0;
        }
        flux_above(self.flux, &self.k, u_star, ut, bed)
    }

    /// The flux coefficient the form gives a bed: C, C (1 + e √x) for
    /// [`FluxForm::DuranCohesive`], C (1 + s σ_d/⟨d⟩) for
    /// [`FluxForm::DuranSorted`] or C (1 + e √x)(1 + s (σ_d/⟨d⟩)²) for
    /// [`FluxForm::DuranCohesiveSorted`] (NaN for invalid inputs).
    pub fn coefficient(&self, bed: &BedInputs) -> f64 {
        if !bed.valid() {
            return f64::NAN;
        }
        self.k[C_FLUX] * raise(self.flux, &self.k, bed).0
    }

    /// Whether ⟨d⟩, σ_d and φ lie within the fitted range (bounds included).
    pub fn in_range(range: &FittedRange, bed: &BedInputs) -> bool {
        let within = |x: f64, r: [f64; 2]| x >= r[0] && x <= r[1];
        within(bed.mean_diameter, range.mean_diameter_m)
            && within(bed.diameter_sd, range.diameter_sd_m)
            && within(bed.cohesion_energy, range.cohesion_energy_j)
    }
}

/// A S (1 + b s) √(1 + c x), unchecked.
pub(crate) fn threshold_value(k: &[f64; N_CONSTANTS], bed: &BedInputs) -> f64 {
    let s = bed.scale2(k[G]).sqrt();
    let p = 1.0 + k[B] * bed.sorting();
    let r = (1.0 + k[CC] * bed.bond()).sqrt();
    k[A] * s * p * r
}

/// ∂u\*,it/∂(A, b, c, -, γ, -, -) (entries 3, 5 and 6, C, e and s, are 0).
pub(crate) fn threshold_gradient(k: &[f64; N_CONSTANTS], bed: &BedInputs) -> [f64; N_CONSTANTS] {
    let s = bed.scale2(k[G]).sqrt();
    let sort = bed.sorting();
    let x = bed.bond();
    let p = 1.0 + k[B] * sort;
    let r = (1.0 + k[CC] * x).sqrt();
    let ds_dg = 1.0 / (bed.air_density * bed.mean_diameter) / (2.0 * s);
    [
        s * p * r,
        k[A] * s * sort * r,
        k[A] * s * p * x / (2.0 * r),
        0.0,
        k[A] * ds_dg * p * r,
        0.0,
        0.0,
    ]
}

/// The factor that raises the flux coefficient, and its derivatives by e
/// and s: 1 + e √x (cohesive), 1 + s σ_d/⟨d⟩ (sorted),
/// (1 + e √x)(1 + s (σ_d/⟨d⟩)²) (both), 1 otherwise.
fn raise(form: FluxForm, k: &[f64; N_CONSTANTS], bed: &BedInputs) -> (f64, f64, f64) {
    match form {
        FluxForm::DuranCohesive => {
            let root_x = bed.bond().sqrt();
            (1.0 + k[E] * root_x, root_x, 0.0)
        }
        FluxForm::DuranSorted => {
            let sorting = bed.sorting();
            (1.0 + k[S] * sorting, 0.0, sorting)
        }
        FluxForm::DuranCohesiveSorted => {
            let root_x = bed.bond().sqrt();
            let variance = bed.sorting() * bed.sorting();
            let (bonds, spread) = (1.0 + k[E] * root_x, 1.0 + k[S] * variance);
            (bonds * spread, root_x * spread, bonds * variance)
        }
        FluxForm::Bagnold | FluxForm::Duran => (1.0, 0.0, 0.0),
    }
}

/// Q above the threshold `ut` (u\* > ut) with the constants `k`, unchecked.
pub(crate) fn flux_above(
    form: FluxForm,
    k: &[f64; N_CONSTANTS],
    u: f64,
    ut: f64,
    bed: &BedInputs,
) -> f64 {
    let c = k[C_FLUX];
    let air = bed.air_density / bed.gravity;
    match form {
        FluxForm::Bagnold => {
            c * (bed.mean_diameter / REFERENCE_DIAMETER).sqrt() * air * (u * u * u)
        }
        FluxForm::Duran => c * air * ut * (u * u - ut * ut),
        FluxForm::DuranCohesive | FluxForm::DuranSorted | FluxForm::DuranCohesiveSorted => {
            c * raise(form, k, bed).0 * air * ut * (u * u - ut * ut)
        }
    }
}

/// Q and ∂Q/∂(A, b, c, C, γ, e, s) of the unchecked form (0 and zeros at or
/// below the threshold; Bagnold's Q depends on the threshold only through its
/// cut).
pub(crate) fn flux_and_gradient(
    form: FluxForm,
    k: &[f64; N_CONSTANTS],
    u: f64,
    bed: &BedInputs,
) -> (f64, [f64; N_CONSTANTS]) {
    let ut = threshold_value(k, bed);
    if u <= ut {
        return (0.0, [0.0; N_CONSTANTS]);
    }
    let q = flux_above(form, k, u, ut, bed);
    let air = bed.air_density / bed.gravity;
    // The coefficient is C times this factor (1 for Bagnold and Durán).
    let (factor, dfactor_de, dfactor_ds) = raise(form, k, bed);
    let shape = air * ut * (u * u - ut * ut);
    let dq_dc = match form {
        FluxForm::Bagnold => (bed.mean_diameter / REFERENCE_DIAMETER).sqrt() * air * (u * u * u),
        _ => factor * shape,
    };
    let (dq_de, dq_ds) = (
        k[C_FLUX] * dfactor_de * shape,
        k[C_FLUX] * dfactor_ds * shape,
    );
    let dq_dut = match form {
        FluxForm::Bagnold => 0.0,
        // Durán's written as before the raised forms existed (same bits).
        FluxForm::Duran => k[C_FLUX] * bed.air_density / bed.gravity * (u * u - 3.0 * ut * ut),
        FluxForm::DuranCohesive | FluxForm::DuranSorted | FluxForm::DuranCohesiveSorted => {
            k[C_FLUX] * factor * air * (u * u - 3.0 * ut * ut)
        }
    };
    let g = threshold_gradient(k, bed);
    (
        q,
        [
            dq_dut * g[A],
            dq_dut * g[B],
            dq_dut * g[CC],
            dq_dc,
            dq_dut * g[G],
            dq_de,
            dq_ds,
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ⟨d⟩ = 200 µm, σ_d = 100 µm, the given φ, the scene's air and ice.
    fn sorted_bed(cohesion_energy: f64) -> BedInputs {
        BedInputs {
            mean_diameter: 2e-4,
            diameter_sd: 1e-4,
            cohesion_energy,
            air_density: 1.34,
            particle_density: 918.4,
            gravity: 9.81,
        }
    }

    /// The analytic ∂Q/∂k of every flux form (what Gauss–Newton steps on)
    /// against central differences, at a cohesive, sorted bed above its
    /// threshold.
    #[test]
    fn flux_gradient_matches_central_differences() {
        let bed = sorted_bed(5e-10);
        let k = [0.13, 0.2, 1.2e-3, 6.0, 3e-4, 0.02, 0.1];
        for form in [
            FluxForm::Bagnold,
            FluxForm::Duran,
            FluxForm::DuranCohesive,
            FluxForm::DuranSorted,
            FluxForm::DuranCohesiveSorted,
        ] {
            let (q, g) = flux_and_gradient(form, &k, 0.5, &bed);
            assert!(q > 0.0);
            for i in 0..N_CONSTANTS {
                let h = 1e-6 * k[i].abs().max(1e-6);
                let (mut up, mut down) = (k, k);
                up[i] += h;
                down[i] -= h;
                let fd = (flux_and_gradient(form, &up, 0.5, &bed).0
                    - flux_and_gradient(form, &down, 0.5, &bed).0)
                    / (2.0 * h);
                assert!(
                    (g[i] - fd).abs() <= 1e-6 * q / k[i].abs().max(1e-6),
                    "{form:?} d/d{}: {} against {fd}",
                    NAMES[i],
                    g[i]
                );
            }
            // e enters the cohesive forms only, s the sorted ones.
            let (bonds, spread) = (
                matches!(
                    form,
                    FluxForm::DuranCohesive | FluxForm::DuranCohesiveSorted
                ),
                matches!(form, FluxForm::DuranSorted | FluxForm::DuranCohesiveSorted),
            );
            assert_eq!(g[E] == 0.0, !bonds, "{form:?}");
            assert_eq!(g[S] == 0.0, !spread, "{form:?}");
        }
    }

    /// With e = 0 the cohesive form is Durán's, bit for bit; with bonds it
    /// multiplies Q by 1 + e √(φ/(ρ_p g⟨d⟩⁴)) at a fixed threshold.
    #[test]
    fn the_cohesive_flux_coefficient_reduces_to_duran_without_e() {
        let mut bed = sorted_bed(5e-9);
        let mut k = [0.13, 0.2, 1.2e-3, 6.0, 0.0, 0.0, 0.0];
        let duran = ClosedForm {
            flux: FluxForm::Duran,
            k,
        };
        let cohesive = ClosedForm {
            flux: FluxForm::DuranCohesive,
            k,
        };
        for u in [0.3, 0.4, 0.8] {
            assert_eq!(duran.flux(u, &bed), cohesive.flux(u, &bed));
        }
        k[E] = 0.02;
        let raised = ClosedForm {
            flux: FluxForm::DuranCohesive,
            k,
        };
        let x: f64 = 5e-9 / (918.4 * 9.81 * 2e-4f64.powi(4));
        let ratio = raised.flux(0.8, &bed) / duran.flux(0.8, &bed);
        assert!((ratio - (1.0 + 0.02 * x.sqrt())).abs() < 1e-14, "{ratio}");
        // A loose bed is not raised.
        bed.cohesion_energy = 0.0;
        assert_eq!(raised.flux(0.8, &bed), duran.flux(0.8, &bed));
    }

    /// The product form is the cohesive one where s = 0, and where e = 0 on
    /// a bed of σ_d/⟨d⟩ = 1/2 the sorted one with half its s (the square of
    /// the sorting against its first power), bit for bit; with both it
    /// multiplies the two raises.
    #[test]
    fn the_cohesive_sorted_coefficient_is_the_product_of_both_raises() {
        let bed = sorted_bed(5e-9);
        let form = |flux, e, s| ClosedForm {
            flux,
            k: [0.13, 0.2, 1.2e-3, 6.0, 3e-4, e, s],
        };
        for u in [0.3, 0.5, 0.8] {
            assert_eq!(
                form(FluxForm::DuranCohesiveSorted, 0.02, 0.0).flux(u, &bed),
                form(FluxForm::DuranCohesive, 0.02, 0.0).flux(u, &bed)
            );
            // The sorted form raises by σ_d/⟨d⟩ = 0.5, this one by its square.
            assert_eq!(
                form(FluxForm::DuranCohesiveSorted, 0.0, 0.3).flux(u, &bed),
                form(FluxForm::DuranSorted, 0.0, 0.15).flux(u, &bed)
            );
        }
        let x: f64 = 5e-9 / (918.4 * 9.81 * 2e-4f64.powi(4));
        let want = 6.0 * (1.0 + 0.02 * x.sqrt()) * (1.0 + 0.3 * 0.25);
        let got = form(FluxForm::DuranCohesiveSorted, 0.02, 0.3).coefficient(&bed);
        assert!((got - want).abs() < 1e-14 * want, "{got} against {want}");
        let ratio = form(FluxForm::DuranCohesiveSorted, 0.02, 0.3).flux(0.8, &bed)
            / form(FluxForm::Duran, 0.0, 0.0).flux(0.8, &bed);
        assert!((ratio - want / 6.0).abs() < 1e-14, "{ratio}");
    }
}
