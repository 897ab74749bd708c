//! Why a session operation failed.

use uuid::Uuid;

use super::journal::StoreError;
use super::run::{MAX_RATE, MIN_RATE};
use crate::sim::SimError;

/// A request for more work than one call may do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkLimit {
    /// More output intervals than `MAX_STEPS_PER_REQUEST`.
    #[error(
        "{requested} steps requested; at most {max} per request (split the run into several requests)"
    )]
    Steps { requested: f64, max: u64 },
    /// More internal adaptive steps than `MAX_INTERNAL_STEPS_PER_REQUEST`.
    #[error(
        "more than {max} internal integrator steps in one request (at t = {t}); loosen rtol/atol \
         or step less at a time; session unchanged"
    )]
    InternalSteps { max: u64, t: f64 },
    /// More wall time than one hand step may take.
    #[error(
        "the step took more than {seconds} s of computation (at t = {t}); step less at a time; \
         session unchanged"
    )]
    WallTime { seconds: u64, t: f64 },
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
    /// A live change the session's current state cannot take (e.g. a feedback controller on a
    /// session without a reference); nothing was committed.
    #[error("{0}; session unchanged")]
    Conflict(#[source] SimError),
    /// The simulation failed while stepping; nothing was committed.
    #[error("simulation failed, session unchanged: {0}")]
    Sim(#[source] SimError),
    /// A step, run or change request has an invalid value.
    #[error("{0}")]
    Invalid(#[from] RequestError),
    /// The state grew beyond the range where its energy is a finite number (an unstable loop);
    /// nothing was committed.
    #[error(
        "simulation failed, session unchanged: the state grew beyond |rate| = 1e150 rad/s at t = {t} \
         (an unstable loop or integrator step)"
    )]
    Overflow { t: f64 },
    /// A worker task failed (a bug, never the client's fault).
    #[error("internal error: step task failed: {0}")]
    Worker(#[from] tokio::task::JoinError),
    /// An operation is stepping the session; wait for it or cancel it.
    #[error(
        "operation {0} is stepping this session (/v1/operations/{0}); wait for it or cancel it \
         first"
    )]
    Busy(Uuid),
    /// The session is running; pause it first.
    #[error("session is running; pause it before stepping it by hand")]
    Running,
    /// A tenant quota would be exceeded (which one, and by how much); nothing was changed.
    #[error("quota exceeded: {0}")]
    Quota(String),
    /// The step was stopped before it finished; nothing was committed.
    #[error("{0}; session unchanged")]
    Cancelled(Cancel),
    /// The store could not make the mutation durable; nothing was committed.
    #[error("{0}; the session is unchanged (reads still work); retry later")]
    Storage(#[from] StoreError),
}

/// What stopped a step before it finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Cancel {
    /// Its operation was cancelled (`DELETE /v1/operations/{id}`).
    #[error("cancelled")]
    Asked,
    /// The session was deleted meanwhile.
    #[error("the session was deleted during the step")]
    Deleted,
    /// The server is stopping.
    #[error("the server is shutting down")]
    Stopping,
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
