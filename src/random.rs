//! Where a step's random draws come from (`numerics.random`).
//!
//! - `sequential`: one generator for the run, drawn in the order of the
//!   parcels (turbulence), the impacts (rebound and splash) and the bed
//!   patches (entrainment). The same scene and seed give the same output on
//!   any thread count, but the draws follow the parcels' order in memory,
//!   which a split of the parcels over ranks changes.
//! - `keyed`: every item draws from its own generator, keyed by (seed, step,
//!   purpose, id), with a stable id per parcel and the index of a bed patch.
//!   What a parcel, an impact or a patch draws then does not depend on where
//!   it sits in memory, nor on which thread or rank holds it: the scheme of
//!   HOOMD-blue's per-particle generators (`Seed(purpose, step, seed)`,
//!   `Counter(tag)`) and of counter-based generators (Salmon et al. 2011,
//!   "Parallel random numbers: as easy as 1, 2, 3"), with the key hashed by
//!   SplitMix64's finaliser (Steele, Lea & Flood 2014) into the seed of a
//!   xoshiro256++ (Blackman & Vigna 2021). docs/distributed.md.
//!
//! Parcel ids are assigned in both modes, from the same keys: a parcel born
//! of an impact gets the hash of (step, parent's id, its index among the
//! impact's launches), one entrained gets the hash of (step, patch, index).

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// What a key is for: a stream of draws (turbulence, impact, entrainment) or
/// a new parcel's id. Each purpose has its own keys, so the same (step, id)
/// never gives two purposes the same numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// A parcel's turbulent velocity fluctuation (id: the parcel's).
    Turbulence = 1,
    /// An impact's rebound and splash (id: the impacting parcel's).
    Impact = 2,
    /// Aerodynamic entrainment on a bed patch (id: the patch index).
    Entrainment = 3,
    /// The id of a parcel launched by an impact.
    ChildId = 4,
    /// The id of an entrained parcel.
    EntrainedId = 5,
    /// The id of a parcel placed by hand (`Simulation::launch`).
    PlacedId = 6,
    /// Where a copy of a priming column's parcel sits in the LES (id: the
    /// parcel's; the copy's index in the step word).
    PrimingCopy = 7,
    /// The id of such a copy.
    PrimingCopyId = 8,
}

/// SplitMix64's output function: a bijection of u64 with full avalanche
/// (Steele, Lea & Flood 2014, "Fast splittable pseudorandom number generators").
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A 64-bit hash of four words, each folded in through [`mix64`] after the
/// previous ones (so that (a, b) and (b, a) differ).
#[inline]
pub fn hash_key(a: u64, b: u64, c: u64, d: u64) -> u64 {
    let mut h = mix64(a ^ 0x9e37_79b9_7f4a_7c15);
    for w in [b, c, d] {
        h = mix64(h ^ mix64(w.wrapping_add(0x6a09_e667_f3bc_c909)));
    }
    h
}

/// The generator of one item: seeded from the hash of (seed, step, purpose, id).
#[inline]
pub fn keyed_generator(seed: u64, step: u64, purpose: Purpose, id: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(hash_key(seed, step, purpose as u64, id))
}

/// The draws of one step: the run's generator (sequential) or one keyed
/// generator per item (keyed), and the step's number for ids and keys.
pub struct Draws<'a> {
    global: &'a mut Xoshiro256PlusPlus,
    keyed: Option<Xoshiro256PlusPlus>,
    seed: u64,
    step: u64,
}

