//! Controllers, references, plant options, live changes and the equilibria analysis over HTTP.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{Reply, TestApp, assert_problem, f, fig10_inertia};

fn base(controller: Value, reference: Value) -> Value {
    json!({
        "inertia": fig10_inertia(),
        "initial": {"theta": 0.2, "phi": -0.1},
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": controller,
        "reference": reference,
    })
}

/// A 422 for a value the server parsed but rejected.
#[track_caller]
fn assert_invalid(r: &Reply) -> Value {
    assert_problem(r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-parameters")
}

#[tokio::test]
async fn every_controller_and_reference_is_creatable_and_steppable() {
    let app = TestApp::spawn().await;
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
        json!({"type": "samples", "points": [{"t": 0, "theta": 0, "phi": 0},
                {"t": 1, "theta": 0.5, "phi": 0.2}, {"t": 2, "theta": 1, "phi": 0}]}),
        json!({"type": "direction", "azimuth": 0.5, "elevation": 0.3}),
    ];
    for ctl in &controllers {
        for r in &references {
            let id = app.create(&base(ctl.clone(), r.clone())).await;
            let rep = app.step(&id, &json!({"duration": 1.0})).await;
            assert_eq!(rep.status, StatusCode::OK, "{ctl} {r}: {}", rep.text);
            let st = &rep.body["state"];
            assert!((f(&st["t"]) - 1.0).abs() < 1e-12);
            assert_eq!(st["controller"], ctl["type"]);
            assert!(st["reference"]["theta"].is_number(), "{st}");
            // The reported tracking error is the shortest signed difference to the reported
            // reference, and its norm the metric norm at q: sqrt(a(phi) e_th^2 + jy e_ph^2) with
            // a(phi) = 3 + cos^2 phi and jy = 4 for this inertia (no sensor: measured = true q).
            let te = &st["tracking_error"];
            let e_th = gimbald::torus::shortest_diff(f(&st["theta"]), f(&st["reference"]["theta"]));
            let e_ph = gimbald::torus::shortest_diff(f(&st["phi"]), f(&st["reference"]["phi"]));
            assert!((f(&te["theta"]) - e_th).abs() < 1e-12, "{ctl} {r}: {st}");
            assert!((f(&te["phi"]) - e_ph).abs() < 1e-12, "{ctl} {r}: {st}");
            let a = 3.0 + f(&st["phi"]).cos().powi(2);
            let norm = (a * e_th * e_th + 4.0 * e_ph * e_ph).sqrt();
            assert!((f(&te["norm"]) - norm).abs() < 1e-12, "{ctl} {r}: {st}");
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
    app.create(&body).await;
    // And on a curved inertia (exact log map): steppable, reports the cut-locus flag.
    let body = base(
        json!({"type": "geometric_pd", "beta": 4, "alpha": 4}),
        json!({"type": "setpoint", "theta": 1, "phi": 1}),
    );
    let id = app.create(&body).await;
    let r = app.step(&id, &json!({"duration": 0.2})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["state"]["on_cut_locus"], false);
}

#[tokio::test]
async fn trajectory_carries_torque_reference_and_measured_columns() {
    let app = TestApp::spawn().await;
    let mut body = base(
        json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]}),
        json!({"type": "setpoint", "theta": 1.0, "phi": 0.5}),
    );
    body["plant"] = json!({"torque_limit": [0.5, 0.5], "sensor": {"angle_noise_std": 1e-4, "counts_per_rev": 65536}});
    body["control_rate_hz"] = json!(100);
    body["seed"] = json!(3);
    let r = app.create_session(&body).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    assert_eq!(r.body["seed"], 3);
    let id = r.body["id"].as_str().unwrap().to_string();
    let r = app.step(&id, &json!({"duration": 2.0})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let traj = app.trajectory(&id, "").await.body;
    for smp in traj["samples"].as_array().unwrap() {
        assert!(f(&smp["torque"]["theta"]).abs() <= 0.5);
        assert_eq!(smp["reference"]["theta"], 1.0);
        assert!(smp["measured"]["theta"].is_number());
    }
    let r = app.trajectory(&id, "format=csv").await;
    let csv = r.text;
    let header = csv.lines().next().unwrap();
    for col in [
        "torque_theta",
        "torque_phi",
        "reference_theta",
        "tracking_error_norm",
        "measured_theta",
    ] {
        assert!(header.split(',').any(|h| h == col), "{header}");
    }
}

