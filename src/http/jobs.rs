//! The operations a server follows: each a long step's progress and, once over, its outcome;
//! kept in memory for [`RETENTION`] after they finish, at most [`MAX_PER_TENANT`] per tenant.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use uuid::Uuid;

use super::wire::ApiError;
use super::wire::operation::{OperationStatus, OperationView};
use super::wire::session::StepResponse;
use crate::auth::Principal;
use crate::session::Progress;

/// How long a finished operation stays readable.
pub const RETENTION: Duration = Duration::from_secs(600);
/// Most operations a tenant keeps (the oldest finished ones are forgotten first).
pub const MAX_PER_TENANT: usize = 256;

/// How an operation ended.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// Done and committed, with the step's answer.
    Succeeded(Box<StepResponse>),
    /// Failed or cancelled; the session is unchanged.
    Failed(ApiError),
}

/// One operation.
#[derive(Debug)]
pub struct Operation {
    /// Its id.
    pub id: Uuid,
    owner: String,
    session: Uuid,
    /// How far it has got (and its cancel flag).
    pub progress: Arc<Progress>,
    started: Instant,
    end: Mutex<Option<(Instant, Outcome)>>,
    done: tokio::sync::watch::Sender<bool>,
}

impl Operation {
    /// A new running operation of `owner` on `session`.
    pub fn new(owner: String, session: Uuid, progress: Arc<Progress>) -> Arc<Self> {
        Arc::new(Self {
            id: progress.operation,
            owner,
            session,
            progress,
            started: Instant::now(),
            end: Mutex::new(None),
            done: tokio::sync::watch::Sender::new(false),
        })
    }

    /// When and how it ended, once it has.
    pub fn outcome(&self) -> Option<(Instant, Outcome)> {
        self.end.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Record how it ended.
    pub fn finish(&self, outcome: Outcome) {
        *self.end.lock().unwrap_or_else(|e| e.into_inner()) = Some((Instant::now(), outcome));
        self.done.send_replace(true);
    }

    /// Resolves once it has ended.
    pub async fn finished(&self) {
        let mut rx = self.done.subscribe();
        let _ = rx.wait_for(|d| *d).await;
    }

    /// Its wire form.
    pub fn view(&self) -> OperationView {
        let end = self.outcome();
        let elapsed = end
            .as_ref()
            .map_or_else(|| self.started.elapsed(), |(at, _)| *at - self.started)
            .as_secs_f64();
        let fraction = self.progress.fraction();
        let (status, result, problem) = match end.map(|(_, o)| o) {
            None => (OperationStatus::Running, None, None),
            Some(Outcome::Succeeded(r)) => (OperationStatus::Succeeded, Some(*r), None),
            Some(Outcome::Failed(e)) if e.kind() == super::wire::ProblemType::Cancelled => {
                (OperationStatus::Cancelled, None, Some(e.problem()))
            }
            Some(Outcome::Failed(e)) => (OperationStatus::Failed, None, Some(e.problem())),
        };
        let eta = (status == OperationStatus::Running && fraction > 0.0)
            .then(|| elapsed * (1.0 - fraction) / fraction);
        OperationView {
            id: self.id.to_string(),
            kind: "step",
            session: self.session.to_string(),
            status,
            progress: if status == OperationStatus::Succeeded {
                1.0
            } else {
                fraction
            },
            intervals_done: self.progress.done(),
            intervals_total: self.progress.total,
            simulated_time: self.progress.time(),
            elapsed_seconds: elapsed,
            eta_seconds: eta,
            result,
            problem,
        }
    }
}

/// Every operation of the server.
#[derive(Debug, Default)]
pub struct Operations {
    map: Mutex<HashMap<Uuid, Arc<Operation>>>,
}

impl Operations {
    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<Uuid, Arc<Operation>>> {
        self.map.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Follow `op` (forgetting finished ones past their retention or the tenant's cap).
    pub fn insert(&self, op: Arc<Operation>) {
        let mut map = self.map();
        let now = Instant::now();
        map.retain(|_, o| o.outcome().is_none_or(|(at, _)| now - at < RETENTION));
        let mut finished: Vec<(Instant, Uuid)> = map
            .values()
            .filter(|o| o.owner == op.owner)
            .filter_map(|o| o.outcome().map(|(at, _)| (at, o.id)))
            .collect();
        let mine = map.values().filter(|o| o.owner == op.owner).count();
        if mine >= MAX_PER_TENANT {
            finished.sort();
            for (_, id) in finished.iter().take(mine + 1 - MAX_PER_TENANT) {
                map.remove(id);
            }
        }
        map.insert(op.id, op);
    }

    /// Forget an operation.
    pub fn remove(&self, id: Uuid) {
        self.map().remove(&id);
    }

    /// The operation `who` asked for: another tenant's is "not found", as is an unknown one.
    pub fn get_for(&self, id: &str, who: &Principal) -> Result<Arc<Operation>, ApiError> {
        let missing = || ApiError::not_found(format!("no operation with id {id:?}"));
        let id = Uuid::parse_str(id).map_err(|_| missing())?;
        let op = self.map().get(&id).cloned().ok_or_else(missing)?;
        if !who.admin && *op.owner != *who.tenant {
            return Err(missing());
        }
        Ok(op)
    }
}
