//! The flat DGT (jz = jx, docs/theory.md section 6, article (16)-(19)): M is constant, geodesics are
//! straight lines, dist^2 = a wrap(dtheta)^2 + jy wrap(dphi)^2 with wrap into [-pi, pi].

use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};
use std::f64::consts::TAU;

/// Closed-form distance on a flat inertia (a = iz + jx, constant).
pub fn flat_distance(inertia: &Inertia, p: Config, r: Config) -> f64 {
    let a = inertia.a(0.0);
    let (dt, dp) = (shortest_diff(r.theta, p.theta), shortest_diff(r.phi, p.phi));
    (a * dt * dt + inertia.jy() * dp * dp).sqrt()
}

/// Every lift (dtheta, dphi, k_theta, k_phi) of r - p whose straight segment has length within
/// `tol` of the minimum (several only when a wrapped difference is exactly pi).
pub fn flat_minimal_lifts(
    inertia: &Inertia,
    p: Config,
    r: Config,
    tol: f64,
) -> Vec<(f64, f64, i64, i64)> {
    let a = inertia.a(0.0);
    let jy = inertia.jy();
    let (dt0, dp0) = (shortest_diff(r.theta, p.theta), shortest_diff(r.phi, p.phi));
    let d = (a * dt0 * dt0 + jy * dp0 * dp0).sqrt();
    let mut out = Vec::new();
    for kt in -1..=1i64 {
        for kp in -1..=1i64 {
            let dt = dt0 + TAU * kt as f64;
            let dp = dp0 + TAU * kp as f64;
            let l = (a * dt * dt + jy * dp * dp).sqrt();
            if l <= d + tol {
                out.push((dt, dp, kt, kp));
            }
        }
    }
    out
}
