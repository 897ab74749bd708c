//! Run admission: beyond what the machine can simulate and stream in real time, new runs are
//! refused (503 `overloaded`, `Retry-After`) instead of every running session falling behind.
//!
//! A sampler looks every [`SAMPLE_PERIOD`] at the runners' computing time (the session layer's
//! [`load`](crate::session::load) counter), the process's and the machine's CPU time, the
//! streams' sent and skipped frames, and the running sessions' `lag`. A new run (of a session
//! not already running) is refused while, over the last period, either the runners used more
//! than `threshold` of the machine's cores, or more than [`LAGGING_SHARE`] of the running
//! sessions (at least one) trailed real time by more than [`LAG_LIMIT`] simulated seconds while
//! the runners used at least [`LAGGING_LOAD`] x `threshold` (a session asking for more than one
//! core lags on an idle machine too), or the streams skipped more than [`DROPPED_SHARE`] of
//! their due frames while the runners, the process or the machine (other processes count: a
//! client on the same cores) were busier than `threshold`, or the runs admitted since the
//! sample, each at the sample's cost per running session, would take the process past
//! `threshold` (a burst within one period cannot overshoot). Runs already going are never
//! stopped; they report their lag. The figures are in `/healthz` and the metrics
//! (`gimbald_runner_load`, `gimbald_process_load`, `gimbald_machine_load`,
//! `gimbald_runner_admission_load`, `gimbald_runs_lagging`, `gimbald_stream_dropped_share`,
//! `gimbald_rejections_total{reason="runners"}`).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::time::{Duration, Instant};

use super::wire::{ApiError, ProblemType};
use crate::session::{Registry, Session};

/// How often the load is sampled.
pub const SAMPLE_PERIOD: Duration = Duration::from_millis(500);
/// A running session this far behind real time (simulated s) counts as lagging.
pub const LAG_LIMIT: f64 = 0.25;
/// Share of running sessions lagging that closes admission.
pub const LAGGING_SHARE: f64 = 0.05;
/// Lagging sessions close admission only above this share of the threshold load.
pub const LAGGING_LOAD: f64 = 0.5;
/// Share of the streams' due frames skipped over a period that closes admission (with the
/// runners, or the whole process, using more than `threshold` of the cores).
pub const DROPPED_SHARE: f64 = 0.1;
/// Frames the streams must have had due over a period for their skipped share to count.
pub const MIN_FRAMES_DUE: u64 = 600;
/// Running sessions from which the process's load per running session is taken as the cost of
/// one more run (with fewer, the mean is mostly the process's other work: requests, geometry).
pub const MIN_RUNNING_FOR_COST: usize = 50;
/// Default share of the cores the runners may use before new runs are refused.
pub const DEFAULT_THRESHOLD: f64 = 0.8;

/// The admission state, as last sampled.
#[derive(Debug)]
pub struct RunAdmission {
    /// Share of the cores the runners may use.
    pub threshold: f64,
    cores: usize,
    load: AtomicU64,
    running: AtomicUsize,
    lagging: AtomicUsize,
    frames_due: AtomicU64,
    dropped_share: AtomicU64,
    process_load: AtomicU64,
    machine_load: AtomicU64,
    /// Runs admitted since the last sample (which cannot have seen their cost yet).
    pending: AtomicUsize,
}

/// One sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Share of the cores the runners used over the last period.
    pub load: f64,
    /// Running sessions.
    pub running: usize,
    /// Running sessions lagging by more than [`LAG_LIMIT`].
    pub lagging: usize,
    /// State frames the streams had due over the last period (sent or skipped).
    pub frames_due: u64,
    /// The share of those the streams skipped.
    pub dropped_share: f64,
    /// Share of the cores the whole process used over the last period (runners, streams,
    /// requests); 0 where the platform does not tell.
    pub process_load: f64,
    /// Share of the machine's cores busy over the last period, every process counted (a
    /// client on the same machine, a build); 0 where the platform does not tell.
    pub machine_load: f64,
}

impl RunAdmission {
    /// Admission at `threshold` (share of `cores`).
    pub fn new(threshold: f64, cores: usize) -> Self {
        metrics::gauge!("gimbald_runner_admission_load").set(threshold);
        Self {
            threshold,
            cores: cores.max(1),
            load: AtomicU64::new(0f64.to_bits()),
            running: AtomicUsize::new(0),
            lagging: AtomicUsize::new(0),
            frames_due: AtomicU64::new(0),
            dropped_share: AtomicU64::new(0f64.to_bits()),
            process_load: AtomicU64::new(0f64.to_bits()),
            machine_load: AtomicU64::new(0f64.to_bits()),
            pending: AtomicUsize::new(0),
        }
    }

