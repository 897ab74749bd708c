//! Sampled minimal geodesics built from their Clairaut quadrature (docs/theory.md section 10.5),
//! not by integrating forward from a rounded initial velocity.
//!
//! A geodesic of a family is a sequence of psi-monotone legs (between p, the turning points and
//! the end); each leg is cut at the a_max and a_min parallels into pieces inside one half cell
//! psi = psi_c + side x, x in [0, pi/2] (psi_c a multiple of pi). Along a piece, the integrals
//! H(x) = int_0^x (I1, I2) of [`super::clairaut`] give the arc length
//! L = sqrt(jy) (s I1 + I2) and the theta advance c sqrt(jy) I1 as functions of x, and a sample
//! at arc length l is the root of L(x) = l. Near the a_min parallel (crossing) or a turning
//! point next to the separatrix (bound) x cannot resolve the geodesic (it stays within e^-v of
//! pi/2 for most of its length), so pieces are parametrized by the half-cell coordinate zeta:
//! x itself (crossing core, x <= pi/3) or tau (bound core, sin psi = k sin tau), then the edge
//! variable u of [`Band::edge`] counted from the core's end. L is smooth and increasing in zeta
//! everywhere, with dL/dzeta the integrand, so Newton's method (bisection-safeguarded) finds
//! each sample to rounding.
//!
//! The path ends at the end lift p + displacement of the geodesic: its phi by construction, its
//! theta because the family was solved to dtheta within 1e-12 relative; that residual is spread
//! over the path (theta advances scaled by target / computed), and the last point is the lift.
//! Arc length is the reported length to the same 1e-12.

use super::clairaut::{Band, Edge, Pair, Param};
use super::error::{GeometryError, Result};
use super::families::bound::solve_bound;
use super::families::monotone::solve_monotone;
use super::geodesic::{Family, Geodesic};
use crate::model::Inertia;
use crate::torus::Config;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, PI};

const SIN_PSI_C: f64 = 0.866_025_403_784_438_6; // sin(pi/3)
const COT_PSI_C: f64 = 0.577_350_269_189_625_8; // cot(pi/3)

/// The half-cell coordinate of one Clairaut parameter (see the module docs).
struct HalfCell<'a> {
    b: &'a Band,
    cp: Param,
    crossing: bool,
    /// sqrt(k^2) (bound regime).
    k: f64,
    /// zeta where the core ends (pi/3 crossing; tau_c or pi/2 bound).
    z_core: f64,
    /// Edge: u at the core's end (u decreases as zeta grows), and whether there is an edge.
    u_c: f64,
    has_edge: bool,
    /// Largest zeta: the a_min parallel (crossing) or the turning point (bound).
    z_max: f64,
}

impl<'a> HalfCell<'a> {
    fn new(b: &'a Band, cp: Param) -> Self {
        let crossing = cp.eps > 0.0;
        if crossing {
            let u_c = b.edge_u(cp, Edge::Crossing, COT_PSI_C);
            let u0 = b.edge_u(cp, Edge::Crossing, 0.0);
            return Self {
                b,
                cp,
                crossing,
                k: 1.0,
                z_core: FRAC_PI_3,
                u_c,
                has_edge: true,
                z_max: FRAC_PI_3 + (u_c - u0),
            };
        }
        let k2 = cp.k2.clamp(0.0, 1.0);
        let k = k2.sqrt();
        if k <= SIN_PSI_C {
            return Self {
                b,
                cp,
                crossing,
                k,
                z_core: FRAC_PI_2,
                u_c: 0.0,
                has_edge: false,
                z_max: FRAC_PI_2,
            };
        }
        let tau_c = (SIN_PSI_C / k).asin();
        let t_c = (k2 - 0.75).max(0.0).sqrt() / SIN_PSI_C;
        let u_c = b.edge_u(cp, Edge::Bound, t_c);
        let u0 = b.edge_u(cp, Edge::Bound, 0.0);
        Self {
            b,
            cp,
            crossing,
            k,
            z_core: tau_c,
            u_c,
            has_edge: true,
            z_max: tau_c + (u_c - u0),
        }
    }

    fn edge(&self) -> Edge {
        if self.crossing {
            Edge::Crossing
        } else {
            Edge::Bound
        }
    }

