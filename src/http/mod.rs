//! The HTTP layer: axum router, wire types, the problem-details error format, OpenAPI.
//!
//! Thin by design: handlers parse requests into validated core types, call the session layer,
//! and render. The OpenAPI 3.1 document is generated from the handlers' annotations
//! ([`openapi`]); `api/openapi.json` is that document, checked by a test.

pub mod access_log;
pub mod admission;
pub mod analysis;
pub mod auth;
pub mod contract;
pub mod credentials;
pub mod download;
pub mod extract;
pub mod foxglove;
pub mod gate;
pub mod geometry;
pub mod jobs;
pub mod metrics;
pub mod openapi;
pub mod operations;
pub mod quota;
pub mod recorder;
pub mod recordings;
pub mod restore;
pub mod sessions;
pub mod state;
pub mod stream;
pub mod sweep_jobs;
pub mod sweeps;
pub mod tokens;
pub mod web;
pub mod wire;

use access_log::X_REQUEST_ID;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use tower_http::cors::{AllowOrigin, CorsLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

pub use state::AppState;
pub use wire::{ApiError, Problem, ProblemType};

/// Most request headers the API takes (one more is 431 `headers-too-large`).
pub const MAX_HEADERS: usize = 100;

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
    components(schemas(wire::session::TrajectoryFormat, stream::StreamFormat, wire::sweep::ResultsFormat)),
    tags((name = "sessions", description = "Simulation sessions"), (name = "streams", description = "Websocket state streams"), (name = "geometry", description = "Exact geometry of the double-gimbal torus"), (name = "analysis", description = "Equilibria of control potentials"), (name = "sweeps", description = "Parameter sweeps over many runs"), (name = "meta", description = "Service"))
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(sessions::healthz))
        .routes(routes!(sessions::create_session, sessions::list_sessions))
        .routes(routes!(sessions::get_session, sessions::delete_session))
        .routes(routes!(sessions::step_session))
        .routes(routes!(
            operations::get_operation,
            operations::cancel_operation
        ))
        .routes(routes!(sessions::run_session))
        .routes(routes!(sessions::pause_session))
        .routes(routes!(stream::stream_session))
        .routes(routes!(foxglove::foxglove))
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
        .routes(routes!(
            recordings::start_recording,
            recordings::list_recordings
        ))
        .routes(routes!(
            recordings::get_recording,
            recordings::delete_recording
        ))
        .routes(routes!(recordings::stop_recording))
        .routes(routes!(recordings::recording_file))
        .routes(routes!(sweeps::create_sweep, sweeps::list_sweeps))
        .routes(routes!(sweeps::get_sweep, sweeps::delete_sweep))
        .routes(routes!(sweeps::cancel_sweep))
        .routes(routes!(sweeps::sweep_results))
        .routes(routes!(sweeps::sweep_map))
        .routes(routes!(tokens::stream_ticket))
        .routes(routes!(tokens::create_token, tokens::list_tokens))
        .routes(routes!(tokens::revoke_token))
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
///
/// Layers that need the matched route (metrics and the access log, authentication) wrap each
/// route; those that do not (request ids, the header cap, CORS) wrap the router once. Axum
/// clones a route's whole stack for every request, so what is layered per route is kept cheap
/// to clone (the state is a handful of `Arc`s).
pub fn app(state: AppState) -> Router {
    contract::install(openapi_value);
    let (router, _) = api_router().split_for_parts();
    let cors = cors(&state.cors_origins);
    let ready = readyz_route(state.clone());
    metrics::handle();
    let scrape = Router::new()
        .route("/metrics", axum::routing::get(metrics::scrape))
        .with_state(state.clone());
    let routes = router
        .merge(web::router(openapi_json()))
        .with_state(state.clone())
        .merge(ready)
        .merge(scrape)
        .merge(swagger_ui())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        // One layer (one boxed level per route, cloned per request): metrics and the access
        // log around authentication.
        .layer(
            tower::ServiceBuilder::new()
                .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
                .layer(metrics::ObserveLayer(state)),
        );
    let outer = tower::ServiceBuilder::new()
        .layer(EdgeLayer)
        .option_layer(cors);
    Router::new().fallback_service(outer.service(routes))
}

