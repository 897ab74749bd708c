//! The OpenAPI document: committed = generated = served, and internally consistent.

use reqwest::StatusCode;
use serde_json::{Value, json};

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
    let r = app.docs().await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.content_type.starts_with("text/html") && r.text.contains("swagger"),
        "{}",
        r.content_type
    );
}

/// Every `$ref` in `doc`, with whether it resolves to a component of `doc`.
fn refs(doc: &Value) -> Vec<(String, bool)> {
    fn walk(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    match (k.as_str(), x) {
                        ("$ref", Value::String(r)) => out.push(r.clone()),
                        _ => walk(x, out),
                    }
                }
            }
            Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    walk(doc, &mut all);
    all.into_iter()
        .map(|r| {
            // A local JSON pointer (RFC 6901) into `components`.
            let ok = r.strip_prefix("#/components/").is_some_and(|_| {
                let mut at = doc;
                for token in r["#/".len()..].split('/') {
                    let token = token.replace("~1", "/").replace("~0", "~");
                    match at.get(&token) {
                        Some(next) => at = next,
                        None => return false,
                    }
                }
                at.is_object()
            });
            (r, ok)
        })
        .collect()
}

#[test]
fn every_ref_in_the_committed_document_resolves() {
    // A broken $ref makes clients, generators and fuzzers skip parts of the API.
    let doc: Value = serde_json::from_str(&committed()).unwrap();
    let all = refs(&doc);
    assert!(
        all.len() > 10,
        "only {} $refs: is this the document?",
        all.len()
    );
    let broken: Vec<&str> = all
        .iter()
        .filter(|(_, ok)| !ok)
        .map(|(r, _)| r.as_str())
        .collect();
    assert!(broken.is_empty(), "unresolved $refs: {broken:?}");
    // Every schema component is an object one can resolve to (not a placeholder).
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    assert!(schemas.values().all(Value::is_object));
}

#[test]
fn the_ref_checker_finds_broken_refs() {
    let doc = json!({
        "paths": {"/a": {"get": {"responses": {"200": {"content": {"application/json": {"schema": {
            "oneOf": [
                {"$ref": "#/components/schemas/Here"},
                {"$ref": "#/components/schemas/Missing"},
                {"$ref": "#/components/schemas/a~1b"},
                {"$ref": "other.json#/components/schemas/Here"}
            ]
        }}}}}}}},
        "components": {"schemas": {"Here": {"type": "object"}, "a/b": {"type": "string"}}}
    });
    let got: Vec<(String, bool)> = refs(&doc);
    assert_eq!(
        got,
        vec![
            ("#/components/schemas/Here".to_string(), true),
            ("#/components/schemas/Missing".to_string(), false),
            ("#/components/schemas/a~1b".to_string(), true),
            ("other.json#/components/schemas/Here".to_string(), false),
        ]
    );
}
