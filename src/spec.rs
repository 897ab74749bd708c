//! Wire forms of controllers, references and plant options (serde + OpenAPI schemas) and their
//! parsing into validated core objects. They sit below `session` so a session can keep the specs
//! it was given and echo them back; `http` re-exports them.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::control::{
    AugmentedPd, ComputedTorque, ConstantTorque, Controller, DerivativeMode, GeometricPd,
    GeometricPdFlat, NoControl, Pid, Pointing,
};
use crate::model::Inertia;
use crate::plant::{BandLimitedNoise, Disturbance, Friction, Plant, Sensor, TorqueLimit};
use crate::reference::{Direction, Reference, Samples, Setpoint, Sinusoid, Waypoint, Waypoints};

/// A pair of per-axis values.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Outer axis.
    pub theta: f64,
    /// Inner axis.
    pub phi: f64,
}

impl Axes {
    fn arr(self) -> [f64; 2] {
        [self.theta, self.phi]
    }
}

/// Which signal the PID derivative acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DerivativeOn {
    /// edot = qdot - rdot (default).
    #[default]
    Error,
    /// edot = qdot (no derivative kick on reference steps).
    Measurement,
}

/// A controller (docs/theory.md section 9). Gains are per axis `[theta, phi]` unless scalar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// No torque.
    None,
    /// Constant joint torques, N m.
    ConstantTorque {
        /// Outer axis torque.
        theta: f64,
        /// Inner axis torque.
        phi: f64,
    },
    /// Joint-space PID, u = -kp e - ki int e - kd edot, e the shortest signed difference
    /// (`unwrapped: true`: the raw difference, to show the wrap pathology).
    Pid {
        /// Proportional gains, N m / rad.
        kp: [f64; 2],
        /// Integral gains, N m / (rad s).
        #[serde(default)]
        ki: [f64; 2],
        /// Derivative gains, N m s / rad.
        kd: [f64; 2],
        /// Use e = q - r on the real line.
        #[serde(default)]
        unwrapped: bool,
        /// Derivative on `error` (default) or `measurement`.
        #[serde(default)]
        derivative: DerivativeOn,
        /// Anti-windup clamp on |int e| per axis, rad s (default: none).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        integral_limit: Option<[f64; 2]>,
    },
    /// Computed torque: u = M(q)(rddot - kp e - kd edot) + C(q, qdot) qdot.
    ComputedTorque {
        /// 1/s^2.
        kp: [f64; 2],
        /// 1/s.
        kd: [f64; 2],
    },
    /// Gravity-like pointing, V = -LOS . g with |g| = kp; the reference is a direction (a
    /// configuration reference means "point where it points").
    Pointing {
        /// Field strength, N m.
        kp: f64,
        /// Damping, N m s / rad.
        kd: [f64; 2],
    },
    /// Augmented PD on T2 with covariant feedforward (docs/theory.md section 9.4).
    AugmentedPd {
        /// Stiffness of phi_err = k (2 - cos e_theta - cos e_phi), N m.
        k: f64,
        /// Damping, N m s / rad.
        kd: [f64; 2],
    },
    /// Geometric PD (docs/theory.md sections 9.5, 9.6): u = beta M log_q(r) - alpha M (qdot - P rdot) + feedforward,
    /// with the closed form on flat inertias and the exact log map otherwise.
    GeometricPd {
        /// Stiffness, 1/s^2.
        beta: f64,
        /// Damping, 1/s.
        alpha: f64,
    },
}