impl<'a> Draws<'a> {
    /// Draws from the run's generator `global`, in item order.
    pub fn sequential(global: &'a mut Xoshiro256PlusPlus, step: u64) -> Draws<'a> {
        Draws {
            global,
            keyed: None,
            seed: 0,
            step,
        }
    }

    /// Draws keyed by (seed, step, purpose, id); `global` is left untouched.
    pub fn keyed(global: &'a mut Xoshiro256PlusPlus, seed: u64, step: u64) -> Draws<'a> {
        Draws {
            global,
            keyed: Some(Xoshiro256PlusPlus::seed_from_u64(0)),
            seed,
            step,
        }
    }

    /// The generator item `id` draws its `purpose` from: the run's (sequential),
    /// or a fresh one of its key (keyed).
    #[inline]
    pub fn stream(&mut self, purpose: Purpose, id: u64) -> &mut Xoshiro256PlusPlus {
        match &mut self.keyed {
            None => self.global,
            Some(g) => {
                *g = keyed_generator(self.seed, self.step, purpose, id);
                g
            }
        }
    }

    /// The id of the `index`-th parcel launched by the impact of parcel `parent`.
    #[inline]
    pub fn child_id(&self, parent: u64, index: u64) -> u64 {
        hash_key(Purpose::ChildId as u64, self.step, parent, index)
    }

    /// The id of the `index`-th parcel entrained from bed patch `patch`.
    #[inline]
    pub fn entrained_id(&self, patch: u64, index: u64) -> u64 {
        hash_key(Purpose::EntrainedId as u64, self.step, patch, index)
    }
}

/// The id of copy `copy` of the priming column's parcel `parent`.
pub fn priming_copy_id(parent: u64, copy: u64) -> u64 {
    hash_key(Purpose::PrimingCopyId as u64, 0, parent, copy)
}

/// The id of the `index`-th parcel placed by hand before or during a run.
pub fn placed_id(index: u64) -> u64 {
    hash_key(Purpose::PlacedId as u64, 0, index, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;
    use rand_distr::StandardNormal;

    /// Neighbouring keys give streams that look independent: over 20 000
    /// consecutive ids the first normal draw has mean 0 and variance 1, and
    /// draws of neighbouring ids, of neighbouring steps and of two purposes
    /// of one id are uncorrelated, each within 4.5 standard errors.
    #[test]
    fn streams_of_neighbouring_keys_are_independent() {
        let n = 20_000u64;
        let first = |step: u64, purpose: Purpose, id: u64| -> f64 {
            keyed_generator(7, step, purpose, id).sample(StandardNormal)
        };
        let a: Vec<f64> = (0..n).map(|i| first(3, Purpose::Turbulence, i)).collect();
        let nf = n as f64;
        let mean = a.iter().sum::<f64>() / nf;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / nf;
        let se = 1.0 / nf.sqrt();
        assert!(mean.abs() < 4.5 * se, "mean {mean}");
        // The variance of a sample variance of normals is 2/n.
        assert!(
            (var - 1.0).abs() < 4.5 * (2.0f64).sqrt() * se,
            "variance {var}"
        );
        let corr = |x: &[f64], y: &[f64]| -> f64 {
            x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>() / x.len() as f64
        };
        let lag: f64 = corr(&a[..a.len() - 1], &a[1..]);
        let b: Vec<f64> = (0..n).map(|i| first(4, Purpose::Turbulence, i)).collect();
        let c: Vec<f64> = (0..n).map(|i| first(3, Purpose::Impact, i)).collect();
        for (what, r) in [
            ("neighbouring ids", lag),
            ("neighbouring steps", corr(&a, &b)),
            ("two purposes", corr(&a, &c)),
        ] {
            assert!(r.abs() < 4.5 * se, "{what}: correlation {r}");
        }
    }

    #[test]
    fn a_key_always_gives_the_same_stream_and_distinct_keys_distinct_seeds() {
        let mut g1 = keyed_generator(1, 2, Purpose::Impact, 3);
        let mut g2 = keyed_generator(1, 2, Purpose::Impact, 3);
        for _ in 0..8 {
            assert_eq!(g1.random::<u64>(), g2.random::<u64>());
        }
        let mut seen = std::collections::HashSet::new();
        for seed in 0..4 {
            for step in 0..50 {
                for purpose in [Purpose::Turbulence, Purpose::Impact, Purpose::Entrainment] {
                    for id in 0..50 {
                        assert!(seen.insert(hash_key(seed, step, purpose as u64, id)));
                    }
                }
            }
        }
        // Sequential draws come from the run's generator, keyed ones leave it be.
        let mut global = Xoshiro256PlusPlus::seed_from_u64(5);
        let reference = global.clone();
        let mut d = Draws::keyed(&mut global, 1, 2);
        let x: u64 = d.stream(Purpose::Impact, 3).random();
        assert_eq!(x, keyed_generator(1, 2, Purpose::Impact, 3).random::<u64>());
        assert_eq!(global, reference);
        let mut d = Draws::sequential(&mut global, 2);
        let y: u64 = d.stream(Purpose::Impact, 3).random();
        assert_eq!(y, reference.clone().random::<u64>());
    }
}
