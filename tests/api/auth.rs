//! Tokens and tenants through the real server: every session operation of one tenant on
//! another's session is 404 and changes nothing, lists show a tenant its own sessions only,
//! admins see all, and no token, a wrong one or a revoked one is 401 on every /v1 route,
//! the websocket upgrade included; browsers' stream tickets work once.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

use crate::helpers::{TestApp, assert_problem, fig10_inertia};

fn pid_session() -> Value {
    json!({
        "inertia": fig10_inertia(),
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}
    })
}

fn ids(list: &Value) -> Vec<String> {
    let mut v: Vec<String> = list["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect();
    v.sort();
    v
}

/// Try to open a stream with `Authorization: Bearer token` (or none); the HTTP status of a
/// refused upgrade, or 101.
async fn ws_status(app: &TestApp, id: &str, token: Option<&str>, query: &str) -> u16 {
    let mut req = format!("ws://{}/v1/sessions/{id}/stream{query}", app.addr)
        .into_client_request()
        .unwrap();
    if let Some(t) = token {
        req.headers_mut()
            .insert("authorization", format!("Bearer {t}").parse().unwrap());
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok(_) => 101,
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => r.status().as_u16(),
        Err(e) => panic!("{e}"),
    }
}

#[tokio::test]
async fn tenants_see_and_touch_only_their_own_sessions() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let (ta, _) = admin.make_token("lab-a").await;
    let (tb, _) = admin.make_token("lab-b").await;
    let a = admin.with_token(Some(&ta));
    let b = admin.with_token(Some(&tb));
    let sa = a.create(&pid_session()).await;
    let sb = b.create(&pid_session()).await;
    let r = b.step(&sb, &json!({"steps": 50})).await;
    assert_eq!(r.status, StatusCode::OK);
    let before = b.get_session(&sb).await.body;
    let before_traj = b.trajectory(&sb, "").await.body;

    // Every operation of A on B's session: 404, as for a session that does not exist.
    let p = format!("/v1/sessions/{sb}");
    let ops: Vec<(Method, String, Option<Value>)> = vec![
        (Method::GET, p.clone(), None),
        (Method::GET, format!("{p}/state"), None),
        (Method::GET, format!("{p}/trajectory"), None),
        (
            Method::POST,
            format!("{p}/step"),
            Some(json!({"steps": 10})),
        ),
        (Method::POST, format!("{p}/run"), Some(json!({"rate": 1.0}))),
        (Method::POST, format!("{p}/pause"), None),
        (
            Method::PUT,
            format!("{p}/controller"),
            Some(json!({"type": "none"})),
        ),
        (
            Method::PUT,
            format!("{p}/reference"),
            Some(json!({"type": "setpoint", "theta": 0, "phi": 0})),
        ),
        (Method::DELETE, p.clone(), None),
    ];
    for (m, path, body) in &ops {
        let r = match body {
            Some(b) => {
                a.request(m.clone(), path, Some("application/json"), b.to_string())
                    .await
            }
            None => a.request(m.clone(), path, None, "").await,
        };
        let v = assert_problem(&r, StatusCode::NOT_FOUND, "not-found");
        assert!(!v["detail"].as_str().unwrap().contains("lab-b"), "{v}");
    }
    assert_eq!(ws_status(&a, &sb, Some(&ta), "").await, 404);
    // Nothing changed.
    assert_eq!(b.get_session(&sb).await.body, before);
    assert_eq!(b.trajectory(&sb, "").await.body, before_traj);

    // Lists: each tenant its own; the admin all.
    assert_eq!(ids(&a.list_sessions().await.body), vec![sa.clone()]);
    assert_eq!(ids(&b.list_sessions().await.body), vec![sb.clone()]);
    let mut both = vec![sa.clone(), sb.clone()];
    both.sort();
    assert_eq!(ids(&admin.list_sessions().await.body), both);
    // The admin may act on either.
    assert_eq!(
        admin.step(&sa, &json!({"steps": 1})).await.status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn no_token_a_wrong_one_or_a_revoked_one_is_401_on_every_v1_route() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let (t, tid) = admin.make_token("class").await;
    let user = admin.with_token(Some(&t));
    let id = user.create(&pid_session()).await;
    let none = admin.with_token(None);
    let wrong = admin.with_token(Some(&format!("gmb_{}", "0".repeat(64))));
    // Every operation of the published document.
    let doc = admin.openapi().await.body;
    let mut checked = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        if !path.starts_with("/v1/") {
            continue;
        }
        let concrete = path.replace("{id}", &id).replace("{token_id}", "00000000");
        for method in item.as_object().unwrap().keys() {
            let m = Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            for client in [&none, &wrong] {
                let r = client
                    .request(m.clone(), &concrete, Some("application/json"), "{}")
                    .await;
                assert_problem(&r, StatusCode::UNAUTHORIZED, "unauthorized");
                assert!(r.text.contains("401"));
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked} operations");
    // The websocket upgrade too.
    assert_eq!(ws_status(&admin, &id, None, "").await, 401);
    assert_eq!(ws_status(&admin, &id, Some(&t), "").await, 101);
    // Revoked: 401 at once.
    let r = admin
        .request(Method::DELETE, &format!("/v1/tokens/{tid}"), None, "")
        .await;
    assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.text);
    let r = user.get_session(&id).await;
    assert_problem(&r, StatusCode::UNAUTHORIZED, "unauthorized");
    assert_eq!(ws_status(&admin, &id, Some(&t), "").await, 401);
    // The service routes stay open.
    assert_eq!(none.healthz().await.status, StatusCode::OK);
    assert_eq!(none.openapi().await.status, StatusCode::OK);
}

#[tokio::test]
async fn stream_tickets_work_once_and_only_for_their_tenant() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let (ta, _) = admin.make_token("lab-a").await;
    let (tb, _) = admin.make_token("lab-b").await;
    let a = admin.with_token(Some(&ta));
    let b = admin.with_token(Some(&tb));
    let sa = a.create(&pid_session()).await;
    let sb = b.create(&pid_session()).await;
    let get_ticket = async |app: &TestApp| {
        let r = app
            .request(Method::POST, "/v1/stream-tickets", None, "")
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
        assert_eq!(r.body["expires_in"], 30);
        r.body["ticket"].as_str().unwrap().to_string()
    };
    let t1 = get_ticket(&a).await;
    assert_eq!(
        ws_status(&a, &sa, None, &format!("?ticket={t1}")).await,
        101
    );
    // Used up.
    assert_eq!(
        ws_status(&a, &sa, None, &format!("?ticket={t1}")).await,
        401
    );
    // A's ticket on B's session: not found.
    let t2 = get_ticket(&a).await;
    assert_eq!(
        ws_status(&a, &sb, None, &format!("?ticket={t2}")).await,
        404
    );
    // A made-up ticket.
    assert_eq!(
        ws_status(&a, &sa, None, "?ticket=00000000000000000000000000000000").await,
        401
    );
}

