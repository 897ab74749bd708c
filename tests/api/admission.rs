//! Run admission against a real server: runners that use the machine up get new runs refused
//! (503 `overloaded` with `Retry-After`), and admitted again once they stop.

use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{TestApp, assert_problem, fig10_inertia};

#[tokio::test]
async fn saturated_runners_refuse_new_runs_until_they_have_room_again() {
    let app = TestApp::spawn_for_timing().await;
    let body = json!({
        "inertia": fig10_inertia(),
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5},
        "history_capacity": 1000
    });
    // Eight sessions as fast as they go: each computes a 20,000-step chunk per 10 ms tick, so
    // together they ask for more than this machine's cores.
    let mut busy = Vec::new();
    for _ in 0..8 {
        let id = app.create(&body).await;
        let r = app.run(&id, &json!({"rate": "max", "until": 1.0e9})).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        busy.push(id);
    }
    let waiting = app.create(&body).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    let refused = loop {
        let r = app.run(&waiting, &json!({"rate": 1.0})).await;
        if r.status == StatusCode::SERVICE_UNAVAILABLE {
            break r;
        }
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        app.pause(&waiting).await;
        assert!(
            Instant::now() < deadline,
            "never refused: {}",
            app.healthz().await.text
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_problem(&refused, StatusCode::SERVICE_UNAVAILABLE, "overloaded");
    assert!(refused.text.contains("cores"), "{}", refused.text);
    let h = app.healthz().await.body;
    assert_eq!(h["runners"]["admitting"], false, "{h}");
    assert!(h["runners"]["load"].as_f64().unwrap() > 0.8, "{h}");
    assert_eq!(h["runners"]["running"], 8, "{h}");
    // A running session may still change its rate; the refused one is unchanged.
    let r = app
        .run(&busy[0], &json!({"rate": "max", "until": 2.0e9}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(app.state(&waiting).await.body["running"], false);
    let m = app
        .request(reqwest::Method::GET, "/metrics", None, "")
        .await
        .text;
    assert!(
        m.lines()
            .any(|l| l.starts_with("gimbald_rejections_total{reason=\"runners\"}")),
        "{m}"
    );
    // Room again once the busy runs pause.
    for id in &busy {
        app.pause(id).await;
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let r = app.run(&waiting, &json!({"rate": 1.0})).await;
        if r.status == StatusCode::OK {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "never admitted again: {}",
            r.text
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}
