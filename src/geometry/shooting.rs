//! Independent check of [`super::minimal`]: geodesic shooting. A fan of rays from p (fixed-step
//! RK4 on the geodesic equations) seeds Newton's method on (alpha, T), the initial direction
//! angle in the orthonormal frame and the length, using the variational equations
//! d(delta y)/dt = J(y) delta y for d y / d alpha, integrated with Dormand-Prince 5(4) at 1e-13.
//! Shares no code with the Clairaut quadratures.

use super::error::{GeometryError, Result};
use super::ode::dopri5;
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};
use nalgebra::{Matrix2, Vector2};

/// A geodesic found by shooting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShotGeodesic {
    /// Length of the geodesic.
    pub length: f64,
    /// Unit initial velocity [theta_dot, phi_dot].
    pub initial_velocity: [f64; 2],
    /// Unwrapped end point reached.
    pub end: [f64; 2],
}

fn rhs8(i: &Inertia, y: &[f64; 8]) -> [f64; 8] {
    let a = i.a(y[1]);
    let da = i.da(y[1]);
    let dda = i.dda(y[1]);
    let jy = i.jy();
    let (u, v) = (y[2], y[3]);
    let g = da / a; // a'/a
    let dg = (dda * a - da * da) / (a * a);
    let (_dth, dph, du, dv) = (y[4], y[5], y[6], y[7]);
    [
        u,
        v,
        -g * u * v,
        0.5 * da / jy * u * u,
        du,
        dv,
        -dg * u * v * dph - g * v * du - g * u * dv,
        0.5 * dda / jy * u * u * dph + da / jy * u * du,
    ]
}

fn init(i: &Inertia, p: Config, alpha: f64) -> [f64; 8] {
    let (sa, ca) = alpha.sin_cos();
    let ra = 1.0 / i.a(p.phi).sqrt();
    let rj = 1.0 / i.jy().sqrt();
    [
        p.theta,
        p.phi,
        ca * ra,
        sa * rj,
        0.0,
        0.0,
        -sa * ra,
        ca * rj,
    ]
}

/// Newton on (alpha, T) to hit the unwrapped target `tgt`. Returns the converged geodesic.
pub fn newton(
    i: &Inertia,
    p: Config,
    tgt: [f64; 2],
    mut alpha: f64,
    mut t: f64,
) -> Result<ShotGeodesic> {
    let mut res = f64::INFINITY;
    for it in 0..40 {
        let y = dopri5(
            |_, y| rhs8(i, y),
            0.0,
            t,
            init(i, p, alpha),
            1e-13,
            1e-13,
            1_000_000,
        )?;
        let r = [y[0] - tgt[0], y[1] - tgt[1]];
        res = (r[0] * r[0] + r[1] * r[1]).sqrt();
        if res < 1e-12 {
            let y0 = init(i, p, alpha);
            return Ok(ShotGeodesic {
                length: t,
                initial_velocity: [y0[2], y0[3]],
                end: [y[0], y[1]],
            });
        }
        // J = [[dtheta/dalpha, theta'], [dphi/dalpha, phi']]; the Newton step solves J d = -r
        let jac = Matrix2::new(y[4], y[2], y[5], y[3]);
        let det = jac.determinant();
        if det.abs() < 1e-300 || !det.is_finite() {
            break;
        }
        let Some(inv) = jac.try_inverse() else {
            break;
        };
        let step = -(inv * Vector2::from(r));
        let (mut da, mut dt) = (step[0], step[1]);
        let damp = (0.3 / da.abs().max(1e-300))
            .min(0.5 * t.max(0.1) / dt.abs().max(1e-300))
            .min(1.0);
        da *= damp;
        dt *= damp;
        alpha += da;
        t = (t + dt).max(1e-9);
        let _ = it;
    }
    Err(GeometryError::NotConverged {
        what: "shooting Newton",
        iterations: 40,
        residual: res,
    })
}

