//! Geodesic families between two points and their one-unknown solves (docs/theory.md section 10.2):
//! the candidates that [`super::minimal`] minimizes over.
//!
//! * monotone arcs (phi monotone: crossing, or bound without turning point), s = c^2 in
//!   [0, min over the arc of a); dtheta -> infinity when the arc meets an a_min parallel;
//! * bound paths with n >= 1 turning points, leaving up or down, when both ends lie in the same
//!   band, s in (a_min, min(a(psi_p), a(psi_r))]; dtheta -> infinity as s -> a_min;
//! * meridians (dtheta = 0, c = 0) and parallels (both ends on the same critical parallel).
//!
//! Each family is bracketed and solved by Brent's method in a variable chosen for precision:
//! c itself for small c, top = a_max - s near the a_max parallel, eps = a_min - s near the
//! separatrix, and v = -ln(eps / eps_0) where dtheta grows like log(1/eps) (linear in v).
//! In the crossing regime (no turning point) safeguarded Newton steps with the analytic
//! derivative dI1/ds replace Brent: in c, and in v for arcs through an a_min parallel.
//! A constant-a model gives the first guess, or, for a sequence of nearby targets, the root
//! of the previous solve (`Hints`: secant steps from it for bound families). Lifts are pruned
//! with the flat bounds sqrt(a_min dtheta^2 + jy dphi^2) <= L <= sqrt(a_max dtheta^2 + jy dphi^2),
//! and bound families also by their total phi variation (see `candidates_hinted`).

use super::clairaut::{Band, Param};
use super::minimal::{Family, PARALLEL_SNAP, TIE_TOLERANCE};
use super::roots::brent_root;
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};
use std::cell::Cell;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// The family solves stop at |dtheta - target| <= CORRECTED_FTOL |target| and then remove the
/// residual f from the length to first order: along a family with both phi ends fixed
/// dL = c d(dtheta) (first variation), so L - c f is the length at the target to O(f^2).
const CORRECTED_FTOL: f64 = 1e-12;

/// Newton on a crossing-regime family (analytic derivative) finishes with one untested step
/// once |dtheta - target| <= ONE_STEP_FTOL |target|: the step leaves O(residual^2), and the
/// length is taken with the first-order correction of [`CORRECTED_FTOL`].
const ONE_STEP_FTOL: f64 = 1e-8;

/// Bound families are skipped by their lower bound (see [`candidates_hinted`]) only when it
/// exceeds the best length so far by this fraction: a skipped family's bound then stands in for
/// its length in the reported margin, which so stays >= 5 % of the distance (most skipped
/// families are far longer; the margin sizes the warm window of [`super::log::log_warm`]).
const FAMILY_PRUNE_SLACK: f64 = 0.05;

/// Relative slack in dtheta accepted at the junction of two families (rounding at a fold).
const FOLD_SLACK: f64 = 1e-12;

/// Absolute tolerance on the bound-family root variable v (see [`solve_bound`]).
const V_TOL: f64 = 2e-16;

/// Internal candidate: one solved family.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cand {
    pub s: f64,
    pub par: Param,
    pub length: f64,
    pub dtheta: f64,
    pub dpsi: f64,
    pub up: bool,
    pub turns: u32,
    pub family: Family,
    pub winding: [i64; 2],
}

/// Start point and target expressed in the band coordinate psi = phi - phi* (shifted by a
/// multiple of pi, an isometry, so that psi_p is in [-pi/2, pi/2]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Setup {
    pub band: Band,
    pub psi_p: f64,
    pub dtheta0: f64,
    pub dpsi0: f64,
}

impl Setup {
    pub fn new(inertia: &Inertia, p: Config, r: Config) -> Self {
        let band = Band::new(inertia);
        let psi0 = p.phi - band.phi_star;
        let j = (psi0 / PI).round();
        let psi_p = psi0 - j * PI;
        Self {
            band,
            psi_p,
            dtheta0: shortest_diff(r.theta, p.theta),
            dpsi0: shortest_diff(r.phi, p.phi),
        }
    }
}

