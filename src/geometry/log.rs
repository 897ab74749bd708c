//! The log map: log_q(r) = L u, the initial velocity of the minimal geodesic from q reaching r
//! at time 1 (u its unit initial velocity, L = dist(q, r), so |log_q(r)|_g = dist(q, r);
//! docs/theory.md (T9), sections 6 and 10.4).
//!
//! On the cut locus (two or more minimal geodesics) the result is still defined by a
//! deterministic tie-break: the geodesic whose unit initial direction in the orthonormal frame
//! (sqrt(a) theta_dot, sqrt(jy) phi_dot) has the smallest counter-clockwise angle in [0, 2 pi)
//! from e_theta. `on_cut_locus` and `near_cut_locus` (margin < [`NEAR_CUT_TOLERANCE`]
//! max(1, dist)) report it.
//!
//! [`log_warm`] re-solves only the family of the previous answer (Newton steps on s = c^2 with
//! the analytic slope for crossing-regime monotone arcs, secant steps otherwise, seeded by a
//! quadratic extrapolation of the last three roots in the step index, so that in a control
//! loop where both ends move one evaluation usually suffices) while a certified margin lasts:
//! each family's length is 1-Lipschitz in each end point (first variation), so the previous
//! minimizer stays minimal while
//! 2 (|dq| + |dr|) < margin, with |.| the flat upper bound sqrt(a_max dtheta^2 + jy dphi^2).
//! The margin is decreased by that amount at every warm step and a full solve refreshes it.

use super::error::{Result, check_finite};
use super::families::common::{Cand, Setup, monotone_smax, reflected_side, velocities};
use super::geodesic::{Family, MinimalGeodesics, TIE_TOLERANCE};
use super::minimal::minimal_geodesics;
use crate::model::Inertia;
use crate::torus::{Config, lift_near, shortest_diff};
use std::f64::consts::{PI, TAU};

/// Residual (relative to dtheta) below which the warm path finishes with one first-order step.
const ONE_STEP_RESIDUAL: f64 = 1e-8;

/// The warm path uses the analytic slope d dtheta / ds of a crossing-regime monotone arc only
/// while eps = a_min - s exceeds this fraction of a_min (dtheta ~ log(1/eps) near the
/// separatrix).
const ANALYTIC_SLOPE_EPS: f64 = 1e-6;

/// Warm steps after which a secant slope carried over from earlier steps is refreshed.
const SLOPE_MAX_AGE: u32 = 16;

/// Residual (relative to dtheta) below which the one-step finish may use a slope older than
/// [`SLOPE_MAX_AGE`] steps.
const STALE_SLOPE_RESIDUAL: f64 = 1e-12;

/// Relative margin below which r counts as near the cut locus of q.
pub const NEAR_CUT_TOLERANCE: f64 = 1e-6;

/// Result of the log map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogResult {
    /// log_q(r) = [theta_dot, phi_dot], metric norm = distance.
    pub velocity: [f64; 2],
    /// dist(q, r).
    pub distance: f64,
    /// Two or more minimal geodesics (within the tie tolerance).
    pub on_cut_locus: bool,
    /// Within [`NEAR_CUT_TOLERANCE`] of a tie (includes `on_cut_locus`).
    pub near_cut_locus: bool,
    /// Certified gap to the next competing geodesic (0 on the cut locus). Not counted: roots the
    /// full search skips in the dip of a family past q's reflected parallel, which are never
    /// minimal (docs/theory.md 10.2a); next to that parallel one can be the minimal path's twin,
    /// closer than the margin.
    pub margin: f64,
    /// Whether the warm path was used.
    pub warm: bool,
}

/// Frame angle in [0, 2 pi) of a velocity at phi: atan2(sqrt(jy) v1, sqrt(a) v0).
pub fn frame_angle(inertia: &Inertia, phi: f64, v: [f64; 2]) -> f64 {
    let x = (inertia.jy().sqrt() * v[1]).atan2(inertia.a(phi).sqrt() * v[0]);
    if x < 0.0 { x + TAU } else { x }
}

