//! Stream frames: the state frame (the shared [`SampleView`] plus stream fields) in JSON or
//! little-endian binary, and the close frames.

use std::time::{SystemTime, UNIX_EPOCH};

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes};
use serde::{Deserialize, Serialize};

use crate::http::wire::state::SampleView;
use crate::session::Published;

/// Number of f64 values in a binary frame.
pub const BINARY_FIELDS: usize = 18;

/// Frame encoding.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum StreamFormat {
    /// JSON text frames.
    #[default]
    Json,
    /// Little-endian f64 binary frames (layout in the README).
    Binary,
}

/// What one frame shows: the shared sample fields plus the stream's own.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StateFrame {
    /// Always "state".
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Frame sequence number on this connection.
    pub seq: u64,
    /// Frames skipped (latest-wins) since the previous frame.
    pub dropped: u64,
    /// Wall-clock time of sending, s since the Unix epoch.
    pub wall_time: f64,
    /// Output interval index of this state.
    pub step: u64,
    /// The shared fields.
    #[serde(flatten)]
    pub sample: SampleView,
    /// Angle between the LOS and the target direction (direction references), rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pointing_error: Option<f64>,
    /// Running on its own.
    pub running: bool,
    /// Simulated seconds behind wall clock x rate.
    pub lag: f64,
}

impl StateFrame {
    /// The frame of a published state.
    pub fn of_published(p: &Published, inertia: &crate::model::Inertia) -> Self {
        let mut sample = SampleView::bare(inertia, p.t, &p.state, p.torque);
        sample.reference = p
            .reference
            .map(|r| crate::http::wire::state::ReferenceView {
                theta: r.q[0],
                phi: r.q[1],
                theta_dot: r.qdot[0],
                phi_dot: r.qdot[1],
                preimage: None,
            });
        sample.tracking_error = p
            .error
            .map(|e| crate::http::wire::state::TrackingErrorView {
                theta: e.e[0],
                phi: e.e[1],
                norm: e.norm,
            });
        Self {
            kind: "state",
            seq: 0,
            dropped: 0,
            wall_time: 0.0,
            step: p.steps,
            sample,
            pointing_error: p.pointing_error,
            running: p.running,
            lag: p.lag,
        }
    }

    /// Encode with its sequence number and drop count, stamped with the wall clock now.
    pub fn encode(mut self, seq: u64, dropped: u64, format: StreamFormat) -> Message {
        self.seq = seq;
        self.dropped = dropped;
        self.wall_time = wall_time();
        match format {
            StreamFormat::Json => Message::Text(Utf8Bytes::from(
                serde_json::to_string(&self).unwrap_or_default(),
            )),
            StreamFormat::Binary => {
                let s = &self.sample;
                let r = s.reference;
                let e = s.tracking_error;
                let values: [f64; BINARY_FIELDS] = [
                    seq as f64,
                    dropped as f64,
                    s.t,
                    self.wall_time,
                    self.step as f64,
                    s.theta,
                    s.phi,
                    s.theta_dot,
                    s.phi_dot,
                    s.torque.theta,
                    s.torque.phi,
                    r.map_or(f64::NAN, |r| r.theta),
                    r.map_or(f64::NAN, |r| r.phi),
                    e.map_or(f64::NAN, |e| e.theta),
                    e.map_or(f64::NAN, |e| e.phi),
                    e.map_or(f64::NAN, |e| e.norm),
                    if self.running { 1.0 } else { 0.0 },
                    self.lag,
                ];
                let mut bytes = Vec::with_capacity(8 * BINARY_FIELDS);
                for v in values {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
                Message::Binary(bytes.into())
            }
        }
    }
}

fn wall_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A close frame.
pub fn close(code: u16, reason: &'static str) -> Message {
    Message::Close(Some(CloseFrame {
        code,
        reason: Utf8Bytes::from_static(reason),
    }))
}

/// A `progress` message: how far a long step (an operation) on the session has got. Sent as
/// JSON text whatever the stream's format, at most every 100 ms, and once when it is over.
pub fn progress(r: &crate::session::ProgressReport) -> Message {
    let fraction = if r.total == 0 {
        1.0
    } else {
        r.done as f64 / r.total as f64
    };
    let v = serde_json::json!({
        "type": "progress",
        "operation": r.operation.to_string(),
        "intervals_done": r.done,
        "intervals_total": r.total,
        "progress": fraction,
        "simulated_time": r.t,
        "finished": r.finished,
    });
    Message::Text(Utf8Bytes::from(v.to_string()))
}
