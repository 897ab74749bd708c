//! Wire form of long work followed as an operation (`/v1/operations/{id}`).

use serde::Serialize;
use utoipa::ToSchema;

use super::Problem;
use super::session::StepResponse;

/// Where an operation stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum OperationStatus {
    /// Still computing.
    Running,
    /// Done and committed: `result` holds the answer the request would have had.
    Succeeded,
    /// Failed: `problem` says why; the session is unchanged.
    Failed,
    /// Cancelled before it finished; the session is unchanged.
    Cancelled,
}

/// A long step followed as an operation.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(example = json!({"id": "0c6f3d1e-7f43-4c39-9a34-4a6c1f1f8a52", "kind": "step",
    "session": "3f1c2d4e-0000-4000-8000-000000000000", "status": "running", "progress": 0.42,
    "intervals_done": 42000, "intervals_total": 100000, "simulated_time": 420.0,
    "elapsed_seconds": 3.1, "eta_seconds": 4.3}))]
pub struct OperationView {
    /// Operation id (UUID).
    pub id: String,
    /// What it does: "step".
    pub kind: &'static str,
    /// The session it works on.
    pub session: String,
    /// Where it stands.
    pub status: OperationStatus,
    /// Done, 0 to 1.
    pub progress: f64,
    /// Output intervals done.
    pub intervals_done: u64,
    /// Output intervals asked for.
    pub intervals_total: u64,
    /// Simulated time reached, s (not committed until the step succeeds).
    pub simulated_time: f64,
    /// Wall time since it started (until it finished), s.
    pub elapsed_seconds: f64,
    /// Estimated wall time left, s (running, once some progress is made).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_seconds: Option<f64>,
    /// The step's answer, once succeeded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result: Option<StepResponse>,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub problem: Option<Problem>,
}
