//! The one error shape of the API: RFC 9457 problem details, `application/problem+json`.
//!
//! Every problem type the API can answer with is a variant of [`ProblemType`], with its slug,
//! status and title in one place; the OpenAPI description and the README list them from here.

use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::control::ControlError;
use crate::geometry::GeometryError;
use crate::model::InertiaError;
use crate::plant::PlantError;
use crate::reference::ReferenceError;
use crate::session::{RequestError, SessionError};

macro_rules! problem_types {
    ($($(#[$doc:meta])* $variant:ident = ($slug:literal, $status:ident, $title:literal),)*) => {
        /// Every kind of problem the API reports. `type` in a problem body is `/problems/<slug>`.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum ProblemType {
            $($(#[$doc])* $variant,)*
        }

        impl ProblemType {
            /// All problem types, in documentation order.
            pub const ALL: &'static [ProblemType] = &[$(ProblemType::$variant,)*];

            /// The stable slug (`type` is `/problems/<slug>`).
            pub fn slug(self) -> &'static str {
                match self { $(ProblemType::$variant => $slug,)* }
            }

            /// The HTTP status it is answered with.
            pub fn status(self) -> StatusCode {
                match self { $(ProblemType::$variant => StatusCode::$status,)* }
            }

            /// A short summary of the problem type (the same for every occurrence).
            pub fn title(self) -> &'static str {
                match self { $(ProblemType::$variant => $title,)* }
            }
        }
    };
}

problem_types! {
    /// The body is not valid JSON.
    MalformedJson = ("malformed-json", BAD_REQUEST, "Malformed JSON"),
    /// A request that is malformed in another way (e.g. a websocket command frame).
    BadRequest = ("bad-request", BAD_REQUEST, "Bad request"),
    /// The query string does not parse.
    InvalidQuery = ("invalid-query", BAD_REQUEST, "Invalid query"),
    /// A path parameter does not parse.
    InvalidPath = ("invalid-path", BAD_REQUEST, "Invalid path parameter"),
    /// A websocket endpoint was called without an upgrade.
    WebsocketRequired = ("websocket-required", BAD_REQUEST, "Websocket upgrade required"),
    /// No token, or an unknown or revoked one (`WWW-Authenticate: Bearer`).
    Unauthorized = ("unauthorized", UNAUTHORIZED, "Unauthorized"),
    /// The token is valid but not an admin's (token management).
    Forbidden = ("forbidden", FORBIDDEN, "Forbidden"),
    /// No such resource (session id or route).
    NotFound = ("not-found", NOT_FOUND, "Not found"),
    /// The route exists, the method does not.
    MethodNotAllowed = ("method-not-allowed", METHOD_NOT_ALLOWED, "Method not allowed"),
    /// The session cap is reached.
    SessionCapacity = ("session-capacity", CONFLICT, "Session limit reached"),
    /// A tenant quota is used up (which one is in the detail); retry after `Retry-After`.
    QuotaExceeded = ("quota-exceeded", TOO_MANY_REQUESTS, "Quota exceeded"),
    /// The request conflicts with the session's current state (e.g. a feedback controller on a
    /// session without a reference, or a run `until` a time already past).
    SessionConflict = ("session-conflict", CONFLICT, "Conflicts with the session's state"),
    /// A recording's file was asked for before the recording was stopped.
    RecordingInProgress = ("recording-in-progress", CONFLICT, "Recording in progress"),
    /// The session is running and the operation needs it paused.
    SessionRunning = ("session-running", CONFLICT, "Session is running"),
    /// More request headers than the API takes.
    HeadersTooLarge = ("headers-too-large", REQUEST_HEADER_FIELDS_TOO_LARGE, "Request headers too large"),
    /// The request body did not arrive within the body-read timeout.
    RequestTimeout = ("request-timeout", REQUEST_TIMEOUT, "Request body too slow"),
    /// The body is larger than the limit.
    PayloadTooLarge = ("payload-too-large", PAYLOAD_TOO_LARGE, "Payload too large"),
    /// The body is not `application/json`.
    UnsupportedMediaType = ("unsupported-media-type", UNSUPPORTED_MEDIA_TYPE, "Unsupported media type"),
    /// The JSON has the wrong shape (wrong types, unknown or missing fields).
    InvalidBody = ("invalid-body", UNPROCESSABLE_ENTITY, "Invalid body"),
    /// Well-formed values that are out of range or inconsistent.
    InvalidParameters = ("invalid-parameters", UNPROCESSABLE_ENTITY, "Invalid parameters"),
    /// More work than one request may do.
    WorkLimit = ("work-limit", UNPROCESSABLE_ENTITY, "Work limit exceeded"),
    /// The simulation failed while stepping; the session is unchanged.
    SimulationFailed = ("simulation-failed", UNPROCESSABLE_ENTITY, "Simulation failed"),
    /// A geometric solve did not converge.
    GeometryNotConverged = ("geometry-not-converged", UNPROCESSABLE_ENTITY, "Geometry did not converge"),
    /// The inputs are valid but a result overflowed to a non-finite number.
    NonFiniteResult = ("non-finite-result", UNPROCESSABLE_ENTITY, "Non-finite result"),
    /// The store could not make a mutation durable (disk full, database unreachable); the
    /// session is unchanged and reads still work. Retry after `Retry-After` seconds.
    StorageUnavailable = ("storage-unavailable", SERVICE_UNAVAILABLE, "Storage unavailable"),
    /// Too many open connections, or heavy work found no slot of the admission gate in time;
    /// retry after `Retry-After`.
    Overloaded = ("overloaded", SERVICE_UNAVAILABLE, "Overloaded"),
    /// The server is stopping, or its store is unreachable (`GET /readyz`).
    NotReady = ("not-ready", SERVICE_UNAVAILABLE, "Not ready"),
    /// The operation was cancelled before it finished; the session is unchanged.
    Cancelled = ("cancelled", CONFLICT, "Cancelled"),
    /// A bug: never the client's fault.
    Internal = ("internal", INTERNAL_SERVER_ERROR, "Internal error"),
}

/// Problem details (RFC 9457). `type` is a stable identifier of the kind of problem.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(example = json!({"type": "/problems/not-found", "title": "Not found", "status": 404,
    "detail": "no session with id \"3f1c\""}))]
