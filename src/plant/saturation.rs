//! Torque saturation per axis: u_i -> clamp(u_i, -limit_i, limit_i) (N m). A NaN torque stays NaN.

use super::error::PlantError;

/// Actuator limits [theta, phi], each > 0 (infinity = unlimited).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimit {
    limit: [f64; 2],
}

impl TorqueLimit {
    pub fn new(limit: [f64; 2]) -> Result<Self, PlantError> {
        for (i, &value) in limit.iter().enumerate() {
            if value.is_nan() || value <= 0.0 {
                return Err(PlantError::NotPositiveAxis {
                    name: "torque_limit",
                    axis: i,
                    value,
                });
            }
        }
        Ok(Self { limit })
    }
    pub fn limit(&self) -> [f64; 2] {
        self.limit
    }
    #[inline]
    pub fn apply(&self, u: [f64; 2]) -> [f64; 2] {
        [
            u[0].clamp(-self.limit[0], self.limit[0]),
            u[1].clamp(-self.limit[1], self.limit[1]),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn saturation_is_never_exceeded(l0 in 1e-6f64..1e6, l1 in 1e-6f64..1e6, u0 in -1e12f64..1e12, u1 in -1e12f64..1e12) {
            let s = TorqueLimit::new([l0, l1]).unwrap();
            let v = s.apply([u0, u1]);
            prop_assert!(v[0].abs() <= l0 && v[1].abs() <= l1);
            // Inside the limits the torque passes unchanged.
            if u0.abs() <= l0 { prop_assert_eq!(v[0], u0); }
            prop_assert_eq!(s.apply(v), v);
        }
    }

    #[test]
    fn infinite_torques_are_clamped_and_bad_limits_rejected() {
        let s = TorqueLimit::new([1.0, 2.0]).unwrap();
        assert_eq!(s.apply([f64::INFINITY, f64::NEG_INFINITY]), [1.0, -2.0]);
        assert!(TorqueLimit::new([0.0, 1.0]).is_err());
        assert!(TorqueLimit::new([1.0, f64::NAN]).is_err());
        assert!(TorqueLimit::new([-1.0, 1.0]).is_err());
    }
}
