//! `/v1/geometry/*`: exact geometry of the double-gimbal torus (docs/theory.md sections 4-7 and 10).
//! CPU-heavy work runs on the blocking pool behind the admission gate; request sizes are capped.

use axum::Extension;
use axum::extract::State as AxState;

use super::extract::ApiJson;
use super::state::AppState;
use super::wire::geometry::*;
use super::wire::{ApiError, MAX_ANGLE, Pair, Problem, bounded};
use crate::auth::Principal;
use crate::geometry;
use crate::model::{Inertia, christoffel, gaussian_curvature};
use crate::torus::{Config, wrap_2pi};

/// Run `f` on the blocking pool once the admission gate lets `who` in.
async fn heavy<T: Send + 'static>(
    state: &AppState,
    who: &Principal,
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    let _permit = state.heavy(who).await?;
    tokio::task::spawn_blocking(f).await?
}

fn path_points(n: Option<usize>) -> Result<usize, ApiError> {
    match n {
        None => Ok(0),
        Some(n) if !(2..=MAX_PATH_POINTS).contains(&n) => Err(ApiError::invalid(format!(
            "path_points must be in [2, {MAX_PATH_POINTS}] (omit it for no path)"
        ))),
        Some(n) => Ok(n),
    }
}

fn family(f: geometry::minimal::Family) -> FamilyView {
    use geometry::minimal::Family::*;
    match f {
        Zero => FamilyView::Zero,
        Flat => FamilyView::Flat,
        Meridian => FamilyView::Meridian,
        Parallel => FamilyView::Parallel,
        Monotone => FamilyView::Monotone,
        Bound { .. } => FamilyView::Bound {
            turning_points: f.turning_points(),
        },
    }
}

