//! Sessions: a simulation plus its recorded history, kept in an in-process registry.
//!
//! Concurrency: each session has an async `step` lock that serializes stepping (queued, never
//! blocking a runtime thread) and a std `Mutex` around its data, held only for short copies and
//! commits (nothing awaits under it, as in mini-redis's `db.rs`). A step clones the simulation,
//! runs the batch on the blocking pool, and commits the result only if the whole batch succeeded,
//! so a failed or rejected step leaves the stored session exactly as it was.

mod history;
mod publish;
mod run;

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use uuid::Uuid;

pub use history::History;
pub use publish::Published;
pub use run::{MAX_RATE, MIN_RATE, RUN_TICK, RunInfo, RunRate};

use crate::model::{Inertia, State};
use crate::sim::{ControlLoop, Input, Method, Sample, SimError, Simulation, StepStats};
use crate::spec::{ControllerSpec, PlantSpec, ReferenceSpec};

/// Default history capacity (samples kept per session).
pub const DEFAULT_HISTORY_CAPACITY: usize = 10_000;
/// Largest history capacity a session may ask for.
pub const MAX_HISTORY_CAPACITY: usize = 200_000;
/// Most output intervals one step request may advance.
pub const MAX_STEPS_PER_REQUEST: u64 = 1_000_000;
/// Most internal adaptive steps (accepted + rejected) one step request may take.
pub const MAX_INTERNAL_STEPS_PER_REQUEST: u64 = 2_000_000;
/// Default cap on the number of live sessions.
pub const DEFAULT_MAX_SESSIONS: usize = 256;

/// Everything needed to create (and later replay) a session.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Optional user label.
    pub name: Option<String>,
    /// Validated inertia.
    pub inertia: Inertia,
    /// Validated integrator.
    pub method: Method,
    /// Controller, reference, plant and control rate, as given.
    pub control: ControlSpecs,
    /// Seed of every random stream (sensor noise, disturbance noise).
    pub seed: u64,
    /// Initial state at t = 0.
    pub initial: State,
    /// Samples kept in the history ring buffer.
    pub history_capacity: usize,
    /// Warnings found while parsing the request (reported with the session).
    pub notes: Vec<String>,
}

/// The control configuration of a session in its wire form (kept to echo it back).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlSpecs {
    /// The controller (`none` for free motion).
    pub controller: ControllerSpec,
    /// The reference, if any.
    pub reference: Option<ReferenceSpec>,
    /// Realism options.
    pub plant: PlantSpec,
    /// Sampled-data rate, Hz (`None`: continuous control).
    pub control_rate_hz: Option<f64>,
}

impl Default for ControlSpecs {
    fn default() -> Self {
        Self {
            controller: ControllerSpec::None,
            reference: None,
            plant: PlantSpec::default(),
            control_rate_hz: None,
        }
    }
}

impl ControlSpecs {
    /// Build a simulation at time `t0` in `state` (the open-loop fast path when nothing needs the
    /// closed loop).
    pub fn simulation(
        &self,
        inertia: Inertia,
        method: Method,
        seed: u64,
        t0: f64,
        state: State,
    ) -> Result<Simulation, SessionError> {
        let controller = self
            .controller
            .build(&inertia)
            .map_err(|e| SessionError::Invalid(format!("controller: {e}")))?;
        if self.reference.is_none() && self.plant.is_ideal() && self.control_rate_hz.is_none() {
            match self.controller {
                ControllerSpec::None => {
                    return Ok(Simulation::new(inertia, method, Input::None, t0, state)?);
                }
                ControllerSpec::ConstantTorque { theta, phi } => {
                    return Ok(Simulation::new(
                        inertia,
                        method,
                        Input::ConstantTorque([theta, phi]),
                        t0,
                        state,
                    )?);
                }
                _ => {}
            }
        }
        let reference = match &self.reference {
            Some(r) => {
                Some(Arc::new(r.build().map_err(|e| {
                    SessionError::Invalid(format!("reference: {e}"))
                })?))
            }
            None => None,
        };
        let plant = self
            .plant
            .build(seed)
            .map_err(|e| SessionError::Invalid(format!("plant: {e}")))?;
        let control = ControlLoop {
            controller,
            reference,
            control_rate_hz: self.control_rate_hz,
        };
        Simulation::with_control(inertia, method, control, plant, t0, state).map_err(setup_error)
    }
}

