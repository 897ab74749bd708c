//! The bound families (n >= 1 turning points, leaving up or down): a solve in the root
//! variable v, warm-started by secant steps from a nearby solve.

use super::common::{CORRECTED_FTOL, FOLD_SLACK, ONE_STEP_FTOL, Recent};
use super::monotone::V_MAX;
use crate::geometry::clairaut::{Band, Param};
use crate::geometry::roots::brent_root;
use std::f64::consts::FRAC_PI_2;

/// Absolute tolerance on the bound-family root variable v (see [`solve_bound`]).
const V_TOL: f64 = 2e-16;

/// Solve the bound family with `turns` turning points (cell 0, |psi| < pi/2). Root variable v:
/// top = top_0 + (delta - top_0)(1 - e^-v), top_0 = delta max(sin^2 psi_p, sin^2 psi_t) (v = 0:
/// an end is the turning point; v -> infinity: the separatrix). `guess` = (v, d dtheta / dv) of
/// a nearby solve, `at_end` = (dtheta, L) at v = 0 if known. Returns (parameter, length, v,
/// d dtheta / dv at the root or NaN).
pub(crate) fn solve_bound(
    b: &Band,
    psi_p: f64,
    psi_t: f64,
    adt: f64,
    (turns, up): (u32, bool),
    guess: Option<(f64, f64)>,
    at_end: Option<(f64, f64)>,
) -> Option<(Param, f64, f64, f64)> {
    if adt == 0.0 || psi_p.abs() >= FRAC_PI_2 || psi_t.abs() >= FRAC_PI_2 {
        return None;
    }
    let sin2 = psi_p.sin().powi(2).max(psi_t.sin().powi(2));
    let cos2 = psi_p.cos().powi(2).min(psi_t.cos().powi(2));
    if cos2 <= 0.0 {
        return None;
    }
    let eval = |cp: Param| b.dtheta_length(cp, b.bound(cp, psi_p, psi_t, turns, up));
    let pv = |v: f64| Param::bound(b, sin2, cos2, v);
    let recent = Recent::new();
    let f = |v: f64| {
        let (d, l) = eval(pv(v));
        recent.note(v, d, l);
        d - adt
    };
    // (dtheta, L) at v = 0, where the parameter is the same for every (turns, up): the caller
    // may have it already
    let (d0, l0) = at_end.unwrap_or_else(|| eval(pv(0.0)));
    let f0 = d0 - adt;
    if f0 > 0.0 {
        return (f0 < FOLD_SLACK * adt.max(1.0)).then_some((pv(0.0), l0, 0.0, f64::NAN));
    }
    // Tolerance on v: where an end is near the turning point (v -> 0) dtheta can only be
    // resolved to the rounding of the turning-point offset k^2 - sin^2 psi = cos2 (1 - e^-v),
    // about ulp(k^2) ~ 1e-16 sin2 in absolute terms (sin2 <= 3/4 in the tau core; the separatrix
    // part uses k'^2, accurate to 1e-16 relative), i.e. ~2e-16 min(sin2 / cos2, 1) in v; without
    // it the iteration bisects through rounding noise down to 4 eps v.
    let v_tol = V_TOL * (sin2 / cos2).min(1.0);
    let ftol = CORRECTED_FTOL * adt;
    let finish = |v: f64| {
        let cp = pv(v);
        let (d, l) = recent.get(v).unwrap_or_else(|| eval(cp));
        // Where v is resolved only to the rounding noise (above), remove the residual to first
        // order: along the family dL = c d(dtheta) (first variation, both phi ends fixed).
        Some((cp, l - cp.s.sqrt() * (d - adt), v, recent.slope_near(v)))
    };
    // Warm start (root and slope of a nearby solve): secant steps from the guess while they stay
    // inside the bracket they build; else a bracket near the guess, else the cold bracket.
    let mut known = None;
    if let Some((g, slope0)) = guess
        && g > 0.0
        && g < V_MAX
        && slope0 > 0.0
        && slope0.is_finite()
    {
        let (mut lo, mut hi) = ((0.0, f0), (f64::INFINITY, f64::NAN));
        let (mut x, mut fx, mut slope) = (g, f(g), slope0);
        for _ in 0..6 {
            if fx <= 0.0 {
                lo = (x, fx)
            } else {
                hi = (x, fx)
            }
            if fx.abs() <= ftol {
                return finish(x);
            }
            let xn = x - fx / slope;
            if !(xn > lo.0 && xn < hi.0) {
                break;
            }
            if (xn - x).abs() <= v_tol + 4.0 * f64::EPSILON * x {
                return finish(x);
            }
            if fx.abs() <= ONE_STEP_FTOL * adt {
                // a last secant step without evaluating (the length to O(f^2) as in `finish`)
                let (d, l) = recent.get(x).unwrap_or_else(|| eval(pv(x)));
                let len = l - pv(x).s.sqrt() * (d - adt);
                return Some((pv(xn), len, xn, slope));
            }
            let fxn = f(xn);
            if fxn != fx {
                slope = (fxn - fx) / (xn - x);
            }
            (x, fx) = (xn, fxn);
            if !(slope > 0.0 && slope.is_finite()) {
                break;
            }
        }
        if fx <= 0.0 {
            lo = (x, fx)
        } else {
            hi = (x, fx)
        }
        if hi.0.is_finite() {
            known = Some((lo, hi));
        } else {
            known = bracket_near(&f, lo.0, f0);
        }
    }
    let ((v0, fv0), (v1, f1)) = match known {
        Some(br) => br,
        None => {
            let (mut v0, mut fv0) = (0.0, f0);
            let mut v1 = 1.0;
            let mut f1 = f(v1);
            while f1 <= 0.0 {
                if v1 > V_MAX {
                    return None;
                }
                // steps of 4 (a tight bracket for Brent) while v is moderate; beyond, where a
                // small jy needs v in the thousands, dtheta grows about linearly in v: aim at
                // the root from the last two values, at most 16-fold further
                let (vp, fp) = (v0, fv0);
                v0 = v1;
                fv0 = f1;
                let lin = if f1 > fp {
                    v1 - f1 * (v1 - vp) / (f1 - fp)
                } else {
                    f64::NAN
                };
                v1 = if v1 < 32.0 || !lin.is_finite() {
                    v1 + 4.0
                } else {
                    (1.1 * lin).clamp(v1 + 4.0, 16.0 * v1)
                };
                f1 = f(v1);
            }
            ((v0, fv0), (v1, f1))
        }
    };
    let (v, _) = brent_root(f, (v0, fv0), (v1, f1), v_tol, ftol, 200)?;
    finish(v)
}

/// A bracket ((v0, f <= 0), (v1, f > 0)) of the root of the increasing `f` on v >= 0 near a
/// guess g (the root of a nearby solve): steps of 2 % of g growing 4-fold away from g;
/// f(0) = `f0` <= 0 is known. None when g is unusable or no bracket is found in four steps
/// (the guess was poor: the cold bracketing takes over).
fn bracket_near(f: &impl Fn(f64) -> f64, g: f64, f0: f64) -> Option<((f64, f64), (f64, f64))> {
    if !(g > 0.0 && g < V_MAX) {
        return None;
    }
    let fg = f(g);
    let mut h = 0.02 * g;
    let (mut x, mut fx) = (g, fg);
    for _ in 0..4 {
        if fg <= 0.0 {
            let xn = x + h;
            let fxn = f(xn);
            if fxn > 0.0 {
                return Some(((x, fx), (xn, fxn)));
            }
            (x, fx) = (xn, fxn);
        } else {
            let xn = (x - h).max(0.0);
            let fxn = if xn == 0.0 { f0 } else { f(xn) };
            if fxn <= 0.0 {
                return Some(((xn, fxn), (x, fx)));
            }
            (x, fx) = (xn, fxn);
        }
        h *= 4.0;
    }
    None
}