pub struct Problem {
    /// A URI reference naming the problem type, `/problems/<slug>` (the slugs are listed in
    /// the API description).
    #[serde(rename = "type")]
    pub kind: String,
    /// Short summary of the problem type.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong in this request.
    pub detail: String,
    /// The request's id (also in the `x-request-id` header and the access log).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

/// An API error: a problem type plus what went wrong.
#[derive(Debug, Clone)]
pub struct ApiError {
    kind: ProblemType,
    detail: String,
}

impl ApiError {
    /// A problem of type `kind`.
    pub fn new(kind: ProblemType, detail: impl Into<String>) -> Self {
        Self {
            kind,
            detail: detail.into(),
        }
    }
    /// 422 `invalid-parameters`.
    pub fn invalid(detail: impl Into<String>) -> Self {
        Self::new(ProblemType::InvalidParameters, detail)
    }
    /// 422 `invalid-parameters` naming the field a core error came from.
    pub fn field(field: &str, e: impl std::fmt::Display) -> Self {
        Self::invalid(format!("{field}: {e}"))
    }
    /// 404 `not-found`.
    pub fn not_found(detail: impl Into<String>) -> Self {
        Self::new(ProblemType::NotFound, detail)
    }
    /// 422 `non-finite-result`: a result that would not be a finite number.
    pub fn non_finite(what: &str) -> Self {
        Self::new(
            ProblemType::NonFiniteResult,
            format!(
                "{what} is not finite for these inputs (overflow); use inputs in the documented ranges"
            ),
        )
    }
    /// What went wrong.
    pub fn detail(&self) -> &str {
        &self.detail
    }
    /// The problem type.
    pub fn kind(&self) -> ProblemType {
        self.kind
    }
    /// The status code.
    pub fn status(&self) -> StatusCode {
        self.kind.status()
    }
    /// The problem body.
    pub fn problem(&self) -> Problem {
        Problem {
            kind: format!("/problems/{}", self.kind.slug()),
            title: self.kind.title().to_string(),
            status: self.kind.status().as_u16(),
            detail: capped(&self.detail),
            request_id: None,
        }
    }
}

/// Longest `detail`, bytes: a message quoting a huge input is cut (at a character boundary).
pub const MAX_DETAIL_BYTES: usize = 4096;

fn capped(detail: &str) -> String {
    if detail.len() <= MAX_DETAIL_BYTES {
        return detail.to_string();
    }
    let mut end = MAX_DETAIL_BYTES;
    while !detail.is_char_boundary(end) {
        end -= 1;
    }
    format!("{} ... ({} bytes in all)", &detail[..end], detail.len())
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if self.status().is_server_error() {
            tracing::error!(status = %self.status(), detail = %self.detail, "server error");
        }
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut r = (
            self.status(),
            [(header::CONTENT_TYPE, "application/problem+json")],
            body,
        )
            .into_response();
        if matches!(
            self.status(),
            StatusCode::SERVICE_UNAVAILABLE | StatusCode::TOO_MANY_REQUESTS
        ) {
            r.headers_mut()
                .insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
        }
        r
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        Self::new(ProblemType::InvalidQuery, r.body_text())
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        Self::new(ProblemType::InvalidPath, r.body_text())
    }
}

