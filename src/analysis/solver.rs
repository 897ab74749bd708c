//! Numerical kernels of the equilibrium analysis: a Levenberg-Marquardt/Newton solver for grad V = 0
//! and the continuation that follows a curve of degenerate critical points.

use super::linalg::{mat2, solve2, sym_eigen};
use super::types::{CriticalCurve, EquilibriumKind};
use crate::control::Potential;
use crate::torus::{shortest_diff, wrap_2pi};
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::TAU;

/// Euclidean norm of a 2-vector.
pub(crate) fn norm2(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// Max-norm distance on the torus: the larger |shortest_diff| of the two coordinates (rad).
pub(crate) fn torus_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    shortest_diff(a[0], b[0])
        .abs()
        .max(shortest_diff(a[1], b[1]).abs())
}

/// Levenberg-Marquardt on grad V = 0 with Jacobian H (H symmetric):
/// delta = -(H^2 + mu I)^-1 H g, mu -> 0 on success (quadratic Newton convergence at nondegenerate
/// points), mu grows on failure (robust at singular H). Returns the end point if |g| <= tol.
pub(crate) fn solve<F: Fn([f64; 2]) -> Potential>(
    f: &F,
    q: [f64; 2],
    tol: f64,
    scale: f64,
) -> Option<[f64; 2]> {
    solve_lm(f, q, tol, scale)
}

/// Largest pure Newton step of [`solve_polished`] (rad): longer ones are cut to this length.
const POLISH_MAX_STEP: f64 = 0.5;

/// Newton steps of [`solve_polished`] below this (rad) have converged to rounding.
const POLISH_STEP_TOL: f64 = 1e-13;

/// [`solve`], then pure Newton steps q -= H^-1 g while they shrink: |g| <= tol does not locate
/// a critical point whose Hessian has an eigenvalue far below the scale (a target 1e-6 from the
/// zenith: eigenvalues ~4e-12 and 4), because the gradient along that eigenvector is below tol
/// on a whole valley; Newton steps resolve it to rounding. Returns the point and the length of
/// the last Newton step (its position uncertainty, rad): 0 when the gradient vanished, large when
/// Newton did not settle (a degenerate point), and the LM point then. Where LM itself stalls
/// (in such a valley |g| cannot decrease along it faster than the valley bends), the Newton
/// steps start from the seed.
pub(crate) fn solve_polished<F: Fn([f64; 2]) -> Potential>(
    f: &F,
    seed: [f64; 2],
    tol: f64,
    scale: f64,
) -> Option<([f64; 2], f64)> {
    let lm = solve_lm(f, seed, tol, scale);
    let mut q = lm.unwrap_or(seed);
    let mut last = f64::INFINITY;
    for _ in 0..100 {
        let p = f(q);
        let g = Vector2::from(p.gradient);
        if g == Vector2::zeros() {
            return Some((q, 0.0));
        }
        let Some(step) = solve2(&mat2(p.hessian), g) else {
            break;
        };
        let len = step.norm();
        if !len.is_finite() {
            break;
        }
        if len <= POLISH_STEP_TOL || (len >= last && last <= 1e3 * POLISH_STEP_TOL) {
            // converged (or at the rounding floor): the last step is the uncertainty
            let q1 = [q[0] - step[0], q[1] - step[1]];
            return (norm2(f(q1).gradient) <= tol).then_some((q1, len.min(last)));
        }
        let k = if len > POLISH_MAX_STEP {
            POLISH_MAX_STEP / len
        } else {
            1.0
        };
        q = [q[0] - k * step[0], q[1] - k * step[1]];
        last = len;
    }
    // Newton did not settle: a degenerate point (or a flat valley); the LM point, uncertain
    lm.map(|q0| (q0, f64::INFINITY))
}

