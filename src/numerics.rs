//! Small numerical primitives every layer may use (a leaf module: it imports
//! nothing of the crate): compensated sums, exact fixed-point sums, FNV-1a
//! checksums.

use serde::{Deserialize, Serialize};

/// The FNV-1a 64-bit offset basis (Fowler, Noll & Vo).
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
/// The FNV 64-bit prime.
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a, 64 bits, of `bytes` continued from the hash `h` (start from
/// [`fnv1a64`]'s basis by calling that): hashing pieces in turn equals hashing
/// their concatenation. Each step is a bijection of the state for a fixed byte,
/// so any one changed byte changes the result: a checksum against damage and
/// a fingerprint of texts, with no cryptographic claim.
pub fn fnv1a64_continue(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, b| (h ^ *b as u64).wrapping_mul(FNV_PRIME))
}

/// FNV-1a, 64 bits, of `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    fnv1a64_continue(FNV_OFFSET, bytes)
}

/// Neumaier's compensated sum (Neumaier 1974, an improved Kahan summation):
/// budgets close to round-off over millions of terms.
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CompensatedSum {
    sum: f64,
    compensation: f64,
}

impl CompensatedSum {
    #[inline]
    pub fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }
    #[inline]
    pub fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

/// ⌊x⌋, the same bits as `f64::floor` for every input (signed zeros, NaN and
/// infinities included), without the library call that `f64::floor` becomes
/// on x86-64 without SSE4.1's `roundsd` (the baseline target this crate is
/// built for): a truncating conversion, exact below 2⁵², and one step down
/// for negative non-integers. The grains locate their grid cell with it
/// every step (IEEE 754-2008 §5.9, roundToIntegralTowardNegative).
#[inline(always)]
pub fn floor(x: f64) -> f64 {
    // 2⁵²: from here on every f64 is an integer (and NaN fails the test).
    if x.abs() < 4_503_599_627_370_496.0 {
        let toward_zero = (x as i64) as f64;
        if toward_zero > x {
            toward_zero - 1.0
        } else {
            // keeps −0.0 (and −3.0) negative, as floor does
            toward_zero.copysign(x)
        }
    } else {
        x.floor()
    }
}

/// Uniform values in [0, 1) from a 64-bit linear congruential generator
/// seeded by `seed` (Knuth's MMIX constants), the same on every machine:
/// test and bench input, never physics (that draws from `random`).
pub fn lcg_uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Fractional bits of [`FixedSum`]: its resolution is 2⁻⁷⁹ ≈ 1.7e-24.
pub const FIXED_FRACTION_BITS: i32 = 79;

/// The value of one unit of a [`FixedSum`], 2⁻⁷⁹ (built from its bits: a
/// constant, not a library call per value).
const FIXED_UNIT: f64 = f64::from_bits(((1023 - FIXED_FRACTION_BITS) as u64) << 52);

/// Fractional bits of a term's high limb; the low limb holds the other 63.
const FIXED_HIGH_FRACTION_BITS: i32 = FIXED_FRACTION_BITS - 63;

/// The largest magnitude a [`FixedSum`] term may have, 2⁴⁰ ≈ 1.1e12: with
/// 2⁴⁸ the range of the sum (127 bits less the 79 fractional), 2⁸ = 256
/// such terms can meet at one node before it could overflow. Larger terms,
/// and non-finite ones, poison the sum instead.
pub const FIXED_TERM_LIMIT: f64 = (1u64 << 40) as f64;

/// A sum whose value does not depend on the order of its terms: each term is
/// truncated onto the grid of 2⁻⁷⁹ (exactly, in two integer limbs, so that
/// no software conversion of f64 to i128 is called), and the integers add
/// exactly. Spreading the same forces in any order, on any number of
/// threads or ranks, gives the same bits. Molecular dynamics codes on GPUs
/// accumulate forces in fixed point for the same determinism (Le Grand,
/// Götz & Walker 2013, the SPFP precision model of AMBER). Against a
/// floating-point sum of the same terms it differs by at most n·2⁻⁷⁹ plus
/// one final rounding. A term that
/// is not finite or exceeds [`FIXED_TERM_LIMIT`] makes the value NaN, so an
/// instability is not hidden.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct FixedSum(pub i128);

