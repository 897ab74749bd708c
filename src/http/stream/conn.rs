//! A connection's parts that both pacing modes share: the writer (numbering, drop accounting,
//! send timeouts), the command replies, the reader task, and the signals that end it.

use std::time::Duration;

use axum::extract::ws::Message;
use futures_util::{Sink, SinkExt};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::frame::{self, StreamFormat};

/// A send that takes longer than this closes the connection.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(10);
/// Keepalive ping period.
pub const PING_INTERVAL: Duration = Duration::from_secs(15);
/// Most frames sent per wake-up in `every` mode; older pending steps are dropped.
pub const MAX_FRAMES_PER_WAKE: usize = 256;

/// The sending half of a connection: frame numbering, drop accounting, send timeouts.
pub struct Writer<W> {
    tx: W,
    seq: u64,
    /// Frames skipped since the last frame sent.
    pub dropped: u64,
    format: StreamFormat,
}

impl<W: Sink<Message> + Unpin> Writer<W> {
    /// A writer over the sending half `tx`.
    pub fn new(tx: W, format: StreamFormat) -> Self {
        Self {
            tx,
            seq: 0,
            dropped: 0,
            format,
        }
    }

    /// Send a message; false when the client is gone or stopped reading.
    pub async fn send(&mut self, msg: Message) -> bool {
        matches!(
            tokio::time::timeout(SEND_TIMEOUT, self.tx.send(msg)).await,
            Ok(Ok(()))
        )
    }

    /// Send a state frame with the next sequence number and the pending drop count.
    pub async fn frame(&mut self, f: frame::StateFrame) -> bool {
        let msg = f.encode(self.seq, self.dropped, self.format);
        self.seq += 1;
        self.dropped = 0;
        self.send(msg).await
    }

    /// Send a close frame (best effort, 1 s).
    pub async fn close(&mut self, code: u16, reason: &'static str) {
        let _ = tokio::time::timeout(
            Duration::from_secs(1),
            self.tx.send(frame::close(code, reason)),
        )
        .await;
    }
}

/// What ends a connection, other than the client.
pub struct Signals {
    /// Server shutdown.
    pub shutdown: tokio::sync::watch::Receiver<bool>,
    /// Session deleted.
    pub closed: tokio::sync::watch::Receiver<bool>,
}

/// Resolves once the flag is (or becomes) true; pends for ever if its sender is gone.
pub async fn signalled(rx: &mut tokio::sync::watch::Receiver<bool>) {
    if rx.wait_for(|v| *v).await.is_err() {
        std::future::pending::<()>().await;
    }
}

/// A connection's parts shared by both pacing modes.
pub struct Connection<W> {
    /// The sending half.
    pub writer: Writer<W>,
    /// Replies to commands, from the reader task.
    pub replies: mpsc::Receiver<Message>,
    /// The reader task (ends when the client closes).
    pub reader: JoinHandle<()>,
    /// Shutdown and deletion.
    pub signals: Signals,
}
