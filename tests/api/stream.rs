//! Live runs and websocket streams against a real server (tokio-tungstenite).

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::json;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

use crate::helpers::{TestApp, assert_problem, f, fig10_inertia, next_json, next_state};

/// A PID session tracking the setpoint (1, 0.5).
async fn session(app: &TestApp) -> String {
    app.create(&json!({
        "inertia": fig10_inertia(),
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}
    }))
    .await
}

#[tokio::test]
async fn running_session_streams_at_the_requested_rate() {
    let app = TestApp::spawn_for_timing().await;
    let id = session(&app).await;
    let r = app.run(&id, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["running"], true);
    let mut a = app.stream(&id, "hz=50").await;
    let mut b = app.stream(&id, "hz=20").await;
    next_state(&mut a).await;
    next_state(&mut b).await;
    let start = Instant::now();
    let (mut na, mut nb) = (0, 0);
    let mut last_seq: Option<u64> = None;
    let mut last_t = f64::MIN;
    while start.elapsed() < Duration::from_secs(2) {
        tokio::select! {
            fr = next_state(&mut a) => {
                let seq = fr["seq"].as_u64().unwrap();
                if let Some(p) = last_seq { assert_eq!(seq, p + 1, "seq must increase by one"); }
                last_seq = Some(seq);
                let t = f(&fr["t"]);
                assert!(t >= last_t, "t went back: {t} < {last_t}");
                last_t = t;
                na += 1;
            }
            fr = next_state(&mut b) => { assert_eq!(fr["type"], "state"); nb += 1; }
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
    let st = app.state(&id).await.body;
    let t = f(&st["t"]);
    let wall = start.elapsed().as_secs_f64();
    assert!(
        t > wall - 0.2 && f(&st["lag"]) < 0.1,
        "t = {t} after {wall} s, lag {}",
        st["lag"]
    );
    // A hand step on a running session is a conflict.
    let r = app.step(&id, &json!({"steps": 1})).await;
    assert_problem(&r, StatusCode::CONFLICT, "session-running");
    let r = app.pause(&id).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body["running"], false);
    let r = app.step(&id, &json!({"steps": 1})).await;
    assert_eq!(r.status, StatusCode::OK);
}

#[tokio::test]
async fn a_stalled_client_slows_neither_the_simulation_nor_other_clients() {
    let app = TestApp::spawn_for_timing().await;
    let id = session(&app).await;
    let r = app.run(&id, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let mut stalled = app.stream_small_window(&id, "hz=500").await;
    next_state(&mut stalled).await;
    let mut live = app.stream(&id, "hz=50").await;
    next_state(&mut live).await;
    // Do not read `stalled` for 3 s; `live` must keep its rate and the simulation its pace.
    let start = Instant::now();
    let t0 = f(&next_state(&mut live).await["t"]);
    let mut n = 0;
    let mut worst_gap = Duration::ZERO;
    let mut last = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        next_state(&mut live).await;
        worst_gap = worst_gap.max(last.elapsed());
        last = Instant::now();
        n += 1;
    }
    let t1 = f(&next_state(&mut live).await["t"]);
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
        let fr = next_state(&mut stalled).await;
        dropped += fr["dropped"].as_u64().unwrap();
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
    let app = TestApp::spawn().await;
    let id = session(&app).await;
    let mut ws = app.stream(&id, "hz=30").await;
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
    let fr = next_state(&mut ws).await;
    assert_eq!(fr["reference"]["theta"], -0.5);
    assert_eq!(fr["reference"]["phi"], 0.25);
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
    assert!((f(&ack["t"]) - 0.5).abs() < 1e-9);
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
        let fr = next_json(&mut ws).await;
        if fr["type"] == "state" && fr["running"] == false && f(&fr["t"]) >= 0.999 {
            break;
        }
        assert!(Instant::now() < deadline, "run to until never finished");
    }
    let st = app.state(&id).await.body;
    assert!((f(&st["t"]) - 1.0).abs() < 1e-9, "{st}");
    // History resumes with ?since.
    let traj = app.trajectory(&id, "since=0.9").await.body;
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 100);
    assert!(f(&samples[0]["t"]) > 0.9);
}

#[tokio::test]
async fn deleting_a_session_closes_its_streams_and_unknown_sessions_are_404() {
    let app = TestApp::spawn().await;
    let id = session(&app).await;
    let r = app.run(&id, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let mut ws = app.stream(&id, "every=10&format=binary").await;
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
    let r = app.delete_session(&id).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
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
    match app
        .try_stream("00000000-0000-4000-8000-000000000000", "")
        .await
    {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 404),
        other => panic!("expected HTTP 404, got {other:?}"),
    }
}

#[tokio::test]
async fn a_max_rate_run_keeps_the_server_responsive() {
    let app = TestApp::spawn_for_timing().await;
    let id = session(&app).await;
    let r = app.run(&id, &json!({"rate": "max", "until": 1.0e5})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut worst = Duration::ZERO;
    for _ in 0..40 {
        let start = Instant::now();
        let r = app.healthz().await;
        assert_eq!(r.status, StatusCode::OK);
        worst = worst.max(start.elapsed());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let st = app.state(&id).await.body;
    assert_eq!(st["running"], true);
    assert!(
        f(&st["t"]) > 1.0,
        "a max run should be far ahead of the wall clock: {}",
        st["t"]
    );
    assert!(
        worst < Duration::from_millis(50),
        "healthz took {worst:?} during a max run"
    );
    // Deleting a running session stops it cleanly.
    let r = app.delete_session(&id).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    // Bad run requests.
    let id = session(&app).await;
    let invalid = StatusCode::UNPROCESSABLE_ENTITY;
    let (params, body) = ("invalid-parameters", "invalid-body");
    for (req, status, slug) in [
        (json!({"rate": 0}), invalid, params),
        (json!({"rate": 5000}), invalid, params),
        (json!({"rate": "max"}), invalid, params),
        (json!({"rate": "fast"}), invalid, body),
        // A time already past conflicts with the session's state.
        (
            json!({"rate": 1, "until": -1}),
            StatusCode::CONFLICT,
            "session-conflict",
        ),
    ] {
        let r = app.run(&id, &req).await;
        assert_eq!(r.status, status, "{req}: {}", r.text);
        assert_problem(&r, status, slug);
    }
}

#[tokio::test]
async fn server_shutdown_closes_streams_with_1001() {
    let (app, stop) = TestApp::spawn_stoppable(4).await;
    let id = session(&app).await;
    let r = app.run(&id, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let mut ws = app.stream(&id, "hz=20").await;
    next_state(&mut ws).await;
    stop.stop.send(()).unwrap();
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
    tokio::time::timeout(Duration::from_secs(5), stop.handle)
        .await
        .expect("server stops")
        .unwrap()
        .unwrap();
}
