//! [`Simulation`]: the open-loop fast path and the closed loop, both on one [`Stepper`].

use std::sync::Arc;

use super::closed::{Clock, Closed, ControlLoop, ControlReport, Recorded};
use super::error::{LoopError, SimError};
use super::method::Method;
use super::sample::{Sample, SampleControl};
use super::stepper::{Flow, Stepper};
use crate::control::Controller;
use crate::model::{Inertia, State, state_derivative};
use crate::ode::{Interrupt, OdeError, StepStats};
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
    engine: Engine,
}

/// What advances the state: the open loop's own stepper, or the closed loop.
// The open loop's stepper stays inline (the fast path, no indirection); the closed loop is boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Engine {
    /// An open-loop input on the ideal plant (the fast path), state (q, qdot).
    Open(Stepper<4>),
    /// The closed-loop machinery, state (q, qdot, z).
    Closed(Box<Closed>),
}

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
        Ok(Self {
            inertia,
            method,
            input,
            t0,
            n: 0,
            state,
            engine: Engine::Open(Stepper::new(&method, t0, state.to_array())),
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
        let mut closed = Closed::new(&method, control, plant, t0, &state)?;
        closed.init(&inertia, t0, &mut sim.state)?;
        sim.engine = Engine::Closed(Box::new(closed));
        Ok(sim)
    }

    /// Replace the controller (closed loop only); its integral states restart at zero.
    pub fn set_controller(&mut self, controller: Arc<dyn Controller>) -> Result<(), SimError> {
        let t = self.time();
        let Engine::Closed(c) = &mut self.engine else {
            return Err(LoopError::OpenLoop { what: "controller" }.into());
        };
        c.set_controller(&self.inertia, controller, t, &mut self.state)
    }

    /// Replace the reference (closed loop only).
    pub fn set_reference(&mut self, reference: Option<Reference>) -> Result<(), SimError> {
        let t = self.time();
        let Engine::Closed(c) = &mut self.engine else {
            return Err(LoopError::OpenLoop { what: "reference" }.into());
        };
        c.set_reference(&self.inertia, reference, t, &mut self.state)
    }

    fn closed(&self) -> Option<&Closed> {
        match &self.engine {
            Engine::Closed(c) => Some(c),
            Engine::Open(_) => None,
        }
    }

    /// The closed loop, if any.
    pub fn control(&self) -> Option<&ControlLoop> {
        self.closed().map(|c| &c.control)
    }

    /// The plant options (the ideal plant in open loop).
    pub fn plant(&self) -> Plant {
        self.closed().map(|c| c.plant.clone()).unwrap_or_default()
    }

    /// Closed-loop report at the current instant.
    pub fn control_report(&self) -> Option<ControlReport> {
        self.closed()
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
        match &self.engine {
            Engine::Open(s) => s.stats(),
            Engine::Closed(c) => c.stats(),
        }
    }
    /// Let `interrupt` stop an adaptive output interval part-way ([`Interrupt`]); the interval
    /// then fails with [`OdeError::Interrupted`], and the simulation is where it was before it
    /// (time, state, integrator position; the intervals before it stay done), so that doing the
    /// interval again gives the same bits as doing it once. [`Interrupt::none`] removes it.
    pub fn set_interrupt(&mut self, interrupt: Interrupt) {
        match &mut self.engine {
            Engine::Open(s) => s.set_interrupt(interrupt),
            Engine::Closed(c) => c.set_interrupt(interrupt),
        }
    }
    /// The actuator torque that applies now.
    pub fn current_torque(&self) -> [f64; 2] {
        match &self.engine {
            Engine::Closed(c) => c.current_torque(&self.inertia, self.time(), &self.state),
            Engine::Open(_) => self.input.torque(self.time(), &self.state),
        }
    }

    /// Replace the input; the adaptive integrator restarts at the current state.
    pub fn set_input(&mut self, input: Input) {
        self.input = input;
        let (t, x) = (self.time(), self.state.to_array());
        if let Engine::Open(s) = &mut self.engine {
            s.restart(t, x);
        }
    }

    /// Advance by one output interval. On error the simulation is unchanged.
    pub fn step(&mut self) -> Result<Sample, SimError> {
        let recorded = self.advance_interval(true)?;
        let (t, state) = (self.time(), self.state);
        Ok(match recorded {
            Some(r) => closed_sample(t, state, r),
            None => Sample {
                t,
                state,
                torque: self.input.torque(t, &state),
                control: None,
            },
        })
    }

    /// Up to `count` calls of [`Simulation::step`], each sample handed to `sink` with the
    /// integrator's counters so far as soon as its interval is committed; `sink` returning
    /// `Ok(false)` stops after that interval, an error stops the run with that error (the
    /// intervals before it stay done). Returns the intervals done. The same samples as
    /// `step` gives, but for the common closed loop (continuous control without friction, RK4
    /// or DOPRI5) in one loop compiled per controller and sink, with no call, result or
    /// sample copied between intervals.
    pub fn steps<E, F>(&mut self, count: u64, mut sink: F) -> Result<u64, E>
    where
        E: From<SimError>,
        F: FnMut(&Sample, &StepStats) -> Result<bool, E>,
    {
        let (t0, dt) = (self.t0, self.method.dt());
        if let Engine::Closed(c) = &mut self.engine
            && c.runs_in_batches()
        {
            let clock = Clock {
                t0,
                dt,
                n: &mut self.n,
            };
            return c.run(
                &self.inertia,
                clock,
                (count, &mut self.state),
                &mut |t: f64, state: &State, r: Recorded, stats: &StepStats| {
                    sink(&closed_sample(t, *state, r), stats)
                },
            );
        }
        for done in 1..=count {
            let s = self.step()?;
            if !sink(&s, &self.stats())? {
                return Ok(done);
            }
        }
        Ok(count)
    }

    /// Advance by one output interval without recording a sample (the integrator step alone).
    /// On error the simulation is unchanged.
    pub fn advance(&mut self) -> Result<(), SimError> {
        self.advance_interval(false).map(|_| ())
    }

    /// One output interval; a closed loop also returns what its sample records when `record`.
    #[inline]
    fn advance_interval(&mut self, record: bool) -> Result<Option<Recorded>, SimError> {
        let dt = self.method.dt();
        let t = self.time();
        let t1 = self.t0 + (self.n + 1) as f64 * dt;
        let recorded = match &mut self.engine {
            Engine::Open(stepper) => {
                let mut flow = OpenFlow {
                    inertia: &self.inertia,
                    input: &self.input,
                };
                let x1 = stepper.advance(&mut flow, t, &self.state.to_array(), t1)?;
                self.state = State::from_array(x1);
                None
            }
            Engine::Closed(c) => c.step(&self.inertia, (self.n, t, t1), &mut self.state, record)?,
        };
        self.n += 1;
        Ok(recorded)
    }
}

