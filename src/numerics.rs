//! Small numerical primitives every layer may use (a leaf module: it imports
//! nothing of the crate): compensated sums, FNV-1a checksums.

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

#[cfg(test)]
mod tests {
    use super::*;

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