impl ControllerSpec {
    /// Build the controller for `inertia`.
    pub fn build(&self, inertia: &Inertia) -> Result<Arc<dyn Controller>, String> {
        let e = |e: crate::control::ControlError| e.to_string();
        Ok(match self {
            ControllerSpec::None => Arc::new(NoControl),
            ControllerSpec::ConstantTorque { theta, phi } => {
                Arc::new(ConstantTorque::new([*theta, *phi]).map_err(e)?)
            }
            ControllerSpec::Pid {
                kp,
                ki,
                kd,
                unwrapped,
                derivative,
                integral_limit,
            } => {
                let mut p = Pid::new(*kp, *ki, *kd)
                    .map_err(e)?
                    .with_unwrapped(*unwrapped)
                    .with_derivative(match derivative {
                        DerivativeOn::Error => DerivativeMode::OnError,
                        DerivativeOn::Measurement => DerivativeMode::OnMeasurement,
                    });
                if let Some(l) = integral_limit {
                    p = p.with_integral_limit(*l).map_err(e)?;
                }
                Arc::new(p)
            }
            ControllerSpec::ComputedTorque { kp, kd } => {
                Arc::new(ComputedTorque::new(*kp, *kd).map_err(e)?)
            }
            ControllerSpec::Pointing { kp, kd } => Arc::new(Pointing::new(*kp, *kd).map_err(e)?),
            ControllerSpec::AugmentedPd { k, kd } => {
                Arc::new(AugmentedPd::new(*k, *kd).map_err(e)?)
            }
            // Flat: the closed form (exact, cheapest); curved: the exact log map.
            ControllerSpec::GeometricPd { beta, alpha } if inertia.is_flat() => {
                Arc::new(GeometricPdFlat::new(*beta, *alpha).map_err(e)?)
            }
            ControllerSpec::GeometricPd { beta, alpha } => {
                Arc::new(GeometricPd::new(*beta, *alpha).map_err(e)?)
            }
        })
    }

    /// True for the open-loop inputs (no feedback).
    pub fn is_open_loop(&self) -> bool {
        matches!(
            self,
            ControllerSpec::None | ControllerSpec::ConstantTorque { .. }
        )
    }
}

/// One waypoint of a setpoint-to-setpoint maneuver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// rad.
    pub theta: f64,
    /// rad.
    pub phi: f64,
    /// How long this setpoint is held before the next, s (the last is held for ever).
    pub hold: f64,
}

/// A reference (desired motion).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// A fixed configuration.
    Setpoint {
        /// rad.
        theta: f64,
        /// rad.
        phi: f64,
    },
    /// r(t) = center + amplitude sin(2 pi f t + phase) per axis, analytic rdot and rddot.
    Sinusoid {
        /// rad.
        center: Axes,
        /// rad.
        amplitude: Axes,
        /// Hz.
        frequency_hz: Axes,
        /// rad.
        #[serde(default)]
        phase: Axes,
    },
    /// Setpoints switched in order after their hold times (Figure 17).
    Waypoints {
        /// At least one.
        points: Vec<WaypointSpec>,
    },
    /// Time-stamped angles, interpolated by cubic Hermite (continuous first derivative).
    Samples {
        /// Strictly increasing times, s.
        t: Vec<f64>,
        /// rad.
        theta: Vec<f64>,
        /// rad.
        phi: Vec<f64>,
    },
    /// A LOS target on S2: azimuth alpha and elevation psi, rad. The pointing controller uses
    /// it directly; the others get the preimage configuration nearest to the current one.
    Direction {
        /// rad.
        azimuth: f64,
        /// rad, in [-pi/2, pi/2].
        elevation: f64,
    },
}

/// Most points a samples or waypoints reference may have.
pub const MAX_REFERENCE_POINTS: usize = 10_000;

impl ReferenceSpec {
    /// Build the reference.
    pub fn build(&self) -> Result<Reference, String> {
        let e = |e: crate::reference::ReferenceError| e.to_string();
        Ok(match self {
            ReferenceSpec::Setpoint { theta, phi } => {
                Reference::Setpoint(Setpoint::new(*theta, *phi).map_err(e)?)
            }
            ReferenceSpec::Sinusoid {
                center,
                amplitude,
                frequency_hz,
                phase,
            } => Reference::Sinusoid(
                Sinusoid::new(
                    center.arr(),
                    amplitude.arr(),
                    frequency_hz.arr(),
                    phase.arr(),
                )
                .map_err(e)?,
            ),
            ReferenceSpec::Waypoints { points } => {
                if points.len() > MAX_REFERENCE_POINTS {
                    return Err(format!("waypoints: at most {MAX_REFERENCE_POINTS} points"));
                }
                let pts = points
                    .iter()
                    .map(|p| Waypoint {
                        q: [p.theta, p.phi],
                        hold: p.hold,
                    })
                    .collect();
                Reference::Waypoints(Waypoints::new(pts).map_err(e)?)
            }
            ReferenceSpec::Samples { t, theta, phi } => {
                if t.len() > MAX_REFERENCE_POINTS {
                    return Err(format!("samples: at most {MAX_REFERENCE_POINTS} points"));
                }
                Reference::Samples(Samples::new(t.clone(), theta.clone(), phi.clone()).map_err(e)?)
            }
            ReferenceSpec::Direction { azimuth, elevation } => {
                if elevation.abs() > std::f64::consts::FRAC_PI_2 {
                    return Err(format!(
                        "direction: elevation must be in [-pi/2, pi/2], got {elevation}"
                    ));
                }
                Reference::Direction(Direction::new(*azimuth, *elevation).map_err(e)?)
            }
        })
    }
}