fn solve_lm<F: Fn([f64; 2]) -> Potential>(
    f: &F,
    mut q: [f64; 2],
    tol: f64,
    scale: f64,
) -> Option<[f64; 2]> {
    let mut p = f(q);
    let mut mu = 1e-6 * scale * scale;
    for _ in 0..200 {
        let g = p.gradient;
        if norm2(g) <= tol {
            return Some(q);
        }
        // A = H^2 + mu I, rhs = H g (H symmetric: H^2 = H^T H, the Gauss-Newton matrix).
        let h = mat2(p.hessian);
        let a = h * h + Matrix2::identity() * mu;
        let Some(step) = solve2(&a, h * Vector2::from(g)) else {
            mu = mu.max(1e-300) * 10.0;
            continue;
        };
        let mut d = [-step[0], -step[1]];
        let len = norm2(d);
        if len > 0.5 {
            d = [d[0] * 0.5 / len, d[1] * 0.5 / len];
        }
        let trial = [q[0] + d[0], q[1] + d[1]];
        let pt = f(trial);
        if norm2(pt.gradient) < norm2(g) {
            q = trial;
            p = pt;
            mu *= 0.01;
        } else {
            mu = mu.max(1e-12 * scale * scale) * 10.0;
            if mu > 1e12 * scale * scale {
                return None;
            }
        }
    }
    (norm2(p.gradient) <= tol).then_some(q)
}

/// Follow the critical set through the degenerate critical point `start` along the Hessian's kernel:
/// predict q + h v, correct with [`solve`], repeat, until the curve closes (back within h of the
/// start after leaving it) or ends. None when no step from `start` stays critical (an isolated
/// degenerate point).
pub(crate) fn trace_curve<F: Fn([f64; 2]) -> Potential>(
    f: &F,
    start: [f64; 2],
    tol: f64,
    zero: f64,
    scale: f64,
    h: f64,
) -> Option<CriticalCurve> {
    let kernel = |q: [f64; 2]| -> Option<[f64; 2]> {
        let e = sym_eigen(f(q).hessian);
        if e.values[0].abs() <= zero {
            Some(e.vectors[0])
        } else if e.values[1].abs() <= zero {
            Some(e.vectors[1])
        } else {
            None
        }
    };
    let max_steps = (8.0 * TAU / h).ceil() as usize;
    let mut branches: Vec<(Vec<[f64; 2]>, bool, f64)> = Vec::new();
    for sign in [1.0, -1.0] {
        let mut pts = vec![start];
        let mut q = start;
        let mut dir = kernel(start)?;
        dir = [sign * dir[0], sign * dir[1]];
        let mut closed = false;
        let mut length = 0.0;
        for step in 0..max_steps {
            let pred = [q[0] + h * dir[0], q[1] + h * dir[1]];
            let Some(next) = solve(f, pred, tol, scale) else {
                break;
            };
            let moved = [next[0] - q[0], next[1] - q[1]];
            let len = norm2(moved);
            // The corrector must not jump back or far: stay on this branch.
            if len < 0.5 * h || len > 2.0 * h {
                break;
            }
            let Some(mut nd) = kernel(next) else { break };
            if nd[0] * dir[0] + nd[1] * dir[1] < 0.0 {
                nd = [-nd[0], -nd[1]];
            }
            length += len;
            q = next;
            dir = nd;
            if step >= 2 && torus_dist(q, start) < 0.75 * h {
                closed = true;
                break;
            }
            pts.push([wrap_2pi(q[0]), wrap_2pi(q[1])]);
        }
        if pts.len() == 1 && !closed {
            branches.push((pts, false, 0.0));
            continue;
        }
        if closed {
            return Some(CriticalCurve {
                value: 0.0,
                points: pts,
                closed: true,
                length: length + 0.0,
                normal_eigenvalue: 0.0,
                kind: EquilibriumKind::Degenerate,
                gimbal_lock: false,
            });
        }
        branches.push((pts, false, length));
    }
    // Open curve: join the two branches (reverse the backward one).
    let (fwd, _, lf) = branches[0].clone();
    let (bwd, _, lb) = branches[1].clone();
    if fwd.len() == 1 && bwd.len() == 1 {
        return None;
    }
    let mut points: Vec<[f64; 2]> = bwd.into_iter().skip(1).rev().collect();
    points.extend(fwd);
    Some(CriticalCurve {
        value: 0.0,
        points,
        closed: false,
        length: lf + lb,
        normal_eigenvalue: 0.0,
        kind: EquilibriumKind::Degenerate,
        gimbal_lock: false,
    })
}
