//! The LES time step on one rank's z-slab (docs/distributed.md): the serial
//! flow's own kernels run on the slab's levels plus [`HALO`] planes of each
//! neighbour's, the projection is the distributed [`SlabPressure`], and after
//! each update the halo planes are refreshed from their owners. The step is
//! then, level for level, the serial step: bit for bit on any rank count and
//! transport (tested against [`LesFlow::step`] on thread ranks).
//!
//! Why two halo planes: the serial kernels treat a grid's first level as the
//! bed and its last as the top, so the outermost halo plane of a slab is
//! wrong after any derived pass (the wall model acts there). What the owned
//! levels read within one step reaches two levels down: the divergence of
//! τ₃₃ at the first owned face needs the eddy viscosity one level below,
//! whose Lagrangian average is interpolated from the level below that. The
//! outer plane's state is a copy of its owner's; only what is derived from
//! it there is discarded.
//!
//! [`LesFlow::step`]: crate::flow::Flow::step

use super::grid::Grid;
use super::slab::{SlabForces, SlabPressure, Slabs, MIN_LEVELS};
use super::state::LesFlow;
use crate::comm::{as_reals_mut, Comm};
use crate::flow::codec::{StateReader, StateWriter};
use crate::flow::{Flow, FlowError, StateError};
use rustfft::num_complex::Complex64;
use std::ops::Range;

/// Magic of a slab checkpoint: a header naming the rank, the rank count and
/// the slab, then the slab flow's own LES state (les::checkpoint).
const SLAB_MAGIC: &[u8; 8] = b"SALTSLB1";

/// Planes of each neighbour a slab keeps below and above its own levels.
pub const HALO: usize = 2;
const _: () = assert!(MIN_LEVELS >= HALO, "a neighbour must own every halo plane");

/// Where a slab's planes sit in its local arrays: `below` halo planes, then
/// its `owned` levels, then `above` halo planes (none at the bed or the top).
#[derive(Debug, Clone, Copy)]
struct Layout {
    below: usize,
    owned: usize,
    above: usize,
    rank: usize,
    ranks: usize,
}

impl Layout {
    fn lower(&self) -> Option<usize> {
        self.rank.checked_sub(1)
    }

    fn upper(&self) -> Option<usize> {
        (self.rank + 1 < self.ranks).then_some(self.rank + 1)
    }

    /// Refresh the halo planes of a level-major field of `plane` reals per
    /// level from the neighbours that own them: the top [`HALO`] owned
    /// planes go up (the lower halo comes from below), then the bottom ones
    /// go down (the upper halo comes from above).
    fn exchange(&self, comm: &dyn Comm, field: &mut [f64], plane: usize) {
        debug_assert_eq!(field.len(), (self.below + self.owned + self.above) * plane);
        let (lower_halo, rest) = field.split_at_mut(self.below * plane);
        let top = &rest[(self.owned - HALO) * plane..self.owned * plane];
        let send = if self.upper().is_some() { top } else { &[] };
        comm.shift(self.upper(), send, self.lower(), lower_halo);
        let (mine, upper_halo) = field.split_at_mut((self.below + self.owned) * plane);
        let bottom = &mine[self.below * plane..(self.below + HALO) * plane];
        let send = if self.lower().is_some() { bottom } else { &[] };
        comm.shift(self.lower(), send, self.upper(), upper_halo);
    }
}

/// One rank's slab of the LES: its levels with halo planes, stepped with the
/// others of its communicator.
pub struct SlabLes {
    flow: LesFlow,
    /// The whole grid (the distributed projection works in its indices).
    whole: Grid,
    levels: Range<usize>,
    layout: Layout,
    slabs: Slabs,
    pressure: SlabPressure,
    forces: SlabForces,
    /// φ of the projection, this rank's levels.
    phi: Vec<Complex64>,
}

