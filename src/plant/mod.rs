//! Plant realism options (docs/theory.md section 12), all off by default: torque saturation, friction with stiction,
//! disturbance torques and a sensor model; plus the seeded PRNG that drives every random stream.
//!
//! Torque path (N m): controller u_c -> saturation -> + disturbance d(t) -> u (applied to the joints);
//! friction acts inside the dynamics ([`Friction`]). The controller sees [`Sensor::measure`] of the
//! true state; the plant integrates the true state.
//!
//! What a fixed-step simulator does each step (t_n -> t_n + dt), with a [`StickSlip`] `mode` kept beside
//! the ODE state (it is discrete state, not integrated):
//!
//! 1. before the first step: `mode = plant.update_stick(inertia, None, &mut x, u(x), &StickSlip::default())`;
//! 2. integrate with the right-hand side `plant.derivative(inertia, &x, u(x), &mode)`, mode held
//!    fixed in every stage (a stuck axis then has exactly zero velocity and acceleration);
//! 3. after the step: `mode = plant.update_stick(inertia, Some(&x_prev), &mut x_new, u(x_new), &mode)`
//!    (this may set a velocity to exactly 0), and continue with x_new.
//!
//! u(x) is the applied torque ([`Plant::applied_torque`] of the controller's torque at x). An adaptive
//! integrator does the same after each accepted step (the frozen mode makes the right-hand side smooth
//! within a step; a step that straddles a stop is resolved to that step's length). Without friction
//! `update_stick` returns the default mode and changes nothing.

mod disturbance;
mod error;
mod friction;
mod options;
pub mod rng;
mod saturation;
mod sensor;

pub use disturbance::{BandLimitedNoise, Disturbance, NOISE_COMPONENTS};
pub use error::PlantError;
pub use friction::{Friction, StickSlip};
pub use options::Plant;
pub use rng::{SplitMix64, Xoshiro256StarStar};
pub use saturation::TorqueLimit;
pub use sensor::Sensor;