    /// The last sample.
    pub fn sample(&self) -> Sample {
        Sample {
            load: f64::from_bits(self.load.load(Relaxed)),
            running: self.running.load(Relaxed),
            lagging: self.lagging.load(Relaxed),
            frames_due: self.frames_due.load(Relaxed),
            dropped_share: f64::from_bits(self.dropped_share.load(Relaxed)),
            process_load: f64::from_bits(self.process_load.load(Relaxed)),
            machine_load: f64::from_bits(self.machine_load.load(Relaxed)),
        }
    }

    /// Whether the last sample says the runners are past what they can keep up with.
    pub fn saturated(&self) -> Option<String> {
        if self.threshold >= 1.0 {
            return None;
        }
        let s = self.sample();
        // Runs admitted since the sample are counted at the sample's mean cost per running
        // session, so a burst of run requests within one period cannot overshoot (not counted
        // while fewer than MIN_RUNNING_FOR_COST run: the mean is then mostly other work).
        let pending = self.pending.load(Relaxed);
        if pending > 0 && s.running >= MIN_RUNNING_FOR_COST {
            let per_run = s.load.max(s.process_load) / s.running as f64;
            let projected = s.load.max(s.process_load) + per_run * (pending + 1) as f64;
            if projected > self.threshold {
                return Some(format!(
                    "with the {pending} runs admitted since the last load sample, the server \
                     would use {:.0}% of the {} cores (admission closes above {:.0}%)",
                    100.0 * projected,
                    self.cores,
                    100.0 * self.threshold
                ));
            }
        }
        if s.load > self.threshold {
            return Some(format!(
                "the runners use {:.0}% of the {} cores (admission closes above {:.0}%)",
                100.0 * s.load,
                self.cores,
                100.0 * self.threshold
            ));
        }
        // Lagging counts only on a busy machine: a session whose rate is beyond what one core
        // can do lags on an idle one too, and must not close admission for everyone else.
        if s.lagging > 0
            && s.lagging as f64 > LAGGING_SHARE * s.running as f64
            && s.load >= LAGGING_LOAD * self.threshold
        {
            return Some(format!(
                "{} of {} running sessions trail real time by more than {LAG_LIMIT} s, with the \
                 runners using {:.0}% of the {} cores",
                s.lagging,
                s.running,
                100.0 * s.load,
                self.cores
            ));
        }
        // Streams skipping frames count on a busy machine only (the runners, the whole process,
        // or every process together above the threshold: a client on the same cores takes what
        // the server would need): one client that reads slowly skips frames on an idle machine.
        let busy = s.load.max(s.process_load).max(s.machine_load);
        if s.frames_due >= MIN_FRAMES_DUE
            && s.dropped_share > DROPPED_SHARE
            && busy >= self.threshold
        {
            let who = if s.machine_load > s.load.max(s.process_load) {
                "the machine"
            } else {
                "the server"
            };
            return Some(format!(
                "the streams skipped {:.0}% of their frames over the last {} s, with {who} \
                 using {:.0}% of the {} cores",
                100.0 * s.dropped_share,
                SAMPLE_PERIOD.as_secs_f64(),
                100.0 * busy,
                self.cores
            ));
        }
        None
    }

    /// Refuse a new run of `session` while saturated (a running one may change its rate).
    pub fn admit(&self, session: &Session) -> Result<(), ApiError> {
        if session.run_info().running {
            return Ok(());
        }
        self.admit_new()
    }

    /// Refuse a new run while saturated; an admitted one counts as pending until the next
    /// sample.
    fn admit_new(&self) -> Result<(), ApiError> {
        match self.saturated() {
            None => {
                self.pending.fetch_add(1, Relaxed);
                Ok(())
            }
            Some(why) => {
                super::gate::rejected("runners");
                Err(ApiError::new(
                    ProblemType::Overloaded,
                    format!("no new runs now: {why}; retry later, or pause a session"),
                ))
            }
        }
    }