fn pick(inertia: &Inertia, q: Config, m: &MinimalGeodesics) -> usize {
    let mut best = 0;
    let mut best_angle = f64::INFINITY;
    for (k, g) in m.geodesics.iter().enumerate() {
        let ang = frame_angle(inertia, q.phi, g.initial_velocity);
        if ang < best_angle {
            best_angle = ang;
            best = k;
        }
    }
    best
}

fn result(inertia: &Inertia, q: Config, m: &MinimalGeodesics) -> LogResult {
    let g = &m.geodesics[pick(inertia, q, m)];
    let v = g.initial_velocity;
    LogResult {
        velocity: [v[0] * m.distance, v[1] * m.distance],
        distance: m.distance,
        on_cut_locus: m.on_cut_locus,
        near_cut_locus: m.on_cut_locus || m.margin < NEAR_CUT_TOLERANCE * m.distance.max(1.0),
        margin: m.margin,
        warm: false,
    }
}

/// log_q(r) (cold: a full global solve).
pub fn log(inertia: &Inertia, q: Config, r: Config) -> Result<LogResult> {
    let m = minimal_geodesics(inertia, q, r)?;
    Ok(result(inertia, q, &m))
}

#[derive(Debug, Clone, Copy)]
struct HintState {
    /// s of the solve before the last one (NaN if none): extrapolation seed.
    s_before: f64,
    /// s of the solve before `s_before` (NaN if none): quadratic extrapolation seed.
    s_before2: f64,
    inertia: Inertia,
    q: Config,
    r: Config,
    cell: f64,
    cand: Cand,
    slope: f64,
    /// Warm steps since `slope` was last computed (analytic or secant within a step).
    slope_age: u32,
    margin: f64,
    /// [`side_of`] the followed geodesic: a warm step does not cross p's reflected parallel.
    side: i8,
}

/// [`reflected_side`] of a followed bound path (0 for the other families).
fn side_of(st: &Setup, c: &Cand) -> i8 {
    match c.family {
        Family::Bound { .. } => reflected_side(st.psi_p, c.dpsi),
        _ => 0,
    }
}

/// Warm-start state for [`log_warm`]; `LogHint::default()` starts cold.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogHint {
    state: Option<HintState>,
}

impl LogHint {
    /// Forget the previous solution.
    pub fn reset(&mut self) {
        self.state = None;
    }
}

fn cell_of(inertia: &Inertia, q: Config) -> f64 {
    ((q.phi - inertia.a_max_parallel()) / PI).round()
}

fn flat_norm(inertia: &Inertia, a: Config, b: Config) -> f64 {
    let (dt, dp) = (shortest_diff(a.theta, b.theta), shortest_diff(a.phi, b.phi));
    (inertia.a_max() * dt * dt + inertia.jy() * dp * dp).sqrt()
}

fn family_eval(st: &Setup, c: &Cand, s: f64) -> (f64, f64) {
    let b = &st.band;
    let s = super::clairaut::Param::from_s(b, s);
    let psi_t = st.psi_p + c.dpsi;
    let i = match c.family {
        Family::Bound { turns, up } => b.bound(s, st.psi_p, psi_t, turns, up),
        _ => b.monotone(s, st.psi_p, psi_t),
    };
    b.dtheta_length(s, i)
}

