//! `/v1/geometry/*`: exact geometry of the double-gimbal torus (docs/theory.md sections 4-7 and 10).
//! CPU-heavy work runs on the blocking pool; request sizes are capped.

use axum::extract::State as AxState;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::types::InertiaSpec;
use crate::geometry::{self, GeometryError};
use crate::model::{Inertia, christoffel, gaussian_curvature};
use crate::torus::{Config, wrap_2pi};

/// Most points of a sampled path.
pub const MAX_PATH_POINTS: usize = 10_000;
/// Most points per cut-locus branch.
pub const MAX_POINTS_PER_BRANCH: usize = 2_048;
/// Most vertices of a transport path.
pub const MAX_TRANSPORT_VERTICES: usize = 10_000;
/// Largest |angle| accepted (unwrapped angles are allowed), rad.
pub const MAX_ANGLE: f64 = 1.0e6;
/// Largest duration x speed of a geodesic request (metric length), to bound the ODE work.
pub const MAX_GEODESIC_LENGTH: f64 = 1.0e4;

/// A point (theta, phi) on the torus, rad.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Point {
    /// rad.
    pub theta: f64,
    /// rad.
    pub phi: f64,
}

impl Point {
    fn parse(&self, what: &str) -> Result<Config, ApiError> {
        if !(self.theta.is_finite() && self.phi.is_finite())
            || self.theta.abs() > MAX_ANGLE
            || self.phi.abs() > MAX_ANGLE
        {
            return Err(ApiError::invalid(format!(
                "{what}: angles must be finite, |angle| <= {MAX_ANGLE:e}"
            )));
        }
        Ok(Config::new(self.theta, self.phi))
    }
    fn of(c: Config) -> Self {
        Self {
            theta: c.theta,
            phi: c.phi,
        }
    }
}

/// A tangent vector (theta_dot, phi_dot).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Vector {
    /// rad/s.
    pub theta_dot: f64,
    /// rad/s.
    pub phi_dot: f64,
}

impl Vector {
    fn parse(&self, what: &str) -> Result<[f64; 2], ApiError> {
        if !(self.theta_dot.is_finite() && self.phi_dot.is_finite())
            || self.theta_dot.abs() > 1e9
            || self.phi_dot.abs() > 1e9
        {
            return Err(ApiError::invalid(format!(
                "{what}: components must be finite, |v| <= 1e9"
            )));
        }
        Ok([self.theta_dot, self.phi_dot])
    }
    fn of(v: [f64; 2]) -> Self {
        Self {
            theta_dot: v[0],
            phi_dot: v[1],
        }
    }
}

/// Winding numbers of a geodesic's lift.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct Winding {
    /// Turns in theta.
    pub theta: i64,
    /// Turns in phi.
    pub phi: i64,
}

fn geometry_error(e: GeometryError) -> ApiError {
    match e {
        GeometryError::NotConverged { .. } => ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "geometry-not-converged",
            e.to_string(),
        ),
        _ => ApiError::invalid(e.to_string()),
    }
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            format!("worker failed: {e}"),
        )
    })?
}

fn path_points(n: Option<usize>) -> Result<usize, ApiError> {
    match n {
        None => Ok(0),
        Some(n) if n == 1 || n > MAX_PATH_POINTS => Err(ApiError::invalid(format!(
            "path_points must be 0 or in [2, {MAX_PATH_POINTS}]"
        ))),
        Some(n) => Ok(n),
    }
}

/// Body of `POST /v1/geometry/distance`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "from": {"theta": 0, "phi": 0}, "to": {"theta": 0, "phi": 3.0}}))]
pub struct DistanceRequest {
    /// Inertia (any: flat or not).
    pub inertia: InertiaSpec,
    /// Start point.
    pub from: Point,
    /// End point.
    pub to: Point,
    /// Sample each minimal geodesic at this many points (0 or absent: no paths).
    #[serde(default)]
    pub path_points: Option<usize>,
}