#[tokio::test]
async fn live_controller_and_reference_changes_are_stamped() {
    let app = TestApp::spawn().await;
    let id = app
        .create(&json!({
            "inertia": fig10_inertia(),
            "integrator": {"method": "rk4", "dt": 0.001}
        }))
        .await;
    let r = app.step(&id, &json!({"steps": 500})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    // An open-loop session takes a controller once it has a reference.
    let pid = json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]});
    let r = app.put_controller(&id, &pid).await;
    // The session has no reference: a conflict with its state, not a bad request.
    let v = assert_problem(&r, StatusCode::CONFLICT, "session-conflict");
    assert!(v["detail"].as_str().unwrap().contains("reference"));
    let r = app
        .put_reference(&id, &json!({"type": "setpoint", "theta": 1, "phi": 0.5}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let r = app.put_controller(&id, &pid).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.body["controller"]["type"], "pid");
    let r = app.step(&id, &json!({"duration": 15})).await;
    let st = &r.body["state"];
    assert!((f(&st["theta_unwrapped"]) - 1.0).abs() < 1e-3, "{st}");
    let traj = app.trajectory(&id, "").await.body;
    let events = traj["events"].as_array().unwrap();
    assert_eq!(events.len(), 2);
    assert_eq!(events[0]["kind"], "reference");
    assert_eq!(events[1]["kind"], "controller");
    assert!((f(&events[1]["t"]) - 0.5).abs() < 1e-12);
    // Bad gains on a live session: 422 and nothing changes.
    let r = app
        .put_controller(&id, &json!({"type": "pid", "kp": [-1, 4], "kd": [4, 4]}))
        .await;
    assert_invalid(&r);
    let v = app.get_session(&id).await.body;
    assert_eq!(v["controller"]["kp"], json!([4.0, 4.0]));
}

#[tokio::test]
async fn bad_controller_reference_and_plant_settings_are_4xx() {
    let app = TestApp::spawn().await;
    let sp = json!({"type": "setpoint", "theta": 1, "phi": 0});
    let pid = json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]});
    // Values that do not parse (wrong shapes, types, fields, tags): invalid-body; values that
    // parse but are out of range: invalid-parameters.
    let (body, params) = ("invalid-body", "invalid-parameters");
    let cases = [
        (
            base(
                json!({"type": "pid", "kp": [-4, 4], "kd": [4, 4]}),
                sp.clone(),
            ),
            params,
        ),
        (
            base(json!({"type": "pid", "kp": [4], "kd": [4, 4]}), sp.clone()),
            params,
        ),
        (
            base(
                json!({"type": "pid", "kp": [4, 4, 4], "kd": [4, 4]}),
                sp.clone(),
            ),
            params,
        ),
        (
            base(
                json!({"type": "pid", "kp": ["a", 4], "kd": [4, 4]}),
                sp.clone(),
            ),
            body,
        ),
        (
            base(
                json!({"type": "pid", "kp": [4, 4], "kd": [4, 4], "gain": 2}),
                sp.clone(),
            ),
            body,
        ),
        (
            base(
                json!({"type": "pointing", "kp": -1, "kd": [1, 1]}),
                sp.clone(),
            ),
            params,
        ),
        (
            base(
                json!({"type": "augmented_pd", "k": 1, "kd": [1, -1]}),
                sp.clone(),
            ),
            params,
        ),
        (
            base(
                json!({"type": "computed_torque", "kp": [1, 1], "kd": [-1, 1]}),
                sp.clone(),
            ),
            params,
        ),
        (base(json!({"type": "teleport"}), sp.clone()), body),
        (
            base(
                json!({"type": "geometric_pd", "beta": -1, "alpha": 1}),
                sp.clone(),
            ),
            params,
        ),
        (
            base(
                pid.clone(),
                json!({"type": "samples", "points": [{"t": 0, "theta": 2e6, "phi": 0}]}),
            ),
            params,
        ),
        (
            base(pid.clone(), json!({"type": "waypoints", "points": []})),
            params,
        ),
        (
            base(
                pid.clone(),
                json!({"type": "direction", "azimuth": 0, "elevation": 3}),
            ),
            params,
        ),
        (base(pid.clone(), Value::Null), params),
    ];
    let mut wrong = Vec::new();
    for (body, slug) in &cases {
        let r = app.create_session(body).await;
        if r.body["type"] != format!("/problems/{slug}") {
            wrong.push(format!("{body}: {} {}", r.status, r.text));
            continue;
        }
        assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, slug);
    }
    assert!(
        wrong.is_empty(),
        "unexpected answers:\n{}",
        wrong.join("\n")
    );
    let mut sensor_without_rate = base(pid.clone(), sp.clone());
    sensor_without_rate["plant"] = json!({"sensor": {"angle_noise_std": 1e-3}});
    let mut bad_limit = base(pid.clone(), sp.clone());
    bad_limit["plant"] = json!({"torque_limit": [0, 1]});
    for body in [sensor_without_rate, bad_limit] {
        let r = app.create_session(&body).await;
        assert_invalid(&r);
    }
}

