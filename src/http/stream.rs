//! `GET /v1/sessions/{id}/stream`: the websocket stream of a session's state, and the commands a
//! client may send on it.
//!
//! Each client has its own task pair: a reader that executes commands, and a writer that sends
//! frames. The writer reads the session's latest published state (a `watch`: latest-wins), so a
//! slow client skips frames, is told how many through `dropped`, and never slows the
//! simulation, the other clients, or grows a queue. Sends that do not complete within
//! [`SEND_TIMEOUT`] close the connection (the client stopped reading). Keepalive: a ping every
//! [`PING_INTERVAL`].
//!
//! Close codes: 1000 normal (client closed), 1001 server shutting down, 4000 session deleted,
//! 1011 server error.

use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::{SinkExt, StreamExt};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use tokio::sync::mpsc;

use super::error::ApiError;
use super::types::{RateSpec, StepRequest};
use crate::model::State;
use crate::session::{Change, Published, Registry, Session, StepAmount};
use crate::spec::{ControllerSpec, ReferenceSpec};
use crate::torus::wrap_2pi;

/// Default frame rate, Hz.
pub const DEFAULT_HZ: f64 = 30.0;
/// Highest frame rate a client may ask for, Hz.
pub const MAX_HZ: f64 = 1000.0;
/// A send that takes longer than this closes the connection.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(10);
/// Keepalive ping period.
pub const PING_INTERVAL: Duration = Duration::from_secs(15);
/// Most frames sent per wake-up in `every` mode; older pending steps are dropped.
pub const MAX_FRAMES_PER_WAKE: usize = 256;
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

/// Query of the stream endpoint.
#[derive(Debug, Clone, Copy, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct StreamQuery {
    /// Frames per second (default 30, at most 1000).
    pub hz: Option<f64>,
    /// Instead of a frame rate: one frame every n-th simulation step.
    pub every: Option<u64>,
    /// `json` (default) or `binary`.
    #[serde(default)]
    pub format: StreamFormat,
}

/// How frames are paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// A frame per tick while running, and on every change while not running.
    Hz(f64),
    /// One frame per n-th step, from the history.
    Every(u64),
}

impl StreamQuery {
    /// Validate.
    pub fn pace(&self) -> Result<Pace, ApiError> {
        match (self.hz, self.every) {
            (Some(_), Some(_)) => Err(ApiError::invalid("give `hz` or `every`, not both")),
            (_, Some(n)) if n == 0 || n > 1_000_000 => {
                Err(ApiError::invalid("every must be in [1, 1000000]"))
            }
            (_, Some(n)) => Ok(Pace::Every(n)),
            (Some(h), None) if !(h.is_finite() && h > 0.0 && h <= MAX_HZ) => Err(
                ApiError::invalid(format!("hz must be in (0, {MAX_HZ}], got {h}")),
            ),
            (Some(h), None) => Ok(Pace::Hz(h)),
            (None, None) => Ok(Pace::Hz(DEFAULT_HZ)),
        }
    }
}

/// What one frame shows.
#[derive(Debug, Clone, Copy)]
struct FrameData {
    t: f64,
    step: u64,
    state: State,
    torque: [f64; 2],
    reference: Option<[f64; 4]>,
    error: Option<[f64; 3]>,
    pointing_error: Option<f64>,
    energy: f64,
    running: bool,
    lag: f64,
}

impl FrameData {
    fn of_published(p: &Published) -> Self {
        Self {
            t: p.t,
            step: p.steps,
            state: p.state,
            torque: p.torque,
            reference: p.reference.map(|r| [r.q[0], r.q[1], r.qdot[0], r.qdot[1]]),
            error: p.error.map(|e| [e.e[0], e.e[1], e.norm]),
            pointing_error: p.pointing_error,
            energy: p.energy,
            running: p.running,
            lag: p.lag,
        }
    }
}

#[derive(Serialize)]
struct Pair {
    theta: f64,
    phi: f64,
}

