//! Grain parcels (struct of arrays), Schiller–Naumann drag, the two integrators,
//! impact detection at the interpolated bed crossing, periodic sides and exit
//! through the top.
//!
//! A parcel carries `count` identical grains on one trajectory; every mass,
//! momentum and statistic is weighted by it.

pub mod migrate;
mod share;
pub mod turbulence;

use crate::flow::Flow;
use crate::scene::Integrator;
use rayon::prelude::*;

/// Parcels per rayon task: below this a step runs on one thread.
const CHUNK: usize = 2048;

/// Air and grain properties the drag law needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragParams {
    /// Air density ρ_f [kg m⁻³].
    pub fluid_density: f64,
    /// Air kinematic viscosity ν_f [m² s⁻¹].
    pub viscosity: f64,
    /// Grain density ρ_p [kg m⁻³].
    pub grain_density: f64,
    /// Gravity g [m s⁻²].
    pub gravity: f64,
}

impl DragParams {
    /// The air and grain properties of a scene.
    pub fn from_scene(scene: &crate::scene::Scene) -> DragParams {
        DragParams {
            fluid_density: scene.fluid.density,
            viscosity: scene.fluid.kinematic_viscosity,
            grain_density: scene.bed.grain_density,
            gravity: scene.fluid.gravity,
        }
    }

    /// Stokes relaxation rate 18 ρ_f ν_f / (ρ_p d²) [s⁻¹] (1/τ_p in the Stokes limit).
    #[inline]
    pub fn stokes_rate(&self, d: f64) -> f64 {
        18.0 * self.fluid_density * self.viscosity / (self.grain_density * d * d)
    }
}

/// Exponent of the Schiller–Naumann correction.
const NAUMANN_EXPONENT: f64 = 0.687;

/// Re^0.687, as exp(0.687 ln Re): glibc's pow is several times slower than
/// exp and log, and this sits in the hot loop of every grain step.
#[inline(always)]
fn naumann_power(reynolds: f64) -> f64 {
    if reynolds > 0.0 {
        (NAUMANN_EXPONENT * reynolds.ln()).exp()
    } else {
        0.0
    }
}

/// Schiller–Naumann drag coefficient C_D = 24/Re (1 + 0.15 Re^0.687).
#[inline]
pub fn drag_coefficient(reynolds: f64) -> f64 {
    24.0 / reynolds * (1.0 + 0.15 * naumann_power(reynolds))
}

/// Relaxation rate 1/τ_p = (3/4)(ρ_f/ρ_p)(C_D/d) U_r, written as the Stokes rate
/// times the Schiller–Naumann correction (finite as U_r → 0).
#[inline]
pub fn relaxation_rate(stokes_rate: f64, relative_speed: f64, d: f64, viscosity: f64) -> f64 {
    stokes_rate * (1.0 + 0.15 * naumann_power(relative_speed * d / viscosity))
}

/// Terminal settling speed [m s⁻¹] of a grain of diameter `d` in still air
/// (fixed point of g τ_p(w) = w, solved by bisection).
pub fn terminal_velocity(p: &DragParams, d: f64) -> f64 {
    let k0 = p.stokes_rate(d);
    let (mut lo, mut hi) = (0.0, p.gravity / k0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if p.gravity / relaxation_rate(k0, mid, d, p.viscosity) > mid {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Whether the scene's mean grain is carried in suspension: its Rouse number
/// w_s/(κu*) is below 1. The one rule behind `flow.model = "auto"` (only the
/// LES resolves suspension) and the steady test's suspension filling time.
pub fn carried_in_suspension(scene: &crate::scene::Scene) -> bool {
    let drag = DragParams::from_scene(scene);
    terminal_velocity(&drag, scene.bed.mean_diameter) < crate::flow::KARMAN * scene.forcing.u_star
}

/// A grain parcel to be launched from the bed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Launch {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub diameter: f64,
    /// Number of grains in the parcel.
    pub count: f64,
    /// The parcel's stable id ([`crate::random`]; set by whoever launches it).
    pub id: u64,
}

/// A parcel that reached the bed: state at the interpolated crossing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    pub position: [f64; 2],
    pub velocity: [f64; 3],
    pub diameter: f64,
    pub count: f64,
    pub grain_mass: f64,
    /// The id of the parcel that hit the bed.
    pub id: u64,
}

impl Impact {
    pub fn speed(&self) -> f64 {
        let [u, v, w] = self.velocity;
        (u * u + v * v + w * w).sqrt()
    }
    /// Vertical impact angle from the horizontal [rad].
    pub fn angle(&self) -> f64 {
        let [u, v, w] = self.velocity;
        (-w).atan2((u * u + v * v).sqrt())
    }
    pub fn mass(&self) -> f64 {
        self.count * self.grain_mass
    }
}

/// The parcels aloft, struct of arrays.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Parcels {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub w: Vec<f64>,
    pub diameter: Vec<f64>,
    /// Grains per parcel.
    pub count: Vec<f64>,
    /// Mass of one grain [kg].
    pub grain_mass: Vec<f64>,
    /// Stokes rate of the grain size, cached [s⁻¹].
    pub stokes_rate: Vec<f64>,
    /// Turbulent velocity fluctuation seen by the parcel (column model) [m s⁻¹].
    pub turb_u: Vec<f64>,
    pub turb_v: Vec<f64>,
    pub turb_w: Vec<f64>,
    /// Stable id of each parcel: its keyed random draws follow it wherever it
    /// sits in memory or on which rank ([`crate::random`]).
    pub id: Vec<u64>,
}

