//! Commands a client sends on a stream (JSON text frames), executed against the session with
//! the same parsing and errors as the REST endpoints; each gets an `ack` or an `error` frame.

use std::sync::Arc;

use axum::extract::ws::{Message, Utf8Bytes};
use serde::Deserialize;
use serde_json::Value;

use crate::http::sessions::{set_controller, set_reference};
use crate::http::wire::rate::RateSpec;
use crate::http::wire::{ApiError, ControllerSpec, ProblemType, ReferenceSpec};
use crate::session::{Session, StepAmount};

/// A command a client sends on the stream.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum Command {
    SetReference {
        reference: Option<ReferenceSpec>,
    },
    SetController {
        controller: ControllerSpec,
    },
    Run {
        #[serde(default = "one")]
        rate: RateSpec,
        #[serde(default)]
        until: Option<f64>,
    },
    Pause,
    Step {
        #[serde(default)]
        duration: Option<f64>,
        #[serde(default)]
        steps: Option<u64>,
    },
}

fn one() -> RateSpec {
    RateSpec::Factor(1.0)
}

/// Largest command `id` (its JSON text), bytes.
pub const MAX_ID_BYTES: usize = 256;

/// The error frame of a failed command.
pub fn error_frame(id: &Value, e: &ApiError) -> Message {
    let p = e.problem();
    let v = serde_json::json!({
        "type": "error",
        "id": id,
        "title": p.title,
        "status": p.status,
        "detail": p.detail,
        "problem": p,
    });
    Message::Text(Utf8Bytes::from(v.to_string()))
}

/// Execute one command frame and answer it.
/// Who sends commands on a stream, and what limits them.
#[derive(Debug, Clone)]
pub struct Caller {
    /// The sessions (for the running quota).
    pub registry: Arc<crate::session::Registry>,
    /// Quotas.
    pub limits: Arc<crate::http::quota::Limits>,
    /// The stream's principal.
    pub who: crate::auth::Principal,
    /// The admission gate (heavy steps pass it, as over REST).
    pub gate: Arc<crate::http::gate::Gate>,
    /// Run admission (new runs are refused while the runners are saturated).
    pub admission: Arc<crate::http::admission::RunAdmission>,
}

pub async fn execute(session: &Arc<Session>, caller: &Caller, text: &str) -> Message {
    let mut v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            return error_frame(
                &Value::Null,
                &ApiError::new(ProblemType::BadRequest, format!("malformed command: {e}")),
            );
        }
    };
    let id = v
        .as_object_mut()
        .and_then(|o| o.remove("id"))
        .unwrap_or(Value::Null);
    if id.to_string().len() > MAX_ID_BYTES {
        return error_frame(
            &Value::Null,
            &ApiError::invalid(format!(
                "a command id is echoed back: at most {MAX_ID_BYTES} bytes of JSON"
            )),
        );
    }
    match apply(session, caller, v).await {
        Ok(t) => Message::Text(Utf8Bytes::from(
            serde_json::json!({"type": "ack", "id": id, "t": t}).to_string(),
        )),
        Err(e) => error_frame(&id, &e),
    }
}

/// Execute a command given as a JSON object with its `type` (and no `id`), with the same
/// parsing and errors as the REST endpoints; the simulated time after it.
pub async fn apply(session: &Arc<Session>, caller: &Caller, v: Value) -> Result<f64, ApiError> {
    let cmd: Command = serde_json::from_value(v)
        .map_err(|e| ApiError::invalid(format!("invalid command: {e}")))?;
    match cmd {
        Command::SetReference { reference } => set_reference(session, reference.as_ref()).await?,
        Command::SetController { controller } => set_controller(session, &controller).await?,
        Command::Run { rate, until } => {
            crate::http::sessions::check_running_quota(
                &caller.registry,
                &caller.limits,
                &caller.who,
                session,
            )?;
            caller.admission.admit(session)?;
            session.run(rate.into(), until).await?
        }
        Command::Pause => session.pause().await?,
        Command::Step { duration, steps } => {
            let amount = match (duration, steps) {
                (Some(d), None) => StepAmount::Duration(d),
                (None, Some(n)) => StepAmount::Steps(n),
                _ => {
                    return Err(ApiError::invalid(
                        "give exactly one of `duration` or `steps`",
                    ));
                }
            };
            let _permit =
                if session.intervals(amount)? > crate::http::operations::HEAVY_STEP_INTERVALS {
                    let quota = caller.limits.of(&caller.who).map(|q| q.heavy_jobs);
                    Some(caller.gate.enter(&caller.who.tenant, quota).await?)
                } else {
                    None
                };
            session.step(amount).await?;
        }
    }
    Ok(session.time_dt().0)
}