impl From<InertiaError> for ApiError {
    fn from(e: InertiaError) -> Self {
        Self::field("inertia", e)
    }
}

impl From<ControlError> for ApiError {
    fn from(e: ControlError) -> Self {
        Self::field("controller", e)
    }
}

impl From<ReferenceError> for ApiError {
    fn from(e: ReferenceError) -> Self {
        Self::field("reference", e)
    }
}

impl From<PlantError> for ApiError {
    fn from(e: PlantError) -> Self {
        Self::field("plant", e)
    }
}

impl From<GeometryError> for ApiError {
    fn from(e: GeometryError) -> Self {
        match e {
            GeometryError::NotConverged { .. } => {
                Self::new(ProblemType::GeometryNotConverged, e.to_string())
            }
            _ => Self::invalid(e.to_string()),
        }
    }
}

impl From<tokio::task::JoinError> for ApiError {
    fn from(e: tokio::task::JoinError) -> Self {
        Self::new(ProblemType::Internal, format!("worker task failed: {e}"))
    }
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> Self {
        let detail = e.to_string();
        let kind = match &e {
            SessionError::NotFound(_) => ProblemType::NotFound,
            SessionError::Capacity { .. } => ProblemType::SessionCapacity,
            SessionError::TooMuchWork(_) => ProblemType::WorkLimit,
            SessionError::Sim(_) | SessionError::Overflow { .. } => ProblemType::SimulationFailed,
            SessionError::Conflict(_) | SessionError::Invalid(RequestError::Until { .. }) => {
                ProblemType::SessionConflict
            }
            SessionError::Setup(_) | SessionError::Invalid(_) => ProblemType::InvalidParameters,
            SessionError::Worker(_) => ProblemType::Internal,
            SessionError::Running => ProblemType::SessionRunning,
            SessionError::Busy(_) => ProblemType::SessionConflict,
            SessionError::Storage(_) => ProblemType::StorageUnavailable,
            SessionError::Quota(_) => ProblemType::QuotaExceeded,
            SessionError::Cancelled(crate::session::Cancel::Asked) => ProblemType::Cancelled,
            SessionError::Cancelled(crate::session::Cancel::Deleted) => ProblemType::NotFound,
            SessionError::Cancelled(crate::session::Cancel::Stopping) => ProblemType::NotReady,
        };
        Self::new(kind, detail)
    }
}
