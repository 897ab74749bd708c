//! Sinusoid per axis: r_i(t) = center_i + amplitude_i sin(2 pi f_i t + phase_i), with the analytic
//! rdot_i = amplitude_i w_i cos(.), rddot_i = -amplitude_i w_i^2 sin(.), w_i = 2 pi f_i.
//! center, phase in rad; amplitude in rad (>= 0); frequency_hz in Hz (>= 0). Arrays are [theta, phi].

use super::error::{ReferenceError, finite, nonneg};
use crate::control::RefSample;
use std::f64::consts::TAU;

/// A per-axis sinusoidal reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sinusoid {
    pub center: [f64; 2],
    pub amplitude: [f64; 2],
    pub frequency_hz: [f64; 2],
    pub phase: [f64; 2],
}

impl Sinusoid {
    pub fn new(
        center: [f64; 2],
        amplitude: [f64; 2],
        frequency_hz: [f64; 2],
        phase: [f64; 2],
    ) -> Result<Self, ReferenceError> {
        for i in 0..2 {
            finite("sinusoid", "center", center[i])?;
            nonneg("sinusoid", "amplitude", amplitude[i])?;
            nonneg("sinusoid", "frequency_hz", frequency_hz[i])?;
            finite("sinusoid", "phase", phase[i])?;
        }
        Ok(Self {
            center,
            amplitude,
            frequency_hz,
            phase,
        })
    }

    #[inline]
    pub fn sample(&self, t: f64) -> RefSample {
        let mut r = RefSample::default();
        for i in 0..2 {
            let w = TAU * self.frequency_hz[i];
            let (s, c) = (w * t + self.phase[i]).sin_cos();
            r.q[i] = self.center[i] + self.amplitude[i] * s;
            r.qdot[i] = self.amplitude[i] * w * c;
            r.qddot[i] = -self.amplitude[i] * w * w * s;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let s = Sinusoid::new([0.3, -1.0], [0.8, 0.2], [0.25, 1.5], [0.1, 2.0]).unwrap();
        let h = 1e-5;
        for k in 0..20 {
            let t = 0.37 * k as f64;
            let (a, b, m) = (s.sample(t + h), s.sample(t - h), s.sample(t));
            for i in 0..2 {
                assert!((m.qdot[i] - (a.q[i] - b.q[i]) / (2.0 * h)).abs() < 1e-8);
                assert!((m.qddot[i] - (a.qdot[i] - b.qdot[i]) / (2.0 * h)).abs() < 1e-7);
            }
        }
        assert!(Sinusoid::new([0.0; 2], [-1.0, 0.0], [1.0; 2], [0.0; 2]).is_err());
        assert!(Sinusoid::new([0.0; 2], [1.0, 0.0], [1.0, f64::NAN], [0.0; 2]).is_err());
    }
}