/// One minimal geodesic.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct GeodesicView {
    /// Unit-speed initial velocity (metric norm 1).
    pub initial_velocity: Vector,
    /// Length, the distance.
    pub length: f64,
    /// Winding numbers of the end point's lift.
    pub winding: Winding,
    /// Family: zero, flat, meridian, parallel, monotone, bound.
    pub family: String,
    /// The path, unwrapped (continuous) angles from `from`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<Vec<Point>>,
}

/// Result of `POST /v1/geometry/distance`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct DistanceResponse {
    /// dist(from, to), sqrt(kg m^2) rad.
    pub distance: f64,
    /// Every minimal geodesic (several when `to` is on the cut locus of `from`).
    pub geodesics: Vec<GeodesicView>,
    /// Two or more minimal geodesics tie (relative tolerance 1e-9).
    pub on_cut_locus: bool,
}

fn family_name(f: geometry::minimal::Family) -> String {
    use geometry::minimal::Family::*;
    match f {
        Zero => "zero".into(),
        Flat => "flat".into(),
        Meridian => "meridian".into(),
        Parallel => "parallel".into(),
        Monotone => "monotone".into(),
        Bound { turns, .. } => format!("bound ({turns} turning points)"),
    }
}

/// Distance and every minimal geodesic between two points (global over all lifts).
#[utoipa::path(post, path = "/v1/geometry/distance", tag = "geometry", request_body = DistanceRequest,
    responses(
        (status = 200, description = "The minimal geodesics", body = DistanceResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn distance(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<DistanceRequest>,
) -> Result<ApiJson<DistanceResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    let (p, r) = (b.from.parse("from")?, b.to.parse("to")?);
    let n = path_points(b.path_points)?;
    blocking(move || {
        let m = geometry::minimal::minimal_geodesics(&inertia, p, r).map_err(geometry_error)?;
        let mut geodesics = Vec::with_capacity(m.geodesics.len());
        for g in &m.geodesics {
            let path = if n >= 2 {
                let pts =
                    geometry::minimal::sample_path(&inertia, p, g, n).map_err(geometry_error)?;
                Some(pts.into_iter().map(Point::of).collect())
            } else {
                None
            };
            geodesics.push(GeodesicView {
                initial_velocity: Vector::of(g.initial_velocity),
                length: g.length,
                winding: Winding {
                    theta: g.winding[0],
                    phi: g.winding[1],
                },
                family: family_name(g.family),
                path,
            });
        }
        Ok(ApiJson(DistanceResponse {
            distance: m.distance,
            geodesics,
            on_cut_locus: m.on_cut_locus,
        }))
    })
    .await
}

/// Body of `POST /v1/geometry/log`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LogRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Base point q.
    pub from: Point,
    /// Target r.
    pub to: Point,
}

/// Result of the log map.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct LogResponse {
    /// log_q(r): initial velocity of the minimal geodesic reaching r at time 1 (metric norm = distance).
    pub velocity: Vector,
    /// dist(q, r).
    pub distance: f64,
    /// r is on the cut locus of q (several minimal geodesics; the velocity is the documented
    /// tie-break: the smallest counter-clockwise frame angle).
    pub on_cut_locus: bool,
    /// r is within 1e-6 (relative) of the cut locus of q.
    pub near_cut_locus: bool,
}

/// The log map log_q(r).
#[utoipa::path(post, path = "/v1/geometry/log", tag = "geometry", request_body = LogRequest,
    responses(
        (status = 200, description = "log_q(r)", body = LogResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn log(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<LogRequest>,
) -> Result<ApiJson<LogResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    let (q, r) = (b.from.parse("from")?, b.to.parse("to")?);
    blocking(move || {
        let l = geometry::log::log(&inertia, q, r).map_err(geometry_error)?;
        Ok(ApiJson(LogResponse {
            velocity: Vector::of(l.velocity),
            distance: l.distance,
            on_cut_locus: l.on_cut_locus,
            near_cut_locus: l.near_cut_locus,
        }))
    })
    .await
}

/// Body of `POST /v1/geometry/geodesic` (the exp map).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GeodesicRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Start point.
    pub from: Point,
    /// Initial velocity.
    pub velocity: Vector,
    /// Time to follow the geodesic, s (>= 0; duration x speed at most 1e4).
    pub duration: f64,
    /// Sample the path at this many points (0 or absent: none).
    #[serde(default)]
    pub path_points: Option<usize>,
}

