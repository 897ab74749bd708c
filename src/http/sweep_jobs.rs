//! The sweeps a server computes: each a plan, the rows done so far and where it stands; kept
//! in memory for [`RETENTION`] after they end, at most [`MAX_KEPT_PER_TENANT`] per tenant.
//!
//! A sweep computes on the heavy-work gate: one worker per gate slot, each taking a slot in
//! its fair turn, computing runs for [`SLICE`] on the blocking pool and giving the slot back
//! (a run longer than a slice is paused and goes on in the worker's next slice, to the same
//! bits), so a sweep uses every idle core and other heavy requests wait at most a slice: a
//! waiting sweep worker gets a slot only when no other heavy request waits.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use uuid::Uuid;

use super::gate::Gate;
use super::wire::ApiError;
use super::wire::sweep::{EquilibriumCount, MetricStatistics, SweepStatus, SweepView};
use crate::auth::Principal;
use crate::sweep::exec::Cache;
use crate::sweep::table::{kind_name, statistics};
use crate::sweep::{Outcome, Plan, RunRecord, Running, begin, resume};

/// How long an ended sweep stays readable.
pub const RETENTION: Duration = Duration::from_secs(3600);
/// Most sweeps a tenant keeps (the oldest ended ones are forgotten first).
pub const MAX_KEPT_PER_TENANT: usize = 8;
/// Most runs of a sweep in the service (its rows are kept in memory, ~300 bytes each); larger
/// ones belong to the command line, sharded.
pub const MAX_SERVICE_RUNS: u64 = 200_000;
/// Most output intervals of one run in the service (a few seconds of one core): a worker
/// gives its slot back between runs, so this bounds how long other heavy work waits.
pub const MAX_SERVICE_RUN_STEPS: u64 = 10_000_000;
/// How long a worker computes before it gives its gate slot back (other heavy requests wait
/// at most this for a slot a sweep holds; sweeps take their turns after every other request).
pub const SLICE: Duration = Duration::from_millis(25);

#[derive(Debug)]
struct JobState {
    status: SweepStatus,
    rows: Vec<RunRecord>,
    sorted: bool,
    ended: Option<Instant>,
    error: Option<String>,
    workers: usize,
}

/// One sweep.
#[derive(Debug)]
pub struct SweepJob {
    /// Its id.
    pub id: Uuid,
    owner: String,
    name: Option<String>,
    /// What it computes.
    pub plan: Plan,
    accepted: Instant,
    cancel: AtomicBool,
    cancelled: tokio::sync::watch::Sender<bool>,
    next: AtomicU64,
    state: Mutex<JobState>,
    ended: tokio::sync::watch::Sender<bool>,
}

impl SweepJob {
    fn lock(&self) -> std::sync::MutexGuard<'_, JobState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether it has ended (succeeded, failed or cancelled).
    pub fn is_over(&self) -> bool {
        self.lock().ended.is_some()
    }

    /// Ask it to stop: workers finish the run they compute and take no more.
    pub fn cancel(&self) {
        self.cancel.store(true, Relaxed);
        self.cancelled.send_replace(true);
        let mut st = self.lock();
        if st.workers == 0 && st.ended.is_none() {
            st.status = SweepStatus::Cancelled;
            st.ended = Some(Instant::now());
            self.ended.send_replace(true);
        }
    }

    /// Wait until it has ended.
    pub async fn finished(&self) {
        let mut rx = self.ended.subscribe();
        let _ = rx.wait_for(|d| *d).await;
    }

    /// The rows done, in run order.
    pub fn rows(&self) -> Vec<RunRecord> {
        let mut st = self.lock();
        if !st.sorted {
            st.rows.sort_unstable_by_key(|r| r.run);
            st.sorted = true;
        }
        st.rows.clone()
    }

