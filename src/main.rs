//! The gimbald binary: parse flags, set up logging, open the store, serve until SIGINT/SIGTERM.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use gimbald::server::{Application, Settings, StartError, shutdown_signal};
use gimbald::store::Location;

/// Exit code when the store cannot be used (locked, corrupt, foreign, newer, unreachable).
const EXIT_STORE: u8 = 2;
/// Exit code of other start-up and serving failures.
const EXIT_FAILURE: u8 = 1;

/// Simulation, control and exact geometry of the double-gimbal mechanism, over HTTP.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Address to listen on.
    #[arg(
        long,
        env = "GIMBALD_LISTEN",
        default_value = "127.0.0.1:8080",
        global = true
    )]
    listen: SocketAddr,
    /// Cap on live sessions.
    #[arg(long, env = "GIMBALD_MAX_SESSIONS", default_value_t = gimbald::session::DEFAULT_MAX_SESSIONS)]
    max_sessions: usize,
    /// Directory of the embedded store (SQLite), created if missing; one gimbald per directory.
    #[arg(
        long,
        env = "GIMBALD_DATA_DIR",
        default_value = "gimbald-data",
        global = true
    )]
    data_dir: PathBuf,
    /// Largest size of the embedded store, MiB (writes beyond it get 503 storage-unavailable,
    /// as on a full disk). Default: no cap.
    #[arg(long, env = "GIMBALD_MAX_STORE_MB")]
    max_store_mb: Option<u64>,
    /// Keep sessions in PostgreSQL instead (postgres://user:password@host:port/database).
    #[arg(long, env = "GIMBALD_DATABASE_URL", global = true)]
    database_url: Option<String>,
    /// Where recordings of live runs (MCAP files) are written (default: `recordings` in the
    /// data directory).
    #[arg(long, env = "GIMBALD_RECORDINGS_DIR")]
    recordings_dir: Option<PathBuf>,
    /// Keep sessions in memory only: everything is lost when the process stops.
    #[arg(long, env = "GIMBALD_EPHEMERAL")]
    ephemeral: bool,
    /// Allow browser pages from this origin to call the API (repeatable; default: same-origin
    /// only).
    #[arg(
        long = "cors-origin",
        env = "GIMBALD_CORS_ORIGINS",
        value_delimiter = ','
    )]
    cors_origins: Vec<String>,
    /// After SIGTERM, seconds in-flight requests may take before the remaining connections are
    /// closed and the process exits.
    #[arg(long, env = "GIMBALD_SHUTDOWN_TIMEOUT", default_value_t = 10.0)]
    shutdown_timeout: f64,
    /// Sessions a tenant may hold (non-admin tokens).
    #[arg(long, env = "GIMBALD_QUOTA_SESSIONS", default_value_t = 64)]
    quota_sessions: usize,
    /// History samples a tenant's sessions may keep in all (136 bytes each).
    #[arg(
        long,
        env = "GIMBALD_QUOTA_HISTORY_SAMPLES",
        default_value_t = 2_000_000
    )]
    quota_history_samples: u64,
    /// Sessions a tenant may run at once.
    #[arg(long, env = "GIMBALD_QUOTA_RUNNING", default_value_t = 16)]
    quota_running: usize,
    /// Heavy jobs (long steps, geometry, analysis, large downloads) a tenant may have running
    /// or waiting at once.
    #[arg(long, env = "GIMBALD_QUOTA_HEAVY_JOBS", default_value_t = 2)]
    quota_heavy_jobs: usize,
    /// Sweeps a tenant may have queued or running at once.
    #[arg(long, env = "GIMBALD_QUOTA_SWEEPS", default_value_t = 2)]
    quota_sweeps: usize,
    /// Output intervals (runs x duration / dt) one sweep of a tenant may take.
    #[arg(
        long,
        env = "GIMBALD_QUOTA_SWEEP_STEPS",
        default_value_t = 2_000_000_000
    )]
    quota_sweep_steps: u64,
    /// Heavy jobs running at once over all tenants (default: one per CPU core).
    #[arg(long, env = "GIMBALD_HEAVY_SLOTS")]
    heavy_slots: Option<usize>,
    /// Heavy requests that may wait for a slot at once (one more is 503 `overloaded`).
    #[arg(long, env = "GIMBALD_HEAVY_QUEUE", default_value_t = 64)]
    heavy_queue: usize,
    /// Seconds a heavy request may wait for a slot before it is answered 503 `overloaded`.
    #[arg(long, env = "GIMBALD_HEAVY_WAIT", default_value_t = 2.0)]
    heavy_wait: f64,
    /// Share of the cores (0 to 1) the runners may use before new runs are refused with 503
    /// `overloaded` (runs already going continue and report their lag); 1 admits every run.
    #[arg(long, env = "GIMBALD_RUN_ADMISSION_LOAD", default_value_t = gimbald::http::admission::DEFAULT_THRESHOLD)]
    run_admission_load: f64,
    /// Most output intervals (runs x duration / dt) one sweep may take, for every tenant,
    /// admins included.
    #[arg(long, env = "GIMBALD_SWEEP_MAX_STEPS", default_value_t = gimbald::http::sweep_jobs::DEFAULT_MAX_STEPS)]
    sweep_max_steps: f64,
    /// Requests per second a tenant may make (sustained; bursts of twice that).
    #[arg(long, env = "GIMBALD_QUOTA_RATE", default_value_t = 200.0)]
    quota_rate: f64,
    /// A JSON file of per-tenant quotas: {"lab-a": {"sessions": 8, "rate": 50, ...}}; fields
    /// left out take the defaults above.
    #[arg(long, env = "GIMBALD_TENANT_QUOTAS")]
    tenant_quotas: Option<PathBuf>,
    /// Most connections served at once (one more is answered 503 and closed).
    #[arg(long, env = "GIMBALD_MAX_CONNECTIONS", default_value_t = 4096)]
    max_connections: usize,
    /// Seconds a client has to send a request's headers (after connecting, or between requests
    /// on a kept-alive connection).
    #[arg(long, env = "GIMBALD_HEADER_READ_TIMEOUT", default_value_t = 10.0)]
    header_read_timeout: f64,
    /// Seconds a request's body may take to arrive once its handler reads it (then 408).
    #[arg(long, env = "GIMBALD_BODY_READ_TIMEOUT", default_value_t = 30.0)]
    body_read_timeout: f64,
    /// Log format: `text` (colored on a terminal) or `json` (one object per line).
    #[arg(long, env = "GIMBALD_LOG_FORMAT", default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
    /// Serve without authentication (every request acts as an admin); loopback addresses only.
    #[arg(long, env = "GIMBALD_NO_AUTH")]
    no_auth: bool,
    /// Print the OpenAPI document (the content of api/openapi.json) and exit.
    #[arg(long)]
    print_openapi: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Exit 0 when the server at --listen answers GET /healthz with 200 (for container
    /// HEALTHCHECKs: the image has no curl).
    Healthcheck,
    /// Manage API tokens in the store (beside a running server or not; it sees changes
    /// within 2 s).
    Token {
        #[command(subcommand)]
        action: TokenAction,
    },
    /// Parameter sweeps from the command line: one shard per process (README, "Sweeps").
    Sweep {
        #[command(subcommand)]
        action: gimbald::cli::SweepAction,
    },
}

