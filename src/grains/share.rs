//! The bed rank's grain work shared over the ranks of a split LES
//! (docs/distributed.md, "Sharing the grains' work"). In a z-slab split the
//! lowest rank holds nearly every parcel, since saltation lives in the
//! lowest centimetres, so its grain step serialises the run. Here every
//! rank advances an equal block of the bed rank's parcels: the bed rank
//! hands out the blocks' fields and its sampled air
//! ([`Flow::share_bed_air`]), each rank advances its block through that air
//! ([`Flow::sample_bed_air`]) while the bed rank advances its own block, and
//! the new positions, velocities and reaction forces come back to the
//! parcels' slots. Ownership, migration, force spreading and the surface
//! are unchanged. Each parcel's step is a function of its own fields and
//! the air it samples, both copied exactly, so the result is bit for bit
//! the one of the bed rank advancing them all.

use super::{advance_range, GrainStep, Parcels, StepScratch};
use crate::flow::{Domain, Flow};

/// Values a parcel goes out as (its fields, `Parcels::fields` order) and
/// comes back as (position, velocity, reaction force).
const OUT: usize = 13;
const BACK: usize = 9;

/// Buffers of the shared advance, reused step to step.
#[derive(Debug, Default, Clone)]
pub struct ShareScratch {
    send: Vec<f64>,
    recv: Vec<f64>,
    send_counts: Vec<usize>,
    recv_counts: Vec<usize>,
    told: Vec<f64>,
    /// The parcels this rank advances for the bed rank, and their forces.
    borrowed: Parcels,
    force: [Vec<f64>; 4],
}

impl ShareScratch {
    /// How many of the bed rank's parcels this rank advanced in the last
    /// shared step.
    pub fn borrowed(&self) -> usize {
        self.borrowed.len()
    }
}

/// Block `q` of `n` parcels split over `size` ranks: contiguous, sizes
/// differing by at most one.
fn block(q: usize, n: usize, size: usize) -> std::ops::Range<usize> {
    q * n / size..(q + 1) * n / size
}

/// Advance every parcel of every rank by one grain step, the bed rank's
/// shared out in blocks (module doc). Collective: every rank of the split
/// flow calls it together. Forces land in `scratch`'s arrays as
/// [`advance_range`] leaves them; conductances are not computed (the LES
/// does not use them).
pub(super) fn advance_shared<F: Flow>(
    flow: &mut F,
    parcels: &mut Parcels,
    scratch: &mut StepScratch,
    cfg: &GrainStep,
    domain: Domain,
) {
    let sc = &mut scratch.share;
    let n = parcels.len();
    // Which rank holds the bed, and how many parcels it holds.
    let (rank, size, bed, n_bed) = {
        let comm = flow.ranks().expect("a split flow shares parcels");
        let (rank, size) = (comm.rank(), comm.size());
        let mine = if flow.owns_bed() {
            [1.0, n as f64]
        } else {
            [0.0, 0.0]
        };
        sc.told.resize(2 * size, 0.0);
        comm.all_gather_into(&mine, &mut sc.told);
        let bed = (0..size)
            .find(|&q| sc.told[2 * q] == 1.0)
            .expect("one rank holds the bed");
        (rank, size, bed, sc.told[2 * bed + 1] as usize)
    };
    let handed_out = |q: usize| q != bed;
    // The bed rank's air up to the highest parcel it hands out.
    let top = if rank == bed {
        (0..size)
            .filter(|&q| handed_out(q))
            .flat_map(|q| parcels.z[block(q, n_bed, size)].iter().copied())
            .fold(f64::NEG_INFINITY, f64::max)
    } else {
        f64::NAN
    };
    flow.share_bed_air(top);
    let flow: &F = flow;
    let comm = flow.ranks().expect("a split flow shares parcels");
    // Out: each rank's block of the bed rank's parcels.
    sc.send_counts.clear();
    sc.send_counts.resize(size, 0);
    sc.recv_counts.clear();
    sc.recv_counts.resize(size, 0);
    sc.send.clear();
    if rank == bed {
        for q in (0..size).filter(|&q| handed_out(q)) {
            let b = block(q, n_bed, size);
            sc.send_counts[q] = OUT * b.len();
            for i in b {
                sc.send.extend(parcels.fields().iter().map(|f| f[i]));
            }
        }
    } else {
        sc.recv_counts[bed] = OUT * block(rank, n_bed, size).len();
    }
    sc.recv.resize(sc.recv_counts.iter().sum(), 0.0);
    comm.all_to_all_v(&sc.send, &sc.send_counts, &mut sc.recv, &sc.recv_counts);
    // Own parcels through own air: the bed rank its own block, the others
    // all of theirs.
    let own = if rank == bed {
        block(bed, n_bed, size)
    } else {
        0..n
    };
    let sample_own =
        |[x, y, z]: [&[f64]; 3], [u, v, w]: [&mut [f64]; 3]| flow.sample_velocity(x, y, z, u, v, w);
    let force = [
        &mut scratch.force_x[own.clone()],
        &mut scratch.force_y[own.clone()],
        &mut scratch.force_z[own.clone()],
        &mut scratch.conductance[own.clone()],
    ];
    advance_range(&sample_own, parcels, own, force, cfg, domain, false);
    // The borrowed block through the bed rank's air.
    let m = sc.recv.len() / OUT;
    let borrowed = &mut sc.borrowed;
    for f in borrowed.fields_mut() {
        f.clear();
    }
    for p in sc.recv.chunks_exact(OUT) {
        for (f, &v) in borrowed.fields_mut().into_iter().zip(p) {
            f.push(v);
        }
    }
    for f in sc.force.iter_mut() {
        f.clear();
        f.resize(m, 0.0);
    }
    let sample_bed =
        |[x, y, z]: [&[f64]; 3], [u, v, w]: [&mut [f64]; 3]| flow.sample_bed_air(x, y, z, u, v, w);
    let [fx, fy, fz, fc] = &mut sc.force;
    if m > 0 {
        advance_range(
            &sample_bed,
            borrowed,
            0..m,
            [&mut fx[..], &mut fy[..], &mut fz[..], &mut fc[..]],
            cfg,
            domain,
            false,
        );
    }
    // Back: positions, velocities and forces into the parcels' slots.
    sc.send.clear();
    for i in 0..m {
        let b = &*borrowed;
        sc.send
            .extend([b.x[i], b.y[i], b.z[i], b.u[i], b.v[i], b.w[i]]);
        sc.send.extend([fx[i], fy[i], fz[i]]);
    }
    std::mem::swap(&mut sc.send_counts, &mut sc.recv_counts);
    for c in sc.send_counts.iter_mut().chain(sc.recv_counts.iter_mut()) {
        *c = *c / OUT * BACK;
    }
    sc.recv.resize(sc.recv_counts.iter().sum(), 0.0);
    comm.all_to_all_v(&sc.send, &sc.send_counts, &mut sc.recv, &sc.recv_counts);
    if rank == bed {
        let slots = (0..size)
            .filter(|&q| handed_out(q))
            .flat_map(|q| block(q, n_bed, size));
        for (i, p) in slots.zip(sc.recv.chunks_exact(BACK)) {
            parcels.x[i] = p[0];
            parcels.y[i] = p[1];
            parcels.z[i] = p[2];
            parcels.u[i] = p[3];
            parcels.v[i] = p[4];
            parcels.w[i] = p[5];
            scratch.force_x[i] = p[6];
            scratch.force_y[i] = p[7];
            scratch.force_z[i] = p[8];
        }
    }
}
