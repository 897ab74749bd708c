//! The run state of a session: how fast it advances on its own and what its last run did
//! (the task that runs it is in `runner`).
//!
//! The runner wakes every [`RUN_TICK`]; at each tick it computes the simulated time the wall clock
//! asks for and advances to it. Small batches run inline on the async worker (well under a
//! millisecond); `max` runs and large catch-up batches run in chunks on the blocking pool, so a
//! fast session never starves the others or the HTTP server. If the simulation cannot keep up,
//! the shortfall is reported as `lag` (simulated seconds behind wall clock x rate).

use std::time::{Duration, Instant};

/// Runner tick period.
pub const RUN_TICK: Duration = Duration::from_millis(10);
/// Output intervals per blocking chunk (max rate or catch-up).
pub const CHUNK_STEPS: u64 = 20_000;
/// A runner batch whose predicted computing time (the session's recent time per interval
/// times the intervals due) exceeds this runs on the blocking pool, else on the async worker.
pub const INLINE_BUDGET: Duration = Duration::from_millis(1);
/// A runner batch stops after this much wall time and commits what it did (the next tick goes
/// on), so a slow controller cannot hold a thread, a pause or a delete for long.
pub const BATCH_BUDGET: Duration = Duration::from_millis(50);
/// Slowest and fastest real-time rates.
pub const MIN_RATE: f64 = 0.01;
/// Fastest real-time rate.
pub const MAX_RATE: f64 = 1000.0;

/// How fast a running session advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunRate {
    /// Simulated seconds per wall-clock second.
    Realtime(f64),
    /// As fast as possible.
    Max,
}

/// The run state of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// Advancing on its own.
    pub running: bool,
    /// The rate of the current (or last) run.
    pub rate: Option<RunRate>,
    /// Stop at this simulated time.
    pub until: Option<f64>,
    /// Simulated seconds the run trails wall clock x rate (0 for max runs).
    pub lag: f64,
    /// Why the last run stopped, if it stopped by itself (until reached, simulation error).
    pub stopped: Option<String>,
}

impl Default for RunInfo {
    fn default() -> Self {
        Self {
            running: false,
            rate: None,
            until: None,
            lag: 0.0,
            stopped: None,
        }
    }
}

#[derive(Debug)]
pub(crate) struct RunControl {
    pub(super) info: RunInfo,
    pub(super) generation: u64,
    pub(super) wall0: Instant,
    pub(super) sim0: f64,
}

impl Default for RunControl {
    fn default() -> Self {
        Self {
            info: RunInfo::default(),
            generation: 0,
            wall0: Instant::now(),
            sim0: 0.0,
        }
    }
}
