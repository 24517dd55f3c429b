//! Seeded random streams: the one convention for every seeded draw in the workspace (the
//! Monte Carlo of `dttm variation` and `dttm table --robust`, the simulator's devices,
//! sensor noise and faults in `dttm-firmware-sim`).
//!
//! A run has one `u64` seed. Each independent consumer of random numbers (one Monte Carlo
//! sample, the sensor's noise, the fault schedule) draws from its own *stream*, named by a
//! `u64` id that is fixed for that consumer (the sample's index, a constant per
//! subsystem). [`stream`]`(seed, id)` is xoshiro256++ ([`Xoshiro256PlusPlus`] of
//! `rand_xoshiro`) seeded with `Xoshiro256PlusPlus::seed_from_u64(seed ^ mix(id))`, where
//! `mix` is SplitMix64's output function (the first output of `SplitMix64::seed_from_u64`)
//! and `seed_from_u64` fills the 256-bit state from SplitMix64 as its authors recommend.
//!
//! Promises:
//! - a stream depends on `(seed, id)` only: results do not depend on threads, on the
//!   order in which streams are made, or on how many draws another stream made;
//! - for one seed, distinct ids give distinct streams (`mix` is a bijection of u64, so
//!   the seeds differ, and `seed_from_u64` maps distinct seeds to distinct states);
//! - the numbers are the same on every platform: xoshiro is integer arithmetic, and the
//!   distributions ([`rand_distr`], built without its `std_math` feature) take their
//!   floating-point functions from libm, not from the platform's C library.
//!
//! ```
//! use dttm_tables::random::{stream, Distribution, StandardNormal};
//! let mut a = stream(42, 7);
//! let mut b = stream(42, 7);
//! let z: f64 = StandardNormal.sample(&mut a);
//! let w: f64 = StandardNormal.sample(&mut b);
//! assert_eq!(z, w);
//! ```

pub use rand_distr::{Distribution, OpenClosed01, StandardNormal, StandardUniform, Uniform};
pub use rand_xoshiro::rand_core::{Rng, SeedableRng};
pub use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator of stream `id` under `seed` (see the module docs).
pub fn stream(seed: u64, id: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed ^ mix(id))
}

/// SplitMix64's output function of `id` (a bijection of u64): decorrelates consecutive
/// ids before they meet the seed.
fn mix(id: u64) -> u64 {
    rand_xoshiro::SplitMix64::seed_from_u64(id).next_u64()
}

/// A standard normal deviate, redrawn beyond `±limit` (which must be positive and finite:
/// anything else is taken as no limit).
pub fn normal_truncated<R: Rng + ?Sized>(rng: &mut R, limit: f64) -> f64 {
    loop {
        let z: f64 = StandardNormal.sample(rng);
        if !(limit > 0.0 && limit.is_finite()) || z.abs() <= limit {
            return z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_distinct_and_independent_of_order() {
        let first = |seed, id| stream(seed, id).next_u64();
        assert_eq!(first(7, 3), first(7, 3));
        assert_ne!(first(7, 3), first(7, 4));
        assert_ne!(first(7, 3), first(8, 3));
        // Consecutive ids: no two of the first 10 000 streams of a seed share a first draw.
        let mut seen: Vec<u64> = (0..10_000).map(|i| first(1, i)).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 10_000);
        // The generator is xoshiro256++: from the state (1, 2, 3, 4) its first output is
        // rotl(s0 + s3, 23) + s0 = 5 << 23 + 1 (Blackman & Vigna's reference code).
        let mut seed = [0u8; 32];
        for (i, w) in [1u64, 2, 3, 4].iter().enumerate() {
            seed[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
        }
        assert_eq!(
            Xoshiro256PlusPlus::from_seed(seed).next_u64(),
            (5 << 23) + 1
        );
        // And a stream is that generator seeded through SplitMix64 from seed ^ mix(id).
        assert_eq!(
            stream(9, 5).next_u64(),
            Xoshiro256PlusPlus::seed_from_u64(9 ^ mix(5)).next_u64()
        );
    }

    #[test]
    fn truncated_normal_moments_and_bounds() {
        let mut r = stream(1, 0);
        let n = 40_000;
        let z: Vec<f64> = (0..n).map(|_| normal_truncated(&mut r, 4.0)).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var.sqrt() - 1.0).abs() < 0.02, "sd {}", var.sqrt());
        assert!(z.iter().all(|v| v.abs() <= 4.0));
        let tight: Vec<f64> = (0..2000).map(|_| normal_truncated(&mut r, 0.5)).collect();
        assert!(tight.iter().all(|v| v.abs() <= 0.5));
    }
}
