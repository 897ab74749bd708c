//! Load test for gimbald: many sessions running in real time, one websocket stream each.
//!
//! Creates N sessions (bounded concurrency), starts each at rate 1, opens
//! `GET /v1/sessions/{id}/stream?hz=H` for each, and after a warm-up measures delivered
//! frames/s, per-frame delay (local wall clock at receipt minus the frame's `wall_time`),
//! server-reported `dropped` frames, `seq` gaps, early closes and the server's RSS.
//! Prints one progress line per second, a human-readable summary and one
//! `SUMMARY {json}` line for scripts. Deletes its sessions at the end unless `--keep`.
//!
//! Run: `cargo run --release --example load -- --sessions 500 --hz 60 --duration 30`
//!
//! Two more modes measure the store (`steps.rs`): `--mode steps` (acknowledged steps per second
//! and their latency, one client per session) and `--mode fill` (sessions with full histories,
//! to time a restore); `scripts/store_bench.sh` runs them against the default store and
//! `--ephemeral`.

mod foxglove;
mod steps;

use std::collections::BTreeMap;
use std::error::Error as StdError;
use std::fmt::Write as _;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio::sync::{Semaphore, mpsc};
use tokio::task::JoinSet;
use tokio_tungstenite::tungstenite::{self, Message, protocol::WebSocketConfig};

const USAGE: &str = "\
load: load test for gimbald (sessions running in real time, one websocket stream each)

USAGE:
    load [OPTIONS]

OPTIONS:
    --mode MODE                  stream (default): sessions running, one stream each;
                                 steps: --sessions clients each stepping its own session by
                                 1 interval per request (acks/s, latency p50/p99);
                                 fill: --sessions sessions stepped to full histories (kept)
    --url URL                    server base URL              [default: http://127.0.0.1:8080]
    --sessions N                 sessions (= streams) to open [default: 100]
    --hz HZ                      stream rate per session      [default: 60]
    --duration SECS              measurement time             [default: 30]
    --warmup SECS                time between setup and measurement [default: 3]
    --pid PID                    server pid for RSS sampling  [default: the process named
                                 `gimbald` (if several, the one listening on the URL's port)]
    --connect-concurrency N      parallel create/run/connect/delete requests [default: 64]
    --run-retries N              a run refused with 503 and Retry-After is asked again after
                                 that delay (at most 5 s), up to N times (as a client told to
                                 retry would); retries are counted in the summary [default: 0]
    --threads N                  tokio worker threads of this tool [default: 2]
    --foxglove N                 also N Foxglove clients (/v1/foxglove), each subscribed to the
                                 state of every session, measured in the same run [default: 0]
    --keep                       do not delete the sessions at the end
    -h, --help                   print this help

The server caps sessions (default 256); start it with `--max-sessions 2000` for larger runs.
With authentication on (the default), set GIMBALD_TOKEN to a token: every request sends it.
Delay = local wall clock at receipt minus the frame's `wall_time` (same machine assumed).
Output: one progress line per second, a summary, and `SUMMARY {json}` on one line.
Exit status: 0 if a measurement ran, 1 on a fatal error, 2 on bad arguments.";

/// A running session publishes a state per runner tick (10 ms): what a Foxglove subscription gets.
const RUNNER_HZ: f64 = 100.0;

/// Delay histogram: 10 µs buckets up to 1 s, plus one overflow bucket.
const BUCKET_US: u64 = 10;
const NBUCKETS: usize = 100_000;

/// Set once the `SUMMARY` line is out, so that early failures still print one.
static SUMMARY_PRINTED: AtomicBool = AtomicBool::new(false);

// ---------------------------------------------------------------------------------------------
// Arguments

#[derive(Debug, Clone)]
struct Args {
    url: String,
    sessions: usize,
    hz: f64,
    duration: u64,
    warmup: u64,
    pid: Option<u32>,
    concurrency: usize,
    threads: usize,
    keep: bool,
    mode: String,
    foxglove: usize,
    run_retries: u32,
}

fn parse_args(argv: &[String]) -> Result<Option<Args>, String> {
    let mut a = Args {
        url: "http://127.0.0.1:8080".into(),
        sessions: 100,
        hz: 60.0,
        duration: 30,
        warmup: 3,
        pid: None,
        concurrency: 64,
        threads: 2,
        keep: false,
        mode: "stream".into(),
        foxglove: 0,
        run_retries: 0,
    };
    let mut it = argv.iter();
    while let Some(arg) = it.next() {
        let (key, inline) = match arg.split_once('=') {
            Some((k, v)) if k.starts_with("--") => (k, Some(v.to_string())),
            _ => (arg.as_str(), None),
        };
        if matches!(key, "-h" | "--help") {
            return Ok(None);
        }
        if key == "--keep" {
            if inline.is_some() {
                return Err("--keep takes no value".into());
            }
            a.keep = true;
            continue;
        }
        let known = [
            "--mode",
            "--url",
            "--sessions",
            "--hz",
            "--duration",
            "--warmup",
            "--pid",
            "--connect-concurrency",
            "--threads",
            "--foxglove",
            "--run-retries",
        ];
        if !known.contains(&key) {
            return Err(format!("unknown argument `{arg}`"));
        }
        let val = match inline {
            Some(v) => v,
            None => it
                .next()
                .cloned()
                .ok_or_else(|| format!("{key} needs a value"))?,
        };
        let bad = |what: &str| format!("{key}: expected {what}, got `{val}`");
        match key {
            "--mode" => {
                if !matches!(val.as_str(), "stream" | "steps" | "fill") {
                    return Err(bad("stream, steps or fill"));
                }
                a.mode = val.clone()
            }
            "--url" => a.url = val.clone(),
            "--sessions" => {
                a.sessions = val
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| bad("a positive integer"))?
            }
            "--hz" => {
                a.hz = val
                    .parse()
                    .ok()
                    .filter(|h: &f64| h.is_finite() && *h > 0.0)
                    .ok_or_else(|| bad("a positive number"))?
            }
            "--duration" => {
                a.duration = val
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| bad("a positive integer number of seconds"))?
            }
            "--warmup" => {
                a.warmup = val
                    .parse()
                    .map_err(|_| bad("an integer number of seconds"))?
            }
            "--pid" => a.pid = Some(val.parse().map_err(|_| bad("a process id"))?),
            "--connect-concurrency" => {
                a.concurrency = val
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| bad("a positive integer"))?
            }
            "--foxglove" => a.foxglove = val.parse().map_err(|_| bad("a number of clients"))?,
            "--run-retries" => {
                a.run_retries = val.parse().map_err(|_| bad("a number of retries"))?
            }
            "--threads" => {
                a.threads = val
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| bad("a positive integer"))?
            }
            _ => unreachable!("checked against `known`"),
        }
    }
    a.url = normalize_url(&a.url)?;
    Ok(Some(a))
}

