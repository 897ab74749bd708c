//! Clairaut quadratures for unit-speed geodesics of ds^2 = a(phi) dtheta^2 + jy dphi^2
//! (docs/theory.md sections 5 and 10.1).
//!
//! Band coordinate: psi = phi - phi*, phi* the a_max parallel, so that
//! a(psi) = a_max - delta sin^2 psi, delta = |D|, a_min = a_max - delta (period pi, even).
//! A "cell" is psi in [-pi/2, pi/2]: the band of the a_max parallel psi = 0 between two a_min
//! parallels. With s = c^2 (c = a theta' the Clairaut constant of a unit-speed geodesic),
//! along an arc on which psi is monotone (docs/theory.md (T17), section 10.1):
//!
//! ```text
//! dtheta = c sqrt(jy) I1,  I1 = int dpsi / sqrt(a (a - s))
//! L      = sqrt(jy) (s I1 + I2),  I2 = int sqrt((a - s) / a) dpsi
//! ```
//!
//! Both are computed from one signed antiderivative [`Band::half`] (int_0^x for x in
//! [0, pi/2]) by symmetry and periodicity. Substitutions (each makes the integrand analytic
//! in a strip around the real axis, so fixed-node Gauss-Legendre converges geometrically):
//!
//! * crossing (s < a_min), core |psi| <= pi/3: psi itself;
//! * crossing, edge near the a_min parallel, y = pi/2 - psi, eps = a_min - s:
//!   tan y = r sinh w, r = sqrt(eps / (eps + delta)) gives dpsi / sqrt(a - s) =
//!   cos y dw / sqrt(eps + delta) (the log(1/eps) growth becomes the length of the w range);
//! * bound (s >= a_min), k^2 = (a_max - s) / delta: sin psi = k sin tau gives
//!   dpsi / sqrt(a - s) = dtau / (sqrt(delta) cos psi), removing the turning-point singularity
//!   (a half-oscillation is tau in [-pi/2, pi/2]);
//! * bound near the separatrix (k > sin(pi/3)), tau = pi/2 - sigma, tan sigma = k' sinh w,
//!   k' = sqrt(1 - k^2): dpsi / sqrt(a - s) = cos sigma dw / sqrt(delta).
//!
//! Both edges are integrated in u = w + ln r (r = sqrt(eps / (eps + delta)) or k'), so that
//! t = r sinh w = (e^u - r^2 e^-u) / 2 never overflows, and the stretch t < 3e-9 sqrt(a_min /
//! a_max) next to the a_min parallel or the turning point, whose u-length ln(1/eps)/2 grows
//! without bound, is integrated in closed form ([`Band::edge`]). With the log distance
//! [`Param::ln_sep`] this covers eps down to e^-10^6 (far below the smallest double): minimal
//! geodesics of inertias with jy << |D| hug the separatrix that closely.

use crate::model::Inertia;
use std::f64::consts::{FRAC_PI_2, PI};

use super::quad::{integrate3_exp, panel_sin2_from0, sin2_table};
use std::cell::Cell;
use std::sync::LazyLock;

/// sin^2 at the quadrature nodes of the fixed core intervals [0, pi/3] (psi) and [0, pi/2] (tau).
struct Tables {
    psi: [f64; 16],
    tau: [f64; 16],
}

static TABLES: LazyLock<Tables> = LazyLock::new(|| Tables {
    psi: sin2_table(PSI_C),
    tau: sin2_table(FRAC_PI_2),
});

#[inline]
fn tables() -> &'static Tables {
    &TABLES
}

/// A pair of integrals (I1, I2) as defined in the module docs.
pub type Pair = (f64, f64);
/// (I1, I2, K) with K = eps dI1/ds = dI1/dv (eps = a_min e^-v): the slope in the separatrix
/// variable, finite however small eps is (dI1/ds itself is K / eps).
pub type Triple = (f64, f64, f64);

const PSI_C: f64 = PI / 3.0;
const SIN_PSI_C: f64 = 0.866_025_403_784_438_6; // sin(pi/3)
const COT_PSI_C: f64 = 0.577_350_269_189_625_8; // cot(pi/3)
const HMAX_PSI: f64 = 1.05;
const HMAX_TAU: f64 = 1.6;
const HMAX_W: f64 = 3.2;

/// The Clairaut parameter of a unit-speed geodesic held three ways, each computed directly by
/// the caller so that none loses precision: s = c^2, top = a_max - s = delta k^2 (small near the
/// a_max parallel) and eps = a_min - s (small near the separatrix; > 0 crossing, <= 0 bound).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    pub s: f64,
    pub top: f64,
    pub eps: f64,
    /// k^2 = top / delta (turning point sin^2 psi_t in the bound regime).
    pub k2: f64,
    /// k'^2 = -eps / delta = 1 - k^2 (cos^2 psi_t in the bound regime).
    pub kp2: f64,
    /// ln(|eps| / delta) = ln |k'^2|, the log distance to the separatrix, exact even where eps
    /// itself underflows (minimal geodesics of a small jy hug the separatrix to e^-1000 and
    /// beyond: the theta advance grows like sqrt(jy / delta) ln(1 / eps)). There eps is held at
    /// +-[`f64::MIN_POSITIVE`] (its sign still tells the regime) and the edge substitutions
    /// use this field. NaN when eps itself is exact (the constructors from s, top and eps):
    /// then [`Param::ln_sep`] computes it from eps, only where an edge needs it.
    ln_sep: f64,
}

