//! The monotone-arc family (phi monotone: crossing, or bound without turning point): safeguarded
//! Newton in the crossing regime, bracketing Brent solves near the separatrix and the fold.

use super::common::{CORRECTED_FTOL, FOLD_SLACK, ONE_STEP_FTOL, Recent, monotone_smax};
use crate::geometry::clairaut::{Band, Param};
use crate::geometry::roots::brent_root;
use std::f64::consts::FRAC_PI_2;

/// Largest separatrix variable v (eps = a_min e^-v) searched. The theta advance near the
/// separatrix grows like sqrt(jy / delta) v, so a target advance X needs v ~ X sqrt(delta / jy):
/// up to ~2e4 for inertias in [1e-3, 1e3]; this leaves a wide margin (the integrals cost the
/// same at any v, see [`Band::edge`](crate::geometry::clairaut::Band)).
pub(super) const V_MAX: f64 = 1e7;

/// Safeguarded Newton on c for a monotone arc whose root lies in the crossing regime, where
/// dtheta(c) = sqrt(jy) c I1(c^2) is smooth with d dtheta / dc = sqrt(jy) (I1 + 2 c^2 J),
/// J = dI1/ds ([`Band::crossing_half3`]). Seeded by the constant-a model; bisection keeps it in
/// the bracket. None when the root is not safely in the crossing regime (near the separatrix
/// or beyond): the bracketing solvers of [`solve_monotone`] take over.
fn newton_monotone(
    b: &Band,
    psi_p: f64,
    psi_t: f64,
    adt: f64,
    s_end: f64,
    seed: Option<f64>,
) -> Option<(Param, f64)> {
    let am = 0.25 * (b.a(psi_p) + b.a(psi_t) + 2.0 * b.a(0.5 * (psi_p + psi_t)));
    let dps = psi_t - psi_p;
    let s0 = am * am * adt * adt / (b.jy * dps * dps + am * adt * adt);
    let s_cap = s_end.min(b.a_min);
    if s0 >= 0.98 * s_cap {
        return None;
    }
    let (mut lo, mut hi) = (0.0, s_cap.sqrt());
    // a warm start (the root of a nearby solve) when it lies in the crossing regime, else the
    // root of a low-order quadrature model, started from the constant-a one
    let s0 = match seed.filter(|&g| g > 0.0 && g < 0.98 * s_cap) {
        Some(g) => g,
        None => model_root(b, psi_p, psi_t, adt, s_cap, s0),
    };
    let mut c = s0.sqrt();
    for _ in 0..16 {
        let cp = Param::from_s(b, c * c);
        if cp.eps <= 1e-6 * b.a_min {
            return None;
        }
        let i = b.crossing_monotone3(cp, psi_p, psi_t);
        let f = b.sqrt_jy() * c * i.0 - adt;
        // length at the target (first-order residual correction, see CORRECTED_FTOL)
        let len = b.sqrt_jy() * (cp.s * i.0 + i.1) - c * f;
        // i.2 = eps dI1/ds (see [`crate::geometry::clairaut::Triple`])
        let df = b.sqrt_jy() * (i.0 + 2.0 * c * c * i.2 / cp.eps);
        let mut cn = c - f / df;
        if f.abs() <= CORRECTED_FTOL * adt {
            // the length is corrected to O(f^2); the Newton step does the same for c (the
            // direction), for free
            let c1 = if (cn - c).abs() <= 1e-9 * c { cn } else { c };
            return Some((Param::from_s(b, c1 * c1), len));
        }
        if f < 0.0 {
            lo = c
        } else {
            hi = c
        }
        if !(cn > lo && cn < hi) {
            cn = 0.5 * (lo + hi);
        } else if f.abs() <= ONE_STEP_FTOL * adt {
            // the last Newton step leaves a residual O(f^2): take it without evaluating again
            return Some((Param::from_s(b, cn * cn), len));
        }
        if hi - lo <= 4.0 * f64::EPSILON * hi {
            return Some((cp, len));
        }
        c = cn;
    }
    None
}

