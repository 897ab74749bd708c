//! Long work through the real server: steps answered 202 and followed as operations (progress,
//! result equal to the same step done synchronously, cancellation leaving the session as it
//! was, progress on the stream, other tenants' 404), and the admission gate (fairness across
//! tenants, a long step sharing its slot, a full queue, the heavy-jobs quota).

use std::time::{Duration, Instant};

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{Reply, TestApp, assert_problem, f, fig10_inertia, next_json, stiff_body};

/// A free motion (open loop, RK4): deterministic, so two sessions made alike stay alike.
fn body() -> Value {
    json!({"inertia": fig10_inertia(), "integrator": {"method": "rk4", "dt": 0.001},
           "initial": {"theta": 0.1, "phi": 0.4, "theta_dot": 0.7, "phi_dot": -0.3},
           "history_capacity": 100})
}

/// A closed loop whose every interval solves an exact log map (geometric PD on a curved
/// inertia): a step of [`LONG`] intervals takes minutes, so it is still running when cancelled.
fn slow_body() -> Value {
    json!({"inertia": fig10_inertia(), "integrator": {"method": "rk4", "dt": 0.001},
           "initial": {"theta": 0.2, "phi": -0.1},
           "controller": {"type": "geometric_pd", "beta": 4, "alpha": 4},
           "reference": {"type": "setpoint", "theta": 1, "phi": 1}})
}

/// The fields that say where a session is.
const WHERE: [&str; 5] = [
    "t",
    "theta_unwrapped",
    "phi_unwrapped",
    "theta_dot",
    "phi_dot",
];

fn same_place(x: &Value, y: &Value) {
    for k in WHERE {
        assert_eq!(x[k], y[k], "{k}: {x} vs {y}");
    }
}

/// Output intervals of a long step (the most one request may ask).
const LONG: u64 = 1_000_000;

async fn step_async(app: &TestApp, id: &str, steps: u64) -> reqwest::Response {
    app.client
        .post(app.url(&format!("/v1/sessions/{id}/step")))
        .header("prefer", "respond-async")
        .json(&json!({ "steps": steps }))
        .send()
        .await
        .unwrap()
}

/// Start a [`LONG`] step as an operation (202); its location.
async fn start_long(app: &TestApp, id: &str) -> String {
    let r = step_async(app, id, LONG).await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    r.headers()["location"].to_str().unwrap().to_string()
}

async fn get_op(app: &TestApp, location: &str) -> Reply {
    app.request(Method::GET, location, None, "").await
}

