//! `GET /v1/sessions/{id}/stream`: the websocket stream of a session's state, and the commands a
//! client may send on it.
//!
//! Each client has a reader task that executes commands ([`command`]) and a writer that sends
//! frames ([`frame`]) paced in one of two modes: [`hz`] (a frame per tick of a frame rate, from
//! the session's latest published state: a `watch`, so a slow client skips frames, is told how
//! many through `dropped`, and never slows the simulation, the other clients, or grows a queue)
//! or [`every`] (one frame per n-th simulation step, from the history). The socket logic is
//! generic over `Sink`/`Stream` so tests can drive it with channels. Sends that do not complete
//! within [`SEND_TIMEOUT`] close the connection (the client stopped reading). Keepalive: a ping
//! every [`PING_INTERVAL`].
//!
//! Close codes: 1000 normal (client closed), 1001 server shutting down, 4000 session deleted,
//! 1011 server error.

pub mod command;
pub mod conn;
pub mod every;
pub mod frame;
pub mod hz;

use std::sync::Arc;

use axum::extract::State as AxState;
use axum::extract::ws::Message;
use axum::response::Response;
use futures_util::{Sink, Stream, StreamExt};
use serde::Deserialize;
use serde_json::Value;
use tokio::sync::mpsc;

pub use conn::{Connection, MAX_FRAMES_PER_WAKE, PING_INTERVAL, SEND_TIMEOUT, Signals, Writer};
pub use frame::{BINARY_FIELDS, StreamFormat};

use super::extract::{ApiPath, ApiQuery};
use super::sessions::lookup;
use super::wire::{ApiError, Problem, ProblemType};
use crate::http::state::AppState;
use crate::session::{Registry, Session};

/// Default frame rate, Hz.
pub const DEFAULT_HZ: f64 = 30.0;
/// Highest frame rate a client may ask for, Hz.
pub const MAX_HZ: f64 = 1000.0;
/// Largest `every`.
pub const MAX_EVERY: u64 = 1_000_000;

/// Query of the stream endpoint.
#[derive(Debug, Clone, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct StreamQuery {
    /// Frames per second, in (0, 1000] (default 30).
    #[param(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub hz: Option<f64>,
    /// Instead of a frame rate: one frame every n-th simulation step, n in [1, 1000000].
    #[param(minimum = 1, maximum = 1000000)]
    pub every: Option<u64>,
    /// `json` (default) or `binary`.
    #[serde(default)]
    pub format: StreamFormat,
    /// A single-use ticket from `POST /v1/stream-tickets`, for clients that cannot send an
    /// `Authorization` header on a websocket (browsers).
    #[param(max_length = 64)]
    pub ticket: Option<String>,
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
            (_, Some(n)) if n == 0 || n > MAX_EVERY => Err(ApiError::invalid(format!(
                "every must be in [1, {MAX_EVERY}]"
            ))),
            (_, Some(n)) => Ok(Pace::Every(n)),
            (Some(h), None) if !(h.is_finite() && h > 0.0 && h <= MAX_HZ) => Err(
                ApiError::invalid(format!("hz must be in (0, {MAX_HZ}], got {h}")),
            ),
            (Some(h), None) => Ok(Pace::Hz(h)),
            (None, None) => Ok(Pace::Hz(DEFAULT_HZ)),
        }
    }
}

/// Stream a session's state over a websocket.
///
/// Frames in JSON (the shared sample fields plus `seq`, `dropped`, `step`, `wall_time`,
/// `running`, `lag`) or binary, paced by `hz` or `every`; commands (`set_reference`,
/// `set_controller`, `run`, `pause`, `step`) as JSON text frames. See the README for the frame
/// layout. Unknown sessions are a 404 before the upgrade.
#[utoipa::path(get, path = "/v1/sessions/{id}/stream", tag = "streams",
    params(("id" = String, Path, description = "Session id (UUID)"), StreamQuery),
    responses(
        (status = 101, description = "Switching to the websocket protocol"),
        (status = 400, description = "Bad query or not a websocket request", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid hz or every", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn stream_session(
    AxState(state): AxState<AppState>,
    axum::Extension(who): axum::Extension<crate::auth::Principal>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<StreamQuery>,
    ws: Result<
        axum::extract::WebSocketUpgrade,
        axum::extract::ws::rejection::WebSocketUpgradeRejection,
    >,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &who, &id)?;
    let pace = q.pace()?;
    let ws = ws.map_err(|r| ApiError::new(ProblemType::WebsocketRequired, r.body_text()))?;
    let registry = state.registry.clone();
    let caller = command::Caller {
        registry: state.registry.clone(),
        limits: state.limits.clone(),
        gate: state.gate.clone(),
        admission: state.admission.clone(),
        who,
    };
    let format = q.format;
    let ws = ws
        .max_message_size(MAX_MESSAGE_BYTES)
        .max_frame_size(MAX_MESSAGE_BYTES);
    Ok(ws.on_upgrade(move |socket| {
        let (tx, rx) = socket.split();
        serve(tx, rx, session, registry, caller, pace, format)
    }))
}

/// Largest message (and frame) a client may send: commands are small JSON objects. A larger one
/// closes the connection with 1009.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// The close code for a read error: 1009 for a message over the size cap, 1007 for text that
/// is not UTF-8, 1002 for other protocol violations, 1011 otherwise.
fn close_code(e: &(dyn std::error::Error + 'static)) -> (u16, &'static str) {
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(err) = cur {
        if let Some(t) = err.downcast_ref::<tungstenite::Error>() {
            return match t {
                tungstenite::Error::Capacity(_) => (1009, "message too big (at most 64 KiB)"),
                tungstenite::Error::Utf8(_) => (1007, "text frame is not UTF-8"),
                tungstenite::Error::Protocol(_) => (1002, "protocol error"),
                _ => (1011, "read error"),
            };
        }
        cur = err.source();
    }
    (1011, "read error")
}

/// Serve one websocket client of `session`: `tx`/`rx` are the two halves of the socket (or
/// channels in tests).
pub async fn serve<W, R, E>(
    tx: W,
    mut rx: R,
    session: Arc<Session>,
    registry: Arc<Registry>,
    caller: command::Caller,
    pace: Pace,
    format: StreamFormat,
) where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send + 'static,
    E: std::error::Error + Send + 'static,
{
    let (reply_tx, reply_rx) = mpsc::channel::<Message>(32);
    let reader_session = session.clone();
    let reader = tokio::spawn(async move {
        while let Some(msg) = rx.next().await {
            let reply = match msg {
                Ok(Message::Text(t)) => {
                    command::execute(&reader_session, &caller, t.as_str()).await
                }
                Ok(Message::Binary(_)) => command::error_frame(
                    &Value::Null,
                    &ApiError::new(ProblemType::BadRequest, "commands are JSON text frames"),
                ),
                Ok(Message::Close(_)) => return None,
                // A protocol violation, an oversized message or bad UTF-8: say which, then close.
                Err(e) => return Some(close_code(&e)),
                Ok(_) => continue, // ping/pong are handled by the protocol layer
            };
            if reply_tx.send(reply).await.is_err() {
                return None;
            }
        }
        None
    });
    let writer = Writer::new(tx, format);
    let signals = Signals {
        shutdown: registry.shutdown_signal(),
        closed: session.closed_signal(),
        progress: session.progress_signal(),
    };
    let conn = Connection::new(writer, reply_rx, reader, signals);
    match pace {
        Pace::Hz(h) => hz::run(conn, &session, h).await,
        Pace::Every(n) => every::run(conn, &session, n).await,
    }
}
