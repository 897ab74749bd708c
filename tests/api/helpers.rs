//! The one test harness of the API tests: a real server on an ephemeral port, one method per
//! endpoint, and one assertion for the problem-details error format.
//!
//! Only the HTTP API (JSON over reqwest, websockets over tokio-tungstenite) and
//! `gimbald::server::{Application, Settings}` are used, so the tests hold whatever the library's
//! internals become.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, LazyLock};
use std::time::Duration;

use futures_util::StreamExt;
use gimbald::server::{Application, Settings};
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use tokio::sync::{OwnedRwLockReadGuard, OwnedRwLockWriteGuard, RwLock};
use tokio_tungstenite::tungstenite::Message;

/// A websocket client connection.
pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Session cap of the servers tests start by default.
pub const DEFAULT_MAX_SESSIONS: usize = 64;

/// Tests measuring wall-clock rates and latencies hold this lock exclusively; every other test
/// holds it shared. All API tests share one binary (and the machine's cores), so without it a
/// CPU-heavy geometry or analysis test could make a timing test miss its rate.
static TIMING: LazyLock<Arc<RwLock<()>>> = LazyLock::new(|| Arc::new(RwLock::new(())));

#[allow(dead_code)] // Held for its Drop only.
enum TimingGuard {
    Shared(OwnedRwLockReadGuard<()>),
    Exclusive(OwnedRwLockWriteGuard<()>),
    /// A second handle on a server whose first handle holds the guard.
    Borrowed,
}

/// A running server and a client for it.
pub struct TestApp {
    /// The server's address.
    pub addr: SocketAddr,
    /// `http://addr`.
    pub base: String,
    /// The HTTP client.
    pub client: reqwest::Client,
    _timing: TimingGuard,
}

/// A fully read HTTP response.
#[derive(Debug)]
pub struct Reply {
    pub status: StatusCode,
    /// The `content-type` header ("" when absent).
    pub content_type: String,
    /// The body as text.
    pub text: String,
    /// The body as JSON (`Null` when it is not JSON).
    pub body: Value,
}

impl Reply {
    /// Status and JSON body.
    pub fn parts(self) -> (StatusCode, Value) {
        (self.status, self.body)
    }
}

/// Handles to stop a server started by [`TestApp::spawn_stoppable`] and wait for it.
pub struct Stop {
    pub stop: tokio::sync::oneshot::Sender<()>,
    pub handle: tokio::task::JoinHandle<std::io::Result<()>>,
}

