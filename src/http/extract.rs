//! Extractors whose rejections use the API's problem format.

use axum::body::Bytes;
use axum::extract::{FromRequest, MatchedPath, Request};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::de::DeserializeOwned;
use utoipa::PartialSchema;

use super::contract;
use super::wire::{ApiError, ProblemType};

/// How long a handler waits for a request's body: the server's edge setting, taken from the
/// router's state (`FromRef`), so nothing is attached to each request.
#[derive(Debug, Clone, Copy)]
pub struct BodyReadTimeout(pub std::time::Duration);

impl axum::extract::FromRef<super::state::AppState> for BodyReadTimeout {
    fn from_ref(state: &super::state::AppState) -> Self {
        Self(state.body_read_timeout)
    }
}

/// A JSON body, validated against its published schema ([`contract`]) and then parsed:
/// 415 without a JSON content type, 413 over the body limit, 408 `request-timeout` for a body
/// that does not arrive in time, 400 for malformed JSON, 422 `invalid-body` for a body the
/// schema refuses. As a response: JSON.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiJson<T>(pub T);

impl<T: serde::Serialize> IntoResponse for ApiJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

fn is_json(headers: &axum::http::HeaderMap) -> bool {
    let Some(ct) = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
    else {
        return false;
    };
    let essence = ct
        .split(';')
        .next()
        .unwrap_or_default()
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

impl<T, S> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned + PartialSchema,
    S: Send + Sync,
    BodyReadTimeout: axum::extract::FromRef<S>,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let method = req.method().as_str().to_ascii_lowercase();
        let route = req
            .extensions()
            .get::<MatchedPath>()
            .map(|p| p.as_str().to_string())
            .unwrap_or_default();
        if !is_json(req.headers()) {
            return Err(ApiError::new(
                ProblemType::UnsupportedMediaType,
                "Expected request with `Content-Type: application/json`",
            ));
        }
        let wait = <BodyReadTimeout as axum::extract::FromRef<S>>::from_ref(state).0;
        let read = tokio::time::timeout(wait, Bytes::from_request(req, state))
            .await
            .map_err(|_| {
                ApiError::new(
                    ProblemType::RequestTimeout,
                    format!(
                        "the request body did not arrive within {:.1} s",
                        wait.as_secs_f64()
                    ),
                )
            })?;
        let bytes = read.map_err(|r| {
            let kind = if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ProblemType::PayloadTooLarge
            } else {
                ProblemType::BadRequest
            };
            ApiError::new(kind, r.body_text())
        })?;
        let value: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| {
            ApiError::new(ProblemType::MalformedJson, format!("malformed JSON: {e}"))
        })?;
        contract::check::<T>(&method, &route, &value)?;
        let parsed = serde_json::from_value(value).map_err(|e| {
            ApiError::new(
                ProblemType::InvalidBody,
                format!("Failed to deserialize the JSON body into the target type: {e}"),
            )
        })?;
        Ok(ApiJson(parsed))
    }
}

/// `axum::extract::Query` with problem-format rejections.
#[derive(Debug, Clone, Copy, Default, axum::extract::FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
pub struct ApiQuery<T>(pub T);

/// `axum::extract::Path` with problem-format rejections.
#[derive(Debug, Clone, Copy, Default, axum::extract::FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
pub struct ApiPath<T>(pub T);
