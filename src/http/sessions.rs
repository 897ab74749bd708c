//! Handlers of the sessions API. Thin: parse, call the session layer, render.

use std::sync::Arc;

use axum::extract::State as AxState;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use uuid::Uuid;

use super::extract::{ApiJson, ApiPath, ApiQuery};
use super::state::AppState;
use super::wire::operation::OperationView;
use super::wire::session::*;
use super::wire::state::StateView;
use super::wire::{ApiError, ControllerSpec, Problem, ProblemType, ReferenceSpec};
use crate::auth::Principal;
use crate::session::{Change, Session};
use axum::Extension;

fn parse_id(id: &str) -> Result<Uuid, ApiError> {
    Uuid::parse_str(id).map_err(|_| ApiError::not_found(format!("no session with id {id:?}")))
}

/// The session `who` asked for: another tenant's is "not found", as is an unknown one.
pub(super) fn lookup(
    state: &AppState,
    who: &Principal,
    id: &str,
) -> Result<Arc<Session>, ApiError> {
    Ok(state.registry.get_for(parse_id(id)?, who)?)
}

/// Create a session.
///
/// A session is a simulation of one gimbal: inertia, initial state, integrator, and the
/// controller, reference and plant options that drive it. Its first history sample is the
/// initial state at t = 0. The answer carries the session and a `Location` header.
#[utoipa::path(post, path = "/v1/sessions", tag = "sessions", request_body = CreateSession,
    responses(
        (status = 201, description = "Created", body = SessionView,
            headers(("location" = String, description = "The session's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Session cap reached", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(body): ApiJson<CreateSession>,
) -> Result<Response, ApiError> {
    let config = body.parse()?;
    let request = body.with_seed(config.seed);
    let limit = state.limits.of(&who).map(|q| crate::session::OwnerLimit {
        sessions: q.sessions,
        history_samples: q.history_samples,
    });
    let session = state
        .registry
        .create(config, request, &who.tenant, limit)
        .await?;
    let view = SessionView::of(&session)?;
    let location = format!("/v1/sessions/{}", session.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        axum::Json(view),
    )
        .into_response())
}

/// List sessions.
///
/// Every live session with its current state, sorted by id, and the session cap.
#[utoipa::path(get, path = "/v1/sessions", tag = "sessions",
    responses((status = 200, description = "Live sessions", body = SessionList)))]
pub async fn list_sessions(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
) -> Result<ApiJson<SessionList>, ApiError> {
    let sessions = state
        .registry
        .list_for(&who)
        .iter()
        .map(|s| SessionView::of(s))
        .collect::<Result<_, _>>()?;
    Ok(ApiJson(SessionList {
        sessions,
        max_sessions: state.registry.max_sessions(),
    }))
}

/// Get a session.
///
/// Its configuration as given (defaults filled in), warnings, and current state.
#[utoipa::path(get, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session", body = SessionView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    Ok(ApiJson(SessionView::of(&session)?))
}

/// Delete a session.
///
/// Stops its run and closes its streams (close code 4000).
#[utoipa::path(delete, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    state.registry.remove_for(parse_id(&id)?, &who).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Advance a session by a duration or a number of steps.
///
/// Exactly one of `duration` (simulated seconds, rounded up to whole output intervals) or
/// `steps` (output intervals). Each interval is recorded as one history sample; a step that
/// pushes samples out of the history ring buffer says so in `evicted` and `warnings`. The step
/// runs on a copy and is committed whole, so a failed step leaves the session unchanged.
///
/// A step of more than 10,000 intervals is heavy work (admission gate, the tenant's heavy-jobs
/// quota). If it is still computing after 2 s, or the request has `Prefer: respond-async`, the
/// answer is 202 with `Location: /v1/operations/{id}`: follow it there (progress, ETA, then the
/// same answer as `result`) or cancel it with `DELETE`.
#[utoipa::path(post, path = "/v1/sessions/{id}/step", tag = "sessions", request_body = StepRequest,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The new state", body = StepResponse),
        (status = 202, description = "Followed as an operation (long, or `Prefer: respond-async`)", body = OperationView,
            headers(("location" = String, description = "The operation's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session is running, or an operation is stepping it", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, simulation failure or work limit exceeded; session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "A quota (heavy jobs, request rate) is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable, or no admission-gate slot in time; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn step_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    headers: axum::http::HeaderMap,
    ApiJson(body): ApiJson<StepRequest>,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &who, &id)?;
    let amount = body.amount();
    let intervals = session.intervals(amount)?;
    let respond_async = super::operations::prefers_async(&headers);
    if !respond_async && intervals <= super::operations::HEAVY_STEP_INTERVALS {
        let out = session.step(amount).await?;
        return Ok(ApiJson(super::operations::step_response(&session, out)?).into_response());
    }
    super::operations::step(&state, &who, session, amount, intervals, respond_async).await
}

/// Replace the controller of a live session.
///
/// Takes effect at the current simulated time (recorded as an event); integral states restart
/// at zero. The session is unchanged if the controller is invalid for it.
#[utoipa::path(put, path = "/v1/sessions/{id}/controller", tag = "sessions", request_body = ControllerSpec,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session with its new controller", body = SessionView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Conflicts with the session's state (e.g. a feedback controller without a reference, or `until` already past); session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid controller; session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_controller(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<ControllerSpec>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    set_controller(&session, &body).await?;
    Ok(ApiJson(SessionView::of(&session)?))
}