/// `host:port` or `http://host:port/` -> `http://host:port` (no trailing slash).
fn normalize_url(url: &str) -> Result<String, String> {
    let url = url.trim().trim_end_matches('/');
    let url = if url.contains("://") {
        url.to_string()
    } else {
        format!("http://{url}")
    };
    if !url.starts_with("http://") {
        return Err(format!(
            "--url: only http:// is supported (this tool is built without TLS), got `{url}`"
        ));
    }
    if url.len() <= "http://".len() {
        return Err("--url: missing host".into());
    }
    Ok(url)
}

// ---------------------------------------------------------------------------------------------
// Shared counters (written by the stream tasks, drained once per second by the main task)

struct Shared {
    hist: Box<[AtomicU64]>,
    frames: AtomicU64,
    delay_sum_us: AtomicU64,
    max_us: AtomicU64,
    dropped: AtomicU64,
    seq_gaps: AtomicU64,
    seq_regressions: AtomicU64,
    negative: AtomicU64,
    non_state: AtomicU64,
    malformed: AtomicU64,
    open: AtomicUsize,
    closed_early: AtomicU64,
    stop: AtomicBool,
    cap_hit: AtomicBool,
    /// Runs asked again after a 503 with Retry-After (`--run-retries`).
    run_retries: AtomicU64,
    errors: Mutex<BTreeMap<String, u64>>,
    /// Frames received per open stream (for fairness: min/median/max per stream).
    per_stream: Mutex<Vec<Arc<AtomicU64>>>,
}

impl Shared {
    fn new() -> Self {
        Self {
            hist: (0..=NBUCKETS).map(|_| AtomicU64::new(0)).collect(),
            frames: AtomicU64::new(0),
            delay_sum_us: AtomicU64::new(0),
            max_us: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            seq_gaps: AtomicU64::new(0),
            seq_regressions: AtomicU64::new(0),
            negative: AtomicU64::new(0),
            non_state: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
            open: AtomicUsize::new(0),
            closed_early: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            cap_hit: AtomicBool::new(false),
            run_retries: AtomicU64::new(0),
            errors: Mutex::new(BTreeMap::new()),
            per_stream: Mutex::new(Vec::new()),
        }
    }

    fn error(&self, msg: String) {
        if let Ok(mut m) = self.errors.lock() {
            *m.entry(msg).or_insert(0) += 1;
        }
    }

    #[inline]
    fn record_delay(&self, delay_s: f64) {
        let d = if delay_s < 0.0 {
            self.negative.fetch_add(1, Relaxed);
            0.0
        } else {
            delay_s
        };
        // Clamped (~12 days) so that sums cannot overflow on garbage timestamps.
        let us = ((d * 1e6) as u64).min(1 << 40);
        let idx = ((us / BUCKET_US) as usize).min(NBUCKETS);
        self.hist[idx].fetch_add(1, Relaxed);
        self.delay_sum_us.fetch_add(us, Relaxed);
        self.max_us.fetch_max(us, Relaxed);
    }

    /// Move everything counted since the last call into `w` (and return it as the new window).
    fn drain(&self, w: &mut Window) {
        w.clear();
        w.frames = self.frames.swap(0, Relaxed);
        for (dst, src) in w.hist.iter_mut().zip(self.hist.iter()) {
            if src.load(Relaxed) != 0 {
                *dst = src.swap(0, Relaxed);
            }
        }
        w.samples = w.hist.iter().sum();
        w.delay_sum_us = self.delay_sum_us.swap(0, Relaxed);
        w.max_us = self.max_us.swap(0, Relaxed);
        w.dropped = self.dropped.swap(0, Relaxed);
        w.seq_gaps = self.seq_gaps.swap(0, Relaxed);
        w.seq_regressions = self.seq_regressions.swap(0, Relaxed);
        w.negative = self.negative.swap(0, Relaxed);
        w.non_state = self.non_state.swap(0, Relaxed);
        w.malformed = self.malformed.swap(0, Relaxed);
    }
}

/// Counters of one time window (a second, or the whole measurement).
#[derive(Clone)]
struct Window {
    hist: Vec<u64>,
    samples: u64,
    frames: u64,
    delay_sum_us: u64,
    max_us: u64,
    dropped: u64,
    seq_gaps: u64,
    seq_regressions: u64,
    negative: u64,
    non_state: u64,
    malformed: u64,
}

impl Window {
    fn new() -> Self {
        Self {
            hist: vec![0; NBUCKETS + 1],
            samples: 0,
            frames: 0,
            delay_sum_us: 0,
            max_us: 0,
            dropped: 0,
            seq_gaps: 0,
            seq_regressions: 0,
            negative: 0,
            non_state: 0,
            malformed: 0,
        }
    }

    fn clear(&mut self) {
        self.hist.iter_mut().for_each(|b| *b = 0);
        self.samples = 0;
        self.frames = 0;
        self.delay_sum_us = 0;
        self.max_us = 0;
        self.dropped = 0;
        self.seq_gaps = 0;
        self.seq_regressions = 0;
        self.negative = 0;
        self.non_state = 0;
        self.malformed = 0;
    }

