//! The z-slab decomposition of the LES (docs/distributed.md): each rank owns
//! a contiguous range of z levels with whole x–y planes, so every plane FFT
//! stays local, and the pressure solve, which needs every level of a mode,
//! moves its right-hand side to mode slabs (each rank a range of
//! x-wavenumber columns, all levels) by one all-to-all and φ back by another.
//! Vertical neighbours are one plane of halo.
//!
//! The distributed projection does, element for element, the arithmetic of
//! the serial [`Pressure::project`] (the same per-level kernels and the same
//! per-column Thomas sweeps), so its result is bit for bit the serial one on
//! any rank count and any transport (the tests compare them).

use super::grid::Grid;
use super::pressure::{correct_levels, divergence_levels, Pressure};
use crate::comm::{as_reals, as_reals_mut, Comm};
use rustfft::num_complex::Complex64;
use std::ops::Range;
use thiserror::Error;

/// A rank count the grid cannot be split into.
#[derive(Debug, Error, PartialEq)]
pub enum SlabError {
    #[error("{ranks} ranks cannot share the grid's {nz} z levels: each rank needs at least {MIN_LEVELS} (at most {max} ranks for nz = {nz}), or use more levels")]
    TooFewLevels { ranks: usize, nz: usize, max: usize },
    #[error("{ranks} ranks cannot share the {columns} x-wavenumber columns (nx/2 + 1) of the pressure solve: at most {columns} ranks for nx = {nx}")]
    TooFewColumns {
        ranks: usize,
        columns: usize,
        nx: usize,
    },
    #[error("the rank count must be at least 1")]
    NoRanks,
}

/// Fewest z levels a rank may own: one plane of halo each way must come from
/// a neighbour, never from the rank's own edge.
pub const MIN_LEVELS: usize = 2;

/// How the grid is shared: rank r owns levels `levels[r]..levels[r + 1]` in
/// the slab layout and x-wavenumber columns `columns[r]..columns[r + 1]` in
/// the mode layout of the pressure solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Slabs {
    pub levels: Vec<usize>,
    pub columns: Vec<usize>,
}

/// `n` items in `parts` contiguous ranges differing by at most one, the
/// larger ones first: the bounds, `parts + 1` values from 0 to n.
fn even_bounds(n: usize, parts: usize) -> Vec<usize> {
    (0..=parts)
        .map(|r| r * (n / parts) + r.min(n % parts))
        .collect()
}

impl Slabs {
    /// Levels and columns split as evenly as possible among `ranks`.
    pub fn even(g: &Grid, ranks: usize) -> Result<Slabs, SlabError> {
        if ranks == 0 {
            return Err(SlabError::NoRanks);
        }
        if g.nz < MIN_LEVELS * ranks && ranks > 1 {
            return Err(SlabError::TooFewLevels {
                ranks,
                nz: g.nz,
                max: g.nz / MIN_LEVELS,
            });
        }
        if g.nxh() < ranks {
            return Err(SlabError::TooFewColumns {
                ranks,
                columns: g.nxh(),
                nx: g.nx,
            });
        }
        Ok(Slabs {
            levels: even_bounds(g.nz, ranks),
            columns: even_bounds(g.nxh(), ranks),
        })
    }

    pub fn ranks(&self) -> usize {
        self.levels.len() - 1
    }

    /// The levels rank `r` owns.
    pub fn levels_of(&self, r: usize) -> Range<usize> {
        self.levels[r]..self.levels[r + 1]
    }

    /// The x-wavenumber columns rank `r` solves for.
    pub fn columns_of(&self, r: usize) -> Range<usize> {
        self.columns[r]..self.columns[r + 1]
    }
}

/// The pressure projection of one rank's slab: its share of the Thomas
/// factors and the buffers of the two transposes and the halos, made once.
pub struct SlabPressure {
    slabs: Slabs,
    rank: usize,
    factors: Pressure,
    /// Transpose buffer in the slab layout, packed per destination rank.
    packed: Vec<Complex64>,
    /// This rank's columns, every level (the mode layout).
    modes: Vec<Complex64>,
    /// One plane from a neighbour: w of the first level above, φ of the last
    /// level below.
    halo: Vec<Complex64>,
    /// Counts of reals per rank of the two transposes.
    to_modes: (Vec<usize>, Vec<usize>),
}

