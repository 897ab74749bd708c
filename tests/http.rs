//! HTTP integration tests against a real server on an ephemeral port.

use std::net::SocketAddr;

use gimbald::server::{Application, Settings};
use reqwest::StatusCode;
use serde_json::{Value, json};

struct TestApp {
    base: String,
    client: reqwest::Client,
}

async fn spawn_app_with(max_sessions: usize) -> TestApp {
    let settings = Settings {
        listen: SocketAddr::from(([127, 0, 0, 1], 0)),
        max_sessions,
    };
    let app = Application::build(&settings).await.expect("bind");
    let addr = app.local_addr().unwrap();
    tokio::spawn(app.run_until_stopped(std::future::pending()));
    TestApp {
        base: format!("http://{addr}"),
        client: reqwest::Client::new(),
    }
}

async fn spawn_app() -> TestApp {
    spawn_app_with(64).await
}

impl TestApp {
    fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }
    async fn post(&self, path: &str, body: &Value) -> (StatusCode, Value) {
        let r = self
            .client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .unwrap();
        let status = r.status();
        (status, r.json().await.unwrap_or(Value::Null))
    }
    async fn get(&self, path: &str) -> (StatusCode, Value) {
        let r = self.client.get(self.url(path)).send().await.unwrap();
        let status = r.status();
        (status, r.json().await.unwrap_or(Value::Null))
    }
    async fn create(&self, body: &Value) -> String {
        let (s, v) = self.post("/v1/sessions", body).await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        v["id"].as_str().unwrap().to_string()
    }
}

fn fig10_session(method: &str) -> Value {
    json!({
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "initial": {"theta": 0, "phi": 1, "theta_dot": 0.7794, "phi_dot": 0},
        "integrator": {"method": method, "dt": 0.01, "rtol": 1e-10, "atol": 1e-12},
        "input": {"type": "none"}
    })
}

/// A raw request returning status, content type and body text.
async fn raw(
    app: &TestApp,
    method: reqwest::Method,
    path: &str,
    content_type: Option<&str>,
    body: impl Into<reqwest::Body>,
) -> (StatusCode, String, String) {
    let mut rb = app.client.request(method, app.url(path)).body(body);
    if let Some(ct) = content_type {
        rb = rb.header("content-type", ct);
    }
    let r = rb.send().await.unwrap();
    let status = r.status();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (status, ct, r.text().await.unwrap())
}

/// Assert an RFC 9457 problem with the given status.
fn assert_problem(status: StatusCode, ct: &str, body: &str, expected: StatusCode) -> Value {
    assert_eq!(status, expected, "body: {body}");
    assert_eq!(ct, "application/problem+json", "body: {body}");
    let v: Value = serde_json::from_str(body).expect("problem body is JSON");
    assert_eq!(v["status"].as_u64(), Some(expected.as_u16() as u64));
    assert!(v["type"].as_str().unwrap().starts_with("/problems/"));
    assert!(!v["title"].as_str().unwrap().is_empty());
    assert!(!v["detail"].as_str().unwrap().is_empty());
    v
}

#[tokio::test]
async fn health() {
    let app = spawn_app().await;
    let (s, v) = app.get("/healthz").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["status"], "ok");
}