impl Param {
    /// ln(|eps| / delta), see the field.
    #[inline]
    pub fn ln_sep(&self, b: &Band) -> f64 {
        if self.ln_sep.is_nan() {
            (self.eps.abs() / b.delta).ln()
        } else {
            self.ln_sep
        }
    }
    /// From s = c^2.
    pub fn from_s(b: &Band, s: f64) -> Self {
        let (top, eps) = (b.a_max - s, b.a_min - s);
        Self {
            s,
            top,
            eps,
            k2: top / b.delta,
            kp2: -eps / b.delta,
            ln_sep: f64::NAN,
        }
    }
    /// From top = a_max - s.
    pub fn from_top(b: &Band, top: f64) -> Self {
        let eps = top - b.delta;
        Self {
            s: b.a_max - top,
            top,
            eps,
            k2: top / b.delta,
            kp2: -eps / b.delta,
            ln_sep: f64::NAN,
        }
    }
    /// From eps = a_min - s.
    pub fn from_eps(b: &Band, eps: f64) -> Self {
        let top = b.delta + eps;
        Self {
            s: b.a_min - eps,
            top,
            eps,
            k2: top / b.delta,
            kp2: -eps / b.delta,
            ln_sep: f64::NAN,
        }
    }
    /// Crossing regime at eps = a_min e^-v, for any v >= 0 (eps held at
    /// [`f64::MIN_POSITIVE`] once it underflows; [`Param::ln_sep`] stays exact).
    pub fn crossing_v(b: &Band, v: f64) -> Self {
        let eps = (b.a_min * (-v).exp()).max(f64::MIN_POSITIVE);
        Self {
            ln_sep: (b.a_min / b.delta).ln() - v,
            ..Self::from_eps(b, eps)
        }
    }
    /// Bound regime with turning point sin^2 psi_t = sin2 + cos2 (1 - e^-v), where
    /// sin2 + cos2 = 1 are given exactly (v = 0: the turning point is the end with those values,
    /// so the turning-point test in [`Band::half`] is exact there).
    pub fn bound(b: &Band, sin2: f64, cos2: f64, v: f64) -> Self {
        let e = (-v).exp();
        let kp2 = cos2 * e;
        let k2 = sin2 + cos2 * -(-v).exp_m1();
        Self {
            s: b.a_min + b.delta * kp2,
            top: b.delta * k2,
            eps: -b.delta * kp2,
            k2,
            kp2,
            ln_sep: cos2.ln() - v,
        }
    }
}

/// Precomputed constants of the band coordinate for one (non-flat) inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// a_max = iz + max(jx, jz).
    pub a_max: f64,
    /// a_min = iz + min(jx, jz).
    pub a_min: f64,
    /// delta = |jz - jx| = a_max - a_min.
    pub delta: f64,
    /// jy.
    pub jy: f64,
    /// phi of the a_max parallel in [0, pi) (psi = phi - phi_star).
    pub phi_star: f64,
    sqrt_delta: f64,
    sqrt_jy: f64,
    /// Edge substitutions: below t = tan y = T_FLAT sqrt(a_min / a_max) the edge integrand is
    /// constant to 1e-17 relative and integrated in closed form ([`Band::edge`]).
    t_flat: f64,
    ln_2t_flat: f64,
}

/// See [`Band`]'s `t_flat`: a_max t^2 / (2 a_min) <= 4.5e-18 below it.
const T_FLAT: f64 = 3e-9;

/// u(t) = ln(t + sqrt(t^2 + r^2)) (= asinh(t / r) + ln r), with u(0) = ln r given as `ln_r`.
#[inline]
fn u_of(t: f64, ln_r: f64, r2: f64) -> f64 {
    if t <= 0.0 {
        ln_r
    } else {
        let q = (t * t + r2).sqrt();
        let u = (t + q).ln();
        // t + q loses nothing; near t = 0 (t << r) its log is ln r + t / r to first order
        u.max(ln_r)
    }
}

/// Which edge: crossing (y = pi/2 - psi, tan y = t, the a_min parallel at t = 0) or bound
/// (tan sigma = t, the turning point at t = 0).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Edge {
    Crossing,
    Bound,
}

#[inline]
fn add(a: Pair, b: Pair) -> Pair {
    (a.0 + b.0, a.1 + b.1)
}
#[inline]
fn scale(a: Pair, k: f64) -> Pair {
    (a.0 * k, a.1 * k)
}

impl Band {
    /// Band constants of `inertia` (delta may be 0 for a flat inertia; callers use the closed
    /// form then).
    pub fn new(inertia: &Inertia) -> Self {
        let delta = inertia.cap_d().abs();
        Self {
            a_max: inertia.a_max(),
            a_min: inertia.a_min(),
            delta,
            jy: inertia.jy(),
            phi_star: inertia.a_max_parallel(),
            sqrt_delta: delta.sqrt(),
            sqrt_jy: inertia.jy().sqrt(),
            t_flat: T_FLAT * (inertia.a_min() / inertia.a_max()).sqrt(),
            ln_2t_flat: (2.0 * T_FLAT * (inertia.a_min() / inertia.a_max()).sqrt()).ln(),
        }
    }

