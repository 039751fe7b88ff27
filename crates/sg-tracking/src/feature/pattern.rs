//! The rotated-BRIEF test pattern: 256 point pairs inside a 31x31 patch, drawn from an isotropic
//! Gaussian with variance `S² / 25` (`S = 31`, the ORB paper's sampling "G II"), coordinates
//! rounded to integers and limited to `[-13, 13]` so any rotation stays within 19 px of the
//! keypoint. Generated deterministically from a fixed seed (no table is copied from anywhere).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Seed of the pattern generator (changing it changes every descriptor).
pub const PATTERN_SEED: u64 = 0x0b1e_f5ee_d0a1_2017;

/// Largest absolute pattern coordinate.
pub const PATTERN_LIMIT: i32 = 13;

/// One binary test: bit = `I(p + a) < I(p + b)` after rotating `a` and `b` by the keypoint angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestPair {
    /// First point (x, y) relative to the keypoint.
    pub a: (f64, f64),
    /// Second point (x, y).
    pub b: (f64, f64),
}

/// The 256 test pairs.
pub fn brief_pattern() -> Vec<TestPair> {
    let mut rng = ChaCha8Rng::seed_from_u64(PATTERN_SEED);
    let sigma = 31.0 / 5.0;
    let coordinate = |rng: &mut ChaCha8Rng| loop {
        let z: f64 = rng.sample(StandardNormal);
        let c = (z * sigma).round();
        if c.abs() <= f64::from(PATTERN_LIMIT) {
            return c;
        }
    };
    let mut pairs = Vec::with_capacity(256);
    while pairs.len() < 256 {
        let a = (coordinate(&mut rng), coordinate(&mut rng));
        let b = (coordinate(&mut rng), coordinate(&mut rng));
        if a != b {
            pairs.push(TestPair { a, b });
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_is_deterministic_bounded_and_spread() {
        let p = brief_pattern();
        assert_eq!(p, brief_pattern());
        assert_eq!(p.len(), 256);
        let mut sum2 = 0.0;
        for t in &p {
            for c in [t.a.0, t.a.1, t.b.0, t.b.1] {
                assert!(c.abs() <= 13.0);
                sum2 += c * c;
            }
        }
        // Sample standard deviation close to 31/5 = 6.2 (truncation at 13 lowers it slightly).
        let std = (sum2 / 1024.0).sqrt();
        assert!(std > 5.0 && std < 6.6, "std {std}");
    }
}
