//! `POST /v1/analysis/equilibria`: critical points of a controller's potential on T2.

use axum::Extension;
use axum::extract::State as AxState;

use super::extract::ApiJson;
use super::state::AppState;
use super::wire::analysis::{EquilibriaRequest, EquilibriaResponse};
use super::wire::{ApiError, Problem};
use crate::analysis::{AnalysisOptions, controller_equilibria};
use crate::auth::Principal;

/// Critical points of the control potential.
///
/// The potential of `pointing` or `augmented_pd` at the reference's value at t = 0, on the
/// whole torus: critical points found by grid-seeded Newton, each with its Hessian eigenvalues
/// and Morse index, the non-isolated critical sets, and the Morse inequalities against the
/// Betti numbers (1, 2, 1) of T2 (docs/theory.md sections 8 and 13).
#[utoipa::path(post, path = "/v1/analysis/equilibria", tag = "analysis", request_body = EquilibriaRequest,
    responses(
        (status = 200, description = "The critical points", body = EquilibriaResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn equilibria(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(body): ApiJson<EquilibriaRequest>,
) -> Result<ApiJson<EquilibriaResponse>, ApiError> {
    let inertia = body.inertia.parse()?;
    let controller = body.controller.spec().build(&inertia)?;
    let reference = body.reference.build(&mut Vec::new())?;
    let (r, _) = reference.sample_with_preimage(0.0, [0.0, 0.0]);
    let _permit = state.heavy(&who).await?;
    let report = tokio::task::spawn_blocking(move || {
        controller_equilibria(controller.as_ref(), &r, &AnalysisOptions::default())
    })
    .await?
    .map_err(|e| ApiError::invalid(e.to_string()))?;
    let response = EquilibriaResponse::from(report);
    response.check_finite()?;
    Ok(ApiJson(response))
}
