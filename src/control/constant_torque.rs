//! Constant torque: u = (u_theta, u_phi), N m, independent of state and reference.

use super::law::{ControlContext, ControlError, Controller};

/// An open-loop constant torque, finite on both axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantTorque {
    torque: [f64; 2],
}

impl ConstantTorque {
    pub fn new(torque: [f64; 2]) -> Result<Self, ControlError> {
        for (i, &value) in torque.iter().enumerate() {
            if !value.is_finite() {
                return Err(ControlError::NonFinite {
                    controller: "constant_torque",
                    name: "torque",
                    axis: Some(i),
                    value,
                });
            }
        }
        Ok(Self { torque })
    }
    pub fn value(&self) -> [f64; 2] {
        self.torque
    }
}

impl Controller for ConstantTorque {
    #[inline(always)]
    fn torque(&self, _ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        Ok(self.torque)
    }
    fn name(&self) -> &'static str {
        "constant_torque"
    }
    fn open_loop_torque(&self) -> Option<[f64; 2]> {
        Some(self.torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn rejects_non_finite() {
        assert!(ConstantTorque::new([f64::NAN, 0.0]).is_err());
        assert!(ConstantTorque::new([0.0, f64::NEG_INFINITY]).is_err());
        assert_eq!(
            ConstantTorque::new([1.0, -2.0]).unwrap().value(),
            [1.0, -2.0]
        );
    }
}
