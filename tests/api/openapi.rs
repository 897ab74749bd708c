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

/// Every `oneOf` member of every component schema, with its component name.
fn union_variants(doc: &Value) -> Vec<(String, Value)> {
    fn walk(name: &str, v: &Value, out: &mut Vec<(String, Value)>) {
        match v {
            Value::Object(m) => {
                if let Some(Value::Array(items)) = m.get("oneOf") {
                    for i in items {
                        out.push((name.to_string(), i.clone()));
                    }
                }
                for x in m.values() {
                    walk(name, x, out);
                }
            }
            Value::Array(a) => a.iter().for_each(|x| walk(name, x, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    for (name, s) in doc["components"]["schemas"].as_object().unwrap() {
        walk(name, s, &mut out);
    }
    out
}

#[test]
fn every_union_variant_has_a_title() {
    let doc: Value = serde_json::from_str(&committed()).unwrap();
    let variants = union_variants(&doc);
    assert!(
        variants.len() > 20,
        "expected the controller/reference unions"
    );
    let untitled: Vec<_> = variants
        .iter()
        // `Option<T>` is rendered as oneOf [null, T]: the null member needs no class.
        .filter(|(_, v)| v["type"] != "null" && v.get("$ref").is_none())
        .filter(|(_, v)| !v["title"].is_string())
        .map(|(n, v)| format!("{n}: {v}"))
        .collect();
    assert!(
        untitled.is_empty(),
        "untitled union variants:\n{}",
        untitled.join("\n")
    );
}

/// The operations of the document: (method, path, operation).
fn operations(doc: &Value) -> Vec<(String, String, Value)> {
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            out.push((method.to_uppercase(), path.clone(), op.clone()));
        }
    }
    out
}

#[test]
fn every_operation_has_a_plain_summary_and_a_description() {
    let doc: Value = serde_json::from_str(&committed()).unwrap();
    for (method, path, op) in operations(&doc) {
        let summary = op["summary"].as_str().unwrap_or_default();
        assert!(!summary.is_empty(), "{method} {path} has no summary");
        assert!(
            !summary.contains('`'),
            "{method} {path}: markdown in summary {summary:?}"
        );
        assert!(
            op["description"].as_str().is_some_and(|d| d.len() > 20),
            "{method} {path} has no description"
        );
    }
}

/// Resolve a `$ref` to its component.
fn resolve<'a>(doc: &'a Value, v: &'a Value) -> &'a Value {
    match v.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let name = r.rsplit('/').next().unwrap();
            &doc["components"]["schemas"][name]
        }
        None => v,
    }
}

/// Substitute a real session id for `{id}`.
fn concrete(path: &str, id: &str) -> String {
    path.replace("{id}", id)
}

#[tokio::test]
async fn every_request_body_has_an_example_the_server_accepts() {
    // As deployed: authentication on, with the admin token.
    let (app, _) = TestApp::spawn_with_auth().await;
    let doc: Value = serde_json::from_str(&committed()).unwrap();
    let mut checked = 0;
    for (method, path, op) in operations(&doc) {
        let Some(content) = op
            .get("requestBody")
            .map(|b| &b["content"]["application/json"])
        else {
            continue;
        };
        let schema = resolve(&doc, &content["schema"]);
        let example = content
            .get("example")
            .or_else(|| schema.get("example"))
            .unwrap_or_else(|| panic!("{method} {path}: request body has no example"))
            .clone();
        // A fresh session per operation, so the example runs as it would from Swagger UI.
        let id = app
            .create(&json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                            "controller": {"type": "pid", "kp": [4, 4], "kd": [3, 3]},
                            "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}}))
            .await;
        let m = reqwest::Method::from_bytes(method.as_bytes()).unwrap();
        let r = app
            .request(
                m,
                &concrete(&path, &id),
                Some("application/json"),
                example.to_string(),
            )
            .await;
        assert!(
            r.status.is_success(),
            "{method} {path}: its example {example} was refused: {} {}",
            r.status,
            r.text
        );
        checked += 1;
    }
    assert!(checked >= 12, "only {checked} request bodies");
}

/// The README's API table, as the document gives it.
fn api_table(doc: &Value) -> String {
    let mut rows = vec![
        "| method | path | what |".to_string(),
        "|---|---|---|".to_string(),
    ];
    let mut ops = operations(doc);
    ops.sort_by(|a, b| (&a.1, &a.0).cmp(&(&b.1, &b.0)));
    for (method, path, op) in ops {
        rows.push(format!(
            "| {method} | `{path}` | {} |",
            op["summary"]
                .as_str()
                .unwrap_or_default()
                .trim_end_matches('.')
        ));
    }
    rows.join("\n")
}

/// The README's problem-type list, as the code gives it.
fn problem_list() -> String {
    gimbald::http::ProblemType::ALL
        .iter()
        .map(|p| {
            format!(
                "| `{}` | {} | {} |",
                p.slug(),
                p.status().as_u16(),
                p.title()
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The text between `<!-- name:start -->` and `<!-- name:end -->` in README.md.
fn readme_block(name: &str) -> String {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = format!("<!-- {name}:start -->\n");
    let end = format!("<!-- {name}:end -->");
    let i = readme
        .find(&start)
        .unwrap_or_else(|| panic!("README has no {start}"))
        + start.len();
    let j = readme[i..]
        .find(&end)
        .unwrap_or_else(|| panic!("README has no {end}"))
        + i;
    readme[i..j].trim_end_matches('\n').to_string()
}

#[test]
fn readme_api_table_and_problem_types_match_the_code() {
    let doc: Value = serde_json::from_str(&committed()).unwrap();
    let table = api_table(&doc);
    assert!(
        readme_block("api-table") == table,
        "README's API table is stale; it should read:\n{table}"
    );
    let problems = format!(
        "| type | status | title |\n|---|---|---|\n{}",
        problem_list()
    );
    assert!(
        readme_block("problem-types") == problems,
        "README's problem types are stale; they should read:\n{problems}"
    );
    // And the API description lists every slug too.
    let description = doc["info"]["description"].as_str().unwrap();
    for p in gimbald::http::ProblemType::ALL {
        assert!(
            description.contains(&format!("`{}`", p.slug())),
            "{}",
            p.slug()
        );
    }
}
