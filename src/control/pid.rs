//! PID in joint coordinates (docs/theory.md section 9.1): u = -Kp e - Ki I - Kd edot, per axis.
//!
//! * e = q - r: the shortest signed difference in (-pi, pi] per axis (default), or, with
//!   `unwrapped = true`, the raw difference on the real line (reproduces the wrap pathology of the
//!   article's "Circular corridor revisited" sidebar: the tracker goes the long way round).
//! * edot: [`DerivativeMode::OnError`] (default) uses qdot - rdot; [`DerivativeMode::OnMeasurement`]
//!   uses qdot only (no derivative kick when the reference jumps or moves).
//! * I = integral of e (rad s), held by the simulator in `ControlContext::integral`; its rate is e,
//!   except that anti-windup stops integration outward once |I_i| >= integral_limit_i, and the torque
//!   uses I clamped to [-limit, limit].
//!
//! Units: kp N m/rad, ki N m/(rad s), kd N m s/rad.

use super::law::{
    ControlContext, ControlError, Controller, check_inputs, check_nonneg2, q_qdot, wrapped_error,
};

/// Which derivative the D term acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DerivativeMode {
    /// edot = qdot - rdot (docs/theory.md section 9.1).
    #[default]
    OnError,
    /// edot = qdot (derivative on measurement).
    OnMeasurement,
}

/// Per-axis PID controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    kp: [f64; 2],
    ki: [f64; 2],
    kd: [f64; 2],
    unwrapped: bool,
    derivative: DerivativeMode,
    integral_limit: [f64; 2],
}

const NAME: &str = "pid";

impl Pid {
    /// Wrapped error, derivative on error, no integral clamp. Gains finite and >= 0.
    pub fn new(kp: [f64; 2], ki: [f64; 2], kd: [f64; 2]) -> Result<Self, ControlError> {
        check_nonneg2(NAME, "kp", kp)?;
        check_nonneg2(NAME, "ki", ki)?;
        check_nonneg2(NAME, "kd", kd)?;
        Ok(Self {
            kp,
            ki,
            kd,
            unwrapped: false,
            derivative: DerivativeMode::OnError,
            integral_limit: [f64::INFINITY; 2],
        })
    }

    /// Use the raw difference q - r on the real line instead of the shortest one.
    pub fn with_unwrapped(mut self, unwrapped: bool) -> Self {
        self.unwrapped = unwrapped;
        self
    }

    /// Choose what the D term differentiates.
    pub fn with_derivative(mut self, mode: DerivativeMode) -> Self {
        self.derivative = mode;
        self
    }

    /// Anti-windup: |I_i| is held at or below `limit_i` (rad s); must be > 0 (infinity = no clamp).
    pub fn with_integral_limit(mut self, limit: [f64; 2]) -> Result<Self, ControlError> {
        for (i, &value) in limit.iter().enumerate() {
            if value.is_nan() {
                return Err(ControlError::NonFinite {
                    controller: NAME,
                    name: "integral_limit",
                    axis: Some(i),
                    value,
                });
            }
            if value <= 0.0 {
                return Err(ControlError::NotPositive {
                    controller: NAME,
                    name: "integral_limit",
                    axis: Some(i),
                    value,
                });
            }
        }
        self.integral_limit = limit;
        Ok(self)
    }

    pub fn kp(&self) -> [f64; 2] {
        self.kp
    }
    pub fn ki(&self) -> [f64; 2] {
        self.ki
    }
    pub fn kd(&self) -> [f64; 2] {
        self.kd
    }
    pub fn unwrapped(&self) -> bool {
        self.unwrapped
    }
    pub fn derivative(&self) -> DerivativeMode {
        self.derivative
    }
    pub fn integral_limit(&self) -> [f64; 2] {
        self.integral_limit
    }

    /// The position error this controller uses.
    #[inline]
    pub fn error(&self, q: [f64; 2], r: [f64; 2]) -> [f64; 2] {
        if self.unwrapped {
            // Deliberately the raw difference on the real line (the `unwrapped` option).
            [q[0] - r[0], q[1] - r[1]]
        } else {
            wrapped_error(q, r)
        }
    }

    /// [`Controller::torque`] and [`Controller::integral_rate`] in one evaluation (the error
    /// computed once): exactly their bits.
    #[inline(always)]
    pub fn torque_and_rate(
        &self,
        ctx: &ControlContext,
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        check_inputs(NAME, ctx)?;
        let (q, qdot) = q_qdot(ctx.measured);
        let e = self.error(q, ctx.reference.q);
        let (mut u, mut rate) = ([0.0; 2], [0.0; 2]);
        for i in 0..2 {
            let edot = match self.derivative {
                DerivativeMode::OnError => qdot[i] - ctx.reference.qdot[i],
                DerivativeMode::OnMeasurement => qdot[i],
            };
            let lim = self.integral_limit[i];
            let z = ctx.integral[i];
            u[i] = -self.kp[i] * e[i] - self.ki[i] * z.clamp(-lim, lim) - self.kd[i] * edot;
            let winding_up = (z >= lim && e[i] > 0.0) || (z <= -lim && e[i] < 0.0);
            rate[i] = if winding_up || !e[i].is_finite() {
                0.0
            } else {
                e[i]
            };
        }
        Ok((u, rate))
    }
}

