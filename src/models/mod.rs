//! Analytic mass-flux laws Q(u*) for mesoscale models, and the steady-state
//! saltation model of Doorschot & Lehning (2002) as a further reference curve
//! (docs/model.md §7.6).
//!
//! Every law is one type in its own file implementing [`MassFluxLaw`]; adding a
//! law is adding a file. The laws and their published constants:
//!
//! | type | Q [kg m⁻¹ s⁻¹] | constants |
//! |---|---|---|
//! | [`Bagnold`] (Bagnold 1941) | C √(d/d_R) (ρ/g) u\*³ | C = 1.5 uniform, 2.8 non-uniform; d_R = 250 µm |
//! | [`PomeroyGray`] (Pomeroy & Gray 1990) | C (ρ/g) u\*,it u\* (1 − u\*,it²/u\*²) | C = 0.68 m s⁻¹ |
//! | [`Sorensen`] (Sørensen 2004) | (ρ/g) u\*³ (1 − r²)(α + β r² + γ r), r = u\*,it/u\* | α = 2.6, β = 2.5, γ = 2.0 |
//! | [`Duran`] (Durán et al. 2011) | C (ρ/g) u\*,it u\*² (1 − u\*,it²/u\*²) | C = 8.5 |
//! | [`DoorschotLehning`] (Doorschot & Lehning 2002) | representative trajectories | see its docs |
//!
//! Laws with a threshold return exactly 0 at or below it (u\* ≤ u\*,it); Bagnold's
//! has none and returns 0 only for u\* ≤ 0.
//!
//! [`tabulate`] evaluates a set of laws over a list of u\* into a [`FluxTable`]
//! that writes as CSV (`u_star_m_s`, then one `Q_<law>_kg_m_s` column per law).

mod bagnold;
mod doorschot_lehning;
mod duran;
mod pomeroy_gray;
mod sorensen;

pub use bagnold::Bagnold;
pub use doorschot_lehning::{DoorschotLehning, Hop, Regime, SteadyState};
pub use duran::Duran;
pub use pomeroy_gray::PomeroyGray;
pub use sorensen::Sorensen;

use thiserror::Error;

/// Reference grain diameter d_R of Bagnold's law \[m\] (250 µm).
pub const REFERENCE_DIAMETER: f64 = 250e-6;

/// Default air density ρ_f [kg m⁻³] (the scene default, docs/model.md §8).
pub const DEFAULT_AIR_DENSITY: f64 = 1.34;

/// Default gravitational acceleration g [m s⁻²] (the scene default, docs/model.md §8).
pub const DEFAULT_GRAVITY: f64 = 9.81;

/// Errors of the models: invalid inputs, named with their value and the accepted range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// An input outside its accepted range.
    #[error("{quantity} = {value} is invalid: expected {expected}")]
    InvalidInput {
        /// The quantity, with its unit.
        quantity: &'static str,
        /// The value given.
        value: f64,
        /// The accepted range, in words.
        expected: &'static str,
    },
    /// Two laws of one table share a name (and so a CSV column).
    #[error("two laws are named {0:?}: each column of the table needs its own name")]
    DuplicateLaw(String),
    /// A law returned a non-finite flux.
    #[error("law {law} gave a non-finite flux {value} at u* = {u_star} m s-1")]
    NonFinite {
        /// Name of the law.
        law: String,
        /// Friction velocity [m s⁻¹].
        u_star: f64,
        /// What it returned.
        value: f64,
    },
}

/// Everything a law needs besides the friction velocity u\* itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluxConditions {
    /// Impact threshold friction velocity u\*,it [m s⁻¹] (docs/model.md §7.6: u\*,eq at
    /// u\* = 0.4 m s⁻¹ for the same bed).
    pub u_star_it: f64,
    /// Mean grain diameter ⟨d⟩ \[m\].
    pub diameter: f64,
    /// Air density ρ_f [kg m⁻³].
    pub air_density: f64,
    /// Gravitational acceleration g [m s⁻²].
    pub gravity: f64,
}