impl Parcels {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn push(&mut self, l: &Launch, grain_mass: f64, drag: &DragParams) {
        self.x.push(l.position[0]);
        self.y.push(l.position[1]);
        self.z.push(l.position[2]);
        self.u.push(l.velocity[0]);
        self.v.push(l.velocity[1]);
        self.w.push(l.velocity[2]);
        self.diameter.push(l.diameter);
        self.count.push(l.count);
        self.grain_mass.push(grain_mass);
        self.stokes_rate.push(drag.stokes_rate(l.diameter));
        self.turb_u.push(0.0);
        self.turb_v.push(0.0);
        self.turb_w.push(0.0);
        self.id.push(l.id);
    }

    /// Remove parcel `i`, moving the last one into its place.
    pub fn swap_remove(&mut self, i: usize) {
        for a in self.fields_mut() {
            a.swap_remove(i);
        }
        self.id.swap_remove(i);
    }

    /// Mass of parcel `i` [kg].
    #[inline]
    pub fn mass(&self, i: usize) -> f64 {
        self.count[i] * self.grain_mass[i]
    }

    /// Total mass aloft [kg], compensated summation.
    pub fn total_mass(&self) -> f64 {
        let mut s = crate::numerics::CompensatedSum::default();
        for i in 0..self.len() {
            s.add(self.mass(i));
        }
        s.value()
    }
}

/// Scratch arrays of the grain step, owned and reused (no allocation per step
/// once they have grown to the parcel count).
#[derive(Debug, Default, Clone)]
pub struct StepScratch {
    pub force_x: Vec<f64>,
    pub force_y: Vec<f64>,
    pub force_z: Vec<f64>,
    /// Drag conductance n m / τ_p of each parcel [kg s⁻¹].
    pub conductance: Vec<f64>,
    /// Buffers of the parcels' moves between ranks (a split flow).
    pub migration: migrate::MigrationScratch,
    /// Buffers of the bed rank's parcels advanced on other ranks.
    pub share: share::ShareScratch,
}

impl StepScratch {
    fn resize(&mut self, n: usize) {
        for a in [
            &mut self.force_x,
            &mut self.force_y,
            &mut self.force_z,
            &mut self.conductance,
        ] {
            a.resize(n, 0.0);
        }
    }
}

