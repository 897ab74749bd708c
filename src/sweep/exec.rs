//! Running a sweep's runs: one closed loop per run, its figures accumulated as it goes.
//!
//! A run depends only on the plan and its index, so any partition of the runs (threads, shards,
//! processes, the service) gives the same bits.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};

use rayon::prelude::*;

use super::metrics::{Accumulator, Metrics};
use crate::analysis::{AnalysisOptions, EquilibriumKind, controller_equilibria};
use crate::control::RefSample;
use crate::ode::OdeError;
use crate::session::SessionConfig;
use crate::sim::SimError;
use crate::torus::shortest_diff;

/// A run whose speed exceeds this (rad/s) has diverged.
pub const DIVERGED_SPEED: f64 = 1e6;

/// What a run is made of.
#[derive(Debug, Clone)]
pub struct RunSetup {
    /// The session configuration of this run.
    pub config: SessionConfig,
    /// The values of the sweep's axes for this run, in axis order.
    pub axes: Vec<f64>,
}

/// Why a run's configuration is invalid, with what is known of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupError {
    /// Its axis values.
    pub axes: Vec<f64>,
    /// Its seed.
    pub seed: u64,
    /// What is wrong.
    pub message: String,
}

/// Builds run `i`'s setup (or says why that run's configuration is invalid).
pub type SetupFn = dyn Fn(u64) -> Result<RunSetup, SetupError> + Send + Sync;

/// Most equilibria analyses one worker keeps (a sweep over the controller or the reference
/// has one per value; product order changes them rarely).
const CACHED_ANALYSES: usize = 64;

/// Everything needed to compute any run of a sweep.
#[derive(Clone)]
pub struct Plan {
    /// Number of runs.
    pub runs: u64,
    /// Simulated time of each run, s.
    pub duration: f64,
    /// Relative settling band.
    pub band: f64,
    /// A run at rest within this distance (rad, and speed in rad/s) of an equilibrium of the
    /// controller's potential converged to it.
    pub equilibrium_tolerance: f64,
    /// Column names of the axes.
    pub axis_names: Vec<String>,
    /// Identifies the sweep (hex SHA-256 of its normalized spec).
    pub spec_sha256: String,
    /// Output intervals of the longest run (at the smallest dt any run has).
    pub steps_per_run: f64,
    setup: Arc<SetupFn>,
}

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan")
            .field("runs", &self.runs)
            .field("duration", &self.duration)
            .field("axis_names", &self.axis_names)
            .finish_non_exhaustive()
    }
}

impl Plan {
    /// A plan of `runs` runs of `duration` s, built by `setup` (one argument per field: the
    /// wire layer is the only caller).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        runs: u64,
        duration: f64,
        band: f64,
        equilibrium_tolerance: f64,
        axis_names: Vec<String>,
        spec_sha256: String,
        steps_per_run: f64,
        setup: Arc<SetupFn>,
    ) -> Self {
        Self {
            runs,
            duration,
            band,
            equilibrium_tolerance,
            axis_names,
            spec_sha256,
            steps_per_run,
            setup,
        }
    }

    /// Run `i`'s setup.
    pub fn setup(&self, i: u64) -> Result<RunSetup, SetupError> {
        (self.setup)(i)
    }

    /// Output intervals of all runs together, at most (the figure quotas are checked against).
    pub fn total_steps(&self) -> f64 {
        self.runs as f64 * self.steps_per_run
    }

    /// The runs of shard `index` of `count`: a contiguous range, the same for a given count
    /// whoever computes it.
    pub fn shard(&self, index: u64, count: u64) -> std::ops::Range<u64> {
        shard_range(self.runs, index, count)
    }
}

/// Runs `floor(runs index / count)..floor(runs (index + 1) / count)`: shard `index` of `count`
/// (the one partition the command line, the merge and the service use).
pub fn shard_range(runs: u64, index: u64, count: u64) -> std::ops::Range<u64> {
    let bound = |k: u64| ((runs as u128 * k as u128) / count as u128) as u64;
    bound(index)..bound(index + 1)
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// It reached the duration.
    Ok,
    /// The state became non-finite or faster than [`DIVERGED_SPEED`].
    Diverged,
    /// The adaptive integrator's work limit (or step-size floor) stopped it.
    WorkLimit,
    /// Its configuration was invalid or the controller refused to evaluate.
    Failed,
}

impl Status {
    /// The name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
            Status::WorkLimit => "work_limit",
            Status::Failed => "failed",
        }
    }
}