    /// zeta of the point x = |psi - psi_c| in [0, pi/2] (clamped to the turning point).
    fn zeta_of_x(&self, x: f64) -> f64 {
        let x = x.clamp(0.0, FRAC_PI_2);
        if self.crossing {
            if x <= FRAC_PI_3 {
                return x;
            }
            let t = if x >= FRAC_PI_2 { 0.0 } else { 1.0 / x.tan() };
            return self.z_core + (self.u_c - self.b.edge_u(self.cp, Edge::Crossing, t));
        }
        let sx = x.sin();
        if sx * sx >= self.cp.k2 {
            return self.z_max;
        }
        let tau = (sx / self.k).asin().min(FRAC_PI_2);
        if tau <= self.z_core || !self.has_edge {
            return tau.min(self.z_core);
        }
        let cx = if x >= FRAC_PI_2 { 0.0 } else { x.cos() };
        let rem = (cx * cx - self.cp.kp2).max(0.0);
        let t = rem.sqrt() / sx;
        (self.z_core + (self.u_c - self.b.edge_u(self.cp, Edge::Bound, t))).min(self.z_max)
    }

    /// x = |psi - psi_c| at zeta.
    fn x_of(&self, z: f64) -> f64 {
        if z <= self.z_core {
            return if self.crossing {
                z
            } else {
                (self.k * z.sin()).min(1.0).asin()
            };
        }
        let (_, r2) = self.b.edge_r(self.cp, self.edge());
        let u = self.u_c - (z - self.z_core);
        let t = 0.5 * (u.exp() - r2 * (-u).exp()).max(0.0);
        // y = pi/2 - x: tan y = t (crossing), tan y = sqrt(t^2 + k'^2) / k (bound)
        let y = if self.crossing {
            t.atan()
        } else {
            (t * t + r2).sqrt().atan2(self.k)
        };
        FRAC_PI_2 - y
    }

    /// dH/dzeta: the integrands of H at zeta (in the core variable, or the edge's u).
    fn dh(&self, z: f64) -> Pair {
        let (a_max, delta, top) = (self.b.a_max, self.b.delta, self.cp.top);
        if z <= self.z_core || !self.has_edge {
            return if self.crossing {
                let d = delta * z.sin().powi(2);
                let as_ = top - d;
                let i1 = 1.0 / ((a_max - d) * as_).sqrt();
                (i1, as_ * i1)
            } else {
                let (k2, sd) = (self.cp.k2, self.b.delta.sqrt());
                let st2 = z.sin().powi(2);
                let sp2 = k2 * st2;
                let m = 1.0 / (sd * ((1.0 - sp2) * (a_max - delta * sp2)).sqrt());
                (m, m * delta * k2 * (1.0 - st2))
            };
        }
        let (_, r2) = self.b.edge_r(self.cp, self.edge());
        let u = self.u_c - (z - self.z_core);
        let t = 0.5 * (u.exp() - r2 * (-u).exp());
        let t2 = t * t;
        if self.crossing {
            let ed = self.cp.eps.max(0.0) + delta;
            let g = 1.0 / (self.b.a_min + a_max * t2).sqrt();
            let as_ = ed * (t2 + r2) / (1.0 + t2);
            let k = 1.0 / ed.sqrt();
            (k * g, k * g * as_)
        } else {
            let g = 1.0 / (self.cp.s + a_max * t2).sqrt();
            let k = 1.0 / delta.sqrt();
            (k * g, k * delta * self.cp.k2 * t2 * g / (1.0 + t2))
        }
    }

    /// H(zeta) = int_0^x(zeta) (I1, I2).
    fn h(&self, z: f64) -> Pair {
        let (a_max, delta, top) = (self.b.a_max, self.b.delta, self.cp.top);
        let zc = z.min(self.z_core);
        let mut r = if zc <= 0.0 {
            (0.0, 0.0)
        } else if self.crossing {
            gauss(zc, |psi| {
                let d = delta * psi.sin().powi(2);
                let as_ = top - d;
                let i1 = 1.0 / ((a_max - d) * as_).sqrt();
                (i1, as_ * i1)
            })
        } else {
            let (k2, sd) = (self.cp.k2, self.b.delta.sqrt());
            gauss(zc, |tau| {
                let st2 = tau.sin().powi(2);
                let sp2 = k2 * st2;
                let m = 1.0 / (sd * ((1.0 - sp2) * (a_max - delta * sp2)).sqrt());
                (m, m * delta * k2 * (1.0 - st2))
            })
        };
        if z > self.z_core && self.has_edge {
            let u = self.u_c - (z - self.z_core);
            let e = self.b.edge(self.cp, self.edge(), u, self.u_c);
            r = (r.0 + e.0, r.1 + e.1);
        }
        r
    }
}

