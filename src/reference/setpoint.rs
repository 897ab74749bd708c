//! Constant setpoint r = (theta, phi), rdot = rddot = 0 (rad).

use super::error::{ReferenceError, finite};
use crate::control::RefSample;

/// A fixed configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub theta: f64,
    pub phi: f64,
}

impl Setpoint {
    pub fn new(theta: f64, phi: f64) -> Result<Self, ReferenceError> {
        finite("setpoint", "theta", theta)?;
        finite("setpoint", "phi", phi)?;
        Ok(Self { theta, phi })
    }
    #[inline]
    pub fn sample(&self) -> RefSample {
        RefSample {
            q: [self.theta, self.phi],
            ..Default::default()
        }
    }
}
