//! One session: its immutable config, its data behind a short-held lock, and the one commit
//! path every mutation goes through ([`Session::mutate`]).

use std::collections::VecDeque;
use std::ops::{Deref, DerefMut};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use uuid::Uuid;

use super::config::{
    Change, ChangeKind, Control, ControlEcho, Event, MAX_EVENTS, MAX_INTERNAL_STEPS_PER_REQUEST,
    MAX_OPERATION_WALL_TIME, MAX_STEP_WALL_TIME, MAX_STEPS_PER_REQUEST, PROGRESS_PERIOD,
    SessionConfig,
};
use super::error::{Cancel, RequestError, SessionError, WorkLimit};
use super::history::History;
use super::journal::{Entry, Journal, Op, Record};
use super::progress::{Progress, ProgressReport};
use super::publish::Published;
use super::run::{BATCH_BUDGET, RunControl, RunInfo};
use crate::ode::{Interrupt, OdeError};
use crate::sim::{Sample, SimError, Simulation, StepStats};

/// Largest |rate| a session may reach, rad/s: beyond it the kinetic energy a(phi) qdot^2
/// (a up to 1e6 kg m^2) would no longer be a finite f64, so a step that gets there fails.
const MAX_RATE: f64 = 1e150;

/// Batches up to this many intervals run inline on the async worker; larger ones on the
/// blocking pool.
const INLINE_LIMIT: u64 = 2_000;

/// Looked up once (every runner batch of every session commits through here).
static SIMULATED_STEPS: std::sync::LazyLock<metrics::Counter> =
    std::sync::LazyLock::new(|| metrics::counter!("gimbald_simulated_steps_total"));

/// The mutable data of a session.
#[derive(Debug)]
pub(super) struct SessionData {
    /// The simulation at the current time.
    pub(super) sim: Simulation,
    /// Recorded samples.
    pub(super) history: History,
    /// The current control configuration (core values).
    pub(super) control: Control,
    /// Its echo in the caller's form (shared with drafts: a mutation that does not change it,
    /// such as every runner batch, does not copy it).
    pub(super) echo: Arc<ControlEcho>,
    /// Live changes, oldest first (the newest [`MAX_EVENTS`]).
    pub(super) events: VecDeque<Event>,
    /// Live changes ever made (the index the next one gets).
    pub(super) changes: u64,
    /// Where the session's durable log stands.
    pub(super) log: LogPosition,
    /// Counts mutable accesses ([`DataGuard`]): while it stands still, nothing here changed.
    version: u64,
}

/// The locked data of a session. Every mutable access counts as a change
/// ([`SessionData::version`], even one that writes back the same values), so a view made from
/// a version is current for as long as the version stays.
pub(super) struct DataGuard<'a>(MutexGuard<'a, SessionData>);

impl Deref for DataGuard<'_> {
    type Target = SessionData;
    fn deref(&self) -> &SessionData {
        &self.0
    }
}

impl DerefMut for DataGuard<'_> {
    fn deref_mut(&mut self) -> &mut SessionData {
        self.0.version = self.0.version.wrapping_add(1);
        &mut self.0
    }
}

/// A session's state as the HTTP layer last encoded it, and what it was made from.
#[derive(Debug)]
struct EncodedView {
    version: u64,
    run: RunInfo,
    body: bytes::Bytes,
}

/// Where a session's durable log stands (unused without a journal).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct LogPosition {
    /// Position of the next record.
    pub(super) next_seq: u64,
    /// Intervals committed in memory (runner batches) that no record holds yet.
    pub(super) unlogged: u64,
    /// The last record only advances (the next advance-only one extends it).
    pub(super) last_advance_only: bool,
}

/// How a mutation reaches the log.
#[derive(Debug)]
pub(super) enum Log {
    /// Write a record with this operation before the mutation is visible.
    Op(Op),
    /// A runner batch: its intervals go with the next record.
    Defer,
}

/// What a restored session's state says about its restore.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Restored {
    /// Simulated seconds recomputed from the log.
    pub replayed: f64,
    /// Simulated seconds a running session may have lost since its last checkpoint (0 for a
    /// session that was not running or after a clean shutdown; `None` for a max-rate run,
    /// bounded by the checkpoint interval of wall time instead).
    pub lost_at_most: Option<f64>,
}

/// One step of rebuilding a session from its log.
#[derive(Debug)]
pub enum Replay {
    /// Advance this many output intervals.
    Advance(u64),
    /// A live change, with its echo and notes.
    Change(Change, Option<serde_json::Value>, Vec<String>),
    /// A run started.
    Run(super::run::RunRate, Option<f64>),
    /// The run paused.
    Pause,
    /// The run stopped by itself.
    Stopped(String),
}