    /// (ln r, r^2) of the edge substitution t = r sinh w: r^2 = eps / (eps + delta) (crossing)
    /// or k'^2 (bound), from [`Param::ln_sep`] so that neither underflows into 0 unnoticed.
    #[inline]
    pub(crate) fn edge_r(&self, cp: Param, edge: Edge) -> (f64, f64) {
        let ln_sep = cp.ln_sep(self);
        let ln_r2 = match edge {
            Edge::Crossing => ln_sep - (cp.eps.max(0.0) / self.delta).ln_1p(),
            Edge::Bound => ln_sep,
        };
        (0.5 * ln_r2, ln_r2.exp())
    }

    /// The edge integrals (I1, I2, K) over u in [u0, u1] (u0 <= u1), u = w + ln r the shifted
    /// sinh variable (t = (e^u - r^2 e^-u) / 2 = r sinh w, q = sqrt(t^2 + r^2) = r cosh w):
    ///
    /// * crossing: dpsi / sqrt(a - s) = cos y du / sqrt(eps + delta), integrands
    ///   (g, g (a - s), K) / sqrt(eps + delta), g = 1 / sqrt(a_min + a_max t^2),
    ///   a - s = (eps + delta) q^2 / (1 + t^2), K = eps dI1/ds = 0.5 g (1 + t^2) r^2 / q^2;
    /// * bound: (g, delta k^2 t^2 g / (1 + t^2), 0) / sqrt(delta), g = 1 / sqrt(s + a_max t^2).
    ///
    /// Below t_flat (the neighbourhood of the a_min parallel or of the turning point, of length
    /// ~ln(1/eps)/2 in u) g and 1 + t^2 are constant to 1e-17 and the integrals are closed forms:
    /// int du = du, int q^2 du = (t q + r^2 u) / 2, int r^2 / q^2 du = t / q. So the cost does
    /// not grow with ln(1/eps), and eps may be far below the smallest double.
    pub(crate) fn edge(&self, cp: Param, edge: Edge, u0: f64, u1: f64) -> Triple {
        let lr = self.edge_r(cp, edge);
        self.edge_inner::<false>(cp, edge, lr, u0, u1, None)
    }

    /// [`Band::edge`] between the points t0 < t1 (tan y or tan sigma), the substitution's
    /// constants computed once and the closed-form part taken at the given t.
    #[inline]
    pub(crate) fn edge_t<const D: bool>(&self, cp: Param, edge: Edge, t0: f64, t1: f64) -> Triple {
        let lr = self.edge_r(cp, edge);
        let (u0, u1) = (u_of(t0, lr.0, lr.1), u_of(t1, lr.0, lr.1));
        self.edge_inner::<D>(cp, edge, lr, u0, u1, Some((t0, t1)))
    }

    /// See [`Band::edge`]; with `D` the bound edge's third integral is the v-derivative of
    /// its I1 at fixed t ends (v the root variable of [`Param::bound`], r^2 = k'^2 = cos2 e^-v,
    /// s = a_min + delta r^2): d/dv (g / q) = (g / q) X, X = r^2 / (2 q^2) + delta r^2 g^2 / 2,
    /// so in u the integrand is g X (below t_flat: g0 (t / q / 2 + delta r^2 g0^2 u / 2)).
    fn edge_inner<const D: bool>(
        &self,
        cp: Param,
        edge: Edge,
        (ln_r, r2): (f64, f64),
        u0: f64,
        u1: f64,
        ts: Option<(f64, f64)>,
    ) -> Triple {
        // (also an empty or NaN range)
        if u1.partial_cmp(&u0) != Some(std::cmp::Ordering::Greater) {
            return (0.0, 0.0, 0.0);
        }
        let (a_min, a_max, delta) = (self.a_min, self.a_max, self.delta);
        let t_at = |u: f64| 0.5 * ((u).exp() - r2 * (-u).exp());
        // u(t_flat) = ln(2 t_flat) + O(r^2 / t_flat^2)
        let uf = if r2 < 1e-17 * self.t_flat * self.t_flat {
            self.ln_2t_flat
        } else {
            u_of(self.t_flat, ln_r, r2)
        };
        let mut r = (0.0, 0.0, 0.0);
        if u0 < uf {
            let ub = uf.min(u1);
            let (ta, tb) = match ts {
                Some((t0, t1)) => (t0, t1.min(self.t_flat)),
                None => (t_at(u0).max(0.0), t_at(ub).max(0.0)),
            };
            let (qa, qb) = ((ta * ta + r2).sqrt(), (tb * tb + r2).sqrt());
            let ratio = |t: f64, q: f64| if q > 0.0 { t / q } else { 0.0 };
            let du = ub - u0;
            r = match edge {
                Edge::Crossing => {
                    let g0 = 1.0 / a_min.sqrt();
                    let sq = 0.5 * ((tb * qb - ta * qa) + r2 * du);
                    (
                        g0 * du,
                        g0 * (cp.eps.max(0.0) + delta) * sq,
                        0.5 * g0 * (ratio(tb, qb) - ratio(ta, qa)),
                    )
                }
                Edge::Bound => {
                    let g0 = 1.0 / cp.s.sqrt();
                    let st2 = 0.5 * ((tb * qb - ta * qa) - r2 * du);
                    let d = if D {
                        0.5 * g0 * ((ratio(tb, qb) - ratio(ta, qa)) + delta * r2 * g0 * g0 * du)
                    } else {
                        0.0
                    };
                    (g0 * du, delta * cp.k2 * g0 * st2, d)
                }
            };
        }
        if u1 > uf {
            let ua = uf.max(u0);
            let e = match edge {
                Edge::Crossing => {
                    let ed = cp.eps.max(0.0) + delta;
                    integrate3_exp(ua, u1, HMAX_W, |eu, emu| {
                        let t = 0.5 * (eu - r2 * emu);
                        let t2 = t * t;
                        let q2 = t2 + r2;
                        let g = 1.0 / (a_min + a_max * t2).sqrt();
                        let w = 1.0 + t2;
                        let as_ = ed * q2 / w;
                        (g, g * as_, 0.5 * g * w * r2 / q2)
                    })
                }
                Edge::Bound => {
                    let (s, dk2) = (cp.s, delta * cp.k2);
                    integrate3_exp(ua, u1, HMAX_W, |eu, emu| {
                        let t = 0.5 * (eu - r2 * emu);
                        let t2 = t * t;
                        let g = 1.0 / (s + a_max * t2).sqrt();
                        let d = if D {
                            0.5 * g * r2 * (1.0 / (t2 + r2) + delta * g * g)
                        } else {
                            0.0
                        };
                        (g, dk2 * t2 * g / (1.0 + t2), d)
                    })
                }
            };
            r = (r.0 + e.0, r.1 + e.1, r.2 + e.2);
        }
        let k = match edge {
            Edge::Crossing => 1.0 / (cp.eps.max(0.0) + delta).sqrt(),
            Edge::Bound => 1.0 / self.sqrt_delta,
        };
        (k * r.0, k * r.1, k * r.2)
    }