#[derive(Serialize)]
struct RefJson {
    theta: f64,
    phi: f64,
    theta_dot: f64,
    phi_dot: f64,
}

#[derive(Serialize)]
struct ErrJson {
    theta: f64,
    phi: f64,
    norm: f64,
}

#[derive(Serialize)]
struct StateFrame {
    #[serde(rename = "type")]
    kind: &'static str,
    seq: u64,
    dropped: u64,
    t: f64,
    wall_time: f64,
    step: u64,
    theta: f64,
    phi: f64,
    theta_unwrapped: f64,
    phi_unwrapped: f64,
    theta_dot: f64,
    phi_dot: f64,
    energy: f64,
    torque: Pair,
    reference: Option<RefJson>,
    error: Option<ErrJson>,
    pointing_error: Option<f64>,
    running: bool,
    lag: f64,
}

fn wall_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn encode(f: &FrameData, seq: u64, dropped: u64, format: StreamFormat) -> Message {
    let s = &f.state;
    let wall = wall_time();
    match format {
        StreamFormat::Json => {
            let frame = StateFrame {
                kind: "state",
                seq,
                dropped,
                t: f.t,
                wall_time: wall,
                step: f.step,
                theta: wrap_2pi(s.theta),
                phi: wrap_2pi(s.phi),
                theta_unwrapped: s.theta,
                phi_unwrapped: s.phi,
                theta_dot: s.theta_dot,
                phi_dot: s.phi_dot,
                energy: f.energy,
                torque: Pair {
                    theta: f.torque[0],
                    phi: f.torque[1],
                },
                reference: f.reference.map(|r| RefJson {
                    theta: r[0],
                    phi: r[1],
                    theta_dot: r[2],
                    phi_dot: r[3],
                }),
                error: f.error.map(|e| ErrJson {
                    theta: e[0],
                    phi: e[1],
                    norm: e[2],
                }),
                pointing_error: f.pointing_error,
                running: f.running,
                lag: f.lag,
            };
            Message::Text(Utf8Bytes::from(
                serde_json::to_string(&frame).unwrap_or_default(),
            ))
        }
        StreamFormat::Binary => {
            let r = f.reference.unwrap_or([f64::NAN; 4]);
            let e = f.error.unwrap_or([f64::NAN; 3]);
            let values: [f64; BINARY_FIELDS] = [
                seq as f64,
                dropped as f64,
                f.t,
                wall,
                f.step as f64,
                wrap_2pi(s.theta),
                wrap_2pi(s.phi),
                s.theta_dot,
                s.phi_dot,
                f.torque[0],
                f.torque[1],
                r[0],
                r[1],
                e[0],
                e[1],
                e[2],
                if f.running { 1.0 } else { 0.0 },
                f.lag,
            ];
            let mut bytes = Vec::with_capacity(8 * BINARY_FIELDS);
            for v in values {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            Message::Binary(bytes.into())
        }
    }
}

/// A command a client sends on the stream.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum Command {
    SetReference {
        reference: Option<ReferenceSpec>,
    },
    SetController {
        controller: ControllerSpec,
    },
    Run {
        #[serde(default = "one")]
        rate: RateSpec,
        #[serde(default)]
        until: Option<f64>,
    },
    Pause,
    Step {
        #[serde(default)]
        duration: Option<f64>,
        #[serde(default)]
        steps: Option<u64>,
    },
}

fn one() -> RateSpec {
    RateSpec::Factor(1.0)
}

fn error_frame(id: &Value, e: &ApiError) -> Message {
    let p = e.problem();
    let v = serde_json::json!({
        "type": "error",
        "id": id,
        "title": p.title,
        "status": p.status,
        "detail": p.detail,
        "problem": p,
    });
    Message::Text(Utf8Bytes::from(v.to_string()))
}