impl SlabLes {
    /// Rank `rank`'s slab of `whole` split by `slabs`: its levels of the
    /// state (velocity, Adams–Bashforth history, closure averages and
    /// coefficients, a particle source not yet applied, clocks) copied from
    /// `whole`, which every rank builds alike (the initial field or a
    /// precursor), and its physical fields derived from them. The stability
    /// rates are `whole`'s, global. `whole` is finite (every state a step or
    /// a start leaves is, or it stopped with a diagnosis).
    pub fn from_whole(whole: &LesFlow, slabs: &Slabs, rank: usize) -> SlabLes {
        let g = &whole.grid;
        assert_eq!(
            slabs.levels.last(),
            Some(&g.nz),
            "the slabs are of this grid"
        );
        let levels = slabs.levels_of(rank);
        let below = levels.start.min(HALO);
        let above = (g.nz - levels.end).min(HALO);
        let (lo, hi) = (levels.start - below, levels.end + above);
        let mut flow = LesFlow::allocate(whole.cfg.clone(), g.levels(lo, hi));
        flow.owned = below..below + levels.len();
        let (ns, pp) = (g.splane(), g.plane());
        for (mine, theirs) in [
            (&mut flow.u, &whole.u),
            (&mut flow.v, &whole.v),
            (&mut flow.w, &whole.w),
            (&mut flow.ru_old, &whole.ru_old),
            (&mut flow.rv_old, &whole.rv_old),
            (&mut flow.rw_old, &whole.rw_old),
        ] {
            mine.copy_from_slice(&theirs[lo * ns..hi * ns]);
        }
        let (s, t) = (&mut flow.sgs, &whole.sgs);
        if !t.c2.is_empty() {
            s.c2.copy_from_slice(&t.c2[lo * pp..hi * pp]);
            s.f_avg.copy_from_slice(&t.f_avg[4 * lo * pp..4 * hi * pp]);
        }
        s.initialized = t.initialized;
        s.lag_dt = t.lag_dt;
        // A particle source spread but not yet applied: its planes, and its
        // total counted once, on the lowest rank.
        flow.src
            .copy_from_slice(&whole.src[3 * lo * pp..3 * hi * pp]);
        flow.has_src = whole.has_src;
        flow.pending = if rank == 0 { whole.pending } else { [0.0; 3] };
        flow.dt_prev = whole.dt_prev;
        flow.have_history = whole.have_history;
        flow.steps = whole.steps;
        flow.time = whole.time;
        if let Some(e) = flow.refresh() {
            panic!("a slab of a finite LES state is not finite: {e}");
        }
        flow.evaluate_stresses();
        flow.rate = whole.rate;
        flow.visc_rate = whole.visc_rate;
        flow.mean_ustar = whole.mean_ustar;
        SlabLes {
            pressure: SlabPressure::new(g, slabs, rank),
            forces: SlabForces::new(g, slabs, rank, whole.cfg.exact_force_sums),
            phi: vec![Complex64::new(0.0, 0.0); levels.len() * ns],
            whole: g.clone(),
            layout: Layout {
                below,
                owned: levels.len(),
                above,
                rank,
                ranks: slabs.ranks(),
            },
            levels,
            slabs: slabs.clone(),
            flow,
        }
    }

    /// The levels this rank owns (whole-grid indices).
    pub fn levels(&self) -> Range<usize> {
        self.levels.clone()
    }

    /// The spectral u, v, w of this rank's own levels (level-major planes).
    pub fn owned_velocity(&self) -> [&[Complex64]; 3] {
        let ns = self.whole.splane();
        let r = self.layout.below * ns..(self.layout.below + self.layout.owned) * ns;
        [
            &self.flow.u[r.clone()],
            &self.flow.v[r.clone()],
            &self.flow.w[r],
        ]
    }

    /// The heights whose parcels this rank owns, [bottom, top): from the
    /// face below its first level to the face above its last, open-ended
    /// at the bed and the top. A parcel that leaves them migrates
    /// (`grains::migrate`).
    pub fn owned_heights(&self) -> [f64; 2] {
        self.forces.owned_heights(&self.whole)
    }

    /// The air velocity at parcels this rank owns ([`SlabLes::owned_heights`]),
    /// as the serial [`LesFlow`] samples it: the interpolation reaches at most
    /// one level beyond the slab, which its halo planes hold.
    pub fn sample_velocity(&self, [x, y, z]: [&[f64]; 3], [u, v, w]: [&mut [f64]; 3]) {
        let [bottom, top] = self.owned_heights();
        debug_assert!(
            z.iter().all(|z| (bottom..top).contains(z)),
            "a parcel outside its rank's slab: migrate first"
        );
        self.flow.sample_velocity(x, y, z, u, v, w);
    }