/// Advance one grain's velocity and position by `dt` in a fluid velocity frozen
/// over the step. Returns the drag velocity change (the drag impulse per unit
/// grain mass) and the relaxation rate 1/τ_p the step used.
///
/// - `Euler`: forward Euler, x¹ = x⁰ + dt u⁰, u¹ = u⁰ + dt (a_drag − g e_z); unstable
///   for dt > 2 τ_p (docs/model.md §2.4).
/// - `Exponential`: with the relaxation rate k frozen, du/dt = k (u_f − u) − g e_z is
///   solved exactly: u¹ = u_∞ + (u⁰ − u_∞) e^{−k dt}, u_∞ = u_f − (g/k) e_z, and x
///   integrates that exponential exactly (an exponential integrator, Hochbruck &
///   Ostermann 2010). k is evaluated at the midpoint velocity of a half-step
///   predictor, Re^0.687 there from a first-order expansion about the start
///   (exact to the order that matters), which makes the scheme second order in
///   time for a frozen fluid velocity; it is stable and bounded for any dt/τ_p.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn advance_grain(
    scheme: Integrator,
    pos: &mut [f64; 3],
    vel: &mut [f64; 3],
    fluid: [f64; 3],
    stokes_rate: f64,
    d: f64,
    viscosity: f64,
    gravity: f64,
    dt: f64,
) -> ([f64; 3], f64) {
    let rel = [vel[0] - fluid[0], vel[1] - fluid[1], vel[2] - fluid[2]];
    let speed = (rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]).sqrt();
    let re0 = speed * d / viscosity;
    let p0 = naumann_power(re0);
    let k0 = stokes_rate * (1.0 + 0.15 * p0);
    match scheme {
        Integrator::Euler => {
            let dv = [-k0 * rel[0] * dt, -k0 * rel[1] * dt, -k0 * rel[2] * dt];
            for a in 0..3 {
                pos[a] += dt * vel[a];
            }
            vel[0] += dv[0];
            vel[1] += dv[1];
            vel[2] += dv[2] - gravity * dt;
            (dv, k0)
        }
        Integrator::Exponential => {
            // Predictor: relative velocity after half a step at the start rate.
            let decay_half = (-0.5 * k0 * dt).exp();
            let sink0 = gravity / k0;
            let rel_half = [
                rel[0] * decay_half,
                rel[1] * decay_half,
                -sink0 + (rel[2] + sink0) * decay_half,
            ];
            let speed_half =
                (rel_half[0] * rel_half[0] + rel_half[1] * rel_half[1] + rel_half[2] * rel_half[2])
                    .sqrt();
            // Re_half^0.687 ≈ Re0^0.687 (1 + 0.687 (Re_half/Re0 − 1)): the error is
            // second order in the (first-order) change of Re over half a step.
            let p_half = if re0 > 1e-3 {
                (p0 * (1.0 + NAUMANN_EXPONENT * (speed_half / speed - 1.0))).max(0.0)
            } else {
                naumann_power(speed_half * d / viscosity)
            };
            let k = stokes_rate * (1.0 + 0.15 * p_half);
            let decay = (-k * dt).exp();
            let inv_k = 1.0 / k;
            // (1 − e^{−k dt})/k; accurate while k dt ≫ 1e-8 (true for any grain here).
            let lag = (1.0 - decay) * inv_k;
            let sink = gravity * inv_k;
            let u_inf = [fluid[0], fluid[1], fluid[2] - sink];
            let mut dv = [0.0; 3];
            for a in 0..3 {
                let excess = vel[a] - u_inf[a];
                pos[a] += u_inf[a] * dt + excess * lag;
                let new_vel = u_inf[a] + excess * decay;
                dv[a] = new_vel - vel[a];
                vel[a] = new_vel;
            }
            // The drag part of the velocity change: total change plus gravity's.
            dv[2] += gravity * dt;
            (dv, k)
        }
    }
}

/// What [`step_parcels`] found: parcels that hit the bed or left through the top.
#[derive(Debug, Default, Clone)]
pub struct StepEvents {
    pub impacts: Vec<Impact>,
    /// Mass that left through the top [kg].
    pub exited_mass: f64,
    /// Indices of parcels that left the air this step (ascending).
    pub removed: Vec<usize>,
    /// Largest grain speed after the step [m s⁻¹] (infinite if any is not finite).
    pub max_speed: f64,
}

impl StepEvents {
    pub fn clear(&mut self) {
        self.impacts.clear();
        self.exited_mass = 0.0;
        self.removed.clear();
        self.max_speed = 0.0;
    }
}

/// Everything that fixes how grains move, apart from the flow.
#[derive(Debug, Clone, Copy)]
pub struct GrainStep {
    pub scheme: Integrator,
    pub drag: DragParams,
    pub dt: f64,
}

