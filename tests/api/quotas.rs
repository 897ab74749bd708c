//! Tenant quotas through the real server: each quota's answer (429 `quota-exceeded` with
//! `Retry-After`, naming the quota), nothing changed by a refused request, one tenant's quota
//! not touching another's, admins unlimited, and the memory budget measured as resident memory.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{Reply, TestApp, assert_problem, fig10_inertia};

fn body(history: usize) -> Value {
    json!({"inertia": fig10_inertia(), "integrator": {"method": "rk4", "dt": 0.001},
           "history_capacity": history})
}

fn over(r: &Reply, which: &str) {
    let v = assert_problem(r, StatusCode::TOO_MANY_REQUESTS, "quota-exceeded");
    assert!(v["detail"].as_str().unwrap().starts_with(which), "{v}");
}

#[tokio::test]
async fn session_and_history_quotas_refuse_and_change_nothing() {
    let q = gimbald::http::quota::Quotas {
        sessions: 3,
        history_samples: 1000,
        ..Default::default()
    };
    let (admin, _) = TestApp::spawn_with_quotas(q).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    // History: 600 + 500 > 1000.
    assert_eq!(
        a.create_session(&body(600)).await.status,
        StatusCode::CREATED
    );
    let r = a.create_session(&body(500)).await;
    over(&r, "quota exceeded: history samples");
    assert!(r.content_type.contains("problem+json"));
    // Sessions: the third fits (600 + 200 + 200), the fourth does not.
    assert_eq!(
        a.create_session(&body(200)).await.status,
        StatusCode::CREATED
    );
    assert_eq!(
        a.create_session(&body(200)).await.status,
        StatusCode::CREATED
    );
    let r = a.create_session(&body(1)).await;
    over(&r, "quota exceeded: sessions");
    assert_eq!(
        a.list_sessions().await.body["sessions"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    // Another tenant is not touched by A's quota; admins have none.
    assert_eq!(
        b.create_session(&body(600)).await.status,
        StatusCode::CREATED
    );
    for _ in 0..5 {
        assert_eq!(
            admin.create_session(&body(1000)).await.status,
            StatusCode::CREATED
        );
    }
}

#[tokio::test]
async fn the_running_quota_counts_runs_not_rerates() {
    let q = gimbald::http::quota::Quotas {
        running: 1,
        ..Default::default()
    };
    let (admin, _) = TestApp::spawn_with_quotas(q).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let s1 = a.create(&body(100)).await;
    let s2 = a.create(&body(100)).await;
    assert_eq!(
        a.run(&s1, &json!({"rate": 1.0})).await.status,
        StatusCode::OK
    );
    // Re-rating the running one is fine; a second run is not.
    assert_eq!(
        a.run(&s1, &json!({"rate": 2.0})).await.status,
        StatusCode::OK
    );
    let r = a.run(&s2, &json!({"rate": 1.0})).await;
    over(&r, "running sessions");
    assert_eq!(a.get_session(&s2).await.body["state"]["running"], false);
    a.pause(&s1).await;
    assert_eq!(
        a.run(&s2, &json!({"rate": 1.0})).await.status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn the_request_rate_is_a_token_bucket_per_tenant() {
    let q = gimbald::http::quota::Quotas {
        rate: 5.0,
        burst: 10.0,
        ..Default::default()
    };
    let (admin, _) = TestApp::spawn_with_quotas(q).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    let mut statuses = Vec::new();
    for _ in 0..12 {
        statuses.push(a.list_sessions().await.status);
    }
    // The burst of 10 passes (a few more may refill during the loop), then 429s.
    let ok = statuses.iter().filter(|s| **s == StatusCode::OK).count();
    assert!((10..12).contains(&ok), "{statuses:?}");
    let r = a.list_sessions().await;
    over(&r, "request rate");
    let r = a.client.get(a.url("/v1/sessions")).send().await.unwrap();
    let wait: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=2).contains(&wait), "{wait}");
    // B is not slowed by A; the service routes are not rate limited.
    assert_eq!(b.list_sessions().await.status, StatusCode::OK);
    assert_eq!(a.healthz().await.status, StatusCode::OK);
}

/// The process's resident memory, from `/metrics` (the server runs in this test process).
async fn rss(app: &TestApp) -> f64 {
    let m = app
        .request(reqwest::Method::GET, "/metrics", None, "")
        .await
        .text;
    m.lines()
        .find_map(|l| l.strip_prefix("gimbald_process_resident_memory_bytes "))
        .expect("the RSS gauge")
        .trim()
        .parse()
        .unwrap()
}

/// Step `id` by `steps` intervals, following the operation if the answer is 202.
async fn step_through(app: &TestApp, id: &str, steps: u64) {
    let r = app.step(id, &json!({ "steps": steps })).await;
    match r.status {
        StatusCode::OK => {}
        StatusCode::ACCEPTED => {
            let loc = format!("/v1/operations/{}", r.body["id"].as_str().unwrap());
            loop {
                let v = app.request(reqwest::Method::GET, &loc, None, "").await.body;
                if v["status"] != "running" {
                    assert_eq!(v["status"], "succeeded", "{v}");
                    break;
                }
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
        }
        s => panic!("{s}: {}", r.text),
    }
}

#[tokio::test]
async fn the_memory_budget_holds_while_a_tenant_tries_to_exceed_it() {
    // A budget of 400,000 samples (54 MB at 136 bytes each); the tenant asks for ten sessions
    // of 200,000 (272 MB), fills what it gets twice over and downloads it all, four at once.
    const BUDGET: u64 = 400_000;
    const BYTES_PER_SAMPLE: f64 = 136.0;
    let settings = gimbald::server::Settings {
        quotas: gimbald::http::quota::Quotas {
            history_samples: BUDGET,
            heavy_jobs: 8,
            ..Default::default()
        },
        ..Default::default()
    };
    let (admin, _) = TestApp::spawn_custom(settings, true).await;
    let a = admin.with_token(Some(&admin.make_token("greedy").await.0));
    let before = rss(&admin).await;
    let mut ids = Vec::new();
    for _ in 0..10 {
        let r = a.create_session(&body(200_000)).await;
        match r.status {
            StatusCode::CREATED => ids.push(r.body["id"].as_str().unwrap().to_string()),
            _ => over(&r, "quota exceeded: history samples"),
        }
    }
    assert_eq!(ids.len(), 2);
    for id in &ids {
        step_through(&a, id, 400_000).await;
    }
    let downloads = (0..4).map(|k| {
        let (client, url) = (
            a.client.clone(),
            a.url(&format!("/v1/sessions/{}/trajectory", ids[k % 2])),
        );
        tokio::spawn(async move {
            let mut r = client.get(url).send().await.unwrap();
            assert_eq!(r.status(), StatusCode::OK);
            assert!(r.headers().get("content-length").is_none(), "streamed");
            let mut bytes = 0usize;
            while let Some(c) = r.chunk().await.unwrap() {
                bytes += c.len();
            }
            bytes
        })
    });
    let sizes: Vec<usize> = futures_util::future::join_all(downloads)
        .await
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    // Each body is the whole history: 200,000 samples of over 100 bytes of JSON each.
    assert!(sizes.iter().all(|&n| n > 200_000 * 100), "{sizes:?}");
    let after = rss(&admin).await;
    let budget = BUDGET as f64 * BYTES_PER_SAMPLE;
    let allowance = 64.0 * 1024.0 * 1024.0;
    eprintln!(
        "RSS grew {:.1} MB for a {:.1} MB history budget",
        (after - before) / 1e6,
        budget / 1e6
    );
    assert!(
        after - before < 1.1 * budget + allowance,
        "RSS grew {} bytes; budget {budget} + {allowance}",
        after - before
    );
}
