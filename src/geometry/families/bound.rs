//! The bound families (n >= 1 turning points, leaving up or down): a safeguarded Newton solve
//! in the root variable v with the analytic slope, warm-started from a nearby solve.

use super::common::{CORRECTED_FTOL, FOLD_SLACK, ONE_STEP_FTOL, Recent};
use super::monotone::V_MAX;
use crate::geometry::clairaut::{Band, Param};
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
    guess: Option<f64>,
    at_end: Option<(f64, f64)>,
) -> Option<(Param, f64, f64)> {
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
    // (dtheta, L) at v = 0, where the parameter is the same for every (turns, up): the caller
    // may have it already. Given, it decides first (the full search's rule): dtheta above adt
    // there is no root, or the fold just above. Without it from the caller (a continuation
    // that follows a known root) the end is evaluated only when the iteration needs it: while
    // no iterate has reached dtheta <= adt after two, and before an exit that does not check
    // the residual; an iterate that meets the residual tolerance is a root without it. The two
    // differ only where dtheta is not monotone in v: the families past the reflected parallel
    // after a turn dip below their value at v = 0 (theory.md 10.2a; their paths are never
    // minimal). There the rule rejects the family, and the lazy solve finds the root next to
    // its guess.
    let end = std::cell::Cell::new(at_end);
    // Some(answer) when the end decides the solve (no root, or the fold)
    let end_decides = || {
        let (d0, l0) = end.get().unwrap_or_else(|| eval(pv(0.0)));
        end.set(Some((d0, l0)));
        let f0 = d0 - adt;
        (f0 > 0.0).then(|| (f0 < FOLD_SLACK * adt.max(1.0)).then_some((pv(0.0), l0, 0.0)))
    };
    if at_end.is_some()
        && let Some(r) = end_decides()
    {
        return r;
    }
    // Tolerance on v: where an end is near the turning point (v -> 0) dtheta can only be
    // resolved to the rounding of the turning-point offset k^2 - sin^2 psi = cos2 (1 - e^-v),
    // about ulp(k^2) ~ 1e-16 sin2 in absolute terms (sin2 <= 3/4 in the tau core; the separatrix
    // part uses k'^2, accurate to 1e-16 relative), i.e. ~2e-16 min(sin2 / cos2, 1) in v; without
    // it the iteration bisects through rounding noise down to 4 eps v.
    let v_tol = V_TOL * (sin2 / cos2).min(1.0);
    let ftol = CORRECTED_FTOL * adt;
    let finish_at = |v: f64| {
        let cp = pv(v);
        let (d, l) = recent.get(v).unwrap_or_else(|| eval(cp));
        // Where v is resolved only to the rounding noise (above), remove the residual to first
        // order: along the family dL = c d(dtheta) (first variation, both phi ends fixed).
        (cp, l - cp.s.sqrt() * (d - adt), v)
    };
    // Safeguarded Newton with the analytic slope ([`Band::bound_dv`]) from the guess of a nearby
    // solve or else v = 1: in w = sqrt(v) (df/dw = 2 w df/dv) below v = 1, where dtheta grows like
    // sqrt(v) (an end approaches the turning point: linear in w), in v above, where dtheta turns
    // linear (towards the separatrix). The bracket is kept in w. A step that leaves the bracket
    // [lo, hi] built so far (f(lo) <= 0 < f(hi)) bisects it, or multiplies w by 16 while no upper
    // end is known.
    let fd = |v: f64| {
        let (d, l, dd) = b.bound_dv(pv(v), psi_p, psi_t, turns, up);
        recent.note(v, d, l);
        (d - adt, dd)
    };
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut w = match guess {
        Some(g) if g > 0.0 && g < V_MAX => g.sqrt(),
        _ => 1.0,
    };
    let mut above = 0;
    for _ in 0..200 {
        let v = w * w;
        let (fx, df) = fd(v);
        if fx.abs() <= ftol {
            return Some(finish_at(v));
        }
        if fx <= 0.0 {
            lo = w
        } else {
            hi = w;
            above += 1;
        }
        if lo == 0.0
            && above >= 2
            && end.get().is_none()
            && let Some(r) = end_decides()
        {
            return r;
        }
        // (in w below v = 1, where dtheta ~ sqrt(v); in v above, where it turns linear)
        if fx <= 0.0 && v > V_MAX {
            return None;
        }
        let newton = if v < 1.0 {
            w - fx / (2.0 * w * df)
        } else {
            (v - fx / df).max(0.0).sqrt()
        };
        // (while no upper end is known a step grows w at most 16-fold: next to v = 0 the slope is
        // lost to the rounding of k^2 once v < ~1e-16 and the step would be arbitrary)
        let inside = newton > lo && newton < hi.min(16.0 * w) && newton.is_finite();
        if inside && fx.abs() <= ONE_STEP_FTOL * adt {
            // a last Newton step without evaluating (the length to O(f^2) as in `finish`)
            let (d, l) = recent.get(v).unwrap_or_else(|| eval(pv(v)));
            let len = l - pv(v).s.sqrt() * (d - adt);
            let vn = newton * newton;
            return Some((pv(vn), len, vn));
        }
        let wn = if inside {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            16.0 * w
        };
        let vn = wn * wn;
        // resolved to the rounding of v: a Newton step below the tolerance, or a bracket that
        // narrow (a doubling step says nothing: next to v = 0 it is tiny however far the root)
        if (inside && (vn - v).abs() <= v_tol + 4.0 * f64::EPSILON * v)
            || (hi * hi - lo * lo) <= v_tol
        {
            if end.get().is_none()
                && let Some(r) = end_decides()
            {
                return r;
            }
            return Some(finish_at(v));
        }
        w = wn;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::testutil::{Rng, test_inertias};

    /// Without the family's end from the caller the solve evaluates it only when needed. Where
    /// the end decides (no root, or the fold) and where the family has its root, the answer is
    /// the one with the end given, to the bit; where dtheta dips below its value at v = 0 (the
    /// end rule rejects the family) the lazy solve may find a root instead: a true one,
    /// checked here against the integrals.
    #[test]
    fn lazy_end_gives_the_answer_of_the_end_given_or_a_true_root() {
        let (mut same_root, mut same_none, mut more) = (0, 0, 0);
        for (name, i) in test_inertias() {
            let b = Band::new(&i);
            let mut rng = Rng(3);
            for _ in 0..400 {
                let psi_p = rng.uniform(-1.4, 1.4);
                let psi_t = rng.uniform(-1.4, 1.4);
                let adt = rng.uniform(0.01, 12.0);
                let turns = 1 + (rng.uniform(0.0, 3.0) as u32);
                let up = rng.uniform(0.0, 1.0) < 0.5;
                let sin2 = psi_p.sin().powi(2).max(psi_t.sin().powi(2));
                let cos2 = psi_p.cos().powi(2).min(psi_t.cos().powi(2));
                let end = Param::bound(&b, sin2, cos2, 0.0);
                let at_end = b.dtheta_length(end, b.bound(end, psi_p, psi_t, turns, up));
                let guess = (rng.uniform(0.0, 1.0) < 0.5).then(|| rng.uniform(0.01, 5.0));
                let given = solve_bound(&b, psi_p, psi_t, adt, (turns, up), guess, Some(at_end));
                let lazy = solve_bound(&b, psi_p, psi_t, adt, (turns, up), guess, None);
                let bits = |r: Option<(Param, f64, f64)>| {
                    r.map(|(c, l, v)| (c.s.to_bits(), l.to_bits(), v.to_bits()))
                };
                let case = format!("{name} {psi_p} {psi_t} {adt} {turns} {up}");
                match (given, lazy) {
                    (Some(_), _) => {
                        assert_eq!(bits(given), bits(lazy), "{case}");
                        same_root += 1;
                    }
                    (None, None) => same_none += 1,
                    (None, Some((c, l, _))) => {
                        assert!(at_end.0 > adt, "{case}");
                        let (d, len) = b.dtheta_length(c, b.bound(c, psi_p, psi_t, turns, up));
                        assert!((d - adt).abs() <= 1e-8 * adt, "{case}: {d}");
                        assert!((len - l).abs() <= 1e-8 * l, "{case}: {len} {l}");
                        more += 1;
                    }
                }
            }
        }
        // the outcomes are all exercised
        assert!(
            same_root > 100 && same_none > 100,
            "{same_root} {same_none} {more}"
        );
    }
}
