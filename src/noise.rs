//! The one place that draws random normals.
//!
//! Each replica owns one Xoshiro256++ stream seeded from (seed, replica) by
//! SplitMix64 mixing, so a replica's numbers do not depend on which thread runs
//! it or on which slice of the ensemble a process was given. Normals are
//! rand_distr's `StandardNormal` (ziggurat).

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

/// SplitMix64 finaliser: a bijective mix of 64 bits.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 64-bit seed of replica `replica`'s stream: distinct (seed, replica) pairs
/// give distinct, decorrelated streams.
pub fn stream_seed(seed: u64, replica: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(replica.wrapping_add(0x5EED)))
}

pub struct Noise {
    rng: Xoshiro256PlusPlus,
    /// Reused buffer for batches of normals (no allocation in the hot loop).
    scratch: Vec<f64>,
}

impl Noise {
    pub fn for_replica(seed: u64, replica: u64) -> Self {
        Noise {
            rng: Xoshiro256PlusPlus::seed_from_u64(stream_seed(seed, replica)),
            scratch: Vec::new(),
        }
    }

    /// A stream positioned where `other` is: the same normals from here on
    /// (common random numbers for a twin trajectory). Keeps this one's buffer.
    pub fn sync_from(&mut self, other: &Noise) {
        self.rng = other.rng.clone();
    }

    /// One standard normal.
    #[inline(always)]
    pub fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    /// The next `n` normals, in stream order, in a reused buffer. Drawing a batch
    /// in a tight loop and using it in a second one is faster than interleaving.
    pub fn batch(&mut self, n: usize) -> &[f64] {
        if self.scratch.len() < n {
            self.scratch.resize(n, 0.0);
        }
        // A local copy of the generator lets its state stay in registers.
        let mut rng = self.rng.clone();
        for x in &mut self.scratch[..n] {
            *x = rng.sample(StandardNormal);
        }
        self.rng = rng;
        &self.scratch[..n]
    }

    /// Fill a buffer with standard normals.
    pub fn fill(&mut self, buf: &mut [f64]) {
        let mut rng = self.rng.clone();
        for x in buf {
            *x = rng.sample(StandardNormal);
        }
        self.rng = rng;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<f64> = {
            let mut n = Noise::for_replica(1, 0);
            (0..4).map(|_| n.normal()).collect()
        };
        let b: Vec<f64> = {
            let mut n = Noise::for_replica(1, 0);
            (0..4).map(|_| n.normal()).collect()
        };
        let c: Vec<f64> = {
            let mut n = Noise::for_replica(1, 1);
            (0..4).map(|_| n.normal()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
