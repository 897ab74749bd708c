//! The simulation: model + integrator + input, stepped one output interval at a time.
//!
//! Synchronous and deterministic: the same configuration and command sequence give the same
//! bits. The state is kept with unwrapped (lifted) angles; callers wrap for display.
//!
//! Integrators (selectable per simulation, see [`Method`]):
//! * `rk4`: one classic RK4 step of `dt` per output interval;
//! * `dopri5`: adaptive Dormand-Prince 5(4); `dt` is the output/control interval, internal steps
//!   are chosen by the error control and the sample is taken from the dense output;
//! * `implicit_midpoint`: one implicit midpoint step of `dt`, applied in the canonical
//!   coordinates (q, p = M(q) qdot) so that it is symplectic for free motion; it conserves the
//!   Clairaut momentum p_theta exactly and keeps the energy error bounded.

mod closed;

use std::sync::Arc;

use crate::control::{ControlError, Controller};
use crate::model::{Inertia, State, state_derivative};
pub use crate::ode::{Dopri5, OdeError, StepStats, implicit_midpoint_step, rk4_step};
use crate::plant::Plant;
use crate::reference::Reference;
use closed::Closed;
pub use closed::{ControlLoop, ControlReport};

/// Why a simulation step failed. The simulation is left unchanged by a failed step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The integrator failed (non-finite state, no convergence, step-size underflow, work limit).
    #[error(transparent)]
    Ode(#[from] OdeError),
    /// Invalid integrator settings.
    #[error("invalid integrator setting {name}: {reason}")]
    InvalidSetting { name: &'static str, reason: String },
    /// The controller refused to evaluate (e.g. non-finite input).
    #[error("controller failed: {0}")]
    Control(#[from] ControlError),
    /// Invalid controller / reference / plant combination.
    #[error(transparent)]
    Loop(#[from] LoopError),
}

/// Why a controller, reference, plant and control rate do not make a loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The controller tracks a reference and none was given.
    #[error("controller {controller} needs a reference")]
    NeedsReference { controller: &'static str },
    /// A sensor model only makes sense with sampled-data control.
    #[error(
        "a sensor model (noise or quantization) needs a sampled controller: set control_rate_hz"
    )]
    SensorNeedsSampling,
    /// The control rate is not finite and > 0.
    #[error("control_rate_hz must be finite and > 0, got {hz}")]
    InvalidRate { hz: f64 },
    /// The control period is not a whole multiple of the integrator step.
    #[error(
        "the control period 1/control_rate_hz = {period} s must be a whole multiple of the \
         integrator dt = {dt} s"
    )]
    PeriodNotMultiple { period: f64, dt: f64 },
    /// A controller or reference change on an open-loop simulation.
    #[error("open-loop simulation has no {what}")]
    OpenLoop { what: &'static str },
}

/// Integration method and its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Classic RK4 with fixed step `dt`.
    Rk4 { dt: f64 },
    /// Adaptive Dormand-Prince 5(4); `dt` is the output interval.
    Dopri5 { dt: f64, rtol: f64, atol: f64 },
    /// Symplectic implicit midpoint with fixed step `dt`.
    ImplicitMidpoint { dt: f64 },
}

/// Largest accepted output interval / step, s.
pub const MAX_DT: f64 = 1.0e3;
/// Smallest accepted output interval / step, s.
pub const MIN_DT: f64 = 1.0e-9;
/// Internal adaptive steps allowed per output interval.
pub const MAX_INTERNAL_STEPS_PER_INTERVAL: u64 = 1_000_000;

impl Method {
    /// The output interval (= step for the fixed-step methods).
    pub fn dt(&self) -> f64 {
        match *self {
            Method::Rk4 { dt } | Method::Dopri5 { dt, .. } | Method::ImplicitMidpoint { dt } => dt,
        }
    }

    /// The wire name of the method.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 { .. } => "rk4",
            Method::Dopri5 { .. } => "dopri5",
            Method::ImplicitMidpoint { .. } => "implicit_midpoint",
        }
    }

    /// Check the settings: MIN_DT <= dt <= MAX_DT; for dopri5 1e-14 <= rtol <= 1 and 0 <= atol <= 1
    /// (atol > 0 or rtol > 0).
    pub fn validate(&self) -> Result<(), SimError> {
        let dt = self.dt();
        if !dt.is_finite() || !(MIN_DT..=MAX_DT).contains(&dt) {
            return Err(SimError::InvalidSetting {
                name: "dt",
                reason: format!("must be finite and in [{MIN_DT:e}, {MAX_DT}] s, got {dt}"),
            });
        }
        if let Method::Dopri5 { rtol, atol, .. } = *self {
            if !rtol.is_finite() || !(1e-14..=1.0).contains(&rtol) {
                return Err(SimError::InvalidSetting {
                    name: "rtol",
                    reason: format!("must be in [1e-14, 1], got {rtol}"),
                });
            }
            if !atol.is_finite() || !(0.0..=1.0).contains(&atol) {
                return Err(SimError::InvalidSetting {
                    name: "atol",
                    reason: format!("must be in [0, 1], got {atol}"),
                });
            }
        }
        Ok(())
    }
}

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

/// One recorded instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Simulated time, s.
    pub t: f64,
    /// State with unwrapped angles.
    pub state: State,
    /// Actuator torque at this instant (after saturation, without disturbance), N m.
    pub torque: [f64; 2],
    /// Closed-loop details (reference, measured state), absent in open loop. Kept compact (80
    /// bytes) so histories stay small and recording a sample allocates nothing.
    pub control: Option<SampleControl>,
}

/// What a closed-loop sample records beyond the true state and torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleControl {
    /// Reference (theta_r, phi_r, theta_r_dot, phi_r_dot), if there is a reference.
    pub reference: Option<[f64; 4]>,
    /// The measured state, when a sensor model makes it differ from the true one.
    pub measured: Option<State>,
}

impl SampleControl {
    /// The compact record of a report at true state `truth`.
    pub fn of(report: &ControlReport, truth: &State) -> Self {
        Self {
            reference: report
                .reference
                .map(|r| [r.q[0], r.q[1], r.qdot[0], r.qdot[1]]),
            measured: (report.measured != *truth).then_some(report.measured),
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

#[cfg(test)]
mod tests;
