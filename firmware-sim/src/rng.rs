//! The simulator's deterministic random numbers: a thin wrapper over the workspace's one
//! convention for seeded streams, [`dttm_tables::random`] (xoshiro256++ from
//! `rand_xoshiro`, distributions from `rand_distr`).
//!
//! The simulator needs reproducible draws (device variation, sensor noise, dropouts)
//! from one `u64` seed, the same on every platform and every run; nothing here is
//! meant for cryptography. Each consumer gets its own stream ([`Rng::fork`], which is
//! `dttm_tables::random::stream(seed, stream)`), so that adding noise to the sensor does
//! not change which device was drawn.

use dttm_tables::random::{
    stream, Distribution, Rng as _, SeedableRng, StandardNormal, StandardUniform, Uniform,
    Xoshiro256PlusPlus,
};

/// A seeded generator: xoshiro256++ with the draws the simulator uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng(Xoshiro256PlusPlus);

impl Rng {
    /// A generator whose whole sequence is fixed by `seed`
    /// (`Xoshiro256PlusPlus::seed_from_u64(seed)`).
    pub fn new(seed: u64) -> Rng {
        Rng(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// An independent stream for one consumer, named by `stream` (fixed per consumer):
    /// [`dttm_tables::random::stream`]`(seed, stream)`.
    pub fn fork(seed: u64, stream_id: u64) -> Rng {
        Rng(stream(seed, stream_id))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        StandardUniform.sample(&mut self.0)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform in [-1, 1).
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.uniform() - 1.0
    }

    /// An integer in [0, n) (n > 0), unbiased (rand's uniform integer sampling).
    ///
    /// # Panics
    /// When `n` is 0: there is no integer in [0, 0).
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        Uniform::new(0, n).map_or(0, |u| u.sample(&mut self.0))
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.uniform() < p
    }

    /// A standard normal deviate (rand_distr's ziggurat).
    pub fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence_other_seed_other_sequence() {
        let a: Vec<u64> = (0..8)
            .scan(Rng::new(7), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..8)
            .scan(Rng::new(7), |r, _| Some(r.next_u64()))
            .collect();
        let c: Vec<u64> = (0..8)
            .scan(Rng::new(8), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(Rng::fork(7, 1).next_u64(), Rng::fork(7, 2).next_u64());
    }

    #[test]
    fn moments_of_uniform_and_normal() {
        let mut r = Rng::new(1);
        let n = 200_000;
        let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            su += u;
            let z = r.normal();
            sn += z;
            sn2 += z * z;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.005);
        assert!((sn / n).abs() < 0.01);
        assert!((sn2 / n - 1.0).abs() < 0.02);
        let mut counts = [0u32; 3];
        for _ in 0..30_000 {
            counts[r.below(3) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
    }
}