/// Errors of setting a loop up are the request's fault (422), not the simulation's.
fn setup_error(e: SimError) -> SessionError {
    match e {
        SimError::InvalidControl(m) => SessionError::Invalid(m),
        SimError::Control(c) => SessionError::Invalid(c.to_string()),
        other => SessionError::Sim(other),
    }
}

/// A change made to a live session, stamped with its simulated time.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Simulated time of the change, s.
    pub t: f64,
    /// What changed.
    pub change: Change,
}

/// What a live change replaced.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// A new controller.
    Controller(ControllerSpec),
    /// A new reference.
    Reference(Option<ReferenceSpec>),
}

/// Most events kept per session (oldest dropped first).
pub const MAX_EVENTS: usize = 1000;

/// Why a session operation failed.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// No session with that id.
    #[error("no session with id {0}")]
    NotFound(Uuid),
    /// The registry is full.
    #[error("session limit reached ({max} live sessions); delete one first")]
    Capacity { max: usize },
    /// A step request asked for more work than allowed.
    #[error("{0}")]
    TooMuchWork(String),
    /// The simulation failed; nothing was committed.
    #[error("simulation failed, session unchanged: {0}")]
    Sim(#[from] SimError),
    /// Invalid request parameters.
    #[error("{0}")]
    Invalid(String),
    /// A worker task failed (a bug, never the client's fault).
    #[error("internal error: {0}")]
    Internal(String),
    /// The session is running; pause it first.
    #[error("session is running; pause it before stepping it by hand")]
    Running,
}

/// The mutable data of a session.
#[derive(Debug)]
pub struct SessionData {
    /// The simulation at the current time.
    pub sim: Simulation,
    /// Recorded samples.
    pub history: History,
    /// The current control configuration.
    pub specs: ControlSpecs,
    /// Live changes, oldest first.
    pub events: std::collections::VecDeque<Event>,
}

/// A session: immutable config plus locked data.
#[derive(Debug)]
pub struct Session {
    /// Identifier.
    pub id: Uuid,
    /// Creation config.
    pub config: SessionConfig,
    /// Warnings produced at creation (e.g. non-physical inertia).
    pub warnings: Vec<String>,
    data: Mutex<SessionData>,
    step_lock: tokio::sync::Mutex<()>,
    run: Mutex<run::RunControl>,
    updates: tokio::sync::watch::Sender<Arc<Published>>,
    closed: tokio::sync::watch::Sender<bool>,
    shutdown: tokio::sync::watch::Receiver<bool>,
}

/// A consistent copy of a session's current state.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The simulation (cheap to clone).
    pub sim: Simulation,
    /// Samples recorded so far (kept and evicted).
    pub recorded: u64,
    /// Samples evicted from the ring buffer.
    pub evicted: u64,
    /// Run state.
    pub run: RunInfo,
}

/// What a step did.
#[derive(Debug, Clone)]
pub struct StepOutcome {
    /// Snapshot after the step.
    pub snapshot: Snapshot,
    /// Output intervals advanced.
    pub intervals: u64,
    /// Integrator statistics of this request alone.
    pub work: StepStats,
}

/// How much to advance.
#[derive(Debug, Clone, Copy)]
pub enum StepAmount {
    /// A number of output intervals.
    Steps(u64),
    /// Simulated seconds (rounded up to whole intervals, within 1e-9 relative).
    Duration(f64),
}

impl Session {
    fn lock(&self) -> MutexGuard<'_, SessionData> {
        // A panic while holding the lock cannot leave the data half-written (commits are
        // single assignments), so a poisoned lock is still safe to use.
        self.data.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn run_control(&self) -> MutexGuard<'_, run::RunControl> {
        self.run.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Current simulated time and output interval (cheap: no copy of the simulation).
    pub fn time_dt(&self) -> (f64, f64) {
        let d = self.lock();
        (d.sim.time(), d.sim.method().dt())
    }

    /// A consistent copy of the current state.
    pub fn snapshot(&self) -> Snapshot {
        let run = self.run_info();
        let d = self.lock();
        Snapshot {
            sim: d.sim.clone(),
            recorded: d.history.recorded(),
            evicted: d.history.evicted(),
            run,
        }
    }

