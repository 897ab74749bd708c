//! Augmented PD on T2 (docs/theory.md section 9.4; article Theorem 1 with (45), (56)-(59)).
//!
//! Configuration error (potential) phi_err = k (2 - cos(theta - theta_r) - cos(phi - phi_r))  [J],
//! Euclidean transport in coordinates, constant positive-(semi)definite diagonal Kd:
//!
//!   u = -k (sin(theta - theta_r), sin(phi - phi_r)) - Kd (qdot - rdot) + M(q) (rddot + Gamma(q)(qdot, rdot)),
//!
//! the last term being the covariant derivative of rdot along q (feedforward (45)); Gamma(q)(v, w)^i =
//! Gamma^i_jk v^j w^k with the Christoffel symbols (T3) of docs/theory.md section 3. The closed loop has the
//! strict Lyapunov-like function W = 1/2 edot^T M edot + phi_err with dW/dt = -edot^T Kd edot.
//! k is the article's alpha in (56) (N m, stiffness); kd in N m s/rad. Angle differences through
//! `shortest_diff` (sin is 2 pi-periodic, so wrapping changes only rounding).

use super::law::{
    Checked, ControlContext, ControlError, Controller, Potential, RefSample, check_nonneg,
    check_nonneg2, checked_error, wrapped_error,
};
use crate::model::christoffel_with_cos;

/// The augmented PD tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedPd {
    k: f64,
    kd: [f64; 2],
}

const NAME: &str = "augmented_pd";

impl AugmentedPd {
    /// Stiffness k >= 0 (N m) and damping kd >= 0 per axis (N m s/rad), all finite.
    pub fn new(k: f64, kd: [f64; 2]) -> Result<Self, ControlError> {
        check_nonneg(NAME, "k", k)?;
        check_nonneg2(NAME, "kd", kd)?;
        Ok(Self { k, kd })
    }
    pub fn k(&self) -> f64 {
        self.k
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
        let Checked { q, qdot, e } = checked_error(NAME, ctx)?;
        let r = ctx.reference;
        let gamma = christoffel_with_cos(ctx.inertia, q[1], cos_phi).contract(qdot, r.qdot);
        let m = [ctx.inertia.a_of_cos(cos_phi), ctx.inertia.jy()];
        Ok(std::array::from_fn(|i| {
            -self.k * e[i].sin() - self.kd[i] * (qdot[i] - r.qdot[i])
                + m[i] * (r.qddot[i] + gamma[i])
        }))
    }
}

impl Controller for AugmentedPd {
    #[inline(always)]
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        self.torque_at(ctx, ctx.measured.phi.sin_cos())
    }

    fn potential(&self, q: [f64; 2], r: &RefSample) -> Option<Potential> {
        let e = wrapped_error(q, r.q);
        let (s0, c0) = e[0].sin_cos();
        let (s1, c1) = e[1].sin_cos();
        let k = self.k;
        Some(Potential {
            value: k * (2.0 - c0 - c1),
            gradient: [k * s0, k * s1],
            hessian: [[k * c0, 0.0], [0.0, k * c1]],
        })
    }

    fn has_smooth_potential(&self) -> bool {
        true
    }

    fn name(&self) -> &'static str {
        NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::testing::{ClosedLoop, sinusoid, trajectory};
    use crate::model::{Inertia, State, kinetic_energy};

    #[test]
    fn tracks_a_sinusoid_on_a_non_flat_inertia() {
        for inertia in [
            Inertia::figure10(),
            Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap(),
        ] {
            let c = AugmentedPd::new(20.0, [12.0, 12.0]).unwrap();
            let dt = 1e-3;
            let traj = trajectory(
                &ClosedLoop::new(&c, &inertia, sinusoid),
                State::new(2.0, -1.0, 0.0, 0.5),
                dt,
                30_000,
            );
            let mut worst_tail: f64 = 0.0;
            for (k, x) in traj.iter().enumerate().skip(25_000) {
                let r = sinusoid(k as f64 * dt);
                let e = crate::control::law::wrapped_error([x[0], x[1]], r.q);
                worst_tail = worst_tail.max(e[0].abs()).max(e[1].abs());
            }
            assert!(
                worst_tail < 1e-6,
                "tracking error after transient {worst_tail}"
            );
        }
    }

    #[test]
    fn lyapunov_function_decreases_at_rate_edot_kd_edot() {
        // W = 1/2 edot^T M edot + phi_err; dW/dt = -edot^T Kd edot (Theorem 1). Integrate that rate
        // along the RK4 trajectory (trapezoid) and compare with the change in W.
        let inertia = Inertia::figure10();
        let c = AugmentedPd::new(5.0, [1.0, 2.0]).unwrap();
        let dt = 1e-3;
        let traj = trajectory(
            &ClosedLoop::new(&c, &inertia, sinusoid),
            State::new(1.0, 2.0, 0.3, -0.2),
            dt,
            4_000,
        );
        let w_and_rate = |k: usize| {
            let x = traj[k];
            let r = sinusoid(k as f64 * dt);
            let edot = State::new(x[0], x[1], x[2] - r.qdot[0], x[3] - r.qdot[1]);
            let w = kinetic_energy(&inertia, &edot) + c.potential([x[0], x[1]], &r).unwrap().value;
            (
                w,
                -(c.kd[0] * edot.theta_dot.powi(2) + c.kd[1] * edot.phi_dot.powi(2)),
            )
        };
        let mut integral = 0.0;
        for k in 0..4_000 {
            integral += 0.5 * dt * (w_and_rate(k).1 + w_and_rate(k + 1).1);
        }
        let dw = w_and_rate(4_000).0 - w_and_rate(0).0;
        assert!(
            (dw - integral).abs() < 1e-5,
            "dW = {dw}, integral of rate = {integral}"
        );
        assert!(dw < -0.1);
    }

    #[test]
    fn bad_gains_rejected() {
        assert!(AugmentedPd::new(-1.0, [1.0; 2]).is_err());
        assert!(AugmentedPd::new(1.0, [1.0, f64::NAN]).is_err());
    }
}
