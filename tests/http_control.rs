//! HTTP tests of controllers, references, plant options, live changes and the equilibria analysis.

use std::net::SocketAddr;

use gimbald::server::{Application, Settings};
use reqwest::StatusCode;
use serde_json::{Value, json};

async fn spawn() -> (String, reqwest::Client) {
    let settings = Settings {
        listen: SocketAddr::from(([127, 0, 0, 1], 0)),
        max_sessions: 256,
    };
    let app = Application::build(&settings).await.unwrap();
    let addr = app.local_addr().unwrap();
    tokio::spawn(app.run_until_stopped(std::future::pending()));
    (format!("http://{addr}"), reqwest::Client::new())
}

async fn call(
    c: &reqwest::Client,
    m: reqwest::Method,
    url: String,
    body: Option<&Value>,
) -> (StatusCode, Value) {
    let mut rb = c.request(m, url);
    if let Some(b) = body {
        rb = rb.json(b);
    }
    let r = rb.send().await.unwrap();
    let s = r.status();
    let is_problem = r
        .headers()
        .get("content-type")
        .is_some_and(|v| v == "application/problem+json");
    let v: Value = r.json().await.unwrap_or(Value::Null);
    if s.is_client_error() {
        assert!(is_problem, "4xx without the problem format: {v}");
    }
    (s, v)
}

fn base(controller: Value, reference: Value) -> Value {
    json!({
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "initial": {"theta": 0.2, "phi": -0.1},
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": controller,
        "reference": reference,
    })
}

#[tokio::test]
async fn every_controller_and_reference_is_creatable_and_steppable() {
    let (url, c) = spawn().await;
    let controllers = [
        json!({"type": "none"}),
        json!({"type": "constant_torque", "theta": 0.1, "phi": 0.0}),
        json!({"type": "pid", "kp": [4, 4], "ki": [0.5, 0.5], "kd": [4, 4], "integral_limit": [1, 1]}),
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4], "unwrapped": true, "derivative": "measurement"}),
        json!({"type": "computed_torque", "kp": [4, 4], "kd": [4, 4]}),
        json!({"type": "pointing", "kp": 4, "kd": [3, 3]}),
        json!({"type": "augmented_pd", "k": 4, "kd": [3, 3]}),
    ];
    let references = [
        json!({"type": "setpoint", "theta": 1.0, "phi": 0.5}),
        json!({"type": "sinusoid", "center": {"theta": 0, "phi": 0}, "amplitude": {"theta": 0.5, "phi": 0.2},
               "frequency_hz": {"theta": 0.2, "phi": 0.1}, "phase": {"theta": 0, "phi": 1}}),
        json!({"type": "waypoints", "points": [{"theta": 1, "phi": 0, "hold": 0.5}, {"theta": 0, "phi": 1, "hold": 1}]}),
        json!({"type": "samples", "t": [0, 1, 2], "theta": [0, 0.5, 1], "phi": [0, 0.2, 0]}),
        json!({"type": "direction", "azimuth": 0.5, "elevation": 0.3}),
    ];
    for ctl in &controllers {
        for r in &references {
            let (s, v) = call(
                &c,
                reqwest::Method::POST,
                format!("{url}/v1/sessions"),
                Some(&base(ctl.clone(), r.clone())),
            )
            .await;
            assert_eq!(s, StatusCode::CREATED, "{ctl} {r}: {v}");
            let id = v["id"].as_str().unwrap();
            let (s, v) = call(
                &c,
                reqwest::Method::POST,
                format!("{url}/v1/sessions/{id}/step"),
                Some(&json!({"duration": 1.0})),
            )
            .await;
            assert_eq!(s, StatusCode::OK, "{ctl} {r}: {v}");
            let st = &v["state"];
            assert!((st["t"].as_f64().unwrap() - 1.0).abs() < 1e-12);
            assert_eq!(st["controller"], ctl["type"]);
            assert!(st["reference"]["theta"].is_number(), "{st}");
            assert!(st["tracking_error"]["norm"].as_f64().unwrap() >= 0.0);
            if r["type"] == "direction" {
                assert!(st["pointing_error"].is_number());
                assert!(st["reference"]["preimage"].is_string());
            }
        }
    }
    // The flat geometric PD on a flat inertia.
    let mut body = base(
        json!({"type": "geometric_pd", "beta": 4, "alpha": 4}),
        json!({"type": "setpoint", "theta": 1, "phi": 1}),
    );
    body["inertia"] = json!({"iz": 2, "jx": 1, "jy": 4, "jz": 1});
    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions"),
        Some(&body),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    // And on a curved inertia (exact log map): steppable, reports the cut-locus flag.
    let body = base(
        json!({"type": "geometric_pd", "beta": 4, "alpha": 4}),
        json!({"type": "setpoint", "theta": 1, "phi": 1}),
    );
    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions"),
        Some(&body),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap();
    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions/{id}/step"),
        Some(&json!({"duration": 0.2})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["state"]["on_cut_locus"], false);
}

