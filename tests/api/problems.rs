//! Every problem type the API can answer with is produced here through the real server, with
//! its status, content type and `type` checked; the few that no valid input reaches are named
//! with the reason, and the list is checked against the code's own list of problem types.

use futures_util::SinkExt;
use reqwest::{Method as M, StatusCode};
use serde_json::json;
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{TestApp, assert_problem, fig10_inertia, next_json};

/// Problem types no request reaches, and why.
const UNREACHABLE: [(&str, &str); 3] = [
    (
        "non-finite-result",
        "the input ranges keep every reported number finite; the check stays as a guard",
    ),
    (
        "geometry-not-converged",
        "no input in the geometry ranges is known to defeat the solvers; the answer stays for one",
    ),
    (
        "internal",
        "a worker task panicking: a bug, never the client's doing",
    ),
];

/// Problem types produced by the tests of a real store (this suite runs in memory), and where.
const ELSEWHERE: [(&str, &str); 10] = [
    ("recording-in-progress", "tests/api/foxglove.rs"),
    ("request-timeout", "tests/api/edges.rs"),
    ("cancelled", "tests/api/operations.rs"),
    ("storage-unavailable", "tests/durability/storage.rs"),
    ("unauthorized", "tests/api/auth.rs"),
    ("forbidden", "tests/api/auth.rs"),
    ("not-ready", "tests/durability/storage.rs"),
    ("quota-exceeded", "tests/api/quotas.rs"),
    ("overloaded", "tests/api/edges.rs"),
    ("headers-too-large", "tests/api/edges.rs"),
];

#[tokio::test]
async fn every_reachable_problem_type_is_produced() {
    let app = TestApp::spawn_with(2).await;
    let json_ct = Some("application/json");
    let mut seen: Vec<String> = Vec::new();
    let mut check = |r: &crate::helpers::Reply, status: StatusCode, slug: &str| {
        assert_problem(r, status, slug);
        seen.push(slug.to_string());
    };
    let open = app
        .create(&json!({"inertia": fig10_inertia(), "integrator": {"method": "rk4", "dt": 0.001}}))
        .await;
    let step = format!("/v1/sessions/{open}/step");

    let r = app.request(M::POST, "/v1/sessions", json_ct, "{").await;
    check(&r, StatusCode::BAD_REQUEST, "malformed-json");
    let r = app.trajectory(&open, "format=xml").await;
    check(&r, StatusCode::BAD_REQUEST, "invalid-query");
    let r = app
        .request(M::GET, "/v1/sessions/%FF/state", None, "")
        .await;
    check(&r, StatusCode::BAD_REQUEST, "invalid-path");
    let r = app
        .request(M::GET, &format!("/v1/sessions/{open}/stream"), None, "")
        .await;
    check(&r, StatusCode::BAD_REQUEST, "websocket-required");
    let r = app.state("00000000-0000-4000-8000-000000000000").await;
    check(&r, StatusCode::NOT_FOUND, "not-found");
    let r = app.request(M::PATCH, "/v1/sessions", None, "").await;
    check(&r, StatusCode::METHOD_NOT_ALLOWED, "method-not-allowed");
    let big = format!("{{\"name\": \"{}\"}}", "x".repeat(3 * 1024 * 1024));
    let r = app.request(M::POST, "/v1/sessions", json_ct, big).await;
    check(&r, StatusCode::PAYLOAD_TOO_LARGE, "payload-too-large");
    let r = app
        .request(M::POST, "/v1/sessions", Some("text/plain"), "{}")
        .await;
    check(
        &r,
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "unsupported-media-type",
    );
    let r = app
        .create_session(&json!({"inertia": fig10_inertia(), "color": "red"}))
        .await;
    check(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-body");
    let r = app
        .create_session(&json!({"inertia": {"iz": -1, "jx": 1, "jy": 1, "jz": 1}}))
        .await;
    check(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters");
    let r = app
        .request(M::POST, &step, json_ct, r#"{"duration": 1e9}"#)
        .await;
    check(&r, StatusCode::UNPROCESSABLE_ENTITY, "work-limit");
    let pid = json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]});
    let r = app.put_controller(&open, &pid).await;
    check(&r, StatusCode::CONFLICT, "session-conflict");

    // An unwrapped PID with a gain far beyond what RK4 at dt = 1 s can integrate: the error
    // grows by a factor ~ (kp dt^2 / a)^2 / 24 per step until the state overflows.
    let unstable = app
        .create(&json!({"inertia": fig10_inertia(), "integrator": {"method": "rk4", "dt": 1.0},
                        "initial": {"theta": 0.5},
                        "controller": {"type": "pid", "kp": [1e9, 1e9], "kd": [0, 0], "unwrapped": true},
                        "reference": {"type": "setpoint", "theta": 0, "phi": 0}}))
        .await;
    let before = app.state(&unstable).await.body;
    let r = app.step(&unstable, &json!({"steps": 1000})).await;
    check(&r, StatusCode::UNPROCESSABLE_ENTITY, "simulation-failed");
    assert_eq!(
        app.state(&unstable).await.body,
        before,
        "a failed step changes nothing"
    );

    // Two sessions exist: the cap of this server.
    let r = app
        .create_session(&json!({"inertia": fig10_inertia()}))
        .await;
    check(&r, StatusCode::CONFLICT, "session-capacity");
    let r = app.run(&open, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let r = app.step(&open, &json!({"steps": 1})).await;
    check(&r, StatusCode::CONFLICT, "session-running");
    app.pause(&open).await;

    // A binary frame on a stream is not a command: an error frame carrying the problem.
    let mut ws = app.stream(&open, "hz=1").await;
    let _first = next_json(&mut ws).await;
    ws.send(Message::Binary(vec![1, 2, 3].into()))
        .await
        .unwrap();
    let e = loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "error" {
            break v;
        }
    };
    assert_eq!(e["problem"]["type"], "/problems/bad-request", "{e}");
    assert_eq!(e["status"], 400);
    seen.push("bad-request".into());

    // Every problem type of the code is produced above or named as unreachable.
    let all: Vec<String> = gimbald::http::ProblemType::ALL
        .iter()
        .map(|p| p.slug().to_string())
        .collect();
    for slug in &all {
        assert!(
            seen.contains(slug)
                || UNREACHABLE.iter().any(|(s, _)| s == slug)
                || ELSEWHERE.iter().any(|(s, _)| s == slug),
            "problem type {slug} is neither produced by this test nor named unreachable"
        );
    }
    for (slug, file) in ELSEWHERE {
        let text =
            std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file))
                .unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(
            text.contains(&format!("/problems/{slug}")) || text.contains(&format!("\"{slug}\")")),
            "{file} is said to produce {slug} but never checks it"
        );
    }
    for (slug, _) in UNREACHABLE {
        assert!(
            all.iter().any(|s| s == slug),
            "{slug} is not a problem type"
        );
        assert!(
            !seen.contains(&slug.to_string()),
            "{slug} was reached after all"
        );
    }
}
