//! Kill the real binary (SIGKILL at seeded random instants, or SIGTERM) while 64 clients mutate
//! 64 sessions of every kind and one session runs in real time with a stream open; restart it
//! on the same store and check the promise: every acknowledged mutation is there, the state and
//! the trajectory are bit-for-bit what was last returned (the JSON compared as values), a
//! mutation in flight at the kill is either absent or fully applied (an in-memory oracle replays
//! it to say what "fully applied" is), and the running session runs again, within the
//! checkpoint bound.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use futures_util::StreamExt;
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio::sync::Mutex;

use crate::harness::{
    Api, Backend, Mutation, Oracle, Rng, Server, acked_state, comparable, fresh_database,
    postgres_url, remove, temp_dir,
};

const CLIENTS: usize = 64;

fn fig10() -> Value {
    json!({"iz": 2, "jx": 1, "jy": 4, "jz": 2})
}

/// The kinds of session the clients drive: a creation request and the controllers and
/// references a live change may pick from.
struct Kind {
    request: Value,
    controllers: Vec<Value>,
    references: Vec<Value>,
}

fn kinds() -> Vec<Kind> {
    let setpoints = vec![
        json!({"type": "setpoint", "theta": 1.0, "phi": 0.5}),
        json!({"type": "setpoint", "theta": -0.5, "phi": 0.25}),
        json!({"type": "sinusoid", "center": {"theta": 0, "phi": 0.3},
               "amplitude": {"theta": 0.5, "phi": 0.2}, "frequency_hz": {"theta": 0.5, "phi": 0.3}}),
    ];
    let feedback = vec![
        json!({"type": "pid", "kp": [4, 4], "ki": [0.5, 0.5], "kd": [4, 4], "integral_limit": [1, 1]}),
        json!({"type": "computed_torque", "kp": [9, 9], "kd": [6, 6]}),
        json!({"type": "augmented_pd", "k": 4, "kd": [3, 3]}),
    ];
    let rk4 = json!({"method": "rk4", "dt": 0.001});
    vec![
        // Open loop, adaptive integrator with dense output.
        Kind {
            request: json!({"inertia": fig10(), "initial": {"theta_dot": 0.6123, "phi_dot": 0.3535},
                            "integrator": {"method": "dopri5", "dt": 0.01}}),
            controllers: vec![
                json!({"type": "constant_torque", "theta": 0.01, "phi": -0.02}),
                json!({"type": "none"}),
            ],
            references: vec![],
        },
        Kind {
            request: json!({"inertia": fig10(), "integrator": rk4,
                            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
                            "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}}),
            controllers: feedback.clone(),
            references: setpoints.clone(),
        },
        Kind {
            request: json!({"inertia": fig10(), "integrator": rk4, "initial": {"theta": 0.3},
                            "controller": {"type": "computed_torque", "kp": [4, 4], "kd": [4, 4]},
                            "reference": setpoints[2]}),
            controllers: feedback.clone(),
            references: setpoints.clone(),
        },
        // A direction reference tracked by the pointing controller.
        Kind {
            request: json!({"inertia": fig10(), "integrator": rk4,
                            "controller": {"type": "pointing", "kp": 4, "kd": [3, 3]},
                            "reference": {"type": "direction", "azimuth": 0.5, "elevation": 0.3}}),
            controllers: vec![json!({"type": "pointing", "kp": 6, "kd": [4, 4]})],
            references: vec![
                json!({"type": "direction", "azimuth": -0.4, "elevation": 0.2}),
                json!({"type": "direction", "azimuth": 1.0, "elevation": -0.1}),
            ],
        },
        // Waypoints, symplectic integrator.
        Kind {
            request: json!({"inertia": fig10(), "integrator": {"method": "implicit_midpoint", "dt": 0.002},
                            "controller": {"type": "augmented_pd", "k": 4, "kd": [3, 3]},
                            "reference": {"type": "waypoints", "points": [
                                {"theta": 1, "phi": 0, "hold": 0.2}, {"theta": 0, "phi": 1, "hold": 0.3}]}}),
            controllers: feedback.clone(),
            references: setpoints.clone(),
        },
        // The geometric PD on the curved torus (exact log map every stage).
        Kind {
            request: json!({"inertia": fig10(), "integrator": {"method": "rk4", "dt": 0.005},
                            "controller": {"type": "geometric_pd", "beta": 4, "alpha": 4},
                            "reference": {"type": "setpoint", "theta": 1, "phi": 1}}),
            controllers: vec![json!({"type": "geometric_pd", "beta": 6, "alpha": 3})],
            references: setpoints[..2].to_vec(),
        },
        // Sampled-data control with a noisy, quantized sensor and a torque limit (seeded).
        Kind {
            request: json!({"inertia": fig10(), "integrator": rk4,
                            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
                            "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5},
                            "plant": {"torque_limit": [0.5, 0.5],
                                      "sensor": {"angle_noise_std": 1e-3, "counts_per_rev": 4096}},
                            "control_rate_hz": 100, "seed": 7}),
            controllers: feedback.clone(),
            references: setpoints.clone(),
        },
        // A sampled reference, adaptive integrator.
        Kind {
            request: json!({"inertia": fig10(), "integrator": {"method": "dopri5", "dt": 0.005},
                            "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4], "unwrapped": true},
                            "reference": {"type": "samples", "points": [
                                {"t": 0, "theta": 0, "phi": 0}, {"t": 1, "theta": 0.5, "phi": 0.2},
                                {"t": 2, "theta": 1, "phi": 0}]}}),
            controllers: feedback,
            references: setpoints,
        },
    ]
}

/// What one client saw of its session.
#[derive(Debug, Clone, Default)]
struct Seen {
    id: String,
    request: Value,
    seed: u64,
    /// Mutations acknowledged with a 2xx, in order.
    acked: Vec<Mutation>,
    /// The state the last acknowledgement returned (the creation's, at first).
    state: Value,
    /// The trajectory read after the last acknowledgement, if the read completed.
    trajectory: Option<Value>,
    /// The mutation that got no answer (the server died under it).
    in_flight: Option<Mutation>,
    deleted: bool,
}

fn pick(rng: &mut Rng, kind: &Kind) -> Mutation {
    let r = rng.range(0, 100);
    if r < 2 {
        Mutation::Delete
    } else if r < 12 && !kind.controllers.is_empty() {
        let k = rng.range(0, kind.controllers.len() as u64) as usize;
        Mutation::Controller(kind.controllers[k].clone())
    } else if r < 22 && !kind.references.is_empty() {
        let k = rng.range(0, kind.references.len() as u64) as usize;
        Mutation::Reference(kind.references[k].clone())
    } else if r < 30 {
        Mutation::Step(json!({"duration": 0.013 * rng.range(1, 20) as f64}))
    } else {
        Mutation::Step(json!({"steps": rng.range(1, 300)}))
    }
}

/// One client: mutate, and after each acknowledgement read the trajectory, until the server
/// stops answering or `stop` is set.
async fn client(
    api: Api,
    seen: Arc<Mutex<Seen>>,
    kind: Arc<Kind>,
    seed: u64,
    stop: Arc<AtomicBool>,
) {
    let mut rng = Rng(seed);
    let id = seen.lock().await.id.clone();
    while !stop.load(Ordering::Relaxed) {
        let m = pick(&mut rng, &kind);
        match m.send(&api, &id).await {
            Err(_) => {
                seen.lock().await.in_flight = Some(m);
                return;
            }
            Ok((status, body, _)) if status.is_success() => {
                let mut s = seen.lock().await;
                s.acked.push(m.clone());
                s.trajectory = None;
                match acked_state(&m, &body) {
                    Some(state) => s.state = state,
                    None => {
                        s.deleted = true;
                        return;
                    }
                }
            }
            Ok((status, body, _)) => {
                // A refusal (e.g. a controller the session's state conflicts with) changes
                // nothing; anything but a 4xx is a defect.
                assert!(status.is_client_error(), "{m:?} -> {status}: {body}");
                continue;
            }
        }
        match api
            .send(
                reqwest::Method::GET,
                &format!("/v1/sessions/{id}/trajectory"),
                None,
            )
            .await
        {
            Ok((StatusCode::OK, t, _)) => seen.lock().await.trajectory = Some(t),
            Ok((s, b, _)) => panic!("trajectory of {id}: {s} {b}"),
            Err(_) => return,
        }
    }
}

/// Create the sessions (kinds in turn); each with its own seeded client.
async fn setup(api: &Api) -> Vec<(Arc<Mutex<Seen>>, Arc<Kind>)> {
    let kinds: Vec<Arc<Kind>> = kinds().into_iter().map(Arc::new).collect();
    let mut out = Vec::new();
    for k in 0..CLIENTS {
        let kind = kinds[k % kinds.len()].clone();
        let v = api.create(&kind.request).await;
        let seen = Seen {
            id: v["id"].as_str().unwrap().to_string(),
            request: kind.request.clone(),
            seed: v["seed"].as_u64().unwrap(),
            state: v["state"].clone(),
            ..Seen::default()
        };
        out.push((Arc::new(Mutex::new(seen)), kind));
    }
    out
}

/// The real-time session: created, run at rate 1, with a stream open that records the largest
/// simulated time it was shown.
async fn start_running(server: &Server, api: &Api) -> (String, Arc<Mutex<f64>>) {
    let v = api.create(&kinds()[1].request).await;
    let id = v["id"].as_str().unwrap().to_string();
    let (s, b, _) = api
        .send(
            reqwest::Method::POST,
            &format!("/v1/sessions/{id}/run"),
            Some(&json!({"rate": 1.0})),
        )
        .await
        .unwrap();
    assert_eq!(s, StatusCode::OK, "{b}");
    let shown = Arc::new(Mutex::new(0.0f64));
    let url = format!("ws://{}/v1/sessions/{id}/stream?hz=50", server.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let rec = shown.clone();
    tokio::spawn(async move {
        while let Some(Ok(msg)) = ws.next().await {
            if let Ok(text) = msg.to_text()
                && let Ok(v) = serde_json::from_str::<Value>(text)
                && let Some(t) = v["t"].as_f64()
            {
                let mut m = rec.lock().await;
                *m = m.max(t);
            }
        }
    });
    (id, shown)
}

/// Tallies of one check.
#[derive(Debug, Default)]
struct Tally {
    sessions: usize,
    mutations: usize,
    in_flight_absent: usize,
    in_flight_applied: usize,
    deleted: usize,
}

/// Check every session after the restart against what its client saw and the oracle.
async fn verify(api: &Api, oracle: &Oracle, sessions: &[(Arc<Mutex<Seen>>, Arc<Kind>)]) -> Tally {
    let mut tally = Tally::default();
    for (seen, _) in sessions {
        let s = seen.lock().await.clone();
        tally.sessions += 1;
        tally.mutations += s.acked.len();
        let (status, now, _) = api
            .send(
                reqwest::Method::GET,
                &format!("/v1/sessions/{}/state", s.id),
                None,
            )
            .await
            .unwrap();
        if s.deleted {
            assert_eq!(
                status,
                StatusCode::NOT_FOUND,
                "deleted session {} is back",
                s.id
            );
            tally.deleted += 1;
            continue;
        }
        if matches!(s.in_flight, Some(Mutation::Delete)) && status == StatusCode::NOT_FOUND {
            tally.in_flight_applied += 1;
            continue;
        }
        assert_eq!(
            status,
            StatusCode::OK,
            "acknowledged session {} lost: {now}",
            s.id
        );
        let trajectory = api.get(&format!("/v1/sessions/{}/trajectory", s.id)).await;
        assert!(now["restored"]["replayed"].is_number(), "{now}");
        assert_eq!(now["restored"]["lost_at_most"], 0.0, "{now}");
        // The oracle, replaying exactly what was acknowledged, must agree with what the client
        // was told: the simulation is deterministic.
        let o = oracle.replay(&s.request, s.seed, &s.acked).await;
        let o_state = oracle.api.get(&format!("/v1/sessions/{o}/state")).await;
        assert_eq!(
            comparable(&o_state),
            comparable(&s.state),
            "oracle disagrees with the acks of {}",
            s.id
        );
        let o_traj = oracle
            .api
            .get(&format!("/v1/sessions/{o}/trajectory"))
            .await;
        if comparable(&now) == comparable(&s.state) && trajectory == o_traj {
            // The mutation in flight, if any, is absent; the trajectory is the one returned.
            if let Some(t) = &s.trajectory {
                assert_eq!(
                    &trajectory, t,
                    "trajectory of {} differs from the one returned",
                    s.id
                );
            }
            if s.in_flight.is_some() {
                tally.in_flight_absent += 1;
            }
            continue;
        }
        // Not the acknowledged session: only the mutation in flight, fully applied, may explain
        // it (a live change to the same controller shows in the events, not the state).
        let m = s
            .in_flight
            .clone()
            .unwrap_or_else(|| panic!("session {} changed with nothing in flight: {now}", s.id));
        let mut all = s.acked.clone();
        all.push(m);
        let o = oracle.replay(&s.request, s.seed, &all).await;
        let o_state = oracle.api.get(&format!("/v1/sessions/{o}/state")).await;
        assert_eq!(
            comparable(&now),
            comparable(&o_state),
            "session {} half-applied",
            s.id
        );
        let o_traj = oracle
            .api
            .get(&format!("/v1/sessions/{o}/trajectory"))
            .await;
        assert_eq!(trajectory, o_traj, "trajectory of {} half-applied", s.id);
        tally.in_flight_applied += 1;
    }
    tally
}

/// Load, stop the server (`kill9` or SIGTERM) after `after`, restart and check. Returns the
/// tally.
async fn round(backend: Backend, after: Duration, kill9: bool) -> Tally {
    let mut server = Server::start(&backend, &[]).await;
    let api = server.client();
    let sessions = setup(&api).await;
    let (running, shown) = start_running(&server, &api).await;
    let stop = Arc::new(AtomicBool::new(false));
    let mut tasks = Vec::new();
    for (k, (seen, kind)) in sessions.iter().enumerate() {
        tasks.push(tokio::spawn(client(
            api.clone(),
            seen.clone(),
            kind.clone(),
            1000 + k as u64,
            stop.clone(),
        )));
    }
    tokio::time::sleep(after).await;
    if kill9 {
        server.kill9();
    } else {
        let status = server.sigterm();
        assert!(status.success(), "SIGTERM exit: {status}\n{}", server.log());
    }
    stop.store(true, Ordering::Relaxed);
    for t in tasks {
        t.await.unwrap();
    }
    let shown_before = *shown.lock().await;
    let restarted = server.restart().await;
    let api = restarted.client();
    let oracle = Oracle::start().await;
    let tally = verify(&api, &oracle, &sessions).await;

    // The real-time session runs again, from no earlier than its last checkpoint.
    let st = api.get(&format!("/v1/sessions/{running}/state")).await;
    assert_eq!(st["running"], true, "{st}");
    let lost = st["restored"]["lost_at_most"].as_f64().unwrap();
    if kill9 {
        // Rate 1 x the documented bound of 1 s of wall time.
        assert_eq!(lost, 1.0, "{st}");
    } else {
        assert_eq!(lost, 0.0, "a clean stop loses nothing: {st}");
    }
    let t = st["t"].as_f64().unwrap();
    // The stream showed states up to shown_before; the restored checkpoint (the simulated time
    // replayed) is at most `lost` behind it (frames trail the simulation, so never more).
    let replayed = st["restored"]["replayed"].as_f64().unwrap();
    assert!(
        replayed + lost + 1e-9 >= shown_before,
        "restored at t = {replayed}, last shown {shown_before}, lost at most {lost}"
    );
    // Its stream clients reconnect, and frames come with it running.
    let url = format!("ws://{}/v1/sessions/{running}/stream?hz=50", restarted.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let frame: Value = loop {
        let msg = ws.next().await.unwrap().unwrap();
        if let Ok(v) = serde_json::from_str::<Value>(msg.to_text().unwrap_or("")) {
            break v;
        }
    };
    assert_eq!(frame["running"], true, "{frame}");
    let since = api
        .get(&format!(
            "/v1/sessions/{running}/trajectory?since={shown_before}"
        ))
        .await;
    assert!(since["samples"].is_array());
    eprintln!(
        "{} after {after:?}: {tally:?}; running session restored at t {replayed:.3} (last shown {shown_before:.3}, lost at most {lost}), now {t:.3}",
        if kill9 { "SIGKILL" } else { "SIGTERM" }
    );
    drop(restarted);
    if let Backend::Dir(d) = &backend {
        remove(d);
    }
    tally
}

/// Seeded kill instants, several per run.
fn instants() -> Vec<Duration> {
    let mut rng = Rng(20261215);
    (0..3)
        .map(|_| Duration::from_millis(rng.range(300, 1500)))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_at_random_instants_loses_nothing_acknowledged_sqlite() {
    let _serial = crate::SERIAL.lock().await;
    for after in instants() {
        let t = round(Backend::Dir(temp_dir("kill9")), after, true).await;
        assert!(t.mutations > 0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_loses_nothing_sqlite() {
    let _serial = crate::SERIAL.lock().await;
    let t = round(
        Backend::Dir(temp_dir("term")),
        Duration::from_millis(800),
        false,
    )
    .await;
    assert!(t.mutations > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_at_random_instants_loses_nothing_postgres() {
    let Some(url) = postgres_url() else { return };
    let _serial = crate::SERIAL.lock().await;
    for after in instants() {
        let db = fresh_database(&url).await;
        let t = round(Backend::Postgres(db), after, true).await;
        assert!(t.mutations > 0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_loses_nothing_postgres() {
    let Some(url) = postgres_url() else { return };
    let _serial = crate::SERIAL.lock().await;
    let db = fresh_database(&url).await;
    let t = round(Backend::Postgres(db), Duration::from_millis(800), false).await;
    assert!(t.mutations > 0);
}
