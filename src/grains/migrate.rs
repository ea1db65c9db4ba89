//! Parcels between ranks: in the z-slab LES (docs/distributed.md) a parcel
//! belongs to the rank whose slab holds its height, and one that leaves the
//! slab during a step moves to the neighbour below or above, hop by hop,
//! until every parcel is on its owner. A parcel travels as its 13 fields and
//! its id (as the bits of one more f64), copied, never recomputed, so migration conserves mass and momentum
//! exactly: the set of parcels over all ranks is the same before and after.

use super::Parcels;
use crate::comm::Comm;

/// Number of fields that describe a parcel ([`Parcels`]).
const FIELDS: usize = 13;
/// Values a parcel travels as: its fields and its id.
const PACKED: usize = FIELDS + 1;

impl Parcels {
    /// Every field, in the order a parcel travels.
    pub(super) fn fields(&self) -> [&Vec<f64>; FIELDS] {
        [
            &self.x,
            &self.y,
            &self.z,
            &self.u,
            &self.v,
            &self.w,
            &self.diameter,
            &self.count,
            &self.grain_mass,
            &self.stokes_rate,
            &self.turb_u,
            &self.turb_v,
            &self.turb_w,
        ]
    }

    pub(super) fn fields_mut(&mut self) -> [&mut Vec<f64>; FIELDS] {
        [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.u,
            &mut self.v,
            &mut self.w,
            &mut self.diameter,
            &mut self.count,
            &mut self.grain_mass,
            &mut self.stokes_rate,
            &mut self.turb_u,
            &mut self.turb_v,
            &mut self.turb_w,
        ]
    }

    /// Each parcel as `k` parcels of a k-th of its grains each, at its
    /// height, with its velocity and size, placed horizontally by
    /// `place(id, copy)`, which gives the copy's x, y and id: a population of
    /// lighter parcels with the same mass per area (to round-off) and the
    /// same distribution in height and velocity.
    pub fn split_each(
        &self,
        k: usize,
        mut place: impl FnMut(u64, u64) -> (f64, f64, u64),
    ) -> Parcels {
        let mut out = Parcels::default();
        let k_f = k as f64;
        for i in 0..self.len() {
            for copy in 0..k as u64 {
                for (f, from) in out.fields_mut().into_iter().zip(self.fields()) {
                    f.push(from[i]);
                }
                let (x, y, id) = place(self.id[i], copy);
                let last = out.x.len() - 1;
                out.x[last] = x;
                out.y[last] = y;
                out.count[last] = self.count[i] / k_f;
                out.id.push(id);
            }
        }
        out
    }

    /// Keep only the parcels at heights in [bottom, top), in their order: a
    /// rank's share of a population that every rank built alike.
    pub fn retain_heights(&mut self, bottom: f64, top: f64) {
        let mut kept = 0;
        for i in 0..self.len() {
            if (bottom..top).contains(&self.z[i]) {
                if kept != i {
                    for f in self.fields_mut() {
                        f[kept] = f[i];
                    }
                    self.id[kept] = self.id[i];
                }
                kept += 1;
            }
        }
        for f in self.fields_mut() {
            f.truncate(kept);
        }
        self.id.truncate(kept);
    }

    /// Parcel `i`'s fields appended to `out`, then its id's bits, then its
    /// values of the `carried` columns.
    fn pack(&self, i: usize, carried: &[&mut Vec<f64>], out: &mut Vec<f64>) {
        out.extend(self.fields().iter().map(|f| f[i]));
        out.push(f64::from_bits(self.id[i]));
        out.extend(carried.iter().map(|c| c[i]));
    }

    /// Append the parcels packed in `data` (whole parcels of [`PACKED`]
    /// values plus one per carried column), their carried values to `carried`.
    fn unpack(&mut self, data: &[f64], carried: &mut [&mut Vec<f64>]) {
        for p in data.chunks_exact(PACKED + carried.len()) {
            for (f, &v) in self.fields_mut().into_iter().zip(p) {
                f.push(v);
            }
            self.id.push(p[FIELDS].to_bits());
            for (c, &v) in carried.iter_mut().zip(&p[PACKED..]) {
                c.push(v);
            }
        }
    }
}

