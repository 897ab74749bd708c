//! Recordings of live runs: from `POST /v1/sessions/{id}/recordings` on, every sample the
//! session records from then on to an MCAP file (the Foxglove channels, [`super::foxglove::mcap`])
//! in the recordings directory, until it is stopped, the session is deleted, a size cap is
//! reached or the server stops; the file is then listed and downloadable.
//!
//! The recorder follows the session's published states (a wake-up per runner batch) and copies
//! the samples recorded since its last one from the history, so it misses none unless the ring
//! buffer overtakes it (it then records the gap in `lost` and goes on). Writing happens on the
//! blocking pool. Recordings are kept in memory: a restart forgets them (their files stay).

use std::collections::HashMap;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

use super::foxglove::mcap::Recorder;
use super::wire::state::SampleView;
use super::wire::{ApiError, ProblemType};
use crate::auth::Principal;
use crate::session::Session;

/// Recordings in progress a tenant may have at once.
pub const MAX_ACTIVE_PER_TENANT: usize = 8;
/// Recordings (in progress or complete) a tenant may keep.
pub const MAX_KEPT_PER_TENANT: usize = 64;
/// Largest recording file; a recording that reaches it ends by itself.
pub const MAX_RECORDING_BYTES: u64 = 1 << 30;
/// Samples copied from the history per write.
const CHUNK: usize = 4096;

/// Where a recording stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RecordingStatus {
    /// Writing the session's samples as they are recorded.
    Recording,
    /// Finished: the file is complete and downloadable.
    Complete,
    /// Writing failed (`error` says why); the file was removed.
    Failed,
}

/// A recording.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(example = json!({"id": "6a1b0c2d-0000-4000-8000-000000000001",
    "session": "3f1c2d4e-0000-4000-8000-000000000000", "status": "complete", "samples": 10000,
    "bytes": 2353316, "lost": 0, "start_t": 0.0, "end_t": 10.0, "ended": "stopped",
    "file": "/v1/recordings/6a1b0c2d-0000-4000-8000-000000000001/file"}))]
pub struct RecordingView {
    /// Recording id (UUID).
    pub id: String,
    /// The session recorded.
    pub session: String,
    /// Where it stands.
    pub status: RecordingStatus,
    /// Samples written.
    pub samples: u64,
    /// Bytes written so far (the file's size once complete).
    pub bytes: u64,
    /// Samples the recorder missed because the session's ring buffer overtook it.
    pub lost: u64,
    /// Simulated time of the first sample, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_t: Option<f64>,
    /// Simulated time of the last sample, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_t: Option<f64>,
    /// Why it ended: `stopped`, `session deleted`, `size cap`, `server stopping`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Where to download it (once complete).
    pub file: String,
}

#[derive(Debug)]
struct Progress {
    view: RecordingView,
}

/// One recording.
#[derive(Debug)]
pub struct Recording {
    /// Its id.
    pub id: Uuid,
    owner: String,
    session: Uuid,
    /// Its file.
    pub path: PathBuf,
    progress: Mutex<Progress>,
    stop: tokio::sync::watch::Sender<Option<&'static str>>,
    done: tokio::sync::watch::Sender<bool>,
}

impl Recording {
    /// Its current view.
    pub fn view(&self) -> RecordingView {
        self.progress
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .view
            .clone()
    }

    fn update(&self, f: impl FnOnce(&mut RecordingView)) {
        f(&mut self.progress.lock().unwrap_or_else(|e| e.into_inner()).view);
    }

    /// Ask it to end (`why`) and wait until the file is complete.
    pub async fn finish(&self, why: &'static str) {
        self.stop.send_if_modified(|s| {
            if s.is_none() {
                *s = Some(why);
                true
            } else {
                false
            }
        });
        let mut done = self.done.subscribe();
        let _ = done.wait_for(|d| *d).await;
    }
}

/// The server's recordings and where their files go.
#[derive(Debug)]
pub struct Recordings {
    dir: PathBuf,
    all: Mutex<HashMap<Uuid, Arc<Recording>>>,
}