    /// Spread the forces [N] of this rank's parcels onto the grid as the
    /// momentum source of the next step, with every rank of `comm` together:
    /// a parcel's weights that fall on a neighbour's nodes reach it
    /// ([`SlabForces`]), so the source equals the serial one up to the order
    /// of the sums at the slab edges.
    pub fn add_particle_forces(
        &mut self,
        comm: &dyn Comm,
        position: [&[f64]; 3],
        force: [&[f64]; 3],
    ) {
        let flow = &mut self.flow;
        let plane = 3 * self.whole.plane();
        let own = self.layout.below * plane..(self.layout.below + self.layout.owned) * plane;
        let rho = flow.cfg.density;
        let any = self.forces.spread(
            &self.whole,
            rho,
            comm,
            position,
            force,
            &mut flow.src[own],
            &mut flow.pending,
        );
        // A neighbour's parcels may have reached this slab's nodes.
        let anywhere = comm.all_gather(&[if any { 1.0 } else { 0.0 }]);
        flow.has_src |= anywhere.iter().any(|&a| a != 0.0);
    }

    /// The force of this rank's parcels spread since the last step [N].
    pub fn particle_force_total(&self) -> [f64; 3] {
        self.flow.pending
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.flow.time
    }

    /// The largest stable step of the whole LES [s] (the serial flow's rule
    /// on the rates reduced over the ranks).
    pub fn max_stable_dt(&self) -> f64 {
        self.flow.max_stable_dt()
    }

    /// `m` values per owned level of every rank, in level order, on every
    /// rank (padded to the largest slab for the gather, the padding dropped).
    fn gather_levels(&self, comm: &dyn Comm, mine: &[f64], m: usize) -> Vec<f64> {
        let widest = (0..self.layout.ranks)
            .map(|q| self.slabs.levels_of(q).len())
            .max()
            .unwrap_or(0);
        let mut padded = vec![0.0; widest * m];
        padded[..mine.len()].copy_from_slice(mine);
        let all = comm.all_gather(&padded);
        (0..self.layout.ranks)
            .flat_map(|q| {
                let n = self.slabs.levels_of(q).len() * m;
                all[q * widest * m..q * widest * m + n].iter().copied()
            })
            .collect()
    }

    /// [`LesFlow::resolved_tke`] of the whole LES, on every rank: each
    /// level's terms, summed in level order as the serial flow sums them.
    pub fn resolved_tke(&self, comm: &dyn Comm) -> f64 {
        let mine: Vec<f64> = self
            .flow
            .owned
            .clone()
            .flat_map(|k| self.flow.tke_terms(k))
            .collect();
        let all = self.gather_levels(comm, &mine, 2);
        super::start::resolved_tke_of_levels(&self.whole, all.chunks(2).map(|c| [c[0], c[1]]))
    }

    /// [`LesFlow::stress_deviation`] of the whole LES, on every rank.
    pub fn stress_deviation(&self, comm: &dyn Comm) -> f64 {
        let total = self.flow.stress.total();
        let all = self.gather_levels(comm, &total[self.flow.owned.clone()], 1);
        super::start::stress_deviation_of_faces(&self.whole, self.flow.cfg.u_star, &all)
    }

    /// [`LesFlow::stress_and_closure_profile`] of the whole LES, on every
    /// rank: the face at the bottom of each owned level (the bed's face
    /// dropped), gathered in level order. The slab's stresses, mean wind and
    /// closure coefficients at its own levels and the halo level below are
    /// the serial flow's, so the profile is the serial one.
    pub fn flow_profile(&self, comm: &dyn Comm) -> crate::flow::FlowProfile {
        // Local face k = below + j is the bottom face of owned level j; the
        // local profile lists faces 1.. (its bed face, local 0, is not there).
        let local = self.flow.stress_and_closure_profile();
        let mut mine = Vec::with_capacity(5 * self.layout.owned);
        for j in 0..self.layout.owned {
            let k = self.layout.below + j;
            if k == 0 {
                mine.extend([f64::NAN; 5]);
                continue;
            }
            let i = k - 1;
            mine.extend([
                local.z[i],
                local.resolved_stress[i],
                local.modelled_stress[i],
                local.wind_shear[i],
                local.mixing_length[i],
            ]);
        }
        let all = self.gather_levels(comm, &mine, 5);
        let mut p = crate::flow::FlowProfile::default();
        // Whole face 0 is the bed's: skip level 0's entry.
        for row in all.chunks(5).skip(1) {
            p.z.push(row[0]);
            p.resolved_stress.push(row[1]);
            p.modelled_stress.push(row[2]);
            p.wind_shear.push(row[3]);
            p.mixing_length.push(row[4]);
        }
        p
    }

