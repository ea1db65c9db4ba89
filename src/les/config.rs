//! The parameters of an LES ([`LesConfig`]), read from a scene and checked.

use super::grid::Grid;
use crate::scene::{Closure, Scene, SceneError};

/// Smallest ratio z₁/z₀ accepted: the first level must lie in the log layer.
pub const MIN_Z1_OVER_Z0: f64 = 10.0;

/// The parameters of an LES, as read from a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct LesConfig {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub stretching: f64,
    pub cfl: f64,
    /// Diffusion number ν_T,max dt (π²/dx² + π²/dy² + 4/dz²) the step may reach.
    pub diffusion_number: f64,
    pub closure: Closure,
    pub smagorinsky_constant: f64,
    pub closure_interval: u64,
    pub noise: f64,
    pub u_star: f64,
    pub z0: f64,
    pub density: f64,
    pub viscosity: f64,
    pub seed: u64,
    /// Spread the grains' forces as exact sums (`les.force_sums = "exact"`).
    pub exact_force_sums: bool,
    /// Grains get the unresolved part of the surface layer's turbulence as
    /// a stochastic velocity (`les.grain_subgrid_turbulence`).
    pub grain_subgrid_turbulence: bool,
    /// Grains sample the plane-mean wind instead of the resolved velocity
    /// (`les.grain_air = "mean"`).
    pub grains_see_mean_air: bool,
    /// The grains' sub-grid velocity leaves the resolved eddies their share
    /// of the shear stress as well as their variance
    /// (`les.grain_subgrid_split = "flux"`).
    pub subgrid_split_by_flux: bool,
}

fn range_err(key: &str, value: impl std::fmt::Display, expected: &str) -> SceneError {
    SceneError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

impl LesConfig {
    /// Read and check the LES parameters of a scene.
    pub fn from_scene(s: &Scene) -> Result<LesConfig, SceneError> {
        let l = &s.les;
        let cells = |key: &str, n: i64, even: bool| -> Result<usize, SceneError> {
            if !(4..=4096).contains(&n) || (even && n % 2 != 0) {
                let what = if even {
                    "an even number of cells in [4, 4096]"
                } else {
                    "a number of cells in [4, 4096]"
                };
                return Err(range_err(key, n, what));
            }
            Ok(n as usize)
        };
        let pos = |key: &str, x: f64, max: f64| -> Result<f64, SceneError> {
            if !(x.is_finite() && x > 0.0 && x <= max) {
                return Err(range_err(key, x, &format!("a number in (0, {max}]")));
            }
            Ok(x)
        };
        let c = LesConfig {
            nx: cells("les.nx", l.nx, true)?,
            ny: cells("les.ny", l.ny, true)?,
            nz: cells("les.nz", l.nz, false)?,
            lx: pos("domain.lx", s.domain.lx, 1e4)?,
            ly: pos("domain.ly", s.domain.ly, 1e4)?,
            lz: pos("domain.lz", s.domain.lz, 1e4)?,
            stretching: {
                if !(l.stretching.is_finite() && (0.0..=10.0).contains(&l.stretching)) {
                    return Err(range_err(
                        "les.stretching",
                        l.stretching,
                        "a number in [0, 10]",
                    ));
                }
                l.stretching
            },
            cfl: pos("les.cfl", l.cfl, 1.0)?,
            diffusion_number: pos("les.diffusion_number", l.diffusion_number, 1.0)?,
            closure: l.closure,
            smagorinsky_constant: pos("les.smagorinsky_constant", l.smagorinsky_constant, 1.0)?,
            closure_interval: {
                if !(1..=1000).contains(&l.closure_interval) {
                    return Err(range_err(
                        "les.closure_interval",
                        l.closure_interval,
                        "an integer in [1, 1000]",
                    ));
                }
                l.closure_interval as u64
            },
            noise: {
                if !(l.noise.is_finite() && (0.0..=1.0).contains(&l.noise)) {
                    return Err(range_err("les.noise", l.noise, "a number in [0, 1]"));
                }
                l.noise
            },
            u_star: pos("forcing.u_star", s.forcing.u_star, 5.0)?,
            z0: pos("bed.roughness_length", s.bed.roughness_length, 0.01)?,
            density: pos("fluid.density", s.fluid.density, 1e4)?,
            viscosity: pos(
                "fluid.kinematic_viscosity",
                s.fluid.kinematic_viscosity,
                1e-3,
            )?,
            seed: {
                if s.numerics.seed < 0 {
                    return Err(range_err(
                        "numerics.seed",
                        s.numerics.seed,
                        "an integer ≥ 0",
                    ));
                }
                s.numerics.seed as u64
            },
            exact_force_sums: l.force_sums == crate::scene::ForceSumMode::Exact,
            grain_subgrid_turbulence: l.grain_subgrid_turbulence,
            grains_see_mean_air: l.grain_air == crate::scene::GrainAir::Mean,
            subgrid_split_by_flux: l.grain_subgrid_split == crate::scene::SubgridSplit::Flux,
        };
        let g = Grid::new(c.nx, c.ny, c.nz, c.lx, c.ly, c.lz, c.stretching);
        let z1 = g.z_c[0];
        if z1 <= MIN_Z1_OVER_Z0 * c.z0 {
            return Err(SceneError::Invalid {
                key: "les.nz".into(),
                value: format!("{}, les.stretching = {}", c.nz, c.stretching),
                expected: format!(
                    "a first LES level z1 (here {z1:.3e} m) above {MIN_Z1_OVER_Z0} bed.roughness_length = {:.3e} m (use fewer cells, less stretching or a smaller z0)",
                    MIN_Z1_OVER_Z0 * c.z0
                ),
            });
        }
        Ok(c)
    }
}
