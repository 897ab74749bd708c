//! Minimal geodesics between two points of the DGT (docs/theory.md sections 6 and 10.3).
//!
//! dist(p, r) is the least length over all lifts (theta_r + 2 pi k, phi_r + 2 pi l) of the end
//! point and all geodesic families (monotone arcs, bound paths with turning points, meridians,
//! parallels); each family reduces to one unknown, the Clairaut constant, solved in
//! [`super::families`] from the quadratures of [`super::clairaut`]. Lifts are pruned with the
//! flat bounds sqrt(a_min dtheta^2 + jy dphi^2) <= L <= sqrt(a_max dtheta^2 + jy dphi^2).
//! Ties: every geodesic with length <= dist + [`TIE_TOLERANCE`] max(1, dist) and a distinct
//! initial direction (> [`DIRECTION_TOLERANCE`] apart in the orthonormal frame) is returned.
//! Flat inertias use the closed form (T8) of docs/theory.md section 6. Accuracy: lengths agree with
//! independent shooting to ~2e-12 on the test sets (tests: 1,020 random pairs).

use super::error::{Result, check_finite};
use super::families::candidates::{Hints, candidates_hinted};
use super::families::common::{Cand, Setup, velocities};
use super::flat::flat_minimal_lifts;
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};

pub use super::geodesic::{
    DIRECTION_TOLERANCE, Family, Geodesic, MinimalGeodesics, PARALLEL_SNAP, TIE_TOLERANCE,
};

/// Unit direction in the orthonormal frame (sqrt(a) theta_dot, sqrt(jy) phi_dot).
// (Plain arrays here and in the family solves, not nalgebra: the distance and log-map hot paths
// have no matrix algebra, only this diagonal scaling and 2-norms; the 2x2 solves of the crate
// are in the shooting check and the equilibrium analysis, which use nalgebra.)
fn frame_dir(inertia: &Inertia, phi: f64, v: [f64; 2]) -> [f64; 2] {
    [inertia.a(phi).sqrt() * v[0], inertia.jy().sqrt() * v[1]]
}

/// Whether two unit initial directions at phi are distinct (see [`DIRECTION_TOLERANCE`]).
pub(crate) fn distinct(inertia: &Inertia, phi: f64, u: [f64; 2], v: [f64; 2]) -> bool {
    let (a, b) = (frame_dir(inertia, phi, u), frame_dir(inertia, phi, v));
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() > DIRECTION_TOLERANCE
}

/// The geodesic of a solved candidate.
pub(crate) fn geodesic_of(st: &Setup, c: &Cand) -> Geodesic {
    let (v0, v1) = velocities(st, c);
    let sg = if c.dtheta < 0.0 { -1.0 } else { 1.0 };
    Geodesic {
        initial_velocity: v0,
        final_velocity: v1,
        length: c.length,
        winding: c.winding,
        displacement: [c.dtheta, c.dpsi],
        clairaut: sg * c.s.sqrt(),
        family: c.family,
    }
}

/// Every minimal geodesic from `p` to `r` (see the module docs).
pub fn minimal_geodesics(inertia: &Inertia, p: Config, r: Config) -> Result<MinimalGeodesics> {
    minimal_geodesics_hinted(inertia, p, r, None)
}

/// [`minimal_geodesics`] with the family solves warm-started from `hints` (the roots of the
/// previous call: for a sequence of nearby targets) and recorded there for the next call.
pub(crate) fn minimal_geodesics_hinted(
    inertia: &Inertia,
    p: Config,
    r: Config,
    hints: Option<&mut Hints>,
) -> Result<MinimalGeodesics> {
    minimal_geodesics_ranked(inertia, p, r, hints).map(|m| m.0)
}