impl Recordings {
    /// Recordings written to `dir` (created when the first one starts).
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            all: Mutex::new(HashMap::new()),
        }
    }

    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<Uuid, Arc<Recording>>> {
        self.all.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The recording `who` may see.
    pub fn get_for(&self, id: &str, who: &Principal) -> Result<Arc<Recording>, ApiError> {
        let id = Uuid::parse_str(id)
            .map_err(|_| ApiError::not_found(format!("no recording with id {id:?}")))?;
        self.map()
            .get(&id)
            .filter(|r| who.may_use(&r.owner))
            .cloned()
            .ok_or_else(|| ApiError::not_found(format!("no recording {id}")))
    }

    /// End every recording (at shutdown), so their files are complete.
    pub async fn finish_all(&self) {
        let all: Vec<_> = self.map().values().cloned().collect();
        for r in all {
            r.finish("server stopping").await;
        }
    }
}

impl Recordings {
    /// Start recording `session` (under the tenant's recording quota).
    pub fn start(&self, session: Arc<Session>) -> Result<Arc<Recording>, ApiError> {
        {
            let map = self.map();
            let (mut active, mut kept) = (0, 0);
            for r in map.values().filter(|r| r.owner == session.owner) {
                kept += 1;
                active += usize::from(r.view().status == RecordingStatus::Recording);
            }
            if active >= MAX_ACTIVE_PER_TENANT || kept >= MAX_KEPT_PER_TENANT {
                return Err(ApiError::new(
                    ProblemType::QuotaExceeded,
                    format!(
                        "recordings: at most {MAX_ACTIVE_PER_TENANT} in progress and \
                         {MAX_KEPT_PER_TENANT} kept per tenant; stop or delete one"
                    ),
                ));
            }
        }
        let rid = Uuid::new_v4();
        let path = self.dir.join(format!("{rid}.mcap"));
        let unavailable = |e: std::io::Error| {
            ApiError::new(
                ProblemType::StorageUnavailable,
                format!("cannot write the recordings directory: {e}"),
            )
        };
        std::fs::create_dir_all(&self.dir).map_err(unavailable)?;
        let file = std::fs::File::create(&path).map_err(unavailable)?;
        let (_, end, _) = session.history_window(None);
        let recorder = Recorder::new(BufWriter::new(file), &session.id, true, Vec::new())
            .map_err(|e| ApiError::new(ProblemType::StorageUnavailable, e.to_string()))?;
        let rec = Arc::new(Recording {
            id: rid,
            owner: session.owner.clone(),
            session: session.id,
            path,
            progress: Mutex::new(Progress {
                view: RecordingView {
                    id: rid.to_string(),
                    session: session.id.to_string(),
                    status: RecordingStatus::Recording,
                    samples: 0,
                    bytes: 0,
                    lost: 0,
                    start_t: None,
                    end_t: None,
                    ended: None,
                    error: None,
                    file: format!("/v1/recordings/{rid}/file"),
                },
            }),
            stop: tokio::sync::watch::Sender::new(None),
            done: tokio::sync::watch::Sender::new(false),
        });
        self.map().insert(rid, rec.clone());
        // From the newest sample on (the state when the recording starts).
        let from = end.saturating_sub(1);
        let (_, changes) = session.events_since(u64::MAX);
        tokio::spawn(record(rec.clone(), session, recorder, from, changes));
        Ok(rec)
    }

    /// The recordings of session `id`, oldest first.
    pub fn of_session(&self, id: Uuid) -> Vec<RecordingView> {
        let mut v: Vec<RecordingView> = self
            .map()
            .values()
            .filter(|r| r.session == id)
            .map(|r| r.view())
            .collect();
        v.sort_by(|a, b| {
            a.start_t
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.start_t.unwrap_or(f64::INFINITY))
                .then(a.id.cmp(&b.id))
        });
        v
    }

    /// Forget a recording.
    pub fn remove(&self, id: Uuid) {
        self.map().remove(&id);
    }
}

type FileRecorder = Recorder<BufWriter<std::fs::File>>;

