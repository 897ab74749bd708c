//! Group commit: writes queue to one writer, which takes every write waiting at that moment
//! into one transaction and then answers each with the transaction's outcome.

use tokio::sync::{mpsc, oneshot};

use crate::auth::TokenRecord;
use crate::session::{Entry, StoreError};

/// Most entries committed in one transaction.
pub const MAX_GROUP: usize = 4096;

/// One queued write and where to say it landed.
#[derive(Debug)]
pub struct Pending {
    pub entry: Entry,
    pub ack: oneshot::Sender<Result<(), StoreError>>,
}

/// An operation on the tokens table.
#[derive(Debug)]
pub enum TokenOp {
    /// Every token, revoked ones included.
    List,
    /// Store a new token.
    Add(TokenRecord),
    /// Revoke the token with this id; replies whether there was a live one.
    Revoke(String),
}

/// What a token operation answers.
#[derive(Debug)]
pub enum TokenReply {
    /// The tokens.
    List(Vec<TokenRecord>),
    /// Done (for `Revoke`: whether a live token had that id).
    Done(bool),
}

/// A token operation and where to answer it.
pub type TokenRequest = (TokenOp, oneshot::Sender<Result<TokenReply, StoreError>>);

/// What the writer is asked to do.
#[derive(Debug)]
pub enum Request {
    Write(Pending),
    /// A token operation (its own transaction, after the writes queued before it).
    Tokens(TokenRequest),
    /// Stop, recording a clean shutdown when `true` (every running session checkpointed).
    Close(bool, oneshot::Sender<Result<(), StoreError>>),
}

/// What ends a group: a request handled on its own once the group is committed.
#[derive(Debug)]
pub enum Control {
    /// A token operation.
    Tokens(TokenRequest),
    /// Stop.
    Close(bool, oneshot::Sender<Result<(), StoreError>>),
}

/// Take the next group of writes: the first waiting request, then every write already queued
/// behind it (up to [`MAX_GROUP`]). A token or close request ends the group; it is returned
/// apart, to be handled after the group.
pub fn drain(
    first: Request,
    requests: &mut mpsc::UnboundedReceiver<Request>,
) -> (Vec<Pending>, Option<Control>) {
    let mut group = Vec::new();
    let mut next = Some(first);
    while let Some(r) = next.take() {
        match r {
            Request::Write(p) => group.push(p),
            Request::Tokens(t) => return (group, Some(Control::Tokens(t))),
            Request::Close(clean, tx) => return (group, Some(Control::Close(clean, tx))),
        }
        if group.len() < MAX_GROUP {
            next = requests.try_recv().ok();
        }
    }
    (group, None)
}

/// Acknowledge every write of a group with the group's outcome.
pub fn acknowledge(group: Vec<Pending>, outcome: &Result<(), StoreError>) {
    for p in group {
        // A caller that went away (its request cancelled) no longer waits; nothing to do.
        let _ = p.ack.send(outcome.clone());
    }
}

/// Record a group commit's latency and size in the metrics.
pub fn observe(started: std::time::Instant, entries: usize, ok: bool) {
    metrics::histogram!("gimbald_store_commit_seconds").record(started.elapsed().as_secs_f64());
    if ok {
        metrics::counter!("gimbald_store_commit_entries_total").increment(entries as u64);
    } else {
        metrics::counter!("gimbald_store_commit_failures_total").increment(1);
    }
}
