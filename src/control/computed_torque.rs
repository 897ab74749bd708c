//! Computed torque on T2 (docs/theory.md section 9.2; article sidebar (S6)-(S9)):
//!
//! u = M(q) (rddot - Kp e - Kd edot) + C(q, qdot) qdot,  e = shortest_diff(q, r), edot = qdot - rdot,
//!
//! which cancels the dynamics (13) exactly, so that in coordinates eddot + Kd edot + Kp e = 0 per axis
//! (while |e_i| < pi; the error jumps by 2 pi where it crosses the seam at e_i = pi).
//! Units: kp 1/s^2, kd 1/s (they are multiplied by M). Uses the model's own inertia (ctx.inertia).

use super::law::{Checked, ControlContext, ControlError, Controller, check_nonneg2, checked_error};
use crate::model::inverse_dynamics_with_cos;

/// Computed-torque tracker with per-axis kp (1/s^2) and kd (1/s), both finite and >= 0.
#[derive(Debug, Clone, PartialEq)]
pub struct ComputedTorque {
    kp: [f64; 2],
    kd: [f64; 2],
}

const NAME: &str = "computed_torque";

impl ComputedTorque {
    pub fn new(kp: [f64; 2], kd: [f64; 2]) -> Result<Self, ControlError> {
        check_nonneg2(NAME, "kp", kp)?;
        check_nonneg2(NAME, "kd", kd)?;
        Ok(Self { kp, kd })
    }
    pub fn kp(&self) -> [f64; 2] {
        self.kp
    }
    pub fn kd(&self) -> [f64; 2] {
        self.kd
    }

    /// [`Controller::torque`] given (sin phi, cos phi) of the measured phi (the same bits).
    #[inline(always)]
    pub fn torque_at(
        &self,
        ctx: &ControlContext,
        (_, cos_phi): (f64, f64),
    ) -> Result<[f64; 2], ControlError> {
        let Checked { qdot, e, .. } = checked_error(NAME, ctx)?;
        let r = ctx.reference;
        let acc: [f64; 2] = std::array::from_fn(|i| {
            r.qddot[i] - self.kp[i] * e[i] - self.kd[i] * (qdot[i] - r.qdot[i])
        });
        Ok(inverse_dynamics_with_cos(
            ctx.inertia,
            ctx.measured,
            acc,
            cos_phi,
        ))
    }
}

impl Controller for ComputedTorque {
    #[inline(always)]
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        self.torque_at(ctx, ctx.measured.phi.sin_cos())
    }
    fn name(&self) -> &'static str {
        NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::testing::{ClosedLoop, linear_error, sinusoid, trajectory};
    use crate::model::{Inertia, State};

    #[test]
    fn error_obeys_the_linear_error_system() {
        // Non-flat (figure 10) and a D < 0 set; one underdamped and one overdamped axis.
        let (kp, kd) = ([4.0, 9.0], [2.0, 10.0]);
        let ct = ComputedTorque::new(kp, kd).unwrap();
        for inertia in [
            Inertia::figure10(),
            Inertia::new(1.0, 3.0, 2.0, 0.5).unwrap(),
        ] {
            let start = State::new(0.3 + 0.5, -0.4, 0.2, -0.3);
            let r0 = sinusoid(0.0);
            let e0 = [start.theta - r0.q[0], start.phi - r0.q[1]];
            let v0 = [start.theta_dot - r0.qdot[0], start.phi_dot - r0.qdot[1]];
            let dt = 1e-3;
            let traj = trajectory(&ClosedLoop::new(&ct, &inertia, sinusoid), start, dt, 10_000);
            let mut worst: f64 = 0.0;
            for (k, x) in traj.iter().enumerate().step_by(50) {
                let t = k as f64 * dt;
                let r = sinusoid(t);
                for i in 0..2 {
                    let e = crate::torus::shortest_diff(x[i], r.q[i]);
                    worst = worst.max((e - linear_error(kp[i], kd[i], e0[i], v0[i], t)).abs());
                }
            }
            assert!(worst < 1e-7, "max deviation from analytic error {worst}");
        }
    }

    #[test]
    fn bad_gains_rejected() {
        assert!(ComputedTorque::new([1.0, -0.1], [1.0; 2]).is_err());
        assert!(ComputedTorque::new([1.0; 2], [f64::NAN, 1.0]).is_err());
    }
}