/// A session: immutable config plus locked data.
#[derive(Debug)]
pub struct Session {
    /// Identifier.
    pub id: Uuid,
    /// The tenant that created it (and alone, with admins, sees it).
    pub owner: String,
    /// Creation config.
    pub config: SessionConfig,
    /// Warnings produced at creation (e.g. non-physical inertia).
    pub warnings: Vec<String>,
    data: Mutex<SessionData>,
    step_lock: tokio::sync::Mutex<()>,
    pub(super) run: Mutex<RunControl>,
    pub(super) updates: tokio::sync::watch::Sender<Arc<Published>>,
    pub(super) closed: tokio::sync::watch::Sender<bool>,
    pub(super) shutdown: tokio::sync::watch::Receiver<bool>,
    /// Where mutations are made durable (`None`: ephemeral).
    pub(super) journal: Option<Arc<dyn Journal>>,
    /// Set when the session was rebuilt from a store.
    pub restored: Option<Restored>,
    /// A delete is waiting for the step lock: a long step in progress gives up.
    abandoning: AtomicBool,
    /// Mutations waiting for the step lock: a runner batch gives way to them, even part-way
    /// through an output interval ([`Interrupt`]).
    waiting: AtomicUsize,
    /// The operation stepping the session, if any: other changes are refused meanwhile.
    operation: Mutex<Option<Uuid>>,
    /// Progress of the long step in progress, if any, for streams.
    pub(super) progress: tokio::sync::watch::Sender<Option<ProgressReport>>,
    /// The last encoded state ([`Session::encoded_view`]).
    view: Mutex<Option<EncodedView>>,
}

/// A consistent copy of a session's current state.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The simulation (cheap to clone).
    pub sim: Simulation,
    /// The controller's name.
    pub controller: &'static str,
    /// Samples recorded so far (kept and evicted).
    pub recorded: u64,
    /// Samples evicted from the ring buffer.
    pub evicted: u64,
    /// Run state.
    pub run: RunInfo,
    /// How it was restored, if it was.
    pub restored: Option<Restored>,
    /// The data's version this copy was taken at ([`SessionData::version`]).
    pub version: u64,
}

/// What a step did.
#[derive(Debug, Clone)]
pub struct StepOutcome {
    /// Snapshot after the step.
    pub snapshot: Snapshot,
    /// Output intervals advanced.
    pub intervals: u64,
    /// Samples this step pushed out of the history ring buffer.
    pub evicted: u64,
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

/// What a batch does when its wall-time budget runs out.
#[derive(Debug, Clone, Copy)]
enum Budget {
    /// Stop and keep what was done.
    Partial,
    /// Fail the whole batch (its budget in whole seconds, for the message).
    Refuse(u64),
}

/// What a runner batch did and what it cost: the intervals advanced and the time spent computing
/// them (measured inside the batch, so the wait for a thread or a lock does not count).
#[derive(Debug, Clone, Copy)]
pub(super) struct BatchCost {
    pub(super) intervals: u64,
    pub(super) busy: std::time::Duration,
}

/// Why a batch of intervals stopped: the simulation failed ([`SessionError::Sim`]) or the
/// session's per-interval checks refused.
struct Stepping(SessionError);

impl From<SimError> for Stepping {
    fn from(e: SimError) -> Self {
        Self(SessionError::Sim(e))
    }
}

/// What a long step calls between intervals: progress, cancellation.
pub(super) type Hook<'a> = dyn FnMut(u64, f64) -> Result<(), SessionError> + Send + 'a;

/// A private copy of what a mutation may change; committed whole or not at all.
#[derive(Debug)]
pub(super) struct Draft {
    pub(super) sim: Simulation,
    control: Control,
    echo: Arc<ControlEcho>,
    capacity: usize,
    /// The last `capacity` new samples, and how many were recorded in all.
    samples: VecDeque<Sample>,
    recorded: u64,
    event: Option<Event>,
}

impl Draft {
    /// Advance `n` output intervals, keeping the last `capacity` samples. A `deadline`
    /// (checked every 16 intervals) ends the batch early: `Partial` keeps what was done (runner
    /// batches), `Refuse` fails the whole request (hand steps). `interrupt` may stop an
    /// adaptive interval part-way (one stiff interval can take seconds): the interval is then
    /// undone and the batch ends as the hook or the deadline says, else (`Partial`) with the
    /// intervals before it.
    fn advance(
        &mut self,
        n: u64,
        deadline: Option<(std::time::Instant, Budget)>,
        hook: Option<&mut Hook<'_>>,
        interrupt: Interrupt,
    ) -> Result<StepStats, SessionError> {
        self.sim.set_interrupt(interrupt);
        let r = self.advance_limited(n, deadline, true, hook);
        self.sim.set_interrupt(Interrupt::none());
        r
    }

