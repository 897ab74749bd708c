//! The OpenAPI document: committed = generated = served, and internally consistent.

use reqwest::StatusCode;
use serde_json::Value;

use crate::helpers::TestApp;

const COMMITTED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json");

fn committed() -> String {
    std::fs::read_to_string(COMMITTED).expect("api/openapi.json exists")
}

#[tokio::test]
async fn committed_openapi_equals_served_and_generated() {
    let app = TestApp::spawn().await;
    let committed = committed();
    assert!(
        committed == gimbald::http::openapi_json(),
        "api/openapi.json is stale: regenerate with `cargo run -q -- --print-openapi > api/openapi.json`"
    );
    let r = app.openapi().await;
    assert_eq!(r.status, StatusCode::OK);
    let served = r.body;
    let committed: Value = serde_json::from_str(&committed).unwrap();
    assert_eq!(served, committed);
    assert_eq!(served["openapi"], "3.1.0");
    for p in [
        "/v1/sessions",
        "/v1/sessions/{id}",
        "/v1/sessions/{id}/step",
        "/v1/sessions/{id}/state",
        "/v1/sessions/{id}/trajectory",
        "/healthz",
    ] {
        assert!(
            served["paths"][p].is_object(),
            "{p} missing from the OpenAPI document"
        );
    }
    // Every $ref resolves (a broken one makes clients and fuzzers skip parts of the API).
    fn refs(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    if k == "$ref" {
                        out.push(x.as_str().unwrap().to_string());
                    } else {
                        refs(x, out);
                    }
                }
            }
            Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(&served, &mut all);
    assert!(!all.is_empty());
    for r in all {
        let name = r
            .strip_prefix("#/components/schemas/")
            .expect("local schema ref");
        assert!(
            served["components"]["schemas"][name].is_object(),
            "unresolved $ref {r}"
        );
    }
    let r = app.docs().await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.content_type.starts_with("text/html") && r.text.contains("swagger"),
        "{}",
        r.content_type
    );
}
