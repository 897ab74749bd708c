//! `GET /v1/foxglove`: Foxglove's WebSocket protocol (`foxglove.websocket.v1`), so a live
//! session opens in Foxglove with the gimbal in its 3D panel.
//!
//! Written here against the public spec (foxglove/ws-protocol `docs/spec.md`) rather than with
//! the Foxglove SDK's server: that server binds its own listener, while this endpoint lives on
//! gimbald's router, behind its authentication, tenants and limits, and reuses the sessions'
//! latest-wins `watch` so a slow Foxglove client is as harmless as a slow native one.
//!
//! Files: [`protocol`] (the messages and their binary layouts), [`topics`] (the channels,
//! schemas and messages a session has; MCAP recordings use the same), [`conn`] (one client),
//! [`services`] (service calls and published references), [`mcap`] (recordings).

pub mod conn;
pub mod mcap;
pub mod protocol;
pub mod services;
pub mod topics;

use axum::extract::State as AxState;
use axum::response::Response;
use futures_util::StreamExt;
use serde::Deserialize;

use super::extract::ApiQuery;
use super::wire::{ApiError, Problem, ProblemType};
use crate::http::state::AppState;

/// Largest message a Foxglove client may send (a subscribe to thousands of channels fits).
pub const MAX_MESSAGE_BYTES: usize = 1024 * 1024;

/// Query of the Foxglove endpoint.
#[derive(Debug, Clone, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct FoxgloveQuery {
    /// Only this session's channels (and `time` follows its simulated clock).
    pub session: Option<uuid::Uuid>,
    /// A single-use ticket from `POST /v1/stream-tickets`, for clients that cannot send an
    /// `Authorization` header (Foxglove in a browser).
    #[param(max_length = 64)]
    pub ticket: Option<String>,
}

/// Foxglove WebSocket endpoint.
///
/// Subprotocol `foxglove.websocket.v1` (or `foxglove.sdk.v1`, its newer name; others are
/// refused with 400). Advertises, for every
/// session the caller may see (or only `session`), the JSON channels `/sessions/{id}/state`,
/// `/sessions/{id}/tf` (`foxglove.FrameTransforms`), `/sessions/{id}/scene`
/// (`foxglove.SceneUpdate`) and `/sessions/{id}/events`, as sessions come and go; messages are
/// stamped with simulated time (ns) and `time` messages follow it. Services `set_reference`,
/// `set_controller`, `run`, `pause`, `step` (JSON, naming the `session`), and clientPublish on
/// `/sessions/{id}/reference`. See the README, "Watching in Foxglove".
#[utoipa::path(get, path = "/v1/foxglove", tag = "streams",
    params(FoxgloveQuery),
    responses(
        (status = 101, description = "Switching to foxglove.websocket.v1"),
        (status = 400, description = "Not a websocket request, or the subprotocol foxglove.websocket.v1 not offered", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session (with `session`)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn foxglove(
    AxState(state): AxState<AppState>,
    axum::Extension(who): axum::Extension<crate::auth::Principal>,
    ApiQuery(q): ApiQuery<FoxgloveQuery>,
    headers: axum::http::HeaderMap,
    ws: Result<
        axum::extract::WebSocketUpgrade,
        axum::extract::ws::rejection::WebSocketUpgradeRejection,
    >,
) -> Result<Response, ApiError> {
    if let Some(id) = q.session {
        state.registry.get_for(id, &who)?;
    }
    let ws = ws.map_err(|r| ApiError::new(ProblemType::WebsocketRequired, r.body_text()))?;
    let offered = headers
        .get_all(axum::http::header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| protocol::SUBPROTOCOLS.contains(&p.trim()));
    if !offered {
        return Err(ApiError::new(
            ProblemType::WebsocketRequired,
            format!(
                "this endpoint speaks only the subprotocol {} (or its newer name {}): offer it in \
                 Sec-WebSocket-Protocol",
                protocol::SUBPROTOCOLS[0],
                protocol::SUBPROTOCOLS[1]
            ),
        ));
    }
    let ctx = services::Context {
        registry: state.registry.clone(),
        caller: crate::http::stream::command::Caller {
            registry: state.registry.clone(),
            limits: state.limits.clone(),
            gate: state.gate.clone(),
            admission: state.admission.clone(),
            who,
        },
        scope: q.session,
    };
    let ws = ws
        .protocols(protocol::SUBPROTOCOLS)
        .max_message_size(MAX_MESSAGE_BYTES)
        .max_frame_size(MAX_MESSAGE_BYTES);
    Ok(ws.on_upgrade(move |socket| {
        let (tx, rx) = socket.split();
        conn::serve(tx, rx, ctx)
    }))
}