/// int_0^hi f by 16-point Gauss-Legendre on panels of at most 0.35 rad (the core integrands are
/// analytic well beyond: error below 1e-15 relative).
fn gauss(hi: f64, f: impl FnMut(f64) -> (f64, f64)) -> Pair {
    super::quad::integrate2(0.0, hi, 0.35, f)
}

/// One piece: psi = psi_c + side x(zeta), zeta from z0 to z1 (either order).
#[derive(Clone, Copy)]
struct Piece {
    psi_c: f64,
    side: f64,
    z0: f64,
    z1: f64,
    h0: Pair,
    /// (I1, I2) over the piece (over |dpsi|).
    di: Pair,
}

/// The pieces of the psi-monotone leg from psi_a to psi_b (any real values; turning points are
/// given as the exact value x = pi/2 clamped by [`HalfCell::zeta_of_x`]).
fn leg_pieces(hc: &HalfCell, psi_a: f64, psi_b: f64, out: &mut Vec<Piece>) {
    if psi_a == psi_b {
        return;
    }
    let dir = if psi_b > psi_a { 1.0 } else { -1.0 };
    // break points: multiples of pi/2 strictly between
    let mut cuts = vec![psi_a];
    let (m0, m1) = if dir > 0.0 {
        (
            (psi_a / FRAC_PI_2).floor() as i64 + 1,
            (psi_b / FRAC_PI_2).ceil() as i64 - 1,
        )
    } else {
        (
            (psi_b / FRAC_PI_2).floor() as i64 + 1,
            (psi_a / FRAC_PI_2).ceil() as i64 - 1,
        )
    };
    let mut mids: Vec<f64> = (m0..=m1).map(|m| m as f64 * FRAC_PI_2).collect();
    if dir < 0.0 {
        mids.reverse();
    }
    cuts.extend(mids);
    cuts.push(psi_b);
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a == b {
            continue;
        }
        let mid = 0.5 * (a + b);
        let psi_c = (mid / PI).round() * PI;
        let side = if mid >= psi_c { 1.0 } else { -1.0 };
        let xa = ((a - psi_c) * side).clamp(0.0, FRAC_PI_2);
        let xb = ((b - psi_c) * side).clamp(0.0, FRAC_PI_2);
        let (z0, z1) = (hc.zeta_of_x(xa), hc.zeta_of_x(xb));
        let (h0, h1) = (hc.h(z0), hc.h(z1));
        out.push(Piece {
            psi_c,
            side,
            z0,
            z1,
            h0,
            di: ((h1.0 - h0.0).abs(), (h1.1 - h0.1).abs()),
        });
    }
}

