//! Progress of a long hand step, shared between the worker doing it and whoever follows it
//! (the operation resource, the session's streams), and the flag that cancels it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use uuid::Uuid;

/// What a long step calls between its pieces of work, on its worker thread: the HTTP layer
/// gives its admission-gate slot to waiting requests there, and takes a turn again.
pub type Turn = Box<dyn Fn() + Send + Sync>;

/// How far a step has got. Written by the worker every 16 intervals, read by anyone.
pub struct Progress {
    /// The operation doing the step.
    pub operation: Uuid,
    /// Output intervals asked for.
    pub total: u64,
    done: AtomicU64,
    time_bits: AtomicU64,
    cancel: AtomicBool,
    turn: Option<Turn>,
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress")
            .field("operation", &self.operation)
            .field("total", &self.total)
            .field("done", &self.done())
            .finish_non_exhaustive()
    }
}

/// A copy of a [`Progress`] at one moment, as streams show it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgressReport {
    /// The operation.
    pub operation: Uuid,
    /// Output intervals done.
    pub done: u64,
    /// Output intervals asked for.
    pub total: u64,
    /// Simulated time reached (not yet committed), s.
    pub t: f64,
    /// The step is over (committed, failed or cancelled).
    pub finished: bool,
}

impl Progress {
    /// Nothing done yet of `total` intervals, from simulated time `t0`.
    pub fn new(operation: Uuid, total: u64, t0: f64) -> Self {
        Self {
            operation,
            total,
            done: AtomicU64::new(0),
            time_bits: AtomicU64::new(t0.to_bits()),
            cancel: AtomicBool::new(false),
            turn: None,
        }
    }

    /// With `turn` called every [`super::PROGRESS_PERIOD`] of work.
    pub fn with_turn(mut self, turn: Turn) -> Self {
        self.turn = Some(turn);
        self
    }

    pub(super) fn take_turn(&self) {
        if let Some(t) = &self.turn {
            t();
        }
    }

    pub(super) fn update(&self, done: u64, t: f64) {
        self.done.store(done, Ordering::Relaxed);
        self.time_bits.store(t.to_bits(), Ordering::Relaxed);
    }

    /// Intervals done.
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// Simulated time reached, s.
    pub fn time(&self) -> f64 {
        f64::from_bits(self.time_bits.load(Ordering::Relaxed))
    }

    /// Done as a fraction in [0, 1].
    pub fn fraction(&self) -> f64 {
        if self.total == 0 {
            return 1.0;
        }
        (self.done() as f64 / self.total as f64).clamp(0.0, 1.0)
    }

    /// Ask the worker to stop; the session stays as it was.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether [`Progress::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// A copy for streams.
    pub fn report(&self, finished: bool) -> ProgressReport {
        ProgressReport {
            operation: self.operation,
            done: self.done(),
            total: self.total,
            t: self.time(),
            finished,
        }
    }
}