    fn store(&self, s: Sample) {
        self.load.store(s.load.to_bits(), Relaxed);
        self.running.store(s.running, Relaxed);
        self.lagging.store(s.lagging, Relaxed);
        self.frames_due.store(s.frames_due, Relaxed);
        self.dropped_share.store(s.dropped_share.to_bits(), Relaxed);
        self.process_load.store(s.process_load.to_bits(), Relaxed);
        self.machine_load.store(s.machine_load.to_bits(), Relaxed);
        self.pending.store(0, Relaxed);
        metrics::gauge!("gimbald_stream_dropped_share").set(s.dropped_share);
        metrics::gauge!("gimbald_runner_load").set(s.load);
        metrics::gauge!("gimbald_process_load").set(s.process_load);
        metrics::gauge!("gimbald_machine_load").set(s.machine_load);
        metrics::gauge!("gimbald_runs_lagging").set(s.lagging as f64);
    }
}

/// The process's CPU time (user + system), s, from `/proc/self/stat` (Linux; in USER_HZ = 100
/// ticks per second, fixed by the kernel's ABI); `None` elsewhere.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces): state is
    // field 3, utime 14 and stime 15.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut f = rest.split_whitespace().skip(11);
    let (u, s): (f64, f64) = (f.next()?.parse().ok()?, f.next()?.parse().ok()?);
    Some((u + s) / 100.0)
}

/// The machine's busy and total CPU time (every core, every process), in USER_HZ ticks, from
/// the first line of `/proc/stat` (Linux: user nice system idle iowait irq softirq steal ...;
/// idle and iowait are not busy); `None` elsewhere.
fn machine_cpu_ticks() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?.strip_prefix("cpu ")?;
    let v: Vec<u64> = line
        .split_whitespace()
        .take(8)
        .map(|f| f.parse().ok())
        .collect::<Option<_>>()?;
    let total: u64 = v.iter().sum();
    let idle = v.get(3)? + v.get(4).copied().unwrap_or(0);
    Some((total - idle, total))
}

