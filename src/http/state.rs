//! The state every handler shares.

use std::sync::Arc;

use super::credentials::Auth;
use crate::session::Registry;

/// Shared state of the handlers: one `Arc`, because axum clones it (with each route's whole
/// stack) for every request.
#[derive(Debug, Clone)]
pub struct AppState(Arc<Shared>);

impl AppState {
    /// The state of these parts.
    pub fn new(shared: Shared) -> Self {
        Self(Arc::new(shared))
    }
}

impl std::ops::Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

/// What [`AppState`] holds.
#[derive(Debug)]
pub struct Shared {
    /// The sessions.
    pub registry: Arc<Registry>,
    /// Tokens, tickets and whether authentication is on.
    pub auth: Arc<Auth>,
    /// Origins allowed to call the API from a browser besides gimbald's own pages.
    pub cors_origins: Arc<[String]>,
    /// Per-tenant quotas.
    pub limits: Arc<super::quota::Limits>,
    /// The admission gate for heavy work.
    pub gate: Arc<super::gate::Gate>,
    /// Long work in progress or recently finished.
    pub operations: Arc<super::jobs::Operations>,
    /// Whether new runs are admitted.
    pub admission: Arc<super::admission::RunAdmission>,
    /// Parameter sweeps.
    pub sweeps: Arc<super::sweep_jobs::Sweeps>,
    /// Recordings of live runs.
    pub recordings: Arc<super::recorder::Recordings>,
    /// How long a request body may take to arrive.
    pub body_read_timeout: std::time::Duration,
}

impl AppState {
    /// A slot of the admission gate for `who`'s heavy job, under the tenant's quota.
    pub async fn heavy(
        &self,
        who: &crate::auth::Principal,
    ) -> Result<super::gate::Permit, super::wire::ApiError> {
        self.gate
            .enter(&who.tenant, self.limits.of(who).map(|q| q.heavy_jobs))
            .await
    }
}
