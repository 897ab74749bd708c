//! The contract enforced: every JSON request body is validated against the schema the OpenAPI
//! document publishes for its operation (the finished document of [`super::openapi`], with its ranges,
//! closed objects and cross-field rules) before it is parsed, so a body the document calls
//! invalid is refused with 422 `invalid-body` naming the first violation, and parsing only
//! ever sees bodies the document calls valid.

use std::collections::HashMap;
use std::sync::{Arc, LazyLock, OnceLock, RwLock};

use jsonschema::error::ValidationErrorKind;
use jsonschema::{ValidationError, Validator};
use serde_json::{Value, json};
use utoipa::PartialSchema;

use super::wire::{ApiError, ProblemType};

/// The finished document, installed once by [`install`] when the application is built (the
/// document is generated from the handlers, which use this module: it is handed in rather
/// than imported).
static DOC: OnceLock<Value> = OnceLock::new();

/// Install the document the bodies are checked against (the first call wins).
pub fn install(doc: impl FnOnce() -> Value) {
    DOC.get_or_init(doc);
}

/// An operation: its method (lowercase) and route template.
type Operation = (String, String);

/// One compiled validator per operation.
static VALIDATORS: LazyLock<RwLock<HashMap<Operation, Arc<Validator>>>> =
    LazyLock::new(Default::default);

/// The request-body schema the document gives the operation, or the body type's own schema
/// for a route the document does not list.
fn body_schema<T: PartialSchema>(method: &str, route: &str) -> Value {
    let published =
        &doc()["paths"][route][method]["requestBody"]["content"]["application/json"]["schema"];
    if published.is_object() {
        published.clone()
    } else {
        serde_json::to_value(T::schema()).expect("a schema serializes")
    }
}

fn doc() -> &'static Value {
    static EMPTY: Value = Value::Null;
    DOC.get().unwrap_or(&EMPTY)
}

fn validator<T: PartialSchema>(method: &str, route: &str) -> Arc<Validator> {
    let key = (method.to_string(), route.to_string());
    if let Some(v) = VALIDATORS
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .get(&key)
    {
        return v.clone();
    }
    let schema = body_schema::<T>(method, route);
    let root = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "components": doc()["components"],
        "allOf": [schema],
    });
    let compiled = Arc::new(
        jsonschema::options()
            .with_draft(jsonschema::Draft::Draft202012)
            .build(&root)
            .expect("the published schemas compile"),
    );
    VALIDATORS
        .write()
        .unwrap_or_else(|e| e.into_inner())
        .insert(key, compiled.clone());
    compiled
}

/// A 422 unless `body` is valid under the published schema of `T`: `invalid-parameters` for a
/// value out of its range or a broken cross-field rule, `invalid-body` for a wrong shape
/// (types, unknown or missing fields, unknown variants).
pub fn check<T: PartialSchema>(method: &str, route: &str, body: &Value) -> Result<(), ApiError> {
    let Err(e) = validator::<T>(method, route).validate(body) else {
        return Ok(());
    };
    let e = deepest(&e);
    let at = e.instance_path().to_string();
    let at = if at.is_empty() {
        "the body".to_string()
    } else {
        at
    };
    let kind = if is_range(e) {
        ProblemType::InvalidParameters
    } else {
        ProblemType::InvalidBody
    };
    Err(ApiError::new(
        kind,
        format!("{at}: {e} (see the OpenAPI schema of this request)"),
    ))
}

/// The error that explains a failed union best: within the variant whose `type` tag matched
/// (or else the one with the fewest errors), recursively.
fn deepest<'a>(e: &'a ValidationError<'a>) -> &'a ValidationError<'a> {
    let (ValidationErrorKind::OneOfNotValid { context } | ValidationErrorKind::AnyOf { context }) =
        e.kind()
    else {
        return e;
    };
    let tag_mismatch = |x: &ValidationError| {
        x.instance_path().to_string().ends_with("/type")
            && matches!(
                x.kind(),
                ValidationErrorKind::Enum { .. } | ValidationErrorKind::Constant { .. }
            )
    };
    let best = context
        .iter()
        .filter(|errs| !errs.iter().any(tag_mismatch))
        .min_by_key(|errs| errs.len())
        .or_else(|| context.iter().min_by_key(|errs| errs.len()));
    match best.and_then(|errs| errs.first()) {
        Some(inner) => deepest(inner),
        None => e,
    }
}

/// A value outside its range, or a cross-field rule (`then`/`not` of a rule) broken.
fn is_range(e: &ValidationError) -> bool {
    let path = e.schema_path().to_string();
    path.contains("/then/")
        || path.contains("/not")
        || matches!(
            e.kind(),
            ValidationErrorKind::Minimum { .. }
                | ValidationErrorKind::Maximum { .. }
                | ValidationErrorKind::ExclusiveMinimum { .. }
                | ValidationErrorKind::ExclusiveMaximum { .. }
                | ValidationErrorKind::MinItems { .. }
                | ValidationErrorKind::MaxItems { .. }
                | ValidationErrorKind::MinLength { .. }
                | ValidationErrorKind::MaxLength { .. }
        )
}