/// Same-origin by default (no CORS layer at all: gimbald's own pages need none); the listed
/// origins may call the API from a browser, with a token.
fn cors(origins: &[String]) -> Option<CorsLayer> {
    if origins.is_empty() {
        return None;
    }
    let list: Vec<axum::http::HeaderValue> =
        origins.iter().filter_map(|o| o.parse().ok()).collect();
    Some(
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(list))
            .allow_methods([
                axum::http::Method::GET,
                axum::http::Method::POST,
                axum::http::Method::PUT,
                axum::http::Method::DELETE,
            ])
            .allow_headers([
                axum::http::header::AUTHORIZATION,
                axum::http::header::CONTENT_TYPE,
            ])
            .expose_headers([X_REQUEST_ID]),
    )
}

/// The checks every request passes before routing: its request id (`x-request-id`: the
/// client's own, else a new UUID), put on the request (for the access line) and on its answer;
/// more than [`MAX_HEADERS`] headers is 431 `headers-too-large` (the HTTP layer takes one more,
/// so this answer, not a bare 431, is what a client sees); and every problem body gets the
/// request's id, so a user's report names its log line.
///
/// Written out as a service (not `axum::middleware::from_fn`, which clones and boxes the inner
/// service and boxes its future per request): a request that passes is handed on in `call`, and
/// only a problem answer, whose body is rewritten, takes a boxed future.
#[derive(Clone)]
struct EdgeLayer;

impl<S> tower::Layer<S> for EdgeLayer {
    type Service = Edge<S>;

    fn layer(&self, inner: S) -> Edge<S> {
        Edge(inner)
    }
}

/// The service of [`EdgeLayer`].
#[derive(Clone)]
struct Edge<S>(S);

impl<S> tower::Service<axum::extract::Request> for Edge<S>
where
    S: tower::Service<
            axum::extract::Request,
            Response = axum::response::Response,
            Error = std::convert::Infallible,
        >,
{
    type Response = axum::response::Response;
    type Error = std::convert::Infallible;
    type Future = EdgeFuture<S::Future>;

    fn poll_ready(
        &mut self,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), Self::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, mut req: axum::extract::Request) -> Self::Future {
        use axum::response::IntoResponse;
        // Kept as the header value (shared bytes); made a string only for a problem.
        let id = match req.headers().get(X_REQUEST_ID) {
            Some(id) => id.clone(),
            None => {
                let id = new_request_id();
                req.headers_mut().insert(X_REQUEST_ID, id.clone());
                id
            }
        };
        if req.headers().len() > MAX_HEADERS {
            let resp = ApiError::new(
                ProblemType::HeadersTooLarge,
                format!("at most {MAX_HEADERS} request headers"),
            )
            .into_response();
            return EdgeFuture::answered(resp, id);
        }
        EdgeFuture::Inner {
            inner: self.0.call(req),
            id: Some(id),
        }
    }
}