/// The root s of a model of the monotone arc's theta advance in the crossing regime: I1(s) =
/// int dpsi / (sqrt(a) sqrt(a - s)) by 16-point Gauss-Legendre on each piece of [psi_p, psi_t]
/// between multiples of pi/2 (a is symmetric about them, so the whole pieces share one sum),
/// solved by safeguarded Newton from `s0`. A seed only: the solve meets its tolerance from any
/// start. Where the model's iteration does not settle it returns `s0`.
fn model_root(b: &Band, psi_p: f64, psi_t: f64, adt: f64, s_cap: f64, s0: f64) -> f64 {
    use crate::geometry::quad::{W16 as W, X16 as X};
    let (lo, hi) = (psi_p.min(psi_t), psi_p.max(psi_t));
    // (a, weight / sqrt(a)) at the nodes
    let mut nodes = [(0.0, 0.0); 48];
    let mut n = 0;
    let mut piece = |u: f64, v: f64, times: f64| {
        if v <= u || times <= 0.0 {
            return;
        }
        let (m, h) = (0.5 * (u + v), 0.5 * (v - u));
        for (x, w) in X.iter().zip(W) {
            for psi in [m - h * x, m + h * x] {
                let a = b.a(psi);
                nodes[n] = (a, times * h * w / a.sqrt());
                n += 1;
            }
        }
    };
    let q = FRAC_PI_2;
    let (k0, k1) = ((lo / q).ceil(), (hi / q).floor());
    if k0 > k1 {
        piece(lo, hi, 1.0);
    } else {
        piece(lo, k0 * q, 1.0);
        piece(0.0, q, k1 - k0);
        piece(k1 * q, hi, 1.0);
    }
    let nodes = &nodes[..n];
    let sj = b.sqrt_jy();
    let (mut c_lo, mut c_hi) = (0.0, s_cap.sqrt());
    let mut c = s0.sqrt();
    for _ in 0..30 {
        let s = c * c;
        let (mut i1, mut j) = (0.0, 0.0);
        for &(a, w) in nodes {
            let r = 1.0 / (a - s);
            let f = w * r.sqrt();
            i1 += f;
            j += 0.5 * f * r;
        }
        let g = sj * c * i1 - adt;
        // a seed: the model itself is 1e-5 to 1e-2 off, so no need to resolve it further
        if g.abs() <= 1e-8 * adt {
            return s;
        }
        if g < 0.0 {
            c_lo = c
        } else {
            c_hi = c
        }
        let cn = c - g / (sj * (i1 + 2.0 * s * j));
        c = if cn > c_lo && cn < c_hi {
            cn
        } else {
            0.5 * (c_lo + c_hi)
        };
        if c_hi - c_lo <= 1e-15 * c_hi {
            return c * c;
        }
    }
    s0
}

/// Safeguarded Newton in v (eps = a_min e^-v) for a monotone arc through an a_min parallel,
/// in the crossing regime for every finite v. dtheta grows about linearly in v near the
/// separatrix, with d dtheta / dv = eps d dtheta / ds = sqrt(jy) (eps I1 + 2 s K) / (2 c),
/// K = eps J ([`Band::crossing_monotone3`]: finite for any v); bisection (or doubling while no
/// upper end is known) keeps it in the bracket. None lets the bracketing solver take over.
fn newton_monotone_v(b: &Band, psi_p: f64, psi_t: f64, adt: f64, v0: f64) -> Option<(Param, f64)> {
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut v = v0;
    for _ in 0..24 {
        let cp = Param::crossing_v(b, v);
        if !(cp.eps > 0.0 && cp.s > 0.0) {
            return None;
        }
        let i = b.crossing_monotone3(cp, psi_p, psi_t);
        let c = cp.s.sqrt();
        let f = b.sqrt_jy() * c * i.0 - adt;
        let len = b.sqrt_jy() * (cp.s * i.0 + i.1) - c * f;
        if f.abs() <= CORRECTED_FTOL * adt {
            return Some((cp, len));
        }
        if f < 0.0 {
            lo = v
        } else {
            hi = v
        }
        if hi.is_finite() && hi - lo <= 4.0 * f64::EPSILON * hi {
            return Some((cp, len));
        }
        let df = b.sqrt_jy() * (cp.eps * i.0 + 2.0 * cp.s * i.2) / (2.0 * c);
        let mut vn = v - f / df;
        if !(vn > lo && vn < hi) {
            vn = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                (2.0 * v).max(v + 1.0)
            };
        } else if f.abs() <= ONE_STEP_FTOL * adt {
            // the last Newton step leaves a residual O(f^2): take it without evaluating again
            return Some((Param::crossing_v(b, vn), len));
        }
        if vn.is_nan() || vn > V_MAX {
            return None;
        }
        v = vn;
    }
    None
}