    /// Its view.
    pub fn view(&self) -> SweepView {
        let mut st = self.lock();
        // In run order, so that the statistics do not depend on which worker finished first.
        if !st.sorted {
            st.rows.sort_unstable_by_key(|r| r.run);
            st.sorted = true;
        }
        let done = st.rows.len() as u64;
        let runs = self.plan.runs;
        let elapsed = st
            .ended
            .unwrap_or_else(Instant::now)
            .duration_since(self.accepted)
            .as_secs_f64();
        let mut statuses = BTreeMap::new();
        let mut reached: BTreeMap<(i32, &'static str), u64> = BTreeMap::new();
        for r in &st.rows {
            *statuses.entry(r.status.name().to_string()).or_insert(0) += 1;
            if let Some(e) = r.equilibrium {
                *reached.entry((e.index, kind_name(e.kind))).or_insert(0) += 1;
            }
        }
        let stats = statistics(&st.rows)
            .into_iter()
            .map(|(name, s)| {
                (
                    name.to_string(),
                    MetricStatistics {
                        count: s.count,
                        min: s.min,
                        max: s.max,
                        mean: s.mean,
                    },
                )
            })
            .collect();
        let eta = (st.status == SweepStatus::Running && done > 0)
            .then(|| elapsed / done as f64 * (runs - done) as f64);
        SweepView {
            id: self.id.to_string(),
            name: self.name.clone(),
            status: st.status,
            axes: self.plan.axis_names.clone(),
            runs,
            runs_done: done,
            progress: done as f64 / runs as f64,
            elapsed_seconds: elapsed,
            eta_seconds: eta,
            spec_sha256: self.plan.spec_sha256.clone(),
            statuses,
            equilibria: reached
                .into_iter()
                .map(|((index, kind), runs)| EquilibriumCount { index, kind, runs })
                .collect(),
            statistics: stats,
            results: format!("/v1/sweeps/{}/results", self.id),
            error: st.error.clone(),
        }
    }

    /// Compute for one slice, going on with `pending` (a run the last slice stopped in) first;
    /// whether there is more to do, and the run this slice stopped in.
    fn slice(
        &self,
        mut pending: Option<Box<Running>>,
        cache: &mut Cache,
    ) -> (bool, Option<Box<Running>>) {
        let started = Instant::now();
        let stop = || self.cancel.load(Relaxed) || started.elapsed() >= SLICE;
        let mut rows = Vec::new();
        let mut more = true;
        loop {
            if self.cancel.load(Relaxed) {
                (more, pending) = (false, None);
                break;
            }
            let run = match pending.take() {
                Some(r) => r,
                None => {
                    if started.elapsed() >= SLICE {
                        break;
                    }
                    let i = self.next.fetch_add(1, Relaxed);
                    if i >= self.plan.runs {
                        more = false;
                        break;
                    }
                    match begin(&self.plan, i) {
                        Ok(r) => r,
                        Err(failed) => {
                            rows.push(*failed);
                            continue;
                        }
                    }
                }
            };
            match resume(&self.plan, run, cache, stop) {
                Outcome::Done(r) => rows.push(*r),
                Outcome::Paused(r) => {
                    if self.cancel.load(Relaxed) {
                        more = false;
                    } else {
                        pending = Some(r);
                    }
                    break;
                }
            }
        }
        let mut st = self.lock();
        st.sorted &= rows.is_empty();
        st.rows.append(&mut rows);
        (more, pending)
    }

    /// A worker stops; the last one says how the sweep ended.
    fn worker_done(&self, error: Option<String>) {
        let mut st = self.lock();
        st.workers -= 1;
        if error.is_some() && st.error.is_none() {
            st.error = error;
            self.cancel.store(true, Relaxed);
        }
        if st.workers == 0 && st.ended.is_none() {
            st.status = if st.error.is_some() {
                SweepStatus::Failed
            } else if self.cancel.load(Relaxed) && (st.rows.len() as u64) < self.plan.runs {
                SweepStatus::Cancelled
            } else {
                SweepStatus::Succeeded
            };
            st.ended = Some(Instant::now());
            drop(st);
            self.ended.send_replace(true);
        }
    }
}

/// One worker: a gate slot in its turn, a slice of runs on the blocking pool, again.
async fn worker(job: Arc<SweepJob>, gate: Arc<Gate>) {
    // A run a slice stopped in goes on in the next; the equilibria analyses stay cached.
    let mut pending: Option<Box<Running>> = None;
    let mut cache = Some(Cache::default());
    let error = loop {
        if job.cancel.load(Relaxed)
            || (pending.is_none() && job.next.load(Relaxed) >= job.plan.runs)
        {
            break None;
        }
        // A cancel while waiting for a slot gives the place up at once.
        let mut cancelled = job.cancelled.subscribe();
        let permit = tokio::select! {
            p = gate.reenter_background(&job.owner) => match p {
                Ok(p) => p,
                Err(e) => break Some(e.detail().to_string()),
            },
            _ = cancelled.wait_for(|c| *c) => break None,
        };
        {
            let mut st = job.lock();
            if st.status == SweepStatus::Queued {
                st.status = SweepStatus::Running;
            }
        }
        let j = job.clone();
        let (p, mut c) = (pending.take(), cache.take().unwrap_or_default());
        match tokio::task::spawn_blocking(move || {
            let _slot = permit;
            let (more, p) = j.slice(p, &mut c);
            (more, p, c)
        })
        .await
        {
            Ok((more, p, c)) => {
                (pending, cache) = (p, Some(c));
                if !more {
                    break None;
                }
            }
            Err(e) => break Some(format!("a worker stopped: {e}")),
        }
    };
    job.worker_done(error);
}

/// Default of the most output intervals one sweep may take (about an hour of both cores).
pub const DEFAULT_MAX_STEPS: f64 = 1e10;

/// The sweeps of a server.
#[derive(Debug)]
pub struct Sweeps {
    all: Mutex<HashMap<Uuid, Arc<SweepJob>>>,
    max_steps: f64,
}

impl Default for Sweeps {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_STEPS)
    }
}

