//! The controller of a session on the wire, and its parsing into a core controller
//! (docs/theory.md section 9 gives each law).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::{MAX_GAIN, bounded, bounded2, gains_schema};
use super::problem::ApiError;
use crate::control::{
    AugmentedPd, ComputedTorque, ConstantTorque, Controller, DerivativeMode, GeometricPd,
    GeometricPdFlat, NoControl, Pid, Pointing,
};
use crate::model::Inertia;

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

/// A controller (docs/theory.md section 9). Gains are per axis `[theta, phi]` unless scalar,
/// each in [0, 1e9] in its SI unit; torques in [-1e9, 1e9] N m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
#[schema(example = json!({"type": "pid", "kp": [4.0, 4.0], "ki": [0.5, 0.5], "kd": [3.0, 3.0]}))]
pub enum ControllerSpec {
    /// No torque.
    #[schema(title = "NoController")]
    None,
    /// Constant joint torques, N m.
    #[schema(title = "ConstantTorqueController")]
    ConstantTorque {
        /// Outer axis torque.
        #[schema(minimum = -1e9, maximum = 1e9)]
        theta: f64,
        /// Inner axis torque.
        #[schema(minimum = -1e9, maximum = 1e9)]
        phi: f64,
    },
    /// Joint-space PID, u = -kp e - ki int e - kd edot, e the shortest signed difference
    /// (`unwrapped: true`: the raw difference, to show the wrap pathology).
    #[schema(title = "PidController")]
    Pid {
        /// Proportional gains, N m / rad.
        #[schema(schema_with = gains_schema)]
        kp: [f64; 2],
        /// Integral gains, N m / (rad s) (default 0).
        #[serde(default)]
        #[schema(schema_with = gains_schema)]
        ki: [f64; 2],
        /// Derivative gains, N m s / rad.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
        /// Use e = q - r on the real line.
        #[serde(default)]
        unwrapped: bool,
        /// Derivative on `error` (default) or `measurement`.
        #[serde(default)]
        derivative: DerivativeOn,
        /// Anti-windup clamp on |int e| per axis, rad s, > 0 (default: none).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[schema(schema_with = super::bounds::opt_positive_schema)]
        integral_limit: Option<[f64; 2]>,
    },
    /// Computed torque: u = M(q)(rddot - kp e - kd edot) + C(q, qdot) qdot.
    #[schema(title = "ComputedTorqueController")]
    ComputedTorque {
        /// 1/s^2.
        #[schema(schema_with = gains_schema)]
        kp: [f64; 2],
        /// 1/s.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
    },
    /// Gravity-like pointing, V = -LOS . g with |g| = kp; the reference is a direction (a
    /// configuration reference means "point where it points").
    #[schema(title = "PointingController")]
    Pointing {
        /// Field strength, N m.
        #[schema(minimum = 0.0, maximum = 1e9)]
        kp: f64,
        /// Damping, N m s / rad.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
    },
    /// Augmented PD on T2 with covariant feedforward (docs/theory.md section 9.4).
    #[schema(title = "AugmentedPdController")]
    AugmentedPd {
        /// Stiffness of phi_err = k (2 - cos e_theta - cos e_phi), N m.
        #[schema(minimum = 0.0, maximum = 1e9)]
        k: f64,
        /// Damping, N m s / rad.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
    },
    /// Geometric PD (docs/theory.md sections 9.5, 9.6): u = beta M log_q(r) - alpha M (qdot -
    /// P rdot) + feedforward, with the closed form on flat inertias and the exact log map
    /// otherwise.
    #[schema(title = "GeometricPdController")]
    GeometricPd {
        /// Stiffness, 1/s^2.
        #[schema(minimum = 0.0, maximum = 1e9)]
        beta: f64,
        /// Damping, 1/s.
        #[schema(minimum = 0.0, maximum = 1e9)]
        alpha: f64,
    },
}

impl ControllerSpec {
    /// Build the core controller for `inertia`.
    pub fn build(&self, inertia: &Inertia) -> Result<Arc<dyn Controller>, ApiError> {
        let g = |name: &str, v: [f64; 2]| bounded2(&format!("controller.{name}"), v, 0.0, MAX_GAIN);
        let s = |name: &str, v: f64| bounded(&format!("controller.{name}"), v, 0.0, MAX_GAIN);
        Ok(match self {
            ControllerSpec::None => Arc::new(NoControl),
            ControllerSpec::ConstantTorque { theta, phi } => {
                bounded2("controller.torque", [*theta, *phi], -MAX_GAIN, MAX_GAIN)?;
                Arc::new(ConstantTorque::new([*theta, *phi])?)
            }
            ControllerSpec::Pid {
                kp,
                ki,
                kd,
                unwrapped,
                derivative,
                integral_limit,
            } => {
                let mut p = Pid::new(g("kp", *kp)?, g("ki", *ki)?, g("kd", *kd)?)?
                    .with_unwrapped(*unwrapped)
                    .with_derivative(match derivative {
                        DerivativeOn::Error => DerivativeMode::OnError,
                        DerivativeOn::Measurement => DerivativeMode::OnMeasurement,
                    });
                if let Some(l) = integral_limit {
                    p = p.with_integral_limit(g("integral_limit", *l)?)?;
                }
                Arc::new(p)
            }
            ControllerSpec::ComputedTorque { kp, kd } => {
                Arc::new(ComputedTorque::new(g("kp", *kp)?, g("kd", *kd)?)?)
            }
            ControllerSpec::Pointing { kp, kd } => {
                Arc::new(Pointing::new(s("kp", *kp)?, g("kd", *kd)?)?)
            }
            ControllerSpec::AugmentedPd { k, kd } => {
                Arc::new(AugmentedPd::new(s("k", *k)?, g("kd", *kd)?)?)
            }
            // Flat: the closed form (exact, cheapest); curved: the exact log map.
            ControllerSpec::GeometricPd { beta, alpha } if inertia.is_flat() => {
                check_geometry_range(inertia)?;
                Arc::new(GeometricPdFlat::new(
                    s("beta", *beta)?,
                    s("alpha", *alpha)?,
                )?)
            }
            ControllerSpec::GeometricPd { beta, alpha } => {
                check_geometry_range(inertia)?;
                Arc::new(GeometricPd::new(s("beta", *beta)?, s("alpha", *alpha)?)?)
            }
        })
    }

    /// The echo kept by the session layer (this spec as JSON, defaults filled in).
    pub fn echo(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Read an echo back (it was written by [`ControllerSpec::echo`]).
    pub fn from_echo(v: &serde_json::Value) -> Self {
        serde_json::from_value(v.clone()).unwrap_or(ControllerSpec::None)
    }
}

/// The geometric PD (on a curved inertia) evaluates the exact log map in every integrator
/// stage, so it takes the geometry endpoints' inertia range (each parameter in [1e-2, 1e2]), where a log map
/// costs microseconds to milliseconds rather than seconds.
pub fn check_geometry_range(inertia: &Inertia) -> Result<(), ApiError> {
    use super::bounds::{MAX_GEOMETRY_INERTIA, MIN_GEOMETRY_INERTIA};
    let range = MIN_GEOMETRY_INERTIA..=MAX_GEOMETRY_INERTIA;
    if [inertia.iz(), inertia.jx(), inertia.jy(), inertia.jz()]
        .iter()
        .all(|x| range.contains(x))
    {
        Ok(())
    } else {
        Err(ApiError::invalid(format!(
            "controller.geometric_pd needs every inertia parameter in \
             [{MIN_GEOMETRY_INERTIA:e}, {MAX_GEOMETRY_INERTIA:e}] kg m^2"
        )))
    }
}