/// [`family_eval`] plus d dtheta / ds, analytic for a monotone arc in the crossing regime away
/// from the separatrix (dtheta = sqrt(jy) c I1, d dtheta / ds = sqrt(jy) (I1 / (2 c) + c J),
/// J = dI1/ds; same nodes, so the same dtheta and length), else NaN (secant slopes then).
fn family_eval_slope(st: &Setup, c: &Cand, s: f64) -> (f64, f64, f64) {
    let b = &st.band;
    if matches!(c.family, Family::Monotone) && s > 0.0 && b.a_min - s > ANALYTIC_SLOPE_EPS * b.a_min
    {
        let p = super::clairaut::Param::from_s(b, s);
        let i = b.crossing_monotone3(p, st.psi_p, st.psi_p + c.dpsi);
        let (dth, len) = b.dtheta_length(p, (i.0, i.1));
        let cc = s.sqrt();
        // i.2 = eps dI1/ds
        return (dth, len, b.sqrt_jy() * (0.5 * i.0 / cc + cc * i.2 / p.eps));
    }
    let (dth, len) = family_eval(st, c, s);
    (dth, len, f64::NAN)
}

fn family_range(st: &Setup, c: &Cand) -> (f64, f64) {
    let b = &st.band;
    let psi_t = st.psi_p + c.dpsi;
    match c.family {
        Family::Bound { .. } => (b.a_min, b.a(st.psi_p).min(b.a(psi_t))),
        _ => (0.0, monotone_smax(b, st.psi_p, psi_t).0),
    }
}

/// Try the warm path; None means "do a full solve".
fn warm_step(
    inertia: &Inertia,
    q: Config,
    r: Config,
    h: &HintState,
) -> Option<(LogResult, HintState)> {
    if h.inertia != *inertia || cell_of(inertia, q) != h.cell {
        return None;
    }
    if !matches!(h.cand.family, Family::Monotone | Family::Bound { .. }) {
        return None;
    }
    let moved = flat_norm(inertia, q, h.q) + flat_norm(inertia, r, h.r);
    let margin = h.margin - 2.0 * moved;
    if margin <= NEAR_CUT_TOLERANCE.max(TIE_TOLERANCE) * 10.0 {
        return None;
    }
    let st = Setup::new(inertia, q, r);
    let mut c = h.cand;
    c.dtheta = lift_near(st.dtheta0, h.cand.dtheta);
    c.dpsi = lift_near(st.dpsi0, h.cand.dpsi);
    if c.dtheta.signum() != h.cand.dtheta.signum()
        || c.dpsi.signum() != h.cand.dpsi.signum()
        || side_of(&st, &c) != h.side
    {
        return None;
    }
    let adt = c.dtheta.abs();
    let (lo, hi) = family_range(&st, &c);
    let tol = 1e-13 * adt.max(1.0);
    // Seed: extrapolation of the last roots in the step index (a control loop's ends move
    // smoothly: quadratic from three roots, linear from two), kept inside the family's range;
    // the Newton / secant steps below correct it.
    let mut s = h.cand.s;
    let ext = if h.s_before2.is_finite() {
        3.0 * (h.cand.s - h.s_before) + h.s_before2
    } else {
        2.0 * h.cand.s - h.s_before
    };
    if ext.is_finite() && ext > lo && ext < hi {
        s = ext;
    }
    let mut slope = h.slope;
    let mut slope_age = h.slope_age + 1;
    let (dth0, len0, d0) = family_eval_slope(&st, &c, s);
    if d0.is_finite() && d0 > 0.0 {
        slope = d0;
        slope_age = 0;
    }
    let mut f = dth0 - adt;
    let mut len = len0;
    for k in 0..=8 {
        if f.abs() <= tol {
            break;
        }
        if !(slope.is_finite() && slope != 0.0) {
            return None;
        }
        let s_new = s - f / slope;
        // One-evaluation finish: with the ends' phi fixed, the first variation gives
        // dL = c d(dtheta) along the family, so a small residual f is removed to second order
        // by s -> s - f / slope and L -> L - c f (error O(f^2), below 1e-14 for
        // |f| <= 1e-8 |dtheta|).
        // The step leaves an error f (1 - slope_true / slope) in dtheta: a secant slope carried
        // over from earlier steps drifts with the ends, so after SLOPE_MAX_AGE steps it is
        // refreshed (a second evaluation) unless f is already tiny, to keep the velocity
        // accurate.
        let f_max = if slope_age < SLOPE_MAX_AGE {
            ONE_STEP_RESIDUAL
        } else {
            STALE_SLOPE_RESIDUAL
        };
        if f.abs() <= f_max * adt.max(1.0) && s_new > lo && s_new < hi {
            len -= s.sqrt() * f;
            s = s_new;
            f = 0.0;
            break;
        }
        if k == 8
            || !(s_new >= lo && s_new <= hi)
            || (s_new == hi && !matches!(c.family, Family::Bound { .. }))
        {
            return None;
        }
        let (dth, l, d) = family_eval_slope(&st, &c, s_new);
        let f_new = dth - adt;
        if d.is_finite() && d > 0.0 {
            slope = d;
            slope_age = 0;
        } else if s_new != s && f_new != f {
            slope = (f_new - f) / (s_new - s);
            slope_age = 0;
        }
        s = s_new;
        f = f_new;
        len = l;
    }
    if f.abs() > tol || !len.is_finite() {
        return None;
    }
    c.s = s;
    c.par = super::clairaut::Param::from_s(&st.band, s);
    c.length = len;
    let (v0, _) = velocities(&st, &c);
    let res = LogResult {
        velocity: [v0[0] * len, v0[1] * len],
        distance: len,
        on_cut_locus: false,
        near_cut_locus: margin < NEAR_CUT_TOLERANCE * len.max(1.0),
        margin,
        warm: true,
    };
    Some((
        res,
        HintState {
            s_before: h.cand.s,
            s_before2: h.s_before,
            inertia: *inertia,
            q,
            r,
            cell: h.cell,
            cand: c,
            slope,
            slope_age,
            margin,
            side: h.side,
        },
    ))
}