#[tokio::test]
async fn only_admins_manage_tokens() {
    let (admin, _) = TestApp::spawn_with_auth().await;
    let (t, _) = admin.make_token("lab-a").await;
    let user = admin.with_token(Some(&t));
    let r = user
        .request(
            Method::POST,
            "/v1/tokens",
            Some("application/json"),
            json!({"tenant": "lab-a", "admin": true}).to_string(),
        )
        .await;
    assert_problem(&r, StatusCode::FORBIDDEN, "forbidden");
    let r = user.request(Method::GET, "/v1/tokens", None, "").await;
    assert_problem(&r, StatusCode::FORBIDDEN, "forbidden");
    // A bad tenant name is a 422; the list shows the tokens (never their secrets).
    let r = admin
        .request(
            Method::POST,
            "/v1/tokens",
            Some("application/json"),
            json!({"tenant": "Not Valid"}).to_string(),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text);
    let r = admin.request(Method::GET, "/v1/tokens", None, "").await;
    assert_eq!(r.status, StatusCode::OK);
    let list = r.body["tokens"].as_array().unwrap();
    assert_eq!(list.len(), 2, "{}", r.text);
    assert!(!r.text.contains(&t), "a secret leaked into the list");
}

#[tokio::test]
async fn no_auth_refuses_an_address_other_machines_can_reach() {
    let settings = gimbald::server::Settings {
        listen: std::net::SocketAddr::from(([0, 0, 0, 0], 0)),
        max_sessions: 4,
        auth: false,
        ..Default::default()
    };
    let e = gimbald::server::Application::build(&settings)
        .await
        .expect_err("--no-auth on 0.0.0.0 must not start");
    assert!(e.to_string().contains("loopback"), "{e}");
}
