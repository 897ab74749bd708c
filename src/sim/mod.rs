//! The simulation: model + integrator + input, stepped one output interval at a time.
//!
//! Synchronous and deterministic: the same configuration and command sequence give the same
//! bits. The state is kept with unwrapped (lifted) angles; callers wrap for display.
//!
//! Integrators (selectable per simulation, see [`Method`]):
//! * `rk4`: one classic RK4 step of `dt` per output interval;
//! * `dopri5`: adaptive Dormand-Prince 5(4); `dt` is the output/control interval, internal steps
//!   are chosen by the error control and the sample is taken from the dense output;
//! * `implicit_midpoint`: one implicit midpoint step of `dt`, applied in the canonical
//!   coordinates (q, p = M(q) qdot) so that it is symplectic for free motion; it conserves the
//!   Clairaut momentum p_theta exactly and keeps the energy error bounded.

mod closed;
mod error;
mod method;
mod sample;
mod simulation;
mod stepper;

pub use crate::ode::{Dopri5, OdeError, StepStats, implicit_midpoint_step, rk4_step};
pub use closed::{ControlLoop, ControlReport};
pub use error::{LoopError, SimError};
pub use method::{MAX_DT, MAX_INTERNAL_STEPS_PER_INTERVAL, MIN_DT, Method};
pub use sample::{Sample, SampleControl};
pub use simulation::{Input, Simulation};

#[cfg(test)]
mod tests;