/// Replace the reference of a live session.
///
/// Takes effect at the current simulated time (recorded as an event); `null` removes the
/// reference (allowed for the open-loop controllers only).
#[utoipa::path(put, path = "/v1/sessions/{id}/reference", tag = "sessions",
    request_body(content = Option<ReferenceSpec>,
        example = json!({"type": "sinusoid", "center": {"theta": 0.0, "phi": 0.3},
            "amplitude": {"theta": 0.5, "phi": 0.2}, "frequency_hz": {"theta": 0.1, "phi": 0.1}})),
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The session with its new reference", body = SessionView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Conflicts with the session's state (e.g. a feedback controller without a reference, or `until` already past); session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid reference; session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_reference(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<Option<ReferenceSpec>>,
) -> Result<ApiJson<SessionView>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    set_reference(&session, body.as_ref()).await?;
    Ok(ApiJson(SessionView::of(&session)?))
}

/// Refuse to start one more run when `who`'s tenant already runs its quota (REST and stream
/// commands; re-rating a running session is not a new run).
pub(super) fn check_running_quota(
    registry: &crate::session::Registry,
    limits: &super::quota::Limits,
    who: &Principal,
    session: &Session,
) -> Result<(), ApiError> {
    let Some(q) = limits.of(who) else {
        return Ok(());
    };
    if session.run_info().running {
        return Ok(());
    }
    let running = registry
        .list()
        .iter()
        .filter(|s| s.owner == session.owner && s.run_info().running)
        .count();
    if running >= q.running {
        super::gate::rejected("running");
        return Err(ApiError::new(
            ProblemType::QuotaExceeded,
            format!(
                "running sessions: this tenant runs {running} of its {} at once; pause one first",
                q.running
            ),
        ));
    }
    Ok(())
}

/// Parse a controller and apply it to a live session (REST and stream commands).
pub(super) async fn set_controller(
    session: &Arc<Session>,
    spec: &ControllerSpec,
) -> Result<(), ApiError> {
    let inertia = &session.config.inertia;
    if matches!(spec, ControllerSpec::GeometricPd { .. }) {
        // The session's inertia is fixed: outside the range this controller takes, the change
        // conflicts with the session rather than being a bad value.
        crate::http::wire::controller::check_geometry_range(inertia)
            .map_err(|e| ApiError::new(ProblemType::SessionConflict, e.problem().detail))?;
    }
    let controller = spec.build(inertia)?;
    session
        .change(
            Change::Controller(controller),
            Some(spec.echo()),
            Vec::new(),
        )
        .await?;
    Ok(())
}

/// Parse a reference and apply it to a live session (REST and stream commands).
pub(super) async fn set_reference(
    session: &Arc<Session>,
    spec: Option<&ReferenceSpec>,
) -> Result<(), ApiError> {
    let mut notes = Vec::new();
    let reference = spec.map(|s| s.build(&mut notes)).transpose()?;
    session
        .change(
            Change::Reference(reference.map(Arc::new)),
            spec.map(ReferenceSpec::echo),
            notes,
        )
        .await?;
    Ok(())
}

/// Start running in real time, or as fast as possible.
///
/// The session advances on its own at `rate` times the wall clock, or as fast as possible
/// with `"max"` (which needs `until`), until paused, deleted, `until` is reached or the server
/// stops. Calling it on a running session changes its rate.
#[utoipa::path(post, path = "/v1/sessions/{id}/run", tag = "sessions", request_body = RunRequest,
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "Running", body = StateView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Conflicts with the session's state (e.g. a feedback controller without a reference, or `until` already past); session unchanged", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid rate or until", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The runners are saturated (`overloaded`: no new runs until they keep real time again), or the store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn run_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<RunRequest>,
) -> Result<ApiJson<StateView>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    check_running_quota(&state.registry, &state.limits, &who, &session)?;
    state.admission.admit(&session)?;
    session.run(body.rate.into(), body.until).await?;
    Ok(ApiJson(StateView::of(&session.snapshot())?))
}

