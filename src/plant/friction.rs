//! Joint friction: viscous + Coulomb with stiction, as a stick/slip state machine.
//!
//! Per axis i, with the drive torque tau_i = u_i - (C(q, qdot) qdot)_i (applied torque minus the
//! Coriolis/centrifugal term of (13), i.e. what would accelerate the joint without friction), and the
//! discrete per-axis mode held in [`StickSlip`]:
//!
//! * sliding in direction s_i = +-1: friction f_i = b_i v_i + c_i s_i (N m), acceleration
//!   (tau_i - f_i) / M_ii. The direction is frozen between updates (not sgn(v) evaluated in every
//!   stage: that would chatter when v passes through zero inside a step and never let it cross);
//! * stuck: v_i == 0 and the acceleration is exactly 0, whatever the torque.
//!
//! Transitions happen only in [`Friction::update`], which the simulator calls once per accepted step
//! (and once before the first step), outside the integrator stages:
//!
//! * stuck -> sliding when |tau_i| > breakaway_i (strictly), in direction sgn(tau_i);
//! * sliding -> stopped when v_i changed sign during the step or now opposes s_i (or |v_i| <=
//!   velocity_tolerance, default 0); a stopped axis sticks if |tau_i| <= breakaway_i (velocity set to
//!   exactly 0), otherwise it keeps sliding with s_i = sgn(v_i) (sgn(tau_i) if v_i == 0).
//!
//! Between updates the mode is constant, so every stage of a fixed-step integrator sees a smooth
//! right-hand side ([`Friction::derivative`]) and a stuck joint's position and velocity stay bit-for-bit
//! constant (both derivatives are exactly 0). The stop instant is resolved to one step (the velocity
//! overshoots zero by at most (c + |tau|) dt / M_ii before it is reset). Units: b in N m s/rad, c and
//! breakaway in N m. Requires breakaway_i >= c_i >= 0.

use super::error::PlantError;
use crate::model::{Inertia, State, coriolis};

/// The discrete friction mode per axis [theta, phi], kept by the simulator beside the ODE state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StickSlip {
    /// The axis is stuck (velocity held at exactly 0).
    pub stuck: [bool; 2],
    /// Direction +-1 of the Coulomb force's opposing motion while sliding (0: none yet, e.g. no friction).
    pub direction: [f64; 2],
}

/// Viscous, Coulomb and breakaway coefficients per axis [theta, phi].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    viscous: [f64; 2],
    coulomb: [f64; 2],
    breakaway: [f64; 2],
    velocity_tolerance: f64,
}

impl Friction {
    pub fn new(
        viscous: [f64; 2],
        coulomb: [f64; 2],
        breakaway: [f64; 2],
    ) -> Result<Self, PlantError> {
        for (name, v) in [
            ("viscous", viscous),
            ("coulomb", coulomb),
            ("breakaway", breakaway),
        ] {
            for (i, &value) in v.iter().enumerate() {
                if !value.is_finite() {
                    return Err(PlantError::NonFinite {
                        name,
                        axis: Some(i),
                        value,
                    });
                }
                if value < 0.0 {
                    return Err(PlantError::Negative {
                        name,
                        axis: Some(i),
                        value,
                    });
                }
            }
        }
        for i in 0..2 {
            if breakaway[i] < coulomb[i] {
                return Err(PlantError::BreakawayBelowCoulomb {
                    axis: i,
                    breakaway: breakaway[i],
                    coulomb: coulomb[i],
                });
            }
        }
        Ok(Self {
            viscous,
            coulomb,
            breakaway,
            velocity_tolerance: 0.0,
        })
    }

    /// |v| at or below this (rad/s) counts as a stop in [`Friction::update`] (default 0: only exact
    /// zeros and sign changes).
    pub fn with_velocity_tolerance(mut self, tol: f64) -> Result<Self, PlantError> {
        if !tol.is_finite() || tol < 0.0 {
            return Err(PlantError::Negative {
                name: "velocity_tolerance",
                axis: None,
                value: tol,
            });
        }
        self.velocity_tolerance = tol;
        Ok(self)
    }

    pub fn viscous(&self) -> [f64; 2] {
        self.viscous
    }
    pub fn coulomb(&self) -> [f64; 2] {
        self.coulomb
    }
    pub fn breakaway(&self) -> [f64; 2] {
        self.breakaway
    }

