//! Sessions: a simulation plus its recorded history, kept in an in-process registry.
//!
//! This layer takes core values (an [`Inertia`], a [`Method`], a [`Control`] built of
//! controller, reference and plant) and never parses a wire shape. It keeps an opaque echo of
//! the request each value came from ([`ControlEcho`], JSON values the HTTP layer wrote) so it
//! can report a session's configuration in the caller's own terms.
//!
//! Files, one job each: `registry` (the map of sessions and its cap), `session` (one session
//! and its single commit path), `run` (the run state) and `runner` (the task that advances a
//! running session), `publish` (the latest state for streams), `progress` (how far a long step has got), `history` (the ring buffer of
//! samples), `journal` (what a store makes durable, and how a session is rebuilt from it),
//! `config` and `error` (the types the others share).
//!
//! Durability: with a journal, every mutation is written to it (and the write acknowledged)
//! under the session's step lock before it is committed in memory, so a 2xx answer means the
//! mutation is durable, and a failed write leaves the session as it was.
//!
//! Concurrency: each session has an async `step` lock that serializes mutations (queued, never
//! blocking a runtime thread) and a std `Mutex` around its data, held only for short copies and
//! commits (nothing awaits under it, as in mini-redis's `db.rs`). Every mutation (a step, a
//! runner batch, a live change) copies what it needs, works on the copy outside every lock (on
//! the blocking pool when large), and commits in one assignment only if the whole of it
//! succeeded, so a failed or rejected request leaves the stored session exactly as it was.

mod config;
mod error;
mod history;
pub mod journal;
pub mod load;
mod progress;
mod publish;
mod registry;
mod run;
mod runner;
// `session::session` is the file for one session, beside `registry`, `run`, `publish`.
#[allow(clippy::module_inception)]
mod session;

pub use config::{
    Change, ChangeKind, Control, ControlEcho, DEFAULT_HISTORY_CAPACITY, DEFAULT_MAX_SESSIONS,
    Event, MAX_EVENTS, MAX_HISTORY_CAPACITY, MAX_INTERNAL_STEPS_PER_REQUEST,
    MAX_OPERATION_WALL_TIME, MAX_STEP_WALL_TIME, MAX_STEPS_PER_REQUEST, PROGRESS_PERIOD,
    SessionConfig,
};
pub use error::{Cancel, RequestError, SessionError, WorkLimit};
pub use history::History;
pub use journal::{
    CHECKPOINT_BOUND, CHECKPOINT_INTERVAL, Entry, Journal, JournalFuture, Op, Record, StoreError,
    StoredSession,
};
pub use progress::{Progress, ProgressReport, Turn};
pub use publish::Published;
pub use registry::{LIFECYCLE_BACKLOG, Lifecycle, OwnerLimit, Registry};
pub use run::{MAX_RATE, MIN_RATE, RUN_TICK, RunInfo, RunRate};
pub use session::{Replay, Restored, Session, Snapshot, StepAmount, StepOutcome};
