//! Critical points of a control potential on T2 (see the module docs of [`crate::analysis`]).

use super::linalg::{mat2, sym_eigen};
use super::solver::{norm2, solve_polished, torus_dist, trace_curve};
use super::types::{
    AnalysisError, AnalysisOptions, CriticalCurve, Equilibrium, EquilibriumKind, EquilibriumReport,
    TORUS_BETTI,
};
use crate::control::{Controller, Potential, RefSample};
use crate::torus::wrap_2pi;
use std::f64::consts::TAU;

/// Resolution (rad) of the coordinates in the order of the reported equilibria: far above the
/// rounding of a converged critical point, far below [`AnalysisOptions::dedup_distance`].
const SORT_QUANTUM: f64 = 1e-9;

/// The analysis for a controller with a smooth potential (pointing, augmented_pd) and reference r.
pub fn controller_equilibria(
    controller: &dyn Controller,
    r: &RefSample,
    opts: &AnalysisOptions,
) -> Result<EquilibriumReport, AnalysisError> {
    if !controller.has_smooth_potential() || controller.potential([0.0; 2], r).is_none() {
        return Err(AnalysisError::NoSmoothPotential {
            controller: controller.name(),
        });
    }
    find_equilibria(|q| controller.potential(q, r).expect("checked above"), opts)
}