    /// [`Draft::advance`], with the per-request work limit only when `limited` (a replay
    /// redoes, in one go, intervals that were accepted across many requests). `hook` is called
    /// with the intervals done and the time reached whenever the clock is read; an error from
    /// it ends the batch with that error (nothing is committed).
    fn advance_limited(
        &mut self,
        n: u64,
        deadline: Option<(std::time::Instant, Budget)>,
        limited: bool,
        mut hook: Option<&mut Hook<'_>>,
    ) -> Result<StepStats, SessionError> {
        let before = self.sim.stats();
        self.samples
            .reserve(self.capacity.min(n as usize).min(1 << 16));
        // The clock is read every 16 intervals, or sooner when the adaptive method has taken
        // many internal steps since the last reading (one interval can hold many): before
        // interval i, i.e. after interval i - 1, never after the last one.
        let mut internal_at_check = before.steps + before.rejected;
        let watched = deadline.is_some() || hook.is_some();
        let (samples, capacity, recorded) = (&mut self.samples, self.capacity, &mut self.recorded);
        let mut done = 0u64;
        let run = self.sim.steps(n, |s: &Sample, now: &StepStats| {
            done += 1;
            if s.state.theta_dot.abs() > MAX_RATE || s.state.phi_dot.abs() > MAX_RATE {
                return Err(Stepping(SessionError::Overflow { t: s.t }));
            }
            let internal = now.steps + now.rejected;
            if limited && internal - before.steps - before.rejected > MAX_INTERNAL_STEPS_PER_REQUEST
            {
                return Err(Stepping(
                    WorkLimit::InternalSteps {
                        max: MAX_INTERNAL_STEPS_PER_REQUEST,
                        t: s.t,
                    }
                    .into(),
                ));
            }
            if samples.len() == capacity {
                samples.pop_front();
            }
            samples.push_back(*s);
            *recorded += 1;
            let i = done;
            if watched && i < n && (i % 16 == 15 || internal - internal_at_check > 1024) {
                internal_at_check = internal;
                if let Some(h) = hook.as_mut() {
                    h(i, s.t).map_err(Stepping)?;
                }
                if let Some((d, budget)) = deadline
                    && std::time::Instant::now() > d
                {
                    return match budget {
                        Budget::Partial => Ok(false),
                        Budget::Refuse(seconds) => {
                            Err(Stepping(WorkLimit::WallTime { seconds, t: s.t }.into()))
                        }
                    };
                }
            }
            Ok(true)
        });
        match run {
            Ok(_) => {}
            Err(Stepping(SessionError::Sim(SimError::Ode(OdeError::Interrupted { .. })))) => {
                // Why it was interrupted: the hook's verdict first (deleted, cancelled,
                // stopping), then the deadline; a runner batch interrupted for a waiting
                // mutation keeps the intervals before it.
                let t = self.sim.time();
                if let Some(h) = hook.as_mut() {
                    h(done, t)?;
                }
                if let Some((_, Budget::Refuse(seconds))) = deadline {
                    return Err(WorkLimit::WallTime { seconds, t }.into());
                }
            }
            Err(Stepping(e)) => return Err(e),
        }
        let after = self.sim.stats();
        Ok(StepStats {
            steps: after.steps - before.steps,
            rejected: after.rejected - before.rejected,
            evaluations: after.evaluations - before.evaluations,
        })
    }

