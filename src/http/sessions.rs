//! Handlers of the sessions API. Thin: parse, call the session layer, render.

use std::sync::Arc;

use axum::extract::State as AxState;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::{ApiJson, ApiPath, ApiQuery};
use super::types::*;
use crate::session::{Change, Session, StepAmount};

fn parse_id(id: &str) -> Result<Uuid, ApiError> {
    Uuid::parse_str(id).map_err(|_| ApiError::not_found(format!("no session with id {id:?}")))
}

fn lookup(state: &AppState, id: &str) -> Result<Arc<Session>, ApiError> {
    Ok(state.registry.get(parse_id(id)?)?)
}

/// Create a session.
#[utoipa::path(post, path = "/v1/sessions", tag = "sessions", request_body = CreateSession,
    responses(
        (status = 201, description = "Created", body = SessionView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Session cap reached", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_session(
    AxState(state): AxState<AppState>,
    ApiJson(body): ApiJson<CreateSession>,
) -> Result<Response, ApiError> {
    let config = body.parse()?;
    let session = state.registry.create(config)?;
    let view = SessionView::of(&session);
    let location = format!("/v1/sessions/{}", session.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        axum::Json(view),
    )
        .into_response())
}

/// List sessions.
#[utoipa::path(get, path = "/v1/sessions", tag = "sessions",
    responses((status = 200, description = "Live sessions", body = SessionList)))]
pub async fn list_sessions(AxState(state): AxState<AppState>) -> ApiJson<SessionList> {
    let sessions = state
        .registry
        .list()
        .iter()
        .map(|s| SessionView::of(s))
        .collect();
    ApiJson(SessionList {
        sessions,
        max_sessions: state.registry.max_sessions(),
    })
}

/// Get a session.
#[utoipa::path(get, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session", body = SessionView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &id)?;
    Ok(ApiJson(SessionView::of(&session)))
}

/// Delete a session.
#[utoipa::path(delete, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    state.registry.remove(parse_id(&id)?)?;
    Ok(StatusCode::NO_CONTENT)
}

/// Advance a session by `duration` seconds or `steps` output intervals.
#[utoipa::path(post, path = "/v1/sessions/{id}/step", tag = "sessions", request_body = StepRequest,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The new state", body = StepResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session is running", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request or work limit exceeded; session unchanged", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn step_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<StepRequest>,
) -> Result<ApiJson<StepResponse>, ApiError> {
    let session = lookup(&state, &id)?;
    let amount = match (body.duration, body.steps) {
        (Some(d), None) => StepAmount::Duration(d),
        (None, Some(n)) => StepAmount::Steps(n),
        _ => {
            return Err(ApiError::invalid(
                "give exactly one of `duration` (s) or `steps`",
            ));
        }
    };
    let out = session.step(amount).await?;
    Ok(ApiJson(StepResponse {
        state: StateView::of(&out.snapshot),
        intervals: out.intervals,
        work: out.work.into(),
    }))
}

/// Replace the controller of a live session (its integral states restart at zero).
#[utoipa::path(put, path = "/v1/sessions/{id}/controller", tag = "sessions", request_body = ControllerSpec,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session with its new controller", body = SessionView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid controller; session unchanged", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_controller(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<ControllerSpec>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &id)?;
    session.change(Change::Controller(body)).await?;
    Ok(ApiJson(SessionView::of(&session)))
}

/// Replace the reference of a live session (`null` removes it).
#[utoipa::path(put, path = "/v1/sessions/{id}/reference", tag = "sessions", request_body = Option<ReferenceSpec>,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session with its new reference", body = SessionView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid reference; session unchanged", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_reference(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<Option<ReferenceSpec>>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &id)?;
    session.change(Change::Reference(body)).await?;
    Ok(ApiJson(SessionView::of(&session)))
}

/// Start running in real time x `rate` (or as fast as possible with `"max"`, which needs
/// `until`). Calling it on a running session changes its rate.
#[utoipa::path(post, path = "/v1/sessions/{id}/run", tag = "sessions", request_body = RunRequest,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "Running", body = StateView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid rate or until", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn run_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<RunRequest>,
) -> Result<ApiJson<StateView>, ApiError> {
    let session = lookup(&state, &id)?;
    session.run(body.rate.into(), body.until)?;
    Ok(ApiJson(StateView::of(&session.snapshot())))
}

/// Stop a running session (no-op when it is not running).
#[utoipa::path(post, path = "/v1/sessions/{id}/pause", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "Paused", body = StateView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn pause_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<StateView>, ApiError> {
    let session = lookup(&state, &id)?;
    session.pause();
    Ok(ApiJson(StateView::of(&session.snapshot())))
}

/// Stream the session's state over a websocket (see the README for the frame layout and
/// commands). Unknown sessions are a 404 before the upgrade.
#[utoipa::path(get, path = "/v1/sessions/{id}/stream", tag = "streams",
    params(("id" = String, Path, description = "Session id (UUID)"), super::stream::StreamQuery),
    responses(
        (status = 101, description = "Switching to the websocket protocol"),
        (status = 400, description = "Bad query or not a websocket request", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid hz or every", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn stream_session(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<super::stream::StreamQuery>,
    ws: Result<
        axum::extract::WebSocketUpgrade,
        axum::extract::ws::rejection::WebSocketUpgradeRejection,
    >,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &id)?;
    let pace = q.pace()?;
    let ws = ws
        .map_err(|r| ApiError::new(StatusCode::BAD_REQUEST, "websocket-required", r.body_text()))?;
    let registry = state.registry.clone();
    let format = q.format;
    Ok(ws.on_upgrade(move |socket| super::stream::serve(socket, session, registry, pace, format)))
}

/// The current state.
#[utoipa::path(get, path = "/v1/sessions/{id}/state", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The current state", body = StateView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_state(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<StateView>, ApiError> {
    Ok(ApiJson(StateView::of(&lookup(&state, &id)?.snapshot())))
}

/// The recorded history, as JSON or CSV (`?format=csv`, columns as the JSON sample fields).
#[utoipa::path(get, path = "/v1/sessions/{id}/trajectory", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)"), TrajectoryQuery),
    responses(
        (status = 200, description = "Samples, oldest first", body = Trajectory,
            content((Trajectory = "application/json"), (String = "text/csv"))),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_trajectory(
    AxState(state): AxState<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<TrajectoryQuery>,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &id)?;
    let inertia = session.config.inertia;
    let (samples, evicted) = session.history_since(q.since);
    let views = samples.iter().map(|s| SampleView::of(&inertia, s));
    Ok(match q.format {
        TrajectoryFormat::Json => {
            let events = session
                .control_specs()
                .1
                .iter()
                .map(EventView::from)
                .collect();
            axum::Json(Trajectory {
                samples: views.collect(),
                evicted,
                events,
            })
            .into_response()
        }
        TrajectoryFormat::Csv => {
            let mut out = String::with_capacity(64 + samples.len() * 160);
            out.push_str(CSV_HEADER);
            out.push('\n');
            for v in views {
                v.csv_row(&mut out);
            }
            ([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], out).into_response()
        }
    })
}

/// Liveness.
#[utoipa::path(get, path = "/healthz", tag = "meta",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz(AxState(state): AxState<AppState>) -> ApiJson<Health> {
    ApiJson(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        sessions: state.registry.list().len(),
    })
}