    /// tau = u - C(q, qdot) qdot, N m.
    #[inline]
    pub fn drive_torque(inertia: &Inertia, s: &State, u: [f64; 2]) -> [f64; 2] {
        let c = coriolis(inertia, s);
        [u[0] - c[0], u[1] - c[1]]
    }

    /// The friction torque on each sliding axis (0 on stuck axes, where it is whatever holds them).
    #[inline]
    pub fn friction_torque(&self, v: [f64; 2], mode: &StickSlip) -> [f64; 2] {
        std::array::from_fn(|i| {
            if mode.stuck[i] {
                0.0
            } else {
                self.viscous[i] * v[i] + self.coulomb[i] * mode.direction[i]
            }
        })
    }

    /// Joint accelerations (rad/s^2) under applied torque u (N m, after saturation and disturbance) with
    /// the mode held: 0 on stuck axes, (tau_i - f_i) / M_ii on sliding ones.
    #[inline]
    pub fn acceleration(
        &self,
        inertia: &Inertia,
        s: &State,
        u: [f64; 2],
        mode: &StickSlip,
    ) -> [f64; 2] {
        let tau = Self::drive_torque(inertia, s, u);
        let f = self.friction_torque([s.theta_dot, s.phi_dot], mode);
        let m = [inertia.a(s.phi), inertia.jy()];
        std::array::from_fn(|i| {
            if mode.stuck[i] {
                0.0
            } else {
                (tau[i] - f[i]) / m[i]
            }
        })
    }

    /// d/dt (theta, phi, thetadot, phidot) with the mode held (stuck axes: both exactly 0).
    #[inline]
    pub fn derivative(&self, inertia: &Inertia, s: &State, u: [f64; 2], mode: &StickSlip) -> State {
        let acc = self.acceleration(inertia, s, u, mode);
        let v0 = if mode.stuck[0] { 0.0 } else { s.theta_dot };
        let v1 = if mode.stuck[1] { 0.0 } else { s.phi_dot };
        State::new(v0, v1, acc[0], acc[1])
    }

