//! `GET /metrics` in the Prometheus text format (the `metrics` facade and its Prometheus
//! exporter). Counters and histograms are recorded where things happen (requests here, steps in
//! the session layer, frames in the stream, commits in the store); gauges of the registry and
//! the process are read at each scrape.

use std::collections::BTreeMap;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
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
    describe_gauge!(
        "gimbald_stream_dropped_share",
        "Share of the streams' due state frames skipped over the last admission period"
    );
    describe_gauge!(
        "gimbald_process_load",
        "Share of the cores the server process used over the last admission period"
    );
    describe_gauge!(
        "gimbald_machine_load",
        "Share of the machine's cores busy (every process) over the last admission period"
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

/// Method names as static strings (no allocation per request for the common ones).
fn method_name(m: &axum::http::Method) -> metrics::SharedString {
    use axum::http::Method;
    match *m {
        Method::GET => "GET".into(),
        Method::POST => "POST".into(),
        Method::PUT => "PUT".into(),
        Method::DELETE => "DELETE".into(),
        Method::HEAD => "HEAD".into(),
        Method::OPTIONS => "OPTIONS".into(),
        Method::PATCH => "PATCH".into(),
        _ => m.as_str().to_string().into(),
    }
}

/// The layer around every route: authenticate the request ([`super::auth::authenticate`]),
/// count and time it by route template, and write its access-log line (INFO, target
/// `gimbald::access`): method, route template (never the concrete path with its ids), status,
/// latency, request id and tenant; never bodies or tokens.
///
/// Written out as a service rather than `axum::middleware::from_fn`: authentication is
/// synchronous, so the route is called directly in `call` and its future wrapped, with no clone
/// of the route's service and no boxed future or boxed `Next` per request.
#[derive(Clone)]
pub struct ObserveLayer(pub AppState);

impl<S> tower::Layer<S> for ObserveLayer {
    type Service = Observe<S>;

    fn layer(&self, inner: S) -> Observe<S> {
        Observe {
            inner,
            state: self.0.clone(),
        }
    }
}

/// The service of [`ObserveLayer`].
#[derive(Clone)]
pub struct Observe<S> {
    inner: S,
    state: AppState,
}

/// What a request's line and metrics need once its answer is there.
struct Observed {
    route: Option<MatchedPath>,
    method: metrics::SharedString,
    request_id: Option<axum::http::HeaderValue>,
    tenant: Option<std::sync::Arc<str>>,
    t0: Instant,
}

impl Observed {
    fn finish(self, resp: &Response) {
        let elapsed = self.t0.elapsed();
        let route = self
            .route
            .as_ref()
            .map_or("(unmatched)", MatchedPath::as_str);
        let status = resp.status().as_u16();
        request_metrics(route, &self.method, status).record(elapsed.as_secs_f64());
        // Target `super::access_log::TARGET` (a macro needs the literal).
        if tracing::enabled!(target: "gimbald::access", tracing::Level::INFO) {
            let tenant = self.tenant.as_deref().unwrap_or("");
            let id = self
                .request_id
                .as_ref()
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            // Fields as `&str` (recorded as strings), not `%` (formatted through `Display`).
            let method: &str = &self.method;
            tracing::info!(target: "gimbald::access", method, route, status,
                latency_us = elapsed.as_micros() as u64, request_id = id, tenant, "request");
        }
    }
}

impl<S> tower::Service<Request> for Observe<S>
where
    S: tower::Service<Request, Response = Response, Error = std::convert::Infallible>,
{
    type Response = Response;
    type Error = std::convert::Infallible;
    type Future = ObserveFuture<S::Future>;

    fn poll_ready(
        &mut self,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut req: Request) -> Self::Future {
        let t0 = Instant::now();
        let route = req.extensions().get::<MatchedPath>().cloned();
        let method = method_name(req.method());
        let request_id = req.headers().get(super::access_log::X_REQUEST_ID).cloned();
        let (verdict, tenant) = super::auth::authenticate(&self.state, &mut req);
        let observed = Some(Observed {
            route,
            method,
            request_id,
            tenant,
            t0,
        });
        match verdict {
            Ok(()) => ObserveFuture::Inner {
                inner: self.inner.call(req),
                observed,
            },
            Err(resp) => ObserveFuture::Refused {
                resp: Some(resp),
                observed,
            },
        }
    }
}

pin_project_lite::pin_project! {
    /// The future of [`Observe`]: the route's, or the refusal; either way the request is
    /// counted and logged when it yields its answer.
    #[project = ObserveProj]
    pub enum ObserveFuture<F> {
        Inner { #[pin] inner: F, observed: Option<Observed> },
        Refused { resp: Option<Response>, observed: Option<Observed> },
    }
}

impl<F> std::future::Future for ObserveFuture<F>
where
    F: std::future::Future<Output = Result<Response, std::convert::Infallible>>,
{
    type Output = Result<Response, std::convert::Infallible>;

    fn poll(
        self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Self::Output> {
        let (resp, observed) = match self.project() {
            ObserveProj::Inner { inner, observed } => {
                let Ok(resp) = std::task::ready!(inner.poll(cx));
                (resp, observed)
            }
            ObserveProj::Refused { resp, observed } => {
                (resp.take().expect("polled after completion"), observed)
            }
        };
        if let Some(o) = observed.take() {
            o.finish(&resp);
        }
        std::task::Poll::Ready(Ok(resp))
    }
}

/// The request counter and latency histogram of one route, method and status.
#[derive(Clone)]
struct RouteMetrics {
    requests: metrics::Counter,
    latency: metrics::Histogram,
}

impl RouteMetrics {
    fn record(&self, seconds: f64) {
        self.requests.increment(1);
        self.latency.record(seconds);
    }
}

type RouteKey = (metrics::SharedString, u16);
type RouteTable = std::collections::HashMap<String, Vec<(RouteKey, RouteMetrics)>>;

/// Handles by route template, then (method, status): registering a labelled metric builds and
/// hashes its key, so each request looks its handles up here instead (a read lock).
static ROUTES: std::sync::LazyLock<std::sync::RwLock<RouteTable>> =
    std::sync::LazyLock::new(Default::default);

fn request_metrics(route: &str, method: &metrics::SharedString, status: u16) -> RouteMetrics {
    let find = |v: &Vec<(RouteKey, RouteMetrics)>| {
        v.iter()
            .find(|((m, s), _)| *s == status && m == method)
            .map(|(_, h)| h.clone())
    };
    if let Some(h) = ROUTES
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .get(route)
        .and_then(find)
    {
        return h;
    }
    let h = RouteMetrics {
        requests: metrics::counter!("gimbald_http_requests_total",
            "route" => route.to_string(), "method" => method.clone(),
            "status" => status_label(status)),
        latency: metrics::histogram!("gimbald_http_request_duration_seconds",
            "route" => route.to_string(), "method" => method.clone()),
    };
    let mut map = ROUTES.write().unwrap_or_else(|e| e.into_inner());
    let v = map.entry(route.to_string()).or_default();
    if let Some(found) = find(v) {
        return found;
    }
    v.push(((method.clone(), status), h.clone()));
    h
}

/// Status codes as static strings for the common ones.
fn status_label(s: u16) -> metrics::SharedString {
    match s {
        200 => "200".into(),
        201 => "201".into(),
        202 => "202".into(),
        204 => "204".into(),
        404 => "404".into(),
        422 => "422".into(),
        _ => s.to_string().into(),
    }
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