/// The value of a sum that a term poisoned.
const FIXED_POISON: i128 = i128::MIN;

impl FixedSum {
    /// The term `x` on the fixed-point grid, x·2⁷⁹ truncated toward zero;
    /// the poison value for a non-finite or too large term.
    #[inline]
    pub fn term(x: f64) -> i128 {
        match FixedSum::term_or_zero(x) {
            (t, false) => t,
            (_, true) => FIXED_POISON,
        }
    }

    /// [`FixedSum::term`] for hot loops, which check the flag once at the
    /// end: the term, and whether `x` was non-finite or too large (then the
    /// term is 0).
    #[inline]
    pub fn term_or_zero(x: f64) -> (i128, bool) {
        // NaN fails the comparison too.
        let bad = !matches!(x.abs().partial_cmp(&FIXED_TERM_LIMIT), Some(o) if o.is_le());
        let x = if bad { 0.0 } else { x };
        // x·2¹⁶ = hi + frac with hi its integer part and frac of the same
        // sign, |frac| < 1: both exact, since scaling by a power of two is
        // and frac is the low bits of the same number. frac·2⁶³ is exact
        // too, and truncates to the low limb.
        let scaled = x * (1u64 << FIXED_HIGH_FRACTION_BITS) as f64;
        // SAFETY: |scaled| ≤ 2⁵⁶ and |frac·2⁶³| < 2⁶³ are finite and within
        // i64, so the unchecked conversions (a single truncating instruction,
        // without the saturation of `as`) are defined.
        let hi: i64 = unsafe { scaled.to_int_unchecked() };
        let lo: i64 =
            unsafe { ((scaled - hi as f64) * 9_223_372_036_854_775_808.0).to_int_unchecked() };
        (((hi as i128) << 63) + lo as i128, bad)
    }

    /// Add a term (see [`FixedSum::term`]).
    #[inline]
    pub fn add(&mut self, x: f64) {
        self.add_term(FixedSum::term(x));
    }

    /// Add a term already on the grid, or another sum's integer.
    #[inline]
    pub fn add_term(&mut self, t: i128) {
        if self.0 == FIXED_POISON || t == FIXED_POISON {
            self.0 = FIXED_POISON;
        } else {
            self.0 = self.0.wrapping_add(t);
        }
    }

    /// The sum as the nearest f64 (NaN when poisoned).
    #[inline]
    pub fn value(&self) -> f64 {
        if self.0 == FIXED_POISON {
            return f64::NAN;
        }
        self.0 as f64 * FIXED_UNIT
    }

    /// The sum as two reals that carry its bits (to send it where only
    /// reals travel), and back: [`FixedSum::from_reals`].
    pub fn to_reals(&self) -> [f64; 2] {
        let bits = self.0 as u128;
        [
            f64::from_bits((bits >> 64) as u64),
            f64::from_bits(bits as u64),
        ]
    }