    /// The stick/slip transition, once per accepted step. `prev` is the state at the start of the step
    /// just taken (None before the first step), `state` the state at its end (stopped velocities are set
    /// to exactly 0 in place), `u` the applied torque at `state` (what the next step starts with), `mode`
    /// the mode used during the step. Returns the mode for the next step.
    pub fn update(
        &self,
        inertia: &Inertia,
        prev: Option<&State>,
        state: &mut State,
        u: [f64; 2],
        mode: &StickSlip,
    ) -> StickSlip {
        let v = [state.theta_dot, state.phi_dot];
        let pv = prev.map(|p| [p.theta_dot, p.phi_dot]);
        let candidate: [bool; 2] = std::array::from_fn(|i| {
            mode.stuck[i]
                || v[i].abs() <= self.velocity_tolerance
                || pv.is_some_and(|p| p[i] * v[i] < 0.0)
                || v[i] * mode.direction[i] < 0.0
        });
        let mut trial = *state;
        if candidate[0] {
            trial.theta_dot = 0.0;
        }
        if candidate[1] {
            trial.phi_dot = 0.0;
        }
        let tau = Self::drive_torque(inertia, &trial, u);
        let mut next = StickSlip::default();
        for i in 0..2 {
            next.stuck[i] = candidate[i] && tau[i].abs() <= self.breakaway[i];
            let zero_velocity = next.stuck[i] || mode.stuck[i];
            if zero_velocity {
                if i == 0 {
                    state.theta_dot = 0.0;
                } else {
                    state.phi_dot = 0.0;
                }
            }
            let vi = if zero_velocity { 0.0 } else { v[i] };
            next.direction[i] = if next.stuck[i] {
                0.0
            } else if vi != 0.0 {
                vi.signum()
            } else if tau[i] != 0.0 {
                tau[i].signum()
            } else {
                0.0
            };
        }
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fixed-step RK4 of the friction plant under constant torque, with `update` after every step.
    fn run(
        f: &Friction,
        inertia: &Inertia,
        mut s: State,
        u: [f64; 2],
        dt: f64,
        steps: usize,
    ) -> (State, [bool; 2], Vec<State>) {
        let mut mode = f.update(inertia, None, &mut s, u, &StickSlip::default());
        let mut traj = vec![s];
        for _ in 0..steps {
            let held = mode;
            let d = |x: &State| f.derivative(inertia, x, u, &held).to_array();
            let x = s.to_array();
            let add =
                |k: &[f64; 4], h: f64| State::from_array(std::array::from_fn(|i| x[i] + h * k[i]));
            let k1 = d(&s);
            let k2 = d(&add(&k1, 0.5 * dt));
            let k3 = d(&add(&k2, 0.5 * dt));
            let k4 = d(&add(&k3, dt));
            let prev = s;
            s = State::from_array(std::array::from_fn(|i| {
                x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            }));
            mode = f.update(inertia, Some(&prev), &mut s, u, &mode);
            traj.push(s);
        }
        (s, mode.stuck, traj)
    }

    fn friction() -> Friction {
        Friction::new([0.1, 0.1], [0.6, 0.6], [1.0, 1.0]).unwrap()
    }

    #[test]
    fn holds_exactly_below_breakaway() {
        let inertia = Inertia::figure10();
        let start = State::new(0.3, 0.2, 0.0, 0.0);
        let (end, stuck, traj) = run(&friction(), &inertia, start, [0.99, -0.8], 1e-3, 2_000);
        assert_eq!(stuck, [true, true]);
        assert!(
            traj.iter().all(|s| *s == start),
            "a stuck joint must not move at all"
        );
        assert_eq!(end, start);
    }

    #[test]
    fn releases_above_breakaway_with_the_closed_form_velocity() {
        // theta breaks away (1.2 > 1), phi stays stuck (|0.5 + a'/2 thetadot^2| < 1 for these speeds),
        // so a = a(0.2) is constant and a thetaddot = 1.2 - 0.6 - 0.1 thetadot:
        // thetadot(t) = 6 (1 - exp(-0.1 t / a)).
        let inertia = Inertia::figure10();
        let start = State::new(0.3, 0.2, 0.0, 0.0);
        let dt = 1e-3;
        let (end, stuck, _) = run(&friction(), &inertia, start, [1.2, 0.5], dt, 2_000);
        assert_eq!(stuck, [false, true]);
        let a = inertia.a(0.2);
        let t: f64 = 2.0;
        assert!((end.theta_dot - 6.0 * (1.0 - (-0.1 * t / a).exp())).abs() < 1e-10);
        assert_eq!((end.phi, end.phi_dot), (0.2, 0.0));
    }

    #[test]
    fn a_sliding_joint_stops_where_the_closed_form_says_and_stays_stuck() {
        // No torque, thetadot(0) = 1: a v' = -0.1 v - 0.6 until v = 0 at t* = (a / 0.1) ln(1 + 0.1 / 0.6);
        // travel = (a / b)(v0 + c / b)(1 - exp(-b t* / a)) - (c / b) t*.
        let inertia = Inertia::figure10();
        let start = State::new(0.0, 0.2, 1.0, 0.0);
        let (b, c, v0) = (0.1, 0.6, 1.0);
        let a = inertia.a(0.2);
        let t_star = (a / b) * (1.0 + b * v0 / c).ln();
        let travel = (a / b) * (v0 + c / b) * (1.0 - (-b * t_star / a).exp()) - (c / b) * t_star;
        let (end, stuck, traj) = run(&friction(), &inertia, start, [0.0, 0.0], 1e-3, 10_000);
        assert_eq!(stuck, [true, true]);
        assert_eq!(end.theta_dot, 0.0);
        assert!(
            (end.theta - travel).abs() < 1e-6,
            "{} vs {travel}",
            end.theta
        );
        let k_stop = traj.iter().position(|s| s.theta_dot == 0.0).unwrap();
        assert!((k_stop as f64 * 1e-3 - t_star).abs() <= 1e-3 + 1e-12);
        assert!(traj[k_stop..].iter().all(|s| *s == end));
    }

    #[test]
    fn validation() {
        assert!(Friction::new([0.0; 2], [1.0; 2], [0.5, 1.0]).is_err());
        assert!(Friction::new([-0.1, 0.0], [0.0; 2], [0.0; 2]).is_err());
        assert!(Friction::new([0.0; 2], [f64::NAN, 0.0], [1.0; 2]).is_err());
    }
}
