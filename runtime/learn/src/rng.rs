//! A small seeded generator: xoshiro256** seeded through SplitMix64.
//!
//! Every random draw in this crate (initialisation, PCA test matrices, random projections,
//! minibatch order) comes from an [`Rng`] built from a `u64` seed, so the same seed gives
//! bit-identical parameters on one machine. Normals use Box–Muller in f64 (its `ln`, `sqrt`,
//! `cos` come from the platform's libm, so bit-identity is promised per machine, not across
//! platforms).

use evwm_sim::rng as core;

/// Derives an independent seed for a named sub-stream (e.g. member `i` of an ensemble): the
/// simulator's [`evwm_sim::rng::derive`], so one seed means one stream across crates.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    core::derive(seed, stream)
}

/// xoshiro256** (Blackman & Vigna): the simulator's generator ([`evwm_sim::rng::Rng`], the one
/// implementation of the bit stream), with the learning layer's f32 draws on top and both
/// Box–Muller values used.
#[derive(Clone, Debug)]
pub struct Rng {
    core: core::Rng,
    spare_normal: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng {
            core: core::Rng::new(seed),
            spare_normal: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.core.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        self.core.unit()
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        (lo as f64 + (hi as f64 - lo as f64) * self.next_f64()) as f32
    }

    /// Uniform integer in 0..n (n > 0), by Lemire's multiply-shift (bias below 2^-64·n).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// Standard normal (Box–Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let theta = std::f64::consts::TAU * u2;
        self.spare_normal = Some(r * theta.sin());
        r * theta.cos()
    }

    /// Fills `out` with N(0, std²) values.
    pub fn fill_normal(&mut self, out: &mut [f32], std: f32) {
        for v in out {
            *v = (self.normal() * std as f64) as f32;
        }
    }

    /// Fills `out` with U(lo, hi) values.
    pub fn fill_uniform(&mut self, out: &mut [f32], lo: f32, hi: f32) {
        for v in out {
            *v = self.uniform(lo, hi);
        }
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i + 1);
            v.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let mut c = Rng::new(8);
        assert_ne!(Rng::new(7).next_u64(), c.next_u64());
    }

    #[test]
    fn stream_unchanged_by_sharing_the_simulators_generator() {
        // The first outputs for seed 7, from an independent implementation of xoshiro256**
        // seeded by SplitMix64 (Python, big integers masked to 64 bits): every model trained
        // before the learning layer used the simulator's generator draws the same numbers.
        let mut r = Rng::new(7);
        let want = [
            0xb358_faf7_4ef9_765a,
            0x475c_3d96_4f48_2cd2,
            0xd6f1_d349_952c_7996,
            0xfb29_3873_1e80_7240,
        ];
        for w in want {
            assert_eq!(r.next_u64(), w);
        }
    }

    #[test]
    fn normal_moments() {
        let mut r = Rng::new(1);
        let n = 20_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.normal();
            s += z;
            s2 += z * z;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }

    #[test]
    fn below_in_range_and_shuffle_is_permutation() {
        let mut r = Rng::new(3);
        for _ in 0..1000 {
            assert!(r.below(7) < 7);
        }
        let mut v: Vec<usize> = (0..50).collect();
        r.shuffle(&mut v);
        let mut w = v.clone();
        w.sort();
        assert_eq!(w, (0..50).collect::<Vec<_>>());
        assert_ne!(v, w);
    }
}