/// Result of the exp map.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct GeodesicResponse {
    /// End point, unwrapped.
    pub end: Point,
    /// End point wrapped to [0, 2 pi).
    pub end_wrapped: Point,
    /// Velocity at the end.
    pub end_velocity: Vector,
    /// The path (unwrapped).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<Vec<Point>>,
    /// Free-motion kind: stationary, meridian, parallel (stable / unstable), bound, asymptotic,
    /// crossing, straight (flat).
    pub kind: String,
    /// Kinetic energy, J.
    pub energy: f64,
    /// Clairaut momentum a(phi) theta_dot.
    pub clairaut_momentum: f64,
}

/// Follow the geodesic from a point and velocity for a time (the exp map), with its kind.
#[utoipa::path(post, path = "/v1/geometry/geodesic", tag = "geometry", request_body = GeodesicRequest,
    responses(
        (status = 200, description = "The geodesic", body = GeodesicResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn geodesic(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<GeodesicRequest>,
) -> Result<ApiJson<GeodesicResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    let q = b.from.parse("from")?;
    let v = b.velocity.parse("velocity")?;
    let n = path_points(b.path_points)?;
    if !(b.duration.is_finite() && b.duration >= 0.0) {
        return Err(ApiError::invalid("duration must be finite and >= 0"));
    }
    let speed = (inertia.a(q.phi) * v[0] * v[0] + inertia.jy() * v[1] * v[1]).sqrt();
    if speed * b.duration > MAX_GEODESIC_LENGTH {
        return Err(ApiError::invalid(format!(
            "duration x speed = {} exceeds {MAX_GEODESIC_LENGTH:e}",
            speed * b.duration
        )));
    }
    let t = b.duration;
    blocking(move || {
        let e = geometry::exp::exp(&inertia, q, v, t).map_err(geometry_error)?;
        let path = if n >= 2 {
            let pts = geometry::exp::exp_path(&inertia, q, v, t, n).map_err(geometry_error)?;
            Some(pts.into_iter().map(Point::of).collect())
        } else {
            None
        };
        use geometry::exp::GeodesicKind::*;
        let kind = match e.kind {
            Stationary => "stationary",
            Meridian => "meridian",
            Parallel { stable: true } => "parallel (stable)",
            Parallel { stable: false } => "parallel (unstable)",
            Bound => "bound",
            Asymptotic => "asymptotic",
            Crossing => "crossing",
            Straight => "straight",
        };
        Ok(ApiJson(GeodesicResponse {
            end: Point::of(e.end),
            end_wrapped: Point {
                theta: wrap_2pi(e.end.theta),
                phi: wrap_2pi(e.end.phi),
            },
            end_velocity: Vector::of(e.end_velocity),
            path,
            kind: kind.into(),
            energy: e.energy,
            clairaut_momentum: e.clairaut_momentum,
        }))
    })
    .await
}

/// How to transport.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Along {
    /// Along the polyline of straight coordinate segments through the given points.
    #[default]
    Path,
    /// Along the minimal geodesic between the two given points.
    Geodesic,
}

/// Body of `POST /v1/geometry/parallel-transport`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "path": [{"theta": 0, "phi": 0.7}, {"theta": 3.0, "phi": 0.7}], "vector": {"theta_dot": 0, "phi_dot": 1}}))]
pub struct TransportRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Vertices (unwrapped angles allowed; each segment is a straight line in coordinates), or
    /// exactly two points with `along: "geodesic"`.
    pub path: Vec<Point>,
    /// The vector at the first point.
    pub vector: Vector,
    /// `path` (default) or `geodesic`.
    #[serde(default)]
    pub along: Along,
}

/// Result of parallel transport.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TransportResponse {
    /// The transported vector at the last point.
    pub vector: Vector,
    /// For a path closed on the torus: the holonomy angle in the orthonormal frame
    /// (e_theta / sqrt(a), e_phi / sqrt(jy)), counter-clockwise positive, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub holonomy_angle: Option<f64>,
}