async fn execute(session: &Arc<Session>, text: &str) -> Message {
    let mut v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            return error_frame(
                &Value::Null,
                &ApiError::bad_request(format!("malformed command: {e}")),
            );
        }
    };
    let id = v
        .as_object_mut()
        .and_then(|o| o.remove("id"))
        .unwrap_or(Value::Null);
    let cmd: Command = match serde_json::from_value(v) {
        Ok(c) => c,
        Err(e) => return error_frame(&id, &ApiError::invalid(format!("invalid command: {e}"))),
    };
    let result: Result<(), ApiError> = async {
        match cmd {
            Command::SetReference { reference } => {
                session.change(Change::Reference(reference)).await?;
            }
            Command::SetController { controller } => {
                session.change(Change::Controller(controller)).await?;
            }
            Command::Run { rate, until } => session.run(rate.into(), until)?,
            Command::Pause => session.pause(),
            Command::Step { duration, steps } => {
                let req = StepRequest { duration, steps };
                let amount = match (req.duration, req.steps) {
                    (Some(d), None) => StepAmount::Duration(d),
                    (None, Some(n)) => StepAmount::Steps(n),
                    _ => {
                        return Err(ApiError::invalid(
                            "give exactly one of `duration` or `steps`",
                        ));
                    }
                };
                session.step(amount).await?;
            }
        }
        Ok(())
    }
    .await;
    match result {
        Ok(()) => Message::Text(Utf8Bytes::from(
            serde_json::json!({"type": "ack", "id": id, "t": session.snapshot().sim.time()})
                .to_string(),
        )),
        Err(e) => error_frame(&id, &e),
    }
}

/// Resolves once the flag is (or becomes) true; pends for ever if its sender is gone.
async fn signalled(rx: &mut tokio::sync::watch::Receiver<bool>) {
    if rx.wait_for(|v| *v).await.is_err() {
        std::future::pending::<()>().await;
    }
}

fn close(code: u16, reason: &'static str) -> Message {
    Message::Close(Some(CloseFrame {
        code,
        reason: Utf8Bytes::from_static(reason),
    }))
}

