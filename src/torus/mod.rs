//! Angles on the circle S1 and points on the torus T2 = S1 x S1 (docs/theory.md section 1).
//!
//! Invariants: a [`Config`] built with [`Config::wrapped`] has both angles in [0, 2 pi).
//! Raw angle subtraction is never done elsewhere in the crate: every angle difference goes
//! through [`shortest_diff`], and every lift through [`lift_near`].

use std::f64::consts::{PI, TAU};

/// Wrap an angle (radians) into [0, 2 pi).
#[inline]
pub fn wrap_2pi(x: f64) -> f64 {
    // fmod is exact and gives x itself when |x| < 2 pi, so there (the common case, an angle
    // difference near zero) rem_euclid is x or x + 2 pi: the same bits without the
    // software fmod, which costs a controller evaluation as much as its arithmetic.
    let r = if x.abs() < TAU {
        if x < 0.0 { x + TAU } else { x }
    } else {
        x.rem_euclid(TAU)
    };
    // rem_euclid can return TAU itself for tiny negative inputs because of rounding.
    if r >= TAU { 0.0 } else { r }
}

/// Wrap an angle (radians) into (-pi, pi].
#[inline]
pub fn wrap_pi(x: f64) -> f64 {
    let r = wrap_2pi(x); // [0, 2pi)
    if r > PI { r - TAU } else { r }
}

/// Shortest signed difference `a - b` on the circle, in (-pi, pi].
#[inline]
pub fn shortest_diff(a: f64, b: f64) -> f64 {
    wrap_pi(a - b)
}

/// The lift of angle `x` (any real) nearest to `reference` on the real line:
/// `reference + shortest_diff(x, reference)`.
#[inline]
pub fn lift_near(x: f64, reference: f64) -> f64 {
    reference + shortest_diff(x, reference)
}

/// Number of whole turns of an unwrapped angle: `floor(x / 2 pi)`.
#[inline]
pub fn winding(x: f64) -> i64 {
    (x / TAU).floor() as i64
}

/// A configuration (theta, phi) of the double gimbal; angles in radians, possibly unwrapped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Config {
    /// Outer gimbal angle (azimuth about the vertical axis).
    pub theta: f64,
    /// Inner gimbal angle (elevation).
    pub phi: f64,
}

impl Config {
    pub const fn new(theta: f64, phi: f64) -> Self {
        Self { theta, phi }
    }

    /// The same point of T2 with both angles in [0, 2 pi).
    pub fn wrapped(self) -> Self {
        Self::new(wrap_2pi(self.theta), wrap_2pi(self.phi))
    }

    /// Componentwise shortest signed difference `self - other`, each in (-pi, pi].
    pub fn shortest_diff(self, other: Config) -> (f64, f64) {
        (
            shortest_diff(self.theta, other.theta),
            shortest_diff(self.phi, other.phi),
        )
    }

    pub fn is_finite(self) -> bool {
        self.theta.is_finite() && self.phi.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_skips_fmod_with_the_same_bits() {
        let plain = |x: f64| {
            let r = x.rem_euclid(TAU);
            if r >= TAU { 0.0 } else { r }
        };
        let mut xs = vec![
            0.0,
            -0.0,
            TAU,
            -TAU,
            TAU.next_down(),
            (-TAU).next_up(),
            PI,
            -PI,
            1e-300,
            -1e-300,
            -1e-17,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e300,
        ];
        // A deterministic spread over (-3 tau, 3 tau) (a 64-bit LCG).
        let mut u: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..100_000 {
            u = u
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            xs.push(((u >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 6.0 * TAU);
        }
        for x in xs {
            assert_eq!(wrap_2pi(x).to_bits(), plain(x).to_bits(), "{x:e}");
        }
    }

    #[test]
    fn wrap_ranges() {
        for k in -50..50 {
            let x = k as f64 * 0.37 - 3.0;
            let w = wrap_2pi(x);
            assert!((0.0..TAU).contains(&w));
            // same point on the circle: difference is a multiple of 2 pi
            let n = ((x - w) / TAU).round();
            assert!((x - w - n * TAU).abs() < 1e-12);
            let p = wrap_pi(x);
            assert!(p > -PI && p <= PI);
        }
        assert_eq!(wrap_2pi(-1e-300), 0.0);
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
    }

    #[test]
    fn shortest_diff_across_the_seam() {
        // from -pi+0.1 to pi-0.1 is a 0.2 rad step backwards across the seam
        let d = shortest_diff(-PI + 0.1, PI - 0.1);
        assert!((d - 0.2).abs() < 1e-12);
        assert!((lift_near(0.1, TAU - 0.1) - (TAU + 0.1)).abs() < 1e-12);
        assert_eq!(winding(-0.1), -1);
        assert_eq!(winding(TAU + 0.1), 1);
    }
}