/// Upper end of s on the monotone arc psi_p -> psi_t: min over the arc of a, and whether the
/// arc meets an a_min parallel (then dtheta diverges as s -> a_min).
pub(crate) fn monotone_smax(b: &Band, psi_p: f64, psi_t: f64) -> (f64, bool) {
    let (lo, hi) = if psi_t > psi_p {
        (psi_p, psi_t)
    } else {
        (psi_t, psi_p)
    };
    let contains = ((hi - FRAC_PI_2) / PI).floor() >= ((lo - FRAC_PI_2) / PI).ceil();
    if contains {
        (b.a_min, true)
    } else {
        (b.a(lo).min(b.a(hi)), false)
    }
}

/// The last few evaluations (dtheta, length) of a family, by root variable, so that the root is
/// not evaluated again.
struct Recent {
    /// (root variable, dtheta, length)
    entries: Cell<[(f64, f64, f64); 4]>,
    next: Cell<usize>,
}

impl Recent {
    fn new() -> Self {
        Self {
            entries: Cell::new([(f64::NAN, 0.0, 0.0); 4]),
            next: Cell::new(0),
        }
    }
    fn note(&self, x: f64, dtheta: f64, len: f64) {
        let mut a = self.entries.get();
        let i = self.next.get();
        a[i % 4] = (x, dtheta, len);
        self.entries.set(a);
        self.next.set(i + 1);
    }
    fn get(&self, x: f64) -> Option<(f64, f64)> {
        self.entries
            .get()
            .iter()
            .find(|e| e.0 == x)
            .map(|e| (e.1, e.2))
    }
    /// d dtheta / dx from the two evaluations nearest x (NaN if there are not two).
    fn slope_near(&self, x: f64) -> f64 {
        let mut a = self.entries.get();
        a.sort_by(|p, q| (p.0 - x).abs().total_cmp(&(q.0 - x).abs()));
        let (p, q) = (a[0], a[1]);
        if p.0.is_finite() && q.0.is_finite() && p.0 != q.0 {
            (p.1 - q.1) / (p.0 - q.0)
        } else {
            f64::NAN
        }
    }
}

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
    // a warm start (the root of a nearby solve) when it lies in the crossing regime
    let s0 = seed.filter(|&g| g > 0.0 && g < 0.98 * s_cap).unwrap_or(s0);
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
        if f.abs() <= CORRECTED_FTOL * adt {
            return Some((cp, len));
        }
        if f < 0.0 {
            lo = c
        } else {
            hi = c
        }
        let df = b.sqrt_jy() * (i.0 + 2.0 * c * c * i.2);
        let mut cn = c - f / df;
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