/// Distance and every minimal geodesic between two points.
///
/// Global over all lifts of `to`: every minimal geodesic with its unit initial velocity,
/// length, winding numbers and family, optionally sampled as a path that ends at `to`. Two or
/// more tie when `to` is on the cut locus of `from` (docs/theory.md sections 6 and 10.3).
#[utoipa::path(post, path = "/v1/geometry/distance", tag = "geometry", request_body = DistanceRequest,
    responses(
        (status = 200, description = "The minimal geodesics", body = DistanceResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn distance(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<DistanceRequest>,
) -> Result<ApiJson<DistanceResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    let (p, r) = (b.from.config("from")?, b.to.config("to")?);
    let n = path_points(b.path_points)?;
    heavy(&s, &who, move || {
        let m = geometry::minimal::minimal_geodesics(&inertia, p, r)?;
        let mut geodesics = Vec::with_capacity(m.geodesics.len());
        for g in &m.geodesics {
            let path = if n >= 2 {
                let pts = geometry::minimal::sample_path(&inertia, p, g, n)?;
                Some(pts.into_iter().map(Pair::of_config).collect())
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
                family: family(g.family),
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

/// The log map of one point at another.
///
/// log_q(r): the initial velocity of the minimal geodesic from q reaching r at time 1 (its
/// metric norm is the distance), with the documented tie-break on the cut locus
/// (docs/theory.md section 10.4).
#[utoipa::path(post, path = "/v1/geometry/log", tag = "geometry", request_body = LogRequest,
    responses(
        (status = 200, description = "log_q(r)", body = LogResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn log(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<LogRequest>,
) -> Result<ApiJson<LogResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    let (q, r) = (b.from.config("from")?, b.to.config("to")?);
    heavy(&s, &who, move || {
        let l = geometry::log::log(&inertia, q, r)?;
        Ok(ApiJson(LogResponse {
            velocity: Vector::of(l.velocity),
            distance: l.distance,
            on_cut_locus: l.on_cut_locus,
            near_cut_locus: l.near_cut_locus,
        }))
    })
    .await
}

/// Follow a geodesic from a point and velocity (the exp map).
///
/// The end point (unwrapped and wrapped), the end velocity, optionally the sampled path, and
/// the free-motion kind with its invariants, energy and Clairaut momentum (docs/theory.md
/// sections 5 and 10.4).
#[utoipa::path(post, path = "/v1/geometry/geodesic", tag = "geometry", request_body = GeodesicRequest,
    responses(
        (status = 200, description = "The geodesic", body = GeodesicResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn geodesic(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<GeodesicRequest>,
) -> Result<ApiJson<GeodesicResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    let q = b.from.config("from")?;
    let v = b.velocity.parse("velocity")?;
    let n = path_points(b.path_points)?;
    bounded(
        "velocity.theta_dot",
        v[0],
        -MAX_GEODESIC_RATE,
        MAX_GEODESIC_RATE,
    )?;
    bounded(
        "velocity.phi_dot",
        v[1],
        -MAX_GEODESIC_RATE,
        MAX_GEODESIC_RATE,
    )?;
    bounded("duration", b.duration, 0.0, MAX_GEODESIC_DURATION)?;
    let t = b.duration;
    heavy(&s, &who, move || {
        let e = geometry::exp::exp(&inertia, q, v, t)?;
        let path = if n >= 2 {
            let pts = geometry::exp::exp_path(&inertia, q, v, t, n)?;
            Some(pts.into_iter().map(Pair::of_config).collect())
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
            end: Pair::of_config(e.end),
            end_wrapped: Pair {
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

/// Parallel transport of a vector along a path or a minimal geodesic.
///
/// Integrates the transport equation (20) along straight coordinate segments through the given
/// vertices, or along the minimal geodesic between two points; for a closed path, the holonomy
/// angle (docs/theory.md sections 6 and 10.5).
#[utoipa::path(post, path = "/v1/geometry/parallel-transport", tag = "geometry", request_body = TransportRequest,
    responses(
        (status = 200, description = "The transported vector", body = TransportResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn parallel_transport(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<TransportRequest>,
) -> Result<ApiJson<TransportResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    let v = b.vector.parse("vector")?;
    if b.path.len() < 2 || b.path.len() > MAX_TRANSPORT_VERTICES {
        return Err(ApiError::invalid(format!(
            "path needs 2 to {MAX_TRANSPORT_VERTICES} points"
        )));
    }
    let path: Vec<Config> = b
        .path
        .iter()
        .map(|p| {
            bounded(
                "path.theta",
                p.theta,
                -MAX_TRANSPORT_ANGLE,
                MAX_TRANSPORT_ANGLE,
            )?;
            bounded("path.phi", p.phi, -MAX_TRANSPORT_ANGLE, MAX_TRANSPORT_ANGLE)?;
            p.config("path")
        })
        .collect::<Result<_, _>>()?;
    if b.along == Along::Geodesic && path.len() != 2 {
        return Err(ApiError::invalid(
            "along: \"geodesic\" takes exactly two points",
        ));
    }
    let along = b.along;
    heavy(&s, &who, move || {
        let t = match along {
            Along::Path => geometry::transport::transport_along_path(&inertia, &path, v),
            Along::Geodesic => {
                geometry::transport::transport_along_geodesic(&inertia, path[0], path[1], v)
            }
        }?;
        Ok(ApiJson(TransportResponse {
            vector: Vector::of(t.vector),
            holonomy_angle: t.holonomy_angle.map(crate::torus::wrap_pi),
        }))
    })
    .await
}

/// The cut locus of a point.
///
/// Every branch, each sampled point certified by two or more minimal geodesics of equal
/// length, and the distance from the point to its cut locus (docs/theory.md sections 7 and
/// 10.6).
#[utoipa::path(post, path = "/v1/geometry/cut-locus", tag = "geometry", request_body = CutLocusRequest,
    responses(
        (status = 200, description = "The cut locus", body = CutLocusResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cut_locus(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<CutLocusRequest>,
) -> Result<ApiJson<CutLocusResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    let p = b.point.config("point")?;
    let n = b.points_per_branch.unwrap_or(64);
    if !(2..=MAX_POINTS_PER_BRANCH).contains(&n) {
        return Err(ApiError::invalid(format!(
            "points_per_branch must be in [2, {MAX_POINTS_PER_BRANCH}]"
        )));
    }
    heavy(&s, &who, move || {
        let c = geometry::cut_locus::cut_locus(&inertia, p, n)?;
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
            closest_point: Pair::of_config(c.closest_point),
            uncertified: c.uncertified,
        }))
    })
    .await
}

/// The injectivity radius of the double-gimbal torus.
///
/// The minimum over points of the distance to their cut locus, where it is attained, the
/// shortest closed geodesic, Klingenberg's conjugate-radius bound and the article's estimate
/// for comparison (docs/theory.md sections 7 and 10.7).
#[utoipa::path(post, path = "/v1/geometry/injectivity-radius", tag = "geometry", request_body = InjectivityRequest,
    responses(
        (status = 200, description = "The injectivity radius", body = InjectivityResponse),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's heavy-jobs quota is used up; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "No admission-gate slot in time; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn injectivity_radius(
    AxState(s): AxState<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(b): ApiJson<InjectivityRequest>,
) -> Result<ApiJson<InjectivityResponse>, ApiError> {
    let inertia = b.inertia.parse_geometry()?;
    heavy(&s, &who, move || {
        let r = geometry::injectivity::injectivity_radius(&inertia)?;
        Ok(ApiJson(InjectivityResponse {
            injectivity_radius: r.injectivity_radius,
            attained_at: Pair::of_config(r.attained_at),
            shortest_closed_geodesic_length: r.shortest_closed_geodesic_length,
            conjugate_radius_bound: r.conjugate_radius_bound,
            article_estimate: r.article_estimate,
        }))
    })
    .await
}

/// Gaussian curvature and Christoffel symbols at an inner angle.
///
/// The metric depends on phi only, so these do too (docs/theory.md sections 2 and 4).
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
    bounded("phi", b.phi, -MAX_ANGLE, MAX_ANGLE)?;
    let g = christoffel(&inertia, b.phi);
    let k = gaussian_curvature(&inertia, b.phi);
    if !(k.is_finite() && g.theta_theta_phi.is_finite() && g.phi_theta_theta.is_finite()) {
        return Err(ApiError::non_finite("the curvature"));
    }
    Ok(ApiJson(CurvatureResponse {
        gaussian_curvature: k,
        christoffel: ChristoffelView {
            theta_theta_phi: g.theta_theta_phi,
            phi_theta_theta: g.phi_theta_theta,
        },
    }))
}
