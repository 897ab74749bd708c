//! The recordings endpoints (the recorder is [`super::recorder`]).

use axum::Extension;
use axum::body::Body;
use axum::extract::State as AxState;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::extract::{ApiJson, ApiPath};
use super::recorder::{RecordingStatus, RecordingView};
use super::sessions::lookup;
use super::state::AppState;
use super::wire::{ApiError, Problem, ProblemType};
use crate::auth::Principal;

/// Start recording a session.
///
/// Every sample the session records from now on (running or stepped) is written to an MCAP
/// file with the Foxglove endpoint's channels, until `POST /v1/recordings/{id}/stop`, the
/// session's deletion, the 1 GiB cap or a server stop. At most 8 recordings in progress and 64
/// kept per tenant (429).
#[utoipa::path(post, path = "/v1/sessions/{id}/recordings", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 201, description = "Recording", body = RecordingView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Too many recordings for this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The recordings directory cannot be written", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn start_recording(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let session = lookup(&state, &who, &id)?;
    let rec = state.recordings.start(session)?;
    let mut r = (StatusCode::CREATED, ApiJson(rec.view())).into_response();
    if let Ok(v) = format!("/v1/recordings/{}", rec.id).parse() {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

/// The recordings of a session.
///
/// In progress and complete, oldest first, with their sample counts, sizes and times.
#[utoipa::path(get, path = "/v1/sessions/{id}/recordings", tag = "sessions",
    params(("id" = String, Path, description = "Session id (UUID)")),
    responses(
        (status = 200, description = "Its recordings, oldest first", body = Vec<RecordingView>),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_recordings(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<Vec<RecordingView>>, ApiError> {
    let session = lookup(&state, &who, &id)?;
    Ok(ApiJson(state.recordings.of_session(session.id)))
}

/// A recording.
///
/// Its status (`recording`, `complete`, `failed`), samples and bytes written, the simulated times
/// it covers, why it ended, and where its file is.
#[utoipa::path(get, path = "/v1/recordings/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Recording id (UUID)")),
    responses(
        (status = 200, description = "The recording", body = RecordingView),
        (status = 404, description = "No such recording", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_recording(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<RecordingView>, ApiError> {
    Ok(ApiJson(state.recordings.get_for(&id, &who)?.view()))
}

/// Stop a recording.
///
/// Writes the samples recorded so far and the file's summary; the answer is the complete
/// recording (a no-op on one already over).
#[utoipa::path(post, path = "/v1/recordings/{id}/stop", tag = "sessions",
    params(("id" = String, Path, description = "Recording id (UUID)")),
    responses(
        (status = 200, description = "Complete", body = RecordingView),
        (status = 404, description = "No such recording", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn stop_recording(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<RecordingView>, ApiError> {
    let rec = state.recordings.get_for(&id, &who)?;
    rec.finish("stopped").await;
    Ok(ApiJson(rec.view()))
}

/// Download a recording's MCAP file.
///
/// 409 `recording-in-progress` until it is complete.
#[utoipa::path(get, path = "/v1/recordings/{id}/file", tag = "sessions",
    params(("id" = String, Path, description = "Recording id (UUID)")),
    responses(
        (status = 200, description = "The MCAP file", body = String, content_type = "application/octet-stream"),
        (status = 404, description = "No such recording", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Still recording", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn recording_file(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let rec = state.recordings.get_for(&id, &who)?;
    let view = rec.view();
    match view.status {
        RecordingStatus::Complete => {}
        RecordingStatus::Recording => {
            return Err(ApiError::new(
                ProblemType::RecordingInProgress,
                "the recording is in progress: stop it first",
            ));
        }
        RecordingStatus::Failed => {
            return Err(ApiError::not_found(format!(
                "recording {id} failed and has no file: {}",
                view.error.unwrap_or_default()
            )));
        }
    }
    let file = tokio::fs::File::open(&rec.path)
        .await
        .map_err(|e| ApiError::not_found(format!("the recording's file is gone: {e}")))?;
    let body = Body::from_stream(tokio_util_stream(file));
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_LENGTH, view.bytes.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{}.mcap\"", rec.id),
            ),
        ],
        body,
    )
        .into_response())
}

/// A file as a stream of 64 KiB pieces.
fn tokio_util_stream(
    file: tokio::fs::File,
) -> impl futures_util::Stream<Item = std::io::Result<axum::body::Bytes>> {
    futures_util::stream::unfold(Some(file), |f| async move {
        use tokio::io::AsyncReadExt;
        let mut f = f?;
        let mut buf = vec![0u8; 64 * 1024];
        match f.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok(axum::body::Bytes::from(buf)), Some(f)))
            }
            // The error ends the body (incomplete, so the client sees it failed).
            Err(e) => Some((Err(e), None)),
        }
    })
}

/// Delete a recording.
///
/// A recording in progress is stopped first; its file is removed.
#[utoipa::path(delete, path = "/v1/recordings/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Recording id (UUID)")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such recording", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_recording(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let rec = state.recordings.get_for(&id, &who)?;
    rec.finish("stopped").await;
    state.recordings.remove(rec.id);
    let _ = tokio::fs::remove_file(&rec.path).await;
    Ok(StatusCode::NO_CONTENT)
}
