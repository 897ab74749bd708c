//! The gimbald binary: parse flags, set up logging, serve until SIGINT/SIGTERM.

use std::net::SocketAddr;

use anyhow::Context;
use clap::Parser;
use gimbald::server::{Application, Settings, shutdown_signal};

/// Simulation, control and exact geometry of the double-gimbal mechanism, over HTTP.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Address to listen on.
    #[arg(long, env = "GIMBALD_LISTEN", default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// Cap on live sessions.
    #[arg(long, env = "GIMBALD_MAX_SESSIONS", default_value_t = gimbald::session::DEFAULT_MAX_SESSIONS)]
    max_sessions: usize,
    /// Print the OpenAPI document (the content of api/openapi.json) and exit.
    #[arg(long)]
    print_openapi: bool,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.print_openapi {
        print!("{}", gimbald::http::openapi_json());
        return Ok(());
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("GIMBALD_LOG")
                .unwrap_or_else(|_| "gimbald=info,tower_http=info".into()),
        )
        .init();
    let settings = Settings {
        listen: args.listen,
        max_sessions: args.max_sessions,
    };
    let app = Application::build(&settings)
        .await
        .with_context(|| format!("cannot listen on {}", settings.listen))?;
    tracing::info!(address = %app.local_addr()?, "gimbald listening");
    app.run_until_stopped(shutdown_signal())
        .await
        .context("server error")?;
    tracing::info!("stopped");
    Ok(())
}