    /// u of the edge point with tan y (crossing) or tan sigma (bound) = t.
    #[inline]
    pub(crate) fn edge_u(&self, cp: Param, edge: Edge, t: f64) -> f64 {
        let (ln_r, r2) = self.edge_r(cp, edge);
        u_of(t, ln_r, r2)
    }

    /// sqrt(jy).
    #[inline]
    pub fn sqrt_jy(&self) -> f64 {
        self.sqrt_jy
    }

    /// a(psi) = a_max - delta sin^2 psi.
    #[inline]
    pub fn a(&self, psi: f64) -> f64 {
        let s = psi.sin();
        self.a_max - self.delta * s * s
    }

    /// theta advance and length of a unit-speed arc with Clairaut constant c = sqrt(s) >= 0
    /// whose integrals are `i`: (c sqrt(jy) I1, sqrt(jy) (s I1 + I2)).
    #[inline]
    pub fn dtheta_length(&self, cp: Param, i: Pair) -> (f64, f64) {
        (
            cp.s.sqrt() * self.sqrt_jy * i.0,
            self.sqrt_jy * (cp.s * i.0 + i.1),
        )
    }

    /// int_0^x (I1, I2) for x in [0, pi/2] (clamped), at s = c^2 in [0, a_max]. In the bound
    /// regime x is clamped to the turning point, so `half(s, pi/2)` is the quarter
    /// oscillation (tau from 0 to pi/2) and, in the crossing regime, a quarter cell.
    pub fn half(&self, cp: Param, x: f64) -> Pair {
        let x = x.clamp(0.0, FRAC_PI_2);
        if x == 0.0 {
            return (0.0, 0.0);
        }
        if cp.eps > 0.0 {
            let r = self.crossing_half_impl::<false>(cp, x, None);
            (r.0, r.1)
        } else {
            self.half_bound(cp, x, &Cell::new(None))
        }
    }

    /// The bound-regime part of [`Band::half`] for x in (0, pi/2]; `core_c` caches the tau core
    /// up to tau_c (the same for every x past the separatrix split at fixed s).
    fn half_bound(&self, cp: Param, x: f64, core_c: &Cell<Option<Triple>>) -> Pair {
        let r = self.half_bound_impl::<false>(cp, x, core_c);
        (r.0, r.1)
    }