    /// The whole spectral u, v, w, on the lowest rank (`None` on the
    /// others), gathered from every rank's own levels.
    pub fn gather_velocity(&self, comm: &dyn Comm) -> Option<[Vec<Complex64>; 3]> {
        let ns = self.whole.splane();
        let ranks = self.layout.ranks;
        let root = self.layout.rank == 0;
        let reals = |q: usize| 2 * self.slabs.levels_of(q).len() * ns;
        let mut send = vec![0; ranks];
        send[0] = reals(self.layout.rank);
        let recv: Vec<usize> = (0..ranks)
            .map(|q| if root { reals(q) } else { 0 })
            .collect();
        let zero = Complex64::new(0.0, 0.0);
        let whole = if root { self.whole.nz * ns } else { 0 };
        let mut out = [vec![zero; whole], vec![zero; whole], vec![zero; whole]];
        for (mine, all) in self.owned_velocity().into_iter().zip(out.iter_mut()) {
            comm.all_to_all_v(crate::comm::as_reals(mine), &send, as_reals_mut(all), &recv);
        }
        root.then_some(out)
    }

    /// The whole physical velocity (u, v at the centres, w at the faces of
    /// every level) on the lowest rank, gathered from every rank's own
    /// levels in level order: the field a snapshot holds; `None` on the
    /// other ranks. Collective.
    pub fn gather_velocity_field(&self, comm: &dyn Comm) -> Option<crate::flow::VelocityField> {
        let g = &self.whole;
        let pp = g.plane();
        let ranks = self.layout.ranks;
        let root = self.layout.rank == 0;
        let mut send = vec![0; ranks];
        send[0] = self.layout.owned * pp;
        let recv: Vec<usize> = (0..ranks)
            .map(|q| {
                if root {
                    self.slabs.levels_of(q).len() * pp
                } else {
                    0
                }
            })
            .collect();
        let whole = if root { g.nz * pp } else { 0 };
        let own = self.layout.below * pp..(self.layout.below + self.layout.owned) * pp;
        let f = &self.flow;
        let mut out = [vec![0.0; whole], vec![0.0; whole], vec![0.0; whole]];
        for (mine, all) in [&f.up, &f.vp, &f.wp].into_iter().zip(out.iter_mut()) {
            comm.all_to_all_v(&mine[own.clone()], &send, all, &recv);
        }
        let [u, v, w] = out;
        root.then(|| crate::flow::VelocityField {
            x: (0..g.nx).map(|i| (i as f64 + 0.5) * g.dx).collect(),
            y: (0..g.ny).map(|j| (j as f64 + 0.5) * g.dy).collect(),
            z_centre: g.z_c.clone(),
            z_face: g.z_w[..g.nz].to_vec(),
            u,
            v,
            w,
        })
    }

    /// max(|u|/dx, |v|/dy, |w|/dz) over the whole grid [s⁻¹].
    pub fn cfl_rate(&self) -> f64 {
        self.flow.rate
    }

    /// The explicit diffusion's rate over the whole grid [s⁻¹].
    pub fn diffusion_rate(&self) -> f64 {
        self.flow.visc_rate
    }

    /// Bed-averaged surface friction velocity of the wall model [m s⁻¹].
    pub fn mean_surface_friction_velocity(&self) -> f64 {
        self.flow.mean_ustar
    }