    /// Mark the session deleted: its run stops and its streams close.
    pub fn close(&self) {
        self.pause();
        self.closed.send_replace(true);
    }

    /// Samples with t > `since` (all when `None`), and the evicted count.
    pub fn history_since(&self, since: Option<f64>) -> (Vec<Sample>, u64) {
        let d = self.lock();
        let v = match since {
            None => d.history.to_vec(),
            Some(s) => d.history.since(s),
        };
        (v, d.history.evicted())
    }

    /// Advance `n` intervals inline (for small runner batches); commits only on success.
    async fn advance_inline(&self, n: u64) -> Result<(), SessionError> {
        let _serial = self.step_lock.lock().await;
        let sim = self.lock().sim.clone();
        let (sim, samples, _) = run_batch(sim, n, self.config.history_capacity)?;
        let mut d = self.lock();
        d.sim = sim;
        d.history.extend_from(samples, n);
        Ok(())
    }

    /// Advance `n` intervals on the blocking pool; commits only on success.
    async fn advance_blocking(&self, n: u64) -> Result<(), SessionError> {
        let _serial = self.step_lock.lock().await;
        let sim = self.lock().sim.clone();
        let capacity = self.config.history_capacity;
        let (sim, samples, _) = tokio::task::spawn_blocking(move || run_batch(sim, n, capacity))
            .await
            .map_err(|e| SessionError::Internal(format!("step task failed: {e}")))??;
        let mut d = self.lock();
        d.sim = sim;
        d.history.extend_from(samples, n);
        Ok(())
    }

    /// The current control configuration and the live changes so far.
    pub fn control_specs(&self) -> (ControlSpecs, Vec<Event>) {
        let d = self.lock();
        (d.specs.clone(), d.events.iter().cloned().collect())
    }

    /// Replace the controller (and/or reference) of a live session; stamped as an event.
    pub async fn change(self: &Arc<Self>, change: Change) -> Result<Snapshot, SessionError> {
        let _serial = self.step_lock.lock().await;
        let mut d = self.lock();
        let mut specs = d.specs.clone();
        match &change {
            Change::Controller(c) => specs.controller = c.clone(),
            Change::Reference(r) => specs.reference = r.clone(),
        }
        let t = d.sim.time();
        let state = *d.sim.state();
        let mut sim = d.sim.clone();
        let in_place = match (&change, sim.control().is_some()) {
            (Change::Controller(c), true) => {
                let ctl = c
                    .build(&self.config.inertia)
                    .map_err(|e| SessionError::Invalid(format!("controller: {e}")))?;
                sim.set_controller(ctl).map(|_| true)
            }
            (Change::Reference(r), true) => {
                let built = match r {
                    Some(r) => Some(
                        r.build()
                            .map_err(|e| SessionError::Invalid(format!("reference: {e}")))?,
                    ),
                    None => None,
                };
                sim.set_reference(built).map(|_| true)
            }
            _ => Ok(false),
        }
        .map_err(setup_error)?;
        if !in_place {
            // Open loop (or a change that needs the other path): rebuild at the current instant.
            sim = specs.simulation(
                self.config.inertia,
                *sim.method(),
                self.config.seed,
                t,
                state,
            )?;
        }
        d.sim = sim;
        d.specs = specs;
        if d.events.len() == MAX_EVENTS {
            d.events.pop_front();
        }
        d.events.push_back(Event { t, change });
        drop(d);
        self.publish_now();
        Ok(self.snapshot())
    }

    /// Advance the session. Runs the batch on the blocking pool and commits only on success.
    pub async fn step(self: &Arc<Self>, amount: StepAmount) -> Result<StepOutcome, SessionError> {
        if self.run_info().running {
            return Err(SessionError::Running);
        }
        let _serial = self.step_lock.lock().await;
        if self.run_info().running {
            return Err(SessionError::Running);
        }
        let sim = self.lock().sim.clone();
        let n = intervals_for(amount, sim.method().dt())?;
        let capacity = self.config.history_capacity;
        let run = tokio::task::spawn_blocking(move || run_batch(sim, n, capacity));
        let (sim, samples, work) = match run.await {
            Ok(r) => r?,
            Err(e) => return Err(SessionError::Internal(format!("step task failed: {e}"))),
        };
        let mut d = self.lock();
        d.sim = sim;
        d.history.extend_from(samples, n);
        drop(d);
        self.publish_now();
        let snapshot = self.snapshot();
        Ok(StepOutcome {
            snapshot,
            intervals: n,
            work,
        })
    }
}

