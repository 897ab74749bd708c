//! Controllers of docs/theory.md section 9 behind one trait.
//!
//! Conventions (all controllers): q = (theta, phi) in rad, qdot in rad/s, torque u = (u_theta, u_phi)
//! in N m; the tracking error is e = q - r taken as the shortest signed angle difference per
//! coordinate ([`crate::torus::shortest_diff`], in (-pi, pi]) unless a controller says otherwise;
//! edot = qdot - rdot. Gains are per axis [theta, phi] unless documented as a scalar.
//!
//! A controller is a pure function of its [`ControlContext`], so a simulator may evaluate it in every
//! integrator stage. Internal integral states (PID) live in the simulator's ODE state: the simulator
//! passes them in `ControlContext::integral` and integrates [`Controller::integral_rate`].

mod augmented_pd;
mod computed_torque;
mod constant_torque;
mod dispatch;
mod geometric_pd;
mod geometric_pd_flat;
mod law;
mod none;
mod pid;
mod pointing;
#[cfg(test)]
pub(crate) mod testing;

pub use augmented_pd::AugmentedPd;
pub use computed_torque::ComputedTorque;
pub use constant_torque::ConstantTorque;
pub use dispatch::{Law, StageLaw};
pub use geometric_pd::GeometricPd;
pub use geometric_pd_flat::GeometricPdFlat;
pub use law::{
    ControlContext, ControlError, Controller, Potential, RefSample, Scratch, TrackingError,
    tracking_error, wrapped_error,
};
pub use none::NoControl;
pub use pid::{DerivativeMode, Pid};
pub use pointing::{Pointing, TargetTrig, pointing_error_angle};
