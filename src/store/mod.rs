//! Durable storage of sessions: an embedded SQLite database by default, PostgreSQL when a
//! deployment needs a shared one. Both keep the same schema ([`schema`]) and implement the
//! session layer's [`Journal`] the same way: entries queue to one writer, which commits every
//! entry waiting at that moment in one transaction (group commit: concurrent mutations share
//! an fsync) and then acknowledges each.
//!
//! This module does I/O and nothing else; what the entries mean is the session layer's.

mod group;
mod lock;
mod open;
mod postgres;
pub mod schema;
mod sqlite;

use std::sync::Arc;

use tokio::sync::{mpsc, oneshot};

use crate::auth::TokenRecord;
use crate::session::{Entry, Journal, JournalFuture, StoreError};
use group::{Pending, Request, TokenOp, TokenReply};

pub use lock::DirLock;
pub use open::{Loaded, Location, OpenError};

/// An open store: a [`Journal`] whose writes are group-committed by one writer.
#[derive(Debug)]
pub struct Store {
    queue: mpsc::UnboundedSender<Request>,
    _lock: Option<DirLock>,
}

impl Store {
    /// Open (creating and migrating as needed) the store at `location` and read everything it
    /// holds; marks it open (not clean) so a crash from now on is told apart from a clean stop.
    pub async fn open(location: Location) -> Result<(Arc<Store>, Loaded), OpenError> {
        Self::open_as(location, true).await
    }

    /// Open the store for administration (the `token` commands) beside a server that may be
    /// running on it: no directory or advisory lock, no sessions read, the clean-shutdown flag
    /// left alone. Creates and migrates the store if needed.
    pub async fn open_admin(location: Location) -> Result<Arc<Store>, OpenError> {
        Ok(Self::open_as(location, false).await?.0)
    }

    async fn open_as(location: Location, serve: bool) -> Result<(Arc<Store>, Loaded), OpenError> {
        let (queue, requests) = mpsc::unbounded_channel();
        let (lock, loaded) = match &location {
            Location::Dir {
                path: dir,
                max_bytes,
            } => {
                let lock = if serve {
                    Some(DirLock::acquire(dir)?)
                } else {
                    std::fs::create_dir_all(dir).map_err(|e| {
                        OpenError::Io(format!("cannot create {}: {e}", dir.display()))
                    })?;
                    None
                };
                let path = dir.join(sqlite::FILE_NAME);
                let loaded = sqlite::start(path, *max_bytes, serve, requests).await?;
                (lock, loaded)
            }
            Location::Postgres(url) => (None, postgres::start(url, serve, requests).await?),
        };
        let store = Arc::new(Store { queue, _lock: lock });
        Ok((store, loaded))
    }

    async fn tokens_op(&self, op: TokenOp) -> Result<TokenReply, StoreError> {
        let (tx, rx) = oneshot::channel();
        self.queue
            .send(Request::Tokens((op, tx)))
            .map_err(|_| stopped())?;
        rx.await.unwrap_or_else(|_| Err(stopped()))
    }

    /// Every token, revoked ones included, oldest first.
    pub async fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        match self.tokens_op(TokenOp::List).await? {
            TokenReply::List(v) => Ok(v),
            TokenReply::Done(_) => Err(StoreError("unexpected reply".into())),
        }
    }

    /// Store a new token.
    pub async fn add_token(&self, record: TokenRecord) -> Result<(), StoreError> {
        self.tokens_op(TokenOp::Add(record)).await.map(|_| ())
    }

    /// Revoke a token by id; whether a live one had it.
    pub async fn revoke_token(&self, id: &str) -> Result<bool, StoreError> {
        match self.tokens_op(TokenOp::Revoke(id.to_string())).await? {
            TokenReply::Done(b) => Ok(b),
            TokenReply::List(_) => Err(StoreError("unexpected reply".into())),
        }
    }

    /// Stop the writer (later writes fail), recording a clean shutdown when `clean` (every
    /// running session's final checkpoint landed).
    pub async fn close(&self, clean: bool) -> Result<(), StoreError> {
        let (tx, rx) = oneshot::channel();
        self.queue
            .send(Request::Close(clean, tx))
            .map_err(|_| stopped())?;
        rx.await.unwrap_or_else(|_| Err(stopped()))
    }
}

fn stopped() -> StoreError {
    StoreError("the store's writer has stopped".into())
}

impl Journal for Store {
    fn write(&self, entry: Entry) -> JournalFuture {
        let (ack, rx) = oneshot::channel();
        let sent = self.queue.send(Request::Write(Pending { entry, ack }));
        Box::pin(async move {
            sent.map_err(|_| stopped())?;
            rx.await.unwrap_or_else(|_| Err(stopped()))
        })
    }
}
