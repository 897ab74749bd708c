//! Rebuilding sessions from a store at start-up: each stored creation request and log record
//! is parsed with the same wire types the API uses, then replayed by the session layer.

use std::sync::Arc;

use crate::session::{Change, Op, Record, Registry, Replay, RunRate, Session, StoredSession};

use super::wire::{ControllerSpec, ReferenceSpec, session::CreateSession};

/// What a stored session's rows turn into, or why they cannot be used.
fn steps(stored: &StoredSession, inertia: &crate::model::Inertia) -> Result<Vec<Replay>, String> {
    let mut out = Vec::with_capacity(2 * stored.records.len());
    for (seq, Record { advance, op }) in stored.records.iter().enumerate() {
        if *advance > 0 {
            out.push(Replay::Advance(*advance));
        }
        let bad = |e: String| format!("record {seq}: {e}");
        match op {
            Op::Step | Op::Checkpoint => {}
            Op::Controller { value } => {
                let spec: ControllerSpec =
                    serde_json::from_value(value.clone()).map_err(|e| bad(e.to_string()))?;
                let c = spec.build(inertia).map_err(|e| bad(e.problem().detail))?;
                out.push(Replay::Change(
                    Change::Controller(c),
                    Some(spec.echo()),
                    Vec::new(),
                ));
            }
            Op::Reference { value } => {
                let spec: Option<ReferenceSpec> =
                    serde_json::from_value(value.clone().unwrap_or_default())
                        .map_err(|e| bad(e.to_string()))?;
                let mut notes = Vec::new();
                let r = spec
                    .as_ref()
                    .map(|s| s.build(&mut notes))
                    .transpose()
                    .map_err(|e| bad(e.problem().detail))?;
                out.push(Replay::Change(
                    Change::Reference(r.map(Arc::new)),
                    spec.as_ref().map(ReferenceSpec::echo),
                    notes,
                ));
            }
            Op::Run { rate, until } => out.push(Replay::Run(
                rate.map_or(RunRate::Max, RunRate::Realtime),
                *until,
            )),
            Op::Pause => out.push(Replay::Pause),
            Op::Stopped { reason } => out.push(Replay::Stopped(reason.clone())),
        }
    }
    Ok(out)
}

/// Rebuild one stored session (CPU work: replays its log).
pub fn rebuild(
    registry: &Registry,
    stored: &StoredSession,
    clean: bool,
) -> Result<Arc<Session>, String> {
    let body: CreateSession =
        serde_json::from_value(stored.request.clone()).map_err(|e| format!("request: {e}"))?;
    let config = body
        .parse()
        .map_err(|e| format!("request: {}", e.problem().detail))?;
    let steps = steps(stored, &config.inertia)?;
    let last_advance_only = stored.records.last().is_some_and(|r| r.op.advance_only());
    registry
        .restore(
            stored.id,
            &stored.tenant,
            config,
            steps,
            stored.records.len() as u64,
            last_advance_only,
            clean,
        )
        .map_err(|e| format!("replay: {e}"))
}

/// Rebuild every stored session on the blocking pool, a few at a time (one per core), and add
/// them to the registry (their runs resume). Returns how many were restored and the ids and
/// reasons of those that could not be (their rows are kept untouched).
pub async fn restore_all(
    registry: &Arc<Registry>,
    stored: Vec<StoredSession>,
    clean: bool,
) -> (usize, Vec<(uuid::Uuid, String)>) {
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    let queue = Arc::new(std::sync::Mutex::new(
        stored.into_iter().rev().collect::<Vec<_>>(),
    ));
    let mut tasks = tokio::task::JoinSet::new();
    for _ in 0..workers {
        let (queue, registry) = (queue.clone(), registry.clone());
        tasks.spawn_blocking(move || {
            let mut done = Vec::new();
            loop {
                let next = queue.lock().unwrap_or_else(|e| e.into_inner()).pop();
                let Some(s) = next else { break };
                done.push((s.id, rebuild(&registry, &s, clean)));
            }
            done
        });
    }
    let (mut restored, mut failed) = (0, Vec::new());
    while let Some(r) = tasks.join_next().await {
        for (id, outcome) in r.unwrap_or_default() {
            match outcome {
                Ok(session) => {
                    registry.admit(session);
                    restored += 1;
                }
                Err(e) => failed.push((id, e)),
            }
        }
    }
    (restored, failed)
}
