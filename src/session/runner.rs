//! Real-time runs: a session advancing on its own task at `rate` times the wall clock, or as
//! fast as possible ("max"), until paused, deleted, `until` is reached, or the server stops.
//!
//! The runner wakes every [`RUN_TICK`]; at each tick it computes the simulated time the wall clock
//! asks for and advances to it. Small batches run inline on the async worker (well under a
//! millisecond); `max` runs and large catch-up batches run in chunks on the blocking pool, so a
//! fast session never starves the others or the HTTP server. If the simulation cannot keep up,
//! the shortfall is reported as `lag` (simulated seconds behind wall clock x rate).

use std::sync::Arc;
use std::time::Instant;

use super::error::{RequestError, SessionError};
use super::journal::{CHECKPOINT_INTERVAL, Op};
use super::run::{CHUNK_STEPS, INLINE_BUDGET, MAX_RATE, MIN_RATE, RUN_TICK, RunInfo, RunRate};
use super::session::{BatchCost, Log, Session};

/// A runner's estimate of its session's computing time per interval, s: a moving average over
/// its batches (the weight of the newest, [`Cost::WEIGHT`], smooths a batch interrupted by the
/// scheduler). Unknown before the first batch: predicted as free, so a first small batch runs
/// inline (a large one goes to the blocking pool by its size anyway).
#[derive(Debug, Default, Clone, Copy)]
struct Cost(Option<f64>);

impl Cost {
    const WEIGHT: f64 = 0.25;

    fn predict(&self, n: u64) -> f64 {
        self.0.unwrap_or(0.0) * n as f64
    }

    fn note(&mut self, batch: BatchCost) {
        if batch.intervals == 0 {
            // Interrupted inside its first interval (it gave way to a waiting mutation): one
            // interval costs at least that much, so it is not predicted free and run inline.
            if !batch.busy.is_zero() {
                let c = batch.busy.as_secs_f64();
                self.0 = Some(self.0.map_or(c, |p| p.max(c)));
            }
            return;
        }
        let c = batch.busy.as_secs_f64() / batch.intervals as f64;
        self.0 = Some(match self.0 {
            None => c,
            Some(p) => p + Self::WEIGHT * (c - p),
        });
    }
}

async fn signalled(rx: &mut tokio::sync::watch::Receiver<bool>) {
    if rx.wait_for(|v| *v).await.is_err() {
        std::future::pending::<()>().await;
    }
}

fn rate_op(rate: RunRate, until: Option<f64>) -> Op {
    Op::Run {
        rate: match rate {
            RunRate::Realtime(r) => Some(r),
            RunRate::Max => None,
        },
        until,
    }
}

/// A run's `until` must lie after the session's time `t`.
fn check_until(t: f64, until: Option<f64>) -> Result<(), SessionError> {
    match until {
        Some(u) if !(u.is_finite() && u > t) => Err(RequestError::Until { t, until: u }.into()),
        _ => Ok(()),
    }
}

impl Session {
    /// Start (or re-rate) a run, durably. Errors when `rate` or `until` is invalid.
    pub async fn run(
        self: &Arc<Self>,
        rate: RunRate,
        until: Option<f64>,
    ) -> Result<(), SessionError> {
        if let RunRate::Realtime(r) = rate
            && !(r.is_finite() && (MIN_RATE..=MAX_RATE).contains(&r))
        {
            return Err(RequestError::Rate(r).into());
        }
        if rate == RunRate::Max && until.is_none() {
            return Err(RequestError::MaxNeedsUntil.into());
        }
        // Checked again in turn below; here so that a run refused anyway does not make a running
        // session give way part-way through an interval (time only moves forward).
        check_until(self.time_dt().0, until)?;
        self.check_free()?;
        let this = self.clone();
        let mut generation = 0;
        self.mutate(
            false,
            Log::Op(rate_op(rate, until)),
            move |d| {
                // Checked in turn: the time cannot move between the check and the run start.
                check_until(d.sim.time(), until)
            },
            |_| generation = this.start_running(rate, until),
        )
        .await?;
        self.spawn_runner(generation);
        Ok(())
    }