/// Warm-started log map for control loops (see the module docs); falls back to [`log`].
pub fn log_warm(inertia: &Inertia, q: Config, r: Config, hint: &mut LogHint) -> Result<LogResult> {
    check_finite(&[q.theta, q.phi, r.theta, r.phi], "point")?;
    if let Some(h) = &hint.state
        && let Some((res, next)) = warm_step(inertia, q, r, h)
    {
        hint.state = Some(next);
        return Ok(res);
    }
    let m = minimal_geodesics(inertia, q, r)?;
    let res = result(inertia, q, &m);
    hint.state = None;
    if !inertia.is_flat() && !m.on_cut_locus {
        // Rebuild the candidate of the chosen geodesic for the next warm step.
        let g = &m.geodesics[0];
        let st = Setup::new(inertia, q, r);
        let (turns, up) = match g.family {
            Family::Bound { turns, up } => (turns, up),
            _ => (0, g.displacement[1] > 0.0),
        };
        let c = Cand {
            s: g.clairaut * g.clairaut,
            par: super::clairaut::Param::from_s(&st.band, g.clairaut * g.clairaut),
            length: g.length,
            dtheta: g.displacement[0],
            dpsi: g.displacement[1],
            up,
            turns,
            family: g.family,
            winding: g.winding,
        };
        let ds = 1e-7 * c.s.max(1e-3);
        let (lo, hi) = family_range(&st, &c);
        let s2 = if c.s + ds <= hi { c.s + ds } else { c.s - ds };
        let slope = if s2 > lo {
            (family_eval(&st, &c, s2).0 - family_eval(&st, &c, c.s).0) / (s2 - c.s)
        } else {
            f64::NAN
        };
        hint.state = Some(HintState {
            s_before: f64::NAN,
            s_before2: f64::NAN,
            inertia: *inertia,
            q,
            r,
            cell: cell_of(inertia, q),
            cand: c,
            slope,
            slope_age: 0,
            margin: m.margin,
            side: side_of(&st, &c),
        });
    }
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::exp::exp;
    use crate::geometry::testutil::{Rng, test_inertias};

    #[test]
    fn exp_of_log_returns_to_r_and_norm_is_distance() {
        for (name, i) in test_inertias() {
            let mut rng = Rng(99);
            for _ in 0..if cfg!(debug_assertions) { 15 } else { 200 } {
                let q = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
                let r = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
                let l = log(&i, q, r).unwrap();
                let v = l.velocity;
                let n = (i.a(q.phi) * v[0] * v[0] + i.jy() * v[1] * v[1]).sqrt();
                assert!((n - l.distance).abs() < 1e-12 * l.distance.max(1.0));
                let e = exp(&i, q, v, 1.0).unwrap().end;
                let miss =
                    (shortest_diff(e.theta, r.theta).abs()).max(shortest_diff(e.phi, r.phi).abs());
                assert!(miss < 1e-9, "{name} {q:?} {r:?} miss {miss}");
            }
        }
    }

    /// Run `log_warm` along `path(k)`, k = 0..n, checking it against the cold `log` at every
    /// step (distance to 1e-11, velocity to 1e-8 off the cut locus); returns how often the warm
    /// path was taken.
    fn warm_tracks_cold(
        name: &str,
        i: &Inertia,
        n: usize,
        path: impl Fn(usize) -> (Config, Config),
    ) -> usize {
        let mut hint = LogHint::default();
        let mut warm_count = 0;
        for k in 0..n {
            let (q, r) = path(k);
            let w = log_warm(i, q, r, &mut hint).unwrap();
            let c = log(i, q, r).unwrap();
            warm_count += w.warm as usize;
            assert!(
                (w.distance - c.distance).abs() < 1e-11,
                "{name} k={k} {w:?} {c:?}"
            );
            if !c.near_cut_locus {
                assert!(
                    (w.velocity[0] - c.velocity[0]).abs() < 1e-8
                        && (w.velocity[1] - c.velocity[1]).abs() < 1e-8,
                    "{name} k={k} {w:?} {c:?}"
                );
            }
        }
        warm_count
    }

    #[test]
    fn warm_log_tracks_cold_log_along_a_moving_target() {
        for (name, i) in test_inertias() {
            let q = Config::new(0.3, 0.4);
            let warm_count = warm_tracks_cold(name, &i, 400, |k| {
                let t = k as f64 * 0.01;
                let r = Config::new(2.0 + 0.5 * t, 1.0 + 0.3 * (3.0 * t).sin());
                (Config::new(q.theta + 0.01 * t, q.phi), r)
            });
            assert!(
                warm_count > 200,
                "{name}: warm path used {warm_count} times"
            );
        }
    }

    #[test]
    fn warm_log_tracks_cold_log_when_both_ends_move() {
        // the control-loop benchmark: q and r both move every step
        let (q0, r0) = (Config::new(0.3, 0.2), Config::new(2.0, 1.1));
        let (n, h) = if cfg!(debug_assertions) {
            (400, 5e-3)
        } else {
            (4000, 5e-4)
        };
        for (name, i) in test_inertias() {
            let warm_count = warm_tracks_cold(name, &i, n, |k| {
                let s = (k + 1) as f64 * h;
                (
                    Config::new(q0.theta + s, q0.phi + 0.5 * s),
                    Config::new(r0.theta - 0.3 * s, r0.phi),
                )
            });
            assert!(
                warm_count > n * 3 / 4,
                "{name}: warm path used {warm_count} times"
            );
        }
    }

    #[test]
    fn cut_locus_points_are_reported_and_tie_break_is_deterministic() {
        let i = Inertia::figure10();
        let q = Config::new(0.2, 0.9);
        let r = Config::new(0.2 + PI, 2.0); // antipodal meridian: always a cut point
        let a = log(&i, q, r).unwrap();
        let b = log(&i, q, r).unwrap();
        assert!(a.on_cut_locus && a.near_cut_locus);
        assert_eq!(a.velocity, b.velocity);
        assert!(a.velocity.iter().all(|x| x.is_finite()));
    }
}
