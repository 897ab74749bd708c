//! The ceiling for the state-read benchmark: a minimal axum server that answers
//! `GET /v1/sessions/{id}/state` with a fixed, pre-serialized body (the bytes of a real
//! gimbald state), on the same runtime and HTTP stack as gimbald.
//! `scripts/state_bench.sh` runs it beside gimbald and compares requests/s.
//!
//!     cargo run --release --example baseline -- 127.0.0.1:18090 state.json

use axum::Router;
use axum::body::Bytes;
use axum::http::header;
use axum::routing::get;

#[tokio::main]
async fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(addr), Some(file)) = (args.next(), args.next()) else {
        eprintln!("usage: baseline LISTEN_ADDR BODY_FILE");
        std::process::exit(2);
    };
    let body = Bytes::from(std::fs::read(&file)?);
    let app = Router::new().route(
        "/v1/sessions/{id}/state",
        get(move || {
            let body = body.clone();
            async move { ([(header::CONTENT_TYPE, "application/json")], body) }
        }),
    );
    let listener = tokio::net::TcpListener::bind(&addr).await?;
    axum::serve(listener, app).await
}
