//! The Foxglove endpoint under load a person's client would not make: a thousand channels at
//! once, and a client that stops reading (tokio-tungstenite speaking the protocol by hand;
//! Foxglove's own client is in tests/foxglove, run by scripts/foxglove_test.sh).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

use crate::helpers::{TestApp, f, fig10_inertia, next_state};

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn pid() -> Value {
    json!({
        "inertia": fig10_inertia(),
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}
    })
}

/// A Foxglove client; `window` sets a small receive buffer (its backlog fills fast).
async fn connect(app: &TestApp, window: Option<u32>) -> Ws {
    let mut req = format!("ws://{}/v1/foxglove", app.addr)
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "sec-websocket-protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    if let Some(w) = window {
        sock.set_recv_buffer_size(w).unwrap();
    }
    let stream = sock.connect(app.addr).await.unwrap();
    let (ws, resp) =
        tokio_tungstenite::client_async(req, tokio_tungstenite::MaybeTlsStream::Plain(stream))
            .await
            .unwrap();
    assert_eq!(
        resp.headers()["sec-websocket-protocol"],
        "foxglove.websocket.v1"
    );
    ws
}

/// Advertised channels (id -> topic) until `n` are known.
async fn channels(ws: &mut Ws, n: usize) -> HashMap<u64, String> {
    let mut out = HashMap::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while out.len() < n {
        let m = tokio::time::timeout_at(deadline.into(), ws.next())
            .await
            .expect("advertisements in time")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    out.insert(
                        c["id"].as_u64().unwrap(),
                        c["topic"].as_str().unwrap().to_string(),
                    );
                }
            }
        }
    }
    out
}

async fn subscribe(ws: &mut Ws, subs: &[(u64, u64)]) {
    let subs: Vec<Value> = subs
        .iter()
        .map(|(id, ch)| json!({"id": id, "channelId": ch}))
        .collect();
    ws.send(Message::text(
        json!({"op": "subscribe", "subscriptions": subs}).to_string(),
    ))
    .await
    .unwrap();
}

#[tokio::test]
async fn a_thousand_channels_subscribed_at_once_all_deliver() {
    let app = TestApp::spawn_with(300).await;
    let mut ids = Vec::new();
    for _ in 0..250 {
        ids.push(app.create(&pid()).await);
    }
    let mut ws = connect(&app, None).await;
    let chans = channels(&mut ws, 1000).await;
    let subs: Vec<(u64, u64)> = chans
        .keys()
        .enumerate()
        .map(|(i, c)| (i as u64, *c))
        .collect();
    let topic_of: HashMap<u64, String> = subs.iter().map(|(s, c)| (*s, chans[c].clone())).collect();
    let start = Instant::now();
    subscribe(&mut ws, &subs).await;
    // Each session's state, tf and scene at once (events only when something changes).
    let mut got: HashMap<String, usize> = HashMap::new();
    while got.len() < 750 {
        let m = tokio::time::timeout(Duration::from_secs(20), ws.next())
            .await
            .expect("messages for every subscription")
            .unwrap()
            .unwrap();
        if let Message::Binary(b) = m {
            assert_eq!(b[0], 1, "messageData");
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as u64;
            let topic = &topic_of[&sub];
            let payload: Value = serde_json::from_slice(&b[13..]).unwrap();
            if topic.ends_with("/state") {
                assert_eq!(payload["t"], 0.0);
            }
            *got.entry(topic.clone()).or_default() += 1;
        }
    }
    assert!(got.keys().all(|t| !t.ends_with("/events")));
    eprintln!(
        "1,000 subscriptions: the first message of all 750 live ones in {:?}",
        start.elapsed()
    );
}