fn intervals_for(amount: StepAmount, dt: f64) -> Result<u64, SessionError> {
    let n = match amount {
        StepAmount::Steps(n) => n,
        StepAmount::Duration(d) => {
            if !d.is_finite() || d <= 0.0 {
                return Err(SessionError::Invalid(format!(
                    "duration must be finite and > 0, got {d}"
                )));
            }
            let k = d / dt;
            if k > MAX_STEPS_PER_REQUEST as f64 {
                return Err(SessionError::TooMuchWork(format!(
                    "duration {d} s is {k:.0} intervals of dt = {dt} s; at most {MAX_STEPS_PER_REQUEST} per request"
                )));
            }
            (k * (1.0 - 1e-9)).ceil().max(1.0) as u64
        }
    };
    if n == 0 {
        return Err(SessionError::Invalid("steps must be >= 1".into()));
    }
    if n > MAX_STEPS_PER_REQUEST {
        return Err(SessionError::TooMuchWork(format!(
            "{n} steps requested; at most {MAX_STEPS_PER_REQUEST} per request (split the run into several requests)"
        )));
    }
    Ok(n)
}

/// Run `n` intervals on a private copy; keep only the last `capacity` samples.
fn run_batch(
    mut sim: Simulation,
    n: u64,
    capacity: usize,
) -> Result<(Simulation, std::collections::VecDeque<Sample>, StepStats), SessionError> {
    let before = sim.stats();
    let mut kept = std::collections::VecDeque::with_capacity(capacity.min(n as usize));
    for _ in 0..n {
        let s = sim.step()?;
        let now = sim.stats();
        if now.steps + now.rejected - before.steps - before.rejected
            > MAX_INTERNAL_STEPS_PER_REQUEST
        {
            return Err(SessionError::TooMuchWork(format!(
                "more than {MAX_INTERNAL_STEPS_PER_REQUEST} internal integrator steps in one request \
                 (at t = {}); loosen rtol/atol or step less at a time; session unchanged",
                s.t
            )));
        }
        if kept.len() == capacity {
            kept.pop_front();
        }
        kept.push_back(s);
    }
    let after = sim.stats();
    let work = StepStats {
        steps: after.steps - before.steps,
        rejected: after.rejected - before.rejected,
        evaluations: after.evaluations - before.evaluations,
    };
    Ok((sim, kept, work))
}

/// The in-process registry of sessions, with a cap on their number.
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
        let sim = config.control.simulation(
            config.inertia,
            config.method,
            config.seed,
            0.0,
            config.initial,
        )?;
        let mut warnings: Vec<String> = config
            .inertia
            .warnings()
            .iter()
            .map(ToString::to_string)
            .collect();
        warnings.extend(config.notes.iter().cloned());
        let mut history = History::new(config.history_capacity);
        history.push(Sample {
            t: 0.0,
            state: config.initial,
            torque: sim.current_torque(),
            control: sim
                .control_report()
                .map(|r| crate::sim::SampleControl::of(&r, &config.initial)),
        });
        let specs = config.control.clone();
        let session = Arc::new(Session {
            id: Uuid::new_v4(),
            config,
            warnings,
            data: Mutex::new(SessionData {
                sim,
                history,
                specs,
                events: Default::default(),
            }),
            step_lock: tokio::sync::Mutex::new(()),
            run: Mutex::new(run::RunControl::default()),
            updates: tokio::sync::watch::Sender::new(Arc::new(Published::placeholder())),
            closed: tokio::sync::watch::Sender::new(false),
            shutdown: self.shutdown.subscribe(),
        });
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

    /// All sessions, oldest id order not guaranteed; sorted by id for stable listings.
    pub fn list(&self) -> Vec<Arc<Session>> {
        let mut v: Vec<_> = self.map().values().cloned().collect();
        v.sort_by_key(|s| s.id);
        v
    }

    /// The cap.
    pub fn max_sessions(&self) -> usize {
        self.max_sessions
    }
}
