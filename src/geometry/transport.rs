//! Parallel transport (docs/theory.md (20): dv^i/dtau = -Gamma^i_jk dsigma^j/dtau v^k) and holonomy
//! (docs/theory.md sections 6 and 10.5).
//!
//! In the orthonormal frame e1 = e_theta / sqrt(a), e2 = e_phi / sqrt(jy) the Levi-Civita
//! connection form of ds^2 = a dtheta^2 + jy dphi^2 is omega_12 = -(sqrt a)_phi / sqrt(jy) dtheta
//! (Cartan structure equations; do Carmo, "Riemannian Geometry", ch. 2), so a parallel vector
//! keeps its length and its frame angle alpha (from e1 towards e2, counter-clockwise) obeys
//!
//! ```text
//! d alpha = (sqrt a)'(phi) / sqrt(jy) dtheta = a'(phi) / (2 sqrt(a jy)) dtheta.
//! ```
//!
//! Along a straight coordinate segment (theta, phi) = p0 + tau (dtheta, dphi) this integrates in
//! closed form: delta alpha = (dtheta / dphi) (sqrt a(phi1) - sqrt a(phi0)) / sqrt(jy), evaluated
//! without cancellation as -D sin(phi0 + phi1) sinc(dphi) dtheta / ((sqrt a0 + sqrt a1) sqrt jy)
//! (and dtheta a'(phi0) / (2 sqrt(a jy)) when dphi = 0). The tests check it against Runge-Kutta
//! integration of (20) to 1e-12. For a closed path the total rotation is the holonomy angle;
//! by Stokes it equals the integral of K dA over the enclosed region for a counter-clockwise
//! contractible loop (K = -(sqrt a)'' / (jy sqrt a), docs/theory.md (T5), section 4), which the tests check.
//! Along a geodesic the tangent is parallel, so a vector keeps its angle to the tangent.

use super::error::{GeometryError, Result, check_finite};
use super::log::frame_angle;
use super::minimal::minimal_geodesics;
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};

/// Result of a transport.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transported {
    /// The transported vector [theta_dot, phi_dot] at the end point.
    pub vector: [f64; 2],
    /// Total rotation of the frame angle along the path (radians, unwrapped, CCW positive).
    pub rotation: f64,
    /// The holonomy angle when the path is closed on the torus (end = start mod 2 pi).
    pub holonomy_angle: Option<f64>,
}

/// Frame rotation along the straight coordinate segment p0 -> p1 (unwrapped angles).
pub fn segment_rotation(inertia: &Inertia, p0: Config, p1: Config) -> f64 {
    let dth = p1.theta - p0.theta;
    let dph = p1.phi - p0.phi;
    let (a0, a1) = (inertia.a(p0.phi), inertia.a(p1.phi));
    let sinc = if dph.abs() < 1e-8 {
        1.0 - dph * dph / 6.0
    } else {
        dph.sin() / dph
    };
    -inertia.cap_d() * (p0.phi + p1.phi).sin() * sinc * dth
        / ((a0.sqrt() + a1.sqrt()) * inertia.jy().sqrt())
}

fn rotate(inertia: &Inertia, phi0: f64, phi1: f64, v: [f64; 2], alpha: f64) -> [f64; 2] {
    let e = [inertia.a(phi0).sqrt() * v[0], inertia.jy().sqrt() * v[1]];
    let (s, c) = alpha.sin_cos();
    let f = [c * e[0] - s * e[1], s * e[0] + c * e[1]];
    [f[0] / inertia.a(phi1).sqrt(), f[1] / inertia.jy().sqrt()]
}

fn closed(path: &[Config]) -> bool {
    let (a, b) = (path[0], path[path.len() - 1]);
    path.len() >= 2
        && path.windows(2).any(|w| w[0] != w[1])
        && shortest_diff(a.theta, b.theta).abs() < 1e-12
        && shortest_diff(a.phi, b.phi).abs() < 1e-12
}