pin_project_lite::pin_project! {
    /// The future of [`Edge`]: the inner service's, then, for a problem answer, the rewrite of
    /// its body with the request id.
    #[project = EdgeProj]
    enum EdgeFuture<F> {
        Inner { #[pin] inner: F, id: Option<axum::http::HeaderValue> },
        Rewrite { fut: futures_util::future::BoxFuture<'static, axum::response::Response> },
        Done { resp: Option<axum::response::Response> },
    }
}

impl<F> EdgeFuture<F> {
    /// The answer `resp`, with the request id `id` in its headers (unless it has one) and, if it
    /// is a problem, in its body.
    fn answered(mut resp: axum::response::Response, id: axum::http::HeaderValue) -> Self {
        let headers = resp.headers_mut();
        if !headers.contains_key(X_REQUEST_ID) {
            headers.insert(X_REQUEST_ID, id.clone());
        }
        match problem_id(&resp, id) {
            Some(id) => EdgeFuture::Rewrite {
                fut: Box::pin(with_request_id(resp, id)),
            },
            None => EdgeFuture::Done { resp: Some(resp) },
        }
    }
}

impl<F> std::future::Future for EdgeFuture<F>
where
    F: std::future::Future<Output = Result<axum::response::Response, std::convert::Infallible>>,
{
    type Output = Result<axum::response::Response, std::convert::Infallible>;

    fn poll(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Self::Output> {
        loop {
            let next = match self.as_mut().project() {
                EdgeProj::Inner { inner, id } => {
                    let Ok(resp) = std::task::ready!(inner.poll(cx));
                    let id = id.take().expect("polled after completion");
                    EdgeFuture::answered(resp, id)
                }
                EdgeProj::Rewrite { fut } => return fut.as_mut().poll(cx).map(Ok),
                EdgeProj::Done { resp } => {
                    let resp = resp.take().expect("polled after completion");
                    return std::task::Poll::Ready(Ok(resp));
                }
            };
            self.set(next);
        }
    }
}

/// The request id to write into `resp`'s body, if `resp` is a problem (and the id is text).
fn problem_id(resp: &axum::response::Response, id: axum::http::HeaderValue) -> Option<String> {
    let is_problem = resp
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes() == b"application/problem+json");
    is_problem
        .then(|| id.to_str().ok().map(str::to_string))
        .flatten()
}

/// A new request id: a random UUID, formatted without a temporary string.
fn new_request_id() -> axum::http::HeaderValue {
    let mut buf = [0u8; uuid::fmt::Hyphenated::LENGTH];
    let text = uuid::Uuid::new_v4().hyphenated().encode_lower(&mut buf);
    // Hex digits and hyphens: always a valid header value.
    axum::http::HeaderValue::from_str(text)
        .unwrap_or_else(|_| axum::http::HeaderValue::from_static("unknown"))
}

/// Problem answer `resp` with `request_id` in its body.
async fn with_request_id(resp: axum::response::Response, id: String) -> axum::response::Response {
    let (parts, body) = resp.into_parts();
    // Problem bodies are made here, with details capped (wire::problem): small.
    let Ok(bytes) = axum::body::to_bytes(body, 1 << 20).await else {
        return axum::response::Response::from_parts(parts, axum::body::Body::empty());
    };
    let body = match serde_json::from_slice::<serde_json::Value>(&bytes) {
        Ok(mut v) => {
            v["request_id"] = serde_json::Value::String(id);
            serde_json::to_vec(&v).unwrap_or_else(|_| bytes.to_vec())
        }
        Err(_) => bytes.to_vec(),
    };
    let mut parts = parts;
    parts.headers.remove(axum::http::header::CONTENT_LENGTH);
    axum::response::Response::from_parts(parts, axum::body::Body::from(body))
}

/// `GET /readyz`: 200 while the server takes work (not stopping, its store answering), 503
/// `not-ready` otherwise; for load balancers and orchestrators, beside `/healthz` (alive).
fn readyz_route(state: AppState) -> Router {
    Router::new().route(
        "/readyz",
        axum::routing::get(move || {
            let state = state.clone();
            async move {
                if *state.registry.shutdown_signal().borrow() {
                    return Err(ApiError::new(ProblemType::NotReady, "shutting down"));
                }
                if let Some(store) = &state.auth.store
                    && let Err(e) = store.tokens().await
                {
                    return Err(ApiError::new(ProblemType::NotReady, e.to_string()));
                }
                Ok(axum::Json(serde_json::json!({"status": "ready"})))
            }
        }),
    )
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
