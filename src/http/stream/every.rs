//! Step pacing: one frame per n-th simulation step, read from the history whenever the
//! session publishes; at most [`MAX_FRAMES_PER_WAKE`] per wake-up (older ones are dropped and
//! counted).

use std::sync::Arc;

use axum::extract::ws::Message;
use futures_util::Sink;

use super::conn::{Connection, MAX_FRAMES_PER_WAKE};
use super::frame::StateFrame;
use crate::http::wire::state::SampleView;
use crate::session::Session;

/// Serve one frame per `n` steps until the client, the session or the server ends.
pub async fn run<W: Sink<Message> + Unpin + Send>(
    mut conn: Connection<W>,
    session: &Arc<Session>,
    n: u64,
) {
    let inertia = session.config.inertia;
    let dt = session.time_dt().1;
    let mut updates = session.subscribe();
    let mut last_t = updates.borrow_and_update().t;
    while let Some(changed) = conn.next(updates.changed()).await {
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
        conn.writer.dropped += skip as u64;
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
            if !conn.writer.frame(f).await {
                return;
            }
        }
    }
}
