//! Tokens over the API: stream tickets for any caller, and token management for admins (the
//! same operations as the `gimbald token` commands).

use axum::Extension;
use axum::extract::State as AxState;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::credentials::TICKET_TTL;
use super::extract::{ApiJson, ApiPath};
use super::state::AppState;
use super::wire::{ApiError, Problem, ProblemType};
use crate::auth::{Principal, TokenRecord, new_token, valid_tenant};

/// A single-use ticket for one websocket stream.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StreamTicket {
    /// Pass it as `?ticket=` on `GET /v1/sessions/{id}/stream` or `GET /v1/foxglove`; it works
    /// once.
    pub ticket: String,
    /// Seconds it stays valid.
    pub expires_in: u64,
}

/// Get a stream ticket.
///
/// Browsers cannot send an `Authorization` header on a websocket: they ask for a ticket with
/// their token here, then open the stream with `?ticket=`. A ticket acts for the same tenant,
/// works once and expires after 30 s, so no long-lived secret ends up in a URL.
#[utoipa::path(post, path = "/v1/stream-tickets", tag = "sessions",
    responses((status = 201, description = "A ticket", body = StreamTicket)))]
pub async fn stream_ticket(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
) -> (StatusCode, ApiJson<StreamTicket>) {
    (
        StatusCode::CREATED,
        ApiJson(StreamTicket {
            ticket: state.auth.issue_ticket(who),
            expires_in: TICKET_TTL.as_secs(),
        }),
    )
}

/// Body of `POST /v1/tokens`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"tenant": "lab-a"}))]
pub struct CreateToken {
    /// Tenant the token acts for: 1 to 63 characters of a-z, 0-9, '-', '_'.
    #[schema(min_length = 1, max_length = 63, pattern = "^[a-z0-9][a-z0-9_-]*$")]
    pub tenant: String,
    /// An admin token sees and acts on every tenant's sessions and manages tokens.
    #[serde(default)]
    pub admin: bool,
}

/// A token as listed (never its secret).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TokenView {
    /// Public id (the first 8 hex digits of the secret), for revoking.
    pub id: String,
    /// Tenant.
    pub tenant: String,
    /// Admin token.
    pub admin: bool,
    /// Creation time, ms since the Unix epoch.
    pub created: i64,
    /// Revocation time, ms since the Unix epoch (absent: live).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub revoked: Option<i64>,
}

impl From<&TokenRecord> for TokenView {
    fn from(r: &TokenRecord) -> Self {
        Self {
            id: r.id.clone(),
            tenant: r.tenant.clone(),
            admin: r.admin,
            created: r.created,
            revoked: r.revoked,
        }
    }
}

/// A new token: the secret, shown this once.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NewToken {
    /// `Authorization: Bearer <token>`. Not stored (only its hash is): keep it.
    pub token: String,
    /// Its record.
    #[serde(flatten)]
    pub view: TokenView,
}

/// `GET /v1/tokens`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TokenList {
    /// Every token, revoked ones included, oldest first.
    pub tokens: Vec<TokenView>,
}

fn admin_only(who: &Principal) -> Result<(), ApiError> {
    if who.admin {
        Ok(())
    } else {
        Err(ApiError::new(
            ProblemType::Forbidden,
            "managing tokens takes an admin token",
        ))
    }
}

fn no_store() -> ApiError {
    ApiError::new(
        ProblemType::Forbidden,
        "this server keeps no tokens (authentication off)",
    )
}

/// Create a token (admin).
///
/// Returns the secret once; only its hash is kept.
#[utoipa::path(post, path = "/v1/tokens", tag = "meta", request_body = CreateToken,
    responses(
        (status = 201, description = "Created", body = NewToken),
        (status = 403, description = "Not an admin token", body = Problem, content_type = "application/problem+json"),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid tenant", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not keep it", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_token(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(body): ApiJson<CreateToken>,
) -> Result<(StatusCode, ApiJson<NewToken>), ApiError> {
    admin_only(&who)?;
    if !state.auth.enabled {
        return Err(no_store());
    }
    valid_tenant(&body.tenant).map_err(ApiError::invalid)?;
    let (secret, record) = new_token(&body.tenant, body.admin, crate::store::schema::now_ms());
    state
        .auth
        .add(record.clone())
        .await
        .map_err(crate::session::SessionError::from)?;
    Ok((
        StatusCode::CREATED,
        ApiJson(NewToken {
            token: secret,
            view: TokenView::from(&record),
        }),
    ))
}

/// List tokens (admin).
///
/// Every token with its id, tenant, admin flag and revocation time; never the secrets.
#[utoipa::path(get, path = "/v1/tokens", tag = "meta",
    responses(
        (status = 200, description = "Tokens", body = TokenList),
        (status = 403, description = "Not an admin token", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store cannot be read", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_tokens(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
) -> Result<ApiJson<TokenList>, ApiError> {
    admin_only(&who)?;
    let records = state
        .auth
        .all()
        .await
        .map_err(crate::session::SessionError::from)?;
    Ok(ApiJson(TokenList {
        tokens: records.iter().map(TokenView::from).collect(),
    }))
}

/// Revoke a token (admin).
///
/// Takes effect at once on this server (and within 2 s on a server sharing the store).
#[utoipa::path(delete, path = "/v1/tokens/{token_id}", tag = "meta",
    params(("token_id" = String, Path, description = "Token id (8 hex digits)")),
    responses(
        (status = 204, description = "Revoked"),
        (status = 403, description = "Not an admin token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No live token with that id", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The store could not record it", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn revoke_token(
    AxState(state): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiPath(token_id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    admin_only(&who)?;
    if !state.auth.enabled {
        return Err(no_store());
    }
    let revoked = state
        .auth
        .revoke(&token_id)
        .await
        .map_err(crate::session::SessionError::from)?;
    if !revoked {
        return Err(ApiError::not_found(format!(
            "no live token with id {token_id:?}"
        )));
    }
    Ok(StatusCode::NO_CONTENT)
}