    fn add(&mut self, o: &Window) {
        for (a, b) in self.hist.iter_mut().zip(&o.hist) {
            *a += b;
        }
        self.samples += o.samples;
        self.frames += o.frames;
        self.delay_sum_us = self.delay_sum_us.saturating_add(o.delay_sum_us);
        self.max_us = self.max_us.max(o.max_us);
        self.dropped += o.dropped;
        self.seq_gaps += o.seq_gaps;
        self.seq_regressions += o.seq_regressions;
        self.negative += o.negative;
        self.non_state += o.non_state;
        self.malformed += o.malformed;
    }

    /// Delay quantile in ms: upper edge of the bucket holding it, capped at the exact maximum.
    fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.samples == 0 {
            return None;
        }
        let target = ((q * self.samples as f64).ceil() as u64).clamp(1, self.samples);
        let mut cum = 0;
        for (i, &n) in self.hist.iter().enumerate() {
            cum += n;
            if cum >= target {
                let us = if i == NBUCKETS {
                    self.max_us
                } else {
                    ((i as u64 + 1) * BUCKET_US).min(self.max_us)
                };
                return Some(us as f64 / 1000.0);
            }
        }
        Some(self.max_us as f64 / 1000.0)
    }

    fn max_ms(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.max_us as f64 / 1000.0)
    }

    fn mean_ms(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.delay_sum_us as f64 / self.samples as f64 / 1000.0)
    }
}

// ---------------------------------------------------------------------------------------------
// Frame scanning (no full JSON parse on the receive path)

/// The text right after `"key"` and its colon, or None.
fn after_key<'a>(s: &'a str, key: &str) -> Option<&'a str> {
    let mut from = 0;
    while let Some(pos) = s[from..].find(key) {
        let start = from + pos;
        let end = start + key.len();
        let rest = s[end..].trim_start();
        if let Some(v) = rest.strip_prefix(':') {
            return Some(v.trim_start());
        }
        from = end;
    }
    None
}

fn number_prefix(s: &str) -> &str {
    let n = s
        .bytes()
        .take_while(|b| matches!(b, b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E'))
        .count();
    &s[..n]
}

struct StateFrame {
    seq: Option<u64>,
    wall_time: Option<f64>,
    dropped: Option<u64>,
}

/// None for frames that are not `"type":"state"` (ack, error, ...).
fn scan_frame(s: &str) -> Option<StateFrame> {
    let ty = after_key(s, "\"type\"")?;
    if !ty.starts_with("\"state\"") {
        return None;
    }
    Some(StateFrame {
        seq: after_key(s, "\"seq\"").and_then(|v| number_prefix(v).parse().ok()),
        wall_time: after_key(s, "\"wall_time\"").and_then(|v| number_prefix(v).parse().ok()),
        dropped: after_key(s, "\"dropped\"").and_then(|v| number_prefix(v).parse().ok()),
    })
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

// ---------------------------------------------------------------------------------------------
// Error text

/// An error and its sources on one line.
fn chain(e: &dyn StdError) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            let _ = write!(s, ": {t}");
        }
        cur = c.source();
    }
    if s.contains("Too many open files") {
        s.push_str(" (raise `ulimit -n`)");
    }
    s
}

fn reqwest_err(e: reqwest::Error) -> String {
    chain(&e.without_url())
}

fn ws_err(e: &tungstenite::Error) -> String {
    match e {
        tungstenite::Error::Http(resp) => {
            let body = resp
                .body()
                .as_ref()
                .map(|b| {
                    String::from_utf8_lossy(b)
                        .chars()
                        .take(200)
                        .collect::<String>()
                })
                .unwrap_or_default();
            format!("websocket upgrade refused: HTTP {} {}", resp.status(), body)
        }
        other => chain(other),
    }
}

/// `HTTP 4xx: detail` from a problem+json (or any) body.
async fn http_status_err(resp: reqwest::Response) -> String {
    let status = resp.status();
    let text = resp.text().await.unwrap_or_default();
    let detail = serde_json::from_str::<Value>(&text)
        .ok()
        .and_then(|v| {
            v.get("detail")
                .or_else(|| v.get("title"))
                .and_then(|d| d.as_str().map(str::to_string))
        })
        .unwrap_or_else(|| text.chars().take(200).collect());
    format!("HTTP {status}: {detail}")
}

// ---------------------------------------------------------------------------------------------
// One session: create, run, stream

struct Ctx {
    client: reqwest::Client,
    base: String,
    ws_base: String,
    hz: f64,
    body: Value,
    run_retries: u32,
    sem: Arc<Semaphore>,
    shared: Arc<Shared>,
}

enum Setup {
    /// Not attempted (the cap was hit earlier).
    Skipped,
    CreateFailed,
    /// Created (id), but run or connect failed.
    Partial(String),
    Streaming(String),
}

