//! The 3-D large-eddy simulation of the surface layer (docs/model.md §5).
//!
//! A pseudo-spectral (x, y) / finite-difference (z) LES on a staggered,
//! vertically stretched grid, in the lineage of Moeng (1984) and
//! Albertson & Parlange (1999):
//!
//! - advection in rotational form, dealiased by the 3/2 rule ([`advection`]);
//! - sub-grid stresses from the scale-dependent Lagrangian dynamic model of
//!   Bou-Zeid, Meneveau & Parlange (2005), or Smagorinsky with the wall
//!   damping of Mason & Thomson (1992) ([`sgs`]);
//! - the log-law wall model with test-filtered velocities (Moeng 1984,
//!   [`wall`]);
//! - Adams–Bashforth 2 with variable step (first step Euler), pressure by
//!   projection with a tridiagonal solve per wavenumber ([`pressure`]);
//! - driven by the pressure gradient u*²/lz per unit mass; stress-free,
//!   impermeable top; periodic sides.
//!
//! Grains see the air through [`crate::flow::Flow`]; the physical fields they
//! sample are recomputed after each step, so sampling takes `&self` and may
//! run from several threads. The particle momentum source is spread to the
//! staggered nodes with trilinear weights and applied by forward Euler over
//! the next step (not through the Adams–Bashforth history), so the air
//! receives exactly Σ F Δt.
//!
//! Every pass runs over horizontal planes with rayon; reductions are formed
//! per plane and summed in plane order, so results do not depend on the
//! number of threads. FFT plans and all scratch are made once; a step
//! allocates nothing (the bench counts allocations).
//!
//! References:
//! - Albertson, J. D. & Parlange, M. B. (1999), Surface length scales and shear
//!   stress: implications for land–atmosphere interaction over complex terrain,
//!   Water Resour. Res. 35, 2121–2132.
//! - Bou-Zeid, E., Meneveau, C. & Parlange, M. (2005), A scale-dependent
//!   Lagrangian dynamic model for large eddy simulation of complex turbulent
//!   flows, Phys. Fluids 17, 025105.
//! - Germano, M., Piomelli, U., Moin, P. & Cabot, W. H. (1991), A dynamic
//!   subgrid-scale eddy viscosity model, Phys. Fluids A 3, 1760–1765;
//!   Lilly, D. K. (1992), Phys. Fluids A 4, 633–635.
//! - Mason, P. J. & Thomson, D. J. (1992), Stochastic backscatter in
//!   large-eddy simulations of boundary layers, J. Fluid Mech. 242, 51–78.
//! - Meneveau, C., Lund, T. S. & Cabot, W. H. (1996), A Lagrangian dynamic
//!   subgrid-scale model of turbulence, J. Fluid Mech. 319, 353–385.
//! - Moeng, C.-H. (1984), A large-eddy-simulation model for the study of
//!   planetary boundary-layer turbulence, J. Atmos. Sci. 41, 2052–2062.
//! - Orszag, S. A. (1971), On the elimination of aliasing in finite-difference
//!   schemes by filtering high-wavenumber components, J. Atmos. Sci. 28, 1074.
//! - Smagorinsky, J. (1963), Mon. Weather Rev. 91, 99–164.

pub mod advection;
mod checkpoint;
mod config;
mod coupling;
mod diagnostics;
pub mod grid;
pub mod precursor;
pub mod pressure;
mod seen;
pub mod sgs;
pub mod slab;
pub mod slab_flow;
pub mod spectral;
mod start;
mod state;
pub mod wall;
pub mod work;

pub use config::{LesConfig, MIN_Z1_OVER_Z0};
pub use diagnostics::{PhaseTimes, StressProfile};
pub use start::StartError;
pub use state::LesFlow;
