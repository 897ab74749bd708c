//! Step pacing: one frame per n-th simulation step, read from the history whenever the
//! session publishes; at most [`MAX_FRAMES_PER_WAKE`] per wake-up (older ones are dropped and
//! counted).

use std::sync::Arc;

use axum::extract::ws::Message;
use futures_util::Sink;
use tokio::task::JoinHandle;

use super::conn::{Connection, MAX_FRAMES_PER_WAKE, PING_INTERVAL, signalled};
use super::frame::StateFrame;
use crate::http::wire::state::SampleView;
use crate::session::Session;

/// Serve one frame per `n` steps until the client, the session or the server ends; returns the
/// reader.
pub async fn run<W: Sink<Message> + Unpin + Send>(
    conn: Connection<W>,
    session: &Arc<Session>,
    n: u64,
) -> JoinHandle<()> {
    let Connection {
        mut writer,
        mut replies,
        mut reader,
        mut signals,
    } = conn;
    let inertia = session.config.inertia;
    let dt = session.time_dt().1;
    let mut updates = session.subscribe();
    let mut last_t = updates.borrow_and_update().t;
    let mut ping =
        tokio::time::interval_at(tokio::time::Instant::now() + PING_INTERVAL, PING_INTERVAL);
    let stopping = signalled(&mut signals.shutdown);
    let deleted = signalled(&mut signals.closed);
    tokio::pin!(stopping, deleted);
    'outer: loop {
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
            changed = updates.changed() => {
                if changed.is_err() {
                    break;
                }
                let p = updates.borrow_and_update().clone();
                let (samples, _) = session.history_since(Some(last_t));
                if let Some(last) = samples.last() {
                    last_t = last.t;
                }
                let step_of = |t: f64| (t / dt).round() as u64;
                let picked: Vec<_> = samples
                    .iter()
                    .filter(|s| step_of(s.t).is_multiple_of(n))
                    .collect();
                let skip = picked.len().saturating_sub(MAX_FRAMES_PER_WAKE);
                writer.dropped += skip as u64;
                for s in picked.into_iter().skip(skip) {
                    let f = StateFrame {
                        kind: "state",
                        seq: 0,
                        dropped: 0,
                        wall_time: 0.0,
                        step: step_of(s.t),
                        sample: SampleView::of(&inertia, s),
                        pointing_error: None,
                        running: p.running,
                        lag: p.lag,
                    };
                    if !writer.frame(f).await {
                        break 'outer;
                    }
                }
            }
        }
    }
    reader
}