impl FluxConditions {
    /// Conditions with the default air density and gravity of the scene defaults (docs/model.md §8).
    pub fn new(u_star_it: f64, diameter: f64) -> FluxConditions {
        FluxConditions {
            u_star_it,
            diameter,
            air_density: DEFAULT_AIR_DENSITY,
            gravity: DEFAULT_GRAVITY,
        }
    }

    /// Check every field: u\*,it ≥ 0, d > 0, ρ_f > 0, g > 0, all finite.
    pub fn validate(&self) -> Result<(), ModelError> {
        let checks: [(&'static str, f64, bool, &'static str); 4] = [
            (
                "u*,it [m s-1]",
                self.u_star_it,
                self.u_star_it >= 0.0,
                "a finite value >= 0",
            ),
            (
                "grain diameter [m]",
                self.diameter,
                self.diameter > 0.0,
                "a finite value > 0",
            ),
            (
                "air density [kg m-3]",
                self.air_density,
                self.air_density > 0.0,
                "a finite value > 0",
            ),
            (
                "gravity [m s-2]",
                self.gravity,
                self.gravity > 0.0,
                "a finite value > 0",
            ),
        ];
        for (quantity, value, ok, expected) in checks {
            if !(ok && value.is_finite()) {
                return Err(ModelError::InvalidInput {
                    quantity,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// ρ_f / g [kg s² m⁻⁴], the prefactor every law shares.
    #[inline]
    pub fn density_over_gravity(&self) -> f64 {
        self.air_density / self.gravity
    }
}

/// A mass-flux law Q(u\*) [kg m⁻¹ s⁻¹] for given bed and air.
///
/// Implementations are cheap to clone and hold only their coefficients; the bed
/// and air come in [`FluxConditions`] so one law serves every bed.
pub trait MassFluxLaw: Send + Sync {
    /// Short machine name (`bagnold`, `pomeroy_gray`, ...): the CSV columns are
    /// `Q_<name>_kg_m_s`.
    fn name(&self) -> &str;

    /// The published source of the law.
    fn reference(&self) -> &str;

    /// Integrated mass flux Q [kg m⁻¹ s⁻¹] at friction velocity `u_star` [m s⁻¹].
    /// Exactly 0 at or below the law's threshold.
    fn flux(&self, u_star: f64, conditions: &FluxConditions) -> f64;

    /// The law's coefficients as (name with unit suffix where dimensional, value).
    fn parameters(&self) -> Vec<(&str, f64)>;
}

/// The four analytic laws with their published constants (docs/model.md §7.6).
///
/// Bagnold's C is 1.5 for a uniform bed and 2.8 for a non-uniform one
/// (`non_uniform`, e.g. `bed.diameter_sd > 0`).
pub fn literature_laws(non_uniform: bool) -> Vec<Box<dyn MassFluxLaw>> {
    vec![
        Box::new(if non_uniform {
            Bagnold::non_uniform()
        } else {
            Bagnold::uniform()
        }),
        Box::new(PomeroyGray::default()),
        Box::new(Sorensen::default()),
        Box::new(Duran::default()),
    ]
}

/// One row of a [`FluxTable`].
#[derive(Debug, Clone, PartialEq)]
pub struct FluxRow {
    /// Friction velocity u\* [m s⁻¹].
    pub u_star_m_s: f64,
    /// Q [kg m⁻¹ s⁻¹] of each law, in the order of [`FluxTable::laws`].
    pub q_kg_m_s: Vec<f64>,
}

/// Q of several laws over a list of u\*: the content of `saltation models`.
#[derive(Debug, Clone, PartialEq)]
pub struct FluxTable {
    /// Law names, one per Q column.
    pub laws: Vec<String>,
    /// The conditions every row was computed with.
    pub conditions: FluxConditions,
    /// One row per u\*, in the order given.
    pub rows: Vec<FluxRow>,
}

impl FluxTable {
    /// Column names: `u_star_m_s`, then `Q_<law>_kg_m_s` per law.
    pub fn header(&self) -> Vec<String> {
        std::iter::once("u_star_m_s".to_string())
            .chain(self.laws.iter().map(|l| format!("Q_{l}_kg_m_s")))
            .collect()
    }

    /// The rows as text fields (numbers round-trip exactly), in header order.
    pub fn records(&self) -> Vec<Vec<String>> {
        self.rows
            .iter()
            .map(|r| {
                std::iter::once(format_number(r.u_star_m_s))
                    .chain(r.q_kg_m_s.iter().map(|q| format_number(*q)))
                    .collect()
            })
            .collect()
    }

    /// The whole table as CSV text with a header line and `\n` line ends.
    pub fn to_csv(&self) -> String {
        let mut out = self.header().join(",");
        out.push('\n');
        for r in self.records() {
            out.push_str(&r.join(","));
            out.push('\n');
        }
        out
    }
}

/// Evaluate every law at every u\* in `u_stars` [m s⁻¹] under `conditions`.
///
/// ```
/// use saltation::models::{literature_laws, tabulate, DoorschotLehning, FluxConditions, MassFluxLaw};
///
/// let laws = literature_laws(false);
/// let dl = DoorschotLehning::default();
/// let mut refs: Vec<&dyn MassFluxLaw> = laws.iter().map(|l| l.as_ref()).collect();
/// refs.push(&dl);
/// let conditions = FluxConditions::new(0.175, 200e-6); // u*,it [m s-1], <d> \[m\]
/// let table = tabulate(&refs, &[0.3, 0.4, 0.5], &conditions).unwrap();
/// assert_eq!(table.header()[0], "u_star_m_s");
/// assert_eq!(table.header()[5], "Q_doorschot_lehning_kg_m_s");
/// let csv = table.to_csv(); // header line + one line per u*
/// assert_eq!(csv.lines().count(), 4);
/// ```
///
/// Errors: invalid conditions, a u\* that is negative or not finite, two laws
/// with the same name, or a law returning a non-finite flux.
pub fn tabulate(
    laws: &[&dyn MassFluxLaw],
    u_stars: &[f64],
    conditions: &FluxConditions,
) -> Result<FluxTable, ModelError> {
    conditions.validate()?;
    let mut names: Vec<String> = Vec::with_capacity(laws.len());
    for law in laws {
        let n = law.name().to_string();
        if names.contains(&n) {
            return Err(ModelError::DuplicateLaw(n));
        }
        names.push(n);
    }
    let mut rows = Vec::with_capacity(u_stars.len());
    for &u in u_stars {
        if !(u.is_finite() && u >= 0.0) {
            return Err(ModelError::InvalidInput {
                quantity: "u* [m s-1]",
                value: u,
                expected: "a finite value >= 0",
            });
        }
        let mut q = Vec::with_capacity(laws.len());
        for law in laws {
            let value = law.flux(u, conditions);
            if !value.is_finite() {
                return Err(ModelError::NonFinite {
                    law: law.name().to_string(),
                    u_star: u,
                    value,
                });
            }
            q.push(value);
        }
        rows.push(FluxRow {
            u_star_m_s: u,
            q_kg_m_s: q,
        });
    }
    Ok(FluxTable {
        laws: names,
        conditions: *conditions,
        rows,
    })
}

/// Shortest text that parses back to the same `f64`; scientific notation for
/// very small or large magnitudes so columns stay short.
pub(crate) fn format_number(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-3..1e7).contains(&a) || !x.is_finite() {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The factor (1 − u\*,it²/u\*²) shared by the threshold laws, or `None` at or
/// below the threshold (and for u\* ≤ 0).
#[inline]
pub(crate) fn excess(u_star: f64, u_star_it: f64) -> Option<f64> {
    if u_star > u_star_it && u_star > 0.0 {
        let r = u_star_it / u_star;
        Some(1.0 - r * r)
    } else {
        None
    }
}