    /// Set the run state of a new run; its generation.
    fn start_running(&self, rate: RunRate, until: Option<f64>) -> u64 {
        let t = self.time_dt().0;
        let mut rc = self.run_control();
        rc.generation += 1;
        rc.info = RunInfo {
            running: true,
            rate: Some(rate),
            until,
            lag: 0.0,
            stopped: None,
        };
        rc.wall0 = Instant::now();
        rc.sim0 = t;
        rc.generation
    }

    fn spawn_runner(self: &Arc<Self>, generation: u64) {
        self.publish_now();
        let session = self.clone();
        let shutdown = self.shutdown.clone();
        tokio::spawn(async move { session.runner(generation, shutdown).await });
    }

    /// Start the runner of a restored session whose log ends running (from where the log
    /// ends, at its rate from now).
    pub(super) fn resume(self: &Arc<Self>) {
        let info = self.run_info();
        if let (true, Some(rate)) = (info.running, info.rate) {
            let generation = self.start_running(rate, info.until);
            self.spawn_runner(generation);
        }
    }

    /// Stop a run, durably (a no-op when it is not running).
    pub async fn pause(self: &Arc<Self>) -> Result<(), SessionError> {
        if !self.run_info().running {
            return Ok(());
        }
        let this = self.clone();
        self.mutate(
            false,
            Log::Op(Op::Pause),
            |_| Ok(()),
            |_| this.stop_running(),
        )
        .await?;
        Ok(())
    }

    /// End the current run in memory.
    pub(super) fn stop_running(&self) {
        {
            let mut rc = self.run_control();
            rc.generation += 1;
            rc.info.running = false;
            rc.info.lag = 0.0;
        }
        self.publish_now();
    }

    /// Log the intervals runner batches committed since the last record.
    pub(super) async fn checkpoint(&self) -> Result<(), SessionError> {
        self.log_op(Op::Checkpoint).await
    }

    /// The current run state.
    pub fn run_info(&self) -> RunInfo {
        self.run_control().info.clone()
    }

    /// The run of `generation` stopped by itself: logged (with its last intervals), then
    /// visible.
    async fn stop_with(&self, generation: u64, reason: String) {
        if self.run_control().generation != generation {
            return;
        }
        let stop = || {
            let mut rc = self.run_control();
            if rc.generation == generation {
                rc.info.running = false;
                rc.info.stopped = Some(reason.clone());
            }
        };
        let logged = self
            .mutate(
                false,
                Log::Op(Op::Stopped {
                    reason: reason.clone(),
                }),
                |_| Ok(()),
                |_| stop(),
            )
            .await;
        if let Err(e) = logged {
            // Still stop; the log ends running, so a restart would run it again from its last
            // record (the promise covers acknowledged mutations, and this was none).
            tracing::warn!(session = %self.id, "cannot log the end of a run: {e}");
            stop();
        }
        self.publish_now();
    }