    /// Apply a live change at the current instant: in place on a closed loop, else rebuilt.
    fn change(
        &mut self,
        config: &SessionConfig,
        change: Change,
        echo: Option<serde_json::Value>,
        notes: Vec<String>,
    ) -> Result<(), SessionError> {
        let t = self.sim.time();
        let kind = change.kind();
        let mut control = self.control.clone();
        match &change {
            Change::Controller(c) => control.controller = c.clone(),
            Change::Reference(r) => control.reference = r.clone(),
        }
        let in_place = self.sim.control().is_some()
            && match change {
                Change::Controller(c) => self.sim.set_controller(c).map(|_| true),
                Change::Reference(r) => self
                    .sim
                    .set_reference(r.map(|r| (*r).clone()))
                    .map(|_| true),
            }
            .map_err(change_error)?;
        if !in_place {
            self.sim = control
                .simulation(config.inertia, *self.sim.method(), t, *self.sim.state())
                .map_err(change_error)?;
        }
        match kind {
            ChangeKind::Controller => {
                Arc::make_mut(&mut self.echo).controller = echo.clone().unwrap_or_default()
            }
            ChangeKind::Reference => Arc::make_mut(&mut self.echo).reference = echo.clone(),
        }
        self.control = control;
        self.event = Some(Event {
            t,
            kind,
            echo,
            notes,
        });
        Ok(())
    }
}

/// A live change that needs what the session does not have (a reference) conflicts with its
/// state; any other refusal is the request's fault.
fn change_error(e: SimError) -> SessionError {
    match e {
        SimError::Loop(crate::sim::LoopError::NeedsReference { .. }) => SessionError::Conflict(e),
        other => SessionError::Setup(other),
    }
}

/// Errors of setting a loop up are the request's fault, not the simulation's.
pub(super) fn setup_error(e: SimError) -> SessionError {
    SessionError::Setup(e)
}

impl Session {
    pub(super) fn new(
        id: Uuid,
        owner: String,
        config: SessionConfig,
        sim: Simulation,
        warnings: Vec<String>,
        shutdown: tokio::sync::watch::Receiver<bool>,
        journal: Option<Arc<dyn Journal>>,
    ) -> Self {
        let mut history = History::new(config.history_capacity);
        history.push(Sample {
            t: sim.time(),
            state: *sim.state(),
            torque: sim.current_torque(),
            control: sim
                .control_report()
                .map(|r| crate::sim::SampleControl::of(&r, sim.state())),
        });
        let data = SessionData {
            sim,
            history,
            control: config.control.clone(),
            echo: Arc::new(config.echo.clone()),
            events: VecDeque::new(),
            changes: 0,
            log: LogPosition::default(),
            version: 0,
        };
        Self {
            id,
            owner,
            config,
            warnings,
            data: Mutex::new(data),
            step_lock: tokio::sync::Mutex::new(()),
            run: Mutex::new(RunControl::default()),
            updates: tokio::sync::watch::Sender::new(Arc::new(Published::placeholder())),
            closed: tokio::sync::watch::Sender::new(false),
            shutdown,
            journal,
            restored: None,
            abandoning: AtomicBool::new(false),
            waiting: AtomicUsize::new(0),
            operation: Mutex::new(None),
            progress: tokio::sync::watch::Sender::new(None),
            view: Mutex::new(None),
        }
    }

    pub(super) fn lock(&self) -> DataGuard<'_> {
        // A panic while holding the lock cannot leave the data half-written (commits are
        // single assignments), so a poisoned lock is still safe to use.
        DataGuard(self.data.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// Where a restored session's log stands.
    pub(super) fn set_log_position(&mut self, records: u64, last_advance_only: bool) {
        self.data.get_mut().unwrap_or_else(|e| e.into_inner()).log = LogPosition {
            next_seq: records,
            unlogged: 0,
            last_advance_only,
        };
    }

    pub(super) fn run_control(&self) -> MutexGuard<'_, RunControl> {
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
            controller: d.control.controller.name(),
            recorded: d.history.recorded(),
            evicted: d.history.evicted(),
            run,
            restored: self.restored,
            version: d.version,
        }
    }

    /// The state encoded by `encode` from a [`Snapshot`], made again only when the session
    /// changed since the last call (its data's version or its run state): a state polled
    /// faster than the session steps, or a paused one, is encoded once. What `encode` fails
    /// with is not kept.
    pub fn encoded_view<E>(
        &self,
        encode: impl FnOnce(&Snapshot) -> Result<bytes::Bytes, E>,
    ) -> Result<bytes::Bytes, E> {
        let view = || self.view.lock().unwrap_or_else(|e| e.into_inner());
        let run = self.run_info();
        let version = self.lock().version;
        if let Some(v) = &*view()
            && v.version == version
            && v.run == run
        {
            return Ok(v.body.clone());
        }
        let snap = self.snapshot();
        let body = encode(&snap)?;
        *view() = Some(EncodedView {
            version: snap.version,
            run: snap.run,
            body: body.clone(),
        });
        Ok(body)
    }

