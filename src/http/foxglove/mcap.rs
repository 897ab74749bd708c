//! MCAP recordings of a session: the same channels, schemas and messages as the live Foxglove
//! endpoint ([`super::topics`]), with log and publish times = simulated time (ns), written with
//! the official `mcap` crate in zstd-compressed chunks. A [`Recorder`] writes to a file (seeking
//! back to finish it) or to a stream ([`Pipe`]: nothing is buffered beyond the chunk being
//! filled, so a download of any length holds about one chunk).

use std::collections::{BTreeMap, VecDeque};
use std::io::{Seek, Write};
use std::sync::{Arc, Mutex};

use mcap::records::MessageHeader;
use mcap::write::{NoSeek, WriteOptions, Writer};

use super::topics::{self, SceneClock, Topic};
use crate::http::wire::state::SampleView;
use crate::session::Event;

/// Uncompressed bytes per chunk before it is compressed and written.
pub const CHUNK_BYTES: u64 = 512 * 1024;

/// The MCAP profile field (none of the well-known ones: JSON messages).
pub const PROFILE: &str = "";

/// Writes a session's samples and events as MCAP messages.
pub struct Recorder<W: Write + Seek> {
    writer: Writer<W>,
    channels: [u16; 4],
    sequence: u32,
    scene: SceneClock,
    events: VecDeque<Event>,
    samples: u64,
}

/// What an MCAP write failed on.
pub type McapError = mcap::McapError;

impl<W: Write + Seek> Recorder<W> {
    /// A recording of session `id` into `w`; `seekable` false for a stream (a [`Pipe`]).
    /// `events` are the session's live changes, written in time order among the samples.
    pub fn new(
        w: W,
        id: &uuid::Uuid,
        seekable: bool,
        events: Vec<Event>,
    ) -> Result<Self, McapError> {
        let mut writer = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile(PROFILE)
            .library(concat!("gimbald ", env!("CARGO_PKG_VERSION")))
            .disable_seeking(!seekable)
            .create(w)?;
        let mut channels = [0u16; 4];
        for (k, t) in Topic::ALL.into_iter().enumerate() {
            let schema = writer.add_schema(
                t.schema_name(),
                topics::SCHEMA_ENCODING,
                t.schema().as_bytes(),
            )?;
            channels[k] =
                writer.add_channel(schema, &t.name(id), topics::ENCODING, &BTreeMap::new())?;
        }
        let mut events: Vec<Event> = events;
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        Ok(Self {
            writer,
            channels,
            sequence: 0,
            scene: SceneClock::default(),
            events: events.into(),
            samples: 0,
        })
    }

    fn write(&mut self, topic: Topic, t: f64, data: &[u8]) -> Result<(), McapError> {
        let k = Topic::ALL.iter().position(|x| *x == topic).unwrap_or(0);
        let stamp = topics::nanos(t);
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id: self.channels[k],
                sequence: self.sequence,
                log_time: stamp,
                publish_time: stamp,
            },
            data,
        )
    }

    /// Write one sample: the changes made up to its time, then its state and frames, and the
    /// scene when one is due.
    pub fn sample(&mut self, s: &SampleView) -> Result<(), McapError> {
        while self.events.front().is_some_and(|e| e.t <= s.t) {
            if let Some(e) = self.events.pop_front() {
                self.write(Topic::Events, e.t, &topics::event(&e))?;
            }
        }
        self.write(Topic::State, s.t, &topics::state(s))?;
        self.write(Topic::Tf, s.t, &topics::tf(s.t, s.theta, s.phi))?;
        let target = topics::target_of(s);
        if self.scene.due(s.t, target) {
            self.write(Topic::Scene, s.t, &topics::scene(s.t, target))?;
        }
        self.samples += 1;
        Ok(())
    }

    /// A live change to write among the samples (in time order with those still to come).
    pub fn add_event(&mut self, e: Event) {
        let at = self.events.partition_point(|x| x.t <= e.t);
        self.events.insert(at, e);
    }

    /// Samples written so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Write the remaining events, the summary and the footer; the writer's output.
    pub fn finish(mut self) -> Result<W, McapError> {
        while let Some(e) = self.events.pop_front() {
            self.write(Topic::Events, e.t, &topics::event(&e))?;
        }
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// A write-only stream whose bytes are taken out piece by piece ([`Pipe::take`]) to send.
#[derive(Clone, Default)]
pub struct Pipe(Arc<Mutex<Vec<u8>>>);

impl Pipe {
    /// The bytes written since the last take.
    pub fn take(&self) -> Vec<u8> {
        std::mem::take(&mut *self.0.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

impl Write for Pipe {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// A recorder writing to a [`Pipe`].
pub type Streamed = Recorder<NoSeek<Pipe>>;

/// A recorder streaming into a new pipe, and the pipe to take its bytes from.
pub fn streamed(id: &uuid::Uuid, events: Vec<Event>) -> Result<(Streamed, Pipe), McapError> {
    let pipe = Pipe::default();
    let r = Recorder::new(NoSeek::new(pipe.clone()), id, false, events)?;
    Ok((r, pipe))
}