/// Advance the parcels `range` of `parcels` by one step of `cfg` in the air
/// that `sample` gives at their positions (in parallel over chunks;
/// deterministic, each parcel is independent): integrate drag and gravity,
/// interpolate an impact to the bed crossing, wrap the periodic sides, and
/// write each parcel's reaction force on the air (and, if wanted, its drag
/// conductance) into `force`, the range's slots of the scratch arrays.
#[allow(clippy::too_many_arguments)]
fn advance_range<S>(
    sample: &S,
    parcels: &mut Parcels,
    range: std::ops::Range<usize>,
    force: [&mut [f64]; 4],
    cfg: &GrainStep,
    domain: crate::flow::Domain,
    want_conductance: bool,
) where
    S: Fn([&[f64]; 3], [&mut [f64]; 3]) + Sync,
{
    let GrainStep { scheme, drag, dt } = *cfg;
    let r = range;
    let state = (
        parcels.x[r.clone()].par_chunks_mut(CHUNK),
        parcels.y[r.clone()].par_chunks_mut(CHUNK),
        parcels.z[r.clone()].par_chunks_mut(CHUNK),
        parcels.u[r.clone()].par_chunks_mut(CHUNK),
        parcels.v[r.clone()].par_chunks_mut(CHUNK),
        parcels.w[r.clone()].par_chunks_mut(CHUNK),
    )
        .into_par_iter();
    let [force_x, force_y, force_z, conductance] = force;
    let force = (
        force_x.par_chunks_mut(CHUNK),
        force_y.par_chunks_mut(CHUNK),
        force_z.par_chunks_mut(CHUNK),
        conductance.par_chunks_mut(CHUNK),
    )
        .into_par_iter();
    let inputs = (
        parcels.turb_u[r.clone()].par_chunks(CHUNK),
        parcels.turb_v[r.clone()].par_chunks(CHUNK),
        parcels.turb_w[r.clone()].par_chunks(CHUNK),
        parcels.stokes_rate[r.clone()].par_chunks(CHUNK),
        parcels.diameter[r.clone()].par_chunks(CHUNK),
        parcels.count[r.clone()].par_chunks(CHUNK),
        parcels.grain_mass[r].par_chunks(CHUNK),
    )
        .into_par_iter();
    state.zip(force).zip(inputs).for_each(
        |(((x, y, z, u, v, w), (fx, fy, fz, conductance)), (tu, tv, tw, rate, d, count, mass))| {
            // Sample the air for this chunk while it is in cache.
            let len = x.len();
            let (mut uf, mut vf, mut wf) = ([0.0; CHUNK], [0.0; CHUNK], [0.0; CHUNK]);
            sample([x, y, z], [&mut uf[..len], &mut vf[..len], &mut wf[..len]]);
            for i in 0..len {
                let start_pos = [x[i], y[i], z[i]];
                let start_vel = [u[i], v[i], w[i]];
                let mut pos = start_pos;
                let mut vel = start_vel;
                let fluid = [uf[i] + tu[i], vf[i] + tv[i], wf[i] + tw[i]];
                let (dv, rate_used) = advance_grain(
                    scheme,
                    &mut pos,
                    &mut vel,
                    fluid,
                    rate[i],
                    d[i],
                    drag.viscosity,
                    drag.gravity,
                    dt,
                );
                // The fraction of the step the grain spends in the air: 1, or for
                // an impact the part before the bed crossing.
                let mut airborne = 1.0;
                if pos[2] <= 0.0 {
                    // Impact: position and velocity linearly interpolated to the
                    // bed crossing (COMSALT); z keeps its sign as the marker.
                    if start_pos[2] > pos[2] {
                        airborne = start_pos[2] / (start_pos[2] - pos[2]);
                    }
                    for a in 0..2 {
                        pos[a] = start_pos[a] + airborne * (pos[a] - start_pos[a]);
                    }
                    for a in 0..3 {
                        vel[a] = start_vel[a] + airborne * (vel[a] - start_vel[a]);
                    }
                }
                // Reaction on the air: minus the drag impulse the grain kept. An
                // impacting grain keeps the fraction `airborne` of its step's drag
                // change (its velocity is interpolated to the crossing), so the air
                // gets that fraction too: momentum is exchanged exactly (Newton's
                // third law, as in the two-way coupling of Kok & Renno 2009).
                let m = airborne * count[i] * mass[i] / dt;
                if want_conductance {
                    conductance[i] = airborne * count[i] * mass[i] * rate_used;
                }
                fx[i] = -m * dv[0];
                fy[i] = -m * dv[1];
                fz[i] = -m * dv[2];
                x[i] = wrap(pos[0], domain.lx);
                y[i] = wrap(pos[1], domain.ly);
                z[i] = pos[2];
                u[i] = vel[0];
                v[i] = vel[1];
                w[i] = vel[2];
            }
        },
    );
}