    /// Mark the session deleted (durably first): its run stops and its streams close.
    pub(super) async fn delete(&self) -> Result<(), SessionError> {
        // A long step in progress holds the step lock: ask it to stop (it leaves the session
        // unchanged) rather than wait for it.
        self.abandoning.store(true, Ordering::Relaxed);
        let serial = self.step_lock.lock().await;
        self.abandoning.store(false, Ordering::Relaxed);
        let _serial = serial;
        if self.is_closed() {
            return Err(SessionError::NotFound(self.id));
        }
        if let Some(j) = &self.journal {
            j.write(Entry::Delete { id: self.id }).await?;
        }
        self.stop_running();
        self.closed.send_replace(true);
        Ok(())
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

    /// Where a download of the samples with t > `since` starts and ends (absolute indices,
    /// [`History::first_since`]), and the evicted count, at this moment.
    pub fn history_window(&self, since: Option<f64>) -> (u64, u64, u64) {
        let d = self.lock();
        (
            d.history.first_since(since),
            d.history.recorded(),
            d.history.evicted(),
        )
    }

    /// [`Session::history_window`] and the window's first `max` samples, taken together, so
    /// that a running session cannot evict them in between.
    pub fn history_window_chunk(
        &self,
        since: Option<f64>,
        max: usize,
    ) -> ((u64, u64, u64), Vec<Sample>) {
        let d = self.lock();
        let start = d.history.first_since(since);
        let window = (start, d.history.recorded(), d.history.evicted());
        let first = d.history.chunk(start, max).unwrap_or_default();
        (window, first)
    }

    /// Up to `max` samples from absolute index `from` ([`History::chunk`]).
    pub fn history_chunk(&self, from: u64, max: usize) -> Option<Vec<Sample>> {
        self.lock().history.chunk(from, max)
    }

    /// The current control configuration in the caller's form, and the live changes so far.
    pub fn control_echo(&self) -> (ControlEcho, Vec<Event>) {
        let d = self.lock();
        (
            ControlEcho::clone(&d.echo),
            d.events.iter().cloned().collect(),
        )
    }

    /// The live changes from index `from` on that are still kept, and the index the next change
    /// will get.
    pub fn events_since(&self, from: u64) -> (Vec<Event>, u64) {
        let d = self.lock();
        let first = d.changes - d.events.len() as u64;
        let skip = from.saturating_sub(first) as usize;
        (d.events.iter().skip(skip).cloned().collect(), d.changes)
    }

    /// The one commit path: copy under the data lock, run `work` on the copy with no lock held
    /// (on the blocking pool when `blocking`), make it durable as `log` says, then commit
    /// everything at once, or nothing if `work` or the write failed; `then` runs after the
    /// commit, still in turn. Mutations are serialized by the step lock. Returns what `work`
    /// returned and the number of samples the commit evicted from the history.
    pub(super) async fn mutate<R, F, T>(
        &self,
        blocking: bool,
        log: Log,
        work: F,
        then: T,
    ) -> Result<(R, u64), SessionError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Draft) -> Result<R, SessionError> + Send + 'static,
        T: FnOnce(&R),
    {
        let _serial = {
            let _waiting = Waiting::new(&self.waiting);
            self.step_lock.lock().await
        };
        if self.is_closed() {
            return Err(SessionError::NotFound(self.id));
        }
        let (mut draft, position) = {
            let d = self.lock();
            let draft = Draft {
                sim: d.sim.clone(),
                control: d.control.clone(),
                echo: d.echo.clone(),
                capacity: self.config.history_capacity,
                samples: VecDeque::new(),
                recorded: 0,
                event: None,
            };
            (draft, d.log)
        };
        let (draft, out) = if blocking {
            tokio::task::spawn_blocking(move || work(&mut draft).map(|r| (draft, r))).await??
        } else {
            let r = work(&mut draft)?;
            (draft, r)
        };
        let position = match &self.journal {
            None => position,
            Some(j) => logged(j.as_ref(), self.id, position, draft.recorded, log).await?,
        };
        let evicted = {
            let mut d = self.lock();
            let before = d.history.evicted();
            d.sim = draft.sim;
            d.control = draft.control;
            d.echo = draft.echo;
            d.log = position;
            d.history.extend_from(draft.samples, draft.recorded);
            if let Some(e) = draft.event {
                if d.events.len() == MAX_EVENTS {
                    d.events.pop_front();
                }
                d.events.push_back(e);
                d.changes += 1;
            }
            d.history.evicted() - before
        };
        if draft.recorded > 0 {
            SIMULATED_STEPS.increment(draft.recorded);
        }
        then(&out);
        self.publish_now();
        Ok((out, evicted))
    }

    /// Log an operation that changes nothing in the simulation (a checkpoint, a run-state
    /// change), with the runner intervals not yet logged.
    pub(super) async fn log_op(&self, op: Op) -> Result<(), SessionError> {
        self.mutate(false, Log::Op(op), |_| Ok(()), |_| {})
            .await
            .map(|_| ())
    }

