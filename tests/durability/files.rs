//! The data directory and its file: one process per directory, a clear refusal (exit code 2)
//! for a corrupt, foreign or newer file, and a store written by version 1 of the schema (the
//! fixture committed in tests/fixtures/store-v1) opened and restored exactly.

use std::path::{Path, PathBuf};

use reqwest::Method;
use serde_json::{Value, json};

use crate::harness::{Backend, Server, Started, comparable, remove, temp_dir};

/// The exit code gimbald uses when its store cannot be used.
const EXIT_STORE: i32 = 2;

async fn refused(dir: &Path) -> String {
    match Server::try_start(&Backend::Dir(dir.to_path_buf()), &[]).await {
        Started::Up(_) => panic!("gimbald started on {}", dir.display()),
        Started::Exited(code, out) => {
            assert_eq!(code, Some(EXIT_STORE), "{out}");
            out
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_instance_on_the_same_directory_refuses_to_start() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("lock");
    let first = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    let out = refused(&dir).await;
    assert!(out.contains("in use by another gimbald"), "{out}");
    // The first one is unharmed.
    first
        .client()
        .create(&json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}}))
        .await;
    drop(first);
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_that_is_not_a_database_is_refused_with_a_clear_message() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("garbage");
    std::fs::write(dir.join("gimbald.sqlite3"), vec![0x5a; 8192]).unwrap();
    let out = refused(&dir).await;
    assert!(out.contains("not a usable SQLite database"), "{out}");
    // Untouched: nothing was written over it.
    assert_eq!(
        std::fs::read(dir.join("gimbald.sqlite3")).unwrap(),
        vec![0x5a; 8192]
    );
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_damaged_store_is_refused() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("damaged");
    let mut server = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    let api = server.client();
    for _ in 0..20 {
        let v = api
            .create(&json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                                   "name": "x".repeat(200)}))
            .await;
        let id = v["id"].as_str().unwrap();
        api.send(
            Method::POST,
            &format!("/v1/sessions/{id}/step"),
            Some(&json!({"steps": 10})),
        )
        .await
        .unwrap();
    }
    server.sigterm();
    // Overwrite every page after the first (the schema) with garbage.
    let path = dir.join("gimbald.sqlite3");
    let mut bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() > 8192, "{} bytes", bytes.len());
    for b in &mut bytes[4096..] {
        *b = 0xa5;
    }
    std::fs::write(&path, &bytes).unwrap();
    let out = refused(&dir).await;
    assert!(
        out.contains("corrupt") || out.contains("malformed"),
        "{out}"
    );
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sqlite_database_of_another_application_is_refused() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("foreign");
    let conn = rusqlite::Connection::open(dir.join("gimbald.sqlite3")).unwrap();
    conn.execute_batch("CREATE TABLE invoices (id INTEGER PRIMARY KEY, total REAL); INSERT INTO invoices VALUES (1, 9.5);")
        .unwrap();
    drop(conn);
    let out = refused(&dir).await;
    assert!(out.contains("another application"), "{out}");
    let conn = rusqlite::Connection::open(dir.join("gimbald.sqlite3")).unwrap();
    let total: f64 = conn
        .query_row("SELECT total FROM invoices", [], |r| r.get(0))
        .unwrap();
    assert_eq!(total, 9.5);
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_of_a_newer_schema_is_refused() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("newer");
    let mut server = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    server.sigterm();
    let conn = rusqlite::Connection::open(dir.join("gimbald.sqlite3")).unwrap();
    conn.execute(
        "UPDATE gimbald_meta SET value = '99' WHERE key = 'schema_version'",
        [],
    )
    .unwrap();
    drop(conn);
    let out = refused(&dir).await;
    assert!(out.contains("newer gimbald"), "{out}");
    remove(&dir);
}

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/store-v1")
}

