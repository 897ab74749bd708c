//! The log's writer: formatted lines are appended to one shared buffer and a background thread
//! writes the buffer out, many lines per system call.
//!
//! tracing-appender's non-blocking writer copies every line into its own allocation and sends it
//! over a channel, and its thread wakes for each one. At tens of thousands of access lines a
//! second that cost a request more than the line's formatting: a futex wake per line, and glibc
//! arena-lock contention because each line is freed on a thread other than the one that
//! allocated it. Here a line is a `memcpy` under an uncontended mutex:
//!
//! - The thread is woken only when it is waiting and a line arrives, so an idle server's lines go
//!   out at once.
//! - After a write of at least [`BUSY_BATCH_BYTES`] it pauses [`BUSY_PAUSE`] instead of
//!   waiting, so under load the lines of that pause go out in one write and the request path
//!   makes no system call at all.
//! - Nothing is dropped: a writer that finds [`MAX_BUFFER_BYTES`] waiting blocks until the thread
//!   has taken them.
//! - [`Flush`] (the guard) writes what is left when it is dropped; a line logged after that
//!   is dropped (as with tracing-appender, whose channel is closed by then).

use std::io::Write;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// A batch at least this large means lines are arriving fast: pause before the next write.
pub const BUSY_BATCH_BYTES: usize = 4 * 1024;
/// The pause after a large batch (the longest a line waits under load).
pub const BUSY_PAUSE: Duration = Duration::from_millis(2);
/// Bytes waiting past which a writer blocks until the thread catches up.
pub const MAX_BUFFER_BYTES: usize = 4 * 1024 * 1024;

#[derive(Default)]
struct Buffer {
    bytes: Vec<u8>,
    /// The thread is blocked in `ready.wait` and must be woken for new bytes.
    idle: bool,
    /// The guard has been dropped: write what is left and stop.
    closed: bool,
}

