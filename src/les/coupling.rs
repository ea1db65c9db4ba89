//! The LES behind [`Flow`]: the velocity sampled at the parcels (trilinear,
//! the log law below the first level), the parcels' forces spread onto the
//! staggered grid, the surface friction velocity of the wall model.

use super::grid::Grid;
use super::LesFlow;
use crate::flow::{BedPatches, Domain, Flow, FlowError};
use crate::numerics::FixedSum;
use std::ops::Range;

/// What sampling the air at the parcels reads: the grid, the physical
/// velocities of its levels and the wall model's filtered velocities at z₁
/// (docs/model.md §5.8). The LES samples through it, and so does another
/// rank's copy of the lowest rank's air (`slab_flow::BedAir`, which lets
/// other ranks advance the bed rank's parcels): the same code on the same
/// values, so the same bits.
pub(crate) struct AirView<'a> {
    pub grid: &'a Grid,
    pub up: &'a [f64],
    pub vp: &'a [f64],
    pub wp: &'a [f64],
    pub wall: &'a super::wall::Wall,
    /// With `les.grain_air = "mean"`: the plane-mean u and v of each centre
    /// level, which the grains then sample instead of the resolved field, as
    /// [`Flow::mean_wind`] gives it (w: 0, its plane mean on every face).
    pub mean_air: Option<[&'a [f64]; 2]>,
}

impl AirView<'_> {
    fn bilinear(&self, f: &[f64], k: usize, c: &Corner) -> f64 {
        let (nx, pp) = (self.grid.nx, self.grid.plane());
        let b = k * pp;
        (1.0 - c.ty) * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j0] + c.tx * f[b + c.i1 + nx * c.j0])
            + c.ty * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j1] + c.tx * f[b + c.i1 + nx * c.j1])
    }

    fn sample_point(&self, x: f64, y: f64, z: f64) -> [f64; 3] {
        let g = self.grid;
        if let Some([um, vm]) = self.mean_air {
            // The resolved field's vertical interpolation on the plane means
            // (below z₁ the log law from the first level's mean, which the
            // wall model's filter keeps).
            if z < g.z_c[0] {
                let f = self.wall.log_factor(z);
                return [um[0] * f, vm[0] * f, 0.0];
            }
            let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z);
            return [
                (1.0 - t) * um[k0] + t * um[k1],
                (1.0 - t) * vm[k0] + t * vm[k1],
                0.0,
            ];
        }
        let c = Corner::new(g, x, y);
        let (u, v) = if z < g.z_c[0] {
            let f = self.wall.log_factor(z);
            (
                self.bilinear(&self.wall.uf, 0, &c) * f,
                self.bilinear(&self.wall.vf, 0, &c) * f,
            )
        } else {
            let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z);
            (
                (1.0 - t) * self.bilinear(self.up, k0, &c) + t * self.bilinear(self.up, k1, &c),
                (1.0 - t) * self.bilinear(self.vp, k0, &c) + t * self.bilinear(self.vp, k1, &c),
            )
        };
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_w, z.clamp(0.0, g.lz));
        let wat = |k: usize| {
            if k >= g.nz {
                0.0
            } else {
                self.bilinear(self.wp, k, &c)
            }
        };
        let w = (1.0 - t) * wat(k0) + t * wat(k1);
        [u, v, w]
    }

    /// The air velocity at the points (x, y, z) into (u, v, w).
    pub fn sample(&self, [x, y, z]: [&[f64]; 3], [u, v, w]: [&mut [f64]; 3]) {
        for i in 0..x.len() {
            let s = self.sample_point(x[i], y[i], z[i]);
            u[i] = s[0];
            v[i] = s[1];
            w[i] = s[2];
        }
    }
}

impl LesFlow {
    /// How many planes (from the lowest) of the physical velocities sampling
    /// reads at heights up to `top` [m]: the bracketing levels of
    /// [`AirView::sample_point`] for u, v (centres) and w (faces); 0 for
    /// `top` = −∞ or NaN (no point).
    pub(crate) fn planes_sampled_up_to(&self, top: f64) -> usize {
        if top.is_nan() || top == f64::NEG_INFINITY {
            return 0;
        }
        let g = &self.grid;
        let centres = g.z_c.partition_point(|&h| h <= top).min(g.nz - 1) + 1;
        let faces = g.z_w.partition_point(|&h| h <= top).min(g.nz - 1) + 1;
        centres.max(faces)
    }

