//! The equilibria analysis on the wire: request and result (docs/theory.md sections 8 and 13).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::gains_schema;
use super::controller::ControllerSpec;
use super::reference::ReferenceSpec;
use super::session::InertiaSpec;
use crate::analysis::{EquilibriumKind, EquilibriumReport};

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
    /// A controller with a smooth potential: `pointing` or `augmented_pd`.
    pub controller: PotentialController,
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

pub(super) fn label(k: EquilibriumKind) -> EquilibriumLabel {
    match k {
        EquilibriumKind::Stable => EquilibriumLabel::Stable,
        EquilibriumKind::Saddle => EquilibriumLabel::Saddle,
        EquilibriumKind::Unstable => EquilibriumLabel::Unstable,
        EquilibriumKind::Degenerate => EquilibriumLabel::Degenerate,
    }
}

/// A controller whose potential is smooth on all of T2 (the ones the analysis applies to).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PotentialController {
    /// Gravity-like pointing (docs/theory.md section 9.3).
    #[schema(title = "PointingPotential")]
    Pointing {
        /// Field strength, N m.
        #[schema(minimum = 0.0, maximum = 1e9)]
        kp: f64,
        /// Damping, N m s / rad.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
    },
    /// Augmented PD (docs/theory.md section 9.4).
    #[schema(title = "AugmentedPdPotential")]
    AugmentedPd {
        /// Stiffness, N m.
        #[schema(minimum = 0.0, maximum = 1e9)]
        k: f64,
        /// Damping, N m s / rad.
        #[schema(schema_with = gains_schema)]
        kd: [f64; 2],
    },
}

impl PotentialController {
    /// As a session controller.
    pub fn spec(self) -> ControllerSpec {
        match self {
            PotentialController::Pointing { kp, kd } => ControllerSpec::Pointing { kp, kd },
            PotentialController::AugmentedPd { k, kd } => ControllerSpec::AugmentedPd { k, kd },
        }
    }
}

impl EquilibriaResponse {
    /// 422 `non-finite-result` when a reported number overflowed.
    pub fn check_finite(&self) -> Result<(), super::ApiError> {
        let finite = self.equilibria.iter().all(|e| {
            e.potential.is_finite() && e.hessian_eigenvalues.iter().all(|x| x.is_finite())
        }) && self
            .non_isolated
            .iter()
            .all(|c| c.potential.is_finite() && c.length.is_finite());
        if finite {
            Ok(())
        } else {
            Err(super::ApiError::non_finite(
                "a potential or Hessian eigenvalue",
            ))
        }
    }
}