impl SlabPressure {
    /// Rank `rank` of `slabs` on grid `g`.
    pub fn new(g: &Grid, slabs: &Slabs, rank: usize) -> SlabPressure {
        let (ny, ns) = (g.ny, g.splane());
        let mine = slabs.levels_of(rank);
        let cols = slabs.columns_of(rank);
        let ranks = slabs.ranks();
        // What rank `rank` sends q: its levels × q's columns; receives from
        // q: q's levels × its columns (reals, two per complex value).
        let send: Vec<usize> = (0..ranks)
            .map(|q| 2 * mine.len() * slabs.columns_of(q).len() * ny)
            .collect();
        let recv: Vec<usize> = (0..ranks)
            .map(|q| 2 * slabs.levels_of(q).len() * cols.len() * ny)
            .collect();
        let zero = Complex64::new(0.0, 0.0);
        SlabPressure {
            slabs: slabs.clone(),
            rank,
            factors: Pressure::for_columns(g, cols.clone()),
            packed: vec![zero; mine.len() * ns],
            modes: vec![zero; g.nz * cols.len() * ny],
            halo: vec![zero; ns],
            to_modes: (send, recv),
        }
    }

    fn below(&self) -> Option<usize> {
        self.rank.checked_sub(1)
    }

    fn above(&self) -> Option<usize> {
        (self.rank + 1 < self.slabs.ranks()).then_some(self.rank + 1)
    }

    /// Solve D G φ = r over the whole grid: `phi` holds this rank's levels of
    /// r on entry and of φ on return.
    pub fn solve(&mut self, g: &Grid, comm: &dyn Comm, phi: &mut [Complex64]) {
        let (ny, ns) = (g.ny, g.splane());
        let levels = self.slabs.levels_of(self.rank).len();
        assert_eq!(phi.len(), levels * ns);
        // Slab → modes: for each destination q, each own level's run of q's
        // columns (contiguous within a plane).
        let mut at = 0;
        for q in 0..self.slabs.ranks() {
            let cols = self.slabs.columns_of(q);
            let run = cols.len() * ny;
            for k in 0..levels {
                let from = k * ns + cols.start * ny;
                self.packed[at..at + run].copy_from_slice(&phi[from..from + run]);
                at += run;
            }
        }
        // Received in rank order, each rank's levels ascending: exactly the
        // mode layout, level by level.
        comm.all_to_all_v(
            as_reals(&self.packed),
            &self.to_modes.0,
            as_reals_mut(&mut self.modes),
            &self.to_modes.1,
        );
        self.factors.solve(g, &mut self.modes);
        // Modes → slab: the mode layout is already in destination order.
        comm.all_to_all_v(
            as_reals(&self.modes),
            &self.to_modes.1,
            as_reals_mut(&mut self.packed),
            &self.to_modes.0,
        );
        let mut at = 0;
        for q in 0..self.slabs.ranks() {
            let cols = self.slabs.columns_of(q);
            let run = cols.len() * ny;
            for k in 0..levels {
                let to = k * ns + cols.start * ny;
                phi[to..to + run].copy_from_slice(&self.packed[at..at + run]);
                at += run;
            }
        }
    }

    /// Make (u, v, w) divergence-free over the whole grid; each slice holds
    /// this rank's levels, `phi` is scratch of the same size (on return φ).
    pub fn project(
        &mut self,
        g: &Grid,
        comm: &dyn Comm,
        u: &mut [Complex64],
        v: &mut [Complex64],
        w: &mut [Complex64],
        phi: &mut [Complex64],
    ) {
        let ns = g.splane();
        let mine = self.slabs.levels_of(self.rank);
        let levels = mine.len();
        // The divergence of the top level needs w of the next rank's first face.
        comm.shift(
            self.below(),
            as_reals(&w[..ns]),
            self.above(),
            as_reals_mut(&mut self.halo),
        );
        let top = mine.end < g.nz;
        divergence_levels(g, mine.start, u, v, w, top.then_some(&self.halo[..]), phi);
        self.solve(g, comm, phi);
        // The correction of the first level needs φ of the previous rank's last level.
        comm.shift(
            self.above(),
            as_reals(&phi[(levels - 1) * ns..]),
            self.below(),
            as_reals_mut(&mut self.halo),
        );
        let bottom = mine.start > 0;
        correct_levels(
            g,
            mine.start,
            u,
            v,
            w,
            phi,
            bottom.then_some(&self.halo[..]),
        );
    }
}