#[derive(Default)]
struct Shared {
    buffer: Mutex<Buffer>,
    /// Signalled when bytes arrive for an idle thread, and at close.
    ready: Condvar,
    /// Signalled when the thread has taken the buffer (for writers blocked on a full one).
    taken: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Buffer> {
        // A writer cannot panic while holding the lock (it only extends a Vec), so a poisoned
        // lock still holds whole lines.
        self.buffer.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The `MakeWriter` handed to tracing-subscriber: cheap to clone, one per subscriber.
#[derive(Clone)]
pub struct LogSink {
    shared: Arc<Shared>,
}

/// Keeps the writing thread; dropping it writes the remaining lines and joins the thread.
pub struct Flush {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl LogSink {
    /// A sink writing to `out` from a thread named `gimbald-log`.
    pub fn new<W: Write + Send + 'static>(out: W) -> (LogSink, Flush) {
        let shared = Arc::new(Shared::default());
        let for_thread = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("gimbald-log".into())
            .spawn(move || drain(&for_thread, out))
            .expect("spawn the log writer thread");
        (
            LogSink {
                shared: Arc::clone(&shared),
            },
            Flush {
                shared,
                thread: Some(thread),
            },
        )
    }

    fn append(&self, line: &[u8]) {
        let mut b = self.shared.lock();
        while b.bytes.len() >= MAX_BUFFER_BYTES && !b.closed {
            b = self.shared.taken.wait(b).unwrap_or_else(|e| e.into_inner());
        }
        if b.closed {
            return;
        }
        b.bytes.extend_from_slice(line);
        if b.idle {
            b.idle = false;
            drop(b);
            self.shared.ready.notify_one();
        }
    }
}

/// The thread's loop: take the whole buffer, write it, repeat; wait only when there is nothing.
fn drain<W: Write>(shared: &Shared, mut out: W) {
    let mut batch = Vec::new();
    loop {
        let closed = {
            let mut b = shared.lock();
            while b.bytes.is_empty() && !b.closed {
                b.idle = true;
                b = shared.ready.wait(b).unwrap_or_else(|e| e.into_inner());
            }
            b.idle = false;
            std::mem::swap(&mut b.bytes, &mut batch);
            b.closed
        };
        shared.taken.notify_all();
        // A failed write (a closed pipe, a full disk) loses those lines; the server goes on.
        let _ = out.write_all(&batch).and_then(|()| out.flush());
        let busy = batch.len() >= BUSY_BATCH_BYTES;
        batch.clear();
        if closed {
            return;
        }
        if busy {
            std::thread::sleep(BUSY_PAUSE);
        }
    }
}

impl Drop for Flush {
    fn drop(&mut self) {
        self.shared.lock().closed = true;
        self.shared.ready.notify_one();
        self.shared.taken.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// One event's writer: tracing-subscriber formats the whole line first and writes it with one
/// `write_all`, so each line lands in the buffer whole.
pub struct Line<'a>(&'a LogSink);

impl Write for Line<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.append(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogSink {
    type Writer = Line<'a>;

    fn make_writer(&'a self) -> Self::Writer {
        Line(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `Write` into a shared Vec, counting the writes (system calls, for a real file); while
    /// `gate` is closed a write waits, as a slow terminal or disk would.
    #[derive(Clone, Default)]
    struct Capture {
        bytes: Arc<Mutex<Vec<u8>>>,
        writes: Arc<Mutex<usize>>,
        gate: Arc<(Mutex<bool>, Condvar)>,
    }

    impl Capture {
        fn open_gate(&self) {
            *self.gate.0.lock().unwrap() = true;
            self.gate.1.notify_all();
        }
    }

    impl Write for Capture {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let (open, cv) = &*self.gate;
            let _open = cv.wait_while(open.lock().unwrap(), |o| !*o).unwrap();
            self.bytes.lock().unwrap().extend_from_slice(buf);
            *self.writes.lock().unwrap() += 1;
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn lines_from_many_threads_arrive_whole_in_order_and_all_by_the_guards_drop() {
        let cap = Capture::default();
        let (sink, flush) = LogSink::new(cap.clone());
        // 4 x 5,000 lines of ~40-140 bytes: below MAX_BUFFER_BYTES, so no writer blocks.
        const THREADS: usize = 4;
        const LINES: usize = 5_000;
        std::thread::scope(|s| {
            for t in 0..THREADS {
                let sink = sink.clone();
                s.spawn(move || {
                    for i in 0..LINES {
                        let pad = "x".repeat(i % 97);
                        let line = format!("{{\"thread\":{t},\"line\":{i},\"pad\":\"{pad}\"}}\n");
                        sink.make_writer_line().write_all(line.as_bytes()).unwrap();
                    }
                });
            }
        });
        // The output was stuck (at most the first batch is in its write) while every line came
        // in: the rest must go out in one more write.
        cap.open_gate();
        drop(flush);
        let text = String::from_utf8(cap.bytes.lock().unwrap().clone()).unwrap();
        let mut next = [0usize; THREADS];
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).expect("a whole line");
            let (t, i) = (
                v["thread"].as_u64().unwrap() as usize,
                v["line"].as_u64().unwrap() as usize,
            );
            assert_eq!(i, next[t], "thread {t}'s lines out of order");
            assert_eq!(v["pad"].as_str().unwrap().len(), i % 97);
            next[t] += 1;
        }
        assert_eq!(next, [LINES; THREADS], "every line written");
        let writes = *cap.writes.lock().unwrap();
        assert!(
            writes <= 2,
            "{writes} writes for {} lines: not batched",
            THREADS * LINES
        );
    }

    #[test]
    fn an_idle_sinks_line_is_written_without_waiting_for_more() {
        let cap = Capture::default();
        cap.open_gate();
        let (sink, _flush) = LogSink::new(cap.clone());
        sink.make_writer_line().write_all(b"one\n").unwrap();
        let t0 = std::time::Instant::now();
        while cap.bytes.lock().unwrap().is_empty() {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "the line never went out"
            );
            std::thread::yield_now();
        }
        assert_eq!(&*cap.bytes.lock().unwrap(), b"one\n");
    }

    impl LogSink {
        fn make_writer_line(&self) -> Line<'_> {
            Line(self)
        }
    }
}