impl Controller for Pid {
    #[inline(always)]
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        check_inputs(NAME, ctx)?;
        let (q, qdot) = q_qdot(ctx.measured);
        let e = self.error(q, ctx.reference.q);
        let mut u = [0.0; 2];
        for i in 0..2 {
            let edot = match self.derivative {
                DerivativeMode::OnError => qdot[i] - ctx.reference.qdot[i],
                DerivativeMode::OnMeasurement => qdot[i],
            };
            let lim = self.integral_limit[i];
            let integ = ctx.integral[i].clamp(-lim, lim);
            u[i] = -self.kp[i] * e[i] - self.ki[i] * integ - self.kd[i] * edot;
        }
        Ok(u)
    }

    #[inline]
    fn integral_rate(&self, ctx: &ControlContext) -> [f64; 2] {
        let (q, _) = q_qdot(ctx.measured);
        let e = self.error(q, ctx.reference.q);
        let mut rate = [0.0; 2];
        for i in 0..2 {
            let lim = self.integral_limit[i];
            let integ = ctx.integral[i];
            let winding_up = (integ >= lim && e[i] > 0.0) || (integ <= -lim && e[i] < 0.0);
            rate[i] = if winding_up || !e[i].is_finite() {
                0.0
            } else {
                e[i]
            };
        }
        rate
    }

    fn name(&self) -> &'static str {
        NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::law::{ControlError, RefSample};
    use crate::control::testing::{ClosedLoop, simulate};
    use crate::model::{Inertia, State};
    use std::f64::consts::PI;

    #[test]
    fn bad_gains_rejected() {
        assert!(matches!(
            Pid::new([-1.0, 1.0], [0.0; 2], [1.0; 2]),
            Err(ControlError::Negative {
                name: "kp",
                axis: Some(0),
                ..
            })
        ));
        assert!(matches!(
            Pid::new([1.0; 2], [0.0, f64::NAN], [1.0; 2]),
            Err(ControlError::NonFinite {
                name: "ki",
                axis: Some(1),
                ..
            })
        ));
        assert!(Pid::new([1.0; 2], [0.0; 2], [f64::INFINITY, 1.0]).is_err());
        let msg = Pid::new([1.0, -2.0], [0.0; 2], [1.0; 2])
            .unwrap_err()
            .to_string();
        assert_eq!(msg, "pid: gain kp[phi] must be >= 0, got -2");
        let p = Pid::new([1.0; 2], [1.0; 2], [1.0; 2]).unwrap();
        assert!(p.clone().with_integral_limit([0.0, 1.0]).is_err());
        assert!(p.with_integral_limit([f64::NAN, 1.0]).is_err());
    }

    #[test]
    fn pd_on_a_flat_torus_matches_the_damped_oscillator() {
        // Flat inertia (jz = jx): a thetaddot + kd thetadot + kp (theta - 1) = 0 with a = iz + jx = 3,
        // kp = 3, kd = 6 -> critically damped, double root s = -1: e(t) = -(1 + t) e^{-t} from e(0) = -1.
        let inertia = Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap();
        let pid = Pid::new([3.0, 4.0], [0.0; 2], [6.0, 8.0]).unwrap();
        let r = RefSample {
            q: [1.0, 0.5],
            ..Default::default()
        };
        let end = simulate(
            &ClosedLoop::new(&pid, &inertia, |_| r),
            State::default(),
            1e-3,
            10_000,
        );
        let t: f64 = 10.0;
        let e_theta = -(1.0 + t) * (-t).exp();
        // phi: jy = 4, kp = 4, kd = 8: s^2 + 2 s + 1, same shape from e(0) = -0.5.
        let e_phi = -0.5 * (1.0 + t) * (-t).exp();
        assert!(
            (end.x[0] - 1.0 - e_theta).abs() < 1e-9,
            "{}",
            end.x[0] - 1.0 - e_theta
        );
        assert!((end.x[1] - 0.5 - e_phi).abs() < 1e-9);
    }

    #[test]
    fn pd_rk4_matches_an_independent_dopri5_on_the_figure10_torus() {
        // The reference case: ki = 0, kp = kd = 4, (0, 0) at rest -> setpoint (1, 0.5), RK4 dt = 1e-3 for 10 s
        // against Dormand-Prince 5(4) at tolerance 1e-12.
        let inertia = Inertia::figure10();
        let pid = Pid::new([4.0; 2], [0.0; 2], [4.0; 2]).unwrap();
        let r = RefSample {
            q: [1.0, 0.5],
            ..Default::default()
        };
        let cl = ClosedLoop::new(&pid, &inertia, |_| r);
        let end = simulate(&cl, State::default(), 1e-3, 10_000);
        let x = crate::control::testing::dopri5(|t, x| cl.rhs(t, x), 0.0, 10.0, [0.0; 6], 1e-12);
        for (i, (rk4, dp)) in end.x.iter().zip(&x).enumerate() {
            assert!((rk4 - dp).abs() < 1e-9, "component {i}: {rk4} vs {dp}");
        }
        assert!((x[0] - 1.0).abs() < 1e-2 && (x[1] - 0.5).abs() < 1e-2);
    }

    #[test]
    fn unwrapped_goes_the_long_way_wrapped_crosses_the_seam() {
        let inertia = Inertia::figure10();
        let r = RefSample {
            q: [-PI + 0.1, 0.0],
            ..Default::default()
        };
        let start = State::new(PI - 0.1, 0.0, 0.0, 0.0);
        for unwrapped in [true, false] {
            let pid = Pid::new([4.0; 2], [0.0; 2], [4.0; 2])
                .unwrap()
                .with_unwrapped(unwrapped);
            let cl = ClosedLoop::new(&pid, &inertia, |_| r);
            let traj = crate::control::testing::trajectory(&cl, start, 1e-3, 20_000);
            let thetas: Vec<f64> = traj.iter().map(|x| x[0]).collect();
            let passes_zero = thetas.windows(2).any(|w| w[0] * w[1] <= 0.0);
            let max_theta = thetas.iter().cloned().fold(f64::MIN, f64::max);
            let last = *thetas.last().unwrap();
            if unwrapped {
                // theta runs down from pi - 0.1 through 0 to -pi + 0.1 (raw), 2 pi - 0.2 rad of travel.
                assert!(passes_zero, "unwrapped PID must pass through theta = 0");
                assert!((last - (-PI + 0.1)).abs() < 1e-3);
            } else {
                // The wrapped PID moves up through pi (the seam) to pi + 0.1 = -pi + 0.1 on the circle.
                assert!(!passes_zero, "wrapped PID must not pass through theta = 0");
                assert!(max_theta > PI, "wrapped PID must cross the seam theta = pi");
                assert!(crate::torus::shortest_diff(last, -PI + 0.1).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn integral_removes_constant_disturbance_and_clamp_limits_it() {
        // theta axis under a constant disturbance d = 0.5 N m: at rest the integral must reach
        // I = d / ki exactly (u = -ki I = -d). With a clamp below that, the integral stops at the limit.
        let inertia = Inertia::new(1.0, 1.0, 1.0, 1.0).unwrap();
        let pid = Pid::new([4.0; 2], [2.0; 2], [4.0; 2]).unwrap();
        let r = RefSample::default();
        let cl = ClosedLoop::new(&pid, &inertia, |_| r).with_disturbance([0.5, 0.0]);
        let end = simulate(&cl, State::default(), 1e-2, 6_000);
        assert!(
            end.x[0].abs() < 1e-6,
            "steady-state error removed: {}",
            end.x[0]
        );
        assert!((end.integral[0] - 0.25).abs() < 1e-6);
        let clamped = pid.with_integral_limit([0.1, 0.1]).unwrap();
        let cl = ClosedLoop::new(&clamped, &inertia, |_| r).with_disturbance([0.5, 0.0]);
        let end = simulate(&cl, State::default(), 1e-2, 6_000);
        assert!(
            end.integral[0] <= 0.1 + 1e-3 && end.integral[0] > 0.099,
            "{}",
            end.integral[0]
        );
        // With I at the limit, the steady state is kp e = d - ki lim: e = (0.5 - 0.2) / 4.
        assert!((end.x[0] - 0.075).abs() < 1e-6, "{}", end.x[0]);
    }

    #[test]
    fn derivative_on_measurement_ignores_rdot() {
        let inertia = Inertia::figure10();
        let s = State::new(0.0, 0.0, 0.0, 0.0);
        let r = RefSample {
            q: [0.0; 2],
            qdot: [1.0, 2.0],
            qddot: [0.0; 2],
        };
        let ctx = ControlContext {
            t: 0.0,
            measured: &s,
            reference: &r,
            inertia: &inertia,
            integral: [0.0; 2],
        };
        let p = Pid::new([1.0; 2], [0.0; 2], [3.0; 2]).unwrap();
        assert_eq!(p.torque(&ctx).unwrap(), [3.0, 6.0]);
        let m = p.with_derivative(DerivativeMode::OnMeasurement);
        assert_eq!(m.torque(&ctx).unwrap(), [0.0, 0.0]);
    }
}