/// Safeguarded Newton in v (eps = a_min e^-v) for a monotone arc through an a_min parallel,
/// in the crossing regime for every finite v. dtheta grows about linearly in v near the
/// separatrix, with d dtheta / dv = eps d dtheta / ds = eps sqrt(jy) (I1 + 2 s J) / (2 c)
/// ([`Band::crossing_monotone3`]); bisection (or doubling while no upper end is known) keeps it
/// in the bracket. None lets the bracketing solver take over.
fn newton_monotone_v(b: &Band, psi_p: f64, psi_t: f64, adt: f64, v0: f64) -> Option<(Param, f64)> {
    let amin = b.a_min;
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut v = v0;
    for _ in 0..24 {
        let cp = Param::from_eps(b, amin * (-v).exp());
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
        let df = cp.eps * b.sqrt_jy() * (i.0 + 2.0 * cp.s * i.2) / (2.0 * c);
        let mut vn = v - f / df;
        if !(vn > lo && vn < hi) {
            vn = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                (2.0 * v).max(v + 1.0)
            };
        } else if f.abs() <= ONE_STEP_FTOL * adt {
            // the last Newton step leaves a residual O(f^2): take it without evaluating again
            return Some((Param::from_eps(b, amin * (-vn).exp()), len));
        }
        if vn.is_nan() || vn > 88.0 {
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
        let pv = |v: f64| Param::from_eps(b, amin * (-v).exp());
        let f = |v: f64| eval_at(v, pv(v));
        // initial guess from a constant-a model (a = mean of a): s0 = a^2 X^2 / (jy dpsi^2 + a X^2)
        let am = 0.5 * (b.a_min + b.a_max);
        let dps = psi_t - psi_p;
        let s0 = (am * am * adt * adt / (b.jy * dps * dps + am * adt * adt)).min(0.999 * amin);
        let g = -(-s0 / amin).ln_1p();
        // a warm start, else the model's guess
        let g = seed
            .filter(|&sd| sd > 0.0 && sd < amin)
            .map_or(g, |sd| -(-sd / amin).ln_1p());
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
                if v1 > 88.0 {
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
        && g < 88.0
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
                if v1 > 88.0 {
                    return None;
                }
                v0 = v1;
                fv0 = f1;
                v1 += 4.0;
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
    if !(g > 0.0 && g < 88.0) {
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

/// Warm starts for a continuation of nearby targets (e.g. the points of a cut-locus branch):
/// the roots found by the previous [`candidates_hinted`] call, by (winding, turns, up):
/// s for monotone arcs (turns = 0), v and d dtheta / dv for bound families. They only seed the solves: each root
/// is still solved to the same tolerance.
#[derive(Debug, Default, Clone)]
pub(crate) struct Hints {
    prev: Vec<(HintKey, (f64, f64))>,
    next: Vec<(HintKey, (f64, f64))>,
}

type HintKey = (i64, i64, u32, bool);

impl Hints {
    /// (root, d dtheta / d root or NaN)
    fn get(&self, k: HintKey) -> Option<(f64, f64)> {
        self.prev.iter().find(|(kk, _)| *kk == k).map(|x| x.1)
    }
    fn put(&mut self, k: HintKey, v: (f64, f64)) {
        self.next.push((k, v));
    }
    fn advance(&mut self) {
        std::mem::swap(&mut self.prev, &mut self.next);
        self.next.clear();
    }
}

/// All candidate geodesics from the setup, pruned by the flat bounds, each family solve seeded
/// from `hints` when given (and its root recorded there). Also returns the smallest flat lower
/// bound of a lift that was pruned (infinity if none).
pub(crate) fn candidates_hinted(st: &Setup, mut hints: Option<&mut Hints>) -> (Vec<Cand>, f64) {
    let b = &st.band;
    let (dt0, dp0) = (st.dtheta0, st.dpsi0);
    let upper = (b.a_max * dt0 * dt0 + b.jy * dp0 * dp0).sqrt();
    let kt_max = (upper / b.a_min.sqrt() / TAU + 0.5).ceil() as i64 + 1;
    let kp_max = (upper / b.sqrt_jy() / TAU + 0.5).ceil() as i64 + 1;
    let mut lifts: Vec<(f64, i64, i64)> = Vec::with_capacity(16);
    // Lifts never examined: those excluded here (lb > upper) and those outside the k ranges
    // (lb larger still); their smallest lb bounds every competitor from below.
    let mut pruned = f64::INFINITY;
    for kt in -kt_max..=kt_max {
        let dt = dt0 + TAU * kt as f64;
        for kp in -kp_max..=kp_max {
            let dp = dp0 + TAU * kp as f64;
            let lb = (b.a_min * dt * dt + b.jy * dp * dp).sqrt();
            if lb <= upper * (1.0 + 1e-12) + 1e-300 {
                lifts.push((lb, kt, kp));
            } else {
                pruned = pruned.min(lb);
            }
        }
    }
    lifts.sort_by(|x, y| x.0.total_cmp(&y.0));
    let theta_half_min = 0.5 * PI * (b.jy / b.delta).sqrt();
    let mut best = f64::INFINITY;
    let mut out: Vec<Cand> = Vec::with_capacity(8);
    // Family solves depend on |dtheta| only (the sign of c follows dtheta), and a monotone arc
    // over a psi-interval of length exactly pi gives the same integrals up or down (a has
    // period pi): mirror-image lifts (cut points on the two rings) reuse one solve.
    type Key = (u64, u64, u32, u8);
    type Solved = Option<(Param, f64, f64, f64)>;
    let mut memo: Vec<(Key, Solved)> = Vec::with_capacity(8);
    let mut cached = |key: Key, solve: &dyn Fn() -> Solved| {
        if let Some((_, v)) = memo.iter().find(|(k, _)| *k == key) {
            return *v;
        }
        let v = solve();
        memo.push((key, v));
        v
    };
    for &(lb, kt, kp) in &lifts {
        let lim = best.min(upper);
        if lb > lim * (1.0 + TIE_TOLERANCE) + TIE_TOLERANCE {
            pruned = pruned.min(lb);
            break;
        }
        let dt = dt0 + TAU * kt as f64;
        let dp = dp0 + TAU * kp as f64;
        let adt = dt.abs();
        let psi_t = st.psi_p + dp;
        let winding = [kt, kp];
        let push = |out: &mut Vec<Cand>,
                    best: &mut f64,
                    par: Param,
                    length: f64,
                    up: bool,
                    turns: u32,
                    family: Family| {
            out.push(Cand {
                s: par.s,
                par,
                length,
                dtheta: dt,
                dpsi: dp,
                up,
                turns,
                family,
                winding,
            });
            if length < *best {
                *best = length;
            }
        };
        let dp_key = if dp.abs() == PI { PI } else { dp };
        let hkey = (kt, kp, 0, true);
        let seed = hints.as_deref().and_then(|h| h.get(hkey)).map(|g| g.0);
        if dp != 0.0
            && let Some((s, l, _, _)) = cached((adt.to_bits(), dp_key.to_bits(), 0, 2), &|| {
                solve_monotone(b, st.psi_p, psi_t, adt, seed).map(|(p, l)| (p, l, p.s, f64::NAN))
            })
        {
            if let Some(h) = hints.as_deref_mut() {
                h.put(hkey, (s.s, f64::NAN));
            }
            let fam = if adt == 0.0 {
                Family::Meridian
            } else {
                Family::Monotone
            };
            push(&mut out, &mut best, s, l, dp > 0.0, 0, fam);
        }
        if dp.abs() <= PARALLEL_SNAP && (2.0 * st.psi_p).sin().abs() < 1e-12 && adt > 0.0 {
            // On a critical parallel (or within PARALLEL_SNAP of it): the parallel itself, plus
            // the meridian step |dp| (a curve of length <= the geodesic's + O(dp)).
            let par = Param::from_top(b, b.delta * st.psi_p.sin().powi(2));
            push(
                &mut out,
                &mut best,
                par,
                par.s.sqrt() * adt + b.sqrt_jy() * dp.abs(),
                true,
                0,
                Family::Parallel,
            );
        }
        // Lower bound of a bound path's length (n turns, leaving up or down): any curve has
        // L >= sqrt(a_min dtheta^2 + jy V^2) with V its total phi variation, and the turning
        // points satisfy |psi_T| >= psi_m = max(|psi_p|, |psi_t|), so V >= psi_m - psi_p
        // + 2 (n - 1) psi_m + (psi_m -+ psi_t) (n odd / even; psi -> -psi when leaving down).
        let psi_m = st.psi_p.abs().max(psi_t.abs());
        let bound_lb = |n: u32, up: bool| {
            let (p0, p1) = if up {
                (st.psi_p, psi_t)
            } else {
                (-st.psi_p, -psi_t)
            };
            let last = if n.is_multiple_of(2) {
                psi_m + p1
            } else {
                psi_m - p1
            };
            let var = psi_m - p0 + 2.0 * (n - 1) as f64 * psi_m + last;
            (b.a_min * adt * adt + b.jy * var * var).sqrt()
        };
        let hopeless =
            |lb: f64, best: f64| lb > best.min(upper) * (1.0 + FAMILY_PRUNE_SLACK) + TIE_TOLERANCE;
        if adt > 0.0 && st.psi_p.abs() < FRAC_PI_2 && psi_t.abs() < FRAC_PI_2 && {
            let lb = bound_lb(1, true).min(bound_lb(1, false));
            let h = hopeless(lb, best);
            if h {
                pruned = pruned.min(lb);
            }
            !h
        } {
            let nmax = 1 + (adt / theta_half_min).floor() as u32;
            // dtheta is smallest at the family's end v = 0 (an end is the turning point), where
            // the parameter is the same for every (n, up): reject hopeless families at once.
            let sin2 = st.psi_p.sin().powi(2).max(psi_t.sin().powi(2));
            let cos2 = st.psi_p.cos().powi(2).min(psi_t.cos().powi(2));
            let end = Param::bound(b, sin2, cos2, 0.0);
            let (q0, ht0, hp0) = b.bound_parts(end, st.psi_p, psi_t);
            'turns: for n in 1..=nmax {
                for up in [true, false] {
                    let lb = bound_lb(n, up);
                    if hopeless(lb, best) {
                        pruned = pruned.min(lb);
                        // the bound grows with n: later families are pruned as well
                        if !up || hopeless(bound_lb(n, false), best) {
                            pruned = pruned.min(bound_lb(n, false));
                            if hopeless(bound_lb(n + 1, true).min(bound_lb(n + 1, false)), best) {
                                break 'turns;
                            }
                        }
                        continue;
                    }
                    let i0 = Band::combine_bound(q0, ht0, hp0, n, up);
                    let at_end = b.dtheta_length(end, i0);
                    if at_end.0 - adt > FOLD_SLACK * adt.max(1.0) {
                        continue;
                    }
                    // On the reflected parallel (psi_t = -psi_p) the up and down paths are
                    // swapped by the isometry (theta, psi) -> (c - theta, -psi) with reversal.
                    let twin = (psi_t + st.psi_p).abs() <= 4.0 * f64::EPSILON;
                    let key = (
                        adt.to_bits(),
                        dp.to_bits(),
                        n,
                        if twin { 3 } else { up as u8 },
                    );
                    let hkey = (kt, kp, n, up);
                    let guess = hints.as_deref().and_then(|h| h.get(hkey));
                    if let Some((s, l, v, slope)) = cached(key, &|| {
                        solve_bound(b, st.psi_p, psi_t, adt, (n, up), guess, Some(at_end))
                    }) {
                        if let Some(h) = hints.as_deref_mut() {
                            h.put(hkey, (v, slope));
                        }
                        push(
                            &mut out,
                            &mut best,
                            s,
                            l,
                            up,
                            n,
                            Family::Bound { turns: n, up },
                        );
                    }
                }
            }
        }
    }
    if let Some(h) = hints {
        h.advance();
    }
    (out, pruned)
}

/// Unit initial and final velocities of a candidate.
pub(crate) fn velocities(st: &Setup, c: &Cand) -> ([f64; 2], [f64; 2]) {
    let b = &st.band;
    let sg = if c.dtheta < 0.0 { -1.0 } else { 1.0 };
    let cc = sg * c.s.sqrt();
    let speed_phi = |psi: f64| {
        let a = b.a(psi);
        // a - s = top - delta sin^2 psi, without cancellation near the a_max parallel
        ((c.par.top - b.delta * psi.sin().powi(2)).max(0.0) / (a * b.jy)).sqrt()
    };
    let psi_t = st.psi_p + c.dpsi;
    let d0 = if c.up { 1.0 } else { -1.0 };
    let d1 = if c.turns.is_multiple_of(2) { d0 } else { -d0 };
    match c.family {
        Family::Parallel => {
            let v = [cc / b.a(st.psi_p), 0.0];
            (v, v)
        }
        Family::Meridian => {
            let v = [0.0, d0 / b.sqrt_jy()];
            (v, v)
        }
        _ => (
            [cc / b.a(st.psi_p), d0 * speed_phi(st.psi_p)],
            [cc / b.a(psi_t), d1 * speed_phi(psi_t)],
        ),
    }
}