async fn session_task(ctx: Arc<Ctx>, done: mpsc::UnboundedSender<Setup>) {
    let sh = &ctx.shared;
    let Ok(permit) = ctx.sem.clone().acquire_owned().await else {
        let _ = done.send(Setup::Skipped);
        return;
    };
    if sh.cap_hit.load(Relaxed) || sh.stop.load(Relaxed) {
        let _ = done.send(Setup::Skipped);
        return;
    }

    // Create.
    let url = format!("{}/v1/sessions", ctx.base);
    let id = match ctx.client.post(&url).json(&ctx.body).send().await {
        Ok(r) if r.status().is_success() => match r.json::<Value>().await {
            Ok(v) => match v.get("id").and_then(Value::as_str) {
                Some(id) => id.to_string(),
                None => {
                    sh.error("create: response has no \"id\"".into());
                    let _ = done.send(Setup::CreateFailed);
                    return;
                }
            },
            Err(e) => {
                sh.error(format!("create: bad response body: {}", reqwest_err(e)));
                let _ = done.send(Setup::CreateFailed);
                return;
            }
        },
        Ok(r) => {
            let cap = r.status() == reqwest::StatusCode::CONFLICT;
            if cap {
                sh.cap_hit.store(true, Relaxed);
            }
            let msg = http_status_err(r).await;
            sh.error(if cap {
                format!("create: SESSION CAP REACHED ({msg})")
            } else {
                format!("create: {msg}")
            });
            let _ = done.send(Setup::CreateFailed);
            return;
        }
        Err(e) => {
            sh.error(format!("create: {}", reqwest_err(e)));
            let _ = done.send(Setup::CreateFailed);
            return;
        }
    };

    // Run at rate 1 (asked again after a 503's Retry-After, up to --run-retries times).
    let url = format!("{}/v1/sessions/{id}/run", ctx.base);
    let mut retries = 0;
    let run = loop {
        let r = ctx
            .client
            .post(&url)
            .json(&json!({"rate": 1.0}))
            .send()
            .await;
        let wait = match &r {
            Ok(r) if r.status() == reqwest::StatusCode::SERVICE_UNAVAILABLE => r
                .headers()
                .get(reqwest::header::RETRY_AFTER)
                .and_then(|v| v.to_str().ok()?.trim().parse::<f64>().ok())
                .filter(|w| w.is_finite() && *w >= 0.0),
            _ => None,
        };
        match wait {
            Some(w) if retries < ctx.run_retries && !sh.stop.load(Relaxed) => {
                retries += 1;
                sh.run_retries.fetch_add(1, Relaxed);
                tokio::time::sleep(Duration::from_secs_f64(w.min(5.0))).await;
            }
            _ => break r,
        }
    };
    match run {
        Ok(r) if r.status().is_success() => {}
        Ok(r) => {
            sh.error(format!("run: {}", http_status_err(r).await));
            let _ = done.send(Setup::Partial(id));
            return;
        }
        Err(e) => {
            sh.error(format!("run: {}", reqwest_err(e)));
            let _ = done.send(Setup::Partial(id));
            return;
        }
    }

    // Stream.
    let url = format!("{}/v1/sessions/{id}/stream?hz={}", ctx.ws_base, ctx.hz);
    let config = WebSocketConfig::default()
        .read_buffer_size(8 * 1024)
        .write_buffer_size(0);
    let mut request = match tungstenite::client::IntoClientRequest::into_client_request(url) {
        Ok(r) => r,
        Err(e) => {
            sh.error(format!("connect: {}", ws_err(&e)));
            let _ = done.send(Setup::Partial(id));
            return;
        }
    };
    if let Some(v) = bearer() {
        request.headers_mut().insert("authorization", v);
    }
    let connect = tokio_tungstenite::connect_async_with_config(request, Some(config), true);
    let mut ws = match tokio::time::timeout(Duration::from_secs(15), connect).await {
        Ok(Ok((ws, _resp))) => ws,
        Ok(Err(e)) => {
            sh.error(format!("connect: {}", ws_err(&e)));
            let _ = done.send(Setup::Partial(id));
            return;
        }
        Err(_) => {
            sh.error("connect: timed out after 15 s".into());
            let _ = done.send(Setup::Partial(id));
            return;
        }
    };
    drop(permit);
    sh.open.fetch_add(1, Relaxed);
    let my_frames = Arc::new(AtomicU64::new(0));
    if let Ok(mut v) = sh.per_stream.lock() {
        v.push(my_frames.clone());
    }
    let _ = done.send(Setup::Streaming(id));

    // Receive until told to stop.
    let mut last_seq: Option<u64> = None;
    let early = loop {
        let msg = ws.next().await;
        let now = unix_now();
        if sh.stop.load(Relaxed) {
            break None;
        }
        match msg {
            Some(Ok(Message::Text(t))) => match scan_frame(t.as_str()) {
                Some(f) => {
                    sh.frames.fetch_add(1, Relaxed);
                    my_frames.fetch_add(1, Relaxed);
                    match f.wall_time {
                        Some(w) => sh.record_delay(now - w),
                        None => {
                            sh.malformed.fetch_add(1, Relaxed);
                        }
                    }
                    if let Some(d) = f.dropped.filter(|&d| d > 0) {
                        sh.dropped.fetch_add(d, Relaxed);
                    }
                    if let Some(s) = f.seq {
                        if let Some(prev) = last_seq {
                            if s > prev.saturating_add(1) {
                                sh.seq_gaps.fetch_add(s - prev - 1, Relaxed);
                            } else if s <= prev {
                                sh.seq_regressions.fetch_add(1, Relaxed);
                            }
                        }
                        last_seq = Some(s);
                    } else {
                        sh.malformed.fetch_add(1, Relaxed);
                    }
                }
                None => {
                    sh.non_state.fetch_add(1, Relaxed);
                }
            },
            Some(Ok(Message::Binary(_))) => {
                sh.non_state.fetch_add(1, Relaxed);
            }
            Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => {}
            Some(Ok(Message::Close(frame))) => {
                break Some(match frame {
                    Some(f) => format!("closed by server: code {} {}", f.code, f.reason),
                    None => "closed by server".to_string(),
                });
            }
            Some(Err(e)) => break Some(ws_err(&e)),
            None => break Some("connection ended".to_string()),
        }
    };
    sh.open.fetch_sub(1, Relaxed);
    match early {
        Some(reason) => {
            sh.closed_early.fetch_add(1, Relaxed);
            sh.error(format!("stream: {reason}"));
        }
        None => {
            let _ = tokio::time::timeout(Duration::from_secs(1), ws.close(None)).await;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Server RSS

fn read_rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn url_port(base: &str) -> u16 {
    let hostport = base
        .trim_start_matches("http://")
        .split('/')
        .next()
        .unwrap_or("");
    let port = if hostport.starts_with('[') {
        hostport.split_once("]:").map(|(_, p)| p)
    } else {
        hostport.rsplit_once(':').map(|(_, p)| p)
    };
    port.and_then(|p| p.parse().ok()).unwrap_or(80)
}

/// Inodes of sockets listening on `port` (IPv4 and IPv6).
fn listening_inodes(port: u16) -> Vec<String> {
    let mut out = Vec::new();
    for f in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(s) = std::fs::read_to_string(f) else {
            continue;
        };
        for line in s.lines().skip(1) {
            let cols: Vec<&str> = line.split_whitespace().collect();
            if cols.len() < 10 || cols[3] != "0A" {
                continue;
            }
            let p = cols[1]
                .rsplit_once(':')
                .and_then(|(_, p)| u16::from_str_radix(p, 16).ok());
            if p == Some(port) {
                out.push(format!("socket:[{}]", cols[9]));
            }
        }
    }
    out
}

fn holds_socket(pid: u32, inodes: &[String]) -> bool {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return false;
    };
    dir.flatten().any(|e| {
        std::fs::read_link(e.path())
            .map(|l| inodes.iter().any(|i| l.as_os_str() == i.as_str()))
            .unwrap_or(false)
    })
}

/// The gimbald pid: the only process named `gimbald`, or the one listening on our port.
fn find_server_pid(base: &str) -> Result<u32, String> {
    let mut cands = Vec::new();
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
                continue;
            };
            if std::fs::read_to_string(format!("/proc/{pid}/comm"))
                .map(|c| c.trim_end() == "gimbald")
                .unwrap_or(false)
            {
                cands.push(pid);
            }
        }
    }
    cands.sort_unstable();
    match cands.len() {
        0 => Err("no process named `gimbald` found".into()),
        1 => Ok(cands[0]),
        _ => {
            let inodes = listening_inodes(url_port(base));
            let owners: Vec<u32> = cands
                .iter()
                .copied()
                .filter(|&p| holds_socket(p, &inodes))
                .collect();
            if owners.len() == 1 {
                Ok(owners[0])
            } else {
                Err(format!(
                    "several `gimbald` processes ({cands:?}) and none uniquely listens on port {}; pass --pid",
                    url_port(base)
                ))
            }
        }
    }
}

