//! A connection's parts that both pacing modes share: the writer (numbering, drop accounting,
//! send timeouts), the command replies, the reader task, and the signals that end it.

use std::future::Future;
use std::pin::Pin;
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

// Handles looked up once: a labelled lookup per frame costs a hash and a lock at 60 kHz.
static FRAMES_SENT: std::sync::LazyLock<metrics::Counter> =
    std::sync::LazyLock::new(|| metrics::counter!("gimbald_stream_frames_sent_total"));
static FRAMES_DROPPED: std::sync::LazyLock<metrics::Counter> =
    std::sync::LazyLock::new(|| metrics::counter!("gimbald_stream_frames_dropped_total"));

/// State frames sent and skipped by every stream since the start (counters: take differences),
/// for run admission: streams skipping frames on a busy machine mean it is past what it can
/// serve.
static SENT_N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
static DROPPED_N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// (frames sent, frames skipped) by all streams so far.
pub fn frame_counts() -> (u64, u64) {
    use std::sync::atomic::Ordering::Relaxed;
    (SENT_N.load(Relaxed), DROPPED_N.load(Relaxed))
}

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
        // Most sends complete at once (the socket has room): those arm no timer, which at
        // thousands of streams would be a timer-wheel entry, and its lock, per frame.
        let mut sending = self.tx.send(msg);
        let first =
            std::future::poll_fn(|cx| std::task::Poll::Ready(Pin::new(&mut sending).poll(cx)))
                .await;
        if let std::task::Poll::Ready(r) = first {
            return r.is_ok();
        }
        matches!(
            tokio::time::timeout(SEND_TIMEOUT, sending).await,
            Ok(Ok(()))
        )
    }

    /// Send a state frame with the next sequence number and the pending drop count.
    pub async fn frame(&mut self, f: frame::StateFrame) -> bool {
        let msg = f.encode(self.seq, self.dropped, self.format);
        FRAMES_SENT.increment(1);
        SENT_N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if self.dropped > 0 {
            FRAMES_DROPPED.increment(self.dropped);
            DROPPED_N.fetch_add(self.dropped, std::sync::atomic::Ordering::Relaxed);
        }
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
    /// Progress of the session's long steps (sent as `progress` messages).
    pub progress: tokio::sync::watch::Receiver<Option<crate::session::ProgressReport>>,
}

/// Resolves once the flag is (or becomes) true; pends for ever if its sender is gone.
pub async fn signalled(rx: &mut tokio::sync::watch::Receiver<bool>) {
    if rx.wait_for(|v| *v).await.is_err() {
        std::future::pending::<()>().await;
    }
}

/// A connection's parts shared by both pacing modes, and the events every connection serves
/// whatever its pacing: command replies, operation progress, keepalive pings, server shutdown (close 1001) and
/// session deletion (close 4000). Dropping it stops the reader task.
pub struct Connection<W> {
    /// The sending half.
    pub writer: Writer<W>,
    replies: mpsc::Receiver<Message>,
    /// Ends with the close code to send, if the client broke the protocol.
    reader: JoinHandle<Option<(u16, &'static str)>>,
    // Made once, not per wake-up: a fresh waiter each turn costs a notify per frame.
    stopping: Pin<Box<dyn Future<Output = ()> + Send>>,
    deleted: Pin<Box<dyn Future<Output = ()> + Send>>,
    // A stream kept across wake-ups, so its wait on the watch stays registered (a fresh
    // `changed()` per wake-up registers and drops a waiter for every frame).
    progress: Pin<Box<dyn futures_util::Stream<Item = crate::session::ProgressReport> + Send>>,
    ping: tokio::time::Interval,
}

impl<W: Sink<Message> + Unpin> Connection<W> {
    /// A connection over `writer`, answering commands from `replies` (sent by `reader`).
    pub fn new(
        writer: Writer<W>,
        replies: mpsc::Receiver<Message>,
        reader: JoinHandle<Option<(u16, &'static str)>>,
        signals: Signals,
    ) -> Self {
        let Signals {
            mut shutdown,
            mut closed,
            mut progress,
        } = signals;
        progress.mark_unchanged();
        let progress = Box::pin(futures_util::stream::unfold(
            progress,
            |mut rx| async move {
                loop {
                    rx.changed().await.ok()?;
                    let report = *rx.borrow_and_update();
                    if let Some(r) = report {
                        return Some((r, rx));
                    }
                }
            },
        ));
        Self {
            writer,
            replies,
            reader,
            stopping: Box::pin(async move { signalled(&mut shutdown).await }),
            deleted: Box::pin(async move { signalled(&mut closed).await }),
            progress,
            ping: tokio::time::interval_at(
                tokio::time::Instant::now() + PING_INTERVAL,
                PING_INTERVAL,
            ),
        }
    }

    /// Serve the connection until the pacing mode's `event` happens (its value) or the
    /// connection ends (`None`: the client went away or stopped reading, the session was
    /// deleted, the server is stopping).
    pub async fn next<T>(&mut self, event: impl Future<Output = T>) -> Option<T> {
        tokio::pin!(event);
        loop {
            tokio::select! {
                biased;
                _ = &mut self.stopping => {
                    self.writer.close(1001, "server shutting down").await;
                    return None;
                }
                _ = &mut self.deleted => {
                    self.writer.close(4000, "session deleted").await;
                    return None;
                }
                r = &mut self.reader => {
                    if let Ok(Some((code, reason))) = r {
                        self.writer.close(code, reason).await;
                    }
                    return None;
                }
                Some(r) = futures_util::StreamExt::next(&mut self.progress) => {
                    if !self.writer.send(frame::progress(&r)).await {
                        return None;
                    }
                }
                Some(reply) = self.replies.recv() => {
                    if !self.writer.send(reply).await {
                        return None;
                    }
                }
                _ = self.ping.tick() => {
                    if !self.writer.send(Message::Ping(Vec::new().into())).await {
                        return None;
                    }
                }
                out = &mut event => return Some(out),
            }
        }
    }
}

impl<W> Drop for Connection<W> {
    fn drop(&mut self) {
        self.reader.abort();
    }
}