    /// This flow's air as the parcels sample it.
    pub(crate) fn air(&self) -> AirView<'_> {
        AirView {
            grid: &self.grid,
            up: &self.up,
            vp: &self.vp,
            wp: &self.wp,
            wall: &self.wall,
            mean_air: self
                .cfg
                .grains_see_mean_air
                .then_some([&self.umean[..], &self.vmean[..]]),
        }
    }
}

/// Horizontal interpolation corners of a point (nodes at cell centres).
struct Corner {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
    tx: f64,
    ty: f64,
}

impl Corner {
    #[inline]
    fn new(g: &Grid, x: f64, y: f64) -> Corner {
        let (i0, i1, tx) = Grid::locate_periodic(x, g.dx, g.nx);
        let (j0, j1, ty) = Grid::locate_periodic(y, g.dy, g.ny);
        Corner {
            i0,
            i1,
            j0,
            j1,
            tx,
            ty,
        }
    }
}

impl LesFlow {
    /// A quantity given at the faces (`at(k)`, face 0 the bed) at height `z`:
    /// linear between the two faces around it, clamped near the bed as the
    /// grains' sampling is.
    fn between_faces(&self, z: f64, at: impl Fn(usize) -> f64) -> f64 {
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&self.grid.z_w, z);
        (1.0 - t) * at(k0) + t * at(k1)
    }
}

impl Flow for LesFlow {
    fn domain(&self) -> Domain {
        Domain {
            lx: self.grid.lx,
            ly: self.grid.ly,
            lz: self.grid.lz,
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
        self.air().sample([x, y, z], [u, v, w]);
    }

    fn bed_patches(&self) -> BedPatches {
        BedPatches {
            nx: self.grid.nx,
            ny: self.grid.ny,
        }
    }

    fn surface_friction_velocity(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.wall.ustar);
    }

    fn mean_surface_friction_velocity(&self) -> f64 {
        self.mean_ustar
    }

    fn local_friction_velocity(&self, z: f64) -> f64 {
        // The grains ask, nearly all of them below the first faces.
        self.between_faces(z, |k| {
            let (r, s) = (self.stress.resolved[k], self.stress.sgs[k]);
            ((r[0] + s[0]).powi(2) + (r[1] + s[1]).powi(2))
                .sqrt()
                .sqrt()
        })
    }

    fn mean_wind(&self, z: &[f64], out: &mut [f64]) {
        let g = &self.grid;
        for (o, &zi) in out.iter_mut().zip(z) {
            *o = if zi < g.z_c[0] {
                self.umean[0] * self.wall.log_factor(zi)
            } else {
                let (k0, k1, t) = Grid::locate_clamped(&g.z_c, zi);
                (1.0 - t) * self.umean[k0] + t * self.umean[k1]
            };
        }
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
        let (g, rho) = (&self.grid, self.cfg.density);
        let (src, pending) = (&mut self.src, &mut self.pending);
        let any = if self.cfg.exact_force_sums {
            let sums = self
                .force_sums
                .get_or_insert_with(|| ForceSums::new(g, 0, g.nz));
            let any = sums.spread_parallel(g, rho, pending, [x, y, z], [fx, fy, fz]);
            sums.settle(0..g.nz, src);
            any
        } else {
            spread_forces(g, rho, 0, src, pending, [x, y, z], [fx, fy, fz])
        };
        self.has_src |= any;
    }

    fn particle_force_total(&self) -> [f64; 3] {
        self.pending
    }

    fn max_stable_dt(&self) -> f64 {
        let adv = if self.rate > 0.0 {
            self.cfg.cfl / self.rate
        } else {
            f64::INFINITY
        };
        let visc = if self.visc_rate > 0.0 {
            self.cfg.diffusion_number / self.visc_rate
        } else {
            f64::INFINITY
        };
        adv.min(visc)
    }

    fn step(&mut self, dt: f64) -> Result<(), FlowError> {
        self.time_step(dt)
    }

