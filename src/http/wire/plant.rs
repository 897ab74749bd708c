//! Plant realism options on the wire (torque limits, friction, disturbances, sensor model),
//! and their parsing into a core [`Plant`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::{
    MAX_ANGLE, MAX_FREQUENCY_HZ, MAX_GAIN, bounded, bounded2, gains_schema, nonneg_pair_schema,
    phase_schema,
};
use super::pair::Pair;
use super::problem::ApiError;
use crate::plant::{BandLimitedNoise, Disturbance, Friction, Plant, Sensor, TorqueLimit};

/// Viscous + Coulomb friction with stiction.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// Viscous coefficients, N m s / rad.
    #[serde(default)]
    #[schema(schema_with = gains_schema)]
    pub viscous: [f64; 2],
    /// Coulomb (sliding) friction, N m.
    #[serde(default)]
    #[schema(schema_with = gains_schema)]
    pub coulomb: [f64; 2],
    /// Breakaway (static) torque, N m (default, and at least: equal to coulomb; a smaller value
    /// is raised to coulomb with a warning).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = super::bounds::opt_gains_schema)]
    pub breakaway: Option<[f64; 2]>,
}

/// A disturbance torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// Constant, N m.
    #[schema(title = "ConstantDisturbance")]
    Constant {
        /// N m.
        #[schema(minimum = -1e9, maximum = 1e9)]
        theta: f64,
        /// N m.
        #[schema(minimum = -1e9, maximum = 1e9)]
        phi: f64,
    },
    /// amplitude sin(2 pi f t + phase) per axis.
    #[schema(title = "SinusoidDisturbance")]
    Sinusoid {
        /// N m (>= 0).
        #[schema(schema_with = nonneg_pair_schema)]
        amplitude: Pair,
        /// Hz (>= 0).
        #[schema(schema_with = super::bounds::frequency_schema)]
        frequency_hz: Pair,
        /// rad (default 0).
        #[serde(default)]
        #[schema(schema_with = phase_schema)]
        phase: Pair,
    },
    /// Band-limited Gaussian-like noise (a seeded random-phase multisine), standard deviation
    /// `std` per axis up to `bandwidth_hz`.
    #[schema(title = "NoiseDisturbance")]
    Noise {
        /// N m (>= 0).
        #[schema(schema_with = nonneg_pair_schema)]
        std: Pair,
        /// Hz.
        #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
        bandwidth_hz: f64,
    },
}

/// Sensor model: encoder quantization and Gaussian noise (needs `control_rate_hz`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Angle noise standard deviation, rad.
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1e6)]
    pub angle_noise_std: f64,
    /// Rate noise standard deviation, rad/s.
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1e6)]
    pub rate_noise_std: f64,
    /// Encoder counts per revolution (quantization), if any.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "super::integer::opt_u64"
    )]
    #[schema(minimum = 1, maximum = 1_000_000_000_000_u64)]
    pub counts_per_rev: Option<u64>,
}

/// Realism options, all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"torque_limit": [2.0, 2.0], "friction": {"viscous": [0.05, 0.05]}}))]
pub struct PlantSpec {
    /// Actuator torque limits [theta, phi], N m (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = torque_limit_schema)]
    pub torque_limit: Option<[f64; 2]>,
    /// Joint friction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionSpec>,
    /// Disturbance torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<DisturbanceSpec>,
    /// Sensor model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<SensorSpec>,
}

/// Torque limits: each > 0 (a small positive floor stands in for the exclusive minimum).
fn torque_limit_schema() -> utoipa::openapi::Array {
    super::bounds::opt_axis_array(1e-9, MAX_GAIN)
}

/// Stream ids that derive independent seeds from the session seed.
const SENSOR_SEED_STREAM: u64 = 0x5e05_0000_0000_0001;
const NOISE_SEED_STREAM: u64 = 0xd157_0000_0000_0002;

impl PlantSpec {
    /// Build the core plant; its random streams derive from `seed`.
    pub fn build(&self, seed: u64, notes: &mut Vec<String>) -> Result<Plant, ApiError> {
        let g = |name: &str, v: [f64; 2]| bounded2(&format!("plant.{name}"), v, 0.0, MAX_GAIN);
        let mut p = Plant::default();
        if let Some(l) = self.torque_limit {
            bounded2("plant.torque_limit", l, 1e-9, MAX_GAIN)?;
            p.torque_limit = Some(TorqueLimit::new(l)?);
        }
        if let Some(f) = self.friction {
            let mut breakaway = f.breakaway.unwrap_or(f.coulomb);
            for (i, (b, c)) in breakaway.iter_mut().zip(f.coulomb).enumerate() {
                if *b < c {
                    notes.push(format!(
                        "plant.friction.breakaway[{i}] = {b} is below coulomb[{i}] = {c}; static \
                         friction cannot be below sliding friction, so it is taken equal to it"
                    ));
                    *b = c;
                }
            }
            p.friction = Some(Friction::new(
                g("friction.viscous", f.viscous)?,
                g("friction.coulomb", f.coulomb)?,
                g("friction.breakaway", breakaway)?,
            )?);
        }
        if let Some(d) = self.disturbance {
            p.disturbance = match d {
                DisturbanceSpec::Constant { theta, phi } => Disturbance::constant(bounded2(
                    "plant.disturbance",
                    [theta, phi],
                    -MAX_GAIN,
                    MAX_GAIN,
                )?)?,
                DisturbanceSpec::Sinusoid {
                    amplitude,
                    frequency_hz,
                    phase,
                } => Disturbance::sinusoid(
                    amplitude.bounded("plant.disturbance.amplitude", 0.0, MAX_GAIN)?,
                    frequency_hz.bounded(
                        "plant.disturbance.frequency_hz",
                        0.0,
                        MAX_FREQUENCY_HZ,
                    )?,
                    phase.bounded("plant.disturbance.phase", -MAX_ANGLE, MAX_ANGLE)?,
                )?,
                DisturbanceSpec::Noise { std, bandwidth_hz } => {
                    Disturbance::BandLimitedNoise(BandLimitedNoise::new(
                        std.bounded("plant.disturbance.std", 0.0, MAX_GAIN)?,
                        bounded("plant.disturbance.bandwidth_hz", bandwidth_hz, 0.0, 1e6)?,
                        seed ^ NOISE_SEED_STREAM,
                    )?)
                }
            };
        }
        if let Some(s) = self.sensor {
            if let Some(c) = s.counts_per_rev
                && !(1..=1_000_000_000_000).contains(&c)
            {
                return Err(ApiError::invalid(format!(
                    "plant.sensor.counts_per_rev must be in [1, 1e12], got {c}"
                )));
            }
            p.sensor = Some(Sensor::new(
                bounded("plant.sensor.angle_noise_std", s.angle_noise_std, 0.0, 1e6)?,
                bounded("plant.sensor.rate_noise_std", s.rate_noise_std, 0.0, 1e6)?,
                s.counts_per_rev,
                seed ^ SENSOR_SEED_STREAM,
            )?);
        }
        Ok(p)
    }

    /// The echo kept by the session layer (this spec as JSON).
    pub fn echo(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Read an echo back (it was written by [`PlantSpec::echo`]).
    pub fn from_echo(v: &serde_json::Value) -> Self {
        serde_json::from_value(v.clone()).unwrap_or_default()
    }
}
