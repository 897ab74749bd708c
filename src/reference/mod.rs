//! References (desired motions) for the controllers (docs/theory.md sections 9 and 14).
//!
//! Every reference maps time t (s) and the current configuration (needed only by [`Direction`], which
//! picks the preimage nearest to it) to a [`RefSample`] (rad, rad/s, rad/s^2).

mod direction;
mod error;
mod motion;
mod samples;
mod setpoint;
mod sinusoid;
mod waypoints;

pub use direction::{Direction, Preimage};
pub use error::{MAX_REFERENCE_POINTS, ReferenceError};
pub use motion::Reference;
pub use samples::Samples;
pub use setpoint::Setpoint;
pub use sinusoid::Sinusoid;
pub use waypoints::{Waypoint, Waypoints};

pub use crate::control::RefSample;
