//! Binding and serving, kept apart from `main` so integration tests start the real server on an
//! ephemeral port.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use tokio::net::TcpListener;

use crate::http;
use crate::session::{Journal, Registry};
use crate::store::{Location, OpenError, Store};

/// Per-connection kernel send buffer, bytes.
pub const SEND_BUFFER_BYTES: usize = 64 * 1024;

/// Server settings.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Address to listen on (`127.0.0.1:0` picks a free port).
    pub listen: SocketAddr,
    /// Cap on live sessions.
    pub max_sessions: usize,
    /// Where sessions are kept (`None`: in memory only, lost at exit).
    pub store: Option<Location>,
    /// Require a bearer token on every `/v1` request.
    pub auth: bool,
    /// Browser origins allowed to call the API (empty: same-origin only).
    pub cors_origins: Vec<String>,
    /// After SIGTERM, how long in-flight requests may take before the remaining connections
    /// are closed.
    pub shutdown_timeout: std::time::Duration,
    /// Quotas of tenants without their own.
    pub quotas: http::quota::Quotas,
    /// Per-tenant quotas.
    pub tenant_quotas: std::collections::HashMap<String, http::quota::Quotas>,
    /// The edges of the listener: connection cap and header-read timeout.
    pub edges: Edges,
    /// The admission gate for heavy work.
    pub gate: http::gate::GateSettings,
    /// Where recordings of live runs are written (`None`: a folder in the temporary directory).
    pub recordings_dir: Option<std::path::PathBuf>,
    /// Share of the cores the runners may use before new runs are refused (503).
    pub run_admission_load: f64,
    /// Most output intervals one sweep may take, for every tenant (admins included).
    pub sweep_max_steps: f64,
}

/// Limits of the listener.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edges {
    /// Most connections served at once; one more is answered 503 `overloaded` and closed.
    pub max_connections: usize,
    /// A client must send a request's whole header within this time of connecting, or of its
    /// last response on a kept-alive connection (slowloris, idle connections).
    pub header_read_timeout: std::time::Duration,
    /// A request's whole body must arrive within this time of its handler starting to read it,
    /// or the request is answered 408 `request-timeout` (a body sent slowly, or never).
    pub body_read_timeout: std::time::Duration,
}

impl Default for Edges {
    fn default() -> Self {
        Self {
            max_connections: 4096,
            header_read_timeout: std::time::Duration::from_secs(10),
            body_read_timeout: std::time::Duration::from_secs(30),
        }
    }
}

impl Default for Settings {
    /// An in-memory server on a free loopback port, authentication on, default limits.
    fn default() -> Self {
        Self {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            max_sessions: crate::session::DEFAULT_MAX_SESSIONS,
            store: None,
            auth: true,
            cors_origins: Vec::new(),
            shutdown_timeout: DEFAULT_SHUTDOWN_TIMEOUT,
            quotas: http::quota::Quotas::default(),
            tenant_quotas: std::collections::HashMap::new(),
            edges: Edges::default(),
            gate: http::gate::GateSettings::default(),
            recordings_dir: None,
            run_admission_load: http::admission::DEFAULT_THRESHOLD,
            sweep_max_steps: http::sweep_jobs::DEFAULT_MAX_STEPS,
        }
    }
}

/// Default of [`Settings::shutdown_timeout`].
pub const DEFAULT_SHUTDOWN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Name of the file in the data directory holding the first admin token.
pub const ADMIN_TOKEN_FILE: &str = "admin-token";

/// Why the application could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The store cannot be used.
    #[error(transparent)]
    Store(#[from] OpenError),
    /// Authentication off on an address other machines can reach.
    #[error(
        "--no-auth serves only loopback addresses (127.0.0.1, ::1); {0} is reachable from other \
         machines: use a token instead"
    )]
    OpenWithoutAuth(SocketAddr),
    /// The first admin token could not be created.
    #[error("cannot create the first admin token: {0}")]
    Bootstrap(String),
    /// The address cannot be bound.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
}

