//! The OpenAPI document: generated from the handlers' annotations, then finished here with what
//! the annotations cannot say:
//! - every request body is required;
//! - every request schema is closed (`additionalProperties: false`), as the parsers deny
//!   unknown fields;
//! - the cross-field rules JSON Schema can state (`if`/`then`, `not`): a feedback controller
//!   needs a reference, a sensor model needs `control_rate_hz`, `input` and `controller`
//!   exclude each other, a `"max"` run needs `until`, transport `along: "geodesic"` takes two
//!   points;
//! - links from `POST /v1/sessions` to every `/v1/sessions/{id}` operation, so clients and
//!   stateful testers follow the id a create returns;
//! - bearer authentication: required on every `/v1` operation (each documents its 401),
//!   none on the service routes (`/healthz`).

use serde_json::{Value, json};

/// Controller types that track a reference.
const FEEDBACK: [&str; 5] = [
    "pid",
    "computed_torque",
    "pointing",
    "augmented_pd",
    "geometric_pd",
];

/// Finish the generated document.
pub fn finish(mut doc: Value) -> Value {
    hoist_titled(&mut doc);
    require_bodies(&mut doc);
    close_request_schemas(&mut doc);
    cross_field_rules(&mut doc);
    links(&mut doc);
    security(&mut doc);
    doc
}

/// The bearer scheme, required on `/v1` operations, and their 401.
fn security(doc: &mut Value) {
    doc["components"]["securitySchemes"] = json!({
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "An API token (`gmb_...`): the first admin token is created at the \
                            first start (saved in the data directory as `admin-token`); make more \
                            with `gimbald token create --tenant NAME` or `POST /v1/tokens`."
        }
    });
    doc["security"] = json!([{"bearer": []}]);
    let Some(paths) = doc["paths"].as_object_mut() else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let Some(ops) = item.as_object_mut() else {
            continue;
        };
        for (method, op) in ops.iter_mut() {
            if !["get", "post", "put", "delete", "patch"].contains(&method.as_str()) {
                continue;
            }
            if path.starts_with("/v1/") {
                op["responses"]["429"] = json!({
                    "description": "A tenant quota is used up (the request rate, or the quota \
                                    the detail names); retry after `Retry-After`",
                    "content": {"application/problem+json": {
                        "schema": {"$ref": "#/components/schemas/Problem"}}}
                });
                op["responses"]["401"] = json!({
                    "description": "No token, or an unknown or revoked one",
                    "content": {"application/problem+json": {
                        "schema": {"$ref": "#/components/schemas/Problem"}}}
                });
            } else {
                op["security"] = json!([]);
            }
        }
    }
}

/// Inline object schemas with a title (the range-specific pairs and vectors of the wire layer,
/// [`crate::http::wire::bounds::pair_in`]) become components of that name referred to by
/// `$ref`, so generated clients get one class per kind instead of one per use.
fn hoist_titled(doc: &mut Value) {
    fn walk(v: &mut Value, found: &mut Vec<(String, Value)>, top: bool) {
        match v {
            Value::Object(m) => {
                let titled_object = !top
                    && m.get("type") == Some(&Value::String("object".into()))
                    && m.contains_key("properties")
                    && m.get("title").and_then(Value::as_str).is_some();
                if titled_object {
                    let name = m["title"].as_str().unwrap_or_default().to_string();
                    let schema = Value::Object(std::mem::take(m));
                    found.push((name.clone(), schema));
                    m.insert(
                        "$ref".into(),
                        Value::String(format!("#/components/schemas/{name}")),
                    );
                    return;
                }
                m.values_mut().for_each(|x| walk(x, found, false));
            }
            Value::Array(a) => a.iter_mut().for_each(|x| walk(x, found, false)),
            _ => {}
        }
    }
    let mut found = Vec::new();
    if let Some(schemas) = doc["components"]["schemas"].as_object_mut() {
        for s in schemas.values_mut() {
            // A component's own title names it already; its members may be hoisted.
            if let Value::Object(m) = s {
                for (k, x) in m.iter_mut() {
                    if k == "oneOf" || k == "allOf" || k == "anyOf" {
                        // Union members keep their titles: they are the variant classes.
                        if let Value::Array(items) = x {
                            for item in items {
                                if let Value::Object(im) = item {
                                    im.values_mut().for_each(|y| walk(y, &mut found, false));
                                }
                            }
                        }
                    } else {
                        walk(x, &mut found, false);
                    }
                }
            }
        }
    }
    walk(&mut doc["paths"], &mut found, false);
    for (name, schema) in found {
        doc["components"]["schemas"][name] = schema;
    }
}

/// Every operation that takes a body requires one (an absent body is a 415, not a default).
fn require_bodies(doc: &mut Value) {
    if let Some(paths) = doc["paths"].as_object_mut() {
        for item in paths.values_mut() {
            for op in item
                .as_object_mut()
                .into_iter()
                .flat_map(|o| o.values_mut())
            {
                if let Some(body) = op.get_mut("requestBody").and_then(Value::as_object_mut) {
                    body.insert("required".into(), Value::Bool(true));
                }
            }
        }
    }
}

