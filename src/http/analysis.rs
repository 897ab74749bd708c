//! `POST /v1/analysis/equilibria`: critical points of a controller's potential on T2.

use axum::extract::State as AxState;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::types::InertiaSpec;
use crate::analysis::{AnalysisOptions, EquilibriumKind, EquilibriumReport, controller_equilibria};
use crate::spec::{ControllerSpec, ReferenceSpec};

/// Body of `POST /v1/analysis/equilibria`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
    "controller": {"type": "pointing", "kp": 4.0, "kd": [3.0, 3.0]},
    "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}
}))]
pub struct EquilibriaRequest {
    /// Inertia (the potentials analysed do not depend on it, but controllers are built for one).
    pub inertia: InertiaSpec,
    /// `pointing` or `augmented_pd`.
    pub controller: ControllerSpec,
    /// The reference at which the potential is taken (its value at t = 0).
    pub reference: ReferenceSpec,
}

/// Stability label of a critical point.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EquilibriumLabel {
    /// Morse index 0: a minimum.
    Stable,
    /// Morse index 1.
    Saddle,
    /// Morse index 2: a maximum.
    Unstable,
    /// A zero Hessian eigenvalue.
    Degenerate,
}

fn label(k: EquilibriumKind) -> EquilibriumLabel {
    match k {
        EquilibriumKind::Stable => EquilibriumLabel::Stable,
        EquilibriumKind::Saddle => EquilibriumLabel::Saddle,
        EquilibriumKind::Unstable => EquilibriumLabel::Unstable,
        EquilibriumKind::Degenerate => EquilibriumLabel::Degenerate,
    }
}

/// An isolated critical point of the control potential.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EquilibriumView {
    /// rad, in [0, 2 pi).
    pub theta: f64,
    /// rad, in [0, 2 pi).
    pub phi: f64,
    /// Potential there, J.
    pub potential: f64,
    /// Number of negative Hessian eigenvalues.
    pub morse_index: usize,
    /// Ascending.
    pub hessian_eigenvalues: [f64; 2],
    /// Label.
    pub kind: EquilibriumLabel,
    /// The LOS is vertical (the outer angle is lost).
    pub gimbal_lock: bool,
}

/// A non-isolated critical set (a curve of equilibria), reported instead of sample points.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CriticalSetView {
    /// Potential on the set, J.
    pub potential: f64,
    /// Points along the curve, rad.
    pub points: Vec<[f64; 2]>,
    /// The curve closes on itself.
    pub closed: bool,
    /// Coordinate length, rad.
    pub length: f64,
    /// Stable / unstable across the curve.
    pub kind: EquilibriumLabel,
    /// Every point is at gimbal lock.
    pub gimbal_lock: bool,
}

/// The analysis result.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EquilibriaResponse {
    /// Isolated critical points, sorted by Morse index.
    pub equilibria: Vec<EquilibriumView>,
    /// Non-isolated critical sets (e.g. pointing at the zenith, the article's Case 1).
    pub non_isolated: Vec<CriticalSetView>,
    /// Count of isolated nondegenerate points with Morse index 0, 1, 2.
    pub counts: [usize; 3],
    /// Betti numbers of T2: (1, 2, 1).
    pub betti_numbers: [usize; 3],
    /// True when every critical point is isolated and nondegenerate.
    pub morse_function: bool,
    /// Whether the Morse inequalities hold; absent when the potential is not a Morse function.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub morse_inequalities_hold: Option<bool>,
}

impl From<EquilibriumReport> for EquilibriaResponse {
    fn from(r: EquilibriumReport) -> Self {
        Self {
            equilibria: r
                .equilibria
                .iter()
                .map(|e| EquilibriumView {
                    theta: e.q[0],
                    phi: e.q[1],
                    potential: e.value,
                    morse_index: e.morse_index,
                    hessian_eigenvalues: e.hessian_eigenvalues,
                    kind: label(e.kind),
                    gimbal_lock: e.gimbal_lock,
                })
                .collect(),
            non_isolated: r
                .non_isolated
                .iter()
                .map(|c| CriticalSetView {
                    potential: c.value,
                    points: c.points.clone(),
                    closed: c.closed,
                    length: c.length,
                    kind: label(c.kind),
                    gimbal_lock: c.gimbal_lock,
                })
                .collect(),
            counts: r.counts,
            betti_numbers: r.betti_numbers,
            morse_function: r.morse_function,
            morse_inequalities_hold: r.morse_inequalities_hold,
        }
    }
}

/// Critical points of the control potential of `pointing` or `augmented_pd` on T2, found
/// numerically (grid-seeded Newton), with Morse indices and the Morse inequalities.
#[utoipa::path(post, path = "/v1/analysis/equilibria", tag = "analysis", request_body = EquilibriaRequest,
    responses(
        (status = 200, description = "The critical points", body = EquilibriaResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters or a controller without a smooth potential", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn equilibria(
    AxState(_state): AxState<AppState>,
    ApiJson(body): ApiJson<EquilibriaRequest>,
) -> Result<ApiJson<EquilibriaResponse>, ApiError> {
    let inertia = body.inertia.parse()?;
    let controller = body
        .controller
        .build(&inertia)
        .map_err(|e| ApiError::invalid(format!("controller: {e}")))?;
    let reference = body
        .reference
        .build()
        .map_err(|e| ApiError::invalid(format!("reference: {e}")))?;
    let (r, _) = reference.sample_with_preimage(0.0, [0.0, 0.0]);
    let report = tokio::task::spawn_blocking(move || {
        controller_equilibria(controller.as_ref(), &r, &AnalysisOptions::default())
    })
    .await
    .map_err(|e| {
        ApiError::new(
            axum::http::StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            e.to_string(),
        )
    })?
    .map_err(|e| ApiError::invalid(e.to_string()))?;
    Ok(ApiJson(report.into()))
}