fn bump(r: Option<u64>, rss_max: &mut Option<u64>) {
    if let Some(r) = r {
        *rss_max = Some(rss_max.map_or(r, |m| m.max(r)));
    }
}

fn fmt_rss(kb: Option<u64>) -> String {
    match kb {
        Some(kb) => format!("{:.1} MiB", kb as f64 / 1024.0),
        None => "n/a".into(),
    }
}

fn fmt_ms(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{v:.2} ms"),
        None => "n/a".into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Main

/// `Authorization: Bearer $GIMBALD_TOKEN`, when that is set.
fn bearer() -> Option<reqwest::header::HeaderValue> {
    let t = std::env::var("GIMBALD_TOKEN")
        .ok()
        .filter(|t| !t.is_empty())?;
    format!("Bearer {t}").parse().ok()
}

/// Default headers of every HTTP request of the tool.
fn auth_headers() -> reqwest::header::HeaderMap {
    let mut h = reqwest::header::HeaderMap::new();
    if let Some(v) = bearer() {
        h.insert(reqwest::header::AUTHORIZATION, v);
    }
    h
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let args = match parse_args(&argv) {
        Ok(Some(a)) => a,
        Ok(None) => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("error: {e}\n\nRun with --help for usage.");
            return ExitCode::from(2);
        }
    };
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(args.threads)
        .max_blocking_threads(4)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let outcome = rt.block_on(async move {
        let client = reqwest::Client::builder()
            .default_headers(auth_headers())
            .connect_timeout(Duration::from_secs(5))
            .timeout(Duration::from_secs(60))
            .build()
            .map_err(|e| format!("cannot build the HTTP client: {}", reqwest_err(e)))?;
        match args.mode.as_str() {
            "steps" => {
                let base = args.url.clone();
                steps::steps(
                    client,
                    base,
                    args.sessions,
                    args.warmup,
                    args.duration,
                    args.keep,
                )
                .await
            }
            "fill" => steps::fill(client, args.url.clone(), args.sessions, args.concurrency).await,
            _ => run(args).await,
        }
    });
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !SUMMARY_PRINTED.load(Relaxed) {
                println!("SUMMARY {}", json!({ "error": e }));
            }
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn per_stream_snapshot(shared: &Shared) -> Vec<u64> {
    shared
        .per_stream
        .lock()
        .map(|v| v.iter().map(|c| c.load(Relaxed)).collect())
        .unwrap_or_default()
}

/// Frames per stream during the measurement: (min, median, max, streams with none).
/// Streams opened before the measurement only (all of them, since setup precedes it).
fn fairness(start: &[u64], end: &[u64]) -> Option<(u64, u64, u64, usize)> {
    let mut d: Vec<u64> = start
        .iter()
        .zip(end)
        .map(|(a, b)| b.saturating_sub(*a))
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    let zero = d.iter().take_while(|&&x| x == 0).count();
    Some((d[0], d[d.len() / 2], d[d.len() - 1], zero))
}

fn print_errors(shared: &Shared) {
    if let Ok(m) = shared.errors.lock()
        && !m.is_empty()
    {
        println!("errors (count x message):");
        for (msg, n) in m.iter() {
            println!("  {n:>6} x {msg}");
        }
    }
}

async fn delete_all(ctx: &Arc<Ctx>, ids: Vec<String>) -> (u64, u64) {
    let mut set = JoinSet::new();
    for id in ids {
        let ctx = ctx.clone();
        set.spawn(async move {
            let _permit = ctx.sem.acquire().await.ok()?;
            let url = format!("{}/v1/sessions/{id}", ctx.base);
            match ctx.client.delete(&url).send().await {
                Ok(r) if r.status().is_success() => Some(()),
                Ok(r) => {
                    ctx.shared
                        .error(format!("delete: {}", http_status_err(r).await));
                    None
                }
                Err(e) => {
                    ctx.shared.error(format!("delete: {}", reqwest_err(e)));
                    None
                }
            }
        });
    }
    let (mut ok, mut failed) = (0, 0);
    while let Some(r) = set.join_next().await {
        match r {
            Ok(Some(())) => ok += 1,
            _ => failed += 1,
        }
    }
    (ok, failed)
}

async fn run(args: Args) -> Result<(), String> {
    let client = reqwest::Client::builder()
        .default_headers(auth_headers())
        .connect_timeout(Duration::from_secs(5))
        .timeout(Duration::from_secs(30))
        .build()
        .map_err(|e| format!("cannot build the HTTP client: {}", reqwest_err(e)))?;
    let base = args.url.clone();
    let ws_base = format!("ws://{}", &base["http://".len()..]);

    // Preflight: is anybody there, and how many sessions may we create?
    let list = client
        .get(format!("{base}/v1/sessions"))
        .send()
        .await
        .map_err(|e| {
            format!(
                "cannot reach gimbald at {base}: {} (is the server running?)",
                reqwest_err(e)
            )
        })?;
    if list.status().is_success() {
        if let Ok(v) = list.json::<Value>().await {
            let max = v.get("max_sessions").and_then(Value::as_u64);
            let existing = v.get("sessions").and_then(Value::as_array).map(Vec::len);
            if let (Some(max), Some(existing)) = (max, existing) {
                println!("server: {existing} existing sessions, cap {max}");
                if existing as u64 + args.sessions as u64 > max {
                    println!(
                        "WARNING: {} sessions requested but only {} fit under the server cap ({max}); \
                         restart gimbald with --max-sessions {} (or more)",
                        args.sessions,
                        max.saturating_sub(existing as u64),
                        existing as u64 + args.sessions as u64
                    );
                }
            }
        }
    } else {
        println!(
            "note: GET /v1/sessions answered {}; continuing",
            list.status()
        );
    }

    let pid = match args.pid {
        Some(p) => Some(p),
        None => match find_server_pid(&base) {
            Ok(p) => Some(p),
            Err(e) => {
                println!("note: RSS not sampled: {e}");
                None
            }
        },
    };
    let rss = || pid.and_then(read_rss_kb);
    let rss_start = rss();
    if let Some(p) = pid {
        if rss_start.is_none() {
            println!("note: cannot read /proc/{p}/status; RSS not sampled");
        } else {
            println!("server pid {p}, RSS {}", fmt_rss(rss_start));
        }
    }
    let mut rss_max = rss_start;

    let shared = Arc::new(Shared::new());
    let ctx = Arc::new(Ctx {
        client,
        base: base.clone(),
        ws_base,
        hz: args.hz,
        run_retries: args.run_retries,
        body: json!({
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.001},
            // 2 s of history at 1 kHz: the ring buffers fill during the warm-up, so the server's
            // memory is flat while measuring (the default, 10,000 samples, would take 10 s).
            "history_capacity": 2000,
            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
            "reference": {
                "type": "sinusoid",
                "center": {"theta": 0, "phi": 0},
                "amplitude": {"theta": 0.5, "phi": 0.2},
                "frequency_hz": {"theta": 0.2, "phi": 0.1},
                "phase": {"theta": 0, "phi": 0}
            }
        }),
        sem: Arc::new(Semaphore::new(args.concurrency)),
        shared: shared.clone(),
    });

    // Setup: create, run, connect (bounded by the semaphore inside each task).
    println!(
        "setup: {} sessions at {} Hz against {base} (concurrency {}, {} threads)",
        args.sessions, args.hz, args.concurrency, args.threads
    );
    let setup_t0 = Instant::now();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut tasks = JoinSet::new();
    for _ in 0..args.sessions {
        tasks.spawn(session_task(ctx.clone(), tx.clone()));
    }
    drop(tx);
    let mut ids = Vec::new();
    let (mut streaming, mut create_failed, mut partial, mut skipped) = (0usize, 0usize, 0, 0);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    let mut received = 0;
    while received < args.sessions {
        tokio::select! {
            r = rx.recv() => match r {
                Some(Setup::Streaming(id)) => { ids.push(id); streaming += 1; received += 1; }
                Some(Setup::Partial(id)) => { ids.push(id); partial += 1; received += 1; }
                Some(Setup::CreateFailed) => { create_failed += 1; received += 1; }
                Some(Setup::Skipped) => { skipped += 1; received += 1; }
                None => break,
            },
            _ = tick.tick() => {
                let r = rss();
                bump(r, &mut rss_max);
                println!(
                    "[setup {:>4.0}s] created {}/{}  streaming {}  failed {}  rss {}",
                    setup_t0.elapsed().as_secs_f64(),
                    ids.len(), args.sessions, streaming,
                    create_failed + partial + skipped, fmt_rss(r)
                );
            }
        }
    }
    let setup_s = setup_t0.elapsed().as_secs_f64();
    let cap_hit = shared.cap_hit.load(Relaxed);
    println!(
        "setup done in {setup_s:.2} s: {} created, {streaming} streaming, {create_failed} create failed, \
         {partial} run/connect failed, {skipped} skipped, {} runs asked again after a 503",
        ids.len(),
        shared.run_retries.load(Relaxed)
    );
    if cap_hit {
        println!(
            "WARNING: the server's session cap was hit (HTTP 409) after {} sessions; \
             restart gimbald with --max-sessions {} (or more) to test {} sessions",
            ids.len(),
            args.sessions.max(ids.len() + 1),
            args.sessions
        );
    }

    // Foxglove clients beside the native streams, subscribed before the warm-up.
    let fox = Arc::new(foxglove::Stats::new());
    let mut fox_tasks = JoinSet::new();
    if args.foxglove > 0 && !ids.is_empty() {
        let set: std::collections::HashSet<String> = ids.iter().cloned().collect();
        for _ in 0..args.foxglove {
            fox_tasks.spawn(foxglove::client(
                ctx.ws_base.clone(),
                set.clone(),
                fox.clone(),
            ));
        }
        let t0 = Instant::now();
        while (fox.subscribed.load(Relaxed) as usize) < args.foxglove
            && t0.elapsed() < Duration::from_secs(20)
        {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        println!(
            "foxglove: {} of {} clients subscribed to {} sessions' state",
            fox.subscribed.load(Relaxed),
            args.foxglove,
            ids.len()
        );
    }

    let mut exit_err = None;
    let mut total = Window::new();
    let mut second = Window::new();
    let mut measured_s = 0.0;
    let mut rss_measure_start = None;
    let mut rss_end = None;
    let mut open_end = 0;
    let mut per_stream_start: Vec<u64> = Vec::new();
    let mut per_stream_end: Vec<u64> = Vec::new();
    if streaming == 0 {
        exit_err = Some("no stream could be opened; nothing to measure".to_string());
    } else {
        let expected = streaming as f64 * args.hz;
        println!(
            "warm-up {} s, then measuring {} s (expecting ~{expected:.0} frames/s)",
            args.warmup, args.duration
        );
        shared.drain(&mut second); // discard frames received during setup
        let mut tick = tokio::time::interval(Duration::from_secs(1));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last = tick.tick().await;
        let mut measure_t0 = Instant::now();
        if args.warmup == 0 {
            per_stream_start = per_stream_snapshot(&shared);
        }
        if args.warmup == 0 {
            rss_measure_start = rss();
        }
        for i in 1..=(args.warmup + args.duration) {
            let now = tick.tick().await;
            shared.drain(&mut second);
            let dt = (now - last).as_secs_f64().max(1e-9);
            last = now;
            let r = rss();
            bump(r, &mut rss_max);
            let measuring = i > args.warmup;
            if measuring {
                total.add(&second);
            }
            let t = if measuring { i - args.warmup } else { i };
            println!(
                "[{} {t:>3}s] {:>7.0} frames/s  p99 {:>9}  max {:>9}  dropped {}  gaps {}  open {}  closed {}  rss {}",
                if measuring { "measure" } else { "warmup " },
                second.frames as f64 / dt,
                fmt_ms(second.quantile_ms(0.99)),
                fmt_ms(second.max_ms()),
                second.dropped,
                second.seq_gaps,
                shared.open.load(Relaxed),
                shared.closed_early.load(Relaxed),
                fmt_rss(r)
            );
            if i == args.warmup {
                fox.measuring.store(true, Relaxed);
                measure_t0 = Instant::now();
                per_stream_start = per_stream_snapshot(&shared);
                rss_measure_start = r;
            }
            if i == args.warmup + args.duration {
                fox.measuring.store(false, Relaxed);
                measured_s = measure_t0.elapsed().as_secs_f64();
                per_stream_end = per_stream_snapshot(&shared);
                rss_end = r;
                open_end = shared.open.load(Relaxed);
            }
        }
    }

    // Stop the streams.
    shared.stop.store(true, Relaxed);
    fox.stop.store(true, Relaxed);
    while fox_tasks.join_next().await.is_some() {}
    let grace = tokio::time::sleep(Duration::from_secs(3));
    tokio::pin!(grace);
    loop {
        tokio::select! {
            r = tasks.join_next() => if r.is_none() { break },
            _ = &mut grace => { tasks.abort_all(); while tasks.join_next().await.is_some() {} break; }
        }
    }

    // Clean up.
    let (mut deleted, mut delete_failed) = (0, 0);
    if args.keep {
        println!("--keep: leaving {} sessions on the server", ids.len());
        for id in ids.iter().take(10) {
            println!("  kept {id}");
        }
        if ids.len() > 10 {
            println!("  ... and {} more", ids.len() - 10);
        }
    } else if !ids.is_empty() {
        (deleted, delete_failed) = delete_all(&ctx, ids.clone()).await;
        println!("deleted {deleted} sessions ({delete_failed} failed)");
    }
    let rss_after = rss();
    bump(rss_after, &mut rss_max);

    if exit_err.is_none() {
        let fps = if measured_s > 0.0 {
            total.frames as f64 / measured_s
        } else {
            0.0
        };
        let expected = streaming as f64 * args.hz;
        println!();
        println!("==== summary ====");
        println!(
            "sessions: {} requested, {} created, {streaming} streaming, {} closed early ({} open at end){}",
            args.sessions,
            ids.len(),
            shared.closed_early.load(Relaxed),
            open_end,
            if cap_hit { "  [SESSION CAP HIT]" } else { "" }
        );
        println!(
            "frames:   {} in {measured_s:.2} s = {fps:.0} frames/s (expected {expected:.0} = {streaming} x {} Hz, {:.1}%)",
            total.frames,
            args.hz,
            if expected > 0.0 {
                100.0 * fps / expected
            } else {
                0.0
            }
        );
        if let Some((min, med, max, zero)) = fairness(&per_stream_start, &per_stream_end) {
            println!(
                "per stream: frames min {min}  median {med}  max {max}  (expected {:.0}); streams with no frame: {zero}",
                args.hz * measured_s
            );
        }
        println!(
            "delay:    p50 {}  p90 {}  p99 {}  p99.9 {}  max {}  mean {}",
            fmt_ms(total.quantile_ms(0.5)),
            fmt_ms(total.quantile_ms(0.9)),
            fmt_ms(total.quantile_ms(0.99)),
            fmt_ms(total.quantile_ms(0.999)),
            fmt_ms(total.max_ms()),
            fmt_ms(total.mean_ms())
        );
        println!(
            "loss:     dropped (server-reported) {}  seq gaps {}  seq regressions {}",
            total.dropped, total.seq_gaps, total.seq_regressions
        );
        if total.negative > total.samples / 2 || total.max_us > 86_400_000_000 {
            println!(
                "WARNING:  delays look wrong: is `wall_time` in seconds since the Unix epoch, and on this machine's clock?"
            );
        }
        if total.negative + total.non_state + total.malformed > 0 {
            println!(
                "other:    negative delays {}  non-state frames {}  malformed frames {}",
                total.negative, total.non_state, total.malformed
            );
        }
        println!(
            "rss:      start {}  measure start {}  end {}  max {}  after delete {}{}",
            fmt_rss(rss_start),
            fmt_rss(rss_measure_start),
            fmt_rss(rss_end),
            fmt_rss(rss_max),
            fmt_rss(rss_after),
            pid.map(|p| format!("  (pid {p})")).unwrap_or_default()
        );
        println!("setup:    {setup_s:.2} s");
        if args.foxglove > 0 {
            let got = fox.messages.load(Relaxed) as f64 / measured_s.max(1e-9);
            let want = (args.foxglove * ids.len()) as f64 * RUNNER_HZ;
            println!(
                "foxglove: {} clients: {got:.0} messages/s (expected {want:.0} = {} x {} sessions x {RUNNER_HZ} publications/s, {:.1}%)  \
                 delay above the session's fastest p50 {}  p99 {}  max {}  dropped (server-reported) {}  closed early {}",
                args.foxglove,
                args.foxglove,
                ids.len(),
                100.0 * got / want.max(1e-9),
                fmt_ms(fox.quantile_ms(0.5)),
                fmt_ms(fox.quantile_ms(0.99)),
                fmt_ms(fox.quantile_ms(1.0)),
                fox.dropped.load(Relaxed),
                fox.closed_early.load(Relaxed)
            );
        }
        if let (Some(p), Some(_), None) = (pid, rss_start, rss_after) {
            println!(
                "WARNING:  /proc/{p}/status is gone: the server process exited during the run"
            );
        }
    }
    print_errors(&shared);

    let q = |x: f64| total.quantile_ms(x);
    let errors: serde_json::Map<String, Value> = shared
        .errors
        .lock()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), json!(v))).collect())
        .unwrap_or_default();
    let fox_summary = (args.foxglove > 0).then(|| {
        json!({
            "clients": args.foxglove,
            "messages": fox.messages.load(Relaxed),
            "messages_per_s": fox.messages.load(Relaxed) as f64 / measured_s.max(1e-9),
            "expected_per_s": (args.foxglove * ids.len()) as f64 * RUNNER_HZ,
            "delay_above_fastest_ms": {"p50": fox.quantile_ms(0.5), "p99": fox.quantile_ms(0.99), "max": fox.quantile_ms(1.0)},
            "dropped": fox.dropped.load(Relaxed),
            "closed_early": fox.closed_early.load(Relaxed),
        })
    });
    let summary = json!({
        "url": base,
        "hz": args.hz,
        "warmup_s": args.warmup,
        "duration_s": args.duration,
        "measured_s": measured_s,
        "sessions_requested": args.sessions,
        "sessions_created": ids.len(),
        "streams_opened": streaming,
        "create_failed": create_failed,
        "run_or_connect_failed": partial,
        "skipped_after_cap": skipped,
        "cap_hit": cap_hit,
        "run_retries": shared.run_retries.load(Relaxed),
        "closed_early": shared.closed_early.load(Relaxed),
        "open_at_end": open_end,
        "frames": total.frames,
        "frames_per_s": if measured_s > 0.0 { total.frames as f64 / measured_s } else { 0.0 },
        "expected_frames_per_s": streaming as f64 * args.hz,
        "delay_ms": {
            "p50": q(0.5), "p90": q(0.9), "p99": q(0.99), "p999": q(0.999),
            "max": total.max_ms(), "mean": total.mean_ms(),
        },
        "per_stream_frames": fairness(&per_stream_start, &per_stream_end)
            .map(|(min, median, max, zero)| json!({"min": min, "median": median, "max": max, "streams_with_none": zero})),
        "dropped": total.dropped,
        "seq_gaps": total.seq_gaps,
        "seq_regressions": total.seq_regressions,
        "negative_delays": total.negative,
        "non_state_frames": total.non_state,
        "malformed_frames": total.malformed,
        "setup_s": setup_s,
        "server_pid": pid,
        "rss_kb": {
            "start": rss_start, "measure_start": rss_measure_start, "end": rss_end,
            "max": rss_max, "after_delete": rss_after,
        },
        "deleted": deleted,
        "delete_failed": delete_failed,
        "kept": args.keep,
        "errors": errors,
        "error": exit_err,
        "foxglove": fox_summary,
    });
    println!("SUMMARY {summary}");
    SUMMARY_PRINTED.store(true, Relaxed);
    match exit_err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_state_frames() {
        let f = scan_frame(
            r#"{"type":"state","seq":42,"t":1.5,"wall_time":1765642000.125,"dropped":3,"theta":0.1}"#,
        )
        .unwrap();
        assert_eq!(f.seq, Some(42));
        assert_eq!(f.wall_time, Some(1765642000.125));
        assert_eq!(f.dropped, Some(3));
        let f = scan_frame(r#"{ "type" : "state", "seq" : 7, "wall_time" : 1e9 }"#).unwrap();
        assert_eq!(f.seq, Some(7));
        assert_eq!(f.wall_time, Some(1e9));
        assert_eq!(f.dropped, None);
        assert!(scan_frame(r#"{"type":"ack","seq":1}"#).is_none());
        assert!(scan_frame(r#"{"type":"error","detail":"x"}"#).is_none());
        assert!(scan_frame("garbage").is_none());
    }

    #[test]
    fn quantiles() {
        let mut w = Window::new();
        for us in [5u64, 15, 25, 1_000, 2_000_000] {
            w.hist[((us / BUCKET_US) as usize).min(NBUCKETS)] += 1;
            w.max_us = w.max_us.max(us);
            w.samples += 1;
        }
        assert_eq!(w.quantile_ms(0.2), Some(0.01));
        assert_eq!(w.quantile_ms(0.5), Some(0.03));
        assert_eq!(w.quantile_ms(0.8), Some(1.01));
        assert_eq!(w.quantile_ms(1.0), Some(2000.0));
    }

    #[test]
    fn args() {
        let v = |s: &str| s.split_whitespace().map(String::from).collect::<Vec<_>>();
        let a = parse_args(&v("--sessions=5 --hz 30 --keep --url localhost:9000/"))
            .unwrap()
            .unwrap();
        assert_eq!(a.sessions, 5);
        assert_eq!(a.hz, 30.0);
        assert!(a.keep);
        assert_eq!(a.url, "http://localhost:9000");
        assert!(parse_args(&v("--help")).unwrap().is_none());
        assert!(parse_args(&v("--sessions 0")).is_err());
        assert!(parse_args(&v("--bogus")).is_err());
        assert!(parse_args(&v("--hz")).is_err());
        assert_eq!(parse_args(&v("")).unwrap().unwrap().run_retries, 0);
        let a = parse_args(&v("--run-retries 3")).unwrap().unwrap();
        assert_eq!(a.run_retries, 3);
        assert!(parse_args(&v("--run-retries -1")).is_err());
        assert_eq!(url_port("http://127.0.0.1:8080"), 8080);
        assert_eq!(url_port("http://[::1]:9000"), 9000);
        assert_eq!(url_port("http://localhost"), 80);
    }
}
