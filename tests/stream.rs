//! Live runs and websocket streams against a real server (tokio-tungstenite).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use gimbald::server::{Application, Settings};
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct App {
    addr: SocketAddr,
    http: reqwest::Client,
}

async fn spawn() -> App {
    let settings = Settings {
        listen: SocketAddr::from(([127, 0, 0, 1], 0)),
        max_sessions: 64,
    };
    let app = Application::build(&settings).await.unwrap();
    let addr = app.local_addr().unwrap();
    tokio::spawn(app.run_until_stopped(std::future::pending()));
    App {
        addr,
        http: reqwest::Client::new(),
    }
}

impl App {
    async fn post(&self, path: &str, body: Value) -> (StatusCode, Value) {
        let r = self
            .http
            .post(format!("http://{}{path}", self.addr))
            .json(&body)
            .send()
            .await
            .unwrap();
        let s = r.status();
        (s, r.json().await.unwrap_or(Value::Null))
    }
    async fn get(&self, path: &str) -> (StatusCode, Value) {
        let r = self
            .http
            .get(format!("http://{}{path}", self.addr))
            .send()
            .await
            .unwrap();
        let s = r.status();
        (s, r.json().await.unwrap_or(Value::Null))
    }
    async fn session(&self) -> String {
        let (s, v) = self
            .post(
                "/v1/sessions",
                json!({
                    "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                    "integrator": {"method": "rk4", "dt": 0.001},
                    "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
                    "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}
                }),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        v["id"].as_str().unwrap().to_string()
    }
    async fn ws(&self, id: &str, query: &str) -> Ws {
        let url = format!("ws://{}/v1/sessions/{id}/stream?{query}", self.addr);
        tokio_tungstenite::connect_async(url)
            .await
            .expect("websocket connects")
            .0
    }
    /// A client with a tiny receive window: its backlog fills quickly when it stops reading.
    async fn ws_small_window(&self, id: &str, query: &str) -> Ws {
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        sock.set_recv_buffer_size(4096).unwrap();
        let stream = sock.connect(self.addr).await.unwrap();
        let url = format!("ws://{}/v1/sessions/{id}/stream?{query}", self.addr);
        let (ws, _) =
            tokio_tungstenite::client_async(url, tokio_tungstenite::MaybeTlsStream::Plain(stream))
                .await
                .unwrap();
        ws
    }
}

/// Next JSON text frame (skipping control frames), with a deadline.
async fn next_json(ws: &mut Ws) -> Value {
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

async fn next_state(ws: &mut Ws) -> Value {
    loop {
        let v = next_json(ws).await;
        if v["type"] == "state" {
            return v;
        }
    }
}

#[tokio::test]
async fn running_session_streams_at_the_requested_rate() {
    let app = spawn().await;
    let id = app.session().await;
    let (s, v) = app
        .post(&format!("/v1/sessions/{id}/run"), json!({"rate": 1.0}))
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["running"], true);
    let mut a = app.ws(&id, "hz=50").await;
    let mut b = app.ws(&id, "hz=20").await;
    next_state(&mut a).await;
    next_state(&mut b).await;
    let start = Instant::now();
    let (mut na, mut nb) = (0, 0);
    let mut last_seq: Option<u64> = None;
    let mut last_t = f64::MIN;
    while start.elapsed() < Duration::from_secs(2) {
        tokio::select! {
            f = next_state(&mut a) => {
                let seq = f["seq"].as_u64().unwrap();
                if let Some(p) = last_seq { assert_eq!(seq, p + 1, "seq must increase by one"); }
                last_seq = Some(seq);
                let t = f["t"].as_f64().unwrap();
                assert!(t >= last_t, "t went back: {t} < {last_t}");
                last_t = t;
                na += 1;
            }
            f = next_state(&mut b) => { assert_eq!(f["type"], "state"); nb += 1; }
        }
    }
    // 50 Hz and 20 Hz over 2 s, within 20 %.
    assert!(
        (80..=120).contains(&na),
        "50 Hz client got {na} frames in 2 s"
    );
    assert!(
        (32..=48).contains(&nb),
        "20 Hz client got {nb} frames in 2 s"
    );
    // Simulated time keeps pace with the wall clock at rate 1.
    let (_, st) = app.get(&format!("/v1/sessions/{id}/state")).await;
    let t = st["t"].as_f64().unwrap();
    let wall = start.elapsed().as_secs_f64();
    assert!(
        t > wall - 0.2 && st["lag"].as_f64().unwrap() < 0.1,
        "t = {t} after {wall} s, lag {}",
        st["lag"]
    );
    // A hand step on a running session is a conflict.
    let (s, v) = app
        .post(&format!("/v1/sessions/{id}/step"), json!({"steps": 1}))
        .await;
    assert_eq!(s, StatusCode::CONFLICT, "{v}");
    let (s, v) = app
        .post(&format!("/v1/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["running"], false);
    let (s, _) = app
        .post(&format!("/v1/sessions/{id}/step"), json!({"steps": 1}))
        .await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
async fn a_stalled_client_slows_neither_the_simulation_nor_other_clients() {
    let app = spawn().await;
    let id = app.session().await;
    app.post(&format!("/v1/sessions/{id}/run"), json!({"rate": 1.0}))
        .await;
    let mut stalled = app.ws_small_window(&id, "hz=500").await;
    next_state(&mut stalled).await;
    let mut live = app.ws(&id, "hz=50").await;
    next_state(&mut live).await;
    // Do not read `stalled` for 3 s; `live` must keep its rate and the simulation its pace.
    let start = Instant::now();
    let t0 = next_state(&mut live).await["t"].as_f64().unwrap();
    let mut n = 0;
    let mut worst_gap = Duration::ZERO;
    let mut last = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        next_state(&mut live).await;
        worst_gap = worst_gap.max(last.elapsed());
        last = Instant::now();
        n += 1;
    }
    let t1 = next_state(&mut live).await["t"].as_f64().unwrap();
    assert!(
        (120..=180).contains(&n),
        "live client got {n} frames in 3 s"
    );
    assert!(
        worst_gap < Duration::from_millis(200),
        "live client waited {worst_gap:?} for a frame"
    );
    assert!(
        (t1 - t0) > 2.8,
        "simulation advanced only {} s in 3 s",
        t1 - t0
    );
    // The stalled client, reading again, is told that frames were skipped.
    let mut dropped = 0;
    for _ in 0..2000 {
        let f = next_state(&mut stalled).await;
        dropped += f["dropped"].as_u64().unwrap();
        if dropped > 0 {
            break;
        }
    }
    assert!(
        dropped > 0,
        "the stalled client was not told about skipped frames"
    );
}

#[tokio::test]
async fn commands_over_the_socket() {
    let app = spawn().await;
    let id = app.session().await;
    let mut ws = app.ws(&id, "hz=30").await;
    let first = next_state(&mut ws).await;
    assert_eq!(first["reference"]["theta"], 1.0);
    // Malformed and invalid commands: error frames, and the socket stays usable.
    ws.send(Message::text("{not json")).await.unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(e["type"], "error");
    assert_eq!(e["status"], 400);
    ws.send(Message::text(r#"{"type": "teleport", "id": 7}"#))
        .await
        .unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(
        (e["type"].as_str(), e["id"].as_i64(), e["status"].as_u64()),
        (Some("error"), Some(7), Some(422))
    );
    assert!(e["detail"].as_str().unwrap().contains("teleport"));
    // set_reference changes the reference in the next frames.
    ws.send(Message::text(r#"{"type": "set_reference", "id": "r1", "reference": {"type": "setpoint", "theta": -0.5, "phi": 0.25}}"#)).await.unwrap();
    loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "ack" {
            assert_eq!(v["id"], "r1");
            break;
        }
    }
    let f = next_state(&mut ws).await;
    assert_eq!(f["reference"]["theta"], -0.5);
    assert_eq!(f["reference"]["phi"], 0.25);
    // step and run/pause commands.
    ws.send(Message::text(
        r#"{"type": "step", "id": 1, "duration": 0.5}"#,
    ))
    .await
    .unwrap();
    let ack = loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "ack" {
            break v;
        }
    };
    assert!((ack["t"].as_f64().unwrap() - 0.5).abs() < 1e-9);
    ws.send(Message::text(r#"{"type": "set_controller", "id": 2, "controller": {"type": "pid", "kp": [-1, 1], "kd": [1, 1]}}"#)).await.unwrap();
    let e = loop {
        let v = next_json(&mut ws).await;
        if v["type"] != "state" {
            break v;
        }
    };
    assert_eq!(
        (e["type"].as_str(), e["id"].as_i64()),
        (Some("error"), Some(2))
    );
    ws.send(Message::text(
        r#"{"type": "run", "id": 3, "rate": 2.0, "until": 1.0}"#,
    ))
    .await
    .unwrap();
    // Running to until = 1.0 at rate 2 takes about 0.25 s; then the session stops by itself.
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let f = next_json(&mut ws).await;
        if f["type"] == "state" && f["running"] == false && f["t"].as_f64().unwrap() >= 0.999 {
            break;
        }
        assert!(Instant::now() < deadline, "run to until never finished");
    }
    let (_, st) = app.get(&format!("/v1/sessions/{id}/state")).await;
    assert!((st["t"].as_f64().unwrap() - 1.0).abs() < 1e-9, "{st}");
    // History resumes with ?since.
    let (_, traj) = app
        .get(&format!("/v1/sessions/{id}/trajectory?since=0.9"))
        .await;
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 100);
    assert!(samples[0]["t"].as_f64().unwrap() > 0.9);
}

#[tokio::test]
async fn deleting_a_session_closes_its_streams_and_unknown_sessions_are_404() {
    let app = spawn().await;
    let id = app.session().await;
    app.post(&format!("/v1/sessions/{id}/run"), json!({"rate": 1.0}))
        .await;
    let mut ws = app.ws(&id, "every=10&format=binary").await;
    // Binary frames: 18 little-endian f64, seq first.
    let mut seqs = vec![];
    while seqs.len() < 5 {
        if let Message::Binary(b) = ws.next().await.unwrap().unwrap() {
            assert_eq!(b.len(), 18 * 8);
            seqs.push(f64::from_le_bytes(b[0..8].try_into().unwrap()));
            let step = f64::from_le_bytes(b[32..40].try_into().unwrap());
            assert_eq!(
                step as u64 % 10,
                0,
                "every=10 frames land on every tenth step"
            );
        }
    }
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1.0), "{seqs:?}");
    let r = app
        .http
        .delete(format!("http://{}/v1/sessions/{id}", app.addr))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let close = loop {
        match tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .unwrap()
        {
            Some(Ok(Message::Close(c))) => break c,
            Some(Ok(_)) => continue,
            other => panic!("expected a close frame, got {other:?}"),
        }
    };
    let close = close.expect("close frame with a code");
    assert_eq!(close.code, CloseCode::from(4000));
    assert_eq!(close.reason.as_str(), "session deleted");
    // Unknown session: 404 before the upgrade.
    let url = format!(
        "ws://{}/v1/sessions/00000000-0000-4000-8000-000000000000/stream",
        app.addr
    );
    match tokio_tungstenite::connect_async(url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 404),
        other => panic!("expected HTTP 404, got {other:?}"),
    }
}

#[tokio::test]
async fn a_max_rate_run_keeps_the_server_responsive() {
    let app = spawn().await;
    let id = app.session().await;
    let (s, v) = app
        .post(
            &format!("/v1/sessions/{id}/run"),
            json!({"rate": "max", "until": 1.0e5}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut worst = Duration::ZERO;
    for _ in 0..40 {
        let start = Instant::now();
        let (s, _) = app.get("/healthz").await;
        assert_eq!(s, StatusCode::OK);
        worst = worst.max(start.elapsed());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let (_, st) = app.get(&format!("/v1/sessions/{id}/state")).await;
    assert_eq!(st["running"], true);
    assert!(
        st["t"].as_f64().unwrap() > 1.0,
        "a max run should be far ahead of the wall clock: {}",
        st["t"]
    );
    assert!(
        worst < Duration::from_millis(50),
        "healthz took {worst:?} during a max run"
    );
    // Deleting a running session stops it cleanly.
    let r = app
        .http
        .delete(format!("http://{}/v1/sessions/{id}", app.addr))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    // Bad run requests.
    let id = app.session().await;
    for body in [
        json!({"rate": 0}),
        json!({"rate": 5000}),
        json!({"rate": "max"}),
        json!({"rate": "fast"}),
        json!({"rate": 1, "until": -1}),
    ] {
        let (s, v) = app
            .post(&format!("/v1/sessions/{id}/run"), body.clone())
            .await;
        assert!(s == StatusCode::UNPROCESSABLE_ENTITY, "{body}: {s} {v}");
    }
}

#[tokio::test]
async fn server_shutdown_closes_streams_with_1001() {
    let settings = Settings {
        listen: SocketAddr::from(([127, 0, 0, 1], 0)),
        max_sessions: 4,
    };
    let server = Application::build(&settings).await.unwrap();
    let addr = server.local_addr().unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(server.run_until_stopped(async move {
        let _ = stop_rx.await;
    }));
    let app = App {
        addr,
        http: reqwest::Client::new(),
    };
    let id = app.session().await;
    app.post(&format!("/v1/sessions/{id}/run"), json!({"rate": 1.0}))
        .await;
    let mut ws = app.ws(&id, "hz=20").await;
    next_state(&mut ws).await;
    stop_tx.send(()).unwrap();
    let close = loop {
        match tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .unwrap()
        {
            Some(Ok(Message::Close(c))) => break c.expect("a close code"),
            Some(Ok(_)) => continue,
            other => panic!("expected a close frame, got {other:?}"),
        }
    };
    assert_eq!(close.code, CloseCode::Away);
    assert_eq!(close.reason.as_str(), "server shutting down");
    // The server finishes draining and returns.
    tokio::time::timeout(Duration::from_secs(5), handle)
        .await
        .expect("server stops")
        .unwrap()
        .unwrap();
}
