//! A store that fails under the server: a full SQLite store (its size capped with
//! `--max-store-mb`, so writes fail with SQLite's own "database or disk is full") and a
//! PostgreSQL server stopped mid-run. Mutations get 503 `/problems/storage-unavailable` with
//! `Retry-After`, reads keep working from memory, nothing acknowledged is lost, and writes work
//! again once the store does.

use std::time::{Duration, Instant};

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

use crate::harness::{
    Api, Backend, Outcome, Server, comparable, fresh_database, postgres_url, remove, temp_dir,
};

/// A creation request of about `points` x 60 bytes: a long sampled reference.
fn big_session(points: usize) -> Value {
    let pts: Vec<Value> = (0..points)
        .map(|k| json!({"t": k as f64 * 0.01, "theta": (k as f64 * 0.01).sin(), "phi": 0.1}))
        .collect();
    json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
           "integrator": {"method": "rk4", "dt": 0.001},
           "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
           "reference": {"type": "samples", "points": pts},
           "history_capacity": 100})
}

/// The answer is the storage problem, with its `Retry-After`.
fn assert_storage_unavailable(r: &Outcome) {
    let (status, body, headers) = r.as_ref().expect("an answer");
    assert_eq!(*status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    assert_eq!(body["type"], "/problems/storage-unavailable", "{body}");
    assert_eq!(body["status"], 503);
    assert!(headers.get("retry-after").is_some(), "{headers:?}");
}

async fn ids(api: &Api) -> Vec<String> {
    let v = api.get("/v1/sessions").await;
    let mut ids: Vec<String> = v["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect();
    ids.sort();
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_sqlite_store_refuses_writes_keeps_reads_and_recovers() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("full");
    let backend = Backend::Dir(dir.clone());
    let mut server = Server::start(&backend, &["--max-store-mb", "1"]).await;
    let api = server.client();
    // Fill the store: each request is ~150 kB of JSON.
    let body = big_session(2500);
    let mut created = Vec::new();
    let refused = loop {
        let r = api.send(Method::POST, "/v1/sessions", Some(&body)).await;
        match &r {
            Ok((StatusCode::CREATED, v, _)) => created.push(v["id"].as_str().unwrap().to_string()),
            _ => break r,
        }
        assert!(
            created.len() < 20,
            "a 1 MiB store took {} sessions",
            created.len()
        );
    };
    assert!(!created.is_empty());
    assert_storage_unavailable(&refused);
    // The refused creation left nothing behind; reads work.
    let mut expect = created.clone();
    expect.sort();
    assert_eq!(ids(&api).await, expect);
    let before = api.get(&format!("/v1/sessions/{}/state", created[0])).await;
    // Deleting frees room (a delete only frees pages), then writes work again.
    let (s, _, _) = api
        .send(
            Method::DELETE,
            &format!("/v1/sessions/{}", created[0]),
            None,
        )
        .await
        .unwrap();
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, v, _) = api
        .send(Method::POST, "/v1/sessions", Some(&body))
        .await
        .unwrap();
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let newest = v["id"].as_str().unwrap().to_string();
    let (s, step, _) = api
        .send(
            Method::POST,
            &format!("/v1/sessions/{newest}/step"),
            Some(&json!({"steps": 250})),
        )
        .await
        .unwrap();
    assert_eq!(s, StatusCode::OK, "{step}");
    assert_ne!(before, Value::Null);
    // Everything acknowledged survives a crash; the refused creation does not appear.
    server.kill9();
    let server = server.restart().await;
    let api = server.client();
    let mut expect: Vec<String> = created[1..].to_vec();
    expect.push(newest.clone());
    expect.sort();
    assert_eq!(ids(&api).await, expect);
    let now = api.get(&format!("/v1/sessions/{newest}/state")).await;
    assert_eq!(comparable(&now), comparable(&step["state"]));
    drop(server);
    remove(&dir);
}

/// Run `GIMBALD_TEST_PG_STOP` or `GIMBALD_TEST_PG_START` (shell commands that stop and start
/// the test PostgreSQL server; `.ci/run` sets them).
fn pg_ctl(var: &str) -> Option<()> {
    let cmd = std::env::var(var).ok().filter(|c| !c.is_empty())?;
    let ok = std::process::Command::new("sh")
        .args(["-c", &cmd])
        .status()
        .unwrap();
    assert!(ok.success(), "{var} failed: {cmd}");
    Some(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_going_away_gives_503_keeps_reads_and_recovers() {
    let Some(url) = postgres_url() else { return };
    if std::env::var("GIMBALD_TEST_PG_STOP").is_err() {
        eprintln!("skipped: set GIMBALD_TEST_PG_STOP and GIMBALD_TEST_PG_START to run this test");
        return;
    }
    let _serial = crate::SERIAL.lock().await;
    let db = fresh_database(&url).await;
    let mut server = Server::start(&Backend::Postgres(db), &[]).await;
    let api = server.client();
    let v = api.create(&big_session(10)).await;
    let id = v["id"].as_str().unwrap().to_string();
    let step = |n: u64| {
        let api = api.clone();
        let id = id.clone();
        async move {
            api.send(
                Method::POST,
                &format!("/v1/sessions/{id}/step"),
                Some(&json!({"steps": n})),
            )
            .await
        }
    };
    let (s, acked, _) = step(100).await.unwrap();
    assert_eq!(s, StatusCode::OK);
    pg_ctl("GIMBALD_TEST_PG_STOP").unwrap();
    let r = step(100).await;
    assert_storage_unavailable(&r);
    // Reads are served from memory, and the refused step changed nothing.
    let st = api.get(&format!("/v1/sessions/{id}/state")).await;
    assert_eq!(comparable(&st), comparable(&acked["state"]));
    let r = api
        .send(Method::POST, "/v1/sessions", Some(&big_session(10)))
        .await;
    assert_storage_unavailable(&r);
    // Not ready while its store is away (alive all the same).
    let (s, v, _) = api.send(Method::GET, "/readyz", None).await.unwrap();
    assert_eq!(s, StatusCode::SERVICE_UNAVAILABLE, "{v}");
    assert_eq!(v["type"], "/problems/not-ready");
    let (s, _, _) = api.send(Method::GET, "/healthz", None).await.unwrap();
    assert_eq!(s, StatusCode::OK);
    pg_ctl("GIMBALD_TEST_PG_START").unwrap();
    // The writer reconnects on the next write (at most once a second).
    let deadline = Instant::now() + Duration::from_secs(30);
    let acked = loop {
        match step(100).await {
            Ok((StatusCode::OK, v, _)) => break v,
            other => {
                assert_storage_unavailable(&other);
                assert!(Instant::now() < deadline, "no recovery");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        }
    };
    server.kill9();
    let server = server.restart().await;
    let now = server
        .client()
        .get(&format!("/v1/sessions/{id}/state"))
        .await;
    assert_eq!(comparable(&now), comparable(&acked["state"]));
}
