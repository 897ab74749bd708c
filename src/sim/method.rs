//! Integration methods and their settings.

use super::error::SimError;

/// Integration method and its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Classic RK4 with fixed step `dt`.
    Rk4 { dt: f64 },
    /// Adaptive Dormand-Prince 5(4); `dt` is the output interval.
    Dopri5 { dt: f64, rtol: f64, atol: f64 },
    /// Symplectic implicit midpoint with fixed step `dt`.
    ImplicitMidpoint { dt: f64 },
}

/// Largest accepted output interval / step, s.
pub const MAX_DT: f64 = 1.0e3;
/// Smallest accepted output interval / step, s.
pub const MIN_DT: f64 = 1.0e-9;
/// Internal adaptive steps allowed per output interval.
pub const MAX_INTERNAL_STEPS_PER_INTERVAL: u64 = 1_000_000;

impl Method {
    /// The output interval (= step for the fixed-step methods).
    pub fn dt(&self) -> f64 {
        match *self {
            Method::Rk4 { dt } | Method::Dopri5 { dt, .. } | Method::ImplicitMidpoint { dt } => dt,
        }
    }

    /// The wire name of the method.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 { .. } => "rk4",
            Method::Dopri5 { .. } => "dopri5",
            Method::ImplicitMidpoint { .. } => "implicit_midpoint",
        }
    }

    /// Check the settings: MIN_DT <= dt <= MAX_DT; for dopri5 1e-14 <= rtol <= 1 and 0 <= atol <= 1
    /// (atol > 0 or rtol > 0).
    pub fn validate(&self) -> Result<(), SimError> {
        let dt = self.dt();
        if !dt.is_finite() || !(MIN_DT..=MAX_DT).contains(&dt) {
            return Err(SimError::InvalidSetting {
                name: "dt",
                reason: format!("must be finite and in [{MIN_DT:e}, {MAX_DT}] s, got {dt}"),
            });
        }
        if let Method::Dopri5 { rtol, atol, .. } = *self {
            if !rtol.is_finite() || !(1e-14..=1.0).contains(&rtol) {
                return Err(SimError::InvalidSetting {
                    name: "rtol",
                    reason: format!("must be in [1e-14, 1], got {rtol}"),
                });
            }
            if !atol.is_finite() || !(0.0..=1.0).contains(&atol) {
                return Err(SimError::InvalidSetting {
                    name: "atol",
                    reason: format!("must be in [0, 1], got {atol}"),
                });
            }
        }
        Ok(())
    }
}
