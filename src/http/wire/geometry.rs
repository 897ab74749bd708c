//! Geometry requests and results on the wire (docs/theory.md sections 4-7 and 10).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::pair::Pair;
use super::problem::ApiError;
use super::session::InertiaSpec;

/// Most points of a sampled path.
pub const MAX_PATH_POINTS: usize = 10_000;

/// Most points per cut-locus branch.
pub const MAX_POINTS_PER_BRANCH: usize = 2_048;

/// Most vertices of a transport path.
pub const MAX_TRANSPORT_VERTICES: usize = 1_000;
/// Largest |angle| of a transport vertex, rad (bounds the length transported along).
pub const MAX_TRANSPORT_ANGLE: f64 = 100.0;
/// Largest |velocity component| of a geodesic request, rad/s.
pub const MAX_GEODESIC_RATE: f64 = 100.0;
/// Longest geodesic request, s.
pub const MAX_GEODESIC_DURATION: f64 = 100.0;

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
    /// Validate (components finite, |v| <= 1e9).
    pub fn parse(&self, what: &str) -> Result<[f64; 2], ApiError> {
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
    /// The wire form of a tangent vector.
    pub fn of(v: [f64; 2]) -> Self {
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

/// Body of `POST /v1/geometry/distance`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "from": {"theta": 0, "phi": 0}, "to": {"theta": 0, "phi": 3.0}}))]
pub struct DistanceRequest {
    /// Inertia (any: flat or not).
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
    /// Start point.
    #[schema(schema_with = super::angles_schema)]
    pub from: Pair,
    /// End point.
    #[schema(schema_with = super::angles_schema)]
    pub to: Pair,
    /// Sample each minimal geodesic at this many points, 2 to 10,000 (absent: no paths).
    #[serde(default, deserialize_with = "super::integer::opt_usize")]
    #[schema(minimum = 2, maximum = 10000)]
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
    /// The geodesic's family (docs/theory.md section 10.2).
    pub family: FamilyView,
    /// The path, unwrapped (continuous) angles from `from`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<Vec<Pair>>,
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

/// Body of `POST /v1/geometry/log`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "from": {"theta": 0.0, "phi": 0.0}, "to": {"theta": 1.0, "phi": 2.0}}))]
pub struct LogRequest {
    /// Inertia.
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
    /// Base point q.
    #[schema(schema_with = super::angles_schema)]
    pub from: Pair,
    /// Target r.
    #[schema(schema_with = super::angles_schema)]
    pub to: Pair,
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

/// Body of `POST /v1/geometry/geodesic` (the exp map).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "from": {"theta": 0.0, "phi": 0.0}, "velocity": {"theta_dot": 0.6123, "phi_dot": 0.3535}, "duration": 10.0, "path_points": 50}))]
pub struct GeodesicRequest {
    /// Inertia.
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
    /// Start point.
    #[schema(schema_with = super::angles_schema)]
    pub from: Pair,
    /// Initial velocity, each component in [-100, 100] rad/s.
    #[schema(schema_with = geodesic_velocity_schema)]
    pub velocity: Vector,
    /// Time to follow the geodesic, s, in [0, 100].
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub duration: f64,
    /// Sample the path at this many points, 2 to 10,000 (absent: none).
    #[serde(default, deserialize_with = "super::integer::opt_usize")]
    #[schema(minimum = 2, maximum = 10000)]
    pub path_points: Option<usize>,
}

/// Result of the exp map.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct GeodesicResponse {
    /// End point, unwrapped.
    pub end: Pair,
    /// End point wrapped to [0, 2 pi).
    pub end_wrapped: Pair,
    /// Velocity at the end.
    pub end_velocity: Vector,
    /// The path (unwrapped).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<Vec<Pair>>,
    /// Free-motion kind: stationary, meridian, parallel (stable / unstable), bound, asymptotic,
    /// crossing, straight (flat).
    pub kind: String,
    /// Kinetic energy, J.
    pub energy: f64,
    /// Clairaut momentum a(phi) theta_dot.
    pub clairaut_momentum: f64,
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
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
    /// Vertices (unwrapped angles allowed; each segment is a straight line in coordinates), or
    /// exactly two points with `along: "geodesic"`.
    #[schema(schema_with = transport_path_schema)]
    pub path: Vec<Pair>,
    /// The vector at the first point.
    #[schema(schema_with = transport_vector_schema)]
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
    /// (e_theta / sqrt(a), e_phi / sqrt(jy)), counter-clockwise positive, rad, reduced to
    /// (-pi, pi].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub holonomy_angle: Option<f64>,
}

/// Body of `POST /v1/geometry/cut-locus`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 0.3, "jx": 0.2, "jy": 1.5, "jz": 5.0}, "point": {"theta": 0.4, "phi": 0.3}, "points_per_branch": 32}))]
pub struct CutLocusRequest {
    /// Inertia.
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
    /// The point p.
    #[schema(schema_with = super::angles_schema)]
    pub point: Pair,
    /// Points per branch (default 64, at most 2048).
    #[serde(default, deserialize_with = "super::integer::opt_usize")]
    #[schema(minimum = 2, maximum = 2048)]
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
    pub closest_point: Pair,
    /// Sampled points that could not be certified (near a branch's end) and were left out.
    pub uncertified: usize,
}

/// Body of `POST /v1/geometry/injectivity-radius`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}}))]
pub struct InjectivityRequest {
    /// Inertia.
    #[schema(schema_with = super::bounds::geometry_inertia_schema)]
    pub inertia: InertiaSpec,
}

/// Result of `POST /v1/geometry/injectivity-radius`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct InjectivityResponse {
    /// min over p of dist(p, C(p)).
    pub injectivity_radius: f64,
    /// A point p where it is attained.
    pub attained_at: Pair,
    /// Length of the shortest closed geodesic.
    pub shortest_closed_geodesic_length: f64,
    /// pi / sqrt(K_max) where K_max > 0 (Klingenberg: i >= this or i = l/2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conjugate_radius_bound: Option<f64>,
    /// The article's estimate pi sqrt(jy), for comparison (it can be wrong).
    pub article_estimate: f64,
}

/// Body of `POST /v1/geometry/curvature`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}, "phi": 0.5}))]
pub struct CurvatureRequest {
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Inner angle, rad (the metric depends on phi only).
    #[schema(minimum = -1e6, maximum = 1e6)]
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

/// The family of a geodesic on the double-gimbal torus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FamilyView {
    /// The constant geodesic (from = to).
    #[schema(title = "ZeroFamily")]
    Zero,
    /// A straight line of a flat torus.
    #[schema(title = "FlatFamily")]
    Flat,
    /// theta constant.
    #[schema(title = "MeridianFamily")]
    Meridian,
    /// phi constant on a critical parallel.
    #[schema(title = "ParallelFamily")]
    Parallel,
    /// phi monotone (crossing every parallel).
    #[schema(title = "MonotoneFamily")]
    Monotone,
    /// phi oscillating between two turning parallels.
    #[schema(title = "BoundFamily")]
    Bound {
        /// Turning points passed between the two ends.
        turning_points: u32,
    },
}

/// A transport path: 2 to 10,000 vertices.
fn transport_path_schema() -> utoipa::openapi::Array {
    utoipa::openapi::schema::ArrayBuilder::new()
        .items(super::bounds::pair_in(
            "TransportVertex",
            -MAX_TRANSPORT_ANGLE,
            MAX_TRANSPORT_ANGLE,
            "A vertex (theta, phi), rad.",
        ))
        .min_items(Some(2))
        .max_items(Some(MAX_TRANSPORT_VERTICES))
        .build()
}

/// A geodesic request's velocity: components in [-MAX_GEODESIC_RATE, MAX_GEODESIC_RATE].
fn geodesic_velocity_schema() -> utoipa::openapi::Object {
    vector_in(
        "GeodesicVelocity",
        MAX_GEODESIC_RATE,
        "Initial velocity (theta_dot, phi_dot), rad/s.",
    )
}

/// A transported vector: components in [-1e9, 1e9].
fn transport_vector_schema() -> utoipa::openapi::Object {
    vector_in(
        "TransportVector",
        1e9,
        "The vector at the first point (theta_dot, phi_dot).",
    )
}

/// A tangent vector with both components in [-max, max].
fn vector_in(name: &str, max: f64, description: &str) -> utoipa::openapi::Object {
    use utoipa::openapi::schema::{ObjectBuilder, SchemaFormat, Type};
    let number = || {
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .format(Some(SchemaFormat::KnownFormat(
                utoipa::openapi::KnownFormat::Double,
            )))
            .minimum(Some(-max))
            .maximum(Some(max))
    };
    ObjectBuilder::new()
        .title(Some(name))
        .description(Some(description))
        .property("theta_dot", number())
        .property("phi_dot", number())
        .required("theta_dot")
        .required("phi_dot")
        .build()
}
