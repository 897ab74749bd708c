//! Why a simulation could not be set up or stepped.

use crate::control::ControlError;
use crate::ode::OdeError;

/// Why a simulation step failed. The simulation is left unchanged by a failed step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The integrator failed (non-finite state, no convergence, step-size underflow, work limit).
    #[error(transparent)]
    Ode(#[from] OdeError),
    /// Invalid integrator settings.
    #[error("invalid integrator setting {name}: {reason}")]
    InvalidSetting { name: &'static str, reason: String },
    /// The controller refused to evaluate (e.g. non-finite input).
    #[error("controller failed: {0}")]
    Control(#[from] ControlError),
    /// Invalid controller / reference / plant combination.
    #[error(transparent)]
    Loop(#[from] LoopError),
}

/// Why a controller, reference, plant and control rate do not make a loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The controller tracks a reference and none was given.
    #[error("controller {controller} needs a reference")]
    NeedsReference { controller: &'static str },
    /// A sensor model only makes sense with sampled-data control.
    #[error(
        "a sensor model (noise or quantization) needs a sampled controller: set control_rate_hz"
    )]
    SensorNeedsSampling,
    /// The control rate is not finite and > 0.
    #[error("control_rate_hz must be finite and > 0, got {hz}")]
    InvalidRate { hz: f64 },
    /// The control period is not a whole multiple of the integrator step.
    #[error(
        "the control period 1/control_rate_hz = {period} s must be a whole multiple of the \
         integrator dt = {dt} s"
    )]
    PeriodNotMultiple { period: f64, dt: f64 },
    /// A controller or reference change on an open-loop simulation.
    #[error("open-loop simulation has no {what}")]
    OpenLoop { what: &'static str },
}
