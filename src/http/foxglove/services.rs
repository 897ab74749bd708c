//! The services a Foxglove client may call (JSON requests naming a `session`, executed with the
//! same parsing, limits and errors as the REST endpoints and the native stream's commands), and
//! references published on `/sessions/{id}/reference`.

use std::sync::{Arc, LazyLock};

use axum::extract::ws::Message;
use serde_json::{Value, json};
use uuid::Uuid;

use super::protocol::{self, Level, Service, ServiceSchema};
use super::topics::{components, schema_from_components};
use crate::http::stream::command::Caller;
use crate::http::wire::{ApiError, ControllerSpec, ReferenceSpec};
use crate::session::Registry;
use crate::session::Session;

/// Who the client is and what it may see.
#[derive(Clone)]
pub struct Context {
    /// The sessions.
    pub registry: Arc<Registry>,
    /// The caller's principal and limits (for services).
    pub caller: Caller,
    /// Only this session, when the URL named one.
    pub scope: Option<Uuid>,
}

impl Context {
    /// Whether the client may see `s`.
    pub fn visible(&self, s: &Session) -> bool {
        self.caller.who.may_use(&s.owner) && self.scope.is_none_or(|id| id == s.id)
    }
}

/// The services, by id (1-based, in this order).
pub const NAMES: [&str; 5] = ["set_reference", "set_controller", "run", "pause", "step"];

fn session_property() -> Value {
    json!({"type": "string", "format": "uuid", "description": "The session's id"})
}

fn request_schema(name: &str) -> Value {
    let (props, required): (Value, Vec<&str>) = match name {
        "set_reference" => (
            json!({"reference": {"oneOf": [{"$ref": "#/components/schemas/ReferenceSpec"}, {"type": "null"}]}}),
            vec!["reference"],
        ),
        "set_controller" => (
            json!({"controller": {"$ref": "#/components/schemas/ControllerSpec"}}),
            vec!["controller"],
        ),
        "run" => (
            json!({
                "rate": {"oneOf": [
                    {"type": "number", "minimum": 0.01, "maximum": 1000, "description": "Simulated seconds per wall-clock second (default 1)"},
                    {"type": "string", "enum": ["max"], "description": "As fast as possible (needs until)"}
                ]},
                "until": {"type": ["number", "null"], "description": "Stop at this simulated time, s"}
            }),
            vec![],
        ),
        "pause" => (json!({}), vec![]),
        _ => (
            json!({
                "duration": {"type": "number", "exclusiveMinimum": 0, "description": "Simulated seconds (give this or steps)"},
                "steps": {"type": "integer", "minimum": 1, "description": "Output intervals (give this or duration)"}
            }),
            vec![],
        ),
    };
    let mut props = props;
    props["session"] = session_property();
    let mut req = vec!["session"];
    req.extend(required);
    let mut named = serde_json::Map::new();
    for (n, (own, deps)) in [
        ("ReferenceSpec", components::<ReferenceSpec>()),
        ("ControllerSpec", components::<ControllerSpec>()),
    ] {
        named.extend(deps);
        named.insert(n.into(), own);
    }
    schema_from_components(
        &format!("gimbald.{name}.Request"),
        &json!({"type": "object", "required": req, "properties": props, "additionalProperties": false}),
        &named,
    )
}

static SERVICES: LazyLock<Vec<Service>> = LazyLock::new(|| {
    NAMES
        .iter()
        .enumerate()
        .map(|(i, &name)| Service {
            id: i as u32 + 1,
            name,
            kind: format!("gimbald.{name}"),
            request: ServiceSchema {
                encoding: "json",
                schema_name: format!("gimbald.{name}.Request"),
                schema_encoding: "jsonschema",
                schema: request_schema(name).to_string(),
            },
            response: ServiceSchema {
                encoding: "json",
                schema_name: "gimbald.ServiceResponse".into(),
                schema_encoding: "jsonschema",
                schema: json!({
                    "$schema": "https://json-schema.org/draft/2020-12/schema",
                    "title": "gimbald.ServiceResponse",
                    "type": "object",
                    "required": ["session", "t"],
                    "properties": {
                        "session": session_property(),
                        "t": {"type": "number", "description": "The session's simulated time after the call, s"}
                    }
                })
                .to_string(),
            },
        })
        .collect()
});

/// The services as advertised.
pub fn advertised() -> &'static [Service] {
    &SERVICES
}

/// Answer service call `call` of `service`: a `serviceCallResponse`, or a `serviceCallFailure`
/// with the problem's detail and the same as a status message with level error.
pub async fn call(
    ctx: &Context,
    service: u32,
    call: u32,
    encoding: &str,
    payload: &[u8],
) -> Vec<Message> {
    match execute(ctx, service, encoding, payload).await {
        Ok(v) => vec![protocol::service_call_response(
            service,
            call,
            "json",
            v.to_string().as_bytes(),
        )],
        Err(e) => {
            let name = NAMES
                .get((service as usize).wrapping_sub(1))
                .copied()
                .unwrap_or("unknown service");
            let message = format!("{name}: {e}");
            vec![
                protocol::service_call_failure(service, call, &message),
                protocol::status(Level::Error, &message, None),
            ]
        }
    }
}

fn detail(e: &ApiError) -> String {
    let p = e.problem();
    format!("{} ({}): {}", p.title, p.status, p.detail)
}

async fn execute(
    ctx: &Context,
    service: u32,
    encoding: &str,
    payload: &[u8],
) -> Result<Value, String> {
    let name = NAMES
        .get((service as usize).wrapping_sub(1))
        .ok_or_else(|| format!("no service {service}"))?;
    if encoding != "json" {
        return Err(format!("requests are json, not {encoding}"));
    }
    let mut v: Value =
        serde_json::from_slice(payload).map_err(|e| format!("malformed request: {e}"))?;
    let o = v
        .as_object_mut()
        .ok_or("the request must be a JSON object")?;
    let id = o
        .remove("session")
        .and_then(|s| s.as_str().and_then(|s| Uuid::parse_str(s).ok()))
        .ok_or("the request needs `session`, a session id")?;
    o.insert("type".into(), json!(name));
    let session = ctx
        .registry
        .get_for(id, &ctx.caller.who)
        .ok()
        .filter(|s| ctx.scope.is_none_or(|x| x == s.id))
        .ok_or_else(|| format!("no session {id}"))?;
    let t = crate::http::stream::command::apply(&session, &ctx.caller, v)
        .await
        .map_err(|e| detail(&e))?;
    Ok(json!({"session": id, "t": t}))
}

/// Apply a reference published on `/sessions/{id}/reference`: a setpoint, direction or any
/// reference `PUT /v1/sessions/{id}/reference` takes.
pub async fn publish_reference(session: &Arc<Session>, payload: &[u8]) -> Result<(), String> {
    let spec: ReferenceSpec = serde_json::from_slice(payload)
        .map_err(|e| format!("{}: not a reference: {e}", session.id))?;
    crate::http::sessions::set_reference(session, Some(&spec))
        .await
        .map_err(|e| format!("{}: {}", session.id, detail(&e)))
}