    /// One time step `dt` of the whole LES, taken by every rank of `comm`
    /// together (each its own slab): the serial [`LesFlow`] step's checks,
    /// right-hand side, Adams–Bashforth update, projection and physical
    /// fields, with the halo planes refreshed after each update of state and
    /// the stability rates reduced over the ranks. Every rank returns the
    /// same result.
    pub fn step(&mut self, comm: &dyn Comm, dt: f64) -> Result<(), FlowError> {
        let layout = self.layout;
        let pp = self.whole.plane();
        let flow = &mut self.flow;
        flow.check_step(dt)?;
        flow.right_hand_side_with(|sgs| {
            layout.exchange(comm, &mut sgs.f_avg, 4 * pp);
            layout.exchange(comm, &mut sgs.c2, pp);
        });
        let visc = comm.all_gather(&[flow.visc_rate]);
        flow.visc_rate = visc.into_iter().fold(0.0, f64::max);
        flow.add_increment(dt);
        let ns = self.whole.splane();
        let own = layout.below * ns..(layout.below + layout.owned) * ns;
        self.pressure.project(
            &self.whole,
            comm,
            &mut flow.u[own.clone()],
            &mut flow.v[own.clone()],
            &mut flow.w[own],
            &mut self.phi,
        );
        flow.source_applied();
        for field in [&mut flow.u, &mut flow.v, &mut flow.w] {
            layout.exchange(comm, as_reals_mut(field), 2 * ns);
        }
        flow.end_step(dt);
        self.refresh(comm).map_err(|what| FlowError::Unstable {
            time: self.flow.time,
            what,
        })
    }

    /// The physical fields of the present state, and the rates and u*,s
    /// over all ranks: each rank's CFL and diffusion rates, whether it found
    /// non-finite values, and (from the rank at the bed) the wall model's
    /// mean u*,s.
    /// Every rank returns the same verdict.
    fn refresh(&mut self, comm: &dyn Comm) -> Result<(), String> {
        let flow = &mut self.flow;
        let bad = flow.refresh();
        let mine = [
            flow.rate,
            if bad.is_some() { 1.0 } else { 0.0 },
            flow.mean_ustar,
            flow.visc_rate,
        ];
        let all = comm.all_gather(&mine);
        flow.rate = all.chunks(4).map(|r| r[0]).fold(0.0, f64::max);
        flow.mean_ustar = all[2];
        // The step reduced it already; a start that re-evaluates the
        // stresses on each slab (the column-primed wind) has not.
        flow.visc_rate = all.chunks(4).map(|r| r[3]).fold(0.0, f64::max);
        if let Some(what) = bad {
            return Err(what);
        }
        if let Some(q) = all.chunks(4).position(|r| r[1] != 0.0) {
            return Err(format!(
                "rank {q} found non-finite velocity values in its slab"
            ));
        }
        Ok(())
    }

    /// This rank's checkpoint: which slab of how many it is, then its flow's
    /// state with the halo planes (les::checkpoint's layout). One file per
    /// rank; the ranks' files together are the run's.
    pub fn save_state(&self) -> Vec<u8> {
        let body = self.flow.save_state();
        let mut w = StateWriter::with_capacity(body.len() + 64);
        w.bytes(SLAB_MAGIC);
        for x in [
            self.layout.rank,
            self.layout.ranks,
            self.levels.start,
            self.levels.end,
        ] {
            w.word(x as u64);
        }
        w.bytes(&body);
        w.finish()
    }

