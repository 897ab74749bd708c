//! [`Simulation`]: the open-loop fast path and the closed loop behind one stepper.

use std::sync::Arc;

use super::closed::{Closed, ControlLoop, ControlReport};
use super::error::{LoopError, SimError};
use super::method::{MAX_INTERNAL_STEPS_PER_INTERVAL, Method};
use super::sample::{Sample, SampleControl};
use crate::control::Controller;
use crate::model::{Inertia, State, state_derivative};
use crate::ode::{Dopri5, OdeError, StepStats, implicit_midpoint_step, rk4_step};
use crate::plant::Plant;
use crate::reference::Reference;

/// The torque input of a simulation. Controllers plug in here.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Input {
    /// Free motion.
    #[default]
    None,
    /// A constant joint torque (u_theta, u_phi), N m.
    ConstantTorque([f64; 2]),
}

impl Input {
    /// The torque at time `t` in state `s`.
    #[inline]
    pub fn torque(&self, _t: f64, _s: &State) -> [f64; 2] {
        match *self {
            Input::None => [0.0; 2],
            Input::ConstantTorque(u) => u,
        }
    }
}

/// A deterministic simulation of the double gimbal.
#[derive(Debug, Clone)]
pub struct Simulation {
    inertia: Inertia,
    method: Method,
    input: Input,
    t0: f64,
    /// Output intervals completed since `t0` (time is t0 + n dt, without accumulation drift).
    n: u64,
    state: State,
    dopri: Option<Dopri5<4>>,
    stats: StepStats,
    /// The closed-loop machinery; `None` for open-loop inputs on the ideal plant (the fast path).
    closed: Option<Box<Closed>>,
}

/// Fixed-point tolerance of the implicit midpoint solve (relative, per component).
const MIDPOINT_TOL: f64 = 1e-15;
const MIDPOINT_MAX_ITER: u32 = 100;

impl Simulation {
    /// A simulation at time `t0` in `state` (validated settings, finite state).
    pub fn new(
        inertia: Inertia,
        method: Method,
        input: Input,
        t0: f64,
        state: State,
    ) -> Result<Self, SimError> {
        method.validate()?;
        if !state.is_finite() || !t0.is_finite() {
            return Err(OdeError::NonFinite { t: t0 }.into());
        }
        let dopri = match method {
            Method::Dopri5 { rtol, atol, .. } => {
                Some(Dopri5::new(t0, state.to_array(), rtol, atol))
            }
            _ => None,
        };
        Ok(Self {
            inertia,
            method,
            input,
            t0,
            n: 0,
            state,
            dopri,
            stats: StepStats::default(),
            closed: None,
        })
    }

    /// A closed-loop simulation: `control` steers the (possibly non-ideal) `plant`.
    pub fn with_control(
        inertia: Inertia,
        method: Method,
        control: ControlLoop,
        plant: Plant,
        t0: f64,
        state: State,
    ) -> Result<Self, SimError> {
        let mut sim = Self::new(inertia, method, Input::None, t0, state)?;
        sim.dopri = None;
        let mut closed = Closed::new(&inertia, &method, control, plant, t0, &state)?;
        closed.init(&inertia, t0, &mut sim.state)?;
        sim.closed = Some(Box::new(closed));
        Ok(sim)
    }

    /// Replace the controller (closed loop only); its integral states restart at zero.
    pub fn set_controller(&mut self, controller: Arc<dyn Controller>) -> Result<(), SimError> {
        let t = self.time();
        let Some(c) = self.closed.as_mut() else {
            return Err(LoopError::OpenLoop { what: "controller" }.into());
        };
        c.set_controller(&self.inertia, controller, t, &mut self.state)
    }

    /// Replace the reference (closed loop only).
    pub fn set_reference(&mut self, reference: Option<Reference>) -> Result<(), SimError> {
        let t = self.time();
        let Some(c) = self.closed.as_mut() else {
            return Err(LoopError::OpenLoop { what: "reference" }.into());
        };
        c.set_reference(&self.inertia, reference, t, &mut self.state)
    }

    /// The closed loop, if any.
    pub fn control(&self) -> Option<&ControlLoop> {
        self.closed.as_ref().map(|c| &c.control)
    }

    /// The plant options (the ideal plant in open loop).
    pub fn plant(&self) -> Plant {
        self.closed
            .as_ref()
            .map(|c| c.plant.clone())
            .unwrap_or_default()
    }

    /// Closed-loop report at the current instant.
    pub fn control_report(&self) -> Option<ControlReport> {
        self.closed
            .as_ref()
            .map(|c| c.report(&self.inertia, self.time(), &self.state))
    }

    /// Current simulated time, s.
    pub fn time(&self) -> f64 {
        self.t0 + self.n as f64 * self.method.dt()
    }
    /// Current state (unwrapped angles).
    pub fn state(&self) -> &State {
        &self.state
    }
    /// The inertia.
    pub fn inertia(&self) -> &Inertia {
        &self.inertia
    }
    /// The integration method.
    pub fn method(&self) -> &Method {
        &self.method
    }
    /// The input.
    pub fn input(&self) -> &Input {
        &self.input
    }
    /// Accumulated step statistics.
    pub fn stats(&self) -> StepStats {
        if let Some(c) = &self.closed {
            return c.stats(&self.stats);
        }
        match &self.dopri {
            Some(d) => d.stats(),
            None => self.stats,
        }
    }
    /// The actuator torque that applies now.
    pub fn current_torque(&self) -> [f64; 2] {
        match &self.closed {
            Some(c) => c.report(&self.inertia, self.time(), &self.state).torque,
            None => self.input.torque(self.time(), &self.state),
        }
    }