#[tokio::test]
async fn a_client_that_stops_reading_slows_nobody_and_is_told_it_dropped_messages() {
    let app = TestApp::spawn_for_timing().await;
    let mut ids = Vec::new();
    for _ in 0..20 {
        let id = app.create(&pid()).await;
        app.run(&id, &json!({"rate": 1.0})).await;
        ids.push(id);
    }
    let mut slow = connect(&app, Some(4096)).await;
    let chans = channels(&mut slow, 80).await;
    let subs: Vec<(u64, u64)> = chans
        .iter()
        .filter(|(_, t)| t.ends_with("/state") || t.ends_with("/tf"))
        .enumerate()
        .map(|(i, (c, _))| (i as u64, *c))
        .collect();
    subscribe(&mut slow, &subs).await;
    // A native client and the simulation while the Foxglove client reads nothing for 4 s.
    let mut native = app.stream(&ids[0], "hz=50").await;
    next_state(&mut native).await;
    let t0 = f(&app.state(&ids[0]).await.body["t"]);
    let start = Instant::now();
    let mut frames = 0;
    while start.elapsed() < Duration::from_secs(4) {
        next_state(&mut native).await;
        frames += 1;
    }
    let t1 = f(&app.state(&ids[0]).await.body["t"]);
    assert!(
        frames >= 160,
        "the native client got {frames} of 200 frames"
    );
    assert!(
        t1 - t0 >= 3.6,
        "the simulation advanced {} s in 4 s",
        t1 - t0
    );
    // Reading again: a warning status says how many messages were skipped.
    let deadline = Instant::now() + Duration::from_secs(10);
    let dropped = loop {
        let m = tokio::time::timeout_at(deadline.into(), slow.next())
            .await
            .expect("a drop report in time")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "status" && v["level"] == 1 {
                break v["message"].as_str().unwrap().to_string();
            }
        }
    };
    let n: u64 = dropped
        .split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{dropped}"));
    // Skipped states of 20 sessions x 2 channels publishing 100 times a second (a runner tick
    // is 10 ms) over the 4 s pause: most of them, and never more than were published.
    let published = 20 * 2 * 100 * 4;
    assert!(
        n >= published / 2 && n <= published * 3 / 2,
        "{n} of about {published}: {dropped}"
    );
    eprintln!("slow Foxglove client told: {dropped}");
    // And it is served again (messageData, opcode 1; `time` messages are opcode 2).
    tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            if let Some(Ok(Message::Binary(b))) = slow.next().await
                && b[0] == 1
            {
                return;
            }
        }
    })
    .await
    .expect("messages after the pause");
}

#[tokio::test]
async fn without_the_subprotocol_the_upgrade_is_a_problem() {
    let app = TestApp::spawn().await;
    let err = tokio_tungstenite::connect_async(format!("ws://{}/v1/foxglove", app.addr))
        .await
        .unwrap_err();
    match err {
        tokio_tungstenite::tungstenite::Error::Http(r) => {
            assert_eq!(r.status(), 400);
            let body: Value = serde_json::from_slice(r.body().as_deref().unwrap()).unwrap();
            assert_eq!(body["type"], "/problems/websocket-required");
            assert!(
                body["detail"]
                    .as_str()
                    .unwrap()
                    .contains("foxglove.websocket.v1")
            );
        }
        e => panic!("expected a 400, got {e}"),
    }
}

async fn recording(app: &TestApp, method: reqwest::Method, path: &str) -> (u16, Value) {
    let r = app
        .client
        .request(method, app.url(path))
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let text = r.text().await.unwrap();
    (status, serde_json::from_str(&text).unwrap_or(Value::Null))
}