    /// Restore a checkpoint written by [`SlabLes::save_state`] of the same
    /// rank of the same split, with every rank of `comm` together (the
    /// rates are reduced again). A checkpoint of another rank, rank count or
    /// slab is refused and leaves the flow unchanged; restarting on another
    /// rank count is not supported.
    pub fn restore_state(&mut self, comm: &dyn Comm, bytes: &[u8]) -> Result<(), StateError> {
        let mut r = StateReader::new(bytes);
        if !r.magic(SLAB_MAGIC) {
            return Err(StateError::NotThisFlow { flow: "slab LES" });
        }
        let saved = [r.word()?, r.word()?, r.word()?, r.word()?];
        let this = [
            self.layout.rank,
            self.layout.ranks,
            self.levels.start,
            self.levels.end,
        ]
        .map(|x| x as u64);
        let restored = if saved != this {
            Err(StateError::Mismatch {
                what: "slab (rank, ranks, levels)",
                saved: format!(
                    "rank {} of {}, levels {}..{}",
                    saved[0], saved[1], saved[2], saved[3]
                ),
                this: format!(
                    "rank {} of {}, levels {}..{}",
                    this[0], this[1], this[2], this[3]
                ),
            })
        } else {
            self.flow.restore_state(r.rest())
        };
        // Every rank takes part in the reduction, whatever its own verdict,
        // so that none waits for ever.
        let ok = comm.all_gather(&[if restored.is_ok() { 1.0 } else { 0.0 }]);
        restored?;
        if let Some(q) = ok.iter().position(|&x| x == 0.0) {
            return Err(StateError::Mismatch {
                what: "checkpoint of another rank",
                saved: format!("rank {q}'s could not be restored"),
                this: format!("rank {}'s was", self.layout.rank),
            });
        }
        self.refresh(comm)
            .map_err(|what| StateError::NotFinite { what })
    }
}

impl SlabLes {
    /// [`LesFlow::add_to_mean_wind`] on this rank's levels (its halo planes
    /// too, which hold the same heights as their owners), with every rank of
    /// `comm` together: the change is a function of height, so each level
    /// gets what the whole flow's would; the rates are then reduced again.
    /// Every rank returns the same verdict.
    pub fn add_to_mean_wind(
        &mut self,
        comm: &dyn Comm,
        change: impl Fn(f64) -> f64,
    ) -> Result<(), super::StartError> {
        let mine = self.flow.add_to_mean_wind(change);
        let ok = comm.all_gather(&[if mine.is_ok() { 1.0 } else { 0.0 }]);
        mine?;
        if let Some(q) = ok.iter().position(|&x| x == 0.0) {
            return Err(super::StartError::NotFinite {
                what: "the primed velocity field",
                detail: format!("on rank {q}'s slab"),
            });
        }
        self.refresh(comm)
            .map_err(|detail| super::StartError::NotFinite {
                what: "the primed velocity field",
                detail,
            })
    }
}

/// One rank's slab of the LES as a [`Flow`], for the grain engine and the
/// driver to run on (docs/distributed.md, "The run loop over ranks"): its
/// parcels are the ones at heights the slab owns ([`Flow::owned_heights`]),
/// which sample its fields and spread their forces through it; the flow's
/// step, the force spreading and the reductions ([`Flow::ranks`]) are
/// collective, so every rank of the communicator calls them together. The
/// bed (the wall model's u*,s, entrainment, impacts) is the lowest rank's.
pub struct RankLes<'c> {
    slab: SlabLes,
    comm: crate::comm::RankEndpoint<'c>,
    /// Set when the ranks share the advance of the bed rank's parcels.
    share: Option<BedShare>,
}

/// The lowest rank's sampled air on another rank, for advancing a share of
/// the lowest rank's parcels there (`grains::share`): that rank's slab grid,
/// the physical velocities of its lowest levels and its wall model's
/// filtered velocities at z₁, refreshed before every grain step. Sampled
/// through the same code ([`super::coupling::AirView`]) on the same values
/// as the lowest rank samples its own, so bit for bit.
struct BedAir {
    grid: Grid,
    up: Vec<f64>,
    vp: Vec<f64>,
    wp: Vec<f64>,
    wall: super::wall::Wall,
    /// Planes of `up`, `vp`, `wp` that hold the lowest rank's values now.
    levels: usize,
    /// The height up to which they serve [m].
    top: f64,
}

/// What a rank needs to share the bed rank's parcels: the copy of its air
/// (`None` on the bed rank itself) and a buffer for the exchange.
struct BedShare {
    air: Option<BedAir>,
    buffer: Vec<f64>,
    counts: [Vec<usize>; 2],
}

/// The rank that holds the bed in a z-slab split.
const BED_RANK: usize = 0;