/// Grain forces on one rank's slab. A parcel is owned by the rank whose
/// slab holds its height, between the faces z_w[l0] and z_w[l1] (below the
/// bed: the lowest rank; above the top: the highest), so its trilinear
/// weights reach at most one plane beyond the slab each way: the cell
/// centre l0 − 1 below, the centre and face l1 above. Those two planes are
/// spread locally and then sent to the neighbour that owns them, which adds
/// them to its own: every contribution reaches its node's owner.
pub struct SlabForces {
    /// Levels of the float sums: the slab with its halo planes, clipped to the grid.
    first: usize,
    /// The slab's own levels.
    mine: Range<usize>,
    below: Option<usize>,
    above: Option<usize>,
    /// `les.force_sums = "float"`: the source on `first..`, three components
    /// per level.
    spread: Vec<f64>,
    /// A plane received from a neighbour: three components of reals (float),
    /// or two reals per exact sum and the sender's poison flag (exact).
    halo: Vec<f64>,
    /// `les.force_sums = "exact"`: the exact sums on the slab and its halo
    /// planes, a halo plane's sums as reals to send, and a received plane's
    /// sums.
    exact: Option<ExactSlabSums>,
}

struct ExactSlabSums {
    sums: super::coupling::ForceSums,
    out: Vec<f64>,
    received: Vec<i128>,
}

impl SlabForces {
    /// The force spreading of rank `rank`, with exact sums when `exact`
    /// (`les.force_sums`).
    pub fn new(g: &Grid, slabs: &Slabs, rank: usize, exact: bool) -> SlabForces {
        let mine = slabs.levels_of(rank);
        let first = mine.start.saturating_sub(1);
        let end = (mine.end + 1).min(g.nz);
        let plane = 3 * g.plane();
        SlabForces {
            first,
            mine,
            below: rank.checked_sub(1),
            above: (rank + 1 < slabs.ranks()).then_some(rank + 1),
            spread: if exact {
                Vec::new()
            } else {
                vec![0.0; (end - first) * plane]
            },
            halo: vec![0.0; if exact { 2 * plane + 1 } else { plane }],
            exact: exact.then(|| ExactSlabSums {
                sums: super::coupling::ForceSums::new(g, first, end - first),
                out: vec![0.0; 2 * plane + 1],
                received: vec![0; plane],
            }),
        }
    }

    /// The heights whose parcels this rank owns, [bottom, top).
    pub fn owned_heights(&self, g: &Grid) -> [f64; 2] {
        let bottom = if self.below.is_some() {
            g.z_w[self.mine.start]
        } else {
            f64::NEG_INFINITY
        };
        let top = if self.above.is_some() {
            g.z_w[self.mine.end]
        } else {
            f64::INFINITY
        };
        [bottom, top]
    }

    /// Spread the forces of this rank's parcels (all owned: see
    /// [`SlabForces::owned_heights`]) and settle the halo planes with the
    /// neighbours; `src` (this rank's levels, the LES's source layout) gets
    /// every contribution to its nodes, its own parcels' and its neighbours'.
    /// With float sums a halo node sums the two ranks' parts in another order
    /// than the whole LES does; with exact sums the halo planes travel as
    /// exact sums and are added before any sum is rounded, so every node's
    /// value is the whole LES's bit for bit, however the parcels are shared.
    /// Each force is added to `pending`. Returns whether this rank spread any.
    #[allow(clippy::too_many_arguments)]
    pub fn spread(
        &mut self,
        g: &Grid,
        rho: f64,
        comm: &dyn Comm,
        position: [&[f64]; 3],
        force: [&[f64]; 3],
        src: &mut [f64],
        pending: &mut [f64; 3],
    ) -> bool {
        let [bottom, top] = self.owned_heights(g);
        debug_assert!(
            position[2]
                .iter()
                .all(|&z| !z.is_finite() || (bottom..top).contains(&z)),
            "a parcel outside its rank's slab: migrate first"
        );
        let Some(ex) = self.exact.as_mut() else {
            return self.spread_float(g, rho, comm, position, force, src, pending);
        };
        let any = ex.sums.spread_parallel(g, rho, pending, position, force);
        // The plane below the slab goes down and is added to the lower
        // rank's top plane; the plane above goes up, to the upper rank's
        // bottom plane.
        let (start, end) = (self.mine.start, self.mine.end);
        let (below, above) = (self.below, self.above);
        let halo = &mut self.halo;
        ex.exchange(comm, below.map(|r| (start - 1, r)), above, end - 1, halo);
        ex.exchange(comm, above.map(|r| (end, r)), below, start, halo);
        ex.sums.settle(self.mine.clone(), src);
        any
    }

