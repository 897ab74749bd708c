//! Trajectory downloads, streamed: the body is encoded on the blocking pool in chunks of
//! [`CHUNK_SAMPLES`] samples, read from the session's history one chunk at a time under its
//! lock, and sent through a channel of [`CHANNEL_CHUNKS`] chunks, so a download holds a few
//! chunks of memory whatever the history's length (no whole-body buffer, no copy of the whole
//! history), and a slow reader slows only its own encoder. Downloads of more than
//! [`HEAVY_SAMPLES`] samples are heavy work: admitted by the gate like any other, they hold a
//! slot only while they encode (a slow client's download gives it up while it waits, and takes
//! its turn again for the next chunk, as it does whenever another request waits for a slot).
//!
//! The body is the samples that were kept when the request came (with t > `since`). If a
//! running session's ring buffer overtakes a slow download, the download ends with an error
//! (an incomplete chunked body) rather than a trajectory with a hole: pause the session, or
//! download more often with `since`.

use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use tokio::sync::mpsc;

use super::gate::{Gate, Permit};
use super::wire::session::EventView;
use super::wire::state::{CsvParts, SampleView};
use crate::session::Session;
use crate::sim::Sample;

/// Samples per encoded chunk.
pub const CHUNK_SAMPLES: usize = 1024;
/// Chunks buffered between the encoder and the connection.
pub const CHANNEL_CHUNKS: usize = 4;
/// Downloads of more samples than this pass the admission gate.
pub const HEAVY_SAMPLES: u64 = 10_000;

/// Body encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `{"samples": [...], "evicted": n, "events": [...]}`.
    Json,
    /// One row per sample; the file name for `Content-Disposition`.
    Csv,
    /// An MCAP file with the Foxglove endpoint's channels (`foxglove::mcap`).
    Mcap,
}

type Chunk = Result<Bytes, std::io::Error>;

/// The admission of a heavy download: its first slot, and the gate to take one again.
pub struct Heavy {
    /// The slot it was admitted with.
    pub permit: Permit,
    /// The gate.
    pub gate: Arc<Gate>,
    /// Whose download it is.
    pub tenant: String,
}

/// The response streaming samples `[start, end)` of `session` (absolute indices). A heavy
/// download holds a gate slot only while it encodes: waiting for a slow client, it gives the
/// slot up and takes its turn again for the next chunk.
pub fn trajectory(
    session: Arc<Session>,
    window: (u64, u64, u64),
    first: Vec<Sample>,
    encoding: Encoding,
    file_name: String,
    heavy: Option<Heavy>,
) -> Response {
    let (tx, mut rx) = mpsc::channel::<Chunk>(CHANNEL_CHUNKS);
    let events: Vec<EventView> = match encoding {
        Encoding::Json => session
            .control_echo()
            .1
            .iter()
            .map(EventView::from)
            .collect(),
        Encoding::Csv | Encoding::Mcap => Vec::new(),
    };
    let changes = match encoding {
        Encoding::Mcap => session.control_echo().1,
        _ => Vec::new(),
    };
    let encoder = Encoder {
        session,
        start: window.0,
        at: window.0,
        end: window.1,
        evicted: window.2,
        first,
        encoding,
        events,
        parts: None,
        phase: Phase::Start,
        changes,
        mcap: None,
    };
    tokio::spawn(pump(encoder, heavy, tx));
    let body = Body::from_stream(futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx)));
    match encoding {
        Encoding::Json => ([(header::CONTENT_TYPE, "application/json")], body).into_response(),
        Encoding::Csv => (
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{file_name}.csv\""),
                ),
            ],
            body,
        )
            .into_response(),
        Encoding::Mcap => (
            [
                (header::CONTENT_TYPE, "application/octet-stream".to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{file_name}.mcap\""),
                ),
            ],
            body,
        )
            .into_response(),
    }
}

/// Encode chunk after chunk on the blocking pool and send them, holding a slot (heavy
/// downloads) only while encoding.
async fn pump(mut encoder: Encoder, heavy: Option<Heavy>, tx: mpsc::Sender<Chunk>) {
    let (mut permit, gate) = match heavy {
        Some(h) => (Some(h.permit), Some((h.gate, h.tenant))),
        None => (None, None),
    };
    loop {
        if permit.is_none()
            && let Some((gate, tenant)) = &gate
        {
            match gate.reenter(tenant).await {
                Ok(p) => permit = Some(p),
                Err(e) => {
                    let _ = tx
                        .send(Err(std::io::Error::other(e.problem().detail)))
                        .await;
                    return;
                }
            }
        }
        let step = tokio::task::spawn_blocking(move || {
            let chunk = encoder.next_chunk();
            (encoder, chunk)
        })
        .await;
        let chunk = match step {
            Ok((e, c)) => {
                encoder = e;
                c
            }
            Err(e) => {
                let _ = tx.send(Err(std::io::Error::other(e.to_string()))).await;
                return;
            }
        };
        let bytes = match chunk {
            Ok(Some(b)) => b,
            Ok(None) => return,
            Err(e) => {
                let _ = tx.send(Err(std::io::Error::other(e.to_string()))).await;
                return;
            }
        };
        // Others wait for a slot: give it up, and take a fair turn for the next chunk.
        if let Some((gate, _)) = &gate
            && gate.load().1 > 0
        {
            permit = None;
        }
        match tx.try_reserve() {
            Ok(slot) => slot.send(Ok(bytes)),
            Err(mpsc::error::TrySendError::Full(())) => {
                // A slow client: let others use the slot meanwhile.
                permit = None;
                if tx.send(Ok(bytes)).await.is_err() {
                    return;
                }
            }
            Err(mpsc::error::TrySendError::Closed(())) => return,
        }
    }
}