impl<'c> RankLes<'c> {
    /// `slab`, stepped with the other ranks of `comm` (this rank's endpoint,
    /// used from this thread only).
    pub fn new(slab: SlabLes, comm: &'c dyn Comm) -> RankLes<'c> {
        RankLes {
            slab,
            comm: crate::comm::RankEndpoint::new(comm),
            share: None,
        }
    }

    /// This rank's flow, with the ranks sharing the advance of the bed
    /// rank's parcels ([`Flow::shares_bed_parcels`]): each rank but the bed
    /// rank keeps a copy of the bed rank's sampled air (levels of `whole`
    /// split by `slabs`, whose lowest slab is the bed rank's).
    pub fn sharing_bed_parcels(mut self, whole: &LesFlow, slabs: &Slabs) -> RankLes<'c> {
        let size = slabs.ranks();
        let air = (self.slab.layout.rank != BED_RANK).then(|| {
            let g = &whole.grid;
            let end = slabs.levels_of(BED_RANK).end;
            let grid = g.levels(0, end + (g.nz - end).min(HALO));
            let n = grid.nz * grid.plane();
            BedAir {
                up: vec![0.0; n],
                vp: vec![0.0; n],
                wp: vec![0.0; n],
                wall: whole.wall.clone(),
                grid,
                levels: 0,
                top: f64::NEG_INFINITY,
            }
        });
        self.share = Some(BedShare {
            air,
            buffer: Vec::new(),
            counts: [vec![0; size], vec![0; size]],
        });
        self
    }

    /// The slab this rank steps.
    pub fn slab(&self) -> &SlabLes {
        &self.slab
    }

    /// [`SlabLes::add_to_mean_wind`] with this flow's ranks.
    pub fn add_to_mean_wind(
        &mut self,
        change: impl Fn(f64) -> f64,
    ) -> Result<(), super::StartError> {
        let comm = self.comm.get();
        self.slab.add_to_mean_wind(comm, change)
    }
}

