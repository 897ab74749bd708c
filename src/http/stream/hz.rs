//! Frame-rate pacing: a frame per tick while the session runs (counting the ticks a slow
//! client missed as `dropped`), and one per change while it does not.

use std::sync::Arc;
use std::time::Instant;

use axum::extract::ws::Message;
use futures_util::Sink;

use super::conn::Connection;
use super::frame::StateFrame;
use crate::session::Session;

/// Serve frames at `hz` until the client, the session or the server ends.
pub async fn run<W: Sink<Message> + Unpin + Send>(
    mut conn: Connection<W>,
    session: &Arc<Session>,
    hz: f64,
) {
    let inertia = session.config.inertia;
    let mut updates = session.subscribe();
    // The state now, at once.
    let first = updates.borrow_and_update().clone();
    let mut last_version = first.version;
    if !conn
        .writer
        .frame(StateFrame::of_published(&first, &inertia))
        .await
    {
        return;
    }
    let mut ticker = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / hz));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = Instant::now();
    let mut last_tick: Option<u64> = None;
    while conn.next(ticker.tick()).await.is_some() {
        let p = updates.borrow_and_update().clone();
        let idx = (start.elapsed().as_secs_f64() * hz).round() as u64;
        if p.running {
            if let Some(prev) = last_tick {
                conn.writer.dropped += idx.saturating_sub(prev + 1);
            }
            last_tick = Some(idx);
        } else {
            last_tick = None;
        }
        if (p.running || p.version != last_version)
            && !conn
                .writer
                .frame(StateFrame::of_published(&p, &inertia))
                .await
        {
            break;
        }
        last_version = p.version;
    }
}
