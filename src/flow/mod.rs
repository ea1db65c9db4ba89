//! The [`Flow`] trait: all that grains and statistics may know about the air,
//! and a prescribed log-law flow that proves the grain engine without a solver.
//!
//! Grains see the air only through this trait, so the column model and the LES
//! run the same grain, bed and splash code and differ only in the wind.

pub mod codec;

use crate::comm::Comm;
use codec::{StateReader, StateWriter};
use thiserror::Error;

/// von Kármán constant κ.
pub const KARMAN: f64 = 0.4;

/// The extent of the periodic box [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
}

impl Domain {
    pub fn bed_area(&self) -> f64 {
        self.lx * self.ly
    }
}

/// The bed as the flow resolves it: `nx × ny` equal rectangular patches, each
/// with its own surface friction velocity (1 × 1 for horizontally averaged flows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BedPatches {
    pub nx: usize,
    pub ny: usize,
}

impl BedPatches {
    pub fn count(&self) -> usize {
        self.nx * self.ny
    }
}

/// A flow that went wrong: the run stops with this diagnosis.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FlowError {
    #[error("flow became unstable at t = {time:.4} s: {what}")]
    Unstable { time: f64, what: String },
}

/// A resolved 3-D velocity on a periodic grid, x fastest then y then z (the
/// layout of a NetCDF variable over (z, y, x)): u and v at the cell centres
/// `x`, `y`, `z_centre`; w at the faces `z_face` below them (the bed face
/// z = 0 first, where w = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityField {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z_centre: Vec<f64>,
    pub z_face: Vec<f64>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub w: Vec<f64>,
}

/// The horizontally averaged streamwise air stress at the faces between a
/// flow's levels, split into what it resolves and what its closure models,
/// with the mean wind shear and the closure's mixing length there: the
/// like-for-like view of how the column and the LES mix momentum down into
/// the saltation layer (`flow_profile.csv`; docs/model.md §7.2a).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlowProfile {
    /// Face heights [m].
    pub z: Vec<f64>,
    /// Kinematic streamwise stress carried by resolved eddies, −⟨u′w′⟩
    /// [m² s⁻²] (0 in the column, which resolves none).
    pub resolved_stress: Vec<f64>,
    /// Kinematic streamwise stress of the closure [m² s⁻²]: the LES's
    /// subgrid stress −⟨τ₁₃⟩, the column's mixing-length stress (l ∂U/∂z)².
    pub modelled_stress: Vec<f64>,
    /// ∂⟨u⟩/∂z from the mean wind of the two levels around the face [s⁻¹].
    pub wind_shear: Vec<f64>,
    /// The closure's length at the face [m]: C_Δ Δ of the LES's closure
    /// (plane mean of C²_Δ, Δ the grid filter width), l(z) = min(κz, l_max)
    /// of the column.
    pub mixing_length: Vec<f64>,
}

