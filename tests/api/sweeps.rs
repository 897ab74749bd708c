//! Sweeps through the service and the command line: the same table bit for bit whatever runs
//! it (one process, four shard processes, `POST /v1/sweeps`); bad specs and quotas refused
//! before anything runs; cancel, isolation, results and pictures.

use std::process::Command;
use std::time::{Duration, Instant};

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{TestApp, assert_problem};

fn spec() -> Value {
    json!({
        "name": "determinism",
        "base": {
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.01},
            "controller": {"type": "augmented_pd", "k": 4, "kd": [4, 4]},
            "reference": {"type": "setpoint", "theta": 0, "phi": 0},
            // Noise torques: every run draws its own seed from the sweep's.
            "plant": {"torque_limit": [3, 3], "disturbance": {"type": "noise", "std": {"theta": 0.05, "phi": 0.05}, "bandwidth_hz": 20}}
        },
        "axes": [
            {"path": "initial.theta", "linspace": {"start": 0, "stop": std::f64::consts::TAU, "num": 9, "endpoint": false}},
            {"path": "initial.phi", "values": [0.5, 2.0, 3.0]},
            {"path": "controller.kd[0]", "logspace": {"start": 1, "stop": 8, "num": 2}}
        ],
        "combine": {"rule": "product"},
        "seed": 7,
        "duration": 10
    })
}

/// The table of a Parquet file as CSV text: floats in shortest round-trip form, so equal text
/// is equal bits.
fn table_text(bytes: Vec<u8>) -> String {
    let (_, batches) = gimbald::sweep::table::read_parquet(bytes).unwrap();
    let schema = batches[0].schema();
    String::from_utf8(gimbald::sweep::table::csv_bytes(&schema, &batches)).unwrap()
}