    #[allow(clippy::too_many_arguments)]
    fn spread_float(
        &mut self,
        g: &Grid,
        rho: f64,
        comm: &dyn Comm,
        position: [&[f64]; 3],
        force: [&[f64]; 3],
        src: &mut [f64],
        pending: &mut [f64; 3],
    ) -> bool {
        let plane = 3 * g.plane();
        self.spread.fill(0.0);
        let any = super::coupling::spread_forces(
            g,
            rho,
            self.first,
            &mut self.spread,
            pending,
            position,
            force,
        );
        let own = (self.mine.start - self.first) * plane;
        let n_own = self.mine.len() * plane;
        for (s, a) in src.iter_mut().zip(&self.spread[own..own + n_own]) {
            *s += a;
        }
        // The plane below the slab goes down; the one above the slab comes
        // down from the rank above into this slab's top plane.
        let below_plane = &self.spread[..if self.below.is_some() { plane } else { 0 }];
        comm.shift(
            self.below,
            below_plane,
            self.above,
            &mut self.halo[..if self.above.is_some() { plane } else { 0 }],
        );
        if self.above.is_some() {
            let top_plane = &mut src[n_own - plane..];
            for (s, h) in top_plane.iter_mut().zip(&self.halo) {
                *s += h;
            }
        }
        let above_plane = if self.above.is_some() {
            &self.spread[own + n_own..own + n_own + plane]
        } else {
            &self.spread[..0]
        };
        comm.shift(
            self.above,
            above_plane,
            self.below,
            &mut self.halo[..if self.below.is_some() { plane } else { 0 }],
        );
        if self.below.is_some() {
            for (s, h) in src[..plane].iter_mut().zip(&self.halo) {
                *s += h;
            }
        }
        any
    }
}