/// The equilibrium a run converged to: its index in the equilibria analysis of the run's
/// controller and reference (the list `/v1/analysis/equilibria` gives), and its kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reached {
    /// Index in the analysis' `equilibria`.
    pub index: i32,
    /// Its stability.
    pub kind: EquilibriumKind,
}

/// One row of a sweep's results.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run index.
    pub run: u64,
    /// The seed of the run's random streams.
    pub seed: u64,
    /// Axis values (NaN when the setup failed before they were known).
    pub axes: Vec<f64>,
    /// How it ended.
    pub status: Status,
    /// Its figures (to where it stopped).
    pub metrics: Metrics,
    /// The equilibrium reached, when the controller has a potential and the reference is a
    /// fixed point.
    pub equilibrium: Option<Reached>,
    /// Why it failed, diverged or stopped.
    pub message: Option<String>,
}

/// Equilibria already computed by one worker, by controller and reference.
#[derive(Debug, Default)]
pub struct Cache {
    equilibria: HashMap<String, Option<Vec<Known>>>,
}

/// An equilibrium's configuration and kind.
type Known = ([f64; 2], EquilibriumKind);

/// Compute run `i`.
pub fn run_one(plan: &Plan, i: u64, cache: &mut Cache) -> RunRecord {
    run_unless(plan, i, cache, &AtomicBool::new(false)).expect("never cancelled")
}

/// Compute run `i` unless `cancel` is set before it ends (looked at every 1,024 steps).
pub fn run_unless(
    plan: &Plan,
    i: u64,
    cache: &mut Cache,
    cancel: &AtomicBool,
) -> Option<RunRecord> {
    match begin(plan, i) {
        Err(done) => Some(*done),
        Ok(run) => match resume(plan, run, cache, || cancel.load(Relaxed)) {
            Outcome::Done(r) => Some(*r),
            Outcome::Paused(_) => None,
        },
    }
}

/// A run begun and not finished: it resumes where it stopped, to the same bits.
pub struct Running {
    setup: RunSetup,
    sim: crate::sim::Simulation,
    acc: Accumulator,
    record: RunRecord,
    done: u64,
    steps: u64,
    last_ref: Option<[f64; 4]>,
}

