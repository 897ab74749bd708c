//! Sensor model: the measured state the controller sees, from the true state.
//!
//!   angle_m = Q(angle + n_a),  rate_m = rate + n_r,   n_a ~ N(0, angle_noise_std^2), n_r ~ N(0, rate_noise_std^2),
//!
//! with Q the encoder quantizer Q(x) = round(x / delta) delta, delta = 2 pi / counts_per_rev (rad), when
//! counts_per_rev is set (round to nearest: the quantization error is in [-delta/2, delta/2]). Angles stay
//! unwrapped. The noise of the k-th measurement is drawn from [`super::rng::stream`] with (seed, sensor stream id, k)
//! alone, so measurement k is the same whatever happened before (bit-for-bit replay). The simulator
//! numbers its measurements (e.g. the control sample index of a sampled-data controller).

use super::error::PlantError;
use super::rng::stream;
use crate::model::State;
use std::f64::consts::TAU;

const SENSOR_STREAM: u64 = 0x5E50;

/// Encoder quantization and Gaussian noise on angles (rad) and rates (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    angle_noise_std: f64,
    rate_noise_std: f64,
    counts_per_rev: Option<u64>,
    seed: u64,
}

impl Sensor {
    pub fn new(
        angle_noise_std: f64,
        rate_noise_std: f64,
        counts_per_rev: Option<u64>,
        seed: u64,
    ) -> Result<Self, PlantError> {
        for (name, value) in [
            ("sensor.angle_noise_std", angle_noise_std),
            ("sensor.rate_noise_std", rate_noise_std),
        ] {
            if !value.is_finite() {
                return Err(PlantError::NonFinite {
                    name,
                    axis: None,
                    value,
                });
            }
            if value < 0.0 {
                return Err(PlantError::Negative {
                    name,
                    axis: None,
                    value,
                });
            }
        }
        if counts_per_rev == Some(0) {
            return Err(PlantError::NotPositive {
                name: "sensor.counts_per_rev",
                value: 0.0,
            });
        }
        Ok(Self {
            angle_noise_std,
            rate_noise_std,
            counts_per_rev,
            seed,
        })
    }

    pub fn angle_noise_std(&self) -> f64 {
        self.angle_noise_std
    }
    pub fn rate_noise_std(&self) -> f64 {
        self.rate_noise_std
    }
    pub fn counts_per_rev(&self) -> Option<u64> {
        self.counts_per_rev
    }

    /// The encoder quantum delta = 2 pi / counts (rad), if quantized.
    pub fn quantum(&self) -> Option<f64> {
        self.counts_per_rev.map(|c| TAU / c as f64)
    }

    /// The k-th measurement of the true state.
    pub fn measure(&self, truth: &State, k: u64) -> State {
        let mut rng = stream(self.seed, SENSOR_STREAM, k);
        let mut n = [0.0; 4];
        for x in &mut n {
            *x = rng.next_normal();
        }
        let quantize = |x: f64| match self.quantum() {
            Some(d) => (x / d).round() * d,
            None => x,
        };
        State::new(
            quantize(truth.theta + self.angle_noise_std * n[0]),
            quantize(truth.phi + self.angle_noise_std * n[1]),
            truth.theta_dot + self.rate_noise_std * n[2],
            truth.phi_dot + self.rate_noise_std * n[3],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_error_is_at_most_half_a_count() {
        let s = Sensor::new(0.0, 0.0, Some(4096), 0).unwrap();
        let d = TAU / 4096.0;
        for k in 0..1000 {
            let truth = State::new(-7.0 + 0.0137 * k as f64, 0.3 + 0.001 * k as f64, 0.5, -0.5);
            let m = s.measure(&truth, k);
            assert!((m.theta - truth.theta).abs() <= 0.5 * d + 1e-15);
            assert!((m.phi - truth.phi).abs() <= 0.5 * d + 1e-15);
            assert!(((m.theta / d).round() * d - m.theta).abs() < 1e-12);
            assert_eq!((m.theta_dot, m.phi_dot), (0.5, -0.5));
        }
    }

    #[test]
    fn noise_has_the_requested_std_and_replays_with_the_seed() {
        let s = Sensor::new(1e-3, 2e-2, None, 99).unwrap();
        let truth = State::new(1.0, 2.0, 3.0, 4.0);
        let n = 20_000;
        let (mut va, mut vr) = (0.0, 0.0);
        for k in 0..n {
            let m = s.measure(&truth, k);
            va += (m.theta - 1.0).powi(2) + (m.phi - 2.0).powi(2);
            vr += (m.theta_dot - 3.0).powi(2) + (m.phi_dot - 4.0).powi(2);
        }
        // 2n samples each: relative standard error of the variance sqrt(2 / 2n) = 0.007.
        assert!((va / (2 * n) as f64 / 1e-6 - 1.0).abs() < 0.03);
        assert!((vr / (2 * n) as f64 / 4e-4 - 1.0).abs() < 0.03);
        let same = Sensor::new(1e-3, 2e-2, None, 99).unwrap();
        let other = Sensor::new(1e-3, 2e-2, None, 100).unwrap();
        assert!((0..100).all(|k| s.measure(&truth, k) == same.measure(&truth, k)));
        assert!((0..100).all(|k| s.measure(&truth, k) != other.measure(&truth, k)));
        assert!(Sensor::new(-1.0, 0.0, None, 0).is_err());
        assert!(Sensor::new(0.0, f64::NAN, None, 0).is_err());
        assert!(Sensor::new(0.0, 0.0, Some(0), 0).is_err());
    }
}
