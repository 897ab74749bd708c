//! Disturbance torques d(t) (N m) added to the applied torque after saturation. Each is a pure function
//! of time, so an integrator may evaluate it in every stage, and runs replay bit-for-bit.
//!
//! * constant: d = value;
//! * sinusoid: d_i = amplitude_i sin(2 pi f_i t + phase_i);
//! * band-limited noise: per axis a random-phase multisine
//!   d_i(t) = std_i sqrt(2 / N) sum_j cos(2 pi f_ij t + p_ij),  j = 0..N-1,
//!   with stratified random frequencies f_ij = bandwidth (j + u_ij) / N in [0, bandwidth] and uniform
//!   phases p_ij, all drawn from xoshiro256** seeded by `seed`. Its spectrum lies exactly in
//!   [0, bandwidth_hz], its time-average variance is std_i^2, and by the central limit theorem it is
//!   close to Gaussian for the default N = 64.

use super::error::PlantError;
use super::rng::{SplitMix64, Xoshiro256StarStar};
use std::f64::consts::TAU;

/// Number of sinusoids per axis in band-limited noise.
pub const NOISE_COMPONENTS: usize = 64;

/// A disturbance torque model; `None` by default.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Disturbance {
    #[default]
    None,
    Constant([f64; 2]),
    Sinusoid {
        amplitude: [f64; 2],
        frequency_hz: [f64; 2],
        phase: [f64; 2],
    },
    BandLimitedNoise(BandLimitedNoise),
}

impl Disturbance {
    /// A validated constant disturbance.
    pub fn constant(value: [f64; 2]) -> Result<Self, PlantError> {
        super::error::check_finite2("disturbance.value", value)?;
        Ok(Disturbance::Constant(value))
    }

    /// A validated sinusoidal disturbance (amplitude and frequency >= 0).
    pub fn sinusoid(
        amplitude: [f64; 2],
        frequency_hz: [f64; 2],
        phase: [f64; 2],
    ) -> Result<Self, PlantError> {
        super::error::check_nonneg2("disturbance.amplitude", amplitude)?;
        super::error::check_nonneg2("disturbance.frequency_hz", frequency_hz)?;
        super::error::check_finite2("disturbance.phase", phase)?;
        Ok(Disturbance::Sinusoid {
            amplitude,
            frequency_hz,
            phase,
        })
    }

    /// d(t), N m.
    pub fn torque(&self, t: f64) -> [f64; 2] {
        match self {
            Disturbance::None => [0.0; 2],
            Disturbance::Constant(v) => *v,
            Disturbance::Sinusoid {
                amplitude,
                frequency_hz,
                phase,
            } => {
                std::array::from_fn(|i| amplitude[i] * (TAU * frequency_hz[i] * t + phase[i]).sin())
            }
            Disturbance::BandLimitedNoise(n) => n.torque(t),
        }
    }
}

/// Band-limited noise torque (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BandLimitedNoise {
    std: [f64; 2],
    bandwidth_hz: f64,
    seed: u64,
    /// Angular frequencies (rad/s) and phases, per axis.
    omega: [Vec<f64>; 2],
    phase: [Vec<f64>; 2],
}

impl BandLimitedNoise {
    /// std >= 0 per axis (N m), bandwidth > 0 (Hz), seed: the session seed (mixed with a stream id).
    pub fn new(std: [f64; 2], bandwidth_hz: f64, seed: u64) -> Result<Self, PlantError> {
        super::error::check_nonneg2("disturbance.std", std)?;
        if !bandwidth_hz.is_finite() || bandwidth_hz <= 0.0 {
            return Err(PlantError::NotPositive {
                name: "disturbance.bandwidth_hz",
                value: bandwidth_hz,
            });
        }
        // Stream id 0xD157 keeps this stream independent of the sensor's for the same session seed.
        let mut rng = Xoshiro256StarStar::seed_from_u64(SplitMix64::new(seed ^ 0xD157).next_u64());
        let n = NOISE_COMPONENTS;
        let mut omega = [Vec::with_capacity(n), Vec::with_capacity(n)];
        let mut phase = [Vec::with_capacity(n), Vec::with_capacity(n)];
        for axis in 0..2 {
            for j in 0..n {
                omega[axis].push(TAU * bandwidth_hz * (j as f64 + rng.next_f64()) / n as f64);
                phase[axis].push(TAU * rng.next_f64());
            }
        }
        Ok(Self {
            std,
            bandwidth_hz,
            seed,
            omega,
            phase,
        })
    }

    pub fn std(&self) -> [f64; 2] {
        self.std
    }
    pub fn bandwidth_hz(&self) -> f64 {
        self.bandwidth_hz
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn torque(&self, t: f64) -> [f64; 2] {
        let scale = (2.0 / NOISE_COMPONENTS as f64).sqrt();
        std::array::from_fn(|axis| {
            let sum: f64 = self.omega[axis]
                .iter()
                .zip(&self.phase[axis])
                .map(|(w, p)| (w * t + p).cos())
                .sum();
            self.std[axis] * scale * sum
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_replays_with_the_seed_and_has_the_requested_variance() {
        let a = BandLimitedNoise::new([0.5, 2.0], 5.0, 11).unwrap();
        let b = BandLimitedNoise::new([0.5, 2.0], 5.0, 11).unwrap();
        let c = BandLimitedNoise::new([0.5, 2.0], 5.0, 12).unwrap();
        let ts: Vec<f64> = (0..200).map(|k| 0.013 * k as f64).collect();
        assert!(ts.iter().all(|&t| a.torque(t) == b.torque(t)));
        assert!(ts.iter().filter(|&&t| a.torque(t) != c.torque(t)).count() == ts.len());
        // Time-average of d^2 over 2000 s, sampled at 100 Hz (> 2 x 5 Hz): std^2 up to the cross terms,
        // which are O(1 / (2 pi df T)) with df ~ bandwidth / N.
        let n = 200_000;
        let mut m2 = [0.0; 2];
        for k in 0..n {
            let d = a.torque(0.01 * k as f64);
            m2[0] += d[0] * d[0];
            m2[1] += d[1] * d[1];
        }
        assert!((m2[0] / n as f64 / 0.25 - 1.0).abs() < 0.05);
        assert!((m2[1] / n as f64 / 4.0 - 1.0).abs() < 0.05);
        assert!(BandLimitedNoise::new([0.5, -1.0], 5.0, 1).is_err());
        assert!(BandLimitedNoise::new([0.5, 1.0], 0.0, 1).is_err());
    }

    #[test]
    fn constant_and_sinusoid() {
        assert_eq!(
            Disturbance::constant([0.1, -0.2]).unwrap().torque(3.0),
            [0.1, -0.2]
        );
        let s = Disturbance::sinusoid([1.0, 2.0], [0.25, 0.5], [0.0, 0.0]).unwrap();
        let d = s.torque(1.0);
        assert!((d[0] - 1.0).abs() < 1e-15 && d[1].abs() < 1e-14);
        assert!(Disturbance::sinusoid([-1.0, 0.0], [1.0; 2], [0.0; 2]).is_err());
        assert_eq!(Disturbance::default().torque(1.0), [0.0; 2]);
    }
}
