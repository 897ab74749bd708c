//! Injectivity radius of the DGT (docs/theory.md sections 7 and 10.7): i = min over p of dist(p, C(p)).
//!
//! The metric depends on phi only and is invariant under phi -> -phi and phi -> pi - phi
//! (a(phi) = A + D cos^2 phi), so p is reduced to theta = 0, phi in [0, pi/2]; the outer
//! minimum is a sampled Brent minimization of [`distance_to_cut_locus`].
//!
//! Also reported: the shortest closed geodesic, l = 2 pi min(sqrt(a_min), sqrt(jy)) (every
//! closed geodesic is non-contractible: along a geodesic theta is monotone unless c = 0, so it
//! cannot close in the universal cover; a closed curve winding (k, l) != 0 has length at least
//! 2 pi sqrt(a_min k^2 + jy l^2), attained for (1, 0) by the a_min parallel and for (0, 1) by a
//! meridian); Klingenberg's bound i >= min(pi / sqrt(K_max), l / 2), so i = l / 2 whenever
//! pi / sqrt(K_max) >= l / 2 (K_max > 0); and the article's estimate pi sqrt(jy).

use super::cut_locus::distance_to_cut_locus;
use super::error::Result;
use super::roots::sampled_min;
use crate::model::Inertia;
use crate::torus::Config;
use std::f64::consts::{FRAC_PI_2, PI};

/// Injectivity radius and the bounds it is compared with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectivityRadius {
    /// i(T2) = min over p of dist(p, C(p)).
    pub injectivity_radius: f64,
    /// A point p (theta = 0, phi in [0, pi/2]) where the minimum is attained.
    pub attained_at: Config,
    /// Length l of the shortest closed geodesic.
    pub shortest_closed_geodesic_length: f64,
    /// pi / sqrt(K_max) when K_max > 0 (conjugate-radius bound), else None.
    pub conjugate_radius_bound: Option<f64>,
    /// The article's estimate pi sqrt(jy) (half a meridian).
    pub article_estimate: f64,
}

/// l = 2 pi min(sqrt(a_min), sqrt(jy)) (kept for callers of this path; the value is
/// [`Inertia::shortest_closed_geodesic_length`], which the cut locus uses too).
pub fn shortest_closed_geodesic_length(inertia: &Inertia) -> f64 {
    inertia.shortest_closed_geodesic_length()
}

/// Compute the injectivity radius (see the module docs).
pub fn injectivity_radius(inertia: &Inertia) -> Result<InjectivityRadius> {
    let mut err = None;
    let mut f = |phi: f64| match distance_to_cut_locus(inertia, Config::new(0.0, phi)) {
        Ok((d, _)) => d,
        Err(e) => {
            err = Some(e);
            f64::INFINITY
        }
    };
    let (best_phi, best_d) = sampled_min(&mut f, 0.0, FRAC_PI_2, 7, 1e-8);
    let best = (best_phi, best_d);
    if let Some(e) = err {
        return Err(e);
    }
    let k_max = inertia.k_max();
    Ok(InjectivityRadius {
        injectivity_radius: best.1,
        attained_at: Config::new(0.0, best.0),
        shortest_closed_geodesic_length: inertia.shortest_closed_geodesic_length(),
        conjugate_radius_bound: (k_max > 0.0 && !inertia.is_flat()).then(|| PI / k_max.sqrt()),
        article_estimate: PI * inertia.jy().sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    #[test]
    fn flat_injectivity_radius_is_pi_min_sqrt_a_sqrt_jy() {
        for (iz, jx, jy) in [(1.0, 0.5, 3.0), (2.0, 1.0, 0.5)] {
            let i = Inertia::new(iz, jx, jy, jx).unwrap();
            let r = injectivity_radius(&i).unwrap();
            let want = PI * i.a(0.0).sqrt().min(jy.sqrt());
            assert!((r.injectivity_radius - want).abs() < 1e-9, "{r:?} {want}");
            assert!((r.shortest_closed_geodesic_length - 2.0 * want).abs() < 1e-12);
        }
    }

    #[test]
    fn figure10_injectivity_radius_is_half_the_unstable_parallel_not_pi_sqrt_jy() {
        // iz = 2, jz = 2, jx = 1, jy = 4: a_min = 3, a_max = 4, K_max = (1 - 3/4)/4 = 1/16.
        // Shortest closed geodesic: the unstable parallel phi = pi/2, l = 2 pi sqrt(3) = 10.883
        // < a meridian 2 pi sqrt(jy) = 4 pi. Klingenberg: i >= min(pi / sqrt(K_max), l/2) =
        // min(4 pi, pi sqrt 3) = l/2, and always i <= l/2, so i = pi sqrt(3) = 5.4414.
        // The article's estimate pi sqrt(jy) = 2 pi = 6.283 is NOT right here: it is half a
        // meridian, but the a_min parallel is shorter than a meridian (3 < jy = 4).
        let i = Inertia::figure10();
        let r = injectivity_radius(&i).unwrap();
        let l = r.shortest_closed_geodesic_length;
        assert!((l - TAU * 3f64.sqrt()).abs() < 1e-12);
        assert!((r.conjugate_radius_bound.unwrap() - 4.0 * PI).abs() < 1e-12);
        assert!((r.injectivity_radius - l / 2.0).abs() < 1e-8, "{r:?}");
        assert!((r.article_estimate - 2.0 * PI).abs() < 1e-15);
        assert!(r.injectivity_radius < r.article_estimate - 0.8);
        // attained on the unstable parallel
        assert!((r.attained_at.phi - FRAC_PI_2).abs() < 1e-3, "{r:?}");
    }
}