/// Parallel transport (20) of a vector along a path or a minimal geodesic.
#[utoipa::path(post, path = "/v1/geometry/parallel-transport", tag = "geometry", request_body = TransportRequest,
    responses(
        (status = 200, description = "The transported vector", body = TransportResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn parallel_transport(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<TransportRequest>,
) -> Result<ApiJson<TransportResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    let v = b.vector.parse("vector")?;
    if b.path.len() < 2 || b.path.len() > MAX_TRANSPORT_VERTICES {
        return Err(ApiError::invalid(format!(
            "path needs 2 to {MAX_TRANSPORT_VERTICES} points"
        )));
    }
    let path: Vec<Config> = b
        .path
        .iter()
        .map(|p| p.parse("path"))
        .collect::<Result<_, _>>()?;
    if b.along == Along::Geodesic && path.len() != 2 {
        return Err(ApiError::invalid(
            "along: \"geodesic\" takes exactly two points",
        ));
    }
    let along = b.along;
    blocking(move || {
        let t = match along {
            Along::Path => geometry::transport::transport_along_path(&inertia, &path, v),
            Along::Geodesic => {
                geometry::transport::transport_along_geodesic(&inertia, path[0], path[1], v)
            }
        }
        .map_err(geometry_error)?;
        Ok(ApiJson(TransportResponse {
            vector: Vector::of(t.vector),
            holonomy_angle: t.holonomy_angle,
        }))
    })
    .await
}

/// Body of `POST /v1/geometry/cut-locus`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CutLocusRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// The point p.
    pub point: Point,
    /// Points per branch (default 64, at most 2048).
    #[serde(default)]
    pub points_per_branch: Option<usize>,
}

/// A certified cut point.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CutPointView {
    /// rad, in [0, 2 pi).
    pub theta: f64,
    /// rad, in [0, 2 pi).
    pub phi: f64,
    /// Lengths of its minimal geodesics (equal to 1e-9).
    pub lengths: Vec<f64>,
    /// Their unit initial velocities (distinct).
    pub directions: Vec<Vector>,
}

/// One branch of the cut locus.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CutBranchView {
    /// antipodal_meridian, antipodal_parallel, reflected_parallel_arc, other.
    pub kind: String,
    /// Certified points along it.
    pub points: Vec<CutPointView>,
}

/// Result of `POST /v1/geometry/cut-locus`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CutLocusResponse {
    /// Every branch found.
    pub branches: Vec<CutBranchView>,
    /// dist(p, C(p)).
    pub distance_to_cut_locus: f64,
    /// Where that distance is attained.
    pub closest_point: Point,
    /// Sampled points that could not be certified (near a branch's end) and were left out.
    pub uncertified: usize,
}

/// The cut locus of a point: every branch, each point certified by two or more minimal
/// geodesics of equal length.
#[utoipa::path(post, path = "/v1/geometry/cut-locus", tag = "geometry", request_body = CutLocusRequest,
    responses(
        (status = 200, description = "The cut locus", body = CutLocusResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cut_locus(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<CutLocusRequest>,
) -> Result<ApiJson<CutLocusResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    let p = b.point.parse("point")?;
    let n = b.points_per_branch.unwrap_or(64);
    if !(2..=MAX_POINTS_PER_BRANCH).contains(&n) {
        return Err(ApiError::invalid(format!(
            "points_per_branch must be in [2, {MAX_POINTS_PER_BRANCH}]"
        )));
    }
    blocking(move || {
        let c = geometry::cut_locus::cut_locus(&inertia, p, n).map_err(geometry_error)?;
        use geometry::cut_locus::BranchKind::*;
        let branches = c
            .branches
            .iter()
            .map(|br| CutBranchView {
                kind: match br.kind {
                    AntipodalMeridian => "antipodal_meridian",
                    AntipodalParallel => "antipodal_parallel",
                    ReflectedParallelArc => "reflected_parallel_arc",
                    Other => "other",
                }
                .into(),
                points: br
                    .points
                    .iter()
                    .map(|cp| CutPointView {
                        theta: wrap_2pi(cp.point.theta),
                        phi: wrap_2pi(cp.point.phi),
                        lengths: cp.lengths.clone(),
                        directions: cp.directions.iter().map(|d| Vector::of(*d)).collect(),
                    })
                    .collect(),
            })
            .collect();
        Ok(ApiJson(CutLocusResponse {
            branches,
            distance_to_cut_locus: c.distance_to_cut_locus,
            closest_point: Point::of(c.closest_point),
            uncertified: c.uncertified,
        }))
    })
    .await
}

/// Body of `POST /v1/geometry/injectivity-radius`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct InjectivityRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
}