    /// Replace the input; the adaptive integrator restarts at the current state.
    pub fn set_input(&mut self, input: Input) {
        self.input = input;
        let (t, x) = (self.time(), self.state.to_array());
        if let Some(d) = &mut self.dopri {
            d.restart(t, x);
        }
    }

    /// Advance by one output interval. On error the simulation is unchanged.
    pub fn step(&mut self) -> Result<Sample, SimError> {
        if self.closed.is_some() {
            return self.step_closed();
        }
        self.advance_open()?;
        let s = self.state;
        Ok(Sample {
            t: self.time(),
            state: s,
            torque: self.input.torque(self.time(), &s),
            control: None,
        })
    }

    /// Advance by one output interval without recording a sample (the integrator step alone).
    /// On error the simulation is unchanged.
    pub fn advance(&mut self) -> Result<(), SimError> {
        if self.closed.is_some() {
            return self.step_closed().map(|_| ());
        }
        self.advance_open()
    }

    #[inline]
    fn advance_open(&mut self) -> Result<(), SimError> {
        let dt = self.method.dt();
        let t = self.time();
        let t1 = self.t0 + (self.n + 1) as f64 * dt;
        let inertia = self.inertia;
        let input = &self.input;
        let mut f = |tt: f64, x: &[f64; 4]| {
            let s = State::from_array(*x);
            state_derivative(&inertia, &s, input.torque(tt, &s)).to_array()
        };
        let next = match self.method {
            Method::Rk4 { .. } => {
                let x = rk4_step(&mut f, t, &self.state.to_array(), dt);
                self.stats.steps += 1;
                self.stats.evaluations += 4;
                x
            }
            Method::Dopri5 { .. } => {
                let d = self
                    .dopri
                    .as_mut()
                    .expect("dopri5 simulations own a Dopri5");
                let backup = d.clone();
                match d.advance_to(&mut f, t1, MAX_INTERNAL_STEPS_PER_INTERVAL) {
                    Ok(x) => x,
                    Err(e) => {
                        *d = backup;
                        return Err(e.into());
                    }
                }
            }
            Method::ImplicitMidpoint { .. } => {
                let (x, iters) = midpoint_canonical(&inertia, input, t, &self.state, dt)?;
                self.stats.steps += 1;
                self.stats.evaluations += u64::from(iters) + 1;
                x
            }
        };
        let s = State::from_array(next);
        if !s.is_finite() {
            return Err(OdeError::NonFinite { t: t1 }.into());
        }
        self.state = s;
        self.n += 1;
        Ok(())
    }

    fn step_closed(&mut self) -> Result<Sample, SimError> {
        let dt = self.method.dt();
        let t = self.time();
        let t1 = self.t0 + (self.n + 1) as f64 * dt;
        let closed = self.closed.as_mut().expect("checked by step");
        let mut state = self.state;
        let mut stats = self.stats;
        closed.step(
            &self.inertia,
            &self.method,
            self.n,
            t,
            t1,
            &mut state,
            &mut stats,
        )?;
        let report = closed.report(&self.inertia, t1, &state);
        self.stats = stats;
        self.state = state;
        self.n += 1;
        Ok(Sample {
            t: t1,
            state,
            torque: report.torque,
            control: Some(SampleControl::of(&report, &state)),
        })
    }
}

/// One implicit midpoint step in canonical coordinates y = (theta, phi, p_theta, p_phi):
/// theta' = p_theta / a, phi' = p_phi / jy, p_theta' = u_theta, p_phi' = p_theta^2 a' / (2 a^2) + u_phi.
fn midpoint_canonical(
    inertia: &Inertia,
    input: &Input,
    t: f64,
    s: &State,
    dt: f64,
) -> Result<([f64; 4], u32), SimError> {
    let jy = inertia.jy();
    let to_state = |y: &[f64; 4]| State::new(y[0], y[1], y[2] / inertia.a(y[1]), y[3] / jy);
    let mut g = |tt: f64, y: &[f64; 4]| {
        let a = inertia.a(y[1]);
        let da = inertia.da(y[1]);
        let u = input.torque(tt, &to_state(y));
        [
            y[2] / a,
            y[3] / jy,
            u[0],
            0.5 * y[2] * y[2] * da / (a * a) + u[1],
        ]
    };
    let y0 = [
        s.theta,
        s.phi,
        inertia.a(s.phi) * s.theta_dot,
        jy * s.phi_dot,
    ];
    let (y1, it) = implicit_midpoint_step(&mut g, t, &y0, dt, MIDPOINT_TOL, MIDPOINT_MAX_ITER)?;
    Ok((to_state(&y1).to_array(), it))
}