fn gimbald(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gimbald"));
    c.args(args);
    c.env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID");
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "gimbald {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

async fn bytes(app: &TestApp, path: &str) -> (StatusCode, String, Vec<u8>) {
    let r = app.client.get(app.url(path)).send().await.unwrap();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (r.status(), ct, r.bytes().await.unwrap().to_vec())
}

async fn post_sweep(app: &TestApp, body: &Value) -> crate::helpers::Reply {
    app.request(
        Method::POST,
        "/v1/sweeps",
        Some("application/json"),
        body.to_string(),
    )
    .await
}

async fn wait_for_end(app: &TestApp, id: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let v = app
            .request(Method::GET, &format!("/v1/sweeps/{id}"), None, "")
            .await
            .body;
        if !matches!(v["status"].as_str(), Some("queued" | "running")) {
            return v;
        }
        assert!(Instant::now() < deadline, "sweep never ended: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn one_process_four_shard_processes_and_the_service_give_the_same_table() {
    let dir = tempdir();
    let spec_file = dir.join("spec.json");
    std::fs::write(&spec_file, spec().to_string()).unwrap();
    let spec_path = spec_file.to_str().unwrap();
    // One process.
    let one = dir.join("one");
    gimbald(
        &["sweep", "run", spec_path, "--out", one.to_str().unwrap()],
        &[],
    );
    gimbald(
        &[
            "sweep",
            "merge",
            one.to_str().unwrap(),
            "--out",
            dir.join("one.parquet").to_str().unwrap(),
        ],
        &[],
    );
    // Four processes at once, the index given three ways.
    let four = dir.join("four");
    let out = four.to_str().unwrap().to_string();
    let children: Vec<_> = (0..4)
        .map(|i| {
            let mut c = Command::new(env!("CARGO_BIN_EXE_gimbald"));
            c.args(["sweep", "run", spec_path, "--out", &out, "--threads", "1"]);
            c.env_remove("JOB_COMPLETION_INDEX")
                .env_remove("SLURM_ARRAY_TASK_ID");
            match i {
                0 => c.args(["--shard", "0/4"]),
                1 => c.args(["--shard", "4"]).env("JOB_COMPLETION_INDEX", "1"),
                _ => c
                    .args(["--shard", "4"])
                    .env("SLURM_ARRAY_TASK_ID", i.to_string()),
            };
            c.stderr(std::process::Stdio::piped()).spawn().unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    gimbald(
        &[
            "sweep",
            "merge",
            &out,
            "--out",
            dir.join("four.parquet").to_str().unwrap(),
        ],
        &[],
    );
    // The service.
    let app = TestApp::spawn().await;
    let r = post_sweep(&app, &spec()).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text);
    let id = r.body["id"].as_str().unwrap().to_string();
    let v = wait_for_end(&app, &id).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    assert_eq!(v["runs"], 54);
    assert_eq!(v["runs_done"], 54);
    let (status, ct, served) = bytes(&app, &format!("/v1/sweeps/{id}/results")).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(ct, "application/vnd.apache.parquet");

    let a = table_text(std::fs::read(dir.join("one.parquet")).unwrap());
    let b = table_text(std::fs::read(dir.join("four.parquet")).unwrap());
    let c = table_text(served);
    assert_eq!(a.lines().count(), 55);
    assert_eq!(a, b, "1 shard vs 4 shards");
    assert_eq!(a, c, "CLI vs service");
    // The runs differ where they should: their own seeds, and the noise they drive.
    let seeds: std::collections::HashSet<&str> = a
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(seeds.len(), 54);
    // CSV from the service is the same table.
    let (_, ct, csv) = bytes(&app, &format!("/v1/sweeps/{id}/results?format=csv")).await;
    assert!(ct.starts_with("text/csv"), "{ct}");
    assert_eq!(String::from_utf8(csv).unwrap(), a);
    // The statistics agree with the rows.
    let n_ok = a.lines().filter(|l| l.contains(",ok,")).count() as u64;
    assert_eq!(v["statuses"]["ok"].as_u64().unwrap_or(0), n_ok, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gimbald-sweep-test-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[tokio::test]
async fn bad_specs_are_problems_before_anything_runs() {
    let app = TestApp::spawn().await;
    let with = |f: &dyn Fn(&mut Value)| {
        let mut s = spec();
        f(&mut s);
        s
    };
    let cases = [
        (
            with(&|s| s["axes"][0]["path"] = json!("initial.thetaa")),
            "thetaa",
        ),
        (
            with(&|s| {
                s["axes"][1] = json!({"path": "initial.phi", "values": []});
            }),
            "/axes/1/values",
        ),
        (
            with(&|s| {
                s["axes"] = json!([
                    {"path": "initial.theta", "linspace": {"start": 0, "stop": 1, "num": 1000000}},
                    {"path": "initial.phi", "linspace": {"start": 0, "stop": 1, "num": 1000000}}
                ]);
            }),
            "more than",
        ),
        (with(&|s| s["duration"] = json!(-1)), "duration"),
        (
            with(&|s| s["axes"][2] = json!({"path": "inertia.jy", "values": [4, -1]})),
            "jy",
        ),
        (
            with(&|s| s["axes"][2] = json!({"path": "controller.kd[7]", "values": [1]})),
            "out of range",
        ),
    ];
    for (body, needle) in cases {
        let r = post_sweep(&app, &body).await;
        let p = assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters");
        assert!(
            p["detail"].as_str().unwrap().contains(needle),
            "{needle}: {}",
            r.text
        );
    }
    let r = app
        .request(
            Method::POST,
            "/v1/sweeps",
            Some("application/json"),
            "{\"base\": ",
        )
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.text);
    // Nothing was started.
    let list = app.request(Method::GET, "/v1/sweeps", None, "").await;
    assert_eq!(list.body, json!([]));
    let r = app
        .request(Method::GET, "/v1/sweeps/not-a-uuid", None, "")
        .await;
    assert_problem(&r, StatusCode::NOT_FOUND, "not-found");
}

#[tokio::test]
async fn quotas_cancel_isolation_and_pictures() {
    let q = gimbald::http::quota::Quotas {
        sweeps: 1,
        sweep_steps: 3_000_000,
        ..Default::default()
    };
    let (admin, _) = TestApp::spawn_with_quotas(q).await;
    let a = admin.with_token(Some(&admin.make_token("lab-a").await.0));
    let b = admin.with_token(Some(&admin.make_token("lab-b").await.0));
    // Over the steps quota: 54 runs x 1000 intervals is fine, x 100000 is not.
    let mut big = spec();
    big["duration"] = json!(1000);
    let r = post_sweep(&a, &big).await;
    let p = assert_problem(&r, StatusCode::TOO_MANY_REQUESTS, "quota-exceeded");
    assert!(p["detail"].as_str().unwrap().contains("output intervals"));
    // A long sweep (54 runs x 50,000 intervals) to cancel; a second at once is over quota.
    let mut long = spec();
    long["duration"] = json!(500);
    let r = post_sweep(&a, &long).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text);
    let id = r.body["id"].as_str().unwrap().to_string();
    let r = post_sweep(&a, &spec()).await;
    let p = assert_problem(&r, StatusCode::TOO_MANY_REQUESTS, "quota-exceeded");
    assert!(p["detail"].as_str().unwrap().contains("sweeps at once"));
    // Another tenant sees nothing of it.
    let r = b
        .request(Method::GET, &format!("/v1/sweeps/{id}"), None, "")
        .await;
    assert_problem(&r, StatusCode::NOT_FOUND, "not-found");
    assert_eq!(
        b.request(Method::GET, "/v1/sweeps", None, "").await.body,
        json!([])
    );
    let r = a
        .request(Method::POST, &format!("/v1/sweeps/{id}/cancel"), None, "")
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["status"], "cancelled", "{}", r.text);
    let done = r.body["runs_done"].as_u64().unwrap();
    assert!(done < 54, "{}", r.text);
    // The runs done stay readable, in run order.
    let (st, _, csv) = bytes(&a, &format!("/v1/sweeps/{id}/results?format=csv")).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(
        String::from_utf8(csv).unwrap().lines().count() as u64,
        done + 1
    );
    // Room again: a sweep to picture.
    let r = post_sweep(&a, &spec()).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text);
    let id2 = r.body["id"].as_str().unwrap().to_string();
    let v = wait_for_end(&a, &id2).await;
    assert_eq!(v["status"], "succeeded");
    for q in [
        "",
        "?metric=settling_time",
        "?x=initial.phi&y=controller.kd[0]&metric=control_energy",
    ] {
        let (st, ct, png) = bytes(&a, &format!("/v1/sweeps/{id2}/map.png{q}")).await;
        assert_eq!(st, StatusCode::OK, "{q}");
        assert_eq!(ct, "image/png");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian.
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 900);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 720);
    }
    let r = a
        .request(
            Method::GET,
            &format!("/v1/sweeps/{id2}/map.png?metric=nope"),
            None,
            "",
        )
        .await;
    assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters");
    let r = a
        .request(
            Method::GET,
            &format!("/v1/sweeps/{id2}/map.png?x=seed"),
            None,
            "",
        )
        .await;
    assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters");
    // Deleting forgets it.
    let r = a
        .request(Method::DELETE, &format!("/v1/sweeps/{id2}"), None, "")
        .await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let r = a
        .request(Method::GET, &format!("/v1/sweeps/{id2}"), None, "")
        .await;
    assert_problem(&r, StatusCode::NOT_FOUND, "not-found");
}

