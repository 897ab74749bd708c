//! The in-process registry of sessions, with a cap on their number.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use uuid::Uuid;

use super::config::SessionConfig;
use super::error::SessionError;
use super::session::{Session, setup_error};

/// The map of live sessions. The std mutex guards only map operations (insert, remove, look
/// up); building a session's simulation happens before it is taken.
#[derive(Debug)]
pub struct Registry {
    sessions: Mutex<HashMap<Uuid, Arc<Session>>>,
    max_sessions: usize,
    shutdown: tokio::sync::watch::Sender<bool>,
}

impl Registry {
    /// An empty registry holding at most `max_sessions`.
    pub fn new(max_sessions: usize) -> Self {
        Self {
            sessions: Mutex::new(HashMap::new()),
            max_sessions,
            shutdown: tokio::sync::watch::Sender::new(false),
        }
    }

    /// Tell every run and stream that the server is stopping.
    pub fn shutdown(&self) {
        self.shutdown.send_replace(true);
    }

    /// Resolves (`wait_for(|s| *s)`) when the server is stopping.
    pub fn shutdown_signal(&self) -> tokio::sync::watch::Receiver<bool> {
        self.shutdown.subscribe()
    }

    fn map(&self) -> MutexGuard<'_, HashMap<Uuid, Arc<Session>>> {
        self.sessions.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Create a session; its first history sample is the initial state at t = 0.
    pub fn create(&self, config: SessionConfig) -> Result<Arc<Session>, SessionError> {
        let sim = config
            .control
            .simulation(config.inertia, config.method, 0.0, config.initial)
            .map_err(setup_error)?;
        let mut warnings: Vec<String> = config
            .inertia
            .warnings()
            .iter()
            .map(ToString::to_string)
            .collect();
        warnings.extend(config.notes.iter().cloned());
        let session = Arc::new(Session::new(
            config,
            sim,
            warnings,
            self.shutdown.subscribe(),
        ));
        session.publish_now();
        let mut map = self.map();
        if map.len() >= self.max_sessions {
            return Err(SessionError::Capacity {
                max: self.max_sessions,
            });
        }
        map.insert(session.id, session.clone());
        Ok(session)
    }

    /// Look a session up.
    pub fn get(&self, id: Uuid) -> Result<Arc<Session>, SessionError> {
        self.map()
            .get(&id)
            .cloned()
            .ok_or(SessionError::NotFound(id))
    }

    /// Remove a session.
    pub fn remove(&self, id: Uuid) -> Result<(), SessionError> {
        let session = self.map().remove(&id).ok_or(SessionError::NotFound(id))?;
        session.close();
        Ok(())
    }

    /// All sessions, sorted by id for stable listings.
    pub fn list(&self) -> Vec<Arc<Session>> {
        let mut v: Vec<_> = self.map().values().cloned().collect();
        v.sort_by_key(|s| s.id);
        v
    }

    /// Number of live sessions.
    pub fn len(&self) -> usize {
        self.map().len()
    }

    /// True when no session is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cap.
    pub fn max_sessions(&self) -> usize {
        self.max_sessions
    }
}