/// The geodesic `g` from `from`, sampled at `n` >= 2 points equally spaced in arc length
/// (unwrapped angles, from `from` to the end lift `from + g.displacement`).
pub fn geodesic_path(
    inertia: &Inertia,
    from: Config,
    g: &Geodesic,
    n: usize,
) -> Result<Vec<Config>> {
    let n = n.max(2);
    let end = Config::new(from.theta + g.displacement[0], from.phi + g.displacement[1]);
    let lerp = |k: usize| {
        let f = k as f64 / (n - 1) as f64;
        if k == n - 1 {
            end
        } else {
            Config::new(
                from.theta + f * g.displacement[0],
                from.phi + f * g.displacement[1],
            )
        }
    };
    match g.family {
        Family::Zero => return Ok(vec![from; n]),
        // straight in the coordinates, at constant speed
        Family::Flat | Family::Meridian | Family::Parallel => {
            return Ok((0..n).map(lerp).collect());
        }
        Family::Monotone | Family::Bound { .. } => {}
    }
    let b = Band::new(inertia);
    let psi0 = from.phi - b.phi_star;
    let j = (psi0 / PI).round();
    let psi_p = psi0 - j * PI;
    let base = b.phi_star + j * PI;
    let (dt, dp) = (g.displacement[0], g.displacement[1]);
    let adt = dt.abs();
    let psi_t = psi_p + dp;
    let fail = || GeometryError::NotConverged {
        what: "geodesic path (family re-solve)",
        iterations: 0,
        residual: 0.0,
    };
    if adt == 0.0 {
        return Ok((0..n).map(lerp).collect());
    }
    let cp = match g.family {
        Family::Bound { turns, up } => {
            solve_bound(&b, psi_p, psi_t, adt, (turns, up), None, None)
                .ok_or_else(fail)?
                .0
        }
        _ => {
            solve_monotone(&b, psi_p, psi_t, adt, Some(g.clairaut * g.clairaut))
                .ok_or_else(fail)?
                .0
        }
    };
    let hc = HalfCell::new(&b, cp);
    let mut pieces = Vec::new();
    match g.family {
        Family::Bound { turns, up } => {
            // turning points at +-pi/2 in x (clamped to the turning point by zeta_of_x)
            let mut at = psi_p;
            let mut sgn = if up { 1.0 } else { -1.0 };
            for _ in 0..turns {
                leg_pieces(&hc, at, sgn * FRAC_PI_2, &mut pieces);
                at = sgn * FRAC_PI_2;
                sgn = -sgn;
            }
            // the last leg, from the last turning point (the pieces clamp it) to psi_t
            leg_pieces(&hc, at, psi_t, &mut pieces);
        }
        _ => leg_pieces(&hc, psi_p, psi_t, &mut pieces),
    }
    let (s, sj) = (cp.s, b.sqrt_jy());
    let len_of = |i: Pair| sj * (s * i.0 + i.1);
    let total_i1: f64 = pieces.iter().map(|p| p.di.0).sum();
    let total_len: f64 = pieces.iter().map(|p| len_of(p.di)).sum();
    if !(total_i1 > 0.0 && total_len.is_finite()) {
        return Err(fail());
    }
    // theta advance per unit I1, scaled so that the path ends exactly at the target lift
    let th_per_i1 = dt / total_i1;
    let mut out = Vec::with_capacity(n);
    out.push(from);
    let (mut k, mut l_start, mut i1_start) = (0usize, 0.0, 0.0);
    let mut z_prev = f64::NAN;
    for m in 1..n - 1 {
        let l = total_len * m as f64 / (n - 1) as f64;
        while k + 1 < pieces.len() && l > l_start + len_of(pieces[k].di) {
            l_start += len_of(pieces[k].di);
            i1_start += pieces[k].di.0;
            k += 1;
            z_prev = f64::NAN;
        }
        let pc = pieces[k];
        let target = (l - l_start).clamp(0.0, len_of(pc.di));
        let (z, i) = solve_piece(&hc, &pc, target, len_of, z_prev);
        z_prev = z;
        let x = hc.x_of(z);
        out.push(Config::new(
            from.theta + th_per_i1 * (i1_start + i.0),
            base + pc.psi_c + pc.side * x,
        ));
    }
    out.push(end);
    Ok(out)
}

/// zeta in the piece where the arc length from its start is `target`, and (I1, I2) from the
/// piece start there. Newton on zeta with dL/dzeta = sqrt(jy) (s dI1 + dI2) from the integrands
/// ([`HalfCell::dh`]), replaced by bisection of the bracket when a step leaves it.
fn solve_piece(
    hc: &HalfCell,
    pc: &Piece,
    target: f64,
    len_of: impl Fn(Pair) -> f64,
    z_prev: f64,
) -> (f64, Pair) {
    let from_start = |z: f64| {
        let h = hc.h(z);
        ((h.0 - pc.h0.0).abs(), (h.1 - pc.h0.1).abs())
    };
    let total = len_of(pc.di);
    let (mut lo, mut hi) = (0.0, 1.0); // fraction of the piece in zeta
    let zeta = |f: f64| pc.z0 + f * (pc.z1 - pc.z0);
    let mut f = if z_prev.is_finite() && pc.z1 != pc.z0 {
        ((z_prev - pc.z0) / (pc.z1 - pc.z0)).clamp(0.0, 1.0)
    } else if total > 0.0 {
        target / total
    } else {
        0.0
    };
    let mut last = (f, from_start(zeta(f)));
    for _ in 0..200 {
        let i = last.1;
        let r = len_of(i) - target;
        if r.abs() <= 1e-14 * total.max(1.0) {
            break;
        }
        if r < 0.0 {
            lo = f
        } else {
            hi = f
        }
        if hi - lo <= 1e-16 {
            break;
        }
        // dL/df: the integrands at zeta times the piece's length in zeta
        let slope = len_of(hc.dh(zeta(f))) * (pc.z1 - pc.z0).abs();
        let mut fnew = f - r / slope;
        if !(fnew > lo && fnew < hi && slope.is_finite()) {
            fnew = 0.5 * (lo + hi);
        }
        f = fnew;
        last = (f, from_start(zeta(f)));
    }
    (zeta(last.0), last.1)
}