async fn start(
    max_sessions: usize,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> (SocketAddr, tokio::task::JoinHandle<std::io::Result<()>>) {
    let (addr, handle, _) = start_with(
        max_sessions,
        false,
        DEFAULT_DEADLINE,
        Default::default(),
        Default::default(),
        shutdown,
    )
    .await;
    (addr, handle)
}

const DEFAULT_DEADLINE: Duration = gimbald::server::DEFAULT_SHUTDOWN_TIMEOUT;

/// Start a server (authentication on or off); its address, task and first admin token.
async fn start_with(
    max_sessions: usize,
    auth: bool,
    deadline: Duration,
    quotas: gimbald::http::quota::Quotas,
    edges: gimbald::server::Edges,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> (
    SocketAddr,
    tokio::task::JoinHandle<std::io::Result<()>>,
    Option<String>,
) {
    let settings = Settings {
        max_sessions,
        // In-process tests are ephemeral; durability is tested on the real binary in
        // tests/durability.
        auth,
        shutdown_timeout: deadline,
        quotas,
        edges,
        ..Default::default()
    };
    let app = Application::build(&settings).await.expect("bind");
    let addr = app.local_addr().unwrap();
    let token = app.admin_token().map(str::to_string);
    (addr, tokio::spawn(app.run_until_stopped(shutdown)), token)
}

/// An HTTP client sending `Authorization: Bearer <token>` when given one.
fn client_with(token: Option<&str>) -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(t) = token {
        headers.insert(
            reqwest::header::AUTHORIZATION,
            format!("Bearer {t}").parse().unwrap(),
        );
    }
    reqwest::Client::builder()
        .default_headers(headers)
        .build()
        .unwrap()
}

impl TestApp {
    fn with(addr: SocketAddr, timing: TimingGuard) -> Self {
        Self {
            addr,
            base: format!("http://{addr}"),
            client: reqwest::Client::new(),
            _timing: timing,
        }
    }

    async fn shared() -> TimingGuard {
        TimingGuard::Shared(TIMING.clone().read_owned().await)
    }

    /// A server with authentication on, and its first admin token (this handle sends it).
    pub async fn spawn_with_auth() -> (Self, String) {
        Self::spawn_with_quotas(Default::default()).await
    }

    /// [`TestApp::spawn_with_auth`] with these tenant quotas.
    pub async fn spawn_with_quotas(quotas: gimbald::http::quota::Quotas) -> (Self, String) {
        let guard = Self::shared().await;
        let (addr, _, token) = start_with(
            DEFAULT_MAX_SESSIONS,
            true,
            DEFAULT_DEADLINE,
            quotas,
            Default::default(),
            std::future::pending(),
        )
        .await;
        let token = token.expect("an ephemeral server with auth makes an admin token");
        let mut app = Self::with(addr, guard);
        app.client = client_with(Some(&token));
        (app, token)
    }

    /// A new token for `tenant` (this handle must send an admin token): its secret and id.
    pub async fn make_token(&self, tenant: &str) -> (String, String) {
        let r = self
            .request(
                Method::POST,
                "/v1/tokens",
                Some("application/json"),
                json!({"tenant": tenant}).to_string(),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
        (
            r.body["token"].as_str().unwrap().to_string(),
            r.body["id"].as_str().unwrap().to_string(),
        )
    }

    /// Another handle on the same server, sending `token` (or none).
    pub fn with_token(&self, token: Option<&str>) -> Self {
        Self {
            addr: self.addr,
            base: self.base.clone(),
            client: client_with(token),
            _timing: TimingGuard::Borrowed,
        }
    }

    /// A server built from `settings` and its first admin token when authentication is on (this
    /// handle sends it). `exclusive`: no other API test runs meanwhile (timing and memory
    /// measurements).
    pub async fn spawn_custom(settings: Settings, exclusive: bool) -> (Self, Option<String>) {
        let guard = if exclusive {
            TimingGuard::Exclusive(TIMING.clone().write_owned().await)
        } else {
            Self::shared().await
        };
        let app = Application::build(&settings).await.expect("bind");
        let addr = app.local_addr().unwrap();
        let token = app.admin_token().map(str::to_string);
        tokio::spawn(app.run_until_stopped(std::future::pending()));
        let mut this = Self::with(addr, guard);
        this.client = client_with(token.as_deref());
        (this, token)
    }

    /// A server with the default session cap.
    pub async fn spawn() -> Self {
        Self::spawn_with(DEFAULT_MAX_SESSIONS).await
    }

    /// A server with the given session cap.
    pub async fn spawn_with(max_sessions: usize) -> Self {
        let guard = Self::shared().await;
        let (addr, _) = start(max_sessions, std::future::pending()).await;
        Self::with(addr, guard)
    }

    /// A server for a test that measures wall-clock rates: no other API test runs meanwhile.
    pub async fn spawn_for_timing() -> Self {
        let guard = TimingGuard::Exclusive(TIMING.clone().write_owned().await);
        let (addr, _) = start(DEFAULT_MAX_SESSIONS, std::future::pending()).await;
        Self::with(addr, guard)
    }

    /// A server that stops (draining connections) when `Stop::stop` is sent.
    pub async fn spawn_stoppable(max_sessions: usize) -> (Self, Stop) {
        let guard = Self::shared().await;
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let (addr, handle) = start(max_sessions, async move {
            let _ = rx.await;
        })
        .await;
        (Self::with(addr, guard), Stop { stop, handle })
    }

    /// A server with these listener edges (connection cap, header-read timeout).
    pub async fn spawn_with_edges(edges: gimbald::server::Edges) -> Self {
        let guard = Self::shared().await;
        let (addr, _, _) = start_with(
            DEFAULT_MAX_SESSIONS,
            false,
            DEFAULT_DEADLINE,
            Default::default(),
            edges,
            std::future::pending(),
        )
        .await;
        Self::with(addr, guard)
    }

    /// A stoppable server whose shutdown deadline is `deadline`.
    pub async fn spawn_stoppable_with_deadline(deadline: Duration) -> (Self, Stop) {
        let guard = Self::shared().await;
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let (addr, handle, _) = start_with(
            DEFAULT_MAX_SESSIONS,
            false,
            deadline,
            Default::default(),
            Default::default(),
            async move {
                let _ = rx.await;
            },
        )
        .await;
        (Self::with(addr, guard), Stop { stop, handle })
    }

    /// The absolute URL of `path`.
    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// Any request: method, path, optional content type and a raw body.
    pub async fn request(
        &self,
        method: Method,
        path: &str,
        content_type: Option<&str>,
        body: impl Into<reqwest::Body>,
    ) -> Reply {
        let mut rb = self.client.request(method, self.url(path)).body(body);
        if let Some(ct) = content_type {
            rb = rb.header("content-type", ct);
        }
        read(rb.send().await.unwrap()).await
    }

    async fn get(&self, path: &str) -> Reply {
        read(self.client.get(self.url(path)).send().await.unwrap()).await
    }

    async fn send_json(&self, method: Method, path: &str, body: &Value) -> Reply {
        read(
            self.client
                .request(method, self.url(path))
                .json(body)
                .send()
                .await
                .unwrap(),
        )
        .await
    }

    async fn post(&self, path: &str, body: &Value) -> Reply {
        self.send_json(Method::POST, path, body).await
    }

    // Meta.

    /// GET /healthz.
    pub async fn healthz(&self) -> Reply {
        self.get("/healthz").await
    }

    /// GET /openapi.json.
    pub async fn openapi(&self) -> Reply {
        self.get("/openapi.json").await
    }

    /// GET /docs/ (Swagger UI).
    pub async fn docs(&self) -> Reply {
        self.get("/docs/").await
    }

    // Sessions.

    /// POST /v1/sessions.
    pub async fn create_session(&self, body: &Value) -> Reply {
        self.post("/v1/sessions", body).await
    }

    /// POST /v1/sessions, asserting 201; the new session's id.
    pub async fn create(&self, body: &Value) -> String {
        let r = self.create_session(body).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
        r.body["id"].as_str().unwrap().to_string()
    }

    /// GET /v1/sessions.
    pub async fn list_sessions(&self) -> Reply {
        self.get("/v1/sessions").await
    }

    /// GET /v1/sessions/{id}.
    pub async fn get_session(&self, id: &str) -> Reply {
        self.get(&format!("/v1/sessions/{id}")).await
    }

    /// DELETE /v1/sessions/{id}.
    pub async fn delete_session(&self, id: &str) -> Reply {
        let r = self
            .client
            .delete(self.url(&format!("/v1/sessions/{id}")))
            .send()
            .await
            .unwrap();
        read(r).await
    }

    /// POST /v1/sessions/{id}/step.
    pub async fn step(&self, id: &str, body: &Value) -> Reply {
        self.post(&format!("/v1/sessions/{id}/step"), body).await
    }

    /// POST /v1/sessions/{id}/run.
    pub async fn run(&self, id: &str, body: &Value) -> Reply {
        self.post(&format!("/v1/sessions/{id}/run"), body).await
    }

    /// POST /v1/sessions/{id}/pause.
    pub async fn pause(&self, id: &str) -> Reply {
        self.post(&format!("/v1/sessions/{id}/pause"), &json!({}))
            .await
    }

    /// GET /v1/sessions/{id}/state.
    pub async fn state(&self, id: &str) -> Reply {
        self.get(&format!("/v1/sessions/{id}/state")).await
    }

    /// GET /v1/sessions/{id}/trajectory with a query string ("" for none, else e.g.
    /// "format=csv").
    pub async fn trajectory(&self, id: &str, query: &str) -> Reply {
        if query.is_empty() {
            self.get(&format!("/v1/sessions/{id}/trajectory")).await
        } else {
            self.get(&format!("/v1/sessions/{id}/trajectory?{query}"))
                .await
        }
    }

    /// PUT /v1/sessions/{id}/controller.
    pub async fn put_controller(&self, id: &str, body: &Value) -> Reply {
        self.send_json(Method::PUT, &format!("/v1/sessions/{id}/controller"), body)
            .await
    }

    /// PUT /v1/sessions/{id}/reference.
    pub async fn put_reference(&self, id: &str, body: &Value) -> Reply {
        self.send_json(Method::PUT, &format!("/v1/sessions/{id}/reference"), body)
            .await
    }

    // Analysis and geometry.

    /// POST /v1/analysis/equilibria.
    pub async fn equilibria(&self, body: &Value) -> Reply {
        self.post("/v1/analysis/equilibria", body).await
    }

    /// POST /v1/geometry/distance.
    pub async fn distance(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/distance", body).await
    }

    /// POST /v1/geometry/log.
    pub async fn log(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/log", body).await
    }

    /// POST /v1/geometry/geodesic.
    pub async fn geodesic(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/geodesic", body).await
    }

    /// POST /v1/geometry/parallel-transport.
    pub async fn transport(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/parallel-transport", body).await
    }

    /// POST /v1/geometry/cut-locus.
    pub async fn cut_locus(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/cut-locus", body).await
    }

    /// POST /v1/geometry/injectivity-radius.
    pub async fn injectivity_radius(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/injectivity-radius", body).await
    }

    /// POST /v1/geometry/curvature.
    pub async fn curvature(&self, body: &Value) -> Reply {
        self.post("/v1/geometry/curvature", body).await
    }

    // Streams.

    fn stream_url(&self, id: &str, query: &str) -> String {
        let sep = if query.is_empty() { "" } else { "?" };
        format!("ws://{}/v1/sessions/{id}/stream{sep}{query}", self.addr)
    }

    /// Try to open /v1/sessions/{id}/stream?query.
    pub async fn try_stream(
        &self,
        id: &str,
        query: &str,
    ) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
        tokio_tungstenite::connect_async(self.stream_url(id, query))
            .await
            .map(|(ws, _)| ws)
    }

    /// Open /v1/sessions/{id}/stream?query.
    pub async fn stream(&self, id: &str, query: &str) -> Ws {
        self.try_stream(id, query)
            .await
            .expect("websocket connects")
    }

    /// A stream client with a tiny receive window: its backlog fills quickly when it stops
    /// reading.
    pub async fn stream_small_window(&self, id: &str, query: &str) -> Ws {
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        sock.set_recv_buffer_size(4096).unwrap();
        let stream = sock.connect(self.addr).await.unwrap();
        let (ws, _) = tokio_tungstenite::client_async(
            self.stream_url(id, query),
            tokio_tungstenite::MaybeTlsStream::Plain(stream),
        )
        .await
        .unwrap();
        ws
    }
}

async fn read(r: reqwest::Response) -> Reply {
    let status = r.status();
    let content_type = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let text = r.text().await.unwrap();
    let body = serde_json::from_str(&text).unwrap_or(Value::Null);
    Reply {
        status,
        content_type,
        text,
        body,
    }
}

/// Assert an RFC 9457 problem: the status, `application/problem+json`, `type` =
/// `/problems/<slug>`, a matching `status` field, and non-empty `title` and `detail`. Returns
/// the problem body.
#[track_caller]
pub fn assert_problem(r: &Reply, status: StatusCode, slug: &str) -> Value {
    assert_eq!(r.status, status, "body: {}", r.text);
    assert_eq!(
        r.content_type, "application/problem+json",
        "body: {}",
        r.text
    );
    let v: Value = serde_json::from_str(&r.text).expect("problem body is JSON");
    assert_eq!(v["type"], format!("/problems/{slug}"), "body: {}", r.text);
    assert_eq!(
        v["status"].as_u64(),
        Some(status.as_u16() as u64),
        "body: {}",
        r.text
    );
    for key in ["title", "detail"] {
        assert!(
            v[key].as_str().is_some_and(|s| !s.is_empty()),
            "{key} must be a non-empty string: {}",
            r.text
        );
    }
    v
}

/// `v` as f64 (panics if it is not a number).
pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The article's Figure 10 inertia.
pub fn fig10_inertia() -> Value {
    json!({"iz": 2, "jx": 1, "jy": 4, "jz": 2})
}

/// A loop so stiff that one output interval is more work than a request may do: geometric PD
/// with alpha = 1e9 and no damping on the Figure-10 inertia, DOPRI5 at rtol 1e-10. It swings
/// through the setpoint at ~3e4 rad/s, so one 10 ms interval needs ~1e6 adaptive steps (seconds
/// in a release build, far longer in a debug one).
pub fn stiff_body() -> Value {
    json!({"inertia": fig10_inertia(),
           "initial": {"theta_dot": 0.6123, "phi_dot": 0.3535},
           "integrator": {"method": "dopri5", "dt": 0.01, "rtol": 1e-10, "atol": 1e-12},
           "controller": {"type": "geometric_pd", "alpha": 1e9, "beta": 0},
           "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}})
}

/// Next JSON text frame (skipping control and binary frames), with a deadline.
pub async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("frame within 5 s")
            .expect("stream open")
            .unwrap();
        if let Message::Text(t) = msg {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

/// Next `state` frame.
pub async fn next_state(ws: &mut Ws) -> Value {
    loop {
        let v = next_json(ws).await;
        if v["type"] == "state" {
            return v;
        }
    }
}