/// Result of `POST /v1/geometry/injectivity-radius`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct InjectivityResponse {
    /// min over p of dist(p, C(p)).
    pub injectivity_radius: f64,
    /// A point p where it is attained.
    pub attained_at: Point,
    /// Length of the shortest closed geodesic.
    pub shortest_closed_geodesic_length: f64,
    /// pi / sqrt(K_max) where K_max > 0 (Klingenberg: i >= this or i = l/2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conjugate_radius_bound: Option<f64>,
    /// The article's estimate pi sqrt(jy), for comparison (it can be wrong).
    pub article_estimate: f64,
}

/// The injectivity radius of the DGT for an inertia.
#[utoipa::path(post, path = "/v1/geometry/injectivity-radius", tag = "geometry", request_body = InjectivityRequest,
    responses(
        (status = 200, description = "The injectivity radius", body = InjectivityResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn injectivity_radius(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<InjectivityRequest>,
) -> Result<ApiJson<InjectivityResponse>, ApiError> {
    let inertia = b.inertia.parse()?;
    blocking(move || {
        let r = geometry::injectivity::injectivity_radius(&inertia).map_err(geometry_error)?;
        Ok(ApiJson(InjectivityResponse {
            injectivity_radius: r.injectivity_radius,
            attained_at: Point::of(r.attained_at),
            shortest_closed_geodesic_length: r.shortest_closed_geodesic_length,
            conjugate_radius_bound: r.conjugate_radius_bound,
            article_estimate: r.article_estimate,
        }))
    })
    .await
}

/// Body of `POST /v1/geometry/curvature`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CurvatureRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Inner angle, rad (the metric depends on phi only).
    pub phi: f64,
}

/// The nonzero Christoffel symbols.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ChristoffelView {
    /// Gamma^theta_{theta phi} = Gamma^theta_{phi theta} = a'/(2a).
    pub theta_theta_phi: f64,
    /// Gamma^phi_{theta theta} = -a'/(2 jy).
    pub phi_theta_theta: f64,
}

/// Result of `POST /v1/geometry/curvature`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CurvatureResponse {
    /// Gaussian curvature K(phi), 1/(kg m^2).
    pub gaussian_curvature: f64,
    /// Christoffel symbols at phi.
    pub christoffel: ChristoffelView,
}

/// Gaussian curvature and Christoffel symbols at an inner angle.
#[utoipa::path(post, path = "/v1/geometry/curvature", tag = "geometry", request_body = CurvatureRequest,
    responses(
        (status = 200, description = "Curvature", body = CurvatureResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn curvature(
    AxState(_s): AxState<AppState>,
    ApiJson(b): ApiJson<CurvatureRequest>,
) -> Result<ApiJson<CurvatureResponse>, ApiError> {
    let inertia: Inertia = b.inertia.parse()?;
    if !b.phi.is_finite() || b.phi.abs() > MAX_ANGLE {
        return Err(ApiError::invalid("phi must be finite"));
    }
    let g = christoffel(&inertia, b.phi);
    Ok(ApiJson(CurvatureResponse {
        gaussian_curvature: gaussian_curvature(&inertia, b.phi),
        christoffel: ChristoffelView {
            theta_theta_phi: g.theta_theta_phi,
            phi_theta_theta: g.phi_theta_theta,
        },
    }))
}