impl Sweeps {
    /// No sweeps yet; each may take at most `max_steps` output intervals.
    pub fn new(max_steps: f64) -> Self {
        Self {
            all: Mutex::default(),
            max_steps,
        }
    }

    /// The most output intervals one sweep may take, for any tenant.
    pub fn max_steps(&self) -> f64 {
        self.max_steps
    }

    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<Uuid, Arc<SweepJob>>> {
        self.all.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Forget sweeps ended more than [`RETENTION`] ago.
    fn purge(all: &mut HashMap<Uuid, Arc<SweepJob>>) {
        let now = Instant::now();
        all.retain(|_, j| j.lock().ended.is_none_or(|t| now - t < RETENTION));
    }

    /// Accept a sweep of `owner` (refused with the count when `owner` already has `limit`
    /// queued or running) and start it on one worker per slot of `gate`.
    pub fn start(
        &self,
        owner: &str,
        name: Option<String>,
        plan: Plan,
        gate: Arc<Gate>,
        limit: Option<usize>,
    ) -> Result<Arc<SweepJob>, usize> {
        let workers = gate.settings().slots.max(1);
        let job = Arc::new(SweepJob {
            id: Uuid::new_v4(),
            owner: owner.to_string(),
            name,
            plan,
            accepted: Instant::now(),
            cancel: AtomicBool::new(false),
            cancelled: tokio::sync::watch::Sender::new(false),
            next: AtomicU64::new(0),
            state: Mutex::new(JobState {
                status: SweepStatus::Queued,
                rows: Vec::new(),
                sorted: true,
                ended: None,
                error: None,
                workers,
            }),
            ended: tokio::sync::watch::Sender::new(false),
        });
        {
            let mut all = self.map();
            Self::purge(&mut all);
            let active = all
                .values()
                .filter(|j| j.owner == owner && !j.is_over())
                .count();
            if limit.is_some_and(|l| active >= l) {
                return Err(active);
            }
            let mut ended: Vec<(Instant, Uuid)> = all
                .values()
                .filter(|j| j.owner == owner)
                .filter_map(|j| j.lock().ended.map(|t| (t, j.id)))
                .collect();
            ended.sort();
            let mine = all.values().filter(|j| j.owner == owner).count();
            for (_, id) in ended
                .iter()
                .take((mine + 1).saturating_sub(MAX_KEPT_PER_TENANT))
            {
                all.remove(id);
            }
            all.insert(job.id, job.clone());
        }
        for _ in 0..workers {
            tokio::spawn(worker(job.clone(), gate.clone()));
        }
        Ok(job)
    }

    /// The sweep `who` may see.
    pub fn get_for(&self, id: &str, who: &Principal) -> Result<Arc<SweepJob>, ApiError> {
        let uuid = Uuid::parse_str(id)
            .map_err(|_| ApiError::not_found(format!("no sweep with id {id:?}")))?;
        let mut all = self.map();
        Self::purge(&mut all);
        all.get(&uuid)
            .filter(|j| who.may_use(&j.owner))
            .cloned()
            .ok_or_else(|| ApiError::not_found(format!("no sweep {uuid}")))
    }

    /// The sweeps `who` may see, oldest first.
    pub fn list_for(&self, who: &Principal) -> Vec<Arc<SweepJob>> {
        let mut all = self.map();
        Self::purge(&mut all);
        let mut v: Vec<_> = all
            .values()
            .filter(|j| who.may_use(&j.owner))
            .cloned()
            .collect();
        v.sort_by_key(|j| j.accepted);
        v
    }

    /// Forget a sweep.
    pub fn remove(&self, id: Uuid) {
        self.map().remove(&id);
    }
}