#[tokio::test]
async fn long_runs_are_sliced_so_other_heavy_work_gets_its_turn_and_give_the_cli_rows() {
    // Two runs of 200,000 intervals each: seconds apiece in a debug build, many slices each.
    let mut s = spec();
    s["base"]["integrator"] = json!({"method": "rk4", "dt": 1e-4});
    s["axes"] = json!([{"path": "initial.theta", "values": [0.5, 1.5]}]);
    s["duration"] = json!(20);
    let app = TestApp::spawn().await;
    let r = post_sweep(&app, &s).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text);
    let id = r.body["id"].as_str().unwrap().to_string();
    // Both gate slots are the sweep's, in turns: a heavy geometry request still gets one.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let started = Instant::now();
    let d = app
        .distance(&json!({
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "from": {"theta": 0.1, "phi": 0.2},
            "to": {"theta": 2.0, "phi": 1.0}
        }))
        .await;
    let waited = started.elapsed();
    assert_eq!(d.status, StatusCode::OK, "{}", d.text);
    let v = app
        .request(Method::GET, &format!("/v1/sweeps/{id}"), None, "")
        .await
        .body;
    assert!(
        v["status"] == "running" && v["runs_done"].as_u64().unwrap() < 2,
        "the sweep should still be running: {v}"
    );
    assert!(
        waited < Duration::from_secs(2),
        "waited {waited:?} behind the sweep"
    );
    let v = wait_for_end(&app, &id).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    // Paused and resumed slice after slice, the rows are the command line's, which runs each
    // run straight through.
    let (_, _, served) = bytes(&app, &format!("/v1/sweeps/{id}/results")).await;
    let dir = tempdir();
    let spec_file = dir.join("spec.json");
    std::fs::write(&spec_file, s.to_string()).unwrap();
    let out = dir.join("out");
    gimbald(
        &[
            "sweep",
            "run",
            spec_file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    let cli = std::fs::read(out.join("part-0.parquet")).unwrap();
    assert_eq!(table_text(served), table_text(cli));
    let _ = std::fs::remove_dir_all(&dir);
}
