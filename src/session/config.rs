//! What a session is made of: its configuration as core values, the echo of the request, live
//! changes and events, and the limits.

use std::sync::Arc;

use crate::control::Controller;
use crate::model::{Inertia, State};
use crate::plant::Plant;
use crate::reference::Reference;
use crate::sim::{ControlLoop, Input, Method, SimError, Simulation};

/// Default history capacity (samples kept per session).
pub const DEFAULT_HISTORY_CAPACITY: usize = 10_000;
/// Largest history capacity a session may ask for.
pub const MAX_HISTORY_CAPACITY: usize = 200_000;
/// Most output intervals one step request may advance.
pub const MAX_STEPS_PER_REQUEST: u64 = 1_000_000;
/// Most internal adaptive steps (accepted + rejected) one step request may take.
pub const MAX_INTERNAL_STEPS_PER_REQUEST: u64 = 2_000_000;
/// Default cap on the number of live sessions.
pub const DEFAULT_MAX_SESSIONS: usize = 256;
/// Longest wall time one hand step request may compute before it is refused (422
/// `work-limit`, session unchanged).
pub const MAX_STEP_WALL_TIME: std::time::Duration = std::time::Duration::from_secs(5);
/// Longest wall time a step followed as an operation (202 `Location: /v1/operations/...`)
/// may compute before it is refused.
pub const MAX_OPERATION_WALL_TIME: std::time::Duration = std::time::Duration::from_secs(900);
/// How often a long step's progress is published to the session's streams.
pub const PROGRESS_PERIOD: std::time::Duration = std::time::Duration::from_millis(100);
/// Most events kept per session (oldest dropped first).
pub const MAX_EVENTS: usize = 1000;

/// Everything needed to create (and later replay) a session.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Optional user label.
    pub name: Option<String>,
    /// Validated inertia.
    pub inertia: Inertia,
    /// Validated integrator.
    pub method: Method,
    /// Controller, reference, plant and control rate.
    pub control: Control,
    /// The request's form of `control`, echoed back in reports.
    pub echo: ControlEcho,
    /// Seed of every random stream (sensor noise, disturbance noise).
    pub seed: u64,
    /// Initial state at t = 0.
    pub initial: State,
    /// Samples kept in the history ring buffer.
    pub history_capacity: usize,
    /// Warnings found while parsing the request (reported with the session).
    pub notes: Vec<String>,
}

/// The control configuration of a session, as core values.
#[derive(Debug, Clone)]
pub struct Control {
    /// The feedback law (or an open-loop input: `NoControl`, `ConstantTorque`).
    pub controller: Arc<dyn Controller>,
    /// The reference, if any.
    pub reference: Option<Arc<Reference>>,
    /// Realism options.
    pub plant: Plant,
    /// Sampled-data rate, Hz (`None`: continuous control).
    pub control_rate_hz: Option<f64>,
}

impl Control {
    /// Build a simulation at time `t0` in `state`: the open-loop fast path when the controller
    /// is an open-loop input on the ideal plant with no reference, the closed loop otherwise.
    pub fn simulation(
        &self,
        inertia: Inertia,
        method: Method,
        t0: f64,
        state: State,
    ) -> Result<Simulation, SimError> {
        if self.reference.is_none()
            && self.plant == Plant::default()
            && self.control_rate_hz.is_none()
            && let Some(u) = self.controller.open_loop_torque()
        {
            let input = if u == [0.0; 2] {
                Input::None
            } else {
                Input::ConstantTorque(u)
            };
            return Simulation::new(inertia, method, input, t0, state);
        }
        let control = ControlLoop {
            controller: self.controller.clone(),
            reference: self.reference.clone(),
            control_rate_hz: self.control_rate_hz,
        };
        Simulation::with_control(inertia, method, control, self.plant.clone(), t0, state)
    }
}

/// The caller's own form of a session's control configuration: opaque values this layer keeps
/// and hands back (the HTTP layer writes and reads them).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlEcho {
    /// The controller as given.
    pub controller: serde_json::Value,
    /// The reference as given (`None`: no reference).
    pub reference: Option<serde_json::Value>,
    /// The plant options as given.
    pub plant: serde_json::Value,
}

/// A change made to a live session, stamped with its simulated time.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Simulated time of the change, s.
    pub t: f64,
    /// What was replaced.
    pub kind: ChangeKind,
    /// The new value in the caller's form (`None`: a reference removed).
    pub echo: Option<serde_json::Value>,
    /// Warnings found while parsing the change.
    pub notes: Vec<String>,
}

/// Which part of the control configuration a live change replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeKind {
    /// The controller.
    Controller,
    /// The reference.
    Reference,
}

/// A live change: the new core value.
#[derive(Debug, Clone)]
pub enum Change {
    /// A new controller.
    Controller(Arc<dyn Controller>),
    /// A new reference (`None` removes it).
    Reference(Option<Arc<Reference>>),
}

impl Change {
    /// Which part it replaces.
    pub fn kind(&self) -> ChangeKind {
        match self {
            Change::Controller(_) => ChangeKind::Controller,
            Change::Reference(_) => ChangeKind::Reference,
        }
    }
}