#[derive(Debug, Subcommand)]
enum TokenAction {
    /// Create a token and print it (once: only its hash is kept).
    Create {
        /// The tenant it acts for.
        #[arg(long)]
        tenant: String,
        /// An admin token (sees every tenant's sessions, manages tokens).
        #[arg(long)]
        admin: bool,
    },
    /// List tokens (ids, tenants, revoked or not; never the secrets).
    List,
    /// Revoke a token by id.
    Revoke {
        /// The token's id (the 8 hex digits `list` shows).
        id: String,
    },
}

/// Per-tenant quotas from a JSON file; missing fields take `defaults`.
fn read_tenant_quotas(
    path: &std::path::Path,
    defaults: gimbald::http::quota::Quotas,
) -> Result<std::collections::HashMap<String, gimbald::http::quota::Quotas>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let raw: std::collections::HashMap<String, serde_json::Value> =
        serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let mut out = std::collections::HashMap::new();
    for (tenant, v) in raw {
        gimbald::auth::valid_tenant(&tenant)?;
        let mut merged = serde_json::to_value(defaults).map_err(|e| e.to_string())?;
        if let (Some(m), Some(o)) = (merged.as_object_mut(), v.as_object()) {
            for (k, x) in o {
                m.insert(k.clone(), x.clone());
            }
        }
        let q: gimbald::http::quota::Quotas =
            serde_json::from_value(merged).map_err(|e| format!("{tenant}: {e}"))?;
        out.insert(tenant, q);
    }
    Ok(out)
}

