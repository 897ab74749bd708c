//! No control: u = 0.

use super::law::{ControlContext, ControlError, Controller};

/// The zero controller (free motion: geodesics, docs/theory.md section 5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoControl;

impl Controller for NoControl {
    #[inline(always)]
    fn torque(&self, _ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        Ok([0.0; 2])
    }
    fn name(&self) -> &'static str {
        "none"
    }
    fn open_loop_torque(&self) -> Option<[f64; 2]> {
        Some([0.0; 2])
    }
}