    fn model_name(&self) -> &'static str {
        "les"
    }

    fn two_way(&self) -> bool {
        true
    }

    fn needs_grain_turbulence_model(&self) -> bool {
        self.cfg.grain_subgrid_turbulence
    }

    fn resolved_velocity_sd(&self, z: f64) -> Option<[f64; 3]> {
        // Grains that sample the mean air see no resolved spread.
        self.seen.as_ref().map(|seen| {
            if self.cfg.grains_see_mean_air {
                [0.0; 3]
            } else {
                seen.sd_at(&self.grid, &self.wall, z)
            }
        })
    }

    fn resolved_stress_share(&self, z: f64) -> Option<f64> {
        if self.seen.is_none() || self.cfg.grains_see_mean_air || !self.cfg.subgrid_split_by_flux {
            return None;
        }
        // The share at each face, the resolved stress along the total over
        // the total, interpolated linearly between the faces around z. Face 0
        // is the bed, whose stress is the wall model's alone: below the first
        // face the grains sample w as t times its value there, so their
        // resolved flux, and its share, grows as t (not as the ratio of
        // interpolated stresses, which the small wall stress at the bed
        // would make rise several times faster).
        Some(self.between_faces(z, |k| {
            let (r, s) = (self.stress.resolved[k], self.stress.sgs[k]);
            let total = [r[0] + s[0], r[1] + s[1]];
            let squared = total[0] * total[0] + total[1] * total[1];
            if squared > 0.0 {
                ((r[0] * total[0] + r[1] * total[1]) / squared).clamp(0.0, 1.0)
            } else {
                0.0
            }
        }))
    }

    fn flow_profile(&self) -> Option<crate::flow::FlowProfile> {
        Some(self.stress_and_closure_profile())
    }

    /// The physical velocities the grains sample (those of the last step).
    fn velocity_field(&self) -> Option<crate::flow::VelocityField> {
        let g = &self.grid;
        Some(crate::flow::VelocityField {
            x: (0..g.nx).map(|i| (i as f64 + 0.5) * g.dx).collect(),
            y: (0..g.ny).map(|j| (j as f64 + 0.5) * g.dy).collect(),
            z_centre: g.z_c.clone(),
            z_face: g.z_w[..g.nz].to_vec(),
            u: self.up.clone(),
            v: self.vp.clone(),
            w: self.wp.clone(),
        })
    }

    fn save_state(&self) -> Vec<u8> {
        LesFlow::save_state(self)
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), crate::flow::StateError> {
        LesFlow::restore_state(self, bytes)
    }
}

/// Spread parcel forces onto the staggered nodes with trilinear weights, as
/// momentum sources per unit mass (F w / (ρ V) of each node's cell), summed
/// in floating point in the parcels' order (`les.force_sums = "float"`; the
/// exact sums are [`ForceSums`]), and add each force to `pending`; parcels
/// at non-finite positions are skipped.
/// `src` holds levels `first..` of the source in the LES's layout (level k,
/// component c, plane index p at ((k − first)·3 + c)·pp + p): all of them
/// for one rank, or a slab with one plane of halo each way
/// ([`super::slab::SlabForces`]). Returns whether any parcel was spread.
pub(super) fn spread_forces(
    g: &Grid,
    rho: f64,
    first: usize,
    src: &mut [f64],
    pending: &mut [f64; 3],
    position: [&[f64]; 3],
    force: [&[f64]; 3],
) -> bool {
    let [fx, fy, fz] = force;
    for_each_term(
        g,
        rho,
        first,
        position,
        force,
        |i, v| src[i] += v,
        |n, _| {
            pending[0] += fx[n];
            pending[1] += fy[n];
            pending[2] += fz[n];
        },
    )
}