/// Advance every parcel by one step in `flow`: sample the air, integrate drag and
/// gravity (in parallel over chunks; deterministic, each parcel is independent),
/// hand the reaction forces to the flow, wrap the periodic sides, and detect
/// impacts (state linearly interpolated to the bed crossing) and exits. Parcels
/// that hit the bed or left are removed; impacts are returned in `events`.
pub fn step_parcels<F: Flow>(
    flow: &mut F,
    parcels: &mut Parcels,
    scratch: &mut StepScratch,
    events: &mut StepEvents,
    cfg: &GrainStep,
) {
    events.clear();
    let n = parcels.len();
    // A rank without parcels still takes part in the migration and the force
    // spreading of a split flow (both collective).
    let split = flow.ranks().is_some();
    if n == 0 && !split {
        return;
    }
    scratch.resize(n);
    let domain = flow.domain();
    let want_conductance = flow.uses_conductance();
    if split && !want_conductance && flow.shares_bed_parcels() {
        share::advance_shared(flow, parcels, scratch, cfg, domain);
    } else {
        let flow_ref: &F = flow;
        let sample = |[x, y, z]: [&[f64]; 3], [u, v, w]: [&mut [f64]; 3]| {
            flow_ref.sample_velocity(x, y, z, u, v, w)
        };
        let force = [
            &mut scratch.force_x[..],
            &mut scratch.force_y[..],
            &mut scratch.force_z[..],
            &mut scratch.conductance[..],
        ];
        advance_range(&sample, parcels, 0..n, force, cfg, domain, want_conductance);
    }
    // On a split flow each parcel moves, with its force, to the rank that
    // owns its new height before the force is spread there: its weights then
    // reach only nodes its owner or a neighbour holds, and the impacts (the
    // parcels below the bed) all reach the rank of the bed.
    if let Some(comm) = flow.ranks() {
        let bounds = flow.owned_heights();
        let StepScratch {
            force_x,
            force_y,
            force_z,
            conductance,
            migration,
            ..
        } = scratch;
        migrate::migrate_carrying(
            parcels,
            &mut [force_x, force_y, force_z, conductance],
            comm,
            bounds,
            migration,
        );
    }
    let n = parcels.len();
    // Forces act where the step ended (at the crossing for impacts).
    flow.add_particle_forces(
        &parcels.x,
        &parcels.y,
        &parcels.z,
        &scratch.force_x[..n],
        &scratch.force_y[..n],
        &scratch.force_z[..n],
    );
    if want_conductance {
        flow.add_particle_conductance(&parcels.z, &scratch.conductance[..n]);
    }
    let mut max_speed2: f64 = 0.0;
    for i in 0..n {
        let speed2 = parcels.u[i].powi(2) + parcels.v[i].powi(2) + parcels.w[i].powi(2);
        if speed2.is_finite() && parcels.z[i].is_finite() {
            max_speed2 = max_speed2.max(speed2);
        } else {
            max_speed2 = f64::INFINITY;
        }
        let z1 = parcels.z[i];
        if z1 <= 0.0 {
            events.impacts.push(Impact {
                position: [parcels.x[i], parcels.y[i]],
                velocity: [parcels.u[i], parcels.v[i], parcels.w[i]],
                diameter: parcels.diameter[i],
                count: parcels.count[i],
                grain_mass: parcels.grain_mass[i],
                id: parcels.id[i],
            });
            events.removed.push(i);
        } else if z1 >= domain.lz {
            events.exited_mass += parcels.mass(i);
            events.removed.push(i);
        }
    }
    events.max_speed = max_speed2.sqrt();
    for &i in events.removed.iter().rev() {
        parcels.swap_remove(i);
    }
}

/// A coordinate brought back into [0, L) (periodic sides).
#[inline]
fn wrap(x: f64, l: f64) -> f64 {
    let w = if (0.0..l).contains(&x) {
        x
    } else {
        x.rem_euclid(l)
    };
    // rem_euclid can round up to exactly L; keep the half-open interval.
    if w >= l {
        0.0
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drag_coefficient_limits() {
        // Stokes limit: C_D Re → 24.
        approx::assert_relative_eq!(drag_coefficient(1e-6) * 1e-6, 24.0, max_relative = 1e-4);
        // Re = 100: 24/100 (1 + 0.15 * 100^0.687) = 1.09173.
        approx::assert_relative_eq!(drag_coefficient(100.0), 1.09173, max_relative = 1e-4);
    }
}