    /// [`Band::half_bound`] and, with `D`, d I1 / dv at fixed x (v the root variable of
    /// [`Param::bound`]: dk^2/dv = k'^2) as the third value, differentiated under the integral in
    /// the same substitutions. In the tau core (integrand m = 1 / (sqrt(delta) sqrt((1 - k^2
    /// sin^2 tau) a(psi)))): int dm/dk^2 = int m sin^2 tau (1 / (1 - k^2 sin^2 tau) + delta /
    /// a(psi)) / 2, plus the moving end tau = asin(S / k) (S = sin x, or sin(pi/3) at the
    /// separatrix split), dtau/dk^2 = -S / (2 k^2 sqrt(k^2 - S^2)); in the edge (t = tan sigma)
    /// the integrand's derivative ([`Band::edge_inner`]) and its moving ends t_c = sqrt(k^2 -
    /// 3/4) / sin(pi/3) and t_x = sqrt(cos^2 x - k'^2) / sin x. (The two terms at the split,
    /// each ~ 1 / sqrt(k^2 - 3/4), cancel: it is a fixed psi = pi/3.) At the turning point
    /// (x at psi_t) the derivative is infinite: v = 0 of a family whose end is there.
    fn half_bound_impl<const D: bool>(
        &self,
        cp: Param,
        x: f64,
        core_c: &Cell<Option<Triple>>,
    ) -> Triple {
        let (a_max, delta) = (self.a_max, self.delta);
        // bound regime: k^2 = top / delta <= 1
        let k2 = cp.k2.max(0.0);
        let k = k2.sqrt();
        let (kp2, sd) = (cp.kp2.max(0.0), self.sqrt_delta);
        let sx = x.sin();
        // k^2 - sin^2 x = cos^2 x - k'^2, both terms accurate near the separatrix
        let rem = || {
            let cx = if x >= FRAC_PI_2 { 0.0 } else { x.cos() };
            (cx * cx - kp2).max(0.0)
        };
        let tau_x = if sx * sx >= k2 {
            FRAC_PI_2
        } else {
            (sx / k).asin().min(FRAC_PI_2)
        };
        // d I1/dv of the core's moving end tau = asin(sin_end / k), k^2 - sin_end^2 = gap
        let end_term = |sin_end: f64, gap: f64| {
            if !D || gap <= 0.0 {
                return 0.0;
            }
            let s2 = sin_end * sin_end;
            let m = 1.0 / (sd * ((1.0 - s2) * (a_max - delta * s2)).sqrt());
            -kp2 * m * sin_end / (2.0 * k2 * gap.sqrt())
        };
        let core = |tau_hi: f64| {
            // one panel (tau_hi <= pi/2 < HMAX_TAU); integrand
            // (1, delta k^2 cos^2 tau) / (sqrt(delta) sqrt((1 - k^2 sin^2 tau) a(psi)))
            debug_assert!(tau_hi <= HMAX_TAU);
            let tab = (tau_hi == FRAC_PI_2).then(|| &tables().tau);
            let dk2 = delta * k2;
            let r = panel_sin2_from0(tau_hi, tab, |st2| {
                let sp2 = k2 * st2;
                let (w, ap) = (1.0 - sp2, a_max - delta * sp2);
                let m = 1.0 / (sd * (w * ap).sqrt());
                let d = if D {
                    0.5 * m * st2 * (1.0 / w + delta / ap)
                } else {
                    0.0
                };
                (m, m * dk2 * (1.0 - st2), d)
            });
            (r.0, r.1, kp2 * r.2)
        };
        if k <= SIN_PSI_C {
            let r = core(tau_x);
            return if D && tau_x < FRAC_PI_2 {
                // (far from the separatrix: k^2 - sin^2 x directly)
                (r.0, r.1, r.2 + end_term(sx, k2 - sx * sx))
            } else {
                r
            };
        }
        let gap_c = (k2 - 0.75).max(0.0);
        let mut r = if sx > SIN_PSI_C {
            // tau_x > tau_c: the shared core up to tau_c
            match core_c.get() {
                Some(c) => c,
                None => {
                    let c = core((SIN_PSI_C / k).asin());
                    let c = (c.0, c.1, c.2 + end_term(SIN_PSI_C, gap_c));
                    core_c.set(Some(c));
                    c
                }
            }
        } else {
            // tau_x <= tau_c
            let c = core(tau_x.min((SIN_PSI_C / k).asin()));
            if D {
                (c.0, c.1, c.2 + end_term(sx, rem()))
            } else {
                c
            }
        };
        if sx > SIN_PSI_C {
            let rem = rem();
            let t_x = rem.sqrt() / sx;
            let t_c = gap_c.sqrt() / SIN_PSI_C;
            let e = self.edge_t::<D>(cp, Edge::Bound, t_x, t_c);
            let mut d = e.2;
            if D {
                // the edge's moving ends: (g / q)(t) dt/dv / sqrt(delta), dt/dv = k'^2 / (2 S^2 t)
                let gq = |t: f64| 1.0 / ((cp.s + a_max * t * t) * (t * t + kp2)).sqrt();
                if gap_c > 0.0 {
                    d += gq(t_c) * kp2 / (2.0 * SIN_PSI_C * gap_c.sqrt()) / sd;
                }
                if rem > 0.0 {
                    d -= gq(t_x) * kp2 / (2.0 * sx * rem.sqrt()) / sd;
                }
            }
            r = (r.0 + e.0, r.1 + e.1, r.2 + d);
        }
        r
    }

    /// Crossing regime (eps > 0) only: int_0^x of (I1, I2, K) with K = eps J,
    /// J = d I1 / ds = int dpsi / (2 sqrt(a) (a - s)^(3/2)) (smooth there: no turning point),
    /// for Newton's method on the Clairaut constant.
    pub fn crossing_half3(&self, cp: Param, x: f64) -> Triple {
        self.crossing_half_impl::<true>(cp, x, None)
    }

