//! The edges of the service: request ids on every answer and in every problem, same-origin
//! CORS by default, readiness, the websocket size cap and protocol close codes, command id
//! caps, and a shutdown that a half-sent request cannot hold past its deadline.

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::json;
use tokio::io::AsyncWriteExt;
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{TestApp, fig10_inertia, next_json};

#[tokio::test]
async fn every_answer_has_a_request_id_and_problems_carry_it() {
    let app = TestApp::spawn().await;
    let r = app
        .client
        .get(app.url("/v1/sessions/00000000-0000-0000-0000-000000000000"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    assert_eq!(id.len(), 36, "{id}");
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["request_id"], id.as_str());
    // A client's own id is kept.
    let r = app
        .client
        .get(app.url("/healthz"))
        .header("x-request-id", "my-trace-1")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["x-request-id"], "my-trace-1");
}

#[tokio::test]
async fn cross_origin_callers_get_no_cors_grant_by_default() {
    let app = TestApp::spawn().await;
    let r = app
        .client
        .get(app.url("/v1/sessions"))
        .header("origin", "https://elsewhere.example")
        .send()
        .await
        .unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    let r = app
        .client
        .request(reqwest::Method::OPTIONS, app.url("/v1/sessions"))
        .header("origin", "https://elsewhere.example")
        .header("access-control-request-method", "DELETE")
        .send()
        .await
        .unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
}

#[tokio::test]
async fn readyz_answers_while_serving() {
    let app = TestApp::spawn().await;
    let r = app.client.get(app.url("/readyz")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
}

async fn session(app: &TestApp) -> String {
    app.create(&json!({"inertia": fig10_inertia()})).await
}

/// The close frame a stream ends with.
async fn close_code(ws: &mut crate::helpers::Ws) -> u16 {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
            Ok(Some(Ok(Message::Close(Some(f))))) => return u16::from(f.code),
            Ok(Some(Ok(_))) => continue,
            other => panic!("no close frame: {other:?}"),
        }
    }
    panic!("no close frame")
}

#[tokio::test]
async fn a_10_mb_websocket_message_is_refused_with_1009() {
    let app = TestApp::spawn().await;
    let id = session(&app).await;
    let mut ws = app.stream(&id, "hz=1").await;
    let _first = next_json(&mut ws).await;
    let big = "x".repeat(10 << 20);
    // The server may close before the whole message is written.
    let _ = ws.send(Message::Text(big.into())).await;
    assert_eq!(close_code(&mut ws).await, 1009);
}

#[tokio::test]
async fn invalid_utf8_in_a_text_frame_is_closed_with_1007() {
    let app = TestApp::spawn().await;
    let id = session(&app).await;
    let (mut raw, _) =
        tokio_tungstenite::connect_async(format!("ws://{}/v1/sessions/{id}/stream?hz=1", app.addr))
            .await
            .unwrap();
    let _ = raw.next().await;
    // A text frame whose payload is not UTF-8, sent as a raw frame.
    let frame = tokio_tungstenite::tungstenite::protocol::frame::Frame::message(
        vec![0xff, 0xfe, 0xfd],
        tokio_tungstenite::tungstenite::protocol::frame::coding::OpCode::Data(
            tokio_tungstenite::tungstenite::protocol::frame::coding::Data::Text,
        ),
        true,
    );
    let _ = raw.send(Message::Frame(frame)).await;
    assert_eq!(close_code(&mut raw).await, 1007);
}

#[tokio::test]
async fn oversized_command_ids_are_not_echoed() {
    let app = TestApp::spawn().await;
    let id = session(&app).await;
    let mut ws = app.stream(&id, "hz=1").await;
    let _first = next_json(&mut ws).await;
    let cmd = json!({"type": "pause", "id": "i".repeat(10_000)}).to_string();
    ws.send(Message::Text(cmd.into())).await.unwrap();
    let e = loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "error" {
            break v;
        }
    };
    assert_eq!(e["id"], serde_json::Value::Null, "{e}");
    assert!(e.to_string().len() < 2000);
}

#[tokio::test]
async fn a_half_sent_request_cannot_hold_shutdown_past_its_deadline() {
    let deadline = Duration::from_millis(800);
    let (app, stop) = TestApp::spawn_stoppable_with_deadline(deadline).await;
    let mut conn = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    conn.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a")
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    stop.stop.send(()).unwrap();
    let r = tokio::time::timeout(deadline * 5, stop.handle).await;
    assert!(
        r.is_ok(),
        "the server was still running {:?} after the stop",
        deadline * 5
    );
    drop(conn);
}

