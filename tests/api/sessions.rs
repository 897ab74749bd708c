//! Session lifecycle, open-loop numbers, the error format and session limits.

use reqwest::{Method as M, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{TestApp, assert_problem, f, fig10_inertia, stiff_body};

fn fig10_session(method: &str) -> Value {
    json!({
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "initial": {"theta": 0, "phi": 1, "theta_dot": 0.7794, "phi_dot": 0},
        "integrator": {"method": method, "dt": 0.01, "rtol": 1e-10, "atol": 1e-12},
        "input": {"type": "none"}
    })
}

#[tokio::test]
async fn health() {
    let app = TestApp::spawn().await;
    let r = app.healthz().await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body["status"], "ok");
}

#[tokio::test]
async fn session_lifecycle_with_real_numbers() {
    let app = TestApp::spawn().await;
    let r = app.create_session(&fig10_session("dopri5")).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let created = r.body;
    let id = created["id"].as_str().unwrap().to_string();
    // Figure 10 inertia breaks jy <= jx + jz: accepted with a warning.
    assert_eq!(created["warnings"].as_array().unwrap().len(), 1);
    // Bound motion between the parallels phi = -1 and 1 (phidot = 0 at phi = 1).
    let cls = &created["state"]["classification"];
    assert_eq!(cls["kind"], "bound");
    assert!((f(&cls["turning_parallels"][1]) - 1.0).abs() < 1e-12);

    let r = app.list_sessions().await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body["sessions"].as_array().unwrap().len(), 1);
    let r = app.get_session(&id).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body["id"], id.as_str());

    let r = app.step(&id, &json!({"duration": 20.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let stepped = r.body;
    assert_eq!(stepped["intervals"], 2000);
    let st = &stepped["state"];
    assert!((f(&st["t"]) - 20.0).abs() < 1e-12);
    // E = a(1) thetadot^2 / 2 and c = a(1) thetadot are conserved (dopri5 at 1e-10).
    let a1 = 3.0 + 1.0_f64.cos().powi(2);
    let (e0, c0) = (0.5 * a1 * 0.7794_f64.powi(2), a1 * 0.7794);
    assert!(((f(&st["energy"]) - e0) / e0).abs() < 1e-8);
    assert!(((f(&st["clairaut_momentum"]) - c0) / c0).abs() < 1e-8);
    // Bound: phi stays within [-1, 1].
    let phi_u = f(&st["phi_unwrapped"]);
    assert!(phi_u.abs() <= 1.0 + 1e-8);

    let r = app.state(&id).await;
    assert_eq!(r.status, StatusCode::OK);
    let state = r.body;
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
    let los: Vec<f64> = state["los"].as_array().unwrap().iter().map(f).collect();
    let (th, ph) = (f(&state["theta"]), f(&state["phi"]));
    assert!((los[0] - ph.cos() * th.cos()).abs() < 1e-15 && (los[2] - ph.sin()).abs() < 1e-15);
    assert!((0.0..std::f64::consts::TAU).contains(&th));

    // Trajectory JSON: t = 0 plus 2000 samples, 0.01 s apart; CSV has the same rows.
    let r = app.trajectory(&id, "format=json").await;
    assert_eq!(r.status, StatusCode::OK);
    let traj = r.body;
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 2001);
    assert_eq!(traj["evicted"], 0);
    assert_eq!(samples[0]["t"], 0.0);
    assert!((f(&samples[1234]["t"]) - 12.34).abs() < 1e-12);
    let r = app.trajectory(&id, "format=csv").await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.content_type.starts_with("text/csv"));
    let lines: Vec<&str> = r.text.lines().collect();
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
    // Row 1235 equals JSON sample 1234 field by field (shortest round-trip formatting; the
    // CSV flattens nested fields: `torque_theta` is `torque.theta`). An open-loop session has
    // no reference or measured columns at all, as its JSON samples have no such fields; every
    // number is written as a float so readers infer float columns.
    let row: Vec<&str> = lines[1235].split(',').collect();
    assert_eq!(row.len(), header.len());
    assert_eq!(header.len(), 11, "{}", lines[0]);
    for (k, key) in header.iter().enumerate() {
        let v = csv_field(&samples[1234], key).unwrap_or_else(|| panic!("no JSON field for {key}"));
        assert_eq!(row[k].parse::<f64>().unwrap(), f(v), "{key}");
        assert!(
            row[k].contains(['.', 'e', 'N', 'i']),
            "{key} = {} is not float-formatted",
            row[k]
        );
    }

    let r = app.delete_session(&id).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let r = app.get_session(&id).await;
    assert_problem(&r, StatusCode::NOT_FOUND, "not-found");
}