/// The recorder task.
async fn record(
    rec: Arc<Recording>,
    session: Arc<Session>,
    recorder: FileRecorder,
    mut at: u64,
    mut next_event: u64,
) {
    let mut updates = session.subscribe();
    let mut closed = session.closed_signal();
    let mut stop = rec.stop.subscribe();
    let mut recorder = Some(recorder);
    let why: &'static str = loop {
        let (events, next) = session.events_since(next_event);
        next_event = next;
        let (wrote, outcome) = drain(&rec, &session, recorder.take(), &mut at, events).await;
        recorder = wrote;
        match outcome {
            Err(e) => {
                fail(&rec, e);
                return;
            }
            Ok(Some(why)) => break why,
            Ok(None) => {}
        }
        tokio::select! {
            biased;
            r = stop.wait_for(|s| s.is_some()) => break r.ok().and_then(|s| *s).unwrap_or("stopped"),
            _ = closed.wait_for(|c| *c) => break "session deleted",
            r = updates.changed() => if r.is_err() { break "session deleted" },
        }
    };
    // The samples recorded up to the end, then the summary.
    let (events, _) = session.events_since(next_event);
    let (wrote, outcome) = drain(&rec, &session, recorder.take(), &mut at, events).await;
    if let Err(e) = outcome {
        fail(&rec, e);
        return;
    }
    let finished = match wrote {
        Some(r) => tokio::task::spawn_blocking(move || {
            r.finish()
                .map_err(|e| e.to_string())
                .and_then(|mut w| std::io::Write::flush(&mut w).map_err(|e| e.to_string()))
        })
        .await
        .map_err(|e| e.to_string())
        .and_then(|r| r),
        None => Err("the recorder was lost".to_string()),
    };
    match finished {
        Ok(()) => {
            let bytes = std::fs::metadata(&rec.path).map_or(0, |m| m.len());
            rec.update(|v| {
                v.status = RecordingStatus::Complete;
                v.bytes = bytes;
                v.ended = Some(why.to_string());
            });
            rec.done.send_replace(true);
        }
        Err(e) => fail(&rec, e),
    }
}

fn fail(rec: &Recording, e: String) {
    let _ = std::fs::remove_file(&rec.path);
    rec.update(|v| {
        v.status = RecordingStatus::Failed;
        v.error = Some(e);
    });
    rec.done.send_replace(true);
}

/// Write the samples recorded since `at` (and `events`); `Some(why)` when the recording must
/// end (the size cap).
async fn drain(
    rec: &Arc<Recording>,
    session: &Arc<Session>,
    recorder: Option<FileRecorder>,
    at: &mut u64,
    events: Vec<crate::session::Event>,
) -> (Option<FileRecorder>, Result<Option<&'static str>, String>) {
    let Some(mut recorder) = recorder else {
        return (None, Err("the recorder was lost".into()));
    };
    for e in events {
        recorder.add_event(e);
    }
    loop {
        let (first, end, _) = session.history_window(None);
        if *at < first {
            let lost = first - *at;
            rec.update(|v| v.lost += lost);
            *at = first;
        }
        if *at >= end {
            return (Some(recorder), Ok(None));
        }
        let Some(samples) = session.history_chunk(*at, CHUNK) else {
            continue;
        };
        if samples.is_empty() {
            return (Some(recorder), Ok(None));
        }
        *at += samples.len() as u64;
        let inertia = session.config.inertia;
        let written = tokio::task::spawn_blocking(move || {
            let mut last = None;
            for s in &samples {
                let v = SampleView::of(&inertia, s);
                recorder.sample(&v).map_err(|e| e.to_string())?;
                last = Some(v.t);
            }
            let first = samples.first().map(|s| s.t);
            Ok::<_, String>((recorder, first, last, samples.len() as u64))
        })
        .await;
        match written {
            Ok(Ok((r, first, last, n))) => {
                recorder = r;
                let bytes = std::fs::metadata(&rec.path).map_or(0, |m| m.len());
                rec.update(|v| {
                    v.samples += n;
                    v.start_t = v.start_t.or(first);
                    v.end_t = last.or(v.end_t);
                    v.bytes = bytes;
                });
                if bytes >= MAX_RECORDING_BYTES {
                    return (Some(recorder), Ok(Some("size cap")));
                }
            }
            Ok(Err(e)) => return (None, Err(e)),
            Err(e) => return (None, Err(e.to_string())),
        }
    }
}