/// Why a download stopped early.
#[derive(Debug, thiserror::Error)]
enum Stop {
    #[error(
        "samples were evicted from the running session's history during the download; pause \
         the session or download more often with `since`"
    )]
    Overtaken,
    #[error("a sample's energy or momentum is not finite")]
    NonFinite,
    #[error("encoding failed: {0}")]
    Json(#[from] serde_json::Error),
    #[error("MCAP encoding failed: {0}")]
    Mcap(#[from] super::foxglove::mcap::McapError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Start,
    Samples,
    Done,
}

/// The state of one download between chunks.
struct Encoder {
    session: Arc<Session>,
    /// The window's first sample, the next one to encode, and the end (absolute indices).
    start: u64,
    at: u64,
    end: u64,
    evicted: u64,
    /// The window's first chunk, read with the window.
    first: Vec<Sample>,
    encoding: Encoding,
    events: Vec<EventView>,
    /// The CSV's optional columns (found in a first pass).
    parts: Option<CsvParts>,
    phase: Phase,
    /// The live changes, for MCAP (its `events` channel).
    changes: Vec<crate::session::Event>,
    /// The MCAP writer and the pipe its bytes come out of.
    mcap: Option<(Mcap, super::foxglove::mcap::Pipe)>,
}

type Mcap = super::foxglove::mcap::Streamed;

impl Encoder {
    /// Up to [`CHUNK_SAMPLES`] samples from `from` on.
    fn read(&self, from: u64) -> Result<Vec<Sample>, Stop> {
        let want = (self.end.saturating_sub(from) as usize).min(CHUNK_SAMPLES);
        if from == self.start && want <= self.first.len() {
            return Ok(self.first[..want].to_vec());
        }
        self.session
            .history_chunk(from, want)
            .ok_or(Stop::Overtaken)
    }

    fn view(&self, s: &Sample) -> Result<SampleView, Stop> {
        let v = SampleView::of(&self.session.config.inertia, s);
        if v.energy.is_finite() && v.clairaut_momentum.is_finite() {
            Ok(v)
        } else {
            Err(Stop::NonFinite)
        }
    }

    /// The CSV's optional columns: those some sample of the window has (a cheap pass).
    fn csv_parts(&self) -> Result<CsvParts, Stop> {
        let mut parts = CsvParts::default();
        let mut at = self.at;
        while at < self.end {
            let samples = self.read(at)?;
            if samples.is_empty() {
                break;
            }
            at += samples.len() as u64;
            for c in samples.iter().filter_map(|s| s.control.as_ref()) {
                parts.reference |= c.reference.is_some();
                parts.measured |= c.measured.is_some();
            }
        }
        Ok(parts)
    }

    /// The next piece of the body (`None`: the body is complete).
    fn next_chunk(&mut self) -> Result<Option<Bytes>, Stop> {
        let mut buf = Vec::with_capacity(CHUNK_SAMPLES * 512);
        match self.phase {
            Phase::Done => return Ok(None),
            Phase::Start => {
                match self.encoding {
                    Encoding::Json => buf.extend_from_slice(b"{\"samples\":["),
                    Encoding::Mcap => {
                        let changes = std::mem::take(&mut self.changes);
                        let (w, pipe) = super::foxglove::mcap::streamed(&self.session.id, changes)?;
                        buf = pipe.take();
                        self.mcap = Some((w, pipe));
                    }
                    Encoding::Csv => {
                        let parts = self.csv_parts()?;
                        self.parts = Some(parts);
                        buf.extend_from_slice(SampleView::csv_header(parts).as_bytes());
                        buf.push(b'\n');
                    }
                }
                self.phase = Phase::Samples;
                return Ok(Some(Bytes::from(buf)));
            }
            Phase::Samples => {}
        }
        let first = self.at;
        let samples = if self.at < self.end {
            self.read(self.at)?
        } else {
            Vec::new()
        };
        if samples.is_empty() {
            // The end: JSON closes the array and adds the counts and events.
            self.phase = Phase::Done;
            if self.encoding == Encoding::Json {
                buf.extend_from_slice(b"],\"evicted\":");
                buf.extend_from_slice(self.evicted.to_string().as_bytes());
                buf.extend_from_slice(b",\"events\":");
                serde_json::to_writer(&mut buf, &self.events)?;
                buf.push(b'}');
            }
            if let Some((w, pipe)) = self.mcap.take() {
                w.finish()?;
                buf = pipe.take();
            }
            return Ok(Some(Bytes::from(buf)));
        }
        self.at += samples.len() as u64;
        match self.encoding {
            Encoding::Json => {
                for (k, s) in samples.iter().enumerate() {
                    if k > 0 || first > self.start {
                        buf.push(b',');
                    }
                    serde_json::to_writer(&mut buf, &self.view(s)?)?;
                }
            }
            Encoding::Csv => {
                let parts = self.parts.unwrap_or_default();
                let mut text = String::with_capacity(CHUNK_SAMPLES * 256);
                for s in &samples {
                    self.view(s)?.csv_row(parts, &mut text);
                }
                buf.extend_from_slice(text.as_bytes());
            }
            Encoding::Mcap => {
                let views = samples
                    .iter()
                    .map(|s| self.view(s))
                    .collect::<Result<Vec<_>, _>>()?;
                if let Some((w, pipe)) = self.mcap.as_mut() {
                    for v in &views {
                        w.sample(v)?;
                    }
                    buf = pipe.take();
                }
            }
        }
        Ok(Some(Bytes::from(buf)))
    }
}