    /// [`Band::crossing_half3`], with K computed only when `WITH_J` (else 0).
    #[inline]
    /// `core_c` caches the core integral over [0, pi/3] (the same for every x >= pi/3 at fixed s).
    fn crossing_half_impl<const WITH_J: bool>(
        &self,
        cp: Param,
        x: f64,
        core_c: Option<&Cell<Option<Triple>>>,
    ) -> Triple {
        let x = x.clamp(0.0, FRAC_PI_2);
        if x == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (a_max, delta, top) = (self.a_max, self.delta, cp.top);
        let eps = cp.eps;
        let xc = x.min(PSI_C);
        // one panel (xc <= pi/3 < HMAX_PSI)
        debug_assert!(xc <= HMAX_PSI);
        let core = || {
            let tab = (xc == PSI_C).then(|| &tables().psi);
            panel_sin2_from0(xc, tab, |sn2| {
                let d = delta * sn2;
                let as_ = top - d;
                let i1 = 1.0 / ((a_max - d) * as_).sqrt();
                (
                    i1,
                    as_ * i1,
                    if WITH_J { 0.5 * eps * i1 / as_ } else { 0.0 },
                )
            })
        };
        let mut r = match core_c {
            Some(cell) if xc == PSI_C => match cell.get() {
                Some(c) => c,
                None => {
                    let c = core();
                    cell.set(Some(c));
                    c
                }
            },
            _ => core(),
        };
        if x > PSI_C {
            // cos(FRAC_PI_2) = 6e-17, not 0: start exactly at the a_min parallel there
            let t_lo = if x >= FRAC_PI_2 {
                0.0
            } else {
                let (sx, cx) = x.sin_cos();
                cx / sx
            };
            let e = self.edge_t::<true>(cp, Edge::Crossing, t_lo, COT_PSI_C);
            r = (r.0 + e.0, r.1 + e.1, if WITH_J { r.2 + e.2 } else { 0.0 });
        }
        r
    }

    /// (I1, I2, K) over a psi-monotone arc psi0 -> psi1, crossing regime only (see
    /// [`Band::crossing_half3`] and [`Band::monotone`]).
    pub fn crossing_monotone3(&self, cp: Param, psi0: f64, psi1: f64) -> Triple {
        // the core over [0, pi/3] and the quarter cell are shared by both ends
        let core_c = Cell::new(None);
        let q_c = Cell::new(None);
        let h = |psi: f64| {
            let j = (psi / PI).round();
            let y = psi - j * PI;
            let a = self.crossing_half_impl::<true>(cp, y.abs(), Some(&core_c));
            let sg = y.signum();
            let mut r = (sg * a.0, sg * a.1, sg * a.2);
            if j != 0.0 {
                let q = match q_c.get() {
                    Some(q) => q,
                    None => {
                        let q = self.crossing_half_impl::<true>(cp, FRAC_PI_2, Some(&core_c));
                        q_c.set(Some(q));
                        q
                    }
                };
                r = (
                    r.0 + 2.0 * j * q.0,
                    r.1 + 2.0 * j * q.1,
                    r.2 + 2.0 * j * q.2,
                );
            }
            r
        };
        let (a, b) = (h(psi1), h(psi0));
        let sg = if psi1 >= psi0 { 1.0 } else { -1.0 };
        (sg * (a.0 - b.0), sg * (a.1 - b.1), sg * (a.2 - b.2))
    }

    /// Signed antiderivative H(psi) = int_0^psi (I1, I2) for any real psi in the crossing regime
    /// (periodic part 2 j half(s, pi/2) for psi near j pi); in the bound regime psi must lie in
    /// the band of the cell |psi| <= pi/2.
    pub fn antiderivative(&self, s: Param, psi: f64) -> Pair {
        let j = (psi / PI).round();
        let y = psi - j * PI;
        let h = scale(self.half(s, y.abs()), y.signum());
        if j == 0.0 {
            h
        } else {
            add(h, scale(self.half(s, FRAC_PI_2), 2.0 * j))
        }
    }

    /// Integrals over a psi-monotone arc from psi0 to psi1 (any order; over |dpsi|).
    pub fn monotone(&self, s: Param, psi0: f64, psi1: f64) -> Pair {
        // [`Band::antiderivative`] at both ends, sharing the core integrals and the quarter cell
        let core3 = Cell::new(None);
        let core2 = Cell::new(None);
        let q_c = Cell::new(None);
        let half = |x: f64| -> Pair {
            let x = x.clamp(0.0, FRAC_PI_2);
            if x == 0.0 {
                (0.0, 0.0)
            } else if s.eps > 0.0 {
                let r = self.crossing_half_impl::<false>(s, x, Some(&core3));
                (r.0, r.1)
            } else {
                self.half_bound(s, x, &core2)
            }
        };
        let anti = |psi: f64| {
            let j = (psi / PI).round();
            let y = psi - j * PI;
            let h = scale(half(y.abs()), y.signum());
            if j == 0.0 {
                h
            } else {
                let q = match q_c.get() {
                    Some(q) => q,
                    None => {
                        let q = half(FRAC_PI_2);
                        q_c.set(Some(q));
                        q
                    }
                };
                add(h, scale(q, 2.0 * j))
            }
        };
        let d = add(anti(psi1), scale(anti(psi0), -1.0));
        if psi1 >= psi0 { d } else { scale(d, -1.0) }
    }

