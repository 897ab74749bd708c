//! What the session layer asks a store to make durable before it acknowledges a mutation, and
//! the trait a store implements ([`Journal`]).
//!
//! A session is kept as its creation request plus a log of records, each "advance this many
//! output intervals, then apply this operation". The simulation is deterministic (seeded, and
//! the same intervals give the same bits however they are batched), so replaying the log from
//! the creation request rebuilds the session exactly: its state, its events and its history
//! window. Runner batches are not logged one by one: the intervals they commit accumulate in
//! memory (`unlogged`) and reach the log with the next record, a checkpoint at least every
//! [`CHECKPOINT_INTERVAL`] of wall time, or the next hand mutation. Consecutive advance-only
//! records (steps, checkpoints) are merged into one, so a long run or many small steps keep
//! the log short.

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use uuid::Uuid;

/// A running session's runner writes a checkpoint when this much wall time has passed since
/// its last one.
pub const CHECKPOINT_INTERVAL: Duration = Duration::from_millis(500);
/// The promise: a running session that is killed loses at most this much wall time of its
/// run (rate x this in simulated time). Twice [`CHECKPOINT_INTERVAL`], leaving half of it for
/// a late runner tick and the write's commit on a loaded machine.
pub const CHECKPOINT_BOUND: Duration = Duration::from_secs(1);

/// The store could not make a write durable (disk full, database gone, ...). Nothing was
/// acknowledged; the session is unchanged.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("storage unavailable: {0}")]
pub struct StoreError(pub String);

/// One operation of a session's log, applied after the record's `advance` intervals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Op {
    /// A hand step (the intervals are the record's `advance`).
    Step,
    /// A running session's progress.
    Checkpoint,
    /// A new controller, in the caller's form.
    Controller {
        /// The controller as given.
        value: serde_json::Value,
    },
    /// A new reference in the caller's form (`null`: removed).
    Reference {
        /// The reference as given.
        value: Option<serde_json::Value>,
    },
    /// A run started or re-rated.
    Run {
        /// Simulated seconds per wall second (`None`: as fast as possible).
        rate: Option<f64>,
        /// Stop at this simulated time.
        until: Option<f64>,
    },
    /// The run paused by a client.
    Pause,
    /// The run stopped by itself (until reached, simulation failure).
    Stopped {
        /// Why.
        reason: String,
    },
}

impl Op {
    /// True for operations that only advance (merged into the previous such record).
    pub fn advance_only(&self) -> bool {
        matches!(self, Op::Step | Op::Checkpoint)
    }
}

/// One record of a session's log.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Output intervals to advance first.
    pub advance: u64,
    /// Then this.
    pub op: Op,
}

/// One durable write.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// A new session: its id, tenant and creation request (with the seed it was given).
    Create {
        /// Session id.
        id: Uuid,
        /// The tenant that owns it.
        tenant: String,
        /// The creation request in the caller's form.
        request: serde_json::Value,
    },
    /// A new record at position `seq` (0, 1, 2, ... per session).
    Append {
        /// Session id.
        id: Uuid,
        /// Position in the session's log.
        seq: u64,
        /// The record.
        record: Record,
    },
    /// More intervals on the advance-only record at `seq` (the session's last).
    Extend {
        /// Session id.
        id: Uuid,
        /// Position of the record to extend.
        seq: u64,
        /// Intervals to add.
        advance: u64,
    },
    /// The session and its log deleted.
    Delete {
        /// Session id.
        id: Uuid,
    },
}

/// A write in flight: resolves once the entry is durable (or failed to be).
pub type JournalFuture = Pin<Box<dyn Future<Output = Result<(), StoreError>> + Send>>;

/// A store that makes entries durable. Writes from different sessions may be grouped into one
/// commit; writes of one session arrive in order (the session serializes its mutations) and
/// must be applied in that order.
pub trait Journal: Send + Sync + std::fmt::Debug {
    /// Make `entry` durable.
    fn write(&self, entry: Entry) -> JournalFuture;
}

/// A session as read back from a store.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredSession {
    /// Session id.
    pub id: Uuid,
    /// The tenant that owns it.
    pub tenant: String,
    /// Its creation request.
    pub request: serde_json::Value,
    /// Its log, in order (`seq` 0, 1, ...).
    pub records: Vec<Record>,
}