impl ExactSlabSums {
    /// Send the sums of level `send.0` (if any) to rank `send.1`, and add
    /// what `source` sends to level `into`.
    fn exchange(
        &mut self,
        comm: &dyn Comm,
        send: Option<(usize, usize)>,
        source: Option<usize>,
        into: usize,
        halo: &mut [f64],
    ) {
        use crate::numerics::FixedSum;
        let n = self.out.len();
        if let Some((k, _)) = send {
            for (pair, s) in self.out.chunks_exact_mut(2).zip(self.sums.level(k)) {
                pair.copy_from_slice(&FixedSum(*s).to_reals());
            }
            self.out[n - 1] = if self.sums.poisoned() { 1.0 } else { 0.0 };
        }
        let sent = if send.is_some() { n } else { 0 };
        let got = if source.is_some() { n } else { 0 };
        comm.shift(
            send.map(|s| s.1),
            &self.out[..sent],
            source,
            &mut halo[..got],
        );
        if source.is_some() {
            for (r, pair) in self.received.iter_mut().zip(halo.chunks_exact(2)) {
                *r = FixedSum::from_reals([pair[0], pair[1]]).0;
            }
            self.sums.add_level(into, &self.received);
            if halo[n - 1] != 0.0 {
                self.sums.poison();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::{Solo, Threads};

    #[test]
    fn even_bounds_cover_every_item_once_larger_shares_first() {
        assert_eq!(even_bounds(10, 3), vec![0, 4, 7, 10]);
        assert_eq!(even_bounds(5, 5), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(even_bounds(7, 1), vec![0, 7]);
    }

    #[test]
    fn a_rank_count_the_grid_cannot_hold_is_refused_in_one_line() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let e = Slabs::even(&g, 6).unwrap_err();
        assert_eq!(
            e,
            SlabError::TooFewLevels {
                ranks: 6,
                nz: 10,
                max: 5
            }
        );
        let text = e.to_string();
        assert!(
            !text.contains('\n') && text.contains("at most 5 ranks"),
            "{text}"
        );
        let wide = Grid::new(4, 6, 40, 1.0, 0.7, 1.3, 2.5);
        assert!(matches!(
            Slabs::even(&wide, 4),
            Err(SlabError::TooFewColumns { columns: 3, .. })
        ));
        assert_eq!(Slabs::even(&g, 0), Err(SlabError::NoRanks));
        assert!(Slabs::even(&g, 5).is_ok());
    }

    #[test]
    fn one_rank_is_the_serial_projection() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let (mut u, mut v, mut w) = fields(&g);
        let mut phi = vec![Complex64::new(0.0, 0.0); u.len()];
        let (mut u1, mut v1, mut w1, mut phi1) = (u.clone(), v.clone(), w.clone(), phi.clone());
        Pressure::new(&g).project(&g, &mut u, &mut v, &mut w, &mut phi);
        let slabs = Slabs::even(&g, 1).unwrap();
        SlabPressure::new(&g, &slabs, 0).project(&g, &Solo, &mut u1, &mut v1, &mut w1, &mut phi1);
        assert_eq!((u, v, w, phi), (u1, v1, w1, phi1));
    }

    #[test]
    fn two_to_five_ranks_project_bit_for_bit_as_one() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let (mut u, mut v, mut w) = fields(&g);
        let (u0, v0, w0) = (u.clone(), v.clone(), w.clone());
        let mut phi = vec![Complex64::new(0.0, 0.0); u.len()];
        Pressure::new(&g).project(&g, &mut u, &mut v, &mut w, &mut phi);
        let ns = g.splane();
        for ranks in 2..=5 {
            let slabs = Slabs::even(&g, ranks).unwrap();
            let parts = Threads::run(ranks, |c| {
                let r = slabs.levels_of(c.rank());
                let cut = |f: &[Complex64]| f[r.start * ns..r.end * ns].to_vec();
                let (mut u, mut v, mut w) = (cut(&u0), cut(&v0), cut(&w0));
                let mut phi = vec![Complex64::new(0.0, 0.0); u.len()];
                let mut p = SlabPressure::new(&g, &slabs, c.rank());
                p.project(&g, c, &mut u, &mut v, &mut w, &mut phi);
                [u, v, w, phi]
            });
            let joined: Vec<Vec<Complex64>> = (0..4)
                .map(|f| parts.iter().flat_map(|p| p[f].clone()).collect())
                .collect();
            assert_eq!(joined[0], u, "u on {ranks} ranks");
            assert_eq!(joined[1], v, "v on {ranks} ranks");
            assert_eq!(joined[2], w, "w on {ranks} ranks");
            assert_eq!(joined[3], phi, "phi on {ranks} ranks");
        }
    }

    #[test]
    fn forces_spread_across_slab_edges_reach_their_owners() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let mut rnd = crate::numerics::lcg_uniform(55u64);
        // Parcels everywhere, and exactly on every face and centre (the
        // edges of the slabs and of the weights).
        let mut z: Vec<f64> = (0..400).map(|_| -0.01 + 1.4 * rnd()).collect();
        z.extend(g.z_w.iter().chain(&g.z_c));
        let n = z.len();
        let x: Vec<f64> = (0..n).map(|_| g.lx * rnd()).collect();
        let y: Vec<f64> = (0..n).map(|_| g.ly * rnd()).collect();
        let f: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..n).map(|_| rnd() - 0.5).collect())
            .collect();
        let rho = 1.3;
        let plane = 3 * g.plane();
        let mut float = vec![0.0; g.nz * plane];
        let mut pending = [0.0; 3];
        super::super::coupling::spread_forces(
            &g,
            rho,
            0,
            &mut float,
            &mut pending,
            [&x, &y, &z],
            [&f[0], &f[1], &f[2]],
        );
        let mut exact = vec![0.0; g.nz * plane];
        let mut sums = super::super::coupling::ForceSums::new(&g, 0, g.nz);
        sums.spread(&g, rho, &mut [0.0; 3], [&x, &y, &z], [&f[0], &f[1], &f[2]]);
        sums.settle(0..g.nz, &mut exact);
        let scale = float.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // The exact sums are the float sums to round-off.
        for (i, (a, b)) in exact.iter().zip(&float).enumerate() {
            assert!((a - b).abs() <= 1e-15 * scale, "node {i}: {a} vs {b}");
        }
        for exact_sums in [false, true] {
            for ranks in 1..=5 {
                let slabs = Slabs::even(&g, ranks).unwrap();
                let parts = Threads::run(ranks, |c| {
                    let mut sf = SlabForces::new(&g, &slabs, c.rank(), exact_sums);
                    let [lo, hi] = sf.owned_heights(&g);
                    let mut mine: Vec<usize> =
                        (0..n).filter(|&i| (lo..hi).contains(&z[i])).collect();
                    if exact_sums {
                        // Any order gives the same exact sums.
                        mine.reverse();
                    }
                    let pick = |a: &[f64]| mine.iter().map(|&i| a[i]).collect::<Vec<f64>>();
                    let (px, py, pz) = (pick(&x), pick(&y), pick(&z));
                    let pf: Vec<Vec<f64>> = f.iter().map(|a| pick(a)).collect();
                    let mut src = vec![0.0; slabs.levels_of(c.rank()).len() * plane];
                    let mut pend = [0.0; 3];
                    sf.spread(
                        &g,
                        rho,
                        c,
                        [&px, &py, &pz],
                        [&pf[0], &pf[1], &pf[2]],
                        &mut src,
                        &mut pend,
                    );
                    (mine.len(), src, pend)
                });
                assert_eq!(
                    parts.iter().map(|p| p.0).sum::<usize>(),
                    n,
                    "every parcel has one owner"
                );
                let joined: Vec<f64> = parts.iter().flat_map(|p| p.1.clone()).collect();
                if exact_sums {
                    // The same bits at every node, halo nodes included.
                    assert_eq!(bits(&joined), bits(&exact), "{ranks} ranks");
                } else {
                    // The same terms, summed in another order only at halo nodes.
                    for (i, (a, b)) in joined.iter().zip(&float).enumerate() {
                        assert!(
                            (a - b).abs() <= 1e-15 * scale,
                            "node {i} on {ranks} ranks: {a} vs {b}"
                        );
                    }
                }
                for (c, want) in pending.iter().enumerate() {
                    let total: f64 = parts.iter().map(|p| p.2[c]).sum();
                    assert!(
                        (total - want).abs() <= 1e-13,
                        "pending {c}: {total} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_non_finite_force_makes_the_exact_source_nan_on_every_rank_it_reaches() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let slabs = Slabs::even(&g, 2).unwrap();
        let plane = 3 * g.plane();
        // One parcel just below the slab edge, whose weights reach both ranks.
        let edge = g.z_w[slabs.levels_of(1).start];
        let parts = Threads::run(2, |c| {
            let mut sf = SlabForces::new(&g, &slabs, c.rank(), true);
            let [lo, hi] = sf.owned_heights(&g);
            let z = edge - 1e-3;
            let mine = (lo..hi).contains(&z);
            let pick = |v: f64| if mine { vec![v] } else { Vec::new() };
            let mut src = vec![0.0; slabs.levels_of(c.rank()).len() * plane];
            sf.spread(
                &g,
                1.3,
                c,
                [&pick(0.3), &pick(0.2), &pick(z)],
                [&pick(f64::NAN), &pick(1.0), &pick(0.0)],
                &mut src,
                &mut [0.0; 3],
            );
            // A clean spread afterwards is clean again.
            let mut after = vec![0.0; src.len()];
            sf.spread(
                &g,
                1.3,
                c,
                [&pick(0.3), &pick(0.2), &pick(z)],
                [&pick(1.0), &pick(1.0), &pick(0.0)],
                &mut after,
                &mut [0.0; 3],
            );
            (src, after)
        });
        for (r, (src, after)) in parts.iter().enumerate() {
            assert!(src.iter().any(|v| v.is_nan()), "rank {r}");
            assert!(after.iter().all(|v| v.is_finite()), "rank {r}");
            assert!(after.iter().any(|&v| v != 0.0), "rank {r}");
        }
    }

    /// Random velocities as the LES keeps them (w = 0 at the bed).
    fn fields(g: &Grid) -> (Vec<Complex64>, Vec<Complex64>, Vec<Complex64>) {
        let f = |seed, bed| super::super::spectral::random_spectral_field(g, seed, bed);
        (f(1, false), f(2, false), f(3, true))
    }
}