    /// Integrals over a bound path in cell 0 from psi_p to psi_t with `turns` >= 1 turning
    /// points, leaving upward (`up`) or downward. In tau (monotone along the path) the end is
    /// tau = n pi + (-1)^n tau_T, so I = 2 n Q + (-1)^n H(psi_T) - H(psi_p) (up) and the
    /// mirror image psi -> -psi (down), with Q = half(s, pi/2).
    pub fn bound(&self, s: Param, psi_p: f64, psi_t: f64, turns: u32, up: bool) -> Pair {
        let (q, ht, hp) = self.bound_parts(s, psi_p, psi_t);
        Self::combine_bound(q, ht, hp, turns, up)
    }

    /// (Q, H(psi_t), H(psi_p)) for [`Band::combine_bound`]: in cell 0 and the bound regime the
    /// three share the tau core up to the separatrix split.
    pub(crate) fn bound_parts(&self, s: Param, psi_p: f64, psi_t: f64) -> (Pair, Pair, Pair) {
        if s.eps <= 0.0 && psi_p.abs() <= FRAC_PI_2 && psi_t.abs() <= FRAC_PI_2 {
            // H(psi) = sign(psi) half(|psi|)
            let core_c = Cell::new(None);
            let h = |psi: f64| {
                let x = psi.abs().min(FRAC_PI_2);
                if x == 0.0 {
                    (0.0, 0.0)
                } else {
                    scale(self.half_bound(s, x, &core_c), psi.signum())
                }
            };
            return (h(FRAC_PI_2), h(psi_t), h(psi_p));
        }
        (
            self.half(s, FRAC_PI_2),
            self.antiderivative(s, psi_t),
            self.antiderivative(s, psi_p),
        )
    }

    /// theta advance, length and d dtheta / dv of the bound path of [`Band::bound`] in cell 0
    /// (|psi_p|, |psi_t| <= pi/2, bound regime), v the root variable of [`Param::bound`] (ds/dv =
    /// -delta k'^2): d dtheta/dv = sqrt(jy) (I1 ds/dv / (2 c) + c dI1/dv).
    pub fn bound_dv(&self, s: Param, psi_p: f64, psi_t: f64, turns: u32, up: bool) -> Triple {
        let core_c = Cell::new(None);
        let h = |psi: f64| {
            let x = psi.abs().min(FRAC_PI_2);
            if x == 0.0 {
                (0.0, 0.0, 0.0)
            } else {
                let r = self.half_bound_impl::<true>(s, x, &core_c);
                let sg = psi.signum();
                (sg * r.0, sg * r.1, sg * r.2)
            }
        };
        let (q, ht, hp) = (h(FRAC_PI_2), h(psi_t), h(psi_p));
        let i = Self::combine_bound((q.0, q.1), (ht.0, ht.1), (hp.0, hp.1), turns, up);
        let d = Self::combine_bound((q.2, 0.0), (ht.2, 0.0), (hp.2, 0.0), turns, up).0;
        let c = s.s.sqrt();
        let (dtheta, len) = self.dtheta_length(s, i);
        let ds = -self.delta * s.kp2;
        (dtheta, len, self.sqrt_jy * (i.0 * ds / (2.0 * c) + c * d))
    }