/// The component names a schema refers to (transitively through `$ref`).
fn referenced(doc: &Value, v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            if let Some(Value::String(r)) = m.get("$ref")
                && let Some(name) = r.strip_prefix("#/components/schemas/")
                && !out.iter().any(|n| n == name)
            {
                out.push(name.to_string());
                referenced(doc, &doc["components"]["schemas"][name], out);
            }
            m.values().for_each(|x| referenced(doc, x, out));
        }
        Value::Array(a) => a.iter().for_each(|x| referenced(doc, x, out)),
        _ => {}
    }
}

/// `additionalProperties: false` on every object schema that has properties.
fn close(v: &mut Value) {
    match v {
        Value::Object(m) => {
            if m.contains_key("properties") && !m.contains_key("additionalProperties") {
                m.insert("additionalProperties".into(), Value::Bool(false));
            }
            m.values_mut().for_each(close);
        }
        Value::Array(a) => a.iter_mut().for_each(close),
        _ => {}
    }
}

fn close_request_schemas(doc: &mut Value) {
    let mut names = Vec::new();
    if let Some(paths) = doc["paths"].as_object() {
        for item in paths.values() {
            for op in item.as_object().into_iter().flat_map(|o| o.values()) {
                referenced(doc, &op["requestBody"], &mut names);
            }
        }
    }
    for name in names {
        close(&mut doc["components"]["schemas"][&name]);
    }
}

/// Add `rule` to the `allOf` of a component schema.
fn add_rule(doc: &mut Value, schema: &str, rule: Value) {
    let s = &mut doc["components"]["schemas"][schema];
    match s.get_mut("allOf").and_then(Value::as_array_mut) {
        Some(all) => all.push(rule),
        None => s["allOf"] = json!([rule]),
    }
}

/// A property present and not null.
fn present(name: &str, schema: Value) -> Value {
    json!({"required": [name], "properties": {name: {"allOf": [{"not": {"type": "null"}}, schema]}}})
}

fn cross_field_rules(doc: &mut Value) {
    add_rule(
        doc,
        "CreateSession",
        json!({
            "if": present("controller", json!({"required": ["type"], "properties": {"type": {"enum": FEEDBACK}}})),
            "then": present("reference", json!({})),
            "description": "A feedback controller needs a reference."
        }),
    );
    let geometric = json!({"minimum": 1e-2, "maximum": 1e2});
    add_rule(
        doc,
        "CreateSession",
        json!({
            "if": present("controller", json!({"required": ["type"], "properties": {"type": {"const": "geometric_pd"}}})),
            "then": {"properties": {"inertia": {"properties": {
                "iz": geometric, "jx": geometric, "jy": geometric, "jz": geometric}}}},
            "description": "The geometric PD takes the geometry endpoints' inertia range, each parameter in [1e-2, 1e2] (it evaluates the exact log map in every stage)."
        }),
    );
    add_rule(
        doc,
        "CreateSession",
        json!({
            "if": present("plant", present("sensor", json!({}))),
            "then": present("control_rate_hz", json!({})),
            "description": "A sensor model needs sampled control (`control_rate_hz`)."
        }),
    );
    add_rule(
        doc,
        "CreateSession",
        json!({
            "not": {"allOf": [present("input", json!({})), present("controller", json!({}))]},
            "description": "Give `input` or `controller`, not both."
        }),
    );
    add_rule(
        doc,
        "RunRequest",
        json!({
            "if": {"required": ["rate"], "properties": {"rate": {"const": "max"}}},
            "then": present("until", json!({})),
            "description": "A \"max\" run needs `until`."
        }),
    );
    add_rule(
        doc,
        "TransportRequest",
        json!({
            "if": {"required": ["along"], "properties": {"along": {"const": "geodesic"}}},
            "then": {"properties": {"path": {"maxItems": 2}}},
            "description": "Transport along a geodesic takes exactly two points."
        }),
    );
}

fn links(doc: &mut Value) {
    let id = json!({"id": "$response.body#/id"});
    let mut links = serde_json::Map::new();
    if let Some(paths) = doc["paths"].as_object() {
        for (path, item) in paths {
            if !path.starts_with("/v1/sessions/{id}") {
                continue;
            }
            for (method, op) in item.as_object().into_iter().flatten() {
                let Some(op_id) = op["operationId"].as_str() else {
                    continue;
                };
                links.insert(
                    op_id.to_string(),
                    json!({"operationId": op_id, "parameters": id.clone(),
                           "description": format!("{} {path} on the created session", method.to_uppercase())}),
                );
            }
        }
    }
    doc["paths"]["/v1/sessions"]["post"]["responses"]["201"]["links"] = Value::Object(links);
}