#[tokio::test]
async fn a_recording_holds_every_sample_of_a_live_run_until_it_is_stopped() {
    use reqwest::Method;
    let app = TestApp::spawn_for_timing().await;
    let id = app.create(&pid()).await;
    app.step(&id, &json!({"steps": 100})).await;
    let (status, rec) =
        recording(&app, Method::POST, &format!("/v1/sessions/{id}/recordings")).await;
    assert_eq!(status, 201, "{rec}");
    let rid = rec["id"].as_str().unwrap().to_string();
    assert_eq!(rec["status"], "recording");
    // A live run, a change of reference, a pause and a hand step: all recorded.
    app.run(&id, &json!({"rate": 1.0})).await;
    tokio::time::sleep(Duration::from_millis(600)).await;
    app.put_reference(&id, &json!({"type": "setpoint", "theta": -1.0, "phi": 0.2}))
        .await;
    tokio::time::sleep(Duration::from_millis(400)).await;
    app.pause(&id).await;
    app.step(&id, &json!({"steps": 250})).await;
    let (status, p) = recording(&app, Method::GET, &format!("/v1/recordings/{rid}/file")).await;
    assert_eq!(status, 409, "{p}");
    assert_eq!(p["type"], "/problems/recording-in-progress");
    let (status, done) = recording(&app, Method::POST, &format!("/v1/recordings/{rid}/stop")).await;
    assert_eq!(status, 200, "{done}");
    assert_eq!(done["status"], "complete");
    assert_eq!(done["ended"], "stopped");
    assert_eq!(done["lost"], 0);
    let t_end = f(&app.state(&id).await.body["t"]);
    assert!((f(&done["start_t"]) - 0.1).abs() < 1e-9, "{done}");
    assert!((f(&done["end_t"]) - t_end).abs() < 1e-9, "{done}");

    let bytes = app
        .client
        .get(app.url(&format!("/v1/recordings/{rid}/file")))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert_eq!(bytes.len() as u64, done["bytes"].as_u64().unwrap());
    let mut states = Vec::new();
    let mut events = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic.ends_with("/state") {
            states.push(f(&v["t"]));
        } else if m.channel.topic.ends_with("/events") {
            events.push(v);
        }
    }
    // Every sample from the start to the end, one output interval (1 ms) apart: no gaps.
    assert_eq!(states.len() as u64, done["samples"].as_u64().unwrap());
    assert!((states[0] - 0.1).abs() < 1e-9);
    for w in states.windows(2) {
        assert!(
            ((w[1] - w[0]) - 1e-3).abs() < 1e-9,
            "gap between {} and {}",
            w[0],
            w[1]
        );
    }
    assert!((states[states.len() - 1] - t_end).abs() < 1e-9);
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0]["value"]["theta"], -1.0);

    let (_, list) = recording(&app, Method::GET, &format!("/v1/sessions/{id}/recordings")).await;
    assert_eq!(list.as_array().unwrap().len(), 1);
    // Deleting the session ends a recording in progress; deleting a recording removes it.
    let (_, second) = recording(&app, Method::POST, &format!("/v1/sessions/{id}/recordings")).await;
    let second = second["id"].as_str().unwrap().to_string();
    app.delete_session(&id).await;
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let (_, v) = recording(&app, Method::GET, &format!("/v1/recordings/{second}")).await;
        if v["status"] == "complete" {
            assert_eq!(v["ended"], "session deleted");
            break;
        }
        assert!(Instant::now() < deadline, "{v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (status, _) = recording(&app, Method::DELETE, &format!("/v1/recordings/{rid}")).await;
    assert_eq!(status, 204);
    let (status, p) = recording(&app, Method::GET, &format!("/v1/recordings/{rid}")).await;
    assert_eq!(status, 404, "{p}");
}

#[tokio::test]
async fn foxglove_takes_a_single_use_ticket_and_shows_only_the_tenants_sessions() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let (ta, _) = admin.make_token("lab-a").await;
    let (tb, _) = admin.make_token("lab-b").await;
    let a = admin.with_token(Some(&ta));
    let b = admin.with_token(Some(&tb));
    let sa = a.create(&pid()).await;
    let sb = b.create(&pid()).await;
    let status = |query: String| async move {
        let mut req = format!("ws://{}/v1/foxglove{query}", admin.addr)
            .into_client_request()
            .unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
        match tokio_tungstenite::connect_async(req).await {
            Ok((ws, resp)) => {
                assert_eq!(resp.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
                (101, Some(ws))
            }
            Err(tokio_tungstenite::tungstenite::Error::Http(r)) => (r.status().as_u16(), None),
            Err(e) => panic!("{e}"),
        }
    };
    assert_eq!(status(String::new()).await.0, 401);
    let r = a
        .request(reqwest::Method::POST, "/v1/stream-tickets", None, "")
        .await;
    let ticket = r.body["ticket"].as_str().unwrap().to_string();
    let (code, ws) = status(format!("?ticket={ticket}")).await;
    assert_eq!(code, 101);
    let mut ws = ws.unwrap();
    // A's session only; B's is not advertised (and asking for it by id is a 404).
    let topics: Vec<String> = channels(&mut ws, 4).await.into_values().collect();
    assert!(topics.iter().all(|t| t.contains(&sa)), "{topics:?}");
    assert_eq!(status(format!("?ticket={ticket}")).await.0, 401, "used up");
    let r = a
        .request(reqwest::Method::POST, "/v1/stream-tickets", None, "")
        .await;
    let ticket = r.body["ticket"].as_str().unwrap().to_string();
    assert_eq!(
        status(format!("?ticket={ticket}&session={sb}")).await.0,
        404
    );
}
