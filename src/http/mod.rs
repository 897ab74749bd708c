//! The HTTP layer: axum router, wire types, the problem-details error format, OpenAPI.
//!
//! Thin by design: handlers parse requests into validated core types, call the session layer,
//! and render. The OpenAPI 3.1 document is generated from the handlers' annotations
//! ([`openapi`]); `api/openapi.json` is that document, checked by a test.

pub mod analysis;
pub mod contract;
pub mod extract;
pub mod geometry;
pub mod openapi;
pub mod restore;
pub mod sessions;
pub mod state;
pub mod stream;
pub mod web;
pub mod wire;

use std::sync::Arc;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use tower_http::cors::CorsLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

use crate::session::Registry;
pub use state::AppState;
pub use wire::{ApiError, Problem, ProblemType};

/// Largest accepted request body, bytes.
pub const MAX_BODY_BYTES: usize = 2 * 1024 * 1024;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "gimbald",
        description = "Simulation, control and exact geometry of the double-gimbal mechanism \
                       (Osborne, Hicks, Fuentes, IEEE Control Systems Magazine 2008). Angles in radians, SI units; \
                       the theory is in docs/theory.md of the repository. \
                       Every error is an RFC 9457 problem (application/problem+json).",
        license(name = "MIT OR Apache-2.0")
    ),
    components(schemas(wire::session::TrajectoryFormat, stream::StreamFormat)),
    tags((name = "sessions", description = "Simulation sessions"), (name = "streams", description = "Websocket state streams"), (name = "geometry", description = "Exact geometry of the double-gimbal torus"), (name = "analysis", description = "Equilibria of control potentials"), (name = "meta", description = "Service"))
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(sessions::healthz))
        .routes(routes!(sessions::create_session, sessions::list_sessions))
        .routes(routes!(sessions::get_session, sessions::delete_session))
        .routes(routes!(sessions::step_session))
        .routes(routes!(sessions::run_session))
        .routes(routes!(sessions::pause_session))
        .routes(routes!(stream::stream_session))
        .routes(routes!(sessions::put_controller))
        .routes(routes!(sessions::put_reference))
        .routes(routes!(analysis::equilibria))
        .routes(routes!(geometry::distance))
        .routes(routes!(geometry::log))
        .routes(routes!(geometry::geodesic))
        .routes(routes!(geometry::parallel_transport))
        .routes(routes!(geometry::cut_locus))
        .routes(routes!(geometry::injectivity_radius))
        .routes(routes!(geometry::curvature))
        .routes(routes!(sessions::get_state))
        .routes(routes!(sessions::get_trajectory))
}

/// The OpenAPI document generated from the code.
pub fn openapi() -> utoipa::openapi::OpenApi {
    let (_, mut api) = api_router().split_for_parts();
    api.info.version = env!("CARGO_PKG_VERSION").to_string();
    if let Some(d) = api.info.description.as_mut() {
        d.push_str(&sessions::problem_table());
    }
    api
}

/// The finished OpenAPI document ([`openapi::finish`] of the generated one).
pub fn openapi_value() -> serde_json::Value {
    openapi::finish(serde_json::to_value(openapi()).expect("the OpenAPI document serializes"))
}

/// The OpenAPI document as committed in `api/openapi.json` (pretty JSON, trailing newline).
pub fn openapi_json() -> String {
    let mut s = serde_json::to_string_pretty(&openapi_value()).expect("JSON serializes");
    s.push('\n');
    s
}

async fn not_found() -> ApiError {
    ApiError::not_found("no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(
        ProblemType::MethodNotAllowed,
        "method not allowed on this route",
    )
}

/// The application router (kept apart from serving, so tests can drive it directly).
pub fn app(registry: Arc<Registry>) -> Router {
    contract::install(openapi_value);
    let (router, _) = api_router().split_for_parts();
    router
        .merge(web::router(openapi_json()))
        .with_state(AppState { registry })
        .merge(swagger_ui())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(CorsLayer::permissive())
        .layer(TraceLayer::new_for_http())
}

/// Swagger UI at `/docs/`, loading the spec by a relative URL (`../openapi.json`) so it also
/// works behind a reverse proxy that adds a path prefix; the spec itself at `/openapi.json`.
fn swagger_ui() -> Router {
    let spec = openapi_json();
    Router::new()
        .merge(SwaggerUi::new("/docs").config(utoipa_swagger_ui::Config::from("../openapi.json")))
        .route(
            "/openapi.json",
            axum::routing::get(move || {
                let spec = spec.clone();
                async move {
                    (
                        [(axum::http::header::CONTENT_TYPE, "application/json")],
                        spec,
                    )
                }
            }),
        )
}
