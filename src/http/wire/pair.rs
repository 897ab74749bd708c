//! The one (theta, phi) pair of the API: a configuration, a per-axis value, a torque.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::{MAX_ANGLE, bounded};
use super::problem::ApiError;
use crate::torus::Config;

/// A pair of values, one per axis: `theta` for the outer axis, `phi` for the inner one.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"theta": 0.5, "phi": 0.25}))]
pub struct Pair {
    /// Outer axis.
    pub theta: f64,
    /// Inner axis.
    pub phi: f64,
}

impl Pair {
    /// A pair from an array `[theta, phi]`.
    pub fn of(v: [f64; 2]) -> Self {
        Self {
            theta: v[0],
            phi: v[1],
        }
    }

    /// As an array `[theta, phi]`.
    pub fn arr(self) -> [f64; 2] {
        [self.theta, self.phi]
    }

    /// The pair of a configuration.
    pub fn of_config(c: Config) -> Self {
        Self {
            theta: c.theta,
            phi: c.phi,
        }
    }

    /// Parse as a configuration (angles finite, |angle| <= MAX_ANGLE).
    pub fn config(&self, what: &str) -> Result<Config, ApiError> {
        bounded(&format!("{what}.theta"), self.theta, -MAX_ANGLE, MAX_ANGLE)?;
        bounded(&format!("{what}.phi"), self.phi, -MAX_ANGLE, MAX_ANGLE)?;
        Ok(Config::new(self.theta, self.phi))
    }

    /// Check both components are in [min, max].
    pub fn bounded(&self, what: &str, min: f64, max: f64) -> Result<[f64; 2], ApiError> {
        bounded(&format!("{what}.theta"), self.theta, min, max)?;
        bounded(&format!("{what}.phi"), self.phi, min, max)?;
        Ok(self.arr())
    }
}