/// [`minimal_geodesics_hinted`], the other candidates found (leaving p in directions distinct
/// from every minimal geodesic's), shortest first, and the smallest pruning bound: a lower bound
/// on the length of every geodesic from `p` to `r` that is neither minimal nor in the list
/// (infinity when there is none).
pub(crate) fn minimal_geodesics_ranked(
    inertia: &Inertia,
    p: Config,
    r: Config,
    hints: Option<&mut Hints>,
) -> Result<(MinimalGeodesics, Vec<Geodesic>, f64)> {
    check_finite(&[p.theta, p.phi, r.theta, r.phi], "point")?;
    let (dt0, dp0) = (shortest_diff(r.theta, p.theta), shortest_diff(r.phi, p.phi));
    if dt0 == 0.0 && dp0 == 0.0 {
        let g = Geodesic {
            initial_velocity: [0.0; 2],
            final_velocity: [0.0; 2],
            length: 0.0,
            winding: [0, 0],
            displacement: [0.0; 2],
            clairaut: 0.0,
            family: Family::Zero,
        };
        return Ok((
            MinimalGeodesics {
                distance: 0.0,
                geodesics: vec![g],
                on_cut_locus: false,
                margin: f64::INFINITY,
            },
            Vec::new(),
            f64::INFINITY,
        ));
    }
    let mut all: Vec<Geodesic> = Vec::new();
    let pruned;
    if inertia.is_flat() {
        let a = inertia.a(0.0);
        for (dt, dp, kt, kp) in flat_minimal_lifts(inertia, p, r, f64::INFINITY) {
            let l = (a * dt * dt + inertia.jy() * dp * dp).sqrt();
            // The unit direction from the displacement scaled to order one first, so a
            // displacement whose square underflows still has its direction.
            let m = dt.abs().max(dp.abs());
            let (ut, up) = (dt / m, dp / m);
            let n = (a * ut * ut + inertia.jy() * up * up).sqrt();
            let v = [ut / n, up / n];
            all.push(Geodesic {
                initial_velocity: v,
                final_velocity: v,
                length: l,
                winding: [kt, kp],
                displacement: [dt, dp],
                clairaut: a * v[0],
                family: Family::Flat,
            });
        }
        pruned = f64::INFINITY;
    } else {
        let st = Setup::new(inertia, p, r);
        let (cands, pr) = candidates_hinted(&st, hints);
        pruned = pr;
        all.extend(cands.iter().map(|c| geodesic_of(&st, c)));
    }
    if all.is_empty() {
        // Points a hair apart (the search's relative tolerances cannot resolve them): the
        // geodesic is the straight one of the metric at their midpoint, to a relative error of
        // the curvature times the squared separation (below 1e-12 here).
        let (dt, dp) = (
            crate::torus::shortest_diff(r.theta, p.theta),
            crate::torus::shortest_diff(r.phi, p.phi),
        );
        if dt.abs().max(dp.abs()) < 1e-6 {
            let a = inertia.a(p.phi + 0.5 * dp);
            let m = dt.abs().max(dp.abs());
            let (ut, up) = (dt / m, dp / m);
            let n = (a * ut * ut + inertia.jy() * up * up).sqrt();
            let v = [ut / n, up / n];
            let g = Geodesic {
                initial_velocity: v,
                final_velocity: v,
                length: (a * dt * dt + inertia.jy() * dp * dp).sqrt(),
                winding: [0, 0],
                displacement: [dt, dp],
                clairaut: a * v[0],
                family: Family::Flat,
            };
            return Ok((
                MinimalGeodesics {
                    distance: g.length,
                    geodesics: vec![g],
                    on_cut_locus: false,
                    margin: f64::INFINITY,
                },
                Vec::new(),
                f64::INFINITY,
            ));
        }
        return Err(super::error::GeometryError::NotConverged {
            what: "minimal geodesic search",
            iterations: 0,
            residual: 0.0,
        });
    }
    all.sort_by(|x, y| x.length.total_cmp(&y.length));
    let dist = all[0].length;
    let tol = TIE_TOLERANCE * dist.max(1.0);
    let mut mins: Vec<Geodesic> = Vec::new();
    let mut others: Vec<Geodesic> = Vec::new();
    for g in all {
        let new = mins
            .iter()
            .all(|m| distinct(inertia, p.phi, m.initial_velocity, g.initial_velocity));
        if !new {
            continue;
        }
        if g.length <= dist + tol {
            mins.push(g);
        } else if g.length < pruned {
            others.push(g);
        }
    }
    let competitor = others.first().map_or(pruned, |g| g.length.min(pruned));
    let on_cut = mins.len() >= 2;
    let margin = if on_cut { 0.0 } else { competitor - dist };
    Ok((
        MinimalGeodesics {
            distance: dist,
            geodesics: mins,
            on_cut_locus: on_cut,
            margin,
        },
        others,
        pruned,
    ))
}

/// The geodesic `g` from `from` sampled at `n` >= 2 points equally spaced in arc length
/// (unwrapped angles), built from the Clairaut quadrature of its family
/// ([`super::path::geodesic_path`]): it ends at the end lift `from + g.displacement` and its
/// length is `g.length`, however close to the separatrix the geodesic runs (an integration
/// forward from the rounded initial velocity cannot land there).
pub fn sample_path(inertia: &Inertia, from: Config, g: &Geodesic, n: usize) -> Result<Vec<Config>> {
    if g.length == 0.0 {
        return Ok(vec![from; n.max(2)]);
    }
    super::path::geodesic_path(inertia, from, g, n)
}

/// dist(p, r) (docs/theory.md (9)).
pub fn distance(inertia: &Inertia, p: Config, r: Config) -> Result<f64> {
    if inertia.is_flat() {
        check_finite(&[p.theta, p.phi, r.theta, r.phi], "point")?;
        return Ok(super::flat::flat_distance(inertia, p, r));
    }
    Ok(minimal_geodesics(inertia, p, r)?.distance)
}

#[cfg(test)]
mod tests;
