//! The state every handler shares.

use std::sync::Arc;

use super::credentials::Auth;
use crate::session::Registry;

/// Shared state of the handlers.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The sessions.
    pub registry: Arc<Registry>,
    /// Tokens, tickets and whether authentication is on.
    pub auth: Arc<Auth>,
    /// Origins allowed to call the API from a browser besides gimbald's own pages.
    pub cors_origins: Vec<String>,
    /// Per-tenant quotas.
    pub limits: Arc<super::quota::Limits>,
}