    /// Advance up to `n` intervals for a runner batch (inline on the async worker when
    /// `inline` and small), stopping after [`BATCH_BUDGET`] of wall time; commits what it did.
    /// Nothing is done once the run of `generation` is over or the server is stopping (checked
    /// in turn with the other mutations, so a pause or the final checkpoint is the last word).
    pub(super) async fn advance(
        self: &Arc<Self>,
        n: u64,
        inline: bool,
        generation: u64,
        goal: f64,
    ) -> Result<Option<BatchCost>, SessionError> {
        let blocking = !inline || n > INLINE_LIMIT;
        let this = self.clone();
        let that = self.clone();
        self.mutate(
            blocking,
            Log::Defer,
            move |d| {
                if this.run_control().generation != generation || *this.shutdown.borrow() {
                    return Ok(None);
                }
                let (t0, dt) = (d.sim.time(), d.sim.method().dt());
                let started = std::time::Instant::now();
                let deadline = started + BATCH_BUDGET;
                // A batch gives way part-way through a long interval to any mutation waiting
                // (a pause, a change, a delete) and to the server stopping: it keeps the
                // intervals before it, and the runner goes on at its next tick.
                let s = this.clone();
                let give_way = Interrupt::new(move || {
                    s.waiting.load(Ordering::Relaxed) > 0
                        || s.abandoning.load(Ordering::Relaxed)
                        || *s.shutdown.borrow()
                });
                let r = d.advance(n, Some((deadline, Budget::Partial)), None, give_way);
                let busy = started.elapsed();
                super::load::record(busy);
                r.map(|_| {
                    let t = d.sim.time();
                    let intervals = ((t - t0) / dt).round().max(0.0) as u64;
                    Some((t, BatchCost { intervals, busy }))
                })
            },
            // The lag is set in the same commit, so the batch is one publication.
            move |r: &Option<(f64, BatchCost)>| {
                if let Some((t, _)) = *r {
                    let mut rc = that.run_control();
                    if rc.generation == generation {
                        rc.info.lag = if goal.is_finite() {
                            (goal - t).max(0.0)
                        } else {
                            0.0
                        };
                    }
                }
            },
        )
        .await
        .map(|(r, _)| r.map(|(_, cost)| cost))
    }

    /// Replace the controller or reference of a live session; stamped as an event. `echo` is
    /// the new value in the caller's form.
    pub async fn change(
        self: &Arc<Self>,
        change: Change,
        echo: Option<serde_json::Value>,
        notes: Vec<String>,
    ) -> Result<Snapshot, SessionError> {
        self.check_free()?;
        // Refused before waiting for the step lock too (a waiting mutation makes a running
        // session give way part-way through an interval, which is then redone): a change that
        // would leave a feedback controller without a reference.
        {
            let d = self.lock();
            let (controller, has_reference) = match &change {
                Change::Controller(c) => (c.clone(), d.control.reference.is_some()),
                Change::Reference(r) => (d.control.controller.clone(), r.is_some()),
            };
            if controller.needs_reference() && !has_reference {
                return Err(SessionError::Conflict(SimError::Loop(
                    crate::sim::LoopError::NeedsReference {
                        controller: controller.name(),
                    },
                )));
            }
        }
        let this = self.clone();
        let op = match change.kind() {
            ChangeKind::Controller => Op::Controller {
                value: echo.clone().unwrap_or_default(),
            },
            ChangeKind::Reference => Op::Reference {
                value: echo.clone(),
            },
        };
        self.mutate(
            false,
            Log::Op(op),
            move |d| d.change(&this.config, change, echo, notes),
            |_| {},
        )
        .await?;
        Ok(self.snapshot())
    }

    /// Advance the session by hand (refused while it runs); commits only on success.
    pub async fn step(self: &Arc<Self>, amount: StepAmount) -> Result<StepOutcome, SessionError> {
        self.step_with(amount, None).await
    }

    /// Refuse a change while an operation steps the session (it holds the step lock for up to
    /// [`MAX_OPERATION_WALL_TIME`]: waiting for it would hold the request as long).
    pub(super) fn check_free(&self) -> Result<(), SessionError> {
        match *self.operation.lock().unwrap_or_else(|e| e.into_inner()) {
            Some(op) => Err(SessionError::Busy(op)),
            None => Ok(()),
        }
    }

    /// The output intervals `amount` stands for, or why it is refused.
    pub fn intervals(&self, amount: StepAmount) -> Result<u64, SessionError> {
        intervals_for(amount, self.time_dt().1)
    }