#[tokio::test]
async fn session_lifecycle_with_real_numbers() {
    let app = spawn_app().await;
    let (s, created) = app.post("/v1/sessions", &fig10_session("dopri5")).await;
    assert_eq!(s, StatusCode::CREATED);
    let id = created["id"].as_str().unwrap().to_string();
    // Figure 10 inertia breaks jy <= jx + jz: accepted with a warning.
    assert_eq!(created["warnings"].as_array().unwrap().len(), 1);
    // Bound motion between the parallels phi = -1 and 1 (phidot = 0 at phi = 1).
    let cls = &created["state"]["classification"];
    assert_eq!(cls["kind"], "bound");
    assert!((cls["turning_parallels"][1].as_f64().unwrap() - 1.0).abs() < 1e-12);

    let (s, list) = app.get("/v1/sessions").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(list["sessions"].as_array().unwrap().len(), 1);
    let (s, got) = app.get(&format!("/v1/sessions/{id}")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(got["id"], id.as_str());

    let (s, stepped) = app
        .post(
            &format!("/v1/sessions/{id}/step"),
            &json!({"duration": 20.0}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{stepped}");
    assert_eq!(stepped["intervals"], 2000);
    let st = &stepped["state"];
    assert!((st["t"].as_f64().unwrap() - 20.0).abs() < 1e-12);
    // E = a(1) thetadot^2 / 2 and c = a(1) thetadot are conserved (dopri5 at 1e-10).
    let a1 = 3.0 + 1.0_f64.cos().powi(2);
    let (e0, c0) = (0.5 * a1 * 0.7794_f64.powi(2), a1 * 0.7794);
    assert!(((st["energy"].as_f64().unwrap() - e0) / e0).abs() < 1e-8);
    assert!(((st["clairaut_momentum"].as_f64().unwrap() - c0) / c0).abs() < 1e-8);
    // Bound: phi stays within [-1, 1].
    let phi_u = st["phi_unwrapped"].as_f64().unwrap();
    assert!(phi_u.abs() <= 1.0 + 1e-8);

    let (s, state) = app.get(&format!("/v1/sessions/{id}/state")).await;
    assert_eq!(s, StatusCode::OK);
    for key in [
        "t",
        "theta",
        "phi",
        "theta_dot",
        "phi_dot",
        "energy",
        "clairaut_momentum",
    ] {
        assert!(state[key].is_number(), "{key} missing in {state}");
    }
    let los: Vec<f64> = state["los"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let (th, ph) = (
        state["theta"].as_f64().unwrap(),
        state["phi"].as_f64().unwrap(),
    );
    assert!((los[0] - ph.cos() * th.cos()).abs() < 1e-15 && (los[2] - ph.sin()).abs() < 1e-15);
    assert!((0.0..std::f64::consts::TAU).contains(&th));

    // Trajectory JSON: t = 0 plus 2000 samples, 0.01 s apart; CSV has the same rows.
    let (s, traj) = app
        .get(&format!("/v1/sessions/{id}/trajectory?format=json"))
        .await;
    assert_eq!(s, StatusCode::OK);
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 2001);
    assert_eq!(traj["evicted"], 0);
    assert_eq!(samples[0]["t"], 0.0);
    assert!((samples[1234]["t"].as_f64().unwrap() - 12.34).abs() < 1e-12);
    let (s, ct, csv) = raw(
        &app,
        reqwest::Method::GET,
        &format!("/v1/sessions/{id}/trajectory?format=csv"),
        None,
        "",
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert!(ct.starts_with("text/csv"));
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2002);
    let header: Vec<&str> = lines[0].split(',').collect();
    for key in [
        "t",
        "theta",
        "phi",
        "theta_dot",
        "phi_dot",
        "energy",
        "clairaut_momentum",
        "torque_theta",
        "torque_phi",
    ] {
        assert!(
            header.contains(&key),
            "CSV header lacks {key}: {}",
            lines[0]
        );
    }
    // Row 1235 equals JSON sample 1234 field by field (shortest round-trip formatting).
    // Optional columns (reference, measured state) are empty in an open-loop session.
    let row: Vec<&str> = lines[1235].split(',').collect();
    assert_eq!(row.len(), header.len());
    for (k, key) in header.iter().enumerate() {
        match samples[1234].get(*key) {
            Some(v) => assert_eq!(row[k].parse::<f64>().unwrap(), v.as_f64().unwrap(), "{key}"),
            None => assert_eq!(row[k], "", "{key}"),
        }
    }

    let r = app
        .client
        .delete(app.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let (s, _) = app.get(&format!("/v1/sessions/{id}")).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn constant_torque_on_flat_inertia_matches_closed_form() {
    // Flat (jz = jx): M = diag(iz + jx, jy) constant, so q(t) = q0 + qdot0 t + u t^2 / (2 M).
    let app = spawn_app().await;
    for method in ["rk4", "implicit_midpoint", "dopri5"] {
        let mut body = json!({
            "inertia": {"iz": 1.5, "jx": 0.5, "jy": 2.0, "jz": 0.5},
            "initial": {"theta": 0.1, "phi": -0.2, "theta_dot": 0.3, "phi_dot": 0.05},
            "integrator": {"method": method, "dt": 0.05},
            "input": {"type": "constant_torque", "theta": 0.4, "phi": -0.1}
        });
        if method == "dopri5" {
            body["integrator"]["rtol"] = json!(1e-12);
            body["integrator"]["atol"] = json!(1e-14);
        }
        let id = app.create(&body).await;
        let (s, v) = app
            .post(&format!("/v1/sessions/{id}/step"), &json!({"steps": 100}))
            .await;
        assert_eq!(s, StatusCode::OK, "{v}");
        let st = &v["state"];
        let t = 5.0;
        let th = 0.1 + 0.3 * t + 0.5 * (0.4 / 2.0) * t * t;
        let ph = -0.2 + 0.05 * t + 0.5 * (-0.1 / 2.0) * t * t;
        // Quadratic solutions are integrated exactly by all three methods (up to rounding).
        assert!(
            (st["theta_unwrapped"].as_f64().unwrap() - th).abs() < 1e-10,
            "{method}: {st}"
        );
        assert!(
            (st["phi_unwrapped"].as_f64().unwrap() - ph).abs() < 1e-10,
            "{method}: {st}"
        );
        assert!((st["theta_dot"].as_f64().unwrap() - (0.3 + 0.2 * t)).abs() < 1e-10);
        assert_eq!(st["torque"]["theta"], 0.4);
    }
}

#[tokio::test]
async fn error_cases_use_the_problem_format() {
    use reqwest::Method as M;
    let app = spawn_app().await;
    let id = app.create(&fig10_session("rk4")).await;
    let step = format!("/v1/sessions/{id}/step");
    let json_ct = Some("application/json");
    let cases: Vec<(M, String, Option<&str>, String, StatusCode)> = vec![
        // Malformed JSON.
        (M::POST, "/v1/sessions".into(), json_ct, "{\"inertia\": ".into(), StatusCode::BAD_REQUEST),
        // Wrong types.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": "two", "jx": 1, "jy": 1, "jz": 1}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Unknown field.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "colour": "red"}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Missing inertia.
        (M::POST, "/v1/sessions".into(), json_ct, "{}".into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Non-positive inertia.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 0, "jx": 1, "jy": 1, "jz": 1}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": -1, "jy": 1, "jz": 1}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Non-finite: JSON has no NaN; an overflowing literal is not a finite number either.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": NaN, "jx": 1, "jy": 1, "jz": 1}}"#.into(), StatusCode::BAD_REQUEST),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1e999, "jx": 1, "jy": 1, "jz": 1}}"#.into(), StatusCode::BAD_REQUEST),
        // dt <= 0 and absurd dt.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": 0}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": -0.1}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": 1e12}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "euler", "dt": 0.1}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "dopri5", "rtol": 0}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "input": {"type": "laser"}}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Not JSON at all.
        (M::POST, "/v1/sessions".into(), Some("text/plain"), "hello".into(), StatusCode::UNSUPPORTED_MEDIA_TYPE),
        // Oversized body (300 KiB > 256 KiB limit).
        (M::POST, "/v1/sessions".into(), json_ct, format!("{{\"name\": \"{}\"}}", "x".repeat(300 * 1024)), StatusCode::PAYLOAD_TOO_LARGE),
        // Unknown sessions (well-formed and malformed ids).
        (M::GET, "/v1/sessions/00000000-0000-4000-8000-000000000000".into(), None, String::new(), StatusCode::NOT_FOUND),
        (M::GET, "/v1/sessions/not-a-uuid/state".into(), None, String::new(), StatusCode::NOT_FOUND),
        (M::DELETE, "/v1/sessions/00000000-0000-4000-8000-000000000000".into(), None, String::new(), StatusCode::NOT_FOUND),
        (M::POST, "/v1/sessions/00000000-0000-4000-8000-000000000000/step".into(), json_ct, r#"{"steps": 1}"#.into(), StatusCode::NOT_FOUND),
        // Step requests: neither/both fields, zero, negative, too much work, bad duration.
        (M::POST, step.clone(), json_ct, "{}".into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"steps": 1, "duration": 1}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"steps": 0}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"steps": -5}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"steps": 1000000000}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"duration": 1e9}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        (M::POST, step.clone(), json_ct, r#"{"duration": -1}"#.into(), StatusCode::UNPROCESSABLE_ENTITY),
        // Bad query, unknown route, wrong method.
        (M::GET, format!("/v1/sessions/{id}/trajectory?format=xml"), None, String::new(), StatusCode::BAD_REQUEST),
        (M::GET, "/v1/nothing-here".into(), None, String::new(), StatusCode::NOT_FOUND),
        (M::PUT, "/v1/sessions".into(), json_ct, "{}".into(), StatusCode::METHOD_NOT_ALLOWED),
    ];
    for (method, path, ct, body, expected) in cases {
        let (s, rct, text) = raw(&app, method.clone(), &path, ct, body.clone()).await;
        let short: String = body.chars().take(80).collect();
        assert_eq!(s, expected, "{method} {path} {short}: {text}");
        assert_problem(s, &rct, &text, expected);
    }
    // Nothing stored was touched by all that: the session is still at t = 0 with one sample.
    let (_, st) = app.get(&format!("/v1/sessions/{id}/state")).await;
    assert_eq!(st["t"], 0.0);
    let (_, traj) = app.get(&format!("/v1/sessions/{id}/trajectory")).await;
    assert_eq!(traj["samples"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn failed_step_leaves_the_session_unchanged() {
    let app = spawn_app().await;
    // Huge constant torque with a long RK4 step diverges to non-finite values after a few steps.
    let id = app
        .create(&json!({
            "inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 3},
            "initial": {"theta_dot": 1e6, "phi": 0.3},
            "integrator": {"method": "rk4", "dt": 10},
            "input": {"type": "constant_torque", "theta": 1e9, "phi": 1e9}
        }))
        .await;
    let (s, v) = app
        .post(
            &format!("/v1/sessions/{id}/step"),
            &json!({"steps": 100000}),
        )
        .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert_eq!(v["type"], "/problems/simulation-failed");
    let (_, st) = app.get(&format!("/v1/sessions/{id}/state")).await;
    assert_eq!(st["t"], 0.0);
    assert_eq!(st["theta_dot"], 1e6);
}

#[tokio::test]
async fn session_cap_answers_409() {
    let app = spawn_app_with(2).await;
    app.create(&fig10_session("rk4")).await;
    app.create(&fig10_session("rk4")).await;
    let (s, ct, body) = raw(
        &app,
        reqwest::Method::POST,
        "/v1/sessions",
        Some("application/json"),
        fig10_session("rk4").to_string(),
    )
    .await;
    let v = assert_problem(s, &ct, &body, StatusCode::CONFLICT);
    assert!(v["detail"].as_str().unwrap().contains('2'));
}

#[tokio::test]
async fn history_ring_buffer_evicts_oldest() {
    let app = spawn_app().await;
    let mut body = fig10_session("rk4");
    body["history_capacity"] = json!(50);
    let id = app.create(&body).await;
    let (s, _) = app
        .post(&format!("/v1/sessions/{id}/step"), &json!({"steps": 120}))
        .await;
    assert_eq!(s, StatusCode::OK);
    let (_, traj) = app.get(&format!("/v1/sessions/{id}/trajectory")).await;
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 50);
    assert_eq!(traj["evicted"], 71); // 121 recorded (t = 0 and 120 steps), 50 kept.
    assert!((samples[0]["t"].as_f64().unwrap() - 0.71).abs() < 1e-12);
    assert!((samples[49]["t"].as_f64().unwrap() - 1.20).abs() < 1e-12);
}

#[tokio::test]
async fn committed_openapi_equals_served_and_generated() {
    let app = spawn_app().await;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json");
    let committed = std::fs::read_to_string(path).expect("api/openapi.json exists");
    assert!(
        committed == gimbald::http::openapi_json(),
        "api/openapi.json is stale: regenerate with `cargo run -q -- --print-openapi > api/openapi.json`"
    );
    let (s, served) = app.get("/openapi.json").await;
    assert_eq!(s, StatusCode::OK);
    let committed: Value = serde_json::from_str(&committed).unwrap();
    assert_eq!(served, committed);
    assert_eq!(served["openapi"], "3.1.0");
    for p in [
        "/v1/sessions",
        "/v1/sessions/{id}",
        "/v1/sessions/{id}/step",
        "/v1/sessions/{id}/state",
        "/v1/sessions/{id}/trajectory",
        "/healthz",
    ] {
        assert!(
            served["paths"][p].is_object(),
            "{p} missing from the OpenAPI document"
        );
    }
    // Every $ref resolves (a broken one makes clients and fuzzers skip parts of the API).
    fn refs(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    if k == "$ref" {
                        out.push(x.as_str().unwrap().to_string());
                    } else {
                        refs(x, out);
                    }
                }
            }
            Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(&served, &mut all);
    assert!(!all.is_empty());
    for r in all {
        let name = r
            .strip_prefix("#/components/schemas/")
            .expect("local schema ref");
        assert!(
            served["components"]["schemas"][name].is_object(),
            "unresolved $ref {r}"
        );
    }
    let (s, ct, html) = raw(&app, reqwest::Method::GET, "/docs/", None, "").await;
    assert_eq!(s, StatusCode::OK);
    assert!(
        ct.starts_with("text/html") && html.contains("swagger"),
        "{ct}"
    );
}