/// The terms of spreading parcel forces onto the staggered nodes with
/// trilinear weights, as momentum sources per unit mass (F w / (ρ V) of each
/// node's cell): `term(i, value)` for each, where `i` indexes the source's
/// layout from level `first` (level k, component c, plane index p at
/// ((k − first)·3 + c)·pp + p), and then `parcel(n, levels)` with the levels
/// parcel `n` reached. Parcels at non-finite positions are skipped. Returns
/// whether any parcel was spread. The one definition of the weights, for
/// the float sums and the exact ones.
#[inline(always)]
fn for_each_term(
    g: &Grid,
    rho: f64,
    first: usize,
    [x, y, z]: [&[f64]; 3],
    [fx, fy, fz]: [&[f64]; 3],
    mut term: impl FnMut(usize, f64),
    mut parcel: impl FnMut(usize, Range<usize>),
) -> bool {
    let (nx, nz, pp) = (g.nx, g.nz, g.plane());
    let at = |k: usize, c: usize, p: usize| ((k - first) * 3 + c) * pp + p;
    let mut any = false;
    for n in 0..x.len() {
        if !(x[n].is_finite() && y[n].is_finite() && z[n].is_finite()) {
            continue;
        }
        let c = Corner::new(g, x[n], y[n]);
        let corners = [
            (c.i0 + nx * c.j0, (1.0 - c.tx) * (1.0 - c.ty)),
            (c.i1 + nx * c.j0, c.tx * (1.0 - c.ty)),
            (c.i0 + nx * c.j1, (1.0 - c.tx) * c.ty),
            (c.i1 + nx * c.j1, c.tx * c.ty),
        ];
        let (mut lowest, mut highest) = (usize::MAX, 0);
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z[n]);
        for (k, wz) in [(k0, 1.0 - t), (k1, t)] {
            if wz == 0.0 {
                continue;
            }
            (lowest, highest) = (lowest.min(k), highest.max(k));
            let s = wz / (rho * g.volume_uvp(k));
            for &(p, wh) in &corners {
                term(at(k, 0, p), fx[n] * wh * s);
                term(at(k, 1, p), fy[n] * wh * s);
            }
        }
        // w: the interior faces 1..nz−1 (bed and top faces are fixed)
        let (a0, a1, t) = Grid::locate_clamped_near_bed(&g.z_w[1..nz], z[n]);
        for (k, wz) in [(a0 + 1, 1.0 - t), (a1 + 1, t)] {
            if wz == 0.0 {
                continue;
            }
            (lowest, highest) = (lowest.min(k), highest.max(k));
            let s = wz / (rho * g.volume_w(k));
            for &(p, wh) in &corners {
                term(at(k, 2, p), fz[n] * wh * s);
            }
        }
        parcel(n, lowest..highest + 1);
        any = true;
    }
    any
}

/// Grain forces spread onto the staggered nodes as exact fixed-point sums
/// ([`FixedSum`]), so that a node's total does not depend on the order in
/// which parcels reach it: the same on any number of ranks or threads,
/// whichever of them holds a parcel. Levels `first..first + levels` of the
/// source are held, in the LES's layout (level k, component c, plane index
/// p at ((k − first)·3 + c)·pp + p): all of them for one rank, or a slab
/// with one plane of halo each way ([`super::slab::SlabForces`]).
pub(super) struct ForceSums {
    first: usize,
    plane: usize,
    sums: Vec<i128>,
    /// Levels touched since the last [`ForceSums::settle`], absolute.
    touched: Option<Range<usize>>,
    /// Whether a term was not finite or too large
    /// ([`crate::numerics::FIXED_TERM_LIMIT`]).
    poisoned: bool,
    /// Each thread's sums in [`ForceSums::spread_parallel`], over the levels
    /// the parcels reach (kept between calls, so no spread allocates once
    /// they are large enough).
    blocks: Vec<ForceSums>,
    /// As a block of [`ForceSums::spread_parallel`]: whether it spread any
    /// parcel, and the exact total of its forces.
    block_result: (bool, [FixedSum; 3]),
}

/// Parcels below which [`ForceSums::spread_parallel`] spreads on one thread.
const PARALLEL_SPREAD_MIN: usize = 4096;

impl ForceSums {
    pub(super) fn new(g: &Grid, first: usize, levels: usize) -> ForceSums {
        ForceSums {
            first,
            plane: 3 * g.plane(),
            sums: vec![0; levels * 3 * g.plane()],
            touched: None,
            poisoned: false,
            blocks: Vec::new(),
            block_result: (false, [FixedSum::default(); 3]),
        }
    }

    /// Hold levels `first..first + levels` instead, all sums zero (reusing
    /// the storage).
    fn reset_to(&mut self, first: usize, levels: usize) {
        self.first = first;
        self.sums.clear();
        self.sums.resize(levels * self.plane, 0);
        self.touched = None;
        self.poisoned = false;
    }

