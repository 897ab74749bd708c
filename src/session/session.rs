//! One session: its immutable config, its data behind a short-held lock, and the one commit
//! path every mutation goes through ([`Session::mutate`]).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use uuid::Uuid;

use super::config::{
    Change, ChangeKind, Control, ControlEcho, Event, MAX_EVENTS, MAX_INTERNAL_STEPS_PER_REQUEST,
    MAX_STEP_WALL_TIME, MAX_STEPS_PER_REQUEST, SessionConfig,
};
use super::error::{RequestError, SessionError, WorkLimit};
use super::history::History;
use super::publish::Published;
use super::run::{BATCH_BUDGET, RunControl, RunInfo};
use crate::sim::{Sample, SimError, Simulation, StepStats};

/// Largest |rate| a session may reach, rad/s: beyond it the kinetic energy a(phi) qdot^2
/// (a up to 1e6 kg m^2) would no longer be a finite f64, so a step that gets there fails.
const MAX_RATE: f64 = 1e150;

/// Batches up to this many intervals run inline on the async worker; larger ones on the
/// blocking pool.
const INLINE_LIMIT: u64 = 2_000;

/// The mutable data of a session.
#[derive(Debug)]
pub(super) struct SessionData {
    /// The simulation at the current time.
    pub(super) sim: Simulation,
    /// Recorded samples.
    pub(super) history: History,
    /// The current control configuration (core values).
    pub(super) control: Control,
    /// Its echo in the caller's form.
    pub(super) echo: ControlEcho,
    /// Live changes, oldest first.
    pub(super) events: VecDeque<Event>,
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
    pub(super) run: Mutex<RunControl>,
    pub(super) updates: tokio::sync::watch::Sender<Arc<Published>>,
    pub(super) closed: tokio::sync::watch::Sender<bool>,
    pub(super) shutdown: tokio::sync::watch::Receiver<bool>,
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
    /// Fail the whole batch.
    Refuse,
}

/// A private copy of what a mutation may change; committed whole or not at all.
#[derive(Debug)]
struct Draft {
    sim: Simulation,
    control: Control,
    echo: ControlEcho,
    capacity: usize,
    /// The last `capacity` new samples, and how many were recorded in all.
    samples: VecDeque<Sample>,
    recorded: u64,
    event: Option<Event>,
}

impl Draft {
    /// Advance `n` output intervals, keeping the last `capacity` samples. A `deadline`
    /// (checked every 16 intervals) ends the batch early: `Partial` keeps what was done (runner
    /// batches), `Refuse` fails the whole request (hand steps).
    fn advance(
        &mut self,
        n: u64,
        deadline: Option<(std::time::Instant, Budget)>,
    ) -> Result<StepStats, SessionError> {
        let before = self.sim.stats();
        self.samples
            .reserve(self.capacity.min(n as usize).min(1 << 16));
        // The clock is read every 16 intervals, or sooner when the adaptive method has taken
        // many internal steps since the last reading (one interval can hold many).
        let mut internal = before.steps + before.rejected;
        let mut internal_at_check = internal;
        for i in 0..n {
            if let Some((d, budget)) = deadline
                && (i % 16 == 15 || internal - internal_at_check > 1024)
            {
                internal_at_check = internal;
                if std::time::Instant::now() > d {
                    match budget {
                        Budget::Partial => break,
                        Budget::Refuse => {
                            return Err(WorkLimit::WallTime {
                                seconds: MAX_STEP_WALL_TIME.as_secs(),
                                t: self.sim.time(),
                            }
                            .into());
                        }
                    }
                }
            }
            let s = self.sim.step().map_err(SessionError::Sim)?;
            if s.state.theta_dot.abs() > MAX_RATE || s.state.phi_dot.abs() > MAX_RATE {
                return Err(SessionError::Overflow { t: s.t });
            }
            let now = self.sim.stats();
            internal = now.steps + now.rejected;
            if internal - before.steps - before.rejected > MAX_INTERNAL_STEPS_PER_REQUEST {
                return Err(WorkLimit::InternalSteps {
                    max: MAX_INTERNAL_STEPS_PER_REQUEST,
                    t: s.t,
                }
                .into());
            }
            if self.samples.len() == self.capacity {
                self.samples.pop_front();
            }
            self.samples.push_back(s);
            self.recorded += 1;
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
            ChangeKind::Controller => self.echo.controller = echo.clone().unwrap_or_default(),
            ChangeKind::Reference => self.echo.reference = echo.clone(),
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
        config: SessionConfig,
        sim: Simulation,
        warnings: Vec<String>,
        shutdown: tokio::sync::watch::Receiver<bool>,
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
            echo: config.echo.clone(),
            events: VecDeque::new(),
        };
        Self {
            id: Uuid::new_v4(),
            config,
            warnings,
            data: Mutex::new(data),
            step_lock: tokio::sync::Mutex::new(()),
            run: Mutex::new(RunControl::default()),
            updates: tokio::sync::watch::Sender::new(Arc::new(Published::placeholder())),
            closed: tokio::sync::watch::Sender::new(false),
            shutdown,
        }
    }