    pub fn from_reals([hi, lo]: [f64; 2]) -> FixedSum {
        FixedSum((((hi.to_bits() as u128) << 64) | lo.to_bits() as u128) as i128)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_is_the_library_floor_bit_for_bit() {
        let mut rnd = lcg_uniform(3);
        let mut special = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.0 + f64::EPSILON,
            1.0 - f64::EPSILON / 2.0,
            -f64::MIN_POSITIVE,
            f64::MIN_POSITIVE,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_497.0,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        // Every scale from 1e-20 to 1e20, both signs, and the integers
        // and their neighbours.
        for i in 0..20_000 {
            let x = (rnd() - 0.5) * 10f64.powi(i % 41 - 20);
            special.push(x);
            let n = (x * 1e3).round();
            special.extend([
                n,
                f64::from_bits(n.to_bits() + 1),
                f64::from_bits(n.to_bits() - 1),
            ]);
        }
        for x in special {
            assert_eq!(floor(x).to_bits(), x.floor().to_bits(), "{x:e}");
        }
        assert!(floor(f64::NAN).is_nan());
    }

    #[test]
    fn a_fixed_sum_is_exact_and_the_same_in_any_order() {
        let mut rnd = lcg_uniform(7);
        // Terms over many scales, both signs.
        let terms: Vec<f64> = (0..5000)
            .map(|i| (rnd() - 0.5) * 10f64.powi((i % 19) - 12))
            .collect();
        let sum = |order: &mut dyn Iterator<Item = &f64>| {
            let mut s = FixedSum::default();
            order.for_each(|&x| s.add(x));
            s
        };
        // The two-limb term is the exact truncation of x·2⁷⁹ (which the
        // library's slow f64-to-i128 conversion computes directly).
        for &x in &terms {
            assert_eq!(FixedSum::term(x), (x * 2f64.powi(79)) as i128, "{x:e}");
        }
        let forward = sum(&mut terms.iter());
        let backward = sum(&mut terms.iter().rev());
        let mut shuffled = terms.clone();
        shuffled.sort_by(|a, b| b.abs().total_cmp(&a.abs()));
        assert_eq!(forward, backward);
        assert_eq!(forward, sum(&mut shuffled.iter()));
        // Partial sums merged in any grouping give the same integer.
        let mut halves = sum(&mut terms[..1234].iter());
        halves.add_term(sum(&mut terms[1234..].iter()).0);
        assert_eq!(halves, forward);
        // Against an exact reference: each term is x·2⁷⁹ truncated, so the
        // value is within n·2⁻⁷⁹ of the true sum, then rounded once.
        let mut reference = CompensatedSum::default();
        terms.iter().for_each(|&x| reference.add(x));
        let (v, r) = (forward.value(), reference.value());
        assert!((v - r).abs() <= 1e-15 * r.abs(), "{v} vs {r}");
        // Exact on the grid: integers and dyadic fractions come back as they went.
        for x in [
            0.0,
            1.0,
            -1.0,
            0.75,
            -3.5e6,
            2f64.powi(-79),
            -(2f64.powi(39)),
        ] {
            let mut s = FixedSum::default();
            s.add(x);
            assert_eq!(s.value(), x, "{x}");
        }
        assert_eq!(FIXED_UNIT, 2f64.powi(-79));
        // A term below the grid's resolution truncates toward zero.
        assert_eq!(FixedSum::term(0.4 * 2f64.powi(-79)), 0);
        assert_eq!(FixedSum::term(-0.4 * 2f64.powi(-79)), 0);
        assert_eq!(FixedSum::term(-3.4 * 2f64.powi(-79)), -3);
        assert_eq!(FixedSum::term(-3.0 * 2f64.powi(-79)), -3);
        assert_eq!(FixedSum::term(-1.0), -(1i128 << 79));
    }

    #[test]
    fn a_non_finite_or_huge_term_poisons_a_fixed_sum() {
        for bad in [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            2.0 * FIXED_TERM_LIMIT,
        ] {
            let mut s = FixedSum::default();
            s.add(1.0);
            s.add(bad);
            s.add(2.0);
            assert!(s.value().is_nan(), "{bad}");
            let mut t = FixedSum::default();
            t.add_term(s.0);
            assert!(t.value().is_nan());
        }
        let mut edge = FixedSum::default();
        edge.add(FIXED_TERM_LIMIT);
        assert_eq!(edge.value(), FIXED_TERM_LIMIT);
    }

    #[test]
    fn a_fixed_sum_travels_as_two_reals_bit_for_bit() {
        for x in [0.0, 1.5, -2.25e-20, 1e11, -7.0] {
            let mut s = FixedSum::default();
            s.add(x);
            assert_eq!(FixedSum::from_reals(s.to_reals()), s);
        }
        let poisoned = FixedSum(FIXED_POISON);
        assert_eq!(FixedSum::from_reals(poisoned.to_reals()), poisoned);
    }

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        // From the FNV reference test suite: "" and "a".
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(
            fnv1a64_continue(fnv1a64(b"foo"), b"bar"),
            fnv1a64(b"foobar")
        );
    }
}