/// Solve the monotone-arc family psi_p -> psi_t for |dtheta| = adt. Returns (parameter, length).
/// Root variable: top = a_max - s on [top_min, a_max], or, when the arc meets an a_min parallel,
/// v with eps = a_min e^-v (dtheta grows linearly in v there).
pub(crate) fn solve_monotone(
    b: &Band,
    psi_p: f64,
    psi_t: f64,
    adt: f64,
    seed: Option<f64>,
) -> Option<(Param, f64)> {
    if adt == 0.0 {
        return Some((Param::from_s(b, 0.0), b.sqrt_jy() * (psi_t - psi_p).abs()));
    }
    let (s_end, contains) = monotone_smax(b, psi_p, psi_t);
    if let Some(r) = newton_monotone(b, psi_p, psi_t, adt, s_end, seed) {
        return Some(r);
    }
    let eval = |cp: Param| b.dtheta_length(cp, b.monotone(cp, psi_p, psi_t));
    let recent = Recent::new();
    let eval_at = |x: f64, cp: Param| {
        let (d, l) = eval(cp);
        recent.note(x, d, l);
        d - adt
    };
    // length at the target, with the first-order residual correction (see CORRECTED_FTOL)
    let len_at = |x: f64, cp: Param| {
        let (d, l) = recent.get(x).unwrap_or_else(|| eval(cp));
        l - cp.s.sqrt() * (d - adt)
    };
    // Small Clairaut constants (dtheta small against dphi): solve in c itself, where dtheta is
    // nearly linear and s = c^2 keeps full relative precision (top or eps would not).
    {
        let am = 0.25 * (b.a(psi_p) + b.a(psi_t) + 2.0 * b.a(0.5 * (psi_p + psi_t)));
        let dps = psi_t - psi_p;
        let s0 = am * am * adt * adt / (b.jy * dps * dps + am * adt * adt);
        let c_cap = 0.5 * s_end.sqrt();
        if s0.sqrt() < c_cap {
            let g = |c: f64| eval_at(c, Param::from_s(b, c * c));
            let (mut c0, mut f0) = (0.0, -adt);
            let mut c1 = (1.5 * s0.sqrt()).min(c_cap);
            let mut f1 = g(c1);
            while f1 < 0.0 && c1 < c_cap {
                (c0, f0) = (c1, f1);
                c1 = (4.0 * c1).min(c_cap);
                f1 = g(c1);
            }
            if f1 >= 0.0 {
                let (c, _) = brent_root(g, (c0, f0), (c1, f1), 0.0, CORRECTED_FTOL * adt, 200)?;
                let cp = Param::from_s(b, c * c);
                return Some((cp, len_at(c, cp)));
            }
        }
    }
    if contains {
        let amin = b.a_min;
        let pv = |v: f64| Param::crossing_v(b, v);
        let f = |v: f64| eval_at(v, pv(v));
        // initial guess from a constant-a model (a = mean of a): s0 = a^2 X^2 / (jy dpsi^2 + a X^2)
        let am = 0.5 * (b.a_min + b.a_max);
        let dps = psi_t - psi_p;
        let s0 = (am * am * adt * adt / (b.jy * dps * dps + am * adt * adt)).min(0.999 * amin);
        // a warm start, else the quadrature model's root (from the constant-a one)
        let sd = match seed.filter(|&sd| sd > 0.0 && sd < amin) {
            Some(sd) => sd,
            None => model_root(b, psi_p, psi_t, adt, amin, s0),
        };
        let g = -(-sd / amin).ln_1p();
        if g > 0.0
            && let Some(r) = newton_monotone_v(b, psi_p, psi_t, adt, g)
        {
            return Some(r);
        }
        let fg = f(g);
        let (mut v0, mut f0, mut v1, mut f1);
        if fg > 0.0 {
            (v0, f0, v1, f1) = (0.0, -adt, g, fg);
            let x = 0.8 * g;
            let fx = f(x);
            if fx <= 0.0 {
                (v0, f0) = (x, fx)
            } else {
                (v1, f1) = (x, fx)
            }
        } else {
            (v0, f0) = (g, fg);
            v1 = g + 0.5;
            f1 = f(v1);
            let mut step = 2.0;
            while f1 <= 0.0 {
                if v1 > V_MAX {
                    return None;
                }
                v0 = v1;
                f0 = f1;
                v1 += step;
                step *= 2.0;
                f1 = f(v1);
            }
        }
        let (v, _) = brent_root(f, (v0, f0), (v1, f1), 0.0, CORRECTED_FTOL * adt, 200)?;
        let cp = pv(v);
        Some((cp, len_at(v, cp)))
    } else {
        // The end nearest the a_min parallel becomes the turning point at the family's end;
        // parametrize by top near the a_max parallel and by eps near the a_min one.
        let sin2 = psi_p.sin().powi(2).max(psi_t.sin().powi(2));
        let cos2 = psi_p.cos().powi(2).min(psi_t.cos().powi(2));
        let near_top = sin2 < 0.5;
        let (x_end, x_far) = if near_top {
            (b.delta * sin2, b.a_max)
        } else {
            (-b.delta * cos2, b.a_min)
        };
        let pt = |x: f64| {
            if x == x_end {
                Param::bound(b, sin2, cos2, 0.0)
            } else if near_top {
                Param::from_top(b, x)
            } else {
                Param::from_eps(b, x)
            }
        };
        let (dmin, lmin) = eval(pt(x_end));
        let fmin = dmin - adt;
        if fmin < 0.0 {
            // at the fold with the bound family (an end is the turning point) accept rounding
            return (fmin > -FOLD_SLACK * adt.max(1.0)).then_some((pt(x_end), lmin));
        }
        let f = |x: f64| eval_at(x, pt(x));
        // initial guess from a constant-a model, then a tight bracket around it
        let am = 0.25 * (b.a(psi_p) + b.a(psi_t) + 2.0 * b.a(0.5 * (psi_p + psi_t)));
        let dps = psi_t - psi_p;
        let s_end = if near_top {
            b.a_max - x_end
        } else {
            b.a_min - x_end
        };
        let s0 = (am * am * adt * adt / (b.jy * dps * dps + am * adt * adt)).min(s_end);
        let x0 = if near_top { b.a_max - s0 } else { b.a_min - s0 };
        let (mut lo, mut flo, mut hi, mut fhi) = (x_end, fmin, x_far, -adt);
        if x0 > lo && x0 < hi {
            let f0 = f(x0);
            if f0 > 0.0 {
                (lo, flo) = (x0, f0)
            } else {
                (hi, fhi) = (x0, f0)
            }
            let h = 0.1 * (hi - lo).abs().min((x_far - x_end).abs() * 0.02);
            let x1 = if f0 > 0.0 { x0 + h } else { x0 - h };
            if x1 > lo && x1 < hi {
                let f1 = f(x1);
                if f1 > 0.0 {
                    (lo, flo) = (x1, f1)
                } else {
                    (hi, fhi) = (x1, f1)
                }
            }
        }
        let (x, _) = brent_root(f, (lo, flo), (hi, fhi), 0.0, CORRECTED_FTOL * adt, 200)?;
        let cp = pt(x);
        Some((cp, len_at(x, cp)))
    }
}