/// Buffers of [`migrate`], kept between steps (they grow to the largest
/// exchange and are reused).
#[derive(Debug, Default, Clone)]
pub struct MigrationScratch {
    up: Vec<f64>,
    down: Vec<f64>,
    incoming: Vec<f64>,
    /// Every rank's count of parcels still away from home.
    outside: Vec<f64>,
}

/// Move every parcel whose height lies outside this rank's `[bottom, top)`
/// to the rank below (z < bottom) or above (z ≥ top), repeating until no
/// parcel of any rank lies outside its rank's range. Parcels at non-finite
/// heights stay where they are (the step that made them reports them). The
/// parcels that stay keep their order; arrivals are appended, those from
/// below first. Collective: every rank calls it with its own range (the
/// lowest rank's bottom −∞, the highest's top +∞, so none leaves the chain).
/// Returns the number of parcels that arrived here to stay.
pub fn migrate(
    parcels: &mut Parcels,
    comm: &dyn Comm,
    bounds: [f64; 2],
    scratch: &mut MigrationScratch,
) -> usize {
    migrate_carrying(parcels, &mut [], comm, bounds, scratch)
}

/// [`migrate`], with per-parcel columns that are not parcel fields
/// travelling along (`carried[c][i]` belongs to parcel i: the reaction
/// forces of the step, computed before the move and spread after it).
/// Each column is as long as `parcels` before and after.
pub fn migrate_carrying(
    parcels: &mut Parcels,
    carried: &mut [&mut Vec<f64>],
    comm: &dyn Comm,
    [bottom, top]: [f64; 2],
    scratch: &mut MigrationScratch,
) -> usize {
    debug_assert!(carried.iter().all(|c| c.len() == parcels.len()));
    let rank = comm.rank();
    let below = rank.checked_sub(1);
    let above = (rank + 1 < comm.size()).then_some(rank + 1);
    assert!(
        (below.is_some() || bottom == f64::NEG_INFINITY)
            && (above.is_some() || top == f64::INFINITY),
        "the ends of the chain must own every height beyond them"
    );
    // Parcels of the first round that stayed: the rest of the end state arrived.
    let mut stayed = None;
    loop {
        scratch.up.clear();
        scratch.down.clear();
        // Stable compaction: the parcels that stay move down over the gaps.
        let mut kept = 0;
        for i in 0..parcels.len() {
            let z = parcels.z[i];
            if z < bottom {
                parcels.pack(i, carried, &mut scratch.down);
            } else if z >= top {
                parcels.pack(i, carried, &mut scratch.up);
            } else {
                if kept != i {
                    for f in parcels.fields_mut() {
                        f[kept] = f[i];
                    }
                    parcels.id[kept] = parcels.id[i];
                    for c in carried.iter_mut() {
                        c[kept] = c[i];
                    }
                }
                kept += 1;
            }
        }
        for f in parcels.fields_mut() {
            f.truncate(kept);
        }
        parcels.id.truncate(kept);
        for c in carried.iter_mut() {
            c.truncate(kept);
        }
        stayed.get_or_insert(kept);
        // Upwards: counts, then the parcels; then downwards the same way.
        for (dest, source, outgoing) in [(above, below, &scratch.up), (below, above, &scratch.down)]
        {
            let mut n = [0.0];
            comm.shift(dest, &[outgoing.len() as f64], source, &mut n);
            let n = if source.is_some() { n[0] as usize } else { 0 };
            scratch.incoming.resize(n, 0.0);
            comm.shift(dest, outgoing, source, &mut scratch.incoming);
            parcels.unpack(&scratch.incoming, carried);
        }
        // Another round while any rank holds a parcel that is not its own
        // (one that crossed more than one slab in a step).
        let outside = parcels
            .z
            .iter()
            .filter(|&&z| z < bottom || z >= top)
            .count();
        scratch.outside.resize(comm.size(), 0.0);
        comm.all_gather_into(&[outside as f64], &mut scratch.outside);
        if scratch.outside.iter().all(|&c| c == 0.0) {
            return parcels.len() - stayed.unwrap_or(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::Threads;

    fn random_parcels(seed: u64, n: usize) -> Parcels {
        let mut rnd = crate::numerics::lcg_uniform(seed);
        let mut p = Parcels::default();
        for _ in 0..n {
            let fields = p.fields_mut();
            for (k, f) in fields.into_iter().enumerate() {
                // Heights over the whole chain and beyond it; the rest any value.
                f.push(if k == 2 {
                    -0.2 + 1.6 * rnd()
                } else {
                    rnd() - 0.5
                });
            }
            // Any 64 bits, NaN patterns included, must travel unchanged.
            p.id.push(rnd().to_bits() ^ (rnd().to_bits() << 11));
        }
        p
    }

    fn rows(p: &Parcels) -> Vec<[u64; PACKED]> {
        (0..p.len())
            .map(|i| {
                let mut r = [0u64; PACKED];
                for (v, f) in r.iter_mut().zip(p.fields()) {
                    *v = f[i].to_bits();
                }
                r[FIELDS] = p.id[i];
                r
            })
            .collect()
    }

    #[test]
    fn every_parcel_reaches_its_owner_unchanged_and_none_is_lost() {
        // Four slabs; some parcels must cross three of them.
        let edges = [f64::NEG_INFINITY, 0.1, 0.35, 0.9, f64::INFINITY];
        let results = Threads::run(4, |c| {
            let r = c.rank();
            let mut p = random_parcels(100 + r as u64, 50 + 10 * r);
            let before = rows(&p);
            let stay: Vec<[u64; PACKED]> = before
                .iter()
                .filter(|row| (edges[r]..edges[r + 1]).contains(&f64::from_bits(row[2])))
                .copied()
                .collect();
            let mut scratch = MigrationScratch::default();
            let arrived = migrate(&mut p, c, [edges[r], edges[r + 1]], &mut scratch);
            (before, stay, rows(&p), arrived, p.total_mass())
        });
        let mut all_before: Vec<_> = results.iter().flat_map(|r| r.0.clone()).collect();
        let mut all_after: Vec<_> = results.iter().flat_map(|r| r.2.clone()).collect();
        all_before.sort_unstable();
        all_after.sort_unstable();
        assert_eq!(all_before, all_after, "the same parcels, bit for bit");
        for (r, (_, stay, after, arrived, _)) in results.iter().enumerate() {
            assert!(after
                .iter()
                .all(|row| (edges[r]..edges[r + 1]).contains(&f64::from_bits(row[2]))));
            assert_eq!(
                &after[..stay.len()],
                &stay[..],
                "rank {r}: the stayers keep their order"
            );
            assert_eq!(after.len() - stay.len(), *arrived);
        }
    }

    #[test]
    fn a_non_finite_height_stays_and_one_rank_moves_nothing() {
        let mut p = random_parcels(7, 20);
        p.z[3] = f64::NAN;
        let before = rows(&p);
        let mut scratch = MigrationScratch::default();
        let arrived = migrate(
            &mut p,
            &crate::comm::Solo,
            [f64::NEG_INFINITY, f64::INFINITY],
            &mut scratch,
        );
        assert_eq!((arrived, rows(&p)), (0, before));
        let got = Threads::run(2, |c| {
            let mut p = random_parcels(8, 5);
            p.z[0] = f64::NAN;
            let edges = [[f64::NEG_INFINITY, 0.5], [0.5, f64::INFINITY]][c.rank()];
            migrate(&mut p, c, edges, &mut MigrationScratch::default());
            p.z.iter().filter(|z| z.is_nan()).count()
        });
        assert_eq!(got, vec![1, 1]);
    }
}
