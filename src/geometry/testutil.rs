//! Test helpers: a deterministic SplitMix64 generator and the inertia sets of the tests.

use crate::model::Inertia;

/// SplitMix64 (Steele, Lea & Flood, OOPSLA 2014).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The article's Figure 10 set (D > 0), a D < 0 set, and a strongly anisotropic set.
pub fn test_inertias() -> Vec<(&'static str, Inertia)> {
    vec![
        ("figure10", Inertia::figure10()),
        ("d_negative", Inertia::new(1.0, 3.0, 2.0, 0.5).unwrap()),
        ("anisotropic", Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap()),
    ]
}
