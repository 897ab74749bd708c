//! Sessions: a simulation plus its recorded history, kept in an in-process registry.
//!
//! This layer takes core values (an [`Inertia`], a [`Method`], a [`Control`] built of
//! controller, reference and plant) and never parses a wire shape. It keeps an opaque echo of
//! the request each value came from ([`ControlEcho`], JSON values the HTTP layer wrote) so it
//! can report a session's configuration in the caller's own terms.
//!
//! Files, one job each: [`registry`] (the map of sessions and its cap), [`session`] (one
//! session and its single commit path), [`run`] (real-time runs), [`publish`] (the latest
//! state for streams), [`history`] (the ring buffer of samples).
//!
//! Concurrency: each session has an async `step` lock that serializes mutations (queued, never
//! blocking a runtime thread) and a std `Mutex` around its data, held only for short copies and
//! commits (nothing awaits under it, as in mini-redis's `db.rs`). Every mutation (a step, a
//! runner batch, a live change) copies what it needs, works on the copy outside every lock (on
//! the blocking pool when large), and commits in one assignment only if the whole of it
//! succeeded, so a failed or rejected request leaves the stored session exactly as it was.

mod history;
mod publish;
mod registry;
mod run;
// `session::session` is the file for one session, beside `registry`, `run`, `publish`.
#[allow(clippy::module_inception)]
mod session;

use std::sync::Arc;

use uuid::Uuid;

pub use history::History;
pub use publish::Published;
pub use registry::Registry;
pub use run::{MAX_RATE, MIN_RATE, RUN_TICK, RunInfo, RunRate};
pub use session::{Session, Snapshot, StepAmount, StepOutcome};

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

/// A request for more work than one call may do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkLimit {
    /// More output intervals than [`MAX_STEPS_PER_REQUEST`].
    #[error(
        "{requested} steps requested; at most {max} per request (split the run into several requests)"
    )]
    Steps { requested: f64, max: u64 },
    /// More internal adaptive steps than [`MAX_INTERNAL_STEPS_PER_REQUEST`].
    #[error(
        "more than {max} internal integrator steps in one request (at t = {t}); loosen rtol/atol \
         or step less at a time; session unchanged"
    )]
    InternalSteps { max: u64, t: f64 },
}

/// Why a session operation failed.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// No session with that id.
    #[error("no session with id {0}")]
    NotFound(Uuid),
    /// The registry is full.
    #[error("session limit reached ({max} live sessions); delete one first")]
    Capacity { max: usize },
    /// A step request asked for more work than allowed.
    #[error(transparent)]
    TooMuchWork(#[from] WorkLimit),
    /// The configuration does not make a simulation (the request's fault).
    #[error("{0}")]
    Setup(#[source] SimError),
    /// The simulation failed while stepping; nothing was committed.
    #[error("simulation failed, session unchanged: {0}")]
    Sim(#[source] SimError),
    /// A step, run or change request has an invalid value.
    #[error("{0}")]
    Invalid(#[from] RequestError),
    /// A worker task failed (a bug, never the client's fault).
    #[error("internal error: step task failed: {0}")]
    Worker(#[from] tokio::task::JoinError),
    /// The session is running; pause it first.
    #[error("session is running; pause it before stepping it by hand")]
    Running,
}

/// An invalid value in a step or run request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// A step duration that is not finite and > 0.
    #[error("duration must be finite and > 0, got {0}")]
    Duration(f64),
    /// Zero steps.
    #[error("steps must be >= 1")]
    ZeroSteps,
    /// A run rate outside [MIN_RATE, MAX_RATE].
    #[error("rate must be in [{MIN_RATE}, {MAX_RATE}] or \"max\", got {0}")]
    Rate(f64),
    /// `until` not after the current time.
    #[error("until must be finite and after the current time {t}, got {until}")]
    Until { t: f64, until: f64 },
    /// A max-rate run without an end.
    #[error("a \"max\" run needs `until`")]
    MaxNeedsUntil,
}