/// GET /healthz on the listen address (an unspecified address means this host), 2 s timeout.
fn healthcheck(listen: SocketAddr) -> Result<(), String> {
    use std::io::{Read, Write};
    let mut addr = listen;
    if addr.ip().is_unspecified() {
        addr.set_ip(match addr {
            SocketAddr::V4(_) => std::net::Ipv4Addr::LOCALHOST.into(),
            SocketAddr::V6(_) => std::net::Ipv6Addr::LOCALHOST.into(),
        });
    }
    let timeout = std::time::Duration::from_secs(2);
    let mut s =
        std::net::TcpStream::connect_timeout(&addr, timeout).map_err(|e| format!("{addr}: {e}"))?;
    s.set_read_timeout(Some(timeout))
        .map_err(|e| e.to_string())?;
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .map_err(|e| e.to_string())?;
    let mut head = [0u8; 12];
    s.read_exact(&mut head).map_err(|e| e.to_string())?;
    if &head[..9] == b"HTTP/1.1 " && &head[9..12] == b"200" {
        Ok(())
    } else {
        Err(format!("answer: {}", String::from_utf8_lossy(&head)))
    }
}

/// Run a `token` command against the store.
async fn token_command(location: Location, action: TokenAction) -> Result<(), String> {
    let store = gimbald::store::Store::open_admin(location)
        .await
        .map_err(|e| e.to_string())?;
    let out = match action {
        TokenAction::Create { tenant, admin } => {
            gimbald::auth::valid_tenant(&tenant)?;
            let (secret, record) =
                gimbald::auth::new_token(&tenant, admin, gimbald::store::schema::now_ms());
            let id = record.id.clone();
            store.add_token(record).await.map_err(|e| e.to_string())?;
            eprintln!(
                "token {id} for tenant {tenant}{}; it is shown only now:",
                if admin { " (admin)" } else { "" }
            );
            println!("{secret}");
            Ok(())
        }
        TokenAction::List => {
            let tokens = store.tokens().await.map_err(|e| e.to_string())?;
            println!(
                "{:<10} {:<24} {:<6} {:<8}",
                "id", "tenant", "admin", "state"
            );
            for t in tokens {
                println!(
                    "{:<10} {:<24} {:<6} {:<8}",
                    t.id,
                    t.tenant,
                    if t.admin { "yes" } else { "no" },
                    if t.revoked.is_some() {
                        "revoked"
                    } else {
                        "live"
                    }
                );
            }
            Ok(())
        }
        TokenAction::Revoke { id } => match store.revoke_token(&id).await {
            Ok(true) => {
                eprintln!("revoked {id} (a running server drops it within 2 s)");
                Ok(())
            }
            Ok(false) => Err(format!("no live token with id {id}")),
            Err(e) => Err(e.to_string()),
        },
    };
    let _ = store.close(false).await;
    out
}

