//! Long work as operations. A hand step of more than [`HEAVY_STEP_INTERVALS`] intervals passes
//! the admission gate and runs as a task; if it is still running after [`SYNC_BOUND`] (or at
//! once, with `Prefer: respond-async`) the request is answered 202 with `Location:
//! /v1/operations/{id}`, where its progress, ETA and finally its result or problem can be read,
//! and where `DELETE` cancels it (the session stays as it was). Its progress also goes to the
//! session's streams. Operations are kept in memory ([`super::jobs`]) for 10 minutes after they
//! finish; a restart forgets them (the session itself is durable, with or without the step).

use std::sync::Arc;
use std::time::Duration;

use axum::Extension;
use axum::extract::State as AxState;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use uuid::Uuid;

use super::extract::{ApiJson, ApiPath};
use super::jobs::{Operation, Outcome};
use super::state::AppState;
use super::wire::operation::OperationView;
use super::wire::session::StepResponse;
use super::wire::{ApiError, Problem};
use crate::auth::Principal;
use crate::session::{Progress, Session, StepAmount};

/// Hand steps of more intervals than this are heavy work: they pass the admission gate and
/// may become operations.
pub const HEAVY_STEP_INTERVALS: u64 = 10_000;
/// A heavy step still running after this long is answered 202 and followed as an operation.
pub const SYNC_BOUND: Duration = Duration::from_secs(2);
/// Whether the request asks for an asynchronous answer (`Prefer: respond-async`, RFC 7240).
pub fn prefers_async(headers: &HeaderMap) -> bool {
    headers.get_all("prefer").iter().any(|v| {
        v.to_str().is_ok_and(|s| {
            s.split(',')
                .any(|p| p.trim().eq_ignore_ascii_case("respond-async"))
        })
    })
}

/// The answer of a step, as the step endpoint and an operation's `result` give it.
pub fn step_response(
    session: &Session,
    out: crate::session::StepOutcome,
) -> Result<StepResponse, ApiError> {
    let mut warnings = Vec::new();
    if out.evicted > 0 {
        warnings.push(format!(
            "this step evicted {} samples from the history (capacity {}); raise history_capacity \
             or download the trajectory more often",
            out.evicted, session.config.history_capacity
        ));
    }
    Ok(StepResponse {
        state: super::wire::state::StateView::of(&out.snapshot)?,
        intervals: out.intervals,
        evicted: out.evicted,
        warnings,
        work: out.work.into(),
    })
}

/// Do a heavy or asynchronous step: through the gate (when heavy), as a task followed by an
/// operation; the answer is the step's own if it finishes within [`SYNC_BOUND`] and the client
/// did not ask for `respond_async`, else 202 with the operation.
pub async fn step(
    state: &AppState,
    who: &Principal,
    session: Arc<Session>,
    amount: StepAmount,
    intervals: u64,
    respond_async: bool,
) -> Result<Response, ApiError> {
    // Refused at once rather than as a failed operation (and before taking a slot).
    if session.run_info().running {
        return Err(crate::session::SessionError::Running.into());
    }
    let permit = if intervals > HEAVY_STEP_INTERVALS {
        Some(state.heavy(who).await?)
    } else {
        None
    };
    let heavy = permit.is_some();
    let held = Arc::new(std::sync::Mutex::new(permit));
    let mut progress = Progress::new(Uuid::new_v4(), intervals, session.time_dt().0);
    if heavy {
        progress = progress.with_turn(turn(state, who, held.clone()));
    }
    let progress = Arc::new(progress);
    let op = Operation::new(session.owner.clone(), session.id, progress.clone());
    state.operations.insert(op.clone());
    let worker = op.clone();
    tokio::spawn(async move {
        let _permit = held;
        let outcome = match session.step_with(amount, Some(progress)).await {
            Ok(out) => match step_response(&session, out) {
                Ok(r) => Outcome::Succeeded(Box::new(r)),
                Err(e) => Outcome::Failed(e),
            },
            Err(e) => Outcome::Failed(e.into()),
        };
        worker.finish(outcome);
    });
    if !respond_async
        && tokio::time::timeout(SYNC_BOUND, op.finished())
            .await
            .is_ok()
    {
        state.operations.remove(op.id);
        return match op.outcome().map(|(_, o)| o) {
            Some(Outcome::Succeeded(r)) => Ok(ApiJson(*r).into_response()),
            Some(Outcome::Failed(e)) => Err(e),
            None => Err(ApiError::new(
                super::wire::ProblemType::Internal,
                "operation finished without an outcome",
            )),
        };
    }
    let location = format!("/v1/operations/{}", op.id);
    let mut r = (
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        ApiJson(op.view()),
    )
        .into_response();
    if respond_async {
        r.headers_mut().insert(
            "preference-applied",
            HeaderValue::from_static("respond-async"),
        );
    }
    Ok(r)
}

/// A long step's turn, taken on its worker thread every 100 ms of work: when other requests
/// wait for a slot, give the slot up and queue for it again (fairly, like everyone), so a long
/// step shares the gate instead of holding a slot for its whole length. The wait is bounded by
/// the gate's deadline, after which the step goes on without a slot (and asks again at its
/// next turn): a request waiting for this session's step lock while holding the only slot must
/// not deadlock it.
fn turn(
    state: &AppState,
    who: &Principal,
    held: Arc<std::sync::Mutex<Option<super::gate::Permit>>>,
) -> crate::session::Turn {
    let gate = state.gate.clone();
    let tenant = who.tenant.clone();
    let runtime = tokio::runtime::Handle::current();
    Box::new(move || {
        let mut slot = held.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_some() {
            if gate.load().1 == 0 {
                return;
            }
            *slot = None;
        }
        let wait = gate.settings().wait;
        *slot = runtime
            .block_on(async { tokio::time::timeout(wait, gate.reenter(&tenant)).await })
            .ok()
            .and_then(Result::ok);
    })
}

/// An operation: a long step in progress or finished.
///
/// Progress 0 to 1, the simulated time reached, elapsed time and ETA while it runs; the step's
/// answer (`result`) or `problem` once it is over. Kept for 10 minutes after it finishes.
#[utoipa::path(get, path = "/v1/operations/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Operation id (UUID)")),
    responses(
        (status = 200, description = "The operation", body = OperationView),
        (status = 404, description = "No such operation", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_operation(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<OperationView>, ApiError> {
    Ok(ApiJson(state.operations.get_for(&id, &who)?.view()))
}

/// Cancel and forget an operation.
///
/// A running step stops (within a few intervals) and leaves the session as it was; the answer
/// is the operation's last view (`cancelled`, or how it ended if it finished first), after which
/// the operation is gone.
#[utoipa::path(delete, path = "/v1/operations/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Operation id (UUID)")),
    responses(
        (status = 200, description = "Cancelled (or already over); forgotten", body = OperationView),
        (status = 404, description = "No such operation", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cancel_operation(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<OperationView>, ApiError> {
    let op = state.operations.get_for(&id, &who)?;
    op.progress.cancel();
    // The worker looks every 16 intervals; a store write in progress finishes first.
    let _ = tokio::time::timeout(Duration::from_secs(30), op.finished()).await;
    state.operations.remove(op.id);
    Ok(ApiJson(op.view()))
}