/// A bound, not yet serving, application.
#[derive(Debug)]
pub struct Application {
    listener: TcpListener,
    registry: Arc<Registry>,
    store: Option<Arc<Store>>,
    auth: Arc<http::credentials::Auth>,
    admin_token: Option<String>,
    cors_origins: Vec<String>,
    shutdown_timeout: std::time::Duration,
    limits: Arc<http::quota::Limits>,
    edges: Edges,
    gate: Arc<http::gate::Gate>,
    recordings: Arc<http::recorder::Recordings>,
    admission: Arc<http::admission::RunAdmission>,
    sweeps: Arc<http::sweep_jobs::Sweeps>,
}

impl Application {
    /// Open the store and restore its sessions (their runs resume), then bind the listener.
    pub async fn build(settings: &Settings) -> Result<Self, StartError> {
        if !settings.auth && !settings.listen.ip().is_loopback() {
            return Err(StartError::OpenWithoutAuth(settings.listen));
        }
        let (registry, store) = match &settings.store {
            None => (Arc::new(Registry::new(settings.max_sessions)), None),
            Some(location) => {
                let (store, loaded) = Store::open(location.clone()).await?;
                let journal: Arc<dyn Journal> = store.clone();
                let registry =
                    Arc::new(Registry::with_journal(settings.max_sessions, Some(journal)));
                let started = std::time::Instant::now();
                let total = loaded.sessions.len();
                let (restored, failed) =
                    http::restore::restore_all(&registry, loaded.sessions, loaded.clean).await;
                for (id, why) in &failed {
                    tracing::error!(session = %id, "cannot restore session (its rows are kept): {why}");
                }
                tracing::info!(
                    store = %location.describe(),
                    restored,
                    failed = failed.len(),
                    of = total,
                    clean_shutdown = loaded.clean,
                    seconds = started.elapsed().as_secs_f64(),
                    "sessions restored"
                );
                (registry, Some(store))
            }
        };
        let listener =
            TcpListener::bind(settings.listen)
                .await
                .map_err(|source| StartError::Listen {
                    addr: settings.listen,
                    source,
                })?;
        let auth = Arc::new(http::credentials::Auth::new(settings.auth, store.clone()));
        let admin_token = if settings.auth {
            bootstrap(&auth, settings.store.as_ref()).await?
        } else {
            tracing::warn!("--no-auth: every request acts as an admin (loopback only)");
            None
        };
        Ok(Self {
            listener,
            registry,
            store,
            auth,
            admin_token,
            cors_origins: settings.cors_origins.clone(),
            shutdown_timeout: settings.shutdown_timeout,
            limits: Arc::new(http::quota::Limits::new(
                settings.quotas,
                settings.tenant_quotas.clone(),
            )),
            edges: settings.edges,
            gate: http::gate::Gate::new(settings.gate),
            admission: Arc::new(http::admission::RunAdmission::new(
                settings.run_admission_load,
                std::thread::available_parallelism().map_or(1, |n| n.get()),
            )),
            sweeps: Arc::new(http::sweep_jobs::Sweeps::new(settings.sweep_max_steps)),
            recordings: Arc::new(http::recorder::Recordings::new(
                settings.recordings_dir.clone().unwrap_or_else(|| {
                    std::env::temp_dir().join(format!("gimbald-recordings-{}", std::process::id()))
                }),
            )),
        })
    }