    /// [`ForceSums::spread`] on every thread of the pool: the parcels in
    /// one block per thread, each into its own sums over the levels the
    /// parcels reach, then those added here. The sums are exact, so the
    /// result is the same bits as on one thread.
    pub(super) fn spread_parallel(
        &mut self,
        g: &Grid,
        rho: f64,
        pending: &mut [f64; 3],
        position: [&[f64]; 3],
        force: [&[f64]; 3],
    ) -> bool {
        use rayon::prelude::*;
        let n = position[0].len();
        let threads = rayon::current_num_threads();
        if threads < 2 || n < PARALLEL_SPREAD_MIN {
            return self.spread(g, rho, pending, position, force);
        }
        // The levels any parcel's weights can reach.
        let (zmin, zmax) = position[2]
            .iter()
            .filter(|z| z.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                (a.min(z), b.max(z))
            });
        if zmin > zmax {
            return false;
        }
        let faces = &g.z_w[1..g.nz];
        let lo = Grid::locate_clamped(&g.z_c, zmin)
            .0
            .min(Grid::locate_clamped(faces, zmin).0 + 1);
        let hi = Grid::locate_clamped(&g.z_c, zmax)
            .1
            .max(Grid::locate_clamped(faces, zmax).1 + 1);
        let levels = hi + 1 - lo;
        let block = n.div_ceil(threads);
        let mut blocks = std::mem::take(&mut self.blocks);
        while blocks.len() < threads {
            blocks.push(ForceSums::new(g, lo, 0));
        }
        blocks[..threads]
            .par_iter_mut()
            .enumerate()
            .for_each(|(b, sums)| {
                let r = (b * block).min(n)..((b + 1) * block).min(n);
                let [x, y, z] = position;
                let [fx, fy, fz] = force;
                sums.reset_to(lo, levels);
                sums.block_result = sums.spread_into(
                    g,
                    rho,
                    [&x[r.clone()], &y[r.clone()], &z[r.clone()]],
                    [&fx[r.clone()], &fy[r.clone()], &fz[r]],
                );
            });
        let mut any = false;
        let mut total = [FixedSum::default(); 3];
        for sums in &blocks[..threads] {
            if let Some(t) = sums.touched.clone() {
                for k in t {
                    self.add_level(k, sums.level(k));
                }
            }
            if sums.poisoned {
                self.poisoned = true;
            }
            let (spread, part) = sums.block_result;
            any |= spread;
            // The blocks' totals are exact sums too: the same on any thread count.
            for (t, p) in total.iter_mut().zip(&part) {
                t.add_term(p.0);
            }
        }
        for (p, t) in pending.iter_mut().zip(&total) {
            *p += t.value();
        }
        self.blocks = blocks;
        any
    }

    /// Spread parcel forces with trilinear weights, as momentum sources per
    /// unit mass (F w / (ρ V) of each node's cell), and add their total
    /// (an exact sum) to `pending`; parcels at non-finite positions are
    /// skipped. Returns whether any parcel was spread.
    pub(super) fn spread(
        &mut self,
        g: &Grid,
        rho: f64,
        pending: &mut [f64; 3],
        position: [&[f64]; 3],
        force: [&[f64]; 3],
    ) -> bool {
        let (any, total) = self.spread_into(g, rho, position, force);
        for (p, t) in pending.iter_mut().zip(&total) {
            *p += t.value();
        }
        any
    }

    /// [`ForceSums::spread`], returning whether any parcel was spread and
    /// the exact total of the forces.
    fn spread_into(
        &mut self,
        g: &Grid,
        rho: f64,
        position: [&[f64]; 3],
        force: [&[f64]; 3],
    ) -> (bool, [FixedSum; 3]) {
        let [fx, fy, fz] = force;
        let mut total = [FixedSum::default(); 3];
        let sums = &mut self.sums;
        let mut bad = false;
        let mut reached: Option<Range<usize>> = None;
        let any = for_each_term(
            g,
            rho,
            self.first,
            position,
            force,
            |i, v| {
                let (t, out_of_range) = FixedSum::term_or_zero(v);
                bad |= out_of_range;
                sums[i] = sums[i].wrapping_add(t);
            },
            |n, levels| {
                total[0].add(fx[n]);
                total[1].add(fy[n]);
                total[2].add(fz[n]);
                reached = Some(match reached.take() {
                    Some(r) => r.start.min(levels.start)..r.end.max(levels.end),
                    None => levels,
                });
            },
        );
        if let Some(now) = reached {
            self.touched = Some(match self.touched.take() {
                Some(r) => r.start.min(now.start)..r.end.max(now.end),
                None => now,
            });
        }
        if bad {
            // Every node this spread reached may hold a bad term: mark them
            // all, so that the settled source is NaN there and the step
            // stops with a diagnosis.
            self.poisoned = true;
        }
        (any, total)
    }

    /// The sums of level `k` (three components), as held.
    pub(super) fn level(&self, k: usize) -> &[i128] {
        let b = (k - self.first) * self.plane;
        &self.sums[b..b + self.plane]
    }

    /// Add another holder's sums of level `k` (a neighbour's halo plane).
    pub(super) fn add_level(&mut self, k: usize, other: &[i128]) {
        let b = (k - self.first) * self.plane;
        for (s, o) in self.sums[b..b + self.plane].iter_mut().zip(other) {
            let mut f = FixedSum(*s);
            f.add_term(*o);
            *s = f.0;
        }
        self.touched = Some(match self.touched.take() {
            Some(r) => r.start.min(k)..r.end.max(k + 1),
            None => k..k + 1,
        });
    }

    /// Whether a term since the last settle was bad.
    pub(super) fn poisoned(&self) -> bool {
        self.poisoned
    }

    /// Mark the sums as holding a bad term (a neighbour's was).
    pub(super) fn poison(&mut self) {
        self.poisoned = true;
    }

    /// Add the sums of levels `levels` (absolute) to `src`, which holds
    /// levels from `levels.start` on in the same layout, and clear every
    /// held sum. NaN where the sums were poisoned.
    pub(super) fn settle(&mut self, levels: Range<usize>, src: &mut [f64]) {
        if let Some(t) = self.touched.take() {
            let on = t.start.max(levels.start)..t.end.min(levels.end);
            for k in on {
                let b = (k - self.first) * self.plane;
                let o = (k - levels.start) * self.plane;
                for (d, s) in src[o..o + self.plane]
                    .iter_mut()
                    .zip(&self.sums[b..b + self.plane])
                {
                    *d += if self.poisoned {
                        f64::NAN
                    } else {
                        FixedSum(*s).value()
                    };
                }
            }
            let held = t.start.max(self.first)..t.end;
            self.sums[(held.start - self.first) * self.plane..(held.end - self.first) * self.plane]
                .fill(0);
        }
        self.poisoned = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parcels spread over the lowest levels and a few aloft, some exactly
    /// on the nodes, with forces of both signs.
    fn parcels(g: &Grid, n: usize) -> ([Vec<f64>; 3], [Vec<f64>; 3]) {
        let mut rnd = crate::numerics::lcg_uniform(91u64);
        let mut z: Vec<f64> = (0..n)
            .map(|i| {
                if i % 50 == 0 {
                    g.lz * rnd()
                } else {
                    0.1 * rnd() - 0.005
                }
            })
            .collect();
        z[..g.nz].copy_from_slice(&g.z_c);
        let x = (0..n).map(|_| g.lx * rnd()).collect();
        let y = (0..n).map(|_| g.ly * rnd()).collect();
        let mut f = || (0..n).map(|_| 1e-5 * (rnd() - 0.5)).collect::<Vec<f64>>();
        ([x, y, z], [f(), f(), f()])
    }

    #[test]
    fn exact_sums_spread_on_many_threads_are_the_bits_of_one_thread() {
        let g = Grid::new(16, 8, 24, 1.6, 0.8, 1.0, 1.5);
        let (p, f) = parcels(&g, 3 * PARALLEL_SPREAD_MIN);
        let spread_on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut sums = ForceSums::new(&g, 0, g.nz);
                let mut src = vec![0.0; g.nz * 3 * g.plane()];
                let mut pending = [0.0; 3];
                // Twice, so the second call reuses the blocks.
                for _ in 0..2 {
                    sums.spread_parallel(
                        &g,
                        1.3,
                        &mut pending,
                        [&p[0], &p[1], &p[2]],
                        [&f[0], &f[1], &f[2]],
                    );
                    sums.settle(0..g.nz, &mut src);
                }
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                (bits(&src), bits(&pending))
            })
        };
        let one = spread_on(1);
        assert!(one.0.iter().any(|&b| b != 0), "something was spread");
        for threads in [2, 3, 7] {
            assert_eq!(spread_on(threads), one, "{threads} threads");
        }
        // And against the float spreading: the same source to round-off,
        // the same total force.
        let mut float = vec![0.0; g.nz * 3 * g.plane()];
        let mut pending = [0.0; 3];
        for _ in 0..2 {
            spread_forces(
                &g,
                1.3,
                0,
                &mut float,
                &mut pending,
                [&p[0], &p[1], &p[2]],
                [&f[0], &f[1], &f[2]],
            );
        }
        let scale = float.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in one.0.iter().zip(&float) {
            assert!((f64::from_bits(*a) - b).abs() <= 1e-14 * scale);
        }
        for ((a, b), fc) in one.1.iter().zip(&pending).zip(&f) {
            let size: f64 = fc.iter().map(|x| 2.0 * x.abs()).sum();
            assert!((f64::from_bits(*a) - b).abs() <= 1e-15 * size);
        }
    }
}
