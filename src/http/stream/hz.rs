//! Frame-rate pacing: a frame per tick while the session runs (counting the ticks a slow
//! client missed as `dropped`), and one per change while it does not.

use std::sync::Arc;
use std::time::Instant;

use axum::extract::ws::Message;
use futures_util::Sink;
use tokio::task::JoinHandle;

use super::conn::{Connection, PING_INTERVAL, signalled};
use super::frame::StateFrame;
use crate::session::Session;

/// Serve frames at `hz` until the client, the session or the server ends; returns the reader.
pub async fn run<W: Sink<Message> + Unpin + Send>(
    conn: Connection<W>,
    session: &Arc<Session>,
    hz: f64,
) -> JoinHandle<()> {
    let Connection {
        mut writer,
        mut replies,
        mut reader,
        mut signals,
    } = conn;
    let inertia = session.config.inertia;
    let mut updates = session.subscribe();
    // The state now, at once.
    let first = updates.borrow_and_update().clone();
    let mut last_version = first.version;
    if !writer
        .frame(StateFrame::of_published(&first, &inertia))
        .await
    {
        return reader;
    }
    let mut ping =
        tokio::time::interval_at(tokio::time::Instant::now() + PING_INTERVAL, PING_INTERVAL);
    let mut ticker = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / hz));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = Instant::now();
    let mut last_tick: Option<u64> = None;
    // Made once, not per loop turn: a fresh waiter each turn costs a notify per frame.
    let stopping = signalled(&mut signals.shutdown);
    let deleted = signalled(&mut signals.closed);
    tokio::pin!(stopping, deleted);
    loop {
        tokio::select! {
            biased;
            _ = &mut stopping => {
                writer.close(1001, "server shutting down").await;
                break;
            }
            _ = &mut deleted => {
                writer.close(4000, "session deleted").await;
                break;
            }
            _ = &mut reader => break,
            Some(reply) = replies.recv() => if !writer.send(reply).await { break },
            _ = ping.tick() => if !writer.send(Message::Ping(Vec::new().into())).await { break },
            _ = ticker.tick() => {
                let p = updates.borrow_and_update().clone();
                let idx = (start.elapsed().as_secs_f64() * hz).round() as u64;
                if p.running {
                    if let Some(prev) = last_tick {
                        writer.dropped += idx.saturating_sub(prev + 1);
                    }
                    last_tick = Some(idx);
                } else {
                    last_tick = None;
                }
                if p.running || p.version != last_version {
                    last_version = p.version;
                    if !writer.frame(StateFrame::of_published(&p, &inertia)).await {
                        break;
                    }
                }
            }
        }
    }
    reader
}