    /// The admin token created at this start (the first start of a store, or every start of
    /// an ephemeral server), if one was.
    pub fn admin_token(&self) -> Option<&str> {
        self.admin_token.as_deref()
    }

    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serve until `shutdown` resolves, then finish in-flight requests and return.
    pub async fn run_until_stopped(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> std::io::Result<()> {
        let registry = self.registry.clone();
        let last_word = self.registry.clone();
        let store = self.store.clone();
        http::credentials::spawn_refresh(self.auth.clone(), self.registry.shutdown_signal());
        http::admission::spawn_sampler(self.admission.clone(), self.registry.clone());
        let app = http::app(http::AppState::new(http::state::Shared {
            registry: self.registry,
            auth: self.auth,
            cors_origins: self.cors_origins.into(),
            limits: self.limits,
            gate: self.gate,
            operations: Default::default(),
            sweeps: self.sweeps,
            recordings: self.recordings.clone(),
            admission: self.admission.clone(),
            body_read_timeout: self.edges.body_read_timeout,
        }));
        let deadline = self.shutdown_timeout;
        let recordings = self.recordings.clone();
        let served = serve(self.listener, app, registry, shutdown, deadline, self.edges).await;
        // Recordings in progress get their last samples and summary: complete files.
        recordings.finish_all().await;
        // A clean stop: every run has stopped, so a last checkpoint of each session loses
        // nothing; then the store records that it was closed cleanly.
        if let Some(store) = store {
            last_word.shutdown();
            let failed = last_word.checkpoint_all().await;
            match store.close(failed == 0).await {
                Ok(()) if failed == 0 => tracing::info!("store closed cleanly"),
                Ok(()) => tracing::warn!(failed, "store closed; some final checkpoints failed"),
                Err(e) => tracing::error!("cannot close the store cleanly: {e}"),
            }
        }
        served
    }
}

/// The accept loop: HTTP/1.1 with upgrades (websockets), a header-read timeout that also ends
/// idle kept-alive connections, a cap on open connections, TCP_NODELAY and a bounded send
/// buffer per connection. On `shutdown`, stop accepting, tell the runs and streams
/// (`registry.shutdown()`), let connections finish their requests for at most `deadline`, then
/// drop the rest.
async fn serve(
    listener: TcpListener,
    app: axum::Router,
    registry: Arc<Registry>,
    shutdown: impl Future<Output = ()> + Send + 'static,
    deadline: std::time::Duration,
    edges: Edges,
) -> std::io::Result<()> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    let max = edges.max_connections.clamp(1, u32::MAX as usize);
    let slots = Arc::new(tokio::sync::Semaphore::new(max));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    tokio::pin!(shutdown);
    loop {
        let (tcp, _peer) = tokio::select! {
            _ = &mut shutdown => break,
            r = listener.accept() => match r {
                Ok(c) => c,
                Err(e) => {
                    // Out of descriptors and the like: wait a little instead of spinning.
                    tracing::warn!("accept failed: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        // No Nagle delay for small frames (with the client's delayed ACKs it would hold a frame
        // for up to 40 ms), and a bounded kernel send buffer so a stalled client's backlog stays
        // small (its frames are then skipped and counted as dropped).
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!("cannot set TCP_NODELAY: {e}");
        }
        if let Err(e) = socket2::SockRef::from(&tcp).set_send_buffer_size(SEND_BUFFER_BYTES) {
            tracing::debug!("cannot set SO_SNDBUF: {e}");
        }
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            tokio::spawn(refuse(tcp));
            continue;
        };
        let service = hyper_util::service::TowerToHyperService::new(app.clone());
        let mut stop = stop_rx.clone();
        tokio::spawn(async move {
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(edges.header_read_timeout)
                .max_buf_size(MAX_HEADER_BYTES)
                .max_headers(HTTP_MAX_HEADERS)
                .serve_connection(TokioIo::new(tcp), service)
                .with_upgrades();
            tokio::pin!(conn);
            let stopping = async move {
                let _ = stop.wait_for(|s| *s).await;
            };
            tokio::select! {
                _ = conn.as_mut() => {}
                _ = stopping => {
                    conn.as_mut().graceful_shutdown();
                    let _ = conn.await;
                }
            }
            drop(permit);
        });
    }
    // Runs stop and streams close with a close frame before the server drains.
    registry.shutdown();
    let _ = stop_tx.send(true);
    let all = u32::try_from(max).unwrap_or(u32::MAX);
    if tokio::time::timeout(deadline, slots.acquire_many(all))
        .await
        .is_err()
    {
        tracing::warn!(
            seconds = deadline.as_secs_f64(),
            open = max - slots.available_permits(),
            "shutdown deadline passed; dropping the remaining connections"
        );
    }
    Ok(())
}

/// Largest request head (request line and headers), bytes, and most headers the HTTP layer
/// parses: beyond them it answers a bare 431. Within them, the API answers 431
/// `headers-too-large` (problem+json) for more than [`http::MAX_HEADERS`].
pub const MAX_HEADER_BYTES: usize = 64 * 1024;
/// See [`MAX_HEADER_BYTES`].
pub const HTTP_MAX_HEADERS: usize = 256;

/// Answer a connection over the cap with a 503 and close it.
async fn refuse(mut tcp: tokio::net::TcpStream) {
    use tokio::io::AsyncWriteExt;
    let body = r#"{"type":"/problems/overloaded","title":"Overloaded","status":503,"detail":"too many open connections; retry later"}"#;
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/problem+json\r\n\
         retry-after: 1\r\nconnection: close\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    let _ = tokio::time::timeout(std::time::Duration::from_secs(1), async {
        let _ = tcp.write_all(head.as_bytes()).await;
        let _ = tcp.write_all(body.as_bytes()).await;
        let _ = tcp.shutdown().await;
    })
    .await;
}

/// Load the tokens; when there are none at all (a new store, or an ephemeral server), create an
/// admin token of the default tenant, save it in the data directory (mode 0600) when there is
/// one, and say how to use it. Returns the token created, if one was.
async fn bootstrap(
    auth: &http::credentials::Auth,
    location: Option<&Location>,
) -> Result<Option<String>, StartError> {
    let b = |e: String| StartError::Bootstrap(e);
    let existing = auth.all().await.map_err(|e| b(e.to_string()))?;
    auth.keyring.replace(&existing);
    if !existing.is_empty() {
        return Ok(None);
    }
    let (secret, record) = crate::auth::new_token(
        crate::auth::DEFAULT_TENANT,
        true,
        crate::store::schema::now_ms(),
    );
    auth.add(record).await.map_err(|e| b(e.to_string()))?;
    match location {
        Some(Location::Dir { path, .. }) => {
            let file = path.join(ADMIN_TOKEN_FILE);
            write_private(&file, &secret).map_err(|e| b(format!("{}: {e}", file.display())))?;
            say(&format!(
                "gimbald: created an admin token, saved in {file} (readable by you only). Use it with\n  \
                 export GIMBALD_TOKEN=$(cat {file})\n  \
                 curl -H \"Authorization: Bearer $GIMBALD_TOKEN\" ...\n\
                 Make tokens for others with `gimbald token create --tenant NAME`.\n",
                file = file.display()
            ));
        }
        _ => say(&format!(
            "gimbald: created an admin token (shown only now; this store keeps only its hash):\n  \
             export GIMBALD_TOKEN={secret}\n  \
             curl -H \"Authorization: Bearer $GIMBALD_TOKEN\" ...\n"
        )),
    }
    Ok(Some(secret))
}

/// Print a message to standard error in one write. `eprintln!` with arguments writes it in
/// pieces, and the log lines, which a background thread writes to standard output, can land
/// between them when both go to one file: a token cut in two by a log line can't be copied.
fn say(text: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// Write a file only its owner can read.
fn write_private(path: &std::path::Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut o, 0o600);
    let mut f = o.open(path)?;
    f.write_all(text.as_bytes())?;
    f.write_all(b"\n")?;
    f.sync_all()
}

/// Resolves on SIGINT (Ctrl-C) or, on Unix, SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutdown signal received; finishing in-flight requests");
}