    async fn runner(
        self: Arc<Self>,
        generation: u64,
        mut shutdown: tokio::sync::watch::Receiver<bool>,
    ) {
        let mut tick = tokio::time::interval(RUN_TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut closed = self.closed.subscribe();
        let deleted = signalled(&mut closed);
        let stopping = signalled(&mut shutdown);
        tokio::pin!(deleted, stopping);
        // A batch runs inline on the async worker when its predicted computing time is within
        // INLINE_BUDGET, else on the blocking pool; the prediction is the session's recent
        // computing time per interval, measured inside its batches (a wall-clock measure around
        // the await would count the wait for a busy worker, and on a loaded machine would send
        // cheap sessions to the blocking pool, which costs a thread hand-off per tick).
        let mut per_interval = Cost::default();
        let mut checkpointed = Instant::now();
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = &mut deleted => return,
                _ = &mut stopping => return,
            }
            let (rate, until, wall0, sim0) = {
                let rc = self.run_control();
                if rc.generation != generation || !rc.info.running {
                    return;
                }
                (rc.info.rate, rc.info.until, rc.wall0, rc.sim0)
            };
            let (t, dt) = self.time_dt();
            let target = match rate {
                Some(RunRate::Realtime(r)) => sim0 + wall0.elapsed().as_secs_f64() * r,
                _ => f64::INFINITY,
            };
            let goal = until.map_or(target, |u| target.min(u));
            let wanted = ((goal - t) / dt + 1e-9).floor();
            let n = if wanted.is_finite() {
                wanted.max(0.0) as u64
            } else {
                CHUNK_STEPS
            };
            let n = if rate == Some(RunRate::Max) {
                n.min(CHUNK_STEPS)
            } else {
                n
            };
            if n > 0 {
                // Catch-up is bounded per tick so one session cannot hog the runtime.
                let n = n.min(4 * CHUNK_STEPS);
                let inline = per_interval.predict(n) <= INLINE_BUDGET.as_secs_f64();
                match self.advance(n, inline, generation, goal).await {
                    Ok(Some(cost)) => per_interval.note(cost),
                    Ok(None) => {}
                    Err(e) => {
                        self.stop_with(generation, format!("simulation failed: {e}"))
                            .await;
                        return;
                    }
                }
            }
            let t_now = self.time_dt().0;
            let done = until.is_some_and(|u| t_now + 0.5 * dt >= u);
            {
                let mut rc = self.run_control();
                if rc.generation == generation {
                    rc.info.lag = if target.is_finite() {
                        (target.min(until.unwrap_or(f64::INFINITY)) - t_now).max(0.0)
                    } else {
                        0.0
                    };
                }
            }
            if done {
                self.stop_with(
                    generation,
                    format!("reached until = {}", until.unwrap_or(t_now)),
                )
                .await;
                return;
            }
            if checkpointed.elapsed() >= CHECKPOINT_INTERVAL {
                match self.checkpoint().await {
                    Ok(()) => checkpointed = Instant::now(),
                    Err(e) => tracing::warn!(session = %self.id, "checkpoint failed: {e}"),
                }
            }
            // A batch published itself with its lag; a tick with nothing to do publishes only
            // the lag (one publication per tick either way).
            if n == 0 {
                self.publish_now();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn batch(intervals: u64, busy_us: u64) -> BatchCost {
        BatchCost {
            intervals,
            busy: Duration::from_micros(busy_us),
        }
    }

    /// A runner's placement follows what its batches cost to compute, per interval: a cheap
    /// session stays on the async worker through one batch the scheduler interrupted, a
    /// session whose controller is slow moves to the blocking pool, and either comes back
    /// when its cost changes (the decision is per batch, not for good).
    #[test]
    fn placement_follows_the_computing_time_per_interval() {
        let budget = INLINE_BUDGET.as_secs_f64();
        let ticks = 10; // intervals per RUN_TICK at dt = 1 ms
        let mut c = Cost::default();
        assert!(
            c.predict(ticks) <= budget,
            "unknown cost: the first batch runs inline"
        );
        for _ in 0..20 {
            c.note(batch(ticks, 3)); // 0.3 us per interval
        }
        assert!(c.predict(ticks) <= budget);
        // One batch preempted for 3 ms: still inline.
        c.note(batch(ticks, 3_000));
        assert!(c.predict(ticks) <= budget);
        // A slow controller (300 us per interval): 3 ms per tick goes to the blocking pool.
        for _ in 0..20 {
            c.note(batch(ticks, 3_000));
        }
        assert!(c.predict(ticks) > budget);
        // Cheap again (the controller was replaced): back inline.
        for _ in 0..20 {
            c.note(batch(ticks, 3));
        }
        assert!(c.predict(ticks) <= budget);
        // A batch that gave way inside its first interval after 50 ms: one interval costs at
        // least that, so even a single interval goes to the blocking pool.
        c.note(batch(0, 50_000));
        assert!(c.predict(1) >= 0.05);
        // A batch that took no time and advanced nothing (its run was over) tells nothing.
        let before = c.predict(ticks);
        c.note(batch(0, 0));
        assert_eq!(c.predict(ticks), before);
        let mut fresh = Cost::default();
        fresh.note(batch(0, 50_000));
        assert!(fresh.predict(1) > budget, "a first batch that gave way");
    }
}