fn edges(max_connections: usize, header_read_timeout_ms: u64) -> gimbald::server::Edges {
    gimbald::server::Edges {
        max_connections,
        header_read_timeout: Duration::from_millis(header_read_timeout_ms),
        body_read_timeout: Duration::from_millis(500),
    }
}

/// Wait until the server closes `conn` (a read returns 0 or an error); how long it took.
async fn closed_within(conn: &mut tokio::net::TcpStream, limit: Duration) -> Option<Duration> {
    use tokio::io::AsyncReadExt;
    let t0 = Instant::now();
    let mut buf = vec![0u8; 4096];
    loop {
        match tokio::time::timeout_at((t0 + limit).into(), conn.read(&mut buf)).await {
            Err(_) => return None,
            Ok(Ok(0)) | Ok(Err(_)) => return Some(t0.elapsed()),
            Ok(Ok(_)) => continue,
        }
    }
}

#[tokio::test]
async fn slowloris_and_idle_connections_are_closed_by_the_header_read_timeout() {
    let app = TestApp::spawn_with_edges(edges(64, 500)).await;
    // Slowloris: a header that never ends.
    let mut slow = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    slow.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a")
        .await
        .unwrap();
    let t = closed_within(&mut slow, Duration::from_secs(5)).await;
    assert!(t.is_some_and(|t| t >= Duration::from_millis(400)), "{t:?}");
    // Idle: connected, never sends anything.
    let mut idle = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    let t = closed_within(&mut idle, Duration::from_secs(5)).await;
    assert!(t.is_some(), "an idle connection stayed open");
    // Kept alive after a request, then idle.
    let mut kept = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    kept.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    let t = closed_within(&mut kept, Duration::from_secs(5)).await;
    assert!(t.is_some(), "a kept-alive idle connection stayed open");
    // The server still serves.
    assert_eq!(app.healthz().await.status, StatusCode::OK);
}

#[tokio::test]
async fn a_body_that_never_arrives_gets_408_and_nothing_is_created() {
    use tokio::io::AsyncReadExt;
    let app = TestApp::spawn_with_edges(edges(64, 5_000)).await;
    let mut conn = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    // Headers promise 100 bytes; two arrive.
    conn.write_all(
        b"POST /v1/sessions HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\n\
          content-length: 100\r\n\r\n{\"",
    )
    .await
    .unwrap();
    let t0 = Instant::now();
    let mut answer = vec![0u8; 4096];
    let n = tokio::time::timeout(Duration::from_secs(5), conn.read(&mut answer))
        .await
        .expect("answered before the test's limit")
        .unwrap();
    let answer = String::from_utf8_lossy(&answer[..n]);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("/problems/request-timeout"), "{answer}");
    assert!(
        t0.elapsed() >= Duration::from_millis(400),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(
        app.list_sessions().await.body["sessions"]
            .as_array()
            .unwrap()
            .len(),
        0
    );
}

#[tokio::test]
async fn connections_over_the_cap_get_503_overloaded_and_the_server_recovers() {
    use tokio::io::AsyncReadExt;
    let app = TestApp::spawn_with_edges(edges(4, 5_000)).await;
    let mut held = Vec::new();
    for _ in 0..4 {
        held.push(tokio::net::TcpStream::connect(app.addr).await.unwrap());
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut extra = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    let mut answer = String::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), extra.read_to_string(&mut answer)).await;
    assert!(answer.starts_with("HTTP/1.1 503"), "{answer}");
    assert!(
        answer.contains("/problems/overloaded") && answer.contains("retry-after: 1"),
        "{answer}"
    );
    drop(held);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(app.healthz().await.status, StatusCode::OK);
}

#[tokio::test]
async fn too_many_headers_get_a_problem_431() {
    let app = TestApp::spawn().await;
    let mut rb = app.client.get(app.url("/v1/sessions"));
    for k in 0..200 {
        rb = rb.header(format!("x-h{k}"), "v");
    }
    let r = rb.send().await.unwrap();
    assert_eq!(r.status(), StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    // Answered before routing, and still with the request's id.
    let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(v["type"], "/problems/headers-too-large", "{v}");
    assert_eq!(v["request_id"], id.as_str(), "{v}");
}
