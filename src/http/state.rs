//! The state every handler shares.

use std::sync::Arc;

use crate::session::Registry;

/// Shared state of the handlers.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The sessions.
    pub registry: Arc<Registry>,
}
