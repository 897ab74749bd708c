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
}

/// Why the application could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The store cannot be used.
    #[error(transparent)]
    Store(#[from] OpenError),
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
}

impl Application {
    /// Open the store and restore its sessions (their runs resume), then bind the listener.
    pub async fn build(settings: &Settings) -> Result<Self, StartError> {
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
        Ok(Self {
            listener,
            registry,
            store,
        })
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
        use axum::serve::ListenerExt;
        let registry = self.registry.clone();
        let last_word = self.registry.clone();
        let store = self.store.clone();
        let app = http::app(self.registry);
        // No Nagle delay for small frames (with the client's delayed ACKs it would hold a frame
        // for up to 40 ms), and a bounded kernel send buffer so a stalled client's backlog stays
        // small (its frames are then skipped and counted as dropped).
        let listener = self.listener.tap_io(|tcp| {
            if let Err(e) = tcp.set_nodelay(true) {
                tracing::debug!("cannot set TCP_NODELAY: {e}");
            }
            if let Err(e) = socket2::SockRef::from(&*tcp).set_send_buffer_size(SEND_BUFFER_BYTES) {
                tracing::debug!("cannot set SO_SNDBUF: {e}");
            }
        });
        let served = axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                shutdown.await;
                // Runs stop and streams close with a close frame before the server drains.
                registry.shutdown();
            })
            .await;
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
