//! [`Plant`]: every realism option together, and the torque path and dynamics through them.

use super::disturbance::Disturbance;
use super::friction::{Friction, StickSlip};
use super::saturation::TorqueLimit;
use super::sensor::Sensor;
use crate::model::{Inertia, State, state_derivative};

/// All realism options; `Plant::default()` is the ideal plant of docs/theory.md (13).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plant {
    pub torque_limit: Option<TorqueLimit>,
    pub friction: Option<Friction>,
    pub disturbance: Disturbance,
    pub sensor: Option<Sensor>,
}

impl Plant {
    /// The torque on the joints: saturate(u_control) + d(t), N m.
    #[inline]
    pub fn applied_torque(&self, t: f64, u_control: [f64; 2]) -> [f64; 2] {
        let u = match &self.torque_limit {
            Some(l) => l.apply(u_control),
            None => u_control,
        };
        let d = self.disturbance.torque(t);
        [u[0] + d[0], u[1] + d[1]]
    }

    /// The saturated control torque alone (what the trajectory reports as applied by the actuator).
    #[inline]
    pub fn saturate(&self, u_control: [f64; 2]) -> [f64; 2] {
        self.torque_limit.map_or(u_control, |l| l.apply(u_control))
    }

    /// d/dt (theta, phi, thetadot, phidot) under the applied torque u, friction mode held.
    #[inline]
    pub fn derivative(&self, inertia: &Inertia, s: &State, u: [f64; 2], mode: &StickSlip) -> State {
        match &self.friction {
            Some(f) => f.derivative(inertia, s, u, mode),
            None => state_derivative(inertia, s, u),
        }
    }

    /// The stick/slip update after each accepted step (see the module docs); the default mode without friction.
    pub fn update_stick(
        &self,
        inertia: &Inertia,
        prev: Option<&State>,
        state: &mut State,
        u: [f64; 2],
        mode: &StickSlip,
    ) -> StickSlip {
        match &self.friction {
            Some(f) => f.update(inertia, prev, state, u, mode),
            None => StickSlip::default(),
        }
    }

    /// The k-th measurement (the true state when no sensor model is set).
    pub fn measure(&self, truth: &State, k: u64) -> State {
        self.sensor.map_or(*truth, |s| s.measure(truth, k))
    }
}

#[cfg(test)]
mod tests {
    use super::super::disturbance::BandLimitedNoise;
    use super::*;
    use crate::control::{ControlContext, Controller, Pid, RefSample};

    #[test]
    fn default_plant_is_ideal_and_saturated_loop_never_exceeds_the_limit() {
        let inertia = Inertia::figure10();
        let ideal = Plant::default();
        let s = State::new(0.1, 0.2, 0.3, 0.4);
        assert_eq!(
            ideal.derivative(&inertia, &s, [1.0, 2.0], &StickSlip::default()),
            state_derivative(&inertia, &s, [1.0, 2.0])
        );
        assert_eq!(ideal.applied_torque(1.0, [1.0, 2.0]), [1.0, 2.0]);
        assert_eq!(ideal.measure(&s, 3), s);
        // A stiff PD through a 0.5 N m limit, Euler-stepped: every applied torque within the limit.
        let plant = Plant {
            torque_limit: Some(TorqueLimit::new([0.5, 0.5]).unwrap()),
            ..Default::default()
        };
        let pid = Pid::new([50.0; 2], [0.0; 2], [5.0; 2]).unwrap();
        let r = RefSample {
            q: [2.0, -1.0],
            ..Default::default()
        };
        let mut x = State::default();
        let mut saturated = 0;
        for k in 0..5_000 {
            let ctx = ControlContext {
                t: 0.0,
                measured: &x,
                reference: &r,
                inertia: &inertia,
                integral: [0.0; 2],
            };
            let u = plant.applied_torque(k as f64 * 1e-3, pid.torque(&ctx).unwrap());
            assert!(u[0].abs() <= 0.5 && u[1].abs() <= 0.5);
            saturated += usize::from(u[0].abs() == 0.5);
            let d = plant
                .derivative(&inertia, &x, u, &StickSlip::default())
                .to_array();
            x = State::from_array(std::array::from_fn(|i| x.to_array()[i] + 1e-3 * d[i]));
        }
        assert!(saturated > 100, "the limit must actually be active");
    }

    /// A sampled-data loop (100 Hz ZOH PD on the measured state) through every option, RK4 at 1 kHz
    /// with the stick/slip protocol of the module docs. Returns the true states.
    fn full_loop(seed: u64) -> Vec<State> {
        let inertia = Inertia::figure10();
        let plant = Plant {
            torque_limit: Some(TorqueLimit::new([2.0, 2.0]).unwrap()),
            friction: Some(Friction::new([0.05, 0.05], [0.2, 0.2], [0.3, 0.3]).unwrap()),
            disturbance: Disturbance::BandLimitedNoise(
                BandLimitedNoise::new([0.1, 0.1], 2.0, seed).unwrap(),
            ),
            sensor: Some(Sensor::new(1e-3, 1e-2, Some(1 << 14), seed).unwrap()),
        };
        let pid = Pid::new([8.0; 2], [0.0; 2], [6.0; 2]).unwrap();
        let r = RefSample {
            q: [1.0, 0.5],
            ..Default::default()
        };
        let dt = 1e-3;
        let mut x = State::default();
        let mut u_c = [0.0; 2];
        let mut mode = StickSlip::default();
        let mut out = Vec::new();
        for k in 0..3_000u64 {
            let t = k as f64 * dt;
            if k % 10 == 0 {
                let m = plant.measure(&x, k / 10);
                let ctx = ControlContext {
                    t,
                    measured: &m,
                    reference: &r,
                    inertia: &inertia,
                    integral: [0.0; 2],
                };
                u_c = pid.torque(&ctx).unwrap();
            }
            if k == 0 {
                mode =
                    plant.update_stick(&inertia, None, &mut x, plant.applied_torque(t, u_c), &mode);
            }
            let f = |tt: f64, s: &State| {
                plant
                    .derivative(&inertia, s, plant.applied_torque(tt, u_c), &mode)
                    .to_array()
            };
            let a = x.to_array();
            let add =
                |d: &[f64; 4], h: f64| State::from_array(std::array::from_fn(|i| a[i] + h * d[i]));
            let k1 = f(t, &x);
            let k2 = f(t + 0.5 * dt, &add(&k1, 0.5 * dt));
            let k3 = f(t + 0.5 * dt, &add(&k2, 0.5 * dt));
            let k4 = f(t + dt, &add(&k3, dt));
            let prev = x;
            x = State::from_array(std::array::from_fn(|i| {
                a[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            }));
            mode = plant.update_stick(
                &inertia,
                Some(&prev),
                &mut x,
                plant.applied_torque(t + dt, u_c),
                &mode,
            );
            out.push(x);
        }
        out
    }

    #[test]
    fn same_seed_replays_bit_for_bit_and_a_different_seed_differs() {
        let (a, b, c) = (full_loop(5), full_loop(5), full_loop(6));
        assert_eq!(a, b);
        assert!(a != c);
        // The loop still does its job: within sensor/friction accuracy of the setpoint.
        let end = a.last().unwrap();
        assert!(
            (end.theta - 1.0).abs() < 0.1 && (end.phi - 0.5).abs() < 0.1,
            "{end:?}"
        );
    }
}