impl FlowProfile {
    /// The length that would carry the total stress with the mean shear,
    /// √(resolved + modelled)/|∂U/∂z| [m] (0 where the shear vanishes):
    /// κz in a log layer, whatever the closure.
    pub fn effective_mixing_length(&self) -> Vec<f64> {
        self.resolved_stress
            .iter()
            .zip(&self.modelled_stress)
            .zip(&self.wind_shear)
            .map(|((r, m), s)| {
                if s.abs() > 0.0 {
                    (r + m).max(0.0).sqrt() / s.abs()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// All that grains and statistics may know about the air.
///
/// Sampling is batched over slices (struct of arrays) and takes `&self`, so the
/// grain engine may call it from several threads on disjoint chunks.
pub trait Flow: Sync {
    /// Extent of the domain.
    fn domain(&self) -> Domain;

    /// Air velocity [m s⁻¹] at the points (`x`, `y`, `z`), written to `u`, `v`,
    /// `w` (on a split flow, points at heights this rank owns).
    #[allow(clippy::too_many_arguments)]
    fn sample_velocity(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    );

    /// How the bed is divided for surface processes.
    fn bed_patches(&self) -> BedPatches;

    /// Local surface friction velocity u*,s = √(|τ_w|/ρ_f) of each bed patch [m s⁻¹].
    fn surface_friction_velocity(&self, out: &mut [f64]);

    /// Bed-averaged surface friction velocity √(⟨|τ_w|⟩/ρ_f) [m s⁻¹].
    fn mean_surface_friction_velocity(&self) -> f64;

    /// Friction velocity of the turbulence at height `z` (√ of the turbulent
    /// stress over ρ_f) [m s⁻¹]; sets the fluctuations that a column model adds.
    fn local_friction_velocity(&self, _z: f64) -> f64 {
        self.mean_surface_friction_velocity()
    }

    /// Horizontally averaged streamwise wind at heights `z` [m s⁻¹]; on a
    /// split flow only at the heights this rank owns ([`Flow::owned_heights`];
    /// [`Flow::mean_wind_profile`] gives every height).
    fn mean_wind(&self, z: &[f64], out: &mut [f64]);

    /// Add the grains' reaction forces on the air [N] at the given points
    /// (two-way coupling). They act during the next [`Flow::step`] and are then cleared.
    #[allow(clippy::too_many_arguments)]
    fn add_particle_forces(
        &mut self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        fx: &[f64],
        fy: &[f64],
        fz: &[f64],
    );

    /// The grains' drag conductances n m / τ_p [kg s⁻¹] at heights `z`, handed
    /// with their forces: a flow that couples explicitly can bound its next step
    /// by them (the air of a cell must not be pushed past the grains in one
    /// step). The default ignores them.
    fn add_particle_conductance(&mut self, _z: &[f64], _conductance: &[f64]) {}

    /// Whether [`Flow::add_particle_conductance`] is used (the grain step skips
    /// computing conductances otherwise).
    fn uses_conductance(&self) -> bool {
        false
    }

    /// Total force [N] the grains exert on the air now (sum of the pending sources).
    fn particle_force_total(&self) -> [f64; 3];

    /// Largest time step the flow can take from its present state [s].
    fn max_stable_dt(&self) -> f64;

    /// Advance the air by `dt` seconds. No I/O, no statistics.
    fn step(&mut self, dt: f64) -> Result<(), FlowError>;

    /// Short name written into summaries (`prescribed`, `column`, `les`).
    /// A label only: what the physics depends on is asked of the methods below.
    fn model_name(&self) -> &'static str;

    /// Whether the air feels the grains (two-way coupling): only then can the
    /// stress at the bed balance the imposed u*² (the steady test checks it).
    fn two_way(&self) -> bool;

    /// Whether the flow is a horizontally averaged mean wind whose turbulence
    /// the grains must be given by a model (the Ornstein–Uhlenbeck velocities
    /// of `grains::turbulence`, when the scene asks for them). The LES resolves
    /// its turbulence; the prescribed log law is a fixed test flow.
    fn needs_grain_turbulence_model(&self) -> bool;

    /// The standard deviations (u, v, w) [m s⁻¹], about the horizontal mean,
    /// of the velocity that [`Flow::sample_velocity`] gives at height `z`: the
    /// part of the turbulence the flow resolves there. `None` for a flow that
    /// resolves none (the column's mean wind: the grain-turbulence model
    /// then supplies all of it); an LES that gives grains a sub-grid velocity
    /// (`les.grain_subgrid_turbulence`) answers, and the model supplies the
    /// rest (`grains::turbulence::update_fluctuations`).
    fn resolved_velocity_sd(&self, _z: f64) -> Option<[f64; 3]> {
        None
    }

    /// The share f of the plane-mean shear stress at height `z` that the
    /// resolved eddies carry (0 at the bed, where the wall model carries it
    /// all), when the grains' sub-grid velocity must leave the resolved eddies
    /// their flux as well as their variance (`les.grain_subgrid_split =
    /// "flux"`): each component's sub-grid variance is then at most 1 − f of
    /// the surface layer's (`grains::turbulence::update_fluctuations`).
    /// `None` otherwise.
    fn resolved_stress_share(&self, _z: f64) -> Option<f64> {
        None
    }

    /// The resolved 3-D velocity now, for snapshots; `None` for a flow that
    /// has none (the column's and the prescribed wind are horizontal means).
    fn velocity_field(&self) -> Option<VelocityField> {
        None
    }

    /// The air-stress profile now ([`FlowProfile`]); `None` for a flow that
    /// has no stress of its own (the prescribed wind).
    fn flow_profile(&self) -> Option<FlowProfile> {
        None
    }

    /// The ranks this flow is split over, when it is one rank's part of a
    /// distributed flow (the z-slab LES, docs/distributed.md); `None` for a
    /// whole flow. The grain engine then moves each parcel to the rank that
    /// owns its height before its force is spread, and every sum over
    /// parcels or bed is reduced over the ranks in rank order.
    fn ranks(&self) -> Option<&dyn Comm> {
        None
    }

    /// The heights [bottom, top) whose parcels this rank owns: all of them
    /// for a whole flow. Sampling ([`Flow::sample_velocity`],
    /// [`Flow::mean_wind`]) and force spreading are valid there.
    fn owned_heights(&self) -> [f64; 2] {
        [f64::NEG_INFINITY, f64::INFINITY]
    }

    /// Whether the ranks of this split flow share the advance of the bed
    /// rank's parcels: each rank advances a block of them, sampling a copy of
    /// the bed rank's air ([`Flow::share_bed_air`], `grains::share`). False
    /// for whole flows.
    fn shares_bed_parcels(&self) -> bool {
        false
    }

    /// Collective on a flow that [`Flow::shares_bed_parcels`]: the bed rank
    /// hands every other rank the air its parcels at heights up to `top` [m]
    /// sample (the bed rank's `top` counts; `-inf`: none), for
    /// [`Flow::sample_bed_air`].
    fn share_bed_air(&mut self, _top: f64) {}

    /// The bed rank's air at points no higher than the `top` of the last
    /// [`Flow::share_bed_air`], sampled as the bed rank samples it, bit for
    /// bit (on the bed rank, and on a whole flow: [`Flow::sample_velocity`]).
    #[allow(clippy::too_many_arguments)]
    fn sample_bed_air(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        self.sample_velocity(x, y, z, u, v, w);
    }

    /// Whether this rank holds the bed: its surface friction velocity, hence
    /// aerodynamic entrainment and the impacts (the parcels below z = 0).
    fn owns_bed(&self) -> bool {
        self.owned_heights()[0] == f64::NEG_INFINITY
    }

    /// `values` summed over the ranks in rank order, on every rank
    /// (unchanged for a whole flow). Collective on a split flow.
    fn sum_over_ranks(&self, values: &mut [f64]) {
        if let Some(c) = self.ranks() {
            crate::comm::sum_in_rank_order(c, values);
        }
    }

    /// The largest of every rank's `x` (`x` for a whole flow). Collective on
    /// a split flow.
    fn max_over_ranks(&self, x: f64) -> f64 {
        self.ranks()
            .map_or(x, |c| crate::comm::max_over_ranks(c, x))
    }

    /// [`Flow::mean_wind`] at any heights, on every rank: on a split flow
    /// each height's value comes from the rank that owns it (the others add
    /// 0, exactly), so every rank gets the whole profile. Collective on a
    /// split flow: every rank asks for the same heights.
    fn mean_wind_profile(&self, z: &[f64], out: &mut [f64]) {
        self.mean_wind(z, out);
        if self.ranks().is_some() {
            let [bottom, top] = self.owned_heights();
            for (o, zi) in out.iter_mut().zip(z) {
                if !(bottom..top).contains(zi) {
                    *o = 0.0;
                }
            }
            self.sum_over_ranks(out);
        }
    }

    /// Everything about the flow that affects its future, as bytes (checkpoints).
    fn save_state(&self) -> Vec<u8>;

    /// Restore what [`Flow::save_state`] wrote; the flow then continues bit for bit.
    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError>;
}

/// Why a flow's saved state (the flow part of a checkpoint) cannot be restored.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StateError {
    #[error("the flow state is truncated (at byte {at})")]
    Truncated { at: usize },
    #[error("the flow state is not an {flow} state (bad magic)")]
    NotThisFlow { flow: &'static str },
    #[error("the {flow} state has format {found}, this version reads {expected}")]
    Version {
        flow: &'static str,
        found: u64,
        expected: u64,
    },
    #[error("the flow state's {what} holds {found} values where this flow has {expected}")]
    Size {
        what: &'static str,
        found: u64,
        expected: u64,
    },
    #[error("the restored flow is not finite: {what}")]
    NotFinite { what: String },
    #[error("the flow state's {what} is {saved}, this flow's is {this}")]
    Mismatch {
        what: &'static str,
        saved: String,
        this: String,
    },
}

/// Law of the wall: u(z) = (u*/κ) ln(z/z₀) above z₀, zero below.
#[inline]
pub fn log_law(u_star: f64, z: f64, z0: f64) -> f64 {
    if z > z0 {
        u_star / KARMAN * (z / z0).ln()
    } else {
        0.0
    }
}

/// A fixed, horizontally uniform log-law wind that grains cannot change
/// (one-way coupling): the trivial implementation that tests the grain engine.
#[derive(Debug, Clone)]
pub struct PrescribedFlow {
    domain: Domain,
    u_star: f64,
    z0: f64,
    pending_force: [f64; 3],
}

impl PrescribedFlow {
    pub fn new(domain: Domain, u_star: f64, z0: f64) -> Self {
        PrescribedFlow {
            domain,
            u_star,
            z0,
            pending_force: [0.0; 3],
        }
    }
}

impl Flow for PrescribedFlow {
    fn domain(&self) -> Domain {
        self.domain
    }

    fn sample_velocity(
        &self,
        _x: &[f64],
        _y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        for i in 0..z.len() {
            u[i] = log_law(self.u_star, z[i], self.z0);
            v[i] = 0.0;
            w[i] = 0.0;
        }
    }

    fn bed_patches(&self) -> BedPatches {
        BedPatches { nx: 1, ny: 1 }
    }

    fn surface_friction_velocity(&self, out: &mut [f64]) {
        out.fill(self.u_star);
    }

    fn mean_surface_friction_velocity(&self) -> f64 {
        self.u_star
    }

    fn mean_wind(&self, z: &[f64], out: &mut [f64]) {
        for (o, &zi) in out.iter_mut().zip(z) {
            *o = log_law(self.u_star, zi, self.z0);
        }
    }

    fn add_particle_forces(
        &mut self,
        _x: &[f64],
        _y: &[f64],
        _z: &[f64],
        fx: &[f64],
        fy: &[f64],
        fz: &[f64],
    ) {
        self.pending_force[0] += fx.iter().sum::<f64>();
        self.pending_force[1] += fy.iter().sum::<f64>();
        self.pending_force[2] += fz.iter().sum::<f64>();
    }

    fn particle_force_total(&self) -> [f64; 3] {
        self.pending_force
    }

    fn max_stable_dt(&self) -> f64 {
        f64::INFINITY
    }

    fn step(&mut self, _dt: f64) -> Result<(), FlowError> {
        self.pending_force = [0.0; 3];
        Ok(())
    }

    fn model_name(&self) -> &'static str {
        "prescribed"
    }

    fn two_way(&self) -> bool {
        false
    }

    fn needs_grain_turbulence_model(&self) -> bool {
        false
    }

    fn save_state(&self) -> Vec<u8> {
        let mut w = StateWriter::default();
        w.reals(&self.pending_force);
        w.finish()
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let mut r = StateReader::new(bytes);
        let mut f = [0.0; 3];
        r.reals_into("pending force", &mut f)?;
        r.finish()?;
        self.pending_force = f;
        Ok(())
    }
}