    /// [`Session::step`] followed by `progress` (an operation): it is updated as the step
    /// goes, published to the session's streams every [`PROGRESS_PERIOD`], and cancels the
    /// step when cancelled; such a step may take [`MAX_OPERATION_WALL_TIME`] instead of
    /// [`MAX_STEP_WALL_TIME`]; stopping the server ends it. Deleting the session ends any step.
    /// Whatever ends it early, the session is unchanged.
    pub async fn step_with(
        self: &Arc<Self>,
        amount: StepAmount,
        progress: Option<Arc<Progress>>,
    ) -> Result<StepOutcome, SessionError> {
        if self.run_info().running {
            return Err(SessionError::Running);
        }
        let n = self.intervals(amount)?;
        let _claim = match &progress {
            None => {
                self.check_free()?;
                None
            }
            Some(p) => Some(Claim::new(self, p.operation)?),
        };
        let this = self.clone();
        let followed = progress.clone();
        let result = self
            .mutate(
                true,
                Log::Op(Op::Step),
                move |d| {
                    // Checked again under the step lock: a run may have started meanwhile.
                    if this.run_info().running {
                        return Err(SessionError::Running);
                    }
                    let budget = if progress.is_some() {
                        MAX_OPERATION_WALL_TIME
                    } else {
                        MAX_STEP_WALL_TIME
                    };
                    let deadline = std::time::Instant::now() + budget;
                    let mut published = std::time::Instant::now();
                    let mut hook = |done: u64, t: f64| -> Result<(), SessionError> {
                        if this.abandoning.load(Ordering::Relaxed) {
                            return Err(SessionError::Cancelled(Cancel::Deleted));
                        }
                        if let Some(p) = &progress {
                            // An operation may outlast the shutdown deadline: it stops (a hand
                            // step, bounded by its wall-time budget, finishes as in-flight
                            // requests do).
                            if *this.shutdown.borrow() {
                                return Err(SessionError::Cancelled(Cancel::Stopping));
                            }
                            p.update(done, t);
                            if p.is_cancelled() {
                                return Err(SessionError::Cancelled(Cancel::Asked));
                            }
                            if published.elapsed() >= PROGRESS_PERIOD {
                                this.progress.send_replace(Some(p.report(false)));
                                p.take_turn();
                                published = std::time::Instant::now();
                            }
                        }
                        Ok(())
                    };
                    // The same limits part-way through one long interval.
                    let (s, p) = (this.clone(), progress.clone());
                    let stop = Interrupt::new(move || {
                        std::time::Instant::now() > deadline
                            || s.abandoning.load(Ordering::Relaxed)
                            || p.as_ref()
                                .is_some_and(|p| *s.shutdown.borrow() || p.is_cancelled())
                    });
                    d.advance(
                        n,
                        Some((deadline, Budget::Refuse(budget.as_secs()))),
                        Some(&mut hook),
                        stop,
                    )
                },
                |_| {},
            )
            .await;
        if let Some(p) = &followed {
            if result.is_ok() {
                p.update(n, self.time_dt().0);
            }
            self.progress.send_replace(Some(p.report(true)));
        }
        let (work, evicted) = result?;
        Ok(StepOutcome {
            snapshot: self.snapshot(),
            intervals: n,
            evicted,
            work,
        })
    }
}

/// Counts a mutation waiting for the step lock while it lives (a dropped request too).
struct Waiting<'a>(&'a AtomicUsize);

impl<'a> Waiting<'a> {
    fn new(count: &'a AtomicUsize) -> Self {
        count.fetch_add(1, Ordering::Relaxed);
        Self(count)
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// A session claimed by an operation until this is dropped.
struct Claim<'a>(&'a Session);

impl<'a> Claim<'a> {
    fn new(session: &'a Session, operation: Uuid) -> Result<Self, SessionError> {
        let mut slot = session.operation.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(other) = *slot {
            return Err(SessionError::Busy(other));
        }
        *slot = Some(operation);
        Ok(Self(session))
    }
}

impl Drop for Claim<'_> {
    fn drop(&mut self) {
        *self.0.operation.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }
}