/// Find and classify every critical point of the smooth potential `f` on T2.
pub fn find_equilibria<F: Fn([f64; 2]) -> Potential>(
    f: F,
    opts: &AnalysisOptions,
) -> Result<EquilibriumReport, AnalysisError> {
    if opts.grid < 4 {
        return Err(AnalysisError::BadOption {
            name: "grid",
            value: opts.grid as f64,
        });
    }
    for (name, value) in [
        ("gradient_tol", opts.gradient_tol),
        ("dedup_distance", opts.dedup_distance),
        ("degenerate_tol", opts.degenerate_tol),
        ("curve_step", opts.curve_step),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(AnalysisError::BadOption { name, value });
        }
    }
    let n = opts.grid;
    let seeds: Vec<[f64; 2]> = (0..n * n)
        .map(|k| {
            [
                TAU * (k / n) as f64 / n as f64,
                TAU * (k % n) as f64 / n as f64,
            ]
        })
        .collect();
    let mut scale: f64 = 0.0;
    for &s in &seeds {
        let p = f(s);
        // the Frobenius norm of the Hessian
        scale = scale.max(norm2(p.gradient)).max(mat2(p.hessian).norm());
    }
    if scale == 0.0 {
        scale = 1.0;
    }
    let tol = opts.gradient_tol * scale;
    let zero = opts.degenerate_tol * scale;

    // (point, Newton residual), the better-resolved point kept when two coincide
    let mut found: Vec<([f64; 2], f64)> = Vec::new();
    for &s in &seeds {
        if let Some((q, res)) = solve_polished(&f, s, tol, scale) {
            let q = [wrap_2pi(q[0]), wrap_2pi(q[1])];
            match found
                .iter_mut()
                .find(|(p, _)| torus_dist(*p, q) < opts.dedup_distance)
            {
                Some(e) if res < e.1 => *e = (q, res),
                Some(_) => {}
                None => found.push((q, res)),
            }
        }
    }

    // An eigenvalue is zero when it is within the uncertainty of the computed Hessian: rounding
    // (degenerate_tol x scale) plus the change of H over the point's position uncertainty, the
    // last Newton step, at the rate scale per radian (potentials with a few oscillations per
    // turn). Scaled so, a target 1e-6 from the zenith (eigenvalues ~4e-12 against 4) is
    // nondegenerate and only the exact zenith is degenerate.
    let zero_at = |res: f64| zero + scale * res;
    let classify = |q: [f64; 2], res: f64| {
        let p = f(q);
        let e = sym_eigen(p.hessian);
        let z = zero_at(res);
        let degenerate = e.values.iter().any(|&l| l.abs() <= z);
        // Nondegenerate: the index is the number of negative eigenvalues. Degenerate: of those
        // clearly negative at the accuracy of the gradient test (never one of the other sign).
        let z_index = z.min(zero + tol);
        let index = e.values.iter().filter(|&&l| l < -z_index).count();
        (p, e, index, degenerate)
    };

    let mut equilibria = Vec::new();
    let mut degenerate_points = Vec::new();
    for &(q, res) in &found {
        let (p, e, index, degenerate) = classify(q, res);
        let kind = if degenerate {
            EquilibriumKind::Degenerate
        } else {
            [
                EquilibriumKind::Stable,
                EquilibriumKind::Saddle,
                EquilibriumKind::Unstable,
            ][index]
        };
        let eq = Equilibrium {
            q,
            value: p.value,
            morse_index: index,
            hessian_eigenvalues: e.values,
            kind,
            gimbal_lock: q[1].cos().abs() < 1e-9,
        };
        if degenerate {
            degenerate_points.push(eq)
        } else {
            equilibria.push(eq)
        }
    }

    // Continuation along the kernel of the Hessian from each degenerate point not yet on a curve.
    let mut curves: Vec<CriticalCurve> = Vec::new();
    for d in &degenerate_points {
        if curves.iter().any(|c| {
            c.points
                .iter()
                .any(|&p| torus_dist(p, d.q) < opts.curve_step)
        }) {
            continue;
        }
        // along a curve the corrector stops at |g| <= tol: the kernel eigenvalue is resolved to
        // about tol (position error tol / scale, H changing at scale per radian)
        let zero_curve = zero + tol;
        match trace_curve(&f, d.q, tol, zero_curve, scale, opts.curve_step) {
            Some(mut c) => {
                let e = sym_eigen(f(d.q).hessian);
                let normal = if e.values[0].abs() <= zero_curve {
                    e.values[1]
                } else {
                    e.values[0]
                };
                c.normal_eigenvalue = normal;
                c.kind = if normal > zero_curve {
                    EquilibriumKind::Stable
                } else if normal < -zero_curve {
                    EquilibriumKind::Unstable
                } else {
                    EquilibriumKind::Degenerate
                };
                c.value = d.value;
                c.gimbal_lock = c.points.iter().all(|p| p[1].cos().abs() < 1e-6);
                curves.push(c);
            }
            None => equilibria.push(*d),
        }
    }

    // Coordinates enter the order quantized to SORT_QUANTUM: points with the same theta up to
    // rounding (e.g. the gimbal-lock saddles at phi = pi/2 and 3 pi/2) are ordered by phi, not by
    // the last bits of the solver's iterate.
    let grid = |x: f64| (x / SORT_QUANTUM).round() as i64;
    equilibria.sort_by_key(|e| {
        (
            e.kind == EquilibriumKind::Degenerate,
            e.morse_index,
            grid(e.q[0]),
            grid(e.q[1]),
        )
    });
    let mut counts = [0; 3];
    for e in equilibria
        .iter()
        .filter(|e| e.kind != EquilibriumKind::Degenerate)
    {
        counts[e.morse_index] += 1;
    }
    let morse_function = curves.is_empty()
        && equilibria
            .iter()
            .all(|e| e.kind != EquilibriumKind::Degenerate);
    let [b0, b1, b2] = TORUS_BETTI.map(|b| b as i64);
    let [c0, c1, c2] = counts.map(|c| c as i64);
    let holds = c0 >= b0 && c1 - c0 >= b1 - b0 && c2 - c1 + c0 == b2 - b1 + b0;
    Ok(EquilibriumReport {
        equilibria,
        non_isolated: curves,
        counts,
        betti_numbers: TORUS_BETTI,
        morse_function,
        morse_inequalities_hold: morse_function.then_some(holds),
    })
}
