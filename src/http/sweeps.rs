//! The sweeps endpoints (the jobs are [`super::sweep_jobs`]).

use axum::Extension;
use axum::body::Body;
use axum::extract::State as AxState;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::extract::{ApiJson, ApiPath, ApiQuery};
use super::state::AppState;
use super::sweep_jobs::{MAX_SERVICE_RUN_STEPS, MAX_SERVICE_RUNS};
use super::wire::sweep::{MapQuery, ResultsFormat, ResultsQuery, SweepSpec, SweepView};
use super::wire::{ApiError, Problem, ProblemType};
use crate::auth::Principal;
use crate::sweep::table::{self, ShardInfo};

/// Start a sweep.
///
/// Validates the spec (every axis path and grid value, the run count, the per-run work), checks
/// the tenant's sweep quotas, and answers `202 Accepted` with the sweep and a `Location`. It
/// computes on every idle core, in turns with other heavy work; follow it with `GET
/// /v1/sweeps/{id}` and read the rows with `GET /v1/sweeps/{id}/results`. At most 200,000
/// runs of at most 10,000,000 output intervals each (the command line, `gimbald sweep run`,
/// takes 10,000,000 runs of 100,000,000 and shards).
#[utoipa::path(post, path = "/v1/sweeps", tag = "sweeps", request_body = SweepSpec,
    responses(
        (status = 202, description = "Accepted: the sweep, queued or running", body = SweepView),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body took too long to arrive", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid spec (unknown path, empty axis, invalid value, too many runs or too long a run, negative duration)", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "A sweep quota (sweeps at once, steps per sweep) or the request rate is used up", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_sweep(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(spec): ApiJson<SweepSpec>,
) -> Result<Response, ApiError> {
    // Validation builds a configuration per grid value: off the async threads.
    let (spec, plan) = tokio::task::spawn_blocking(move || {
        spec.plan_within(MAX_SERVICE_RUNS, MAX_SERVICE_RUN_STEPS)
            .map(|p| (spec, p))
    })
    .await
    .map_err(|e| ApiError::new(ProblemType::Internal, e.to_string()))??;
    if plan.total_steps() > state.sweeps.max_steps() {
        return Err(ApiError::invalid(format!(
            "this sweep is up to {:.3e} output intervals; this server takes at most {:.3e} per \
             sweep (`--sweep-max-steps`): fewer runs, a shorter duration, a larger dt, or the \
             command line",
            plan.total_steps(),
            state.sweeps.max_steps()
        )));
    }
    let quotas = state.limits.of(&who);
    if let Some(q) = quotas {
        let steps = plan.total_steps();
        if steps > q.sweep_steps as f64 {
            super::gate::rejected("sweep_steps");
            return Err(ApiError::new(
                ProblemType::QuotaExceeded,
                format!(
                    "this sweep is {steps:.3e} output intervals; this tenant's sweeps may take \
                     {:.3e} (fewer runs, a shorter duration or a larger dt)",
                    q.sweep_steps as f64
                ),
            ));
        }
    }
    let limit = quotas.map(|q| q.sweeps);
    let job = state
        .sweeps
        .start(
            &who.tenant,
            spec.name.clone(),
            plan,
            state.gate.clone(),
            limit,
        )
        .map_err(|active| {
            super::gate::rejected("sweeps");
            ApiError::new(
                ProblemType::QuotaExceeded,
                format!(
                    "sweeps at once: this tenant has {active} of its {} queued or running; \
                     retry when one has ended",
                    limit.unwrap_or(0)
                ),
            )
        })?;
    let mut r = (StatusCode::ACCEPTED, ApiJson(job.view())).into_response();
    if let Ok(v) = format!("/v1/sweeps/{}", job.id).parse() {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

/// The tenant's sweeps.
///
/// Queued, running and ended (kept an hour after they end, at most 8 per tenant), oldest
/// first.
#[utoipa::path(get, path = "/v1/sweeps", tag = "sweeps",
    responses(
        (status = 200, description = "Sweeps, oldest first", body = Vec<SweepView>),
    ))]
pub async fn list_sweeps(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
) -> ApiJson<Vec<SweepView>> {
    ApiJson(
        state
            .sweeps
            .list_for(&who)
            .iter()
            .map(|j| j.view())
            .collect(),
    )
}

/// A sweep: status, progress, ETA, and statistics of the runs done.
///
/// `status` is `queued`, `running`, `succeeded`, `failed` or `cancelled`; `statuses` counts the
/// runs done by how each ended, `equilibria` by the equilibrium each converged to (the basin
/// map in numbers), and `statistics` gives count, min, max and mean of every metric.
#[utoipa::path(get, path = "/v1/sweeps/{id}", tag = "sweeps",
    params(("id" = String, Path, description = "Sweep id (UUID)")),
    responses(
        (status = 200, description = "The sweep", body = SweepView),
        (status = 404, description = "No such sweep", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_sweep(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<SweepView>, ApiError> {
    Ok(ApiJson(state.sweeps.get_for(&id, &who)?.view()))
}

/// Cancel a sweep.
///
/// The workers finish the run each is computing and take no more; the runs done stay
/// readable. The answer is the sweep once it has stopped (`cancelled`, or how it ended if it
/// ended first).
#[utoipa::path(post, path = "/v1/sweeps/{id}/cancel", tag = "sweeps",
    params(("id" = String, Path, description = "Sweep id (UUID)")),
    responses(
        (status = 200, description = "Stopped", body = SweepView),
        (status = 404, description = "No such sweep", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cancel_sweep(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<ApiJson<SweepView>, ApiError> {
    let job = state.sweeps.get_for(&id, &who)?;
    job.cancel();
    let _ = tokio::time::timeout(std::time::Duration::from_secs(30), job.finished()).await;
    Ok(ApiJson(job.view()))
}

/// Delete a sweep.
///
/// A running sweep is cancelled first; then the sweep and its rows are forgotten.
#[utoipa::path(delete, path = "/v1/sweeps/{id}", tag = "sweeps",
    params(("id" = String, Path, description = "Sweep id (UUID)")),
    responses(
        (status = 204, description = "Gone"),
        (status = 404, description = "No such sweep", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_sweep(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let job = state.sweeps.get_for(&id, &who)?;
    job.cancel();
    // Forgotten once its workers have stopped (within a few thousand steps), so that a deleted
    // sweep never computes beside the tenant's next ones.
    let _ = tokio::time::timeout(std::time::Duration::from_secs(30), job.finished()).await;
    state.sweeps.remove(job.id);
    Ok(StatusCode::NO_CONTENT)
}

/// A sweep's rows: one per run done, in run order.
///
/// Parquet (default) or CSV with the columns of the README's "Sweeps" section: the same table
/// `gimbald sweep run` writes for the same spec, bit for bit. While the sweep runs, the runs
/// done so far.
#[utoipa::path(get, path = "/v1/sweeps/{id}/results", tag = "sweeps",
    params(("id" = String, Path, description = "Sweep id (UUID)"), ResultsQuery),
    responses(
        (status = 200, description = "The rows",
            content((String = "application/vnd.apache.parquet"), (String = "text/csv"))),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such sweep", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "A quota (heavy jobs, request rate) is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn sweep_results(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<ResultsQuery>,
) -> Result<Response, ApiError> {
    let job = state.sweeps.get_for(&id, &who)?;
    let format = q.format.unwrap_or(ResultsFormat::Parquet);
    let permit = state.heavy(&who).await?;
    let j = job.clone();
    let bytes = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, String> {
        let _slot = permit;
        let rows = j.rows();
        let batch = table::batch(&j.plan, &rows)?;
        let schema = table::schema(&j.plan);
        match format {
            ResultsFormat::Csv => Ok(table::csv_bytes(&schema, &[batch])),
            ResultsFormat::Parquet => table::parquet_bytes(
                schema,
                &[batch],
                &ShardInfo {
                    spec_sha256: j.plan.spec_sha256.clone(),
                    index: 0,
                    count: 1,
                    runs: j.plan.runs,
                },
            ),
        }
    })
    .await
    .map_err(|e| ApiError::new(ProblemType::Internal, e.to_string()))?
    .map_err(|e| ApiError::new(ProblemType::Internal, e))?;
    let (ctype, ext) = match format {
        ResultsFormat::Csv => ("text/csv; charset=utf-8", "csv"),
        ResultsFormat::Parquet => ("application/vnd.apache.parquet", "parquet"),
    };
    Ok((
        [
            (header::CONTENT_TYPE, ctype.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"sweep-{}.{ext}\"", job.id),
            ),
        ],
        Body::from(bytes),
    )
        .into_response())
}

/// A picture of a sweep over two of its axes.
///
/// A 900 x 720 PNG.
/// `metric=equilibrium` (default): the basin map, each cell colored by the equilibrium its run
/// converged to (grey: none). Another metric column: a heat map with a color bar. Axes, labels
/// and a legend; the cells are the runs done so far.
#[utoipa::path(get, path = "/v1/sweeps/{id}/map.png", tag = "sweeps",
    params(("id" = String, Path, description = "Sweep id (UUID)"), MapQuery),
    responses(
        (status = 200, description = "The picture", content((String = "image/png"))),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such sweep", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "A quota (heavy jobs, request rate) is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Not an axis or a metric of this sweep, or fewer than two axes", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn sweep_map(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<MapQuery>,
) -> Result<Response, ApiError> {
    let job = state.sweeps.get_for(&id, &who)?;
    let permit = state.heavy(&who).await?;
    let png = tokio::task::spawn_blocking(move || {
        let _slot = permit;
        let rows = job.rows();
        crate::sweep::picture::png(
            &job.plan,
            &rows,
            q.x.as_deref(),
            q.y.as_deref(),
            q.metric.as_deref().unwrap_or("equilibrium"),
        )
    })
    .await
    .map_err(|e| ApiError::new(ProblemType::Internal, e.to_string()))?
    .map_err(|e| match e {
        crate::sweep::picture::PictureError::Invalid(d) => ApiError::invalid(d),
        crate::sweep::picture::PictureError::Drawing(d) => ApiError::new(ProblemType::Internal, d),
    })?;
    Ok(([(header::CONTENT_TYPE, "image/png")], Body::from(png)).into_response())
}
