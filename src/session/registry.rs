//! The in-process registry of sessions, with a cap on their number, and the journal that makes
//! them durable.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use uuid::Uuid;

use super::config::SessionConfig;
use super::error::SessionError;
use super::journal::{Entry, Journal};
use super::session::{Replay, Restored, Session, replay, setup_error};
use crate::auth::Principal;

#[derive(Debug, Default)]
struct Map {
    sessions: HashMap<Uuid, Arc<Session>>,
    /// Creations admitted under the cap whose journal write is still in flight.
    reserved: usize,
    /// The same, per owner: sessions and history samples.
    reserved_by: HashMap<String, (usize, u64)>,
}

/// What one owner may hold (a tenant's quota).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OwnerLimit {
    /// Live sessions.
    pub sessions: usize,
    /// History samples over its sessions (sum of their capacities).
    pub history_samples: u64,
}

/// The map of live sessions. The std mutex guards only map operations (insert, remove, look
/// up); building a session's simulation and writing it to the journal happen outside it.
#[derive(Debug)]
pub struct Registry {
    map: Mutex<Map>,
    max_sessions: usize,
    shutdown: tokio::sync::watch::Sender<bool>,
    journal: Option<Arc<dyn Journal>>,
    lifecycle: tokio::sync::broadcast::Sender<Lifecycle>,
}

/// A session joining or leaving the registry, for clients that list sessions live (the
/// Foxglove endpoint advertises and unadvertises their channels).
#[derive(Debug, Clone)]
pub enum Lifecycle {
    /// Created or restored.
    Added(Arc<Session>),
    /// Deleted.
    Removed(Uuid),
}

/// Lifecycle events a slow listener may fall behind by before it must re-list.
pub const LIFECYCLE_BACKLOG: usize = 1024;

impl Registry {
    /// An empty, ephemeral registry holding at most `max_sessions`.
    pub fn new(max_sessions: usize) -> Self {
        Self::with_journal(max_sessions, None)
    }

