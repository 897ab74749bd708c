//! `GET /metrics` in the Prometheus text format (the `metrics` facade and its Prometheus
//! exporter). Counters and histograms are recorded where things happen (requests here, steps in
//! the session layer, frames in the stream, commits in the store); gauges of the registry and
//! the process are read at each scrape.

use std::collections::BTreeMap;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};

use super::state::AppState;

/// Request duration buckets, s.
const BUCKETS: &[f64] = &[
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
    5.0, 10.0,
];

static HANDLE: OnceLock<Option<PrometheusHandle>> = OnceLock::new();
/// Tenants whose session gauges were set at the last scrape (to zero the ones now gone).
static TENANTS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// The process-wide recorder (installed once; `None` if another recorder was installed first).
pub fn handle() -> Option<&'static PrometheusHandle> {
    HANDLE
        .get_or_init(|| {
            let r = PrometheusBuilder::new()
                .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), BUCKETS)
                .and_then(|b| b.install_recorder());
            match r {
                Ok(h) => {
                    describe();
                    Some(h)
                }
                Err(e) => {
                    tracing::warn!("metrics disabled: {e}");
                    None
                }
            }
        })
        .as_ref()
}

fn describe() {
    use metrics::{describe_counter, describe_gauge, describe_histogram};
    describe_counter!(
        "gimbald_http_requests_total",
        "HTTP requests by route template, method and status"
    );
    describe_histogram!(
        "gimbald_http_request_duration_seconds",
        metrics::Unit::Seconds,
        "HTTP request latency by route template and method"
    );
    describe_gauge!("gimbald_sessions", "Live sessions by tenant");
    describe_gauge!("gimbald_sessions_running", "Running sessions by tenant");
    describe_counter!(
        "gimbald_simulated_steps_total",
        "Output intervals simulated and committed"
    );
    describe_counter!(
        "gimbald_stream_frames_sent_total",
        "State frames sent on streams"
    );
    describe_counter!(
        "gimbald_stream_frames_dropped_total",
        "State frames skipped for slow stream clients (latest wins)"
    );
    describe_histogram!(
        "gimbald_store_commit_seconds",
        metrics::Unit::Seconds,
        "Store group-commit latency"
    );
    describe_counter!("gimbald_store_commit_entries_total", "Entries made durable");
    describe_counter!(
        "gimbald_store_commit_failures_total",
        "Group commits that failed"
    );
    describe_counter!(
        "gimbald_rejections_total",
        "Requests refused by a quota or the admission gate, by reason (sessions, \
         history_samples, running, heavy_jobs, rate, queue_full, queue_deadline)"
    );
    describe_gauge!(
        "gimbald_heavy_queue_depth",
        "Heavy requests waiting for an admission-gate slot"
    );
    describe_gauge!(
        "gimbald_heavy_running",
        "Heavy jobs holding an admission-gate slot"
    );
    describe_histogram!(
        "gimbald_heavy_wait_seconds",
        metrics::Unit::Seconds,
        "Time heavy requests waited for an admission-gate slot"
    );
    describe_gauge!(
        "gimbald_process_resident_memory_bytes",
        metrics::Unit::Bytes,
        "Resident set size of the process"
    );
    describe_gauge!(
        "gimbald_process_open_fds",
        "Open file descriptors of the process"
    );
}

/// The middleware: count and time every request by route template.
pub async fn record(req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "(unmatched)".to_string(), |p| p.as_str().to_string());
    let method = req.method().as_str().to_string();
    let t0 = Instant::now();
    let resp = next.run(req).await;
    let status = resp.status().as_u16().to_string();
    metrics::counter!("gimbald_http_requests_total", "route" => route.clone(),
        "method" => method.clone(), "status" => status)
    .increment(1);
    metrics::histogram!("gimbald_http_request_duration_seconds", "route" => route,
        "method" => method)
    .record(t0.elapsed().as_secs_f64());
    resp
}

/// Resident set size and open descriptors, from /proc (Linux).
fn process() -> (Option<f64>, Option<f64>) {
    let rss = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
                .map(|kb| kb * 1024.0)
        });
    let fds = std::fs::read_dir("/proc/self/fd")
        .ok()
        .map(|d| d.count() as f64);
    (rss, fds)
}

/// `GET /metrics`.
pub async fn scrape(State(state): State<AppState>) -> Response {
    let Some(h) = handle() else {
        return (
            axum::http::StatusCode::SERVICE_UNAVAILABLE,
            "metrics recorder not installed\n",
        )
            .into_response();
    };
    let mut live: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    for s in state.registry.list() {
        let e = live.entry(s.owner.clone()).or_default();
        e.0 += 1.0;
        if s.run_info().running {
            e.1 += 1.0;
        }
    }
    {
        let mut known = TENANTS.lock().unwrap_or_else(|e| e.into_inner());
        for t in known.iter() {
            live.entry(t.clone()).or_default();
        }
        for (t, (n, r)) in &live {
            metrics::gauge!("gimbald_sessions", "tenant" => t.clone()).set(*n);
            metrics::gauge!("gimbald_sessions_running", "tenant" => t.clone()).set(*r);
        }
        *known = live.keys().cloned().collect();
    }
    let (running, waiting) = state.gate.load();
    metrics::gauge!("gimbald_heavy_running").set(running as f64);
    metrics::gauge!("gimbald_heavy_queue_depth").set(waiting as f64);
    let (rss, fds) = process();
    if let Some(v) = rss {
        metrics::gauge!("gimbald_process_resident_memory_bytes").set(v);
    }
    if let Some(v) = fds {
        metrics::gauge!("gimbald_process_open_fds").set(v);
    }
    (
        [(
            axum::http::header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        h.render(),
    )
        .into_response()
}