/// Make a mutation durable as `log` says; where the log stands after it.
async fn logged(
    journal: &dyn Journal,
    id: Uuid,
    position: LogPosition,
    advanced: u64,
    log: Log,
) -> Result<LogPosition, SessionError> {
    let advance = position.unlogged + advanced;
    let op = match log {
        Log::Defer => {
            return Ok(LogPosition {
                unlogged: advance,
                ..position
            });
        }
        Log::Op(op) => op,
    };
    let advance_only = op.advance_only();
    if advance_only && advance == 0 {
        return Ok(position);
    }
    let entry = if advance_only && position.last_advance_only {
        Entry::Extend {
            id,
            seq: position.next_seq - 1,
            advance,
        }
    } else {
        Entry::Append {
            id,
            seq: position.next_seq,
            record: Record { advance, op },
        }
    };
    let appended = matches!(entry, Entry::Append { .. });
    journal.write(entry).await?;
    Ok(LogPosition {
        next_seq: position.next_seq + u64::from(appended),
        unlogged: 0,
        last_advance_only: advance_only,
    })
}

/// Rebuild a session's data from its log (no journal writes: it is already durable). Returns
/// the run state the log ends in.
pub(super) fn replay(
    session: &mut Session,
    steps: impl IntoIterator<Item = Replay>,
) -> Result<RunInfo, SessionError> {
    let mut info = RunInfo::default();
    let config = session.config.clone();
    let data = session.data.get_mut().unwrap_or_else(|e| e.into_inner());
    for step in steps {
        let mut draft = Draft {
            sim: data.sim.clone(),
            control: data.control.clone(),
            echo: data.echo.clone(),
            capacity: config.history_capacity,
            samples: VecDeque::new(),
            recorded: 0,
            event: None,
        };
        match step {
            Replay::Advance(n) => {
                draft.advance_limited(n, None, false, None)?;
            }
            Replay::Change(change, echo, notes) => {
                draft.change(&config, change, echo, notes)?;
            }
            Replay::Run(rate, until) => {
                info = RunInfo {
                    running: true,
                    rate: Some(rate),
                    until,
                    lag: 0.0,
                    stopped: None,
                };
            }
            Replay::Pause => info.running = false,
            Replay::Stopped(reason) => {
                info.running = false;
                info.stopped = Some(reason);
            }
        }
        data.sim = draft.sim;
        data.control = draft.control;
        data.echo = draft.echo;
        data.history.extend_from(draft.samples, draft.recorded);
        if let Some(e) = draft.event {
            if data.events.len() == MAX_EVENTS {
                data.events.pop_front();
            }
            data.events.push_back(e);
            data.changes += 1;
        }
    }
    Ok(info)
}

fn intervals_for(amount: StepAmount, dt: f64) -> Result<u64, SessionError> {
    let n = match amount {
        StepAmount::Steps(n) => n,
        StepAmount::Duration(d) => {
            if !d.is_finite() || d <= 0.0 {
                return Err(RequestError::Duration(d).into());
            }
            let k = d / dt;
            if k > MAX_STEPS_PER_REQUEST as f64 {
                return Err(WorkLimit::Steps {
                    requested: k.ceil(),
                    max: MAX_STEPS_PER_REQUEST,
                }
                .into());
            }
            (k * (1.0 - 1e-9)).ceil().max(1.0) as u64
        }
    };
    if n == 0 {
        return Err(RequestError::ZeroSteps.into());
    }
    if n > MAX_STEPS_PER_REQUEST {
        return Err(WorkLimit::Steps {
            requested: n as f64,
            max: MAX_STEPS_PER_REQUEST,
        }
        .into());
    }
    Ok(n)
}

impl Session {
    /// Subscribe to the session's published states.
    pub fn subscribe(&self) -> tokio::sync::watch::Receiver<std::sync::Arc<Published>> {
        self.updates.subscribe()
    }

    /// Resolves when the session is deleted.
    pub fn closed_signal(&self) -> tokio::sync::watch::Receiver<bool> {
        self.closed.subscribe()
    }

    /// Follow the progress of the session's long steps (operations).
    pub fn progress_signal(&self) -> tokio::sync::watch::Receiver<Option<ProgressReport>> {
        self.progress.subscribe()
    }

    /// True once deleted.
    pub fn is_closed(&self) -> bool {
        *self.closed.borrow()
    }

    /// Publish the current state now.
    pub(super) fn publish_now(&self) {
        let run = self.run_info();
        let d = self.lock();
        let current = self.updates.borrow().version;
        let next = Published::of(current + 1, &d.sim, &d.history, &run, d.changes);
        // A publication that shows nothing new (a checkpoint, a no-op pause) is not one: a
        // version then always means a state a stream has not seen, and a skipped version a
        // state a slow reader missed.
        let unchanged = {
            let now = self.updates.borrow();
            Published {
                version: now.version,
                ..next.clone()
            } == **now
        };
        if !unchanged {
            self.updates.send_replace(std::sync::Arc::new(next));
        }
    }
}