/// Viscous + Coulomb friction with stiction.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// Viscous coefficients, N m s / rad.
    #[serde(default)]
    pub viscous: [f64; 2],
    /// Coulomb (sliding) friction, N m.
    #[serde(default)]
    pub coulomb: [f64; 2],
    /// Breakaway (static) torque, N m, >= coulomb (default: equal to coulomb).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakaway: Option<[f64; 2]>,
}

/// A disturbance torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// Constant, N m.
    Constant {
        /// N m.
        theta: f64,
        /// N m.
        phi: f64,
    },
    /// amplitude sin(2 pi f t + phase) per axis.
    Sinusoid {
        /// N m.
        amplitude: Axes,
        /// Hz.
        frequency_hz: Axes,
        /// rad.
        #[serde(default)]
        phase: Axes,
    },
    /// Band-limited Gaussian-like noise (a seeded random-phase multisine), standard deviation
    /// `std` per axis up to `bandwidth_hz`.
    Noise {
        /// N m.
        std: Axes,
        /// Hz.
        bandwidth_hz: f64,
    },
}

/// Sensor model: encoder quantization and Gaussian noise (needs `control_rate_hz`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Angle noise standard deviation, rad.
    #[serde(default)]
    pub angle_noise_std: f64,
    /// Rate noise standard deviation, rad/s.
    #[serde(default)]
    pub rate_noise_std: f64,
    /// Encoder counts per revolution (quantization), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counts_per_rev: Option<u64>,
}

/// Realism options, all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Actuator torque limits [theta, phi], N m (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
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

/// Stream ids that derive independent seeds from the session seed.
const SENSOR_SEED_STREAM: u64 = 0x5e05_0000_0000_0001;
const NOISE_SEED_STREAM: u64 = 0xd157_0000_0000_0002;

impl PlantSpec {
    /// True when every option is off.
    pub fn is_ideal(&self) -> bool {
        *self == PlantSpec::default()
    }

    /// Build the plant; random streams derive from `seed`.
    pub fn build(&self, seed: u64) -> Result<Plant, String> {
        let e = |e: crate::plant::PlantError| e.to_string();
        let mut p = Plant::default();
        if let Some(l) = self.torque_limit {
            p.torque_limit = Some(TorqueLimit::new(l).map_err(e)?);
        }
        if let Some(f) = self.friction {
            let breakaway = f.breakaway.unwrap_or(f.coulomb);
            p.friction = Some(Friction::new(f.viscous, f.coulomb, breakaway).map_err(e)?);
        }
        if let Some(d) = self.disturbance {
            p.disturbance = match d {
                DisturbanceSpec::Constant { theta, phi } => {
                    Disturbance::constant([theta, phi]).map_err(e)?
                }
                DisturbanceSpec::Sinusoid {
                    amplitude,
                    frequency_hz,
                    phase,
                } => Disturbance::sinusoid(amplitude.arr(), frequency_hz.arr(), phase.arr())
                    .map_err(e)?,
                DisturbanceSpec::Noise { std, bandwidth_hz } => Disturbance::BandLimitedNoise(
                    BandLimitedNoise::new(std.arr(), bandwidth_hz, seed ^ NOISE_SEED_STREAM)
                        .map_err(e)?,
                ),
            };
        }
        if let Some(s) = self.sensor {
            p.sensor = Some(
                Sensor::new(
                    s.angle_noise_std,
                    s.rate_noise_std,
                    s.counts_per_rev,
                    seed ^ SENSOR_SEED_STREAM,
                )
                .map_err(e)?,
            );
        }
        Ok(p)
    }
}