/// The open loop's right-hand side; the implicit midpoint works in the canonical coordinates
/// y = (theta, phi, p_theta, p_phi), p = M(q) qdot, with Hamilton's equations
/// theta' = p_theta / a, phi' = p_phi / jy, p_theta' = u_theta,
/// p_phi' = p_theta^2 a' / (2 a^2) + u_phi (symplectic there).
struct OpenFlow<'a> {
    inertia: &'a Inertia,
    input: &'a Input,
}

impl Flow<4> for OpenFlow<'_> {
    #[inline(always)]
    fn rhs(&mut self, t: f64, x: &[f64; 4]) -> [f64; 4] {
        let s = State::from_array(*x);
        state_derivative(self.inertia, &s, self.input.torque(t, &s)).to_array()
    }

    #[inline]
    fn midpoint_of_state(&self, x: &[f64; 4]) -> [f64; 4] {
        let i = self.inertia;
        [x[0], x[1], i.a(x[1]) * x[2], i.jy() * x[3]]
    }

    #[inline]
    fn state_from_midpoint(&self, y: &[f64; 4]) -> [f64; 4] {
        let i = self.inertia;
        [y[0], y[1], y[2] / i.a(y[1]), y[3] / i.jy()]
    }

    #[inline]
    fn midpoint_rhs(&mut self, t: f64, y: &[f64; 4]) -> [f64; 4] {
        let i = self.inertia;
        let (a, da, jy) = (i.a(y[1]), i.da(y[1]), i.jy());
        let u = self
            .input
            .torque(t, &State::from_array(self.state_from_midpoint(y)));
        [
            y[2] / a,
            y[3] / jy,
            u[0],
            0.5 * y[2] * y[2] * da / (a * a) + u[1],
        ]
    }
}

/// The sample at the end of a closed-loop interval, at time `t`.
#[inline(always)]
fn closed_sample(t: f64, state: State, r: Recorded) -> Sample {
    Sample {
        t,
        state,
        torque: r.torque,
        control: Some(SampleControl {
            reference: r.reference.map(|r| [r.q[0], r.q[1], r.qdot[0], r.qdot[1]]),
            measured: r.measured,
        }),
    }
}