/// Poll until the operation is over; every view seen, in order.
async fn follow(app: &TestApp, location: &str) -> Vec<Value> {
    let mut seen = Vec::new();
    let started = Instant::now();
    loop {
        let r = get_op(app, location).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        let done = r.body["status"] != "running";
        seen.push(r.body);
        if done {
            return seen;
        }
        assert!(started.elapsed() < Duration::from_secs(300), "{seen:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn a_long_step_answered_202_reports_progress_and_ends_as_the_same_step_done_synchronously() {
    let app = TestApp::spawn().await;
    let a = app.create(&body()).await;
    let b = app.create(&body()).await;

    let r = step_async(&app, &a, LONG).await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    assert_eq!(r.headers()["preference-applied"], "respond-async");
    let location = r.headers()["location"].to_str().unwrap().to_string();
    assert!(location.starts_with("/v1/operations/"), "{location}");
    let first: Value = r.json().await.unwrap();
    assert_eq!(first["kind"], "step");
    assert_eq!(first["session"], a.as_str());
    assert_eq!(first["intervals_total"], LONG);

    let views = follow(&app, &location).await;
    let last = views.last().unwrap();
    assert_eq!(last["status"], "succeeded", "{last}");
    assert_eq!(last["progress"], 1.0);
    // Progress only grows, and was seen strictly between 0 and 1 on the way.
    let p: Vec<f64> = views.iter().map(|v| f(&v["progress"])).collect();
    assert!(p.windows(2).all(|w| w[0] <= w[1]), "{p:?}");
    assert!(p.iter().any(|&x| x > 0.0 && x < 1.0), "{p:?}");
    let t: Vec<f64> = views.iter().map(|v| f(&v["simulated_time"])).collect();
    assert!(t.windows(2).all(|w| w[0] <= w[1]), "{t:?}");
    let running: Vec<&Value> = views.iter().filter(|v| v["status"] == "running").collect();
    assert!(
        running
            .iter()
            .any(|v| v["eta_seconds"].as_f64().is_some_and(|e| e > 0.0)),
        "an ETA once progress is made: {running:?}"
    );

    // The same step, synchronously on an identical session (a blocking request; a long one
    // becomes an operation after 2 s, so follow it if it does).
    let r = app.step(&b, &json!({ "steps": LONG })).await;
    let sync = match r.status {
        StatusCode::OK => r.body,
        StatusCode::ACCEPTED => {
            let loc = format!("/v1/operations/{}", r.body["id"].as_str().unwrap());
            follow(&app, &loc).await.pop().unwrap()["result"].clone()
        }
        s => panic!("{s}: {}", r.text),
    };
    let result = &last["result"];
    assert_eq!(result["intervals"], LONG);
    assert!(f(&result["state"]["t"]) > 999.0);
    same_place(&result["state"], &sync["state"]);
    assert_eq!(result["work"], sync["work"]);
    // The session holds what the operation reported.
    same_place(&app.state(&a).await.body, &result["state"]);
    // A finished operation stays readable.
    assert_eq!(get_op(&app, &location).await.status, StatusCode::OK);
}

#[tokio::test]
async fn cancelling_an_operation_leaves_the_session_unchanged_and_progress_reaches_the_stream() {
    let app = TestApp::spawn().await;
    let id = app.create(&slow_body()).await;
    let before = app.state(&id).await.body;
    let mut ws = app.stream(&id, "hz=1").await;

    let r = step_async(&app, &id, LONG).await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let op: Value = r.json().await.unwrap();

    // Progress messages on the stream, for this operation.
    let progress = loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "progress" {
            break v;
        }
    };
    assert_eq!(progress["operation"], op["id"]);
    assert!(f(&progress["progress"]) > 0.0 && f(&progress["progress"]) < 1.0);
    assert_eq!(progress["finished"], false);

    let r = app.request(Method::DELETE, &location, None, "").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["status"], "cancelled", "{}", r.body);
    assert_eq!(r.body["problem"]["type"], "/problems/cancelled");
    assert!(f(&r.body["progress"]) < 1.0);
    // Forgotten, and the session is exactly as before.
    assert_problem(
        &get_op(&app, &location).await,
        StatusCode::NOT_FOUND,
        "not-found",
    );
    same_place(&app.state(&id).await.body, &before);
    let trajectory = app.trajectory(&id, "").await.body;
    assert_eq!(trajectory["samples"].as_array().unwrap().len(), 1);
    // The stream hears it is over.
    loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "progress" && v["finished"] == true {
            break;
        }
    }
    // And the session takes steps again.
    assert_eq!(
        app.step(&id, &json!({"steps": 10})).await.status,
        StatusCode::OK
    );
    // A running session is refused at once, not with a failed operation.
    assert_eq!(
        app.run(&id, &json!({"rate": 1})).await.status,
        StatusCode::OK
    );
    let r = step_async(&app, &id, LONG).await;
    assert_eq!(r.status(), StatusCode::CONFLICT);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["type"], "/problems/session-running");
}

#[tokio::test]
async fn deleting_a_session_stops_its_operation_without_waiting_for_it() {
    let app = TestApp::spawn().await;
    let id = app.create(&slow_body()).await;
    let location = start_long(&app, &id).await;
    while f(&get_op(&app, &location).await.body["progress"]) == 0.0 {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let started = Instant::now();
    assert_eq!(app.delete_session(&id).await.status, StatusCode::NO_CONTENT);
    let views = follow(&app, &location).await;
    let last = views.last().unwrap();
    assert_eq!(last["status"], "failed", "{last}");
    assert_eq!(last["problem"]["type"], "/problems/not-found");
    // Stopped within a few intervals, far sooner than the step would have taken.
    assert!(started.elapsed() < Duration::from_secs(5));
}

#[tokio::test]
async fn another_tenants_operation_is_not_found_and_left_alone() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    let id = a.create(&slow_body()).await;
    let location = start_long(&a, &id).await;
    assert_problem(
        &get_op(&b, &location).await,
        StatusCode::NOT_FOUND,
        "not-found",
    );
    assert_problem(
        &b.request(Method::DELETE, &location, None, "").await,
        StatusCode::NOT_FOUND,
        "not-found",
    );
    // Unknown and malformed ids alike.
    for bad in [
        "/v1/operations/00000000-0000-4000-8000-000000000000",
        "/v1/operations/x",
    ] {
        assert_problem(&get_op(&a, bad).await, StatusCode::NOT_FOUND, "not-found");
    }
    assert_problem(
        &a.with_token(None)
            .request(Method::GET, &location, None, "")
            .await,
        StatusCode::UNAUTHORIZED,
        "unauthorized",
    );
    // While it steps the session, A's own changes are refused at once (not held for minutes).
    for r in [
        a.step(&id, &json!({"steps": 10})).await,
        a.run(&id, &json!({"rate": 1})).await,
        a.put_reference(&id, &json!({"type": "setpoint", "theta": 0, "phi": 0}))
            .await,
    ] {
        let p = assert_problem(&r, StatusCode::CONFLICT, "session-conflict");
        assert!(p["detail"].as_str().unwrap().contains(&location), "{p}");
    }
    // A's operation still runs; the admin sees it too, and cancels it.
    assert_eq!(get_op(&a, &location).await.body["status"], "running");
    assert_eq!(get_op(&admin, &location).await.status, StatusCode::OK);
    let r = admin.request(Method::DELETE, &location, None, "").await;
    assert_eq!(r.body["status"], "cancelled", "{}", r.text);
}