#[tokio::test]
async fn constant_torque_on_flat_inertia_matches_closed_form() {
    // Flat (jz = jx): M = diag(iz + jx, jy) constant, so q(t) = q0 + qdot0 t + u t^2 / (2 M).
    let app = TestApp::spawn().await;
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
        let r = app.step(&id, &json!({"steps": 100})).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        let st = &r.body["state"];
        let t = 5.0;
        let th = 0.1 + 0.3 * t + 0.5 * (0.4 / 2.0) * t * t;
        let ph = -0.2 + 0.05 * t + 0.5 * (-0.1 / 2.0) * t * t;
        // Quadratic solutions are integrated exactly by all three methods (up to rounding).
        assert!(
            (f(&st["theta_unwrapped"]) - th).abs() < 1e-10,
            "{method}: {st}"
        );
        assert!(
            (f(&st["phi_unwrapped"]) - ph).abs() < 1e-10,
            "{method}: {st}"
        );
        assert!((f(&st["theta_dot"]) - (0.3 + 0.2 * t)).abs() < 1e-10);
        assert_eq!(st["torque"]["theta"], 0.4);
    }
}

#[tokio::test]
async fn error_cases_use_the_problem_format() {
    let app = TestApp::spawn().await;
    let id = app.create(&fig10_session("rk4")).await;
    let step = format!("/v1/sessions/{id}/step");
    let json_ct = Some("application/json");
    use StatusCode as S;
    let (bad, invalid) = (S::BAD_REQUEST, S::UNPROCESSABLE_ENTITY);
    // Method, path, content type, body, expected status and problem slug.
    type Case<'a> = (M, String, Option<&'a str>, String, StatusCode, &'a str);
    let cases: Vec<Case> = vec![
        // Malformed JSON.
        (M::POST, "/v1/sessions".into(), json_ct, "{\"inertia\": ".into(), bad, "malformed-json"),
        // Wrong types.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": "two", "jx": 1, "jy": 1, "jz": 1}}"#.into(), invalid, "invalid-body"),
        // Unknown field.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "colour": "red"}"#.into(), invalid, "invalid-body"),
        // Missing inertia.
        (M::POST, "/v1/sessions".into(), json_ct, "{}".into(), invalid, "invalid-body"),
        // Non-positive inertia.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 0, "jx": 1, "jy": 1, "jz": 1}}"#.into(), invalid, "invalid-parameters"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": -1, "jy": 1, "jz": 1}}"#.into(), invalid, "invalid-parameters"),
        // Non-finite: JSON has no NaN; an overflowing literal is not a finite number either.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": NaN, "jx": 1, "jy": 1, "jz": 1}}"#.into(), bad, "malformed-json"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1e999, "jx": 1, "jy": 1, "jz": 1}}"#.into(), bad, "malformed-json"),
        // dt <= 0 and absurd dt.
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": 0}}"#.into(), invalid, "invalid-parameters"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": -0.1}}"#.into(), invalid, "invalid-parameters"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "rk4", "dt": 1e12}}"#.into(), invalid, "invalid-parameters"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "euler", "dt": 0.1}}"#.into(), invalid, "invalid-body"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "integrator": {"method": "dopri5", "rtol": 0}}"#.into(), invalid, "invalid-parameters"),
        (M::POST, "/v1/sessions".into(), json_ct, r#"{"inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 1}, "input": {"type": "laser"}}"#.into(), invalid, "invalid-body"),
        // Not JSON at all.
        (M::POST, "/v1/sessions".into(), Some("text/plain"), "hello".into(), S::UNSUPPORTED_MEDIA_TYPE, "unsupported-media-type"),
        // Oversized body (3 MiB > 2 MiB limit).
        (M::POST, "/v1/sessions".into(), json_ct, format!("{{\"name\": \"{}\"}}", "x".repeat(3 * 1024 * 1024)), S::PAYLOAD_TOO_LARGE, "payload-too-large"),
        // Unknown sessions (well-formed and malformed ids).
        (M::GET, "/v1/sessions/00000000-0000-4000-8000-000000000000".into(), None, String::new(), S::NOT_FOUND, "not-found"),
        (M::GET, "/v1/sessions/not-a-uuid/state".into(), None, String::new(), S::NOT_FOUND, "not-found"),
        (M::DELETE, "/v1/sessions/00000000-0000-4000-8000-000000000000".into(), None, String::new(), S::NOT_FOUND, "not-found"),
        (M::POST, "/v1/sessions/00000000-0000-4000-8000-000000000000/step".into(), json_ct, r#"{"steps": 1}"#.into(), S::NOT_FOUND, "not-found"),
        // Step requests: neither/both fields, zero, negative, too much work, bad duration.
        (M::POST, step.clone(), json_ct, "{}".into(), invalid, "invalid-body"),
        (M::POST, step.clone(), json_ct, r#"{"steps": 1, "duration": 1}"#.into(), invalid, "invalid-body"),
        (M::POST, step.clone(), json_ct, r#"{"steps": 0}"#.into(), invalid, "invalid-parameters"),
        (M::POST, step.clone(), json_ct, r#"{"steps": -5}"#.into(), invalid, "invalid-parameters"),
        (M::POST, step.clone(), json_ct, r#"{"steps": 1000000000}"#.into(), invalid, "invalid-parameters"),
        (M::POST, step.clone(), json_ct, r#"{"steps": 1.5}"#.into(), invalid, "invalid-body"),
        (M::POST, step.clone(), json_ct, r#"{"duration": 1e9}"#.into(), invalid, "work-limit"),
        (M::POST, step.clone(), json_ct, r#"{"duration": -1}"#.into(), invalid, "invalid-parameters"),
        // Bad query, unknown route, wrong method.
        (M::GET, format!("/v1/sessions/{id}/trajectory?format=xml"), None, String::new(), bad, "invalid-query"),
        (M::GET, "/v1/nothing-here".into(), None, String::new(), S::NOT_FOUND, "not-found"),
        (M::PUT, "/v1/sessions".into(), json_ct, "{}".into(), S::METHOD_NOT_ALLOWED, "method-not-allowed"),
    ];
    let mut wrong = Vec::new();
    for (method, path, ct, body, expected, slug) in cases {
        let r = app.request(method.clone(), &path, ct, body.clone()).await;
        let short: String = body.chars().take(80).collect();
        if r.status != expected || r.body["type"] != format!("/problems/{slug}") {
            wrong.push(format!("{method} {path} {short}: {} {}", r.status, r.text));
            continue;
        }
        assert_problem(&r, expected, slug);
    }
    assert!(
        wrong.is_empty(),
        "unexpected answers:\n{}",
        wrong.join("\n")
    );
    // Nothing stored was touched by all that: the session is still at t = 0 with one sample.
    let st = app.state(&id).await.body;
    assert_eq!(st["t"], 0.0);
    let traj = app.trajectory(&id, "").await.body;
    assert_eq!(traj["samples"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn failed_step_leaves_the_session_unchanged() {
    let app = TestApp::spawn().await;
    // Huge constant torque with a long RK4 step diverges to non-finite values after a few steps.
    let id = app
        .create(&json!({
            "inertia": {"iz": 1, "jx": 1, "jy": 1, "jz": 3},
            "initial": {"theta_dot": 1e6, "phi": 0.3},
            "integrator": {"method": "rk4", "dt": 10},
            "input": {"type": "constant_torque", "theta": 1e9, "phi": 1e9}
        }))
        .await;
    let r = app.step(&id, &json!({"steps": 100000})).await;
    assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "simulation-failed");
    let st = app.state(&id).await.body;
    assert_eq!(st["t"], 0.0);
    assert_eq!(st["theta_dot"], 1e6);
}

#[tokio::test]
async fn session_cap_answers_409() {
    let app = TestApp::spawn_with(2).await;
    app.create(&fig10_session("rk4")).await;
    app.create(&fig10_session("rk4")).await;
    let r = app.create_session(&fig10_session("rk4")).await;
    let v = assert_problem(&r, StatusCode::CONFLICT, "session-capacity");
    assert!(v["detail"].as_str().unwrap().contains('2'));
}

#[tokio::test]
async fn history_ring_buffer_evicts_oldest() {
    let app = TestApp::spawn().await;
    let mut body = fig10_session("rk4");
    body["history_capacity"] = json!(50);
    let id = app.create(&body).await;
    let r = app.step(&id, &json!({"steps": 120})).await;
    assert_eq!(r.status, StatusCode::OK);
    let traj = app.trajectory(&id, "").await.body;
    let samples = traj["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 50);
    assert_eq!(traj["evicted"], 71); // 121 recorded (t = 0 and 120 steps), 50 kept.
    assert!((f(&samples[0]["t"]) - 0.71).abs() < 1e-12);
    assert!((f(&samples[49]["t"]) - 1.20).abs() < 1e-12);
}

/// The JSON value a flattened CSV column stands for (`torque_theta` -> `torque.theta`).
fn csv_field<'a>(sample: &'a Value, key: &str) -> Option<&'a Value> {
    if let Some(v) = sample.get(key) {
        return Some(v);
    }
    for prefix in ["torque", "reference", "tracking_error", "measured"] {
        if let Some(rest) = key.strip_prefix(prefix).and_then(|r| r.strip_prefix('_')) {
            return sample.get(prefix)?.get(rest);
        }
    }
    None
}

/// No number in a response is ever `null`: walk a body and name the first null found.
fn first_null(v: &Value, at: &str) -> Option<String> {
    match v {
        Value::Null => Some(at.to_string()),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, x)| first_null(x, &format!("{at}[{i}]"))),
        Value::Object(m) => m
            .iter()
            .find_map(|(k, x)| first_null(x, &format!("{at}.{k}"))),
        _ => None,
    }
}

#[tokio::test]
async fn overflowing_inputs_are_refused_and_nothing_is_null() {
    let app = TestApp::spawn().await;
    let inertia = |iz: f64, jy: f64| json!({"iz": iz, "jx": 1.0, "jy": jy, "jz": 2.0});
    let sessions = "/v1/sessions";
    let cases = [
        (sessions, json!({"inertia": inertia(1e308, 4.0)})),
        (sessions, json!({"inertia": inertia(2.0, 5e-324)})),
        (
            sessions,
            json!({"inertia": inertia(2.0, 4.0),
                   "controller": {"type": "pid", "kp": [1e308, 1.0], "kd": [1.0, 1.0]},
                   "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}}),
        ),
        (
            sessions,
            json!({"inertia": inertia(2.0, 4.0),
                   "controller": {"type": "pid", "kp": [1.0, 1.0], "kd": [1.0, 1.0]},
                   "reference": {"type": "setpoint", "theta": 1e308, "phi": 0.5}}),
        ),
        (
            "/v1/geometry/curvature",
            json!({"inertia": inertia(1e308, 4.0), "phi": 0.3}),
        ),
        (
            "/v1/geometry/curvature",
            json!({"inertia": inertia(2.0, 5e-324), "phi": 0.3}),
        ),
        (
            "/v1/geometry/injectivity-radius",
            json!({"inertia": inertia(2.0, 5e-324)}),
        ),
        (
            "/v1/analysis/equilibria",
            json!({"inertia": inertia(2.0, 4.0),
                   "controller": {"type": "pointing", "kp": 1e308, "kd": [1.0, 1.0]},
                   "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}}),
        ),
    ];
    for (path, body) in cases {
        let r = app
            .request(M::POST, path, Some("application/json"), body.to_string())
            .await;
        assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters");
        // The detail names the field and the range it left.
        let detail = r.body["detail"].as_str().unwrap();
        assert!(
            detail.contains("maximum") || detail.contains("minimum"),
            "{}",
            r.text
        );
    }
    // The largest accepted values give finite numbers everywhere.
    let id = app
        .create(&json!({"inertia": inertia(1e6, 1e-6),
                        "initial": {"theta": 1e6, "phi": -1e6, "theta_dot": 1e6, "phi_dot": -1e6},
                        "integrator": {"method": "rk4", "dt": 1e-9}}))
        .await;
    let r = app.step(&id, &json!({"steps": 10})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    for r in [
        r,
        app.state(&id).await,
        app.get_session(&id).await,
        app.trajectory(&id, "").await,
        app.curvature(&json!({"inertia": inertia(1e6, 1e-6), "phi": 0.3}))
            .await,
    ] {
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        assert_eq!(first_null(&r.body, "$"), None, "{}", r.text);
    }
}

/// A history that fits in one download chunk is read with the download's window, so a running
/// session evicting samples as fast as it can never cuts such a download short.
#[tokio::test]
async fn a_small_history_downloads_whole_while_the_session_runs_flat_out() {
    let app = TestApp::spawn().await;
    let id = app
        .create(&json!({
            "inertia": crate::helpers::fig10_inertia(),
            "integrator": {"method": "rk4", "dt": 0.001},
            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
            "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5},
            "history_capacity": 5
        }))
        .await;
    let r = app.run(&id, &json!({"rate": "max", "until": 1.0e9})).await;
    assert_eq!(r.status, reqwest::StatusCode::OK, "{}", r.text);
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    for format in ["", "?format=csv", "?format=mcap"] {
        for _ in 0..20 {
            let r = app
                .client
                .get(app.url(&format!("/v1/sessions/{id}/trajectory{format}")))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), reqwest::StatusCode::OK);
            let body = r.bytes().await.expect("a complete body");
            if format.is_empty() {
                let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
                let t: Vec<f64> = v["samples"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| s["t"].as_f64().unwrap())
                    .collect();
                // The whole ring buffer, consecutive samples of dt = 1 ms.
                assert_eq!(t.len(), 5, "{t:?}");
                assert!(
                    t.windows(2).all(|w| (w[1] - w[0] - 0.001).abs() < 1e-9),
                    "{t:?}"
                );
            }
        }
    }
    app.pause(&id).await;
}

/// Nothing waits on one long interval: a hand step stops at its wall-time budget part-way
/// through it (422 `work-limit`, session unchanged), a delete stops a hand step stuck in one, a
/// running session stuck in one gives way at once to a controller change and a pause, and runs
/// on after the change. Without the interrupt each of these would wait for the interval's
/// whole step budget (or its failure), minutes in this debug build.
#[tokio::test]
async fn one_long_interval_holds_no_request() {
    use std::time::Duration;
    let app = TestApp::spawn().await;
    let id = app.create(&stiff_body()).await;
    let before = app.state(&id).await.body;

    let r = app.step(&id, &json!({"steps": 10})).await;
    let p = assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "work-limit");
    assert!(p["detail"].as_str().unwrap().contains("5 s"), "{p}");
    assert_eq!(app.state(&id).await.body, before);

    // A delete while a hand step is inside the interval: answered without waiting for it.
    let doomed = app.create(&stiff_body()).await;
    let stepping = {
        let (client, url) = (
            app.client.clone(),
            app.url(&format!("/v1/sessions/{doomed}/step")),
        );
        tokio::spawn(async move { client.post(url).json(&json!({"steps": 1})).send().await })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;
    let r = tokio::time::timeout(Duration::from_secs(3), app.delete_session(&doomed))
        .await
        .expect("the delete does not wait for the interval");
    assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.text);
    let stepped = stepping.await.unwrap().unwrap();
    assert_eq!(stepped.status(), StatusCode::NOT_FOUND);

    // A run stuck in its first interval gives way to a change and a pause.
    let r = app.run(&id, &json!({"rate": "max", "until": 1e6})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Still inside its first interval: what follows exercises the interrupt.
    let st = app.state(&id).await.body;
    assert_eq!(
        (st["running"].clone(), f(&st["t"])),
        (json!(true), 0.0),
        "{st}"
    );
    let calm = json!({"type": "geometric_pd", "alpha": 1, "beta": 2});
    let r = tokio::time::timeout(Duration::from_secs(3), app.put_controller(&id, &calm))
        .await
        .expect("the change does not wait for the interval");
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    // The run goes on with the calm controller.
    let mut t = 0.0;
    for _ in 0..100 {
        t = f(&app.state(&id).await.body["t"]);
        if t > 0.0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(t > 0.0, "the run advanced after the change");
    let r = app.put_controller(&id, &stiff_body()["controller"]).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Stuck in one interval again (the time stands still while it runs).
    let t_stiff = f(&app.state(&id).await.body["t"]);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let st = app.state(&id).await.body;
    assert_eq!(
        (st["running"].clone(), f(&st["t"])),
        (json!(true), t_stiff),
        "{st}"
    );
    let r = tokio::time::timeout(Duration::from_secs(3), app.pause(&id))
        .await
        .expect("the pause does not wait for the interval");
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(app.state(&id).await.body["running"], false);
}

/// GET state is encoded once per change of the session and reused while nothing changes: after
/// every kind of change it equals the state the change itself answered with (made afresh from
/// the session), and two reads with nothing between them give the same bytes.
#[tokio::test]
async fn the_state_read_after_each_change_is_the_state_the_change_answered() {
    let app = TestApp::spawn().await;
    let r = app
        .create_session(&json!({"inertia": fig10_inertia(),
            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
            "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    let id = r.body["id"].as_str().unwrap().to_string();
    let read = || app.state(&id);
    let first = read().await;
    assert_eq!(first.body, r.body["state"]);
    assert_eq!(read().await.text, first.text);

    let r = app.step(&id, &json!({"steps": 7})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let after = read().await.body;
    assert_eq!(after, r.body["state"]);
    assert!((f(&after["t"]) - 0.07).abs() < 1e-12, "{after}");

    let r = app
        .put_controller(
            &id,
            &json!({"type": "computed_torque", "kp": [9, 9], "kd": [6, 6]}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let after = read().await.body;
    assert_eq!(after, r.body["state"]);
    assert_eq!(after["controller"], "computed_torque");

    let r = app
        .put_reference(&id, &json!({"type": "setpoint", "theta": -1, "phi": 0.25}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let after = read().await.body;
    assert_eq!(after, r.body["state"]);
    assert_eq!(f(&after["reference"]["theta"]), -1.0, "{after}");

    // A run changes the run state and then the state at every tick; paused, it stands still.
    let r = app.run(&id, &json!({"rate": 1.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(read().await.body["running"], true);
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    let r = app.pause(&id).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let after = read().await;
    assert_eq!(after.body, r.body);
    assert_eq!(after.body["running"], false);
    assert!(f(&after.body["t"]) > 0.07, "{}", after.text);
    assert_eq!(read().await.text, after.text);
}