/// Serve one websocket client of `session`.
pub async fn serve(
    socket: WebSocket,
    session: Arc<Session>,
    registry: Arc<Registry>,
    pace: Pace,
    format: StreamFormat,
) {
    let (mut tx, mut rx) = socket.split();
    let (reply_tx, mut reply_rx) = mpsc::channel::<Message>(32);
    let reader_session = session.clone();
    let mut reader = tokio::spawn(async move {
        while let Some(msg) = rx.next().await {
            match msg {
                Ok(Message::Text(t)) => {
                    let reply = execute(&reader_session, t.as_str()).await;
                    if reply_tx.send(reply).await.is_err() {
                        break;
                    }
                }
                Ok(Message::Binary(_)) => {
                    let e = ApiError::bad_request("commands are JSON text frames");
                    if reply_tx.send(error_frame(&Value::Null, &e)).await.is_err() {
                        break;
                    }
                }
                Ok(Message::Close(_)) | Err(_) => break,
                Ok(_) => {} // ping/pong are handled by the protocol layer
            }
        }
    });
    let mut updates = session.subscribe();
    let mut closed = session.closed_signal();
    let mut shutdown = registry.shutdown_signal();
    let dt = session.time_dt().1;
    let mut ping =
        tokio::time::interval_at(tokio::time::Instant::now() + PING_INTERVAL, PING_INTERVAL);
    let period = match pace {
        Pace::Hz(h) => Duration::from_secs_f64(1.0 / h),
        Pace::Every(_) => Duration::from_secs(3600),
    };
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = Instant::now();
    let (mut seq, mut pending_dropped) = (0u64, 0u64);
    let mut last_tick: Option<u64> = None;
    let mut last_version = 0u64;
    let mut last_t = f64::NEG_INFINITY;
    // First frame: the state now.
    let first = updates.borrow_and_update().clone();
    last_version = last_version.max(first.version);
    if matches!(pace, Pace::Every(_)) {
        last_t = first.t;
    }
    // The state now, at once (in `every` mode frames come from the history instead).
    if matches!(pace, Pace::Hz(_)) {
        let msg = encode(&FrameData::of_published(&first), 0, 0, format);
        if !matches!(
            tokio::time::timeout(SEND_TIMEOUT, tx.send(msg)).await,
            Ok(Ok(()))
        ) {
            reader.abort();
            return;
        }
        seq = 1;
    }
    // Made once, not per loop turn: registering a fresh waiter each turn costs a notify per frame.
    let stopping = signalled(&mut shutdown);
    let deleted = signalled(&mut closed);
    tokio::pin!(stopping, deleted);
    macro_rules! send {
        ($msg:expr) => {
            match tokio::time::timeout(SEND_TIMEOUT, tx.send($msg)).await {
                Ok(Ok(())) => {}
                _ => break,
            }
        };
    }
    loop {
        tokio::select! {
            biased;
            _ = &mut stopping => {
                let _ = tokio::time::timeout(Duration::from_secs(1), tx.send(close(1001, "server shutting down"))).await;
                break;
            }
            _ = &mut deleted => {
                let _ = tokio::time::timeout(Duration::from_secs(1), tx.send(close(4000, "session deleted"))).await;
                break;
            }
            _ = &mut reader => break,
            Some(reply) = reply_rx.recv() => send!(reply),
            _ = ping.tick() => send!(Message::Ping(Vec::new().into())),
            _ = ticker.tick(), if matches!(pace, Pace::Hz(_)) => {
                let Pace::Hz(h) = pace else { unreachable!() };
                let p = updates.borrow_and_update().clone();
                let idx = (start.elapsed().as_secs_f64() * h).round() as u64;
                if p.running {
                    if let Some(prev) = last_tick {
                        pending_dropped += idx.saturating_sub(prev + 1);
                    }
                    last_tick = Some(idx);
                } else {
                    last_tick = None;
                }
                if p.running || p.version != last_version {
                    last_version = p.version;
                    let msg = encode(&FrameData::of_published(&p), seq, pending_dropped, format);
                    seq += 1;
                    pending_dropped = 0;
                    send!(msg);
                }
            }
            changed = updates.changed(), if matches!(pace, Pace::Every(_)) => {
                if changed.is_err() {
                    break;
                }
                let Pace::Every(n) = pace else { unreachable!() };
                let p = updates.borrow_and_update().clone();
                let (samples, _) = session.history_since(Some(last_t));
                let inertia = session.config.inertia;
                let picked: Vec<_> = samples.iter().filter(|s| ((s.t / dt).round() as u64).is_multiple_of(n)).collect();
                if let Some(last) = samples.last() {
                    last_t = last.t;
                }
                let skip = picked.len().saturating_sub(MAX_FRAMES_PER_WAKE);
                pending_dropped += skip as u64;
                let mut failed = false;
                for s in picked.into_iter().skip(skip) {
                    let c = s.control.as_ref();
                    let reference = c.and_then(|c| c.reference);
                    let seen = c.and_then(|c| c.measured).unwrap_or(s.state);
                    let error = reference.map(|r| {
                        let rs = crate::control::RefSample { q: [r[0], r[1]], qdot: [r[2], r[3]], qddot: [0.0; 2] };
                        let e = crate::control::tracking_error(&inertia, &seen, &rs);
                        [e.e[0], e.e[1], e.norm]
                    });
                    let f = FrameData {
                        t: s.t,
                        step: (s.t / dt).round() as u64,
                        state: s.state,
                        torque: s.torque,
                        reference,
                        error,
                        pointing_error: None,
                        energy: crate::model::kinetic_energy(&inertia, &s.state),
                        running: p.running,
                        lag: p.lag,
                    };
                    let msg = encode(&f, seq, pending_dropped, format);
                    seq += 1;
                    pending_dropped = 0;
                    if !matches!(tokio::time::timeout(SEND_TIMEOUT, tx.send(msg)).await, Ok(Ok(()))) {
                        failed = true;
                        break;
                    }
                }
                if failed {
                    break;
                }
            }
        }
    }
    reader.abort();
}