/// Wall time of one request, s.
async fn timed(fut: impl std::future::Future<Output = Reply>) -> (f64, Reply) {
    let t = Instant::now();
    let r = fut.await;
    (t.elapsed().as_secs_f64(), r)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A heavy request: a cut locus at 256 points per branch on an anisotropic inertia.
fn heavy_body() -> Value {
    json!({"inertia": {"iz": 0.3, "jx": 0.2, "jy": 1.5, "jz": 5.0},
           "point": {"theta": 0.4, "phi": 0.3}, "points_per_branch": 256})
}

fn gated(
    slots: usize,
    queue: usize,
    wait: Duration,
    heavy_jobs: usize,
) -> gimbald::server::Settings {
    gimbald::server::Settings {
        quotas: gimbald::http::quota::Quotas {
            heavy_jobs,
            rate: 1e6,
            burst: 1e6,
            ..Default::default()
        },
        gate: gimbald::http::gate::GateSettings { slots, queue, wait },
        ..Default::default()
    }
}

#[tokio::test]
async fn while_one_tenant_floods_heavy_work_another_is_served_in_turn() {
    // One slot, so the contention does not depend on the machine's cores; no other API test
    // runs meanwhile (the bounds are multiples of latencies measured here).
    let (admin, _) = TestApp::spawn_custom(gated(1, 64, Duration::from_secs(120), 8), true).await;
    let flood_token = admin.make_token("flood").await.0;
    let b = admin.with_token(Some(&admin.make_token("calm").await.0));
    let small = b.create(&body()).await;

    // Idle latencies: B's small step and one heavy request alone.
    let mut idle_small = Vec::new();
    let mut idle_heavy = Vec::new();
    for _ in 0..5 {
        let (s, r) = timed(b.step(&small, &json!({"steps": 10}))).await;
        assert_eq!(r.status, StatusCode::OK);
        idle_small.push(s);
        let (s, r) = timed(b.cut_locus(&heavy_body())).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        idle_heavy.push(s);
    }
    let (idle_small, idle_heavy) = (median(idle_small), median(idle_heavy));

    // A keeps 8 heavy requests running or waiting (its quota) for the whole measurement.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut flood = Vec::new();
    for _ in 0..8 {
        let (client, stop) = (admin.with_token(Some(&flood_token)), stop.clone());
        flood.push(tokio::spawn(async move {
            let mut served = 0u32;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let r = client.cut_locus(&heavy_body()).await;
                if r.status == StatusCode::OK {
                    served += 1;
                }
            }
            served
        }));
    }
    // Let the queue fill.
    tokio::time::sleep(Duration::from_secs_f64(idle_heavy * 4.0)).await;
    let m = admin.request(Method::GET, "/metrics", None, "").await.text;
    assert!(
        m.lines()
            .any(|l| l.starts_with("gimbald_heavy_queue_depth ")
                && l.split(' ').nth(1).unwrap().parse::<f64>().unwrap() >= 5.0),
        "A's requests wait in the gate"
    );

    let mut busy_small = Vec::new();
    let mut busy_heavy = Vec::new();
    for _ in 0..5 {
        let (s, r) = timed(b.step(&small, &json!({"steps": 10}))).await;
        assert_eq!(r.status, StatusCode::OK);
        busy_small.push(s);
        let (s, r) = timed(b.cut_locus(&heavy_body())).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        busy_heavy.push(s);
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let served: u32 = futures_util::future::join_all(flood)
        .await
        .into_iter()
        .map(|r| r.unwrap())
        .sum();
    let (busy_small, busy_heavy) = (median(busy_small), median(busy_heavy));
    eprintln!(
        "small step {:.2} ms idle, {:.2} ms under the flood; heavy {:.1} ms idle, {:.1} ms \
         under the flood; A served {served}",
        idle_small * 1e3,
        busy_small * 1e3,
        idle_heavy * 1e3,
        busy_heavy * 1e3
    );
    // Light work does not pass the gate: B's small step stays near its idle latency.
    assert!(
        busy_small < 10.0 * idle_small,
        "{busy_small} vs {idle_small}"
    );
    // B's heavy request waits for at most the job in the slot, then runs: about 2x its idle
    // latency, where first-come-first-served behind A's 8 would be about 9x.
    assert!(
        busy_heavy < 4.0 * idle_heavy,
        "{busy_heavy} vs {idle_heavy}"
    );
    assert!(served > 0);
}

#[tokio::test]
async fn a_long_operation_shares_its_slot_with_requests_that_wait() {
    // One slot, held by A's long step (minutes of work); B's heavy request is served within
    // the step's next turn (every 100 ms of its work), not after it.
    let (admin, _) = TestApp::spawn_custom(gated(1, 64, Duration::from_secs(30), 2), false).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    let id = a.create(&slow_body()).await;
    let location = start_long(&a, &id).await;
    while f(&get_op(&a, &location).await.body["progress"]) == 0.0 {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    for _ in 0..3 {
        let (s, r) = timed(b.cut_locus(&heavy_body())).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        assert!(s < 10.0, "{s}");
    }
    // A's step still runs, and finishes as if alone: cancel it here.
    assert_eq!(get_op(&a, &location).await.body["status"], "running");
    let r = a.request(Method::DELETE, &location, None, "").await;
    assert_eq!(r.body["status"], "cancelled");
}

#[tokio::test]
async fn heavy_work_beyond_the_quota_or_the_queue_is_refused() {
    // One slot, no queue, one heavy job per tenant.
    let (admin, _) = TestApp::spawn_custom(gated(1, 0, Duration::from_secs(2), 1), false).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    // A long operation of A holds the only slot.
    let id = a.create(&slow_body()).await;
    let location = start_long(&a, &id).await;

    // B's heavy request finds the slot busy and no room to wait: 503 with Retry-After.
    let r = b
        .client
        .post(b.url("/v1/geometry/cut-locus"))
        .json(&heavy_body())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert!(r.headers().contains_key("retry-after"));
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["type"], "/problems/overloaded", "{v}");
    // Light reads do not wait.
    let (s, r) = timed(b.list_sessions()).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(s < 0.3, "{s}");
    // A is at its quota of one heavy job: 429 naming it.
    let r = a.cut_locus(&heavy_body()).await;
    let p = assert_problem(&r, StatusCode::TOO_MANY_REQUESTS, "quota-exceeded");
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .starts_with("concurrent heavy jobs"),
        "{p}"
    );
    // The refusals are counted by reason.
    let m = admin.request(Method::GET, "/metrics", None, "").await.text;
    for reason in ["queue_full", "heavy_jobs"] {
        assert!(
            m.contains(&format!("gimbald_rejections_total{{reason=\"{reason}\"}}")),
            "{reason}"
        );
    }
    // The session is unchanged by all this, and the operation still runs until cancelled.
    let r = a.request(Method::DELETE, &location, None, "").await;
    assert_eq!(r.body["status"], "cancelled");
    assert_eq!(f(&a.state(&id).await.body["t"]), 0.0);
}

/// Cancelling an operation stuck inside one long interval ([`stiff_body`]) is answered
/// at once, not when the interval ends, and leaves the session as it was.
#[tokio::test]
async fn cancelling_inside_one_long_interval_is_prompt() {
    let app = TestApp::spawn().await;
    let id = app.create(&stiff_body()).await;
    let before = app.state(&id).await.body;
    let location = start_long(&app, &id).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Still inside its first interval: the cancel meets a long interval.
    let r = get_op(&app, &location).await;
    assert_eq!(r.body["status"], "running", "{}", r.text);
    assert_eq!(f(&r.body["progress"]), 0.0, "{}", r.text);
    let r = tokio::time::timeout(
        Duration::from_secs(3),
        app.request(Method::DELETE, &location, None, ""),
    )
    .await
    .expect("the cancel does not wait for the interval");
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["status"], "cancelled", "{}", r.body);
    same_place(&app.state(&id).await.body, &before);
}