    /// The bound-path integrals from Q, H(psi_t), H(psi_p) (see [`Band::bound`]).
    #[inline]
    pub fn combine_bound(q: Pair, ht: Pair, hp: Pair, turns: u32, up: bool) -> Pair {
        let sg = if up { 1.0 } else { -1.0 };
        let par = if turns.is_multiple_of(2) { 1.0 } else { -1.0 };
        add(
            scale(q, 2.0 * turns as f64),
            add(scale(ht, sg * par), scale(hp, -sg)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::quad::integrate;

    /// Brute-force reference: int dpsi / sqrt(a (a - s)) by many-panel quadrature in psi
    /// away from singularities.
    fn brute(b: &Band, s: f64, x0: f64, x1: f64) -> Pair {
        let i1 = integrate(x0, x1, 0.01, |p| 1.0 / (b.a(p) * (b.a(p) - s)).sqrt());
        let i2 = integrate(x0, x1, 0.01, |p| ((b.a(p) - s) / b.a(p)).sqrt());
        (i1, i2)
    }

    fn bands() -> Vec<Band> {
        vec![
            Band::new(&Inertia::figure10()),
            Band::new(&Inertia::new(1.0, 3.0, 2.0, 0.5).unwrap()),
            Band::new(&Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap()),
        ]
    }

    #[test]
    fn crossing_half_matches_brute_force() {
        for b in bands() {
            for &f in &[0.0, 0.3, 0.9, 0.99] {
                let s = f * b.a_min;
                for &x in &[0.2, 1.0, 1.3, FRAC_PI_2] {
                    let h = b.half(Param::from_s(&b, s), x);
                    let r = brute(&b, s, 0.0, x);
                    assert!((h.0 - r.0).abs() < 1e-12 * r.0.max(1.0), "{b:?} {s} {x}");
                    assert!((h.1 - r.1).abs() < 1e-12 * r.1.max(1.0));
                }
            }
        }
    }

    #[test]
    fn bound_half_matches_brute_force_away_from_turning_point() {
        for b in bands() {
            for &f in &[0.05, 0.5, 0.95, 0.999] {
                let s = b.a_max - f * b.delta;
                let k = ((b.a_max - s) / b.delta).sqrt();
                let psi_t = k.asin();
                let x = 0.7 * psi_t;
                let h = b.half(Param::from_s(&b, s), x);
                let r = brute(&b, s, 0.0, x);
                assert!((h.0 - r.0).abs() < 1e-12 * r.0.max(1.0), "{b:?} {s}");
                assert!((h.1 - r.1).abs() < 1e-12 * r.1.max(1.0));
            }
        }
    }

    #[test]
    fn small_oscillation_limit_gives_pi_sqrt_jy_over_delta() {
        // Linearised psi'' = -delta psi / (jy a_max): half period advances theta by
        // pi sqrt(jy / delta).
        for b in bands() {
            let s = b.a_max;
            let cp = Param::from_top(&b, 0.0);
            let q = b.half(cp, FRAC_PI_2);
            let (dth, len) = b.dtheta_length(cp, (2.0 * q.0, 2.0 * q.1));
            assert!((dth - PI * (b.jy / b.delta).sqrt()).abs() < 1e-12);
            assert!((len - dth * s.sqrt()).abs() < 1e-12);
        }
    }

    #[test]
    fn near_separatrix_integrals_are_continuous_and_log_growing() {
        for b in bands() {
            let mut prev = 0.0;
            let mut prev2 = 0.0;
            for e in 2..30 {
                let eps = b.delta * 10f64.powi(-e);
                let q = b.half(Param::from_eps(&b, eps), FRAC_PI_2).0;
                let q2 = b.half(Param::from_eps(&b, -eps), FRAC_PI_2).0;
                assert!(q > prev && q2 > prev2 && q.is_finite() && q2.is_finite());
                // growth per decade tends to ln(10) / (2 sqrt(delta a_min)) on each side
                if e > 6 {
                    // the correction to the log law is O(eps) relative
                    let slope = ln10_growth(&b);
                    assert!(
                        ((q - prev) - slope).abs() < 1e-4 * slope,
                        "{e} {q} {prev} {slope}"
                    );
                    assert!(
                        ((q2 - prev2) - slope).abs() < 1e-4 * slope,
                        "{e} {q2} {prev2} {slope}"
                    );
                }
                prev2 = q2;
                prev = q;
            }
        }
    }

    #[test]
    fn crossing_derivative_matches_central_difference() {
        for b in bands() {
            for &f in &[0.1, 0.5, 0.9] {
                let s = f * b.a_min;
                for &(p0, p1) in &[(0.2, 1.3), (-1.0, 2.5), (0.5, 7.0)] {
                    let cp = Param::from_s(&b, s);
                    let j = b.crossing_monotone3(cp, p0, p1).2 / cp.eps;
                    let h = 1e-5 * b.a_min;
                    let up = b.monotone(Param::from_s(&b, s + h), p0, p1).0;
                    let dn = b.monotone(Param::from_s(&b, s - h), p0, p1).0;
                    let fd = (up - dn) / (2.0 * h);
                    assert!((j - fd).abs() < 1e-6 * fd.abs().max(1.0), "{j} {fd}");
                }
            }
        }
    }

    #[test]
    fn bound_derivative_matches_central_difference() {
        for b in bands() {
            for &(pp, pt) in &[(0.3, -0.5), (1.2, 0.4), (-0.2, 1.45), (0.7, -0.7)] {
                let sin2 = f64::max(f64::sin(pp).powi(2), f64::sin(pt).powi(2));
                let cos2 = f64::min(f64::cos(pp).powi(2), f64::cos(pt).powi(2));
                for &v in &[0.05, 0.4, 1.5, 4.0, 12.0, 40.0] {
                    for (turns, up) in [(1, true), (1, false), (2, true), (3, false)] {
                        let at = |v: f64| Param::bound(&b, sin2, cos2, v);
                        let (d, l, dd) = b.bound_dv(at(v), pp, pt, turns, up);
                        let plain = b.dtheta_length(at(v), b.bound(at(v), pp, pt, turns, up));
                        assert!((d - plain.0).abs() <= 1e-14 * d.abs().max(1.0));
                        assert!((l - plain.1).abs() <= 1e-14 * l.abs().max(1.0));
                        // fourth-order central difference
                        let h = 1e-3 * v.min(1.0);
                        let f =
                            |x: f64| b.dtheta_length(at(x), b.bound(at(x), pp, pt, turns, up)).0;
                        let fd = (8.0 * (f(v + h) - f(v - h)) - (f(v + 2.0 * h) - f(v - 2.0 * h)))
                            / (12.0 * h);
                        assert!(
                            (dd - fd).abs() <= 1e-7 * fd.abs().max(1.0),
                            "{b:?} {pp} {pt} v {v} {turns} {up}: {dd} vs {fd}"
                        );
                    }
                }
            }
        }
    }

    fn ln10_growth(b: &Band) -> f64 {
        // int dy / sqrt(a_min (eps + delta y^2)) ~ ln(1/eps) / (2 sqrt(delta a_min))
        10f64.ln() / (2.0 * (b.delta * b.a_min).sqrt())
    }
}