#[tokio::main]
async fn main() -> ExitCode {
    let args = Args::parse();
    if args.print_openapi {
        print!("{}", gimbald::http::openapi_json());
        return ExitCode::SUCCESS;
    }
    if let Some(Command::Sweep { action }) = args.command {
        return match gimbald::cli::sweep(action) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("gimbald sweep: {e}");
                ExitCode::from(EXIT_FAILURE)
            }
        };
    }
    let filter = tracing_subscriber::EnvFilter::try_from_env("GIMBALD_LOG")
        .unwrap_or_else(|_| "gimbald=info".into());
    // Lines are written by a background thread, many per write, so a request never waits on
    // the terminal or the log file and makes no system call for its line (src/log_sink.rs);
    // nothing is dropped, and the guard writes what is left when main returns.
    let (writer, _log_flush) = gimbald::log_sink::LogSink::new(std::io::stdout());
    if args.log_format == "json" {
        tracing_subscriber::fmt()
            .json()
            .with_current_span(true)
            .with_env_filter(filter)
            .with_writer(writer)
            .event_format(gimbald::http::access_log::JsonLines::default())
            .init();
    } else {
        tracing_subscriber::fmt()
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stdout()))
            .with_env_filter(filter)
            .with_writer(writer)
            .init();
    }
    if !(args.shutdown_timeout.is_finite() && args.shutdown_timeout >= 0.0) {
        eprintln!("gimbald: --shutdown-timeout must be a number of seconds >= 0");
        return ExitCode::from(EXIT_FAILURE);
    }
    if let Some(Command::Healthcheck) = args.command {
        return match healthcheck(args.listen) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("gimbald healthcheck: {e}");
                ExitCode::from(EXIT_FAILURE)
            }
        };
    }
    if let Some(Command::Token { action }) = args.command {
        let location = match args.database_url {
            Some(url) => Location::Postgres(url),
            None => Location::Dir {
                path: args.data_dir,
                max_bytes: None,
            },
        };
        return match token_command(location, action).await {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("gimbald: {e}");
                ExitCode::from(EXIT_STORE)
            }
        };
    }
    if args.ephemeral && args.database_url.is_some() {
        eprintln!("gimbald: --ephemeral and --database-url exclude each other");
        return ExitCode::from(EXIT_FAILURE);
    }
    let recordings_dir = args
        .recordings_dir
        .clone()
        .or_else(|| (!args.ephemeral).then(|| args.data_dir.join("recordings")));
    let store = if args.ephemeral {
        tracing::warn!("--ephemeral: sessions are kept in memory only and lost at exit");
        None
    } else if let Some(url) = args.database_url {
        Some(Location::Postgres(url))
    } else {
        Some(Location::Dir {
            path: args.data_dir,
            max_bytes: args.max_store_mb.map(|mb| mb << 20),
        })
    };
    if !(args.quota_rate.is_finite() && args.quota_rate > 0.0) {
        eprintln!("gimbald: --quota-rate must be a positive number of requests per second");
        return ExitCode::from(EXIT_FAILURE);
    }
    let quotas = gimbald::http::quota::Quotas {
        sessions: args.quota_sessions,
        history_samples: args.quota_history_samples,
        running: args.quota_running,
        heavy_jobs: args.quota_heavy_jobs,
        sweeps: args.quota_sweeps,
        sweep_steps: args.quota_sweep_steps,
        rate: args.quota_rate,
        burst: 2.0 * args.quota_rate,
    };
    let tenant_quotas = match &args.tenant_quotas {
        None => Default::default(),
        Some(path) => match read_tenant_quotas(path, quotas) {
            Ok(q) => q,
            Err(e) => {
                eprintln!("gimbald: {}: {e}", path.display());
                return ExitCode::from(EXIT_FAILURE);
            }
        },
    };
    let settings = Settings {
        listen: args.listen,
        max_sessions: args.max_sessions,
        store,
        auth: !args.no_auth,
        cors_origins: args.cors_origins,
        shutdown_timeout: std::time::Duration::from_secs_f64(args.shutdown_timeout),
        quotas,
        tenant_quotas,
        edges: gimbald::server::Edges {
            max_connections: args.max_connections,
            header_read_timeout: std::time::Duration::from_secs_f64(
                args.header_read_timeout.clamp(0.1, 3600.0),
            ),
            body_read_timeout: std::time::Duration::from_secs_f64(
                args.body_read_timeout.clamp(0.1, 3600.0),
            ),
        },
        gate: gimbald::http::gate::GateSettings {
            slots: args
                .heavy_slots
                .unwrap_or(gimbald::http::gate::GateSettings::default().slots),
            queue: args.heavy_queue,
            wait: std::time::Duration::from_secs_f64(args.heavy_wait.clamp(0.0, 3600.0)),
        },
        recordings_dir,
        run_admission_load: args.run_admission_load.clamp(0.0, 1.0),
        sweep_max_steps: args.sweep_max_steps,
    };
    let app = match Application::build(&settings).await {
        Ok(app) => app,
        Err(e) => {
            eprintln!("gimbald: {e}");
            tracing::error!("cannot start: {e}");
            return ExitCode::from(match e {
                StartError::Store(_) | StartError::Bootstrap(_) => EXIT_STORE,
                StartError::Listen { .. } | StartError::OpenWithoutAuth(_) => EXIT_FAILURE,
            });
        }
    };
    match app.local_addr() {
        Ok(addr) => tracing::info!(address = %addr, "gimbald listening"),
        Err(e) => tracing::warn!("cannot read the bound address: {e}"),
    }
    if let Err(e) = app.run_until_stopped(shutdown_signal()).await {
        eprintln!("gimbald: server error: {e}");
        return ExitCode::from(EXIT_FAILURE);
    }
    tracing::info!("stopped");
    ExitCode::SUCCESS
}