/// Stop a running session.
///
/// A no-op when it is not running.
#[utoipa::path(post, path = "/v1/sessions/{id}/pause", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "Paused", body = StateView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not make the change durable; session unchanged, retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn pause_session(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<StateView>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    session.pause().await?;
    Ok(ApiJson(StateView::of(&session.snapshot())?))
}

/// The current state of a session.
///
/// Angles wrapped and unwrapped, rates, energy, Clairaut momentum, line of sight, free-motion
/// classification, torque, the reference and tracking error in closed loop, and the run state.
#[utoipa::path(get, path = "/v1/sessions/{id}/state", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "The current state", body = StateView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_state(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    // Encoded once per change of the session: pollers of a paused session, or of a running
    // one faster than its runner ticks, share the bytes.
    let body = lookup(&state, &who, &id)?.encoded_view(|snap| {
        let view = StateView::of(snap)?;
        serde_json::to_vec(&view)
            .map(axum::body::Bytes::from)
            .map_err(|e| ApiError::new(ProblemType::Internal, e.to_string()))
    })?;
    Ok((
        [(
            axum::http::header::CONTENT_TYPE,
            axum::http::HeaderValue::from_static("application/json"),
        )],
        body,
    )
        .into_response())
}

/// The recorded history of a session, as JSON, CSV or MCAP.
///
/// Samples oldest first (`since` resumes after a given time). JSON has the samples, the evicted
/// count and the live changes; CSV (`format=csv`) has one row per sample with the same fields
/// flattened (`torque_theta`, `reference_phi`, ...), only the columns the session has, every
/// number written as a float, and a `Content-Disposition` file name. MCAP (`format=mcap`) has
/// the Foxglove endpoint's channels (`state` messages are the JSON samples; `tf`, `scene`,
/// `events`), log times = simulated time, in zstd chunks: it opens in Foxglove. The body is streamed
/// (chunked) as it is encoded; a download of more than 10,000 samples is heavy work (admission
/// gate, heavy-jobs quota). If a running session's history wraps past a slow download, the
/// body ends early with an error instead of having a hole.
#[utoipa::path(get, path = "/v1/sessions/{id}/trajectory", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)"), TrajectoryQuery),
    responses(
        (status = 200, description = "Samples, oldest first", body = Trajectory,
            content((Trajectory = "application/json"), (String = "text/csv"), (String = "application/octet-stream"))),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "A quota (heavy jobs, request rate) is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_trajectory(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<TrajectoryQuery>,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &who, &id)?;
    // The window and its first chunk at once: a history that fits in one chunk is downloaded
    // whole even while the session runs and evicts.
    let (window, first) = session.history_window_chunk(q.since, super::download::CHUNK_SAMPLES);
    let heavy = if window.1 - window.0 > super::download::HEAVY_SAMPLES {
        Some(super::download::Heavy {
            permit: state.heavy(&who).await?,
            gate: state.gate.clone(),
            tenant: who.tenant.to_string(),
        })
    } else {
        None
    };
    let encoding = match q.format {
        TrajectoryFormat::Json => super::download::Encoding::Json,
        TrajectoryFormat::Csv => super::download::Encoding::Csv,
        TrajectoryFormat::Mcap => super::download::Encoding::Mcap,
    };
    let name = csv_file_name(session.config.name.as_deref(), session.id);
    Ok(super::download::trajectory(
        session, window, first, encoding, name, heavy,
    ))
}

/// A file name from the session's name (letters, digits, `-`, `_`, `.` kept; others `_`), or
/// its id.
fn csv_file_name(name: Option<&str>, id: Uuid) -> String {
    match name.map(str::trim).filter(|n| !n.is_empty()) {
        Some(n) => n
            .chars()
            .take(100)
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                    c
                } else {
                    '_'
                }
            })
            .collect(),
        None => id.to_string(),
    }
}

/// Liveness.
///
/// Always 200 while the process serves requests; reports the version and the session count.
#[utoipa::path(get, path = "/healthz", tag = "meta",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz(AxState(state): AxState<AppState>) -> ApiJson<Health> {
    ApiJson(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        sessions: state.registry.len(),
        runners: {
            let s = state.admission.sample();
            RunnersView {
                load: s.load,
                process_load: s.process_load,
                machine_load: s.machine_load,
                stream_dropped_share: s.dropped_share,
                admission_load: state.admission.threshold,
                running: s.running,
                lagging: s.lagging,
                admitting: state.admission.saturated().is_none(),
            }
        },
    })
}

/// The problem types, for the API description.
pub(super) fn problem_table() -> String {
    let mut s = String::from("\n\nProblem types (`type` = `/problems/<slug>`):\n");
    for p in ProblemType::ALL {
        s.push_str(&format!(
            "\n- `{}` ({}): {}",
            p.slug(),
            p.status().as_u16(),
            p.title()
        ));
    }
    s
}