/// The sessions of the fixture: one of each kind, stepped, changed live, one paused mid-run.
fn fixture_requests() -> Vec<Value> {
    let fig10 = json!({"iz": 2, "jx": 1, "jy": 4, "jz": 2});
    vec![
        json!({"name": "free motion", "inertia": fig10, "initial": {"theta_dot": 0.6123, "phi_dot": 0.3535},
               "integrator": {"method": "dopri5", "dt": 0.01}, "history_capacity": 50}),
        json!({"name": "pid", "inertia": fig10, "integrator": {"method": "rk4", "dt": 0.001},
               "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
               "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}, "history_capacity": 50}),
        json!({"name": "noisy sampled", "inertia": fig10, "integrator": {"method": "rk4", "dt": 0.001},
               "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
               "reference": {"type": "setpoint", "theta": 1, "phi": 0.5},
               "plant": {"torque_limit": [0.5, 0.5], "sensor": {"angle_noise_std": 1e-3, "counts_per_rev": 4096}},
               "control_rate_hz": 100, "seed": 11, "history_capacity": 50}),
        json!({"name": "pointing", "inertia": fig10, "integrator": {"method": "implicit_midpoint", "dt": 0.002},
               "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
               "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}, "history_capacity": 50}),
    ]
}

/// Writes the fixture (run by hand when the schema version changes, then commit the files):
/// `cargo test --test durability write_store_fixture -- --ignored`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "writes tests/fixtures/store-v1; run by hand for a new schema version"]
async fn write_store_fixture() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("fixture");
    let mut server = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    let api = server.client();
    let mut ids = Vec::new();
    for r in fixture_requests() {
        let v = api.create(&r).await;
        let id = v["id"].as_str().unwrap().to_string();
        let p = format!("/v1/sessions/{id}");
        api.send(
            Method::POST,
            &format!("{p}/step"),
            Some(&json!({"steps": 300})),
        )
        .await
        .unwrap();
        if r["controller"]["type"] == "pid" {
            api.send(
                Method::PUT,
                &format!("{p}/controller"),
                Some(&json!({"type": "computed_torque", "kp": [9, 9], "kd": [6, 6]})),
            )
            .await
            .unwrap();
            api.send(
                Method::PUT,
                &format!("{p}/reference"),
                Some(&json!({"type": "setpoint", "theta": -0.5, "phi": 0.2})),
            )
            .await
            .unwrap();
        }
        api.send(
            Method::POST,
            &format!("{p}/step"),
            Some(&json!({"duration": 0.25})),
        )
        .await
        .unwrap();
        ids.push(id);
    }
    // One paused after a real-time run.
    let p = format!("/v1/sessions/{}", ids[1]);
    api.send(
        Method::POST,
        &format!("{p}/run"),
        Some(&json!({"rate": 1.0})),
    )
    .await
    .unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(700)).await;
    api.send(Method::POST, &format!("{p}/pause"), None)
        .await
        .unwrap();
    let mut expected = Vec::new();
    for id in &ids {
        let p = format!("/v1/sessions/{id}");
        expected.push(json!({
            "id": id,
            "session": api.get(&p).await,
            "trajectory": api.get(&format!("{p}/trajectory")).await,
        }));
    }
    server.sigterm();
    let out = fixture_dir();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::copy(dir.join("gimbald.sqlite3"), out.join("gimbald.sqlite3")).unwrap();
    std::fs::write(
        out.join("expected.json"),
        serde_json::to_string_pretty(&expected).unwrap() + "\n",
    )
    .unwrap();
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_written_by_schema_version_1_is_restored_exactly() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("v1");
    std::fs::copy(
        fixture_dir().join("gimbald.sqlite3"),
        dir.join("gimbald.sqlite3"),
    )
    .unwrap();
    let expected: Vec<Value> = serde_json::from_str(
        &std::fs::read_to_string(fixture_dir().join("expected.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(expected.len(), fixture_requests().len());
    let server = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    let api = server.client();
    for e in &expected {
        let id = e["id"].as_str().unwrap();
        let mut got = api.get(&format!("/v1/sessions/{id}")).await;
        let mut want = e["session"].clone();
        got["state"] = comparable(&got["state"]);
        want["state"] = comparable(&want["state"]);
        assert_eq!(got, want, "session {id}");
        let traj = api.get(&format!("/v1/sessions/{id}/trajectory")).await;
        assert_eq!(traj, e["trajectory"], "trajectory of {id}");
    }
    drop(server);
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_online_backup_is_a_store_that_restores_the_same_sessions() {
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("live");
    let server = Server::start(&Backend::Dir(dir.clone()), &[]).await;
    let api = server.client();
    let mut states = Vec::new();
    for r in fixture_requests() {
        let v = api.create(&r).await;
        let id = v["id"].as_str().unwrap().to_string();
        let (_, s, _) = api
            .send(
                Method::POST,
                &format!("/v1/sessions/{id}/step"),
                Some(&json!({"steps": 123})),
            )
            .await
            .unwrap();
        states.push((id, s["state"].clone()));
    }
    // The README's backup command, while the server runs (as the sqlite3 shell runs it).
    let backup = temp_dir("backup");
    let conn = rusqlite::Connection::open(dir.join("gimbald.sqlite3")).unwrap();
    let target = backup.join("gimbald.sqlite3");
    conn.execute("VACUUM INTO ?1", [target.to_str().unwrap()])
        .unwrap();
    drop(conn);
    // The original keeps serving; the copy restores the same sessions.
    let copy = Server::start(&Backend::Dir(backup.clone()), &[]).await;
    for (id, state) in &states {
        let now = copy.client().get(&format!("/v1/sessions/{id}/state")).await;
        assert_eq!(comparable(&now), comparable(state), "{id}");
        let live = api.get(&format!("/v1/sessions/{id}/trajectory")).await;
        let restored = copy
            .client()
            .get(&format!("/v1/sessions/{id}/trajectory"))
            .await;
        assert_eq!(live, restored, "{id}");
    }
    drop((server, copy));
    remove(&dir);
    remove(&backup);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_commands_work_beside_a_running_server_and_healthcheck_reports_it() {
    use crate::harness::{WITH_AUTH, run_command};
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("tokens");
    let server = Server::start(&Backend::Dir(dir.clone()), &[WITH_AUTH]).await;
    let d = dir.to_str().unwrap();
    // The first start wrote an admin token, readable by its owner only.
    let admin = std::fs::read_to_string(dir.join("admin-token")).unwrap();
    let admin = admin.trim();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.join("admin-token"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600, "{mode:o}");
    }
    let get = |token: String| {
        let url = format!("http://{}/v1/sessions", server.addr);
        async move {
            reqwest::Client::new()
                .get(url)
                .bearer_auth(token)
                .send()
                .await
                .unwrap()
                .status()
        }
    };
    assert_eq!(get(admin.to_string()).await, reqwest::StatusCode::OK);
    let (code, token, err) =
        run_command(&["token", "create", "--tenant", "lab-a", "--data-dir", d]);
    assert_eq!(code, Some(0), "{err}");
    let token = token.trim().to_string();
    assert!(token.starts_with("gmb_"), "{token}");
    // The server picks it up within its refresh period (2 s).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(6);
    while get(token.clone()).await != reqwest::StatusCode::OK {
        assert!(
            std::time::Instant::now() < deadline,
            "new token not accepted"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
    let (code, list, _) = run_command(&["token", "list", "--data-dir", d]);
    assert_eq!(code, Some(0));
    let id = &token[4..12];
    assert!(
        list.contains(id) && list.contains("lab-a") && !list.contains(&token),
        "{list}"
    );
    let (code, _, err) = run_command(&["token", "revoke", id, "--data-dir", d]);
    assert_eq!(code, Some(0), "{err}");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(6);
    while get(token.clone()).await != reqwest::StatusCode::UNAUTHORIZED {
        assert!(
            std::time::Instant::now() < deadline,
            "revoked token still accepted"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
    let (code, _, err) = run_command(&["token", "revoke", id, "--data-dir", d]);
    assert_eq!(code, Some(2), "revoking twice: {err}");
    // The container's HEALTHCHECK.
    let listen = server.addr.to_string();
    assert_eq!(
        run_command(&["healthcheck", "--listen", &listen]).0,
        Some(0)
    );
    drop(server);
    assert_eq!(
        run_command(&["healthcheck", "--listen", &listen]).0,
        Some(1)
    );
    remove(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_access_log_is_one_json_line_per_request_without_ids_bodies_or_tokens() {
    use crate::harness::WITH_AUTH;
    let _serial = crate::SERIAL.lock().await;
    let dir = temp_dir("access-log");
    let mut server = Server::start(
        &Backend::Dir(dir.clone()),
        &[WITH_AUTH, "--log-format", "json"],
    )
    .await;
    let admin = std::fs::read_to_string(dir.join("admin-token")).unwrap();
    let base = format!("http://{}", server.addr);
    let http = reqwest::Client::new();
    let token: Value = http
        .post(format!("{base}/v1/tokens"))
        .bearer_auth(admin.trim())
        .json(&json!({"tenant": "lab-log"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let token = token["token"].as_str().unwrap().to_string();
    let marker = "body-marker-7f3a";
    let created: Value = http
        .post(format!("{base}/v1/sessions"))
        .bearer_auth(&token)
        .json(&json!({"name": marker, "inertia": {"iz": 1, "jx": 0.5, "jy": 1.5, "jz": 2}}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = created["id"].as_str().unwrap().to_string();
    let r = http
        .get(format!("{base}/v1/sessions/{id}/state"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::OK);
    let request_id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    let bogus = "gmb_not-a-real-token-0123456789";
    let r = http
        .get(format!("{base}/v1/sessions"))
        .bearer_auth(bogus)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::UNAUTHORIZED);
    // SIGTERM flushes the log writer.
    assert!(server.sigterm().success());
    let log = server.log();
    assert!(!log.contains('\u{1b}'), "no ANSI colors off a terminal");
    let lines: Vec<Value> = log
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let access: Vec<&Value> = lines
        .iter()
        .filter(|l| l["target"] == "gimbald::access")
        .collect();
    let state = access
        .iter()
        .find(|l| l["fields"]["request_id"] == request_id.as_str())
        .unwrap_or_else(|| panic!("no access line for {request_id}: {access:?}"));
    let f = &state["fields"];
    assert_eq!(f["method"], "GET");
    assert_eq!(f["route"], "/v1/sessions/{id}/state");
    assert_eq!(f["status"], 200);
    assert_eq!(f["tenant"], "lab-log");
    assert!(f["latency_us"].as_u64().is_some(), "{f}");
    assert!(
        access
            .iter()
            .any(|l| l["fields"]["status"] == 401 && l["fields"]["route"] == "/v1/sessions"),
        "{access:?}"
    );
    // Neither ids in routes, nor bodies, nor secrets anywhere in the log.
    for l in &access {
        assert!(!l.to_string().contains(&id), "{l}");
    }
    for secret in [token.as_str(), admin.trim(), bogus, marker] {
        assert!(!log.contains(secret), "the log holds {secret}");
    }
    drop(server);
    remove(&dir);
}