/// Transport `v` (at path[0]) along the polyline `path` of straight coordinate segments.
pub fn transport_along_path(
    inertia: &Inertia,
    path: &[Config],
    v: [f64; 2],
) -> Result<Transported> {
    if path.is_empty() {
        return Err(GeometryError::InvalidArgument { what: "empty path" });
    }
    check_finite(&v, "vector")?;
    for p in path {
        check_finite(&[p.theta, p.phi], "path point")?;
    }
    let rotation: f64 = path
        .windows(2)
        .map(|w| segment_rotation(inertia, w[0], w[1]))
        .sum();
    let end = path[path.len() - 1];
    Ok(Transported {
        vector: rotate(inertia, path[0].phi, end.phi, v, rotation),
        rotation,
        holonomy_angle: closed(path).then_some(rotation),
    })
}

/// Holonomy angle of a closed path (CCW positive); error when the path is not closed.
pub fn holonomy(inertia: &Inertia, path: &[Config]) -> Result<f64> {
    transport_along_path(inertia, path, [1.0, 0.0])?
        .holonomy_angle
        .ok_or(GeometryError::InvalidArgument {
            what: "path is not closed",
        })
}

/// Transport `v` from `from` to `to` along the minimal geodesic chosen by the log map's
/// tie-break. The rotation reported is the change of the tangent's frame angle, in (-pi, pi].
pub fn transport_along_geodesic(
    inertia: &Inertia,
    from: Config,
    to: Config,
    v: [f64; 2],
) -> Result<Transported> {
    check_finite(&v, "vector")?;
    let m = minimal_geodesics(inertia, from, to)?;
    let g = m
        .geodesics
        .iter()
        .min_by(|x, y| {
            frame_angle(inertia, from.phi, x.initial_velocity).total_cmp(&frame_angle(
                inertia,
                from.phi,
                y.initial_velocity,
            ))
        })
        .expect("at least one geodesic");
    if g.length == 0.0 {
        return Ok(Transported {
            vector: v,
            rotation: 0.0,
            holonomy_angle: None,
        });
    }
    let a0 = frame_angle(inertia, from.phi, g.initial_velocity);
    let a1 = frame_angle(inertia, to.phi, g.final_velocity);
    let rotation = crate::torus::wrap_pi(a1 - a0);
    Ok(Transported {
        vector: rotate(inertia, from.phi, to.phi, v, rotation),
        rotation,
        holonomy_angle: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ode::dopri5;
    use crate::geometry::quad::integrate;
    use crate::geometry::testutil::{Rng, test_inertias};
    use crate::model::{christoffel, gaussian_curvature};
    use proptest::prelude::*;

    fn g(i: &Inertia, phi: f64, v: [f64; 2]) -> f64 {
        i.a(phi) * v[0] * v[0] + i.jy() * v[1] * v[1]
    }

    /// Direct RK integration of (20) along a segment.
    fn rk_transport(i: &Inertia, p0: Config, p1: Config, v: [f64; 2]) -> [f64; 2] {
        let d = [p1.theta - p0.theta, p1.phi - p0.phi];
        dopri5(
            |t, y: &[f64; 2]| {
                let ch = christoffel(i, p0.phi + t * d[1]);
                let gm = ch.contract(d, *y);
                [-gm[0], -gm[1]]
            },
            0.0,
            1.0,
            v,
            1e-14,
            1e-14,
            1_000_000,
        )
        .unwrap()
    }

    #[test]
    fn closed_form_matches_runge_kutta_integration_of_20_to_1e12() {
        for (_, i) in test_inertias() {
            let mut rng = Rng(5);
            for _ in 0..40 {
                let p0 = Config::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0));
                let p1 = Config::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0));
                let v = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
                let a = transport_along_path(&i, &[p0, p1], v).unwrap().vector;
                let b = rk_transport(&i, p0, p1, v);
                assert!(
                    (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                    "{a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn flat_transport_is_euclidean_and_parallel_circuit_rotates() {
        let f = Inertia::new(1.0, 0.5, 2.0, 0.5).unwrap();
        let t = transport_along_path(
            &f,
            &[Config::new(0.0, 0.1), Config::new(3.0, 2.0)],
            [0.3, -0.2],
        )
        .unwrap();
        assert!((t.vector[0] - 0.3).abs() < 1e-15 && (t.vector[1] + 0.2).abs() < 1e-15);
        // once around the parallel phi = 0.7: rotation 2 pi a'(phi) / (2 sqrt(a jy))
        let i = Inertia::figure10();
        let path = [
            Config::new(0.0, 0.7),
            Config::new(std::f64::consts::TAU, 0.7),
        ];
        let h = holonomy(&i, &path).unwrap();
        let want = std::f64::consts::TAU * i.da(0.7) / (2.0 * (i.a(0.7) * i.jy()).sqrt());
        assert!((h - want).abs() < 1e-14);
    }

    #[test]
    fn small_loop_holonomy_is_integral_of_k_da_counter_clockwise() {
        for (_, i) in test_inertias() {
            for &(t0, f0) in &[(0.3, 0.2), (1.0, 1.2), (2.0, -0.7)] {
                let h = 1e-2;
                let sq = [
                    Config::new(t0, f0),
                    Config::new(t0 + h, f0),
                    Config::new(t0 + h, f0 + h),
                    Config::new(t0, f0 + h),
                    Config::new(t0, f0),
                ];
                let hol = holonomy(&i, &sq).unwrap();
                let kda = h * integrate(f0, f0 + h, 1.0, |p| {
                    gaussian_curvature(&i, p) * (i.a(p) * i.jy()).sqrt()
                });
                // exact by Stokes (the closed form is exact per segment); leading order check
                assert!((hol - kda).abs() < 1e-12 * h * h + 1e-14, "{hol} {kda}");
                // clockwise loop: opposite sign
                let rev: Vec<Config> = sq.iter().rev().copied().collect();
                assert!((holonomy(&i, &rev).unwrap() + hol).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn transport_along_geodesic_carries_the_tangent_to_the_tangent() {
        // The tangent of a geodesic is parallel: transporting log_q(r) along the minimal
        // geodesic must give the velocity on arrival, computed independently by exp (ODE).
        for (_, i) in test_inertias() {
            let mut rng = Rng(8);
            for _ in 0..if cfg!(debug_assertions) { 5 } else { 50 } {
                let q = Config::new(rng.uniform(0.0, 6.2), rng.uniform(0.0, 6.2));
                let r = Config::new(rng.uniform(0.0, 6.2), rng.uniform(0.0, 6.2));
                let l = crate::geometry::log::log(&i, q, r).unwrap();
                if l.near_cut_locus {
                    continue;
                }
                let t = transport_along_geodesic(&i, q, r, l.velocity).unwrap();
                let e = crate::geometry::exp::exp(&i, q, l.velocity, 1.0).unwrap();
                for k in 0..2 {
                    assert!(
                        (t.vector[k] - e.end_velocity[k]).abs() < 1e-9,
                        "{t:?} {e:?}"
                    );
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(debug_assertions) { 64 } else { 512 }))]
        #[test]
        fn transport_preserves_g_v_v(t0 in -7.0f64..7.0, f0 in -7.0f64..7.0, t1 in -7.0f64..7.0, f1 in -7.0f64..7.0,
                                      t2 in -7.0f64..7.0, f2 in -7.0f64..7.0, v0 in -2.0f64..2.0, v1 in -2.0f64..2.0) {
            let i = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
            let path = [Config::new(t0, f0), Config::new(t1, f1), Config::new(t2, f2)];
            let r = transport_along_path(&i, &path, [v0, v1]).unwrap();
            let (n0, n1) = (g(&i, f0, [v0, v1]), g(&i, f2, r.vector));
            prop_assert!((n0 - n1).abs() <= 1e-12 * n0.max(1e-300));
        }
    }
}
