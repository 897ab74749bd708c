//! Test-only closed-loop RK4 (fixed step) for controller checks: the plant is docs/theory.md (13) with the
//! controller evaluated in every stage and the integral states integrated alongside.

use super::law::{ControlContext, Controller, RefSample};
use crate::model::{Inertia, State, forward_dynamics};
use std::f64::consts::TAU;

pub(crate) struct ClosedLoop<'a, F: Fn(f64) -> RefSample> {
    pub controller: &'a dyn Controller,
    pub inertia: &'a Inertia,
    pub reference: F,
    pub disturbance: [f64; 2],
}

impl<'a, F: Fn(f64) -> RefSample> ClosedLoop<'a, F> {
    pub fn new(controller: &'a dyn Controller, inertia: &'a Inertia, reference: F) -> Self {
        Self {
            controller,
            inertia,
            reference,
            disturbance: [0.0; 2],
        }
    }
    pub fn with_disturbance(mut self, d: [f64; 2]) -> Self {
        self.disturbance = d;
        self
    }
    pub fn rhs(&self, t: f64, x: &[f64; 6]) -> [f64; 6] {
        let s = State::new(x[0], x[1], x[2], x[3]);
        let r = (self.reference)(t);
        let ctx = ControlContext {
            t,
            measured: &s,
            reference: &r,
            inertia: self.inertia,
            integral: [x[4], x[5]],
        };
        let u = self.controller.torque(&ctx).expect("controller evaluates");
        let ir = self.controller.integral_rate(&ctx);
        let acc = forward_dynamics(
            self.inertia,
            &s,
            [u[0] + self.disturbance[0], u[1] + self.disturbance[1]],
        );
        [x[2], x[3], acc[0], acc[1], ir[0], ir[1]]
    }
    pub fn step(&self, t: f64, x: &[f64; 6], dt: f64) -> [f64; 6] {
        let add = |a: &[f64; 6], b: &[f64; 6], h: f64| {
            std::array::from_fn::<f64, 6, _>(|i| a[i] + h * b[i])
        };
        let k1 = self.rhs(t, x);
        let k2 = self.rhs(t + 0.5 * dt, &add(x, &k1, 0.5 * dt));
        let k3 = self.rhs(t + 0.5 * dt, &add(x, &k2, 0.5 * dt));
        let k4 = self.rhs(t + dt, &add(x, &k3, dt));
        std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

pub(crate) struct End {
    pub x: [f64; 4],
    pub integral: [f64; 2],
}

/// Integrate `steps` RK4 steps of size dt from `start` (integral states zero) and return the end.
pub(crate) fn simulate<F: Fn(f64) -> RefSample>(
    cl: &ClosedLoop<F>,
    start: State,
    dt: f64,
    steps: usize,
) -> End {
    let s = start.to_array();
    let mut x = [s[0], s[1], s[2], s[3], 0.0, 0.0];
    for k in 0..steps {
        x = cl.step(k as f64 * dt, &x, dt);
    }
    End {
        x: [x[0], x[1], x[2], x[3]],
        integral: [x[4], x[5]],
    }
}

/// As [`simulate`], returning every state [theta, phi, thetadot, phidot] including the start.
pub(crate) fn trajectory<F: Fn(f64) -> RefSample>(
    cl: &ClosedLoop<F>,
    start: State,
    dt: f64,
    steps: usize,
) -> Vec<[f64; 4]> {
    let s = start.to_array();
    let mut x = [s[0], s[1], s[2], s[3], 0.0, 0.0];
    let mut out = vec![s];
    for k in 0..steps {
        x = cl.step(k as f64 * dt, &x, dt);
        out.push([x[0], x[1], x[2], x[3]]);
    }
    out
}

/// Dormand-Prince 5(4) with adaptive steps (Hairer, Norsett, Wanner, Solving ODEs I, Table 5.2 and
/// section II.4 step control), integrating x' = f(t, x) from t0 to t1 at tolerance `tol` (abs = rel).
pub(crate) fn dopri5<const N: usize>(
    f: impl Fn(f64, &[f64; N]) -> [f64; N],
    t0: f64,
    t1: f64,
    x0: [f64; N],
    tol: f64,
) -> [f64; N] {
    const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    const A: [[f64; 6]; 7] = [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    const B: [f64; 7] = [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
        0.0,
    ];
    const BS: [f64; 7] = [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ];
    let (mut t, mut x, mut h) = (t0, x0, 1e-3_f64);
    while t < t1 {
        h = h.min(t1 - t);
        let mut k = [[0.0; N]; 7];
        for s in 0..7 {
            let xs: [f64; N] =
                std::array::from_fn(|i| x[i] + h * (0..s).map(|j| A[s][j] * k[j][i]).sum::<f64>());
            k[s] = f(t + C[s] * h, &xs);
        }
        let xn: [f64; N] =
            std::array::from_fn(|i| x[i] + h * (0..7).map(|j| B[j] * k[j][i]).sum::<f64>());
        let err = (0..N)
            .map(|i| {
                let e = h * (0..7).map(|j| (B[j] - BS[j]) * k[j][i]).sum::<f64>();
                e.abs() / (tol + tol * x[i].abs().max(xn[i].abs()))
            })
            .fold(0.0, f64::max);
        if err <= 1.0 {
            t += h;
            x = xn;
        }
        h *= (0.9 * err.max(1e-10).powf(-0.2)).clamp(0.2, 5.0);
    }
    x
}

/// Analytic solution of e'' + kd e' + kp e = 0 with e(0) = e0, e'(0) = v0.
pub(crate) fn linear_error(kp: f64, kd: f64, e0: f64, v0: f64, t: f64) -> f64 {
    let disc = kd * kd - 4.0 * kp;
    let sigma = -0.5 * kd;
    if disc < 0.0 {
        let w = 0.5 * (-disc).sqrt();
        (sigma * t).exp() * (e0 * (w * t).cos() + (v0 - sigma * e0) / w * (w * t).sin())
    } else if disc > 0.0 {
        let (s1, s2) = (sigma + 0.5 * disc.sqrt(), sigma - 0.5 * disc.sqrt());
        let c1 = (v0 - s2 * e0) / (s1 - s2);
        c1 * (s1 * t).exp() + (e0 - c1) * (s2 * t).exp()
    } else {
        (e0 + (v0 - sigma * e0) * t) * (sigma * t).exp()
    }
}

/// r(t) = center + amp sin(2 pi f t + phase) per axis, with analytic derivatives.
pub(crate) fn sinusoid(t: f64) -> RefSample {
    let (c, a, f, p) = ([0.3, -0.2], [0.8, 0.6], [0.25, 0.4], [0.1, 1.0]);
    let mut r = RefSample::default();
    for i in 0..2 {
        let w = TAU * f[i];
        let arg = w * t + p[i];
        r.q[i] = c[i] + a[i] * arg.sin();
        r.qdot[i] = a[i] * w * arg.cos();
        r.qddot[i] = -a[i] * w * w * arg.sin();
    }
    r
}