impl Flow for RankLes<'_> {
    fn domain(&self) -> crate::flow::Domain {
        let g = &self.slab.whole;
        crate::flow::Domain {
            lx: g.lx,
            ly: g.ly,
            lz: g.lz,
        }
    }

    fn sample_velocity(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        self.slab.sample_velocity([x, y, z], [u, v, w]);
    }

    fn bed_patches(&self) -> crate::flow::BedPatches {
        crate::flow::BedPatches {
            nx: self.slab.whole.nx,
            ny: self.slab.whole.ny,
        }
    }

    /// The wall model's u*,s of each patch: the lowest rank's (the others'
    /// first plane is not the bed; they never entrain).
    fn surface_friction_velocity(&self, out: &mut [f64]) {
        self.slab.flow.surface_friction_velocity(out);
    }

    fn mean_surface_friction_velocity(&self) -> f64 {
        self.slab.mean_surface_friction_velocity()
    }

    fn local_friction_velocity(&self, z: f64) -> f64 {
        self.slab.flow.local_friction_velocity(z)
    }

    fn mean_wind(&self, z: &[f64], out: &mut [f64]) {
        self.slab.flow.mean_wind(z, out);
    }

    fn add_particle_forces(
        &mut self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        fx: &[f64],
        fy: &[f64],
        fz: &[f64],
    ) {
        let comm = self.comm.get();
        self.slab.add_particle_forces(comm, [x, y, z], [fx, fy, fz]);
    }

    /// The force of this rank's parcels spread since the last step [N].
    fn particle_force_total(&self) -> [f64; 3] {
        self.slab.particle_force_total()
    }

    fn max_stable_dt(&self) -> f64 {
        self.slab.max_stable_dt()
    }

    fn step(&mut self, dt: f64) -> Result<(), FlowError> {
        let comm = self.comm.get();
        self.slab.step(comm, dt)
    }

    fn model_name(&self) -> &'static str {
        "les"
    }

    fn two_way(&self) -> bool {
        true
    }

    fn needs_grain_turbulence_model(&self) -> bool {
        self.slab.flow.needs_grain_turbulence_model()
    }

    /// The spread of the velocity this rank's parcels sample: its slab's
    /// levels, halo planes included, hold every plane they read.
    fn resolved_velocity_sd(&self, z: f64) -> Option<[f64; 3]> {
        self.slab.flow.resolved_velocity_sd(z)
    }

    fn resolved_stress_share(&self, z: f64) -> Option<f64> {
        self.slab.flow.resolved_stress_share(z)
    }

    /// The whole LES's profile on every rank. Collective: the driver asks
    /// for it once, at the end, on every rank.
    fn flow_profile(&self) -> Option<crate::flow::FlowProfile> {
        Some(self.slab.flow_profile(self.comm.get()))
    }

    /// The whole field on the lowest rank, `None` on the others.
    /// Collective: snapshots are taken at the same step on every rank.
    fn velocity_field(&self) -> Option<crate::flow::VelocityField> {
        self.slab.gather_velocity_field(self.comm.get())
    }

    fn save_state(&self) -> Vec<u8> {
        self.slab.save_state()
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let comm = self.comm.get();
        self.slab.restore_state(comm, bytes)
    }

    fn ranks(&self) -> Option<&dyn Comm> {
        Some(self.comm.get())
    }

    fn shares_bed_parcels(&self) -> bool {
        self.share.is_some() && self.slab.layout.ranks > 1
    }

    /// The bed rank sends its velocity planes that sampling at heights up
    /// to `top` reads, and its wall model's filtered velocities, to every
    /// other rank (one all-to-all; the count first, so that every rank
    /// knows the size).
    fn share_bed_air(&mut self, top: f64) {
        let Some(share) = &mut self.share else {
            return;
        };
        let comm = self.comm.get();
        let (rank, size) = (comm.rank(), comm.size());
        let pp = self.slab.whole.plane();
        let mine = if rank == BED_RANK {
            [self.slab.flow.planes_sampled_up_to(top) as f64, top]
        } else {
            [0.0; 2]
        };
        let told = comm.all_gather(&mine);
        let (levels, top) = (told[2 * BED_RANK] as usize, told[2 * BED_RANK + 1]);
        let m = if levels == 0 {
            0
        } else {
            (3 * levels + 2) * pp
        };
        let [send_counts, recv_counts] = &mut share.counts;
        send_counts.fill(0);
        recv_counts.fill(0);
        let flow = &self.slab.flow;
        if rank == BED_RANK {
            share.buffer.clear();
            for q in (0..size).filter(|&q| q != BED_RANK) {
                send_counts[q] = m;
                if m > 0 {
                    for f in [&flow.up, &flow.vp, &flow.wp] {
                        share.buffer.extend_from_slice(&f[..levels * pp]);
                    }
                    share.buffer.extend_from_slice(&flow.wall.uf);
                    share.buffer.extend_from_slice(&flow.wall.vf);
                }
            }
            comm.all_to_all_v(&share.buffer, send_counts, &mut [], recv_counts);
        } else {
            recv_counts[BED_RANK] = m;
            share.buffer.resize(m, 0.0);
            comm.all_to_all_v(&[], send_counts, &mut share.buffer, recv_counts);
            let air = share
                .air
                .as_mut()
                .expect("a copy of the bed's air off the bed rank");
            if m > 0 {
                let mut from = share.buffer.chunks_exact(levels * pp);
                for f in [&mut air.up, &mut air.vp, &mut air.wp] {
                    f[..levels * pp].copy_from_slice(from.next().expect("three fields"));
                }
                let wall = &share.buffer[3 * levels * pp..];
                air.wall.uf.copy_from_slice(&wall[..pp]);
                air.wall.vf.copy_from_slice(&wall[pp..2 * pp]);
            }
            air.levels = levels;
            air.top = top;
        }
    }

    fn sample_bed_air(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        match self.share.as_ref().and_then(|s| s.air.as_ref()) {
            Some(air) => {
                debug_assert!(
                    air.levels > 0 && z.iter().all(|&h| h <= air.top || h.is_nan()),
                    "a borrowed parcel above the bed air shared"
                );
                let view = super::coupling::AirView {
                    grid: &air.grid,
                    up: &air.up,
                    vp: &air.vp,
                    wp: &air.wp,
                    wall: &air.wall,
                    // Only one process samples the mean air (run_scene_on_ranks).
                    mean_air: None,
                };
                view.sample([x, y, z], [u, v, w]);
            }
            None => self.sample_velocity(x, y, z, u, v, w),
        }
    }

    fn owned_heights(&self) -> [f64; 2] {
        self.slab.owned_heights()
    }
}