/// Values that are each valid but do not fit together exactly are taken to the nearest valid
/// setting, said in the warnings, and run exactly as that setting given outright.
#[tokio::test]
async fn near_valid_settings_are_normalized_with_a_warning() {
    let app = TestApp::spawn().await;
    let pid = json!({"type": "pid", "kp": [4, 4], "kd": [4, 4]});
    let sp = json!({"type": "setpoint", "theta": 1.0, "phi": 0.5});
    let trajectory_of = |body: Value| {
        let app = &app;
        async move {
            let r = app.create_session(&body).await;
            assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
            let id = r.body["id"].as_str().unwrap().to_string();
            let warnings = r.body["warnings"].clone();
            let rate = r.body["control_rate_hz"].clone();
            assert_eq!(
                app.step(&id, &json!({"steps": 300})).await.status,
                StatusCode::OK
            );
            let samples = app.trajectory(&id, "").await.body["samples"].clone();
            (warnings, rate, samples)
        }
    };
    // 300 Hz at dt = 1 ms is 3.33 steps: it runs every 3 steps, at 333.33 Hz.
    let mut asked = base(pid.clone(), sp.clone());
    asked["control_rate_hz"] = json!(300);
    let (w, rate, a) = trajectory_of(asked).await;
    assert!(w.to_string().contains("every 3 steps"), "{w}");
    assert!((f(&rate) - 1.0 / 0.003).abs() < 1e-9, "{rate}");
    let mut exact = base(pid.clone(), sp.clone());
    exact["control_rate_hz"] = json!(1.0 / 0.003);
    let (w, _, b) = trajectory_of(exact).await;
    assert!(
        !w.to_string().contains("control_rate_hz"),
        "an exact rate has no warning: {w}"
    );
    assert_eq!(a, b);
    // Breakaway below Coulomb friction is raised to it.
    let mut low = base(pid.clone(), sp.clone());
    low["plant"] = json!({"friction": {"coulomb": [0.05, 0.05], "breakaway": [0.01, 0.08]}});
    let (w, _, a) = trajectory_of(low).await;
    assert!(w.to_string().contains("breakaway[0]"), "{w}");
    let mut raised = base(pid.clone(), sp.clone());
    raised["plant"] = json!({"friction": {"coulomb": [0.05, 0.05], "breakaway": [0.05, 0.08]}});
    let (_, _, b) = trajectory_of(raised).await;
    assert_eq!(a, b);
    // Samples out of time order (with a repeated time: the last one given counts) are sorted.
    let mut shuffled = base(
        pid.clone(),
        json!({"type": "samples", "points": [
        {"t": 2, "theta": 1, "phi": 0}, {"t": 0, "theta": 9, "phi": 9},
        {"t": 1, "theta": 0.5, "phi": 0.2}, {"t": 0, "theta": 0, "phi": 0}]}),
    );
    shuffled["initial"] = json!({});
    let (w, _, a) = trajectory_of(shuffled).await;
    assert!(
        w.to_string().contains("sorted") && w.to_string().contains("dropped"),
        "{w}"
    );
    let mut ordered = base(
        pid.clone(),
        json!({"type": "samples", "points": [
        {"t": 0, "theta": 0, "phi": 0}, {"t": 1, "theta": 0.5, "phi": 0.2},
        {"t": 2, "theta": 1, "phi": 0}]}),
    );
    ordered["initial"] = json!({});
    let (_, _, b) = trajectory_of(ordered).await;
    assert_eq!(a, b);
}

#[tokio::test]
async fn equilibria_of_pointing_and_augmented_pd() {
    let app = TestApp::spawn().await;
    let inertia = fig10_inertia();
    let r = app
        .equilibria(&json!({
            "inertia": inertia,
            "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
            "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}
        }))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let v = r.body;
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
        .map(|e| (f(&e["theta"]), f(&e["phi"])))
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

    let r = app
        .equilibria(&json!({
            "inertia": inertia,
            "controller": {"type": "augmented_pd", "k": 2, "kd": [1, 1]},
            "reference": {"type": "setpoint", "theta": 1, "phi": 2}
        }))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let mut idx: Vec<u64> = r.body["equilibria"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["morse_index"].as_u64().unwrap())
        .collect();
    idx.sort();
    assert_eq!(idx, vec![0, 1, 1, 2]);

    // Zenith target: the critical sets are circles, reported as non-isolated.
    let r = app
        .equilibria(&json!({
            "inertia": inertia,
            "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
            "reference": {"type": "direction", "azimuth": 0.0, "elevation": std::f64::consts::FRAC_PI_2}
        }))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert!(
        !r.body["non_isolated"].as_array().unwrap().is_empty(),
        "{}",
        r.text
    );
    assert!(r.body.get("morse_inequalities_hold").is_none());

    // PID has no potential.
    let r = app
        .equilibria(&json!({
            "inertia": inertia,
            "controller": {"type": "pid", "kp": [1, 1], "kd": [1, 1]},
            "reference": {"type": "setpoint", "theta": 1, "phi": 2}
        }))
        .await;
    // The schema admits only controllers with a smooth potential, so this is a body error.
    assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid-body");
}
