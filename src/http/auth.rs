//! Authentication at the edge: every `/v1` request carries `Authorization: Bearer <token>` (or,
//! for a websocket stream, which browsers cannot give headers, a single-use `ticket` from
//! `POST /v1/stream-tickets` in its query), and is answered 401 otherwise. The handler then
//! acts for the token's [`Principal`]: its tenant's sessions only, or every session for an
//! admin. With authentication off every request is the default tenant's admin.

use axum::extract::Request;
use axum::response::{IntoResponse, Response};

use super::state::AppState;
use super::wire::{ApiError, ProblemType};
use crate::auth::Principal;

fn unauthorized(detail: &str) -> Response {
    let mut r = ApiError::new(ProblemType::Unauthorized, detail).into_response();
    r.headers_mut().insert(
        axum::http::header::WWW_AUTHENTICATE,
        axum::http::HeaderValue::from_static("Bearer realm=\"gimbald\""),
    );
    r
}

/// The `ticket` query parameter of a stream upgrade, if any.
fn ticket_of(req: &Request) -> Option<String> {
    let path = req.uri().path();
    let stream = path.starts_with("/v1/sessions/") && path.ends_with("/stream");
    if !(stream || path == "/v1/foxglove") {
        return None;
    }
    req.uri().query()?.split('&').find_map(|kv| {
        kv.strip_prefix("ticket=")
            .filter(|v| v.len() <= 64)
            .map(str::to_string)
    })
}

/// Authenticate a `/v1` request and attach its [`Principal`], before it runs (all of this is
/// synchronous: the keyring is in memory). `Err` is the answer to give instead (401, or 429 when
/// the tenant's request rate is used up). Either way, also the tenant it acted for, if any, for
/// the access log.
pub fn authenticate(
    state: &AppState,
    req: &mut Request,
) -> (Result<(), Response>, Option<std::sync::Arc<str>>) {
    if !req.uri().path().starts_with("/v1/") {
        return (Ok(()), None);
    }
    let auth = &state.auth;
    let who = if !auth.enabled {
        Some(Principal::anonymous())
    } else if let Some(h) = req.headers().get(axum::http::header::AUTHORIZATION) {
        let Some(secret) = h.to_str().ok().and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        }) else {
            return (
                Err(unauthorized(
                    "the Authorization header must be `Bearer <token>`",
                )),
                None,
            );
        };
        match auth.keyring.lookup(secret.trim()) {
            Some(p) => Some(p),
            None => return (Err(unauthorized("unknown or revoked token")), None),
        }
    } else if let Some(t) = ticket_of(req) {
        match auth.redeem(&t) {
            Some(p) => Some(p),
            None => {
                return (
                    Err(unauthorized("unknown, used or expired stream ticket")),
                    None,
                );
            }
        }
    } else {
        None
    };
    let Some(p) = who else {
        return (
            Err(unauthorized(
                "authentication required: send `Authorization: Bearer <token>` (a stream may use \
                 `?ticket=` from POST /v1/stream-tickets instead)",
            )),
            None,
        );
    };
    let tenant = Some(p.tenant.clone());
    if let Err(wait) = state.limits.admit(&p) {
        super::gate::rejected("rate");
        let mut r = ApiError::new(
            ProblemType::QuotaExceeded,
            "request rate: this tenant's requests per second are used up",
        )
        .into_response();
        let secs = wait.ceil().max(1.0) as u64;
        if let Ok(v) = axum::http::HeaderValue::from_str(&secs.to_string()) {
            r.headers_mut().insert(axum::http::header::RETRY_AFTER, v);
        }
        return (Err(r), tenant);
    }
    req.extensions_mut().insert(p);
    (Ok(()), tenant)
}