    /// An empty registry whose mutations are made durable in `journal` before they are
    /// acknowledged (`None`: ephemeral).
    pub fn with_journal(max_sessions: usize, journal: Option<Arc<dyn Journal>>) -> Self {
        Self {
            map: Mutex::new(Map::default()),
            max_sessions,
            shutdown: tokio::sync::watch::Sender::new(false),
            journal,
            lifecycle: tokio::sync::broadcast::Sender::new(LIFECYCLE_BACKLOG),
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

    /// Sessions added and removed from now on (a lagging receiver re-lists with [`Self::list`]).
    pub fn lifecycle(&self) -> tokio::sync::broadcast::Receiver<Lifecycle> {
        self.lifecycle.subscribe()
    }

    fn map(&self) -> MutexGuard<'_, Map> {
        self.map.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Create a session (durably, when journaled); its first history sample is the initial
    /// state at t = 0. `request` is the creation request in the caller's form, with the seed
    /// the session was given: what the journal keeps to rebuild it.
    pub async fn create(
        &self,
        config: SessionConfig,
        request: serde_json::Value,
        owner: &str,
        limit: Option<OwnerLimit>,
    ) -> Result<Arc<Session>, SessionError> {
        let samples = config.history_capacity as u64;
        let session = Arc::new(self.build(Uuid::new_v4(), config, owner)?);
        {
            let mut map = self.map();
            if map.sessions.len() + map.reserved >= self.max_sessions {
                return Err(SessionError::Capacity {
                    max: self.max_sessions,
                });
            }
            if let Some(l) = limit {
                let (mut n, mut h) = map.reserved_by.get(owner).copied().unwrap_or_default();
                for s in map.sessions.values().filter(|s| s.owner == owner) {
                    n += 1;
                    h += s.config.history_capacity as u64;
                }
                if n >= l.sessions {
                    metrics::counter!("gimbald_rejections_total", "reason" => "sessions")
                        .increment(1);
                    return Err(SessionError::Quota(format!(
                        "sessions: this tenant has {n} of its {} sessions; delete one first",
                        l.sessions
                    )));
                }
                if h + samples > l.history_samples {
                    metrics::counter!("gimbald_rejections_total", "reason" => "history_samples")
                        .increment(1);
                    return Err(SessionError::Quota(format!(
                        "history samples: this tenant's sessions keep {h} of its {} samples, and \
                         this one asks for {samples}; lower history_capacity or delete a session",
                        l.history_samples
                    )));
                }
            }
            map.reserved += 1;
            let r = map.reserved_by.entry(owner.to_string()).or_default();
            r.0 += 1;
            r.1 += samples;
        }
        let written = match &self.journal {
            Some(j) => {
                j.write(Entry::Create {
                    id: session.id,
                    tenant: owner.to_string(),
                    request,
                })
                .await
            }
            None => Ok(()),
        };
        let mut map = self.map();
        map.reserved -= 1;
        if let Some(r) = map.reserved_by.get_mut(owner) {
            r.0 -= 1;
            r.1 -= samples;
            if r.0 == 0 {
                map.reserved_by.remove(owner);
            }
        }
        written?;
        session.publish_now();
        map.sessions.insert(session.id, session.clone());
        drop(map);
        let _ = self.lifecycle.send(Lifecycle::Added(session.clone()));
        Ok(session)
    }

    fn build(&self, id: Uuid, config: SessionConfig, owner: &str) -> Result<Session, SessionError> {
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
        Ok(Session::new(
            id,
            owner.to_string(),
            config,
            sim,
            warnings,
            self.shutdown.subscribe(),
            self.journal.clone(),
        ))
    }

    /// Rebuild a session from its log (CPU work: call it off the async workers). `records` is
    /// the length of its log and `last_advance_only` whether its last record only advances;
    /// `clean` says the store was closed cleanly (so a running session lost nothing). The
    /// session joins the registry with [`Registry::admit`].
    #[allow(clippy::too_many_arguments)]
    pub fn restore(
        &self,
        id: Uuid,
        owner: &str,
        config: SessionConfig,
        steps: Vec<Replay>,
        records: u64,
        last_advance_only: bool,
        clean: bool,
    ) -> Result<Arc<Session>, SessionError> {
        let mut session = self.build(id, config, owner)?;
        let info = replay(&mut session, steps)?;
        session.set_log_position(records, last_advance_only);
        let t = session.time_dt().0;
        session.restored = Some(Restored {
            replayed: t,
            lost_at_most: match (info.running, info.rate, clean) {
                (false, _, _) | (_, _, true) => Some(0.0),
                (true, Some(super::run::RunRate::Realtime(r)), false) => {
                    Some(r * super::journal::CHECKPOINT_BOUND.as_secs_f64())
                }
                (true, _, false) => None,
            },
        });
        session.run_control().info = info;
        Ok(Arc::new(session))
    }

    /// Add a restored session and start its run if its log ends running (call on the async
    /// runtime). Restored sessions may exceed the cap (none is dropped).
    pub fn admit(&self, session: Arc<Session>) {
        session.publish_now();
        self.map().sessions.insert(session.id, session.clone());
        let _ = self.lifecycle.send(Lifecycle::Added(session.clone()));
        session.resume();
    }

    /// Look a session up.
    pub fn get(&self, id: Uuid) -> Result<Arc<Session>, SessionError> {
        self.map()
            .sessions
            .get(&id)
            .cloned()
            .ok_or(SessionError::NotFound(id))
    }

    /// Look a session up for `who`: one of another tenant is "not found" (no existence leak).
    pub fn get_for(&self, id: Uuid, who: &Principal) -> Result<Arc<Session>, SessionError> {
        let s = self.get(id)?;
        if who.may_use(&s.owner) {
            Ok(s)
        } else {
            Err(SessionError::NotFound(id))
        }
    }

    /// The sessions `who` may see, sorted by id.
    pub fn list_for(&self, who: &Principal) -> Vec<Arc<Session>> {
        let mut v = self.list();
        v.retain(|s| who.may_use(&s.owner));
        v
    }

    /// Remove a session `who` may see.
    pub async fn remove_for(&self, id: Uuid, who: &Principal) -> Result<(), SessionError> {
        self.get_for(id, who)?;
        self.remove(id).await
    }

    /// Remove a session (durably first, when journaled).
    pub async fn remove(&self, id: Uuid) -> Result<(), SessionError> {
        let session = self.get(id)?;
        session.delete().await?;
        self.map().sessions.remove(&id);
        let _ = self.lifecycle.send(Lifecycle::Removed(id));
        Ok(())
    }

    /// Log every running session's progress (at a clean shutdown, after the runs stopped).
    /// Returns how many could not be logged.
    pub async fn checkpoint_all(&self) -> usize {
        let mut failed = 0;
        for s in self.list() {
            if let Err(e) = s.checkpoint().await {
                tracing::warn!(session = %s.id, "final checkpoint failed: {e}");
                failed += 1;
            }
        }
        failed
    }

    /// All sessions, sorted by id for stable listings.
    pub fn list(&self) -> Vec<Arc<Session>> {
        let mut v: Vec<_> = self.map().sessions.values().cloned().collect();
        v.sort_by_key(|s| s.id);
        v
    }

    /// Number of live sessions.
    pub fn len(&self) -> usize {
        self.map().sessions.len()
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