/// Shortest geodesic from p to r found by shooting with a fan of `fan` rays.
pub fn shoot_distance(i: &Inertia, p: Config, r: Config, fan: usize) -> Result<ShotGeodesic> {
    let dt0 = shortest_diff(r.theta, p.theta);
    let dp0 = shortest_diff(r.phi, p.phi);
    let metric = |d0: f64, d1: f64| (i.a_max() * d0 * d0 + i.jy() * d1 * d1).sqrt();
    let upper = metric(dt0, dp0);
    if upper == 0.0 {
        return Ok(ShotGeodesic {
            length: 0.0,
            initial_velocity: [0.0; 2],
            end: [p.theta, p.phi],
        });
    }
    let h = 0.02 * upper.clamp(0.2, 1.0);
    let nsteps = ((upper * 1.02) / h).ceil() as usize + 1;
    let tau_fan = std::f64::consts::TAU / fan as f64;
    // One RK4 ray: all local minima in t of the miss below the threshold (seeds), and the
    // global minimum (miss, t, target lift).
    let ray = |alpha: f64, seeds: &mut Vec<(f64, f64, [f64; 2], f64)>| -> (f64, f64, [f64; 2]) {
        let y8 = init(i, p, alpha);
        let mut y = [y8[0], y8[1], y8[2], y8[3]];
        let f = |y: &[f64; 4]| super::exp::geodesic_rhs(i, y);
        let miss = |y: &[f64; 4]| {
            let d0 = shortest_diff(y[0], r.theta);
            let d1 = shortest_diff(y[1], r.phi);
            (metric(d0, d1), [y[0] - d0, y[1] - d1])
        };
        let (mut prev2, mut prev1) = (f64::INFINITY, miss(&y).0);
        let mut prev_tgt = [0.0; 2];
        let mut gmin = (f64::INFINITY, 0.0, [0.0; 2]);
        for k in 1..=nsteps {
            let k1 = f(&y);
            let add = |a: &[f64; 4], b: &[f64; 4], c: f64| {
                [
                    a[0] + c * b[0],
                    a[1] + c * b[1],
                    a[2] + c * b[2],
                    a[3] + c * b[3],
                ]
            };
            let k2 = f(&add(&y, &k1, 0.5 * h));
            let k3 = f(&add(&y, &k2, 0.5 * h));
            let k4 = f(&add(&y, &k3, h));
            for m in 0..4 {
                y[m] += h / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
            }
            let (d, tgt) = miss(&y);
            let t = k as f64 * h;
            if d < gmin.0 {
                gmin = (d, t, tgt);
            }
            let thr = 4.0 * h + 1.5 * t * tau_fan;
            if prev1 <= prev2 && prev1 < d && prev1 < thr {
                seeds.push((t - h, alpha, prev_tgt, prev1));
            }
            prev2 = prev1;
            prev1 = d;
            prev_tgt = tgt;
        }
        gmin
    };
    let mut seeds: Vec<(f64, f64, [f64; 2], f64)> = Vec::new(); // (t, alpha, target, miss)
    let mut mins = Vec::with_capacity(fan);
    for j in 0..fan {
        let alpha = tau_fan * j as f64;
        let g = ray(alpha, &mut seeds);
        mins.push(g);
    }
    // Where rays diverge (near an unstable parallel) the fan can miss the target: refine every
    // local minimum in alpha of the closest approach with Brent's minimizer.
    for j in 0..fan {
        let (m0, m1, m2) = (
            mins[(j + fan - 1) % fan].0,
            mins[j].0,
            mins[(j + 1) % fan].0,
        );
        if m1 <= m0 && m1 <= m2 && m1 > 4.0 * h {
            let a0 = tau_fan * j as f64;
            let mut scratch = Vec::new();
            let (a, _) = super::roots::brent_min(
                |a| ray(a, &mut scratch).0,
                a0 - tau_fan,
                a0 + tau_fan,
                1e-6,
            );
            let g = ray(a, &mut seeds);
            seeds.push((g.1, a, g.2, g.0));
        }
    }
    seeds.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Option<ShotGeodesic> = None;
    let mut last_err = GeometryError::NotConverged {
        what: "shooting fan",
        iterations: fan,
        residual: f64::INFINITY,
    };
    for (t, alpha, tgt, miss) in seeds {
        // a seed this far past the best length cannot converge to a shorter geodesic
        if let Some(b) = &best
            && t - 2.0 * miss - 4.0 * h > b.length
        {
            break;
        }
        match newton(i, p, tgt, alpha, t.max(1e-6)) {
            Ok(g) => {
                if best.is_none_or(|b| g.length < b.length) {
                    best = Some(g);
                }
            }
            Err(e) => last_err = e,
        }
    }
    best.ok_or(last_err)
}