#[tokio::test]
async fn trajectory_carries_torque_reference_and_measured_columns() {
    let (url, c) = spawn().await;
    let mut body = base(
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
        json!({"type": "setpoint", "theta": 1.0, "phi": 0.5}),
    );
    body["plant"] = json!({"torque_limit": [0.5, 0.5], "sensor": {"angle_noise_std": 1e-4, "counts_per_rev": 65536}});
    body["control_rate_hz"] = json!(100);
    body["seed"] = json!(3);
    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions"),
        Some(&body),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    assert_eq!(v["seed"], 3);
    let id = v["id"].as_str().unwrap().to_string();
    call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions/{id}/step"),
        Some(&json!({"duration": 2.0})),
    )
    .await;
    let (_, traj) = call(
        &c,
        reqwest::Method::GET,
        format!("{url}/v1/sessions/{id}/trajectory"),
        None,
    )
    .await;
    for smp in traj["samples"].as_array().unwrap() {
        assert!(smp["torque_theta"].as_f64().unwrap().abs() <= 0.5);
        assert_eq!(smp["theta_ref"], 1.0);
        assert!(smp["measured_theta"].is_number());
    }
    let csv = c
        .get(format!("{url}/v1/sessions/{id}/trajectory?format=csv"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let header = csv.lines().next().unwrap();
    for col in ["torque_theta", "torque_phi", "theta_ref", "measured_theta"] {
        assert!(header.split(',').any(|h| h == col), "{header}");
    }
}

#[tokio::test]
async fn live_controller_and_reference_changes_are_stamped() {
    let (url, c) = spawn().await;
    let (_, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions"),
        Some(&json!({
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.001}
        })),
    )
    .await;
    let id = v["id"].as_str().unwrap().to_string();
    call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions/{id}/step"),
        Some(&json!({"steps": 500})),
    )
    .await;
    // An open-loop session takes a controller once it has a reference.
    let (s, v) = call(
        &c,
        reqwest::Method::PUT,
        format!("{url}/v1/sessions/{id}/controller"),
        Some(&json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]})),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(v["detail"].as_str().unwrap().contains("reference"));
    let (s, v) = call(
        &c,
        reqwest::Method::PUT,
        format!("{url}/v1/sessions/{id}/reference"),
        Some(&json!({"type": "setpoint", "theta": 1, "phi": 0.5})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (s, v) = call(
        &c,
        reqwest::Method::PUT,
        format!("{url}/v1/sessions/{id}/controller"),
        Some(&json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["controller"]["type"], "pid");
    let (_, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/sessions/{id}/step"),
        Some(&json!({"duration": 15})),
    )
    .await;
    let st = &v["state"];
    assert!(
        (st["theta_unwrapped"].as_f64().unwrap() - 1.0).abs() < 1e-3,
        "{st}"
    );
    let (_, traj) = call(
        &c,
        reqwest::Method::GET,
        format!("{url}/v1/sessions/{id}/trajectory"),
        None,
    )
    .await;
    let events = traj["events"].as_array().unwrap();
    assert_eq!(events.len(), 2);
    assert_eq!(events[0]["kind"], "reference");
    assert_eq!(events[1]["kind"], "controller");
    assert!((events[1]["t"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    // Bad gains on a live session: 422 and nothing changes.
    let (s, _) = call(
        &c,
        reqwest::Method::PUT,
        format!("{url}/v1/sessions/{id}/controller"),
        Some(&json!({"type": "pid", "kp": [-1, 4], "kd": [4, 4]})),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    let (_, v) = call(
        &c,
        reqwest::Method::GET,
        format!("{url}/v1/sessions/{id}"),
        None,
    )
    .await;
    assert_eq!(v["controller"]["kp"], json!([4.0, 4.0]));
}

#[tokio::test]
async fn bad_controller_reference_and_plant_settings_are_4xx() {
    let (url, c) = spawn().await;
    let sp = json!({"type": "setpoint", "theta": 1, "phi": 0});
    let cases = [
        base(
            json!({"type": "pid", "kp": [-4, 4], "kd": [4, 4]}),
            sp.clone(),
        ),
        base(json!({"type": "pid", "kp": [4], "kd": [4, 4]}), sp.clone()),
        base(
            json!({"type": "pid", "kp": [4, 4, 4], "kd": [4, 4]}),
            sp.clone(),
        ),
        base(
            json!({"type": "pid", "kp": ["a", 4], "kd": [4, 4]}),
            sp.clone(),
        ),
        base(
            json!({"type": "pid", "kp": [4, 4], "kd": [4, 4], "gain": 2}),
            sp.clone(),
        ),
        base(
            json!({"type": "pointing", "kp": -1, "kd": [1, 1]}),
            sp.clone(),
        ),
        base(
            json!({"type": "augmented_pd", "k": 1, "kd": [1, -1]}),
            sp.clone(),
        ),
        base(
            json!({"type": "computed_torque", "kp": [1, 1], "kd": [-1, 1]}),
            sp.clone(),
        ),
        base(json!({"type": "teleport"}), sp.clone()),
        base(
            json!({"type": "geometric_pd", "beta": -1, "alpha": 1}),
            sp.clone(),
        ),
        base(
            json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
            json!({"type": "samples", "t": [1, 0], "theta": [0, 0], "phi": [0, 0]}),
        ),
        base(
            json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
            json!({"type": "waypoints", "points": []}),
        ),
        base(
            json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
            json!({"type": "direction", "azimuth": 0, "elevation": 3}),
        ),
        base(
            json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
            Value::Null,
        ),
    ];
    for body in &cases {
        let r = c
            .post(format!("{url}/v1/sessions"))
            .json(body)
            .send()
            .await
            .unwrap();
        let status = r.status();
        assert!(
            status == StatusCode::UNPROCESSABLE_ENTITY || status == StatusCode::BAD_REQUEST,
            "{body}: {status}"
        );
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        let v: Value = r.json().await.unwrap();
        assert!(!v["detail"].as_str().unwrap().is_empty(), "{v}");
    }
    let mut sensor_without_rate = base(
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
        sp.clone(),
    );
    sensor_without_rate["plant"] = json!({"sensor": {"angle_noise_std": 1e-3}});
    let mut rate_not_multiple = base(
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
        sp.clone(),
    );
    rate_not_multiple["control_rate_hz"] = json!(300);
    let mut bad_limit = base(
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
        sp.clone(),
    );
    bad_limit["plant"] = json!({"torque_limit": [0, 1]});
    for body in [sensor_without_rate, rate_not_multiple, bad_limit] {
        let (s, v) = call(
            &c,
            reqwest::Method::POST,
            format!("{url}/v1/sessions"),
            Some(&body),
        )
        .await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {v}");
    }
}

#[tokio::test]
async fn equilibria_of_pointing_and_augmented_pd() {
    let (url, c) = spawn().await;
    let inertia = json!({"iz": 2, "jx": 1, "jy": 4, "jz": 2});
    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/analysis/equilibria"),
        Some(&json!({
            "inertia": inertia,
            "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
            "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}
        })),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["counts"], json!([2, 4, 2]));
    assert_eq!(v["betti_numbers"], json!([1, 2, 1]));
    assert_eq!(v["morse_inequalities_hold"], true);
    let eq = v["equilibria"].as_array().unwrap();
    assert_eq!(
        eq.iter()
            .filter(|e| e["kind"] == "saddle" && e["gimbal_lock"] == true)
            .count(),
        4
    );
    // The minima are (alpha, psi) and (alpha + pi, pi - psi), (41).
    let minima: Vec<(f64, f64)> = eq
        .iter()
        .filter(|e| e["morse_index"] == 0)
        .map(|e| (e["theta"].as_f64().unwrap(), e["phi"].as_f64().unwrap()))
        .collect();
    let near = |a: f64, b: f64| gimbald::torus::shortest_diff(a, b).abs() < 1e-8;
    assert!(
        minima.iter().any(|&(t, p)| near(t, 0.5) && near(p, 0.3)),
        "{minima:?}"
    );
    assert!(
        minima
            .iter()
            .any(|&(t, p)| near(t, 0.5 + std::f64::consts::PI)
                && near(p, std::f64::consts::PI - 0.3))
    );

    let (s, v) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/analysis/equilibria"),
        Some(&json!({
            "inertia": inertia,
            "controller": {"type": "augmented_pd", "k": 2, "kd": [1, 1]},
            "reference": {"type": "setpoint", "theta": 1, "phi": 2}
        })),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let mut idx: Vec<u64> = v["equilibria"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["morse_index"].as_u64().unwrap())
        .collect();
    idx.sort();
    assert_eq!(idx, vec![0, 1, 1, 2]);

    // Zenith target: the critical sets are circles, reported as non-isolated.
    let (s, v) = call(&c, reqwest::Method::POST, format!("{url}/v1/analysis/equilibria"), Some(&json!({
        "inertia": inertia,
        "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
        "reference": {"type": "direction", "azimuth": 0.0, "elevation": std::f64::consts::FRAC_PI_2}
    }))).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert!(!v["non_isolated"].as_array().unwrap().is_empty(), "{v}");
    assert!(v.get("morse_inequalities_hold").is_none());

    // PID has no potential.
    let (s, _) = call(
        &c,
        reqwest::Method::POST,
        format!("{url}/v1/analysis/equilibria"),
        Some(&json!({
            "inertia": inertia,
            "controller": {"type": "pid", "kp": [1, 1], "kd": [1, 1]},
            "reference": {"type": "setpoint", "theta": 1, "phi": 2}
        })),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
}