impl std::fmt::Debug for Running {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Running")
            .field("run", &self.record.run)
            .field("done", &self.done)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

/// Where a run stands after [`resume`].
#[derive(Debug)]
pub enum Outcome {
    /// Finished: its row.
    Done(Box<RunRecord>),
    /// Stopped on request, to be resumed.
    Paused(Box<Running>),
}

/// Set run `i` up at t = 0 (a run whose setup fails is finished at once: `Err` with its row).
pub fn begin(plan: &Plan, i: u64) -> Result<Box<Running>, Box<RunRecord>> {
    let setup = plan.setup(i).map_err(|e| {
        Box::new(RunRecord {
            run: i,
            seed: e.seed,
            axes: e.axes,
            status: Status::Failed,
            metrics: Metrics::default(),
            equilibrium: None,
            message: Some(e.message),
        })
    })?;
    let config = &setup.config;
    let mut record = RunRecord {
        run: i,
        seed: config.seed,
        axes: setup.axes.clone(),
        status: Status::Ok,
        metrics: Metrics::default(),
        equilibrium: None,
        message: None,
    };
    let sim = match config
        .control
        .simulation(config.inertia, config.method, 0.0, config.initial)
    {
        Ok(s) => s,
        Err(e) => {
            record.status = Status::Failed;
            record.message = Some(e.to_string());
            return Err(Box::new(record));
        }
    };
    let limit = config.control.plant.torque_limit.map(|l| l.limit());
    let mut acc = Accumulator::new(config.inertia, plan.band, limit);
    let r0 = sim.control_report().and_then(|r| r.reference).map(|r| r.q);
    acc.push(0.0, sim.state(), sim.current_torque(), r0);
    let steps = (plan.duration / config.method.dt() - 1e-9).ceil().max(0.0) as u64;
    Ok(Box::new(Running {
        setup,
        sim,
        acc,
        record,
        done: 0,
        steps,
        last_ref: None,
    }))
}

/// Go on with a run until it ends, or until `stop()` (asked every 1,024 steps) says so.
pub fn resume(
    plan: &Plan,
    mut run: Box<Running>,
    cache: &mut Cache,
    stop: impl Fn() -> bool,
) -> Outcome {
    let r = &mut *run;
    if r.done % 1024 == 1023 && r.done < r.steps && stop() {
        return Outcome::Paused(run);
    }
    let mut paused = false;
    let (acc, last_ref, record, done, steps) = (
        &mut r.acc,
        &mut r.last_ref,
        &mut r.record,
        &mut r.done,
        r.steps,
    );
    let ran = r.sim.steps(steps - *done, |s, _| {
        *done += 1;
        let rs = s.control.and_then(|c| c.reference);
        *last_ref = rs;
        acc.push(s.t, &s.state, s.torque, rs.map(|x| [x[0], x[1]]));
        let st = s.state;
        if st.theta_dot.abs().max(st.phi_dot.abs()) > DIVERGED_SPEED {
            record.status = Status::Diverged;
            record.message = Some(format!(
                "speed above {DIVERGED_SPEED:e} rad/s at t = {}",
                s.t
            ));
            return Ok(false);
        }
        // Asked before every 1,024th step, i.e. after the one before it.
        if *done % 1024 == 1023 && *done < steps && stop() {
            paused = true;
            return Ok(false);
        }
        Ok::<_, SimError>(true)
    });
    if let Err(e) = ran {
        // The failed step counts as done (it is not retried).
        r.done += 1;
        r.record.status = match &e {
            SimError::Ode(OdeError::NonFinite { .. }) => Status::Diverged,
            SimError::Ode(OdeError::WorkLimit { .. })
            | SimError::Ode(OdeError::StepSizeUnderflow { .. }) => Status::WorkLimit,
            _ => Status::Failed,
        };
        r.record.message = Some(e.to_string());
    } else if paused {
        return Outcome::Paused(run);
    }
    let Running {
        setup,
        acc,
        mut record,
        last_ref,
        ..
    } = *run;
    record.metrics = acc.finish();
    if record.status == Status::Ok
        && let Some(r) = last_ref
        && r[2] == 0.0
        && r[3] == 0.0
    {
        record.equilibrium = reached(plan, &setup, [r[0], r[1]], &record.metrics, cache);
    }
    Outcome::Done(Box::new(record))
}

/// The equilibrium a run ended at, if it is at rest on one.
fn reached(
    plan: &Plan,
    setup: &RunSetup,
    r: [f64; 2],
    m: &Metrics,
    cache: &mut Cache,
) -> Option<Reached> {
    let tol = plan.equilibrium_tolerance;
    let [theta, phi, theta_dot, phi_dot] = m.final_state;
    if theta_dot.abs().max(phi_dot.abs()) > tol {
        return None;
    }
    let controller = &setup.config.control.controller;
    if !controller.has_smooth_potential() {
        return None;
    }
    let key = format!(
        "{}|{:x}|{:x}",
        setup.config.echo.controller,
        r[0].to_bits(),
        r[1].to_bits()
    );
    if cache.equilibria.len() >= CACHED_ANALYSES && !cache.equilibria.contains_key(&key) {
        cache.equilibria.clear();
    }
    let list = cache.equilibria.entry(key).or_insert_with(|| {
        let rs = RefSample {
            q: r,
            qdot: [0.0; 2],
            qddot: [0.0; 2],
        };
        controller_equilibria(&**controller, &rs, &AnalysisOptions::default())
            .ok()
            .map(|rep| rep.equilibria.iter().map(|e| (e.q, e.kind)).collect())
    });
    let list = list.as_ref()?;
    list.iter()
        .enumerate()
        .find(|(_, (q, _))| {
            shortest_diff(theta, q[0])
                .abs()
                .max(shortest_diff(phi, q[1]).abs())
                <= tol
        })
        .map(|(i, (_, kind))| Reached {
            index: i as i32,
            kind: *kind,
        })
}

/// Runs `range` on `threads` threads (0: one per core), in run order. Stops early (returning
/// the runs done, still in order) when `cancel` is set; adds each finished run to `done`.
pub fn run_parallel(
    plan: &Plan,
    range: std::ops::Range<u64>,
    threads: usize,
    cancel: &AtomicBool,
    done: &AtomicU64,
) -> Result<Vec<RunRecord>, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("sweep-{i}"))
        .build()
        .map_err(|e| e.to_string())?;
    let rows: Vec<Option<RunRecord>> = pool.install(|| {
        range
            .into_par_iter()
            .map_init(Cache::default, |cache, i| {
                if cancel.load(Relaxed) {
                    return None;
                }
                let r = run_one(plan, i, cache);
                done.fetch_add(1, Relaxed);
                Some(r)
            })
            .collect()
    });
    Ok(rows.into_iter().flatten().collect())
}