    pub(super) fn lock(&self) -> MutexGuard<'_, SessionData> {
        // A panic while holding the lock cannot leave the data half-written (commits are
        // single assignments), so a poisoned lock is still safe to use.
        self.data.lock().unwrap_or_else(|e| e.into_inner())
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

    /// The current control configuration in the caller's form, and the live changes so far.
    pub fn control_echo(&self) -> (ControlEcho, Vec<Event>) {
        let d = self.lock();
        (d.echo.clone(), d.events.iter().cloned().collect())
    }

    /// The one commit path: copy under the data lock, run `work` on the copy with no lock held
    /// (on the blocking pool when `blocking`), then commit everything at once, or nothing if
    /// `work` failed. Mutations are serialized by the step lock. Returns what `work` returned
    /// and the number of samples the commit evicted from the history.
    async fn mutate<R, F>(&self, blocking: bool, work: F) -> Result<(R, u64), SessionError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Draft) -> Result<R, SessionError> + Send + 'static,
    {
        let _serial = self.step_lock.lock().await;
        let mut draft = {
            let d = self.lock();
            Draft {
                sim: d.sim.clone(),
                control: d.control.clone(),
                echo: d.echo.clone(),
                capacity: self.config.history_capacity,
                samples: VecDeque::new(),
                recorded: 0,
                event: None,
            }
        };
        let (draft, out) = if blocking {
            tokio::task::spawn_blocking(move || work(&mut draft).map(|r| (draft, r))).await??
        } else {
            let r = work(&mut draft)?;
            (draft, r)
        };
        let evicted = {
            let mut d = self.lock();
            let before = d.history.evicted();
            d.sim = draft.sim;
            d.control = draft.control;
            d.echo = draft.echo;
            d.history.extend_from(draft.samples, draft.recorded);
            if let Some(e) = draft.event {
                if d.events.len() == MAX_EVENTS {
                    d.events.pop_front();
                }
                d.events.push_back(e);
            }
            d.history.evicted() - before
        };
        self.publish_now();
        Ok((out, evicted))
    }

    /// Advance up to `n` intervals for a runner batch (inline on the async worker when
    /// `inline` and small), stopping after [`BATCH_BUDGET`] of wall time; commits what it did.
    pub(super) async fn advance(&self, n: u64, inline: bool) -> Result<(), SessionError> {
        let blocking = !inline || n > INLINE_LIMIT;
        self.mutate(blocking, move |d| {
            let deadline = std::time::Instant::now() + BATCH_BUDGET;
            d.advance(n, Some((deadline, Budget::Partial))).map(|_| ())
        })
        .await
        .map(|_| ())
    }

    /// Replace the controller or reference of a live session; stamped as an event. `echo` is
    /// the new value in the caller's form.
    pub async fn change(
        self: &Arc<Self>,
        change: Change,
        echo: Option<serde_json::Value>,
        notes: Vec<String>,
    ) -> Result<Snapshot, SessionError> {
        let this = self.clone();
        self.mutate(false, move |d| d.change(&this.config, change, echo, notes))
            .await?;
        Ok(self.snapshot())
    }

    /// Advance the session by hand (refused while it runs); commits only on success.
    pub async fn step(self: &Arc<Self>, amount: StepAmount) -> Result<StepOutcome, SessionError> {
        if self.run_info().running {
            return Err(SessionError::Running);
        }
        let n = intervals_for(amount, self.time_dt().1)?;
        let this = self.clone();
        let (work, evicted) = self
            .mutate(true, move |d| {
                // Checked again under the step lock: a run may have started meanwhile.
                if this.run_info().running {
                    return Err(SessionError::Running);
                }
                let deadline = std::time::Instant::now() + MAX_STEP_WALL_TIME;
                d.advance(n, Some((deadline, Budget::Refuse)))
            })
            .await?;
        Ok(StepOutcome {
            snapshot: self.snapshot(),
            intervals: n,
            evicted,
            work,
        })
    }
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

    /// True once deleted.
    pub fn is_closed(&self) -> bool {
        *self.closed.borrow()
    }

    /// Publish the current state now.
    pub(super) fn publish_now(&self) {
        let run = self.run_info();
        let d = self.lock();
        let version = self.updates.borrow().version + 1;
        self.updates.send_replace(std::sync::Arc::new(Published::of(
            version, &d.sim, &d.history, &run,
        )));
    }
}
