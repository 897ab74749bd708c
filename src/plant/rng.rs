//! Seeded pseudo-random numbers, std only, bit-for-bit reproducible on every platform.
//!
//! * [`SplitMix64`] (Steele, Lea, Flood 2014; the reference seeding generator of xoshiro).
//! * [`Xoshiro256StarStar`] (Blackman and Vigna 2018, <https://prng.di.unimi.it/xoshiro256starstar.c>),
//!   seeded by running SplitMix64 on a u64 seed, as the authors recommend.
//! * Standard normals by the Box-Muller transform z = sqrt(-2 ln u1) cos(2 pi u2), u1 in (0, 1].
//! * [`stream`]: a counter-based generator for (seed, stream id, index), so that e.g. the k-th sensor
//!   sample's noise does not depend on how many other draws happened before it.

/// SplitMix64.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256**.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Xoshiro256StarStar {
    s: [u64; 4],
}

impl Xoshiro256StarStar {
    /// Seed the 256-bit state with four SplitMix64 outputs (never all zero).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        Self {
            s: [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()],
        }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal N(0, 1) by Box-Muller (one of the pair; the other is discarded).
    #[inline]
    pub fn next_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A generator determined by (seed, stream id, index) alone.
pub fn stream(seed: u64, stream_id: u64, index: u64) -> Xoshiro256StarStar {
    let mut sm = SplitMix64::new(seed);
    let a = sm.next_u64() ^ stream_id.wrapping_mul(0xD1B5_4A32_D192_ED03);
    let mut sm = SplitMix64::new(a);
    let b = sm.next_u64() ^ index.wrapping_mul(0xAEF1_7502_108E_F2D9);
    Xoshiro256StarStar::seed_from_u64(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_the_reference_vector() {
        // Reference outputs of splitmix64.c for seed 1234567 (as used in the xoshiro test suites).
        let mut sm = SplitMix64::new(1234567);
        let got: Vec<u64> = (0..5).map(|_| sm.next_u64()).collect();
        assert_eq!(
            got,
            vec![
                6457827717110365317,
                3203168211198807973,
                9817491932198370423,
                4593380528125082431,
                16408922859458223821
            ]
        );
    }

    #[test]
    fn xoshiro_matches_the_reference_recurrence_and_normals_have_unit_variance() {
        // State (1, 2, 3, 4): the reference implementation's first outputs are 11520, 0, 1509978240.
        let mut x = Xoshiro256StarStar { s: [1, 2, 3, 4] };
        assert_eq!(
            [x.next_u64(), x.next_u64(), x.next_u64()],
            [11520, 0, 1509978240]
        );
        let mut g = Xoshiro256StarStar::seed_from_u64(42);
        let n = 200_000;
        let (mut m1, mut m2) = (0.0, 0.0);
        for _ in 0..n {
            let z = g.next_normal();
            m1 += z;
            m2 += z * z;
        }
        let (mean, var) = (m1 / n as f64, m2 / n as f64);
        // Standard errors: mean 1/sqrt(n) = 0.0022, variance sqrt(2/n) = 0.0032.
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.015,
            "{mean} {var}"
        );
    }

    #[test]
    fn same_seed_same_stream_different_seed_different() {
        let a: Vec<u64> = (0..8).map(|k| stream(7, 1, k).next_u64()).collect();
        let b: Vec<u64> = (0..8).map(|k| stream(7, 1, k).next_u64()).collect();
        let c: Vec<u64> = (0..8).map(|k| stream(8, 1, k).next_u64()).collect();
        let d: Vec<u64> = (0..8).map(|k| stream(7, 2, k).next_u64()).collect();
        assert_eq!(a, b);
        assert!(a.iter().zip(&c).all(|(x, y)| x != y));
        assert!(a.iter().zip(&d).all(|(x, y)| x != y));
    }
}