/// Sample every [`SAMPLE_PERIOD`] until the server stops.
pub fn spawn_sampler(admission: Arc<RunAdmission>, registry: Arc<Registry>) {
    let mut stop = registry.shutdown_signal();
    tokio::spawn(async move {
        let stopping = super::stream::conn::signalled(&mut stop);
        tokio::pin!(stopping);
        let mut tick = tokio::time::interval(SAMPLE_PERIOD);
        let (mut at, mut busy) = (Instant::now(), crate::session::load::busy_seconds());
        let mut frames = super::stream::conn::frame_counts();
        let mut cpu = process_cpu_seconds();
        let mut machine = machine_cpu_ticks();
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = &mut stopping => return,
            }
            let (now, b) = (Instant::now(), crate::session::load::busy_seconds());
            let wall = now.duration_since(at).as_secs_f64().max(1e-3);
            let load = (b - busy) / wall / admission.cores as f64;
            (at, busy) = (now, b);
            let f = super::stream::conn::frame_counts();
            let (sent, dropped) = (f.0 - frames.0, f.1 - frames.1);
            frames = f;
            let frames_due = sent + dropped;
            let c = process_cpu_seconds();
            let process_load = match (c, cpu) {
                (Some(c), Some(c0)) => (c - c0) / wall / admission.cores as f64,
                _ => 0.0,
            };
            cpu = c;
            let m = machine_cpu_ticks();
            let machine_load = match (m, machine) {
                (Some((b1, t1)), Some((b0, t0))) if t1 > t0 => {
                    b1.saturating_sub(b0) as f64 / (t1 - t0) as f64
                }
                _ => 0.0,
            };
            machine = m;
            let (mut running, mut lagging) = (0, 0);
            for s in registry.list() {
                let info = s.run_info();
                if info.running {
                    running += 1;
                    lagging += usize::from(info.lag > LAG_LIMIT);
                }
            }
            admission.store(Sample {
                load,
                running,
                lagging,
                frames_due,
                dropped_share: dropped as f64 / frames_due.max(1) as f64,
                process_load,
                machine_load,
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn admission_closes_on_load_or_on_lagging_sessions() {
        let a = RunAdmission::new(0.8, 2);
        let at = |load, running, lagging| {
            a.store(Sample {
                load,
                running,
                lagging,
                frames_due: 0,
                dropped_share: 0.0,
                process_load: 0.0,
                machine_load: 0.0,
            });
            a.saturated().is_some()
        };
        assert!(!at(0.0, 0, 0));
        assert!(!at(0.79, 100, 5), "5% lagging is still admitted");
        assert!(at(0.81, 100, 0), "over the load threshold");
        assert!(at(0.5, 100, 6), "over 5% lagging on a busy machine");
        assert!(
            !at(0.3, 100, 6),
            "lagging on a machine with room: the sessions' own rates"
        );
        assert!(at(0.45, 1, 1), "the only running session lags");
        assert!(a.saturated().unwrap().contains("1 of 1 running sessions"));
        assert!(
            !at(0.1, 1, 1),
            "one session beyond one core's speed on an idle machine"
        );
        let off = RunAdmission::new(1.0, 2);
        off.store(Sample {
            load: 1.0,
            running: 10,
            lagging: 10,
            frames_due: 10_000,
            dropped_share: 0.9,
            process_load: 1.0,
            machine_load: 1.0,
        });
        assert!(
            off.saturated().is_none(),
            "a threshold of 1 admits every run"
        );
    }

    #[test]
    fn admission_closes_when_the_streams_skip_frames_on_a_busy_machine() {
        let a = RunAdmission::new(0.8, 2);
        let at = |process_load, frames_due, dropped_share| {
            a.store(Sample {
                load: 0.3,
                running: 100,
                lagging: 0,
                frames_due,
                dropped_share,
                process_load,
                machine_load: 0.0,
            });
            a.saturated()
        };
        assert!(
            at(0.9, 30_000, 0.05).is_none(),
            "5% skipped is still admitted"
        );
        let why = at(0.9, 30_000, 0.5).expect("half the frames skipped, the server busy");
        assert!(why.contains("skipped 50% of their frames"), "{why}");
        assert!(
            at(0.5, 30_000, 0.5).is_none(),
            "skipping on a machine with room: slow clients"
        );
        assert!(
            at(0.9, MIN_FRAMES_DUE - 1, 1.0).is_none(),
            "too few frames to judge"
        );
        assert!(
            process_cpu_seconds().is_some_and(|s| s >= 0.0),
            "Linux: the process's CPU time"
        );
        // A client on the same machine takes the cores the server would need: the server's
        // own share stays under the threshold, the machine's does not.
        a.store(Sample {
            load: 0.3,
            running: 100,
            lagging: 0,
            frames_due: 30_000,
            dropped_share: 0.5,
            process_load: 0.7,
            machine_load: 0.99,
        });
        let why = a
            .saturated()
            .expect("frames skipped on a saturated machine");
        assert!(why.contains("the machine using 99%"), "{why}");
        assert!(
            machine_cpu_ticks().is_some_and(|(busy, total)| busy <= total && total > 0),
            "Linux: the machine's CPU time"
        );
    }

    #[test]
    fn runs_admitted_since_the_last_sample_count_at_its_cost_per_run() {
        let a = RunAdmission::new(0.8, 2);
        // 100 running sessions use 40% of the cores: 0.4% each, so 100 more fit (40% + 0.4% x
        // 100 = 80%, not above the threshold) and the 101st does not.
        a.store(Sample {
            load: 0.1,
            running: 100,
            lagging: 0,
            frames_due: 30_000,
            dropped_share: 0.0,
            process_load: 0.4,
            machine_load: 0.5,
        });
        for i in 0..100 {
            assert!(a.admit_new().is_ok(), "run {i}");
        }
        let refused = a.admit_new().expect_err("the burst would overshoot");
        assert!(
            refused.detail().contains("100 runs admitted"),
            "{}",
            refused.detail()
        );
        // The next sample has seen them: the count starts again from what it measured.
        a.store(Sample {
            load: 0.1,
            running: 200,
            lagging: 0,
            frames_due: 30_000,
            dropped_share: 0.0,
            process_load: 0.6,
            machine_load: 0.7,
        });
        assert!(a.admit_new().is_ok());
        // Nothing running, or too few runs to tell their cost from the process's other work:
        // no cost per run to count with.
        let idle = RunAdmission::new(0.8, 2);
        assert!((0..1000).all(|_| idle.admit_new().is_ok()));
        let few = RunAdmission::new(0.8, 2);
        few.store(Sample {
            load: 0.05,
            running: MIN_RUNNING_FOR_COST - 1,
            lagging: 0,
            frames_due: 3_000,
            dropped_share: 0.0,
            process_load: 0.7,
            machine_load: 0.7,
        });
        assert!((0..100).all(|_| few.admit_new().is_ok()));
    }
}
