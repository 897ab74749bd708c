//! Types and tolerances shared by the family solvers: the solved candidate [`Cand`], the
//! start/target [`Setup`] in band coordinates with the unit [`velocities`] of a candidate, and
//! the small evaluation cache [`Recent`].

use crate::geometry::clairaut::{Band, Param};
use crate::geometry::geodesic::Family;
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff};
use std::cell::Cell;
use std::f64::consts::{FRAC_PI_2, PI};

/// The family solves stop at |dtheta - target| <= CORRECTED_FTOL |target| and then remove the
/// residual f from the length to first order: along a family with both phi ends fixed
/// dL = c d(dtheta) (first variation), so L - c f is the length at the target to O(f^2).
pub(super) const CORRECTED_FTOL: f64 = 1e-12;

/// Newton on a crossing-regime family (analytic derivative) finishes with one untested step
/// once |dtheta - target| <= ONE_STEP_FTOL |target|: the step leaves O(residual^2), and the
/// length is taken with the first-order correction of [`CORRECTED_FTOL`].
pub(super) const ONE_STEP_FTOL: f64 = 1e-8;

/// Relative slack in dtheta accepted at the junction of two families (rounding at a fold).
pub(super) const FOLD_SLACK: f64 = 1e-12;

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

impl Cand {
    /// The candidate of `family` solved to `par` with `length` on the lift (dtheta, dpsi,
    /// winding), with (turns, up).
    pub(crate) fn on_lift(
        par: Param,
        length: f64,
        (dtheta, dpsi, winding): (f64, f64, [i64; 2]),
        (turns, up): (u32, bool),
        family: Family,
    ) -> Self {
        Self {
            s: par.s,
            par,
            length,
            dtheta,
            dpsi,
            up,
            turns,
            family,
            winding,
        }
    }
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
pub(super) struct Recent {
    /// (root variable, dtheta, length)
    entries: Cell<[(f64, f64, f64); 4]>,
    next: Cell<usize>,
}

impl Recent {
    pub(super) fn new() -> Self {
        Self {
            entries: Cell::new([(f64::NAN, 0.0, 0.0); 4]),
            next: Cell::new(0),
        }
    }
    pub(super) fn note(&self, x: f64, dtheta: f64, len: f64) {
        let mut a = self.entries.get();
        let i = self.next.get();
        a[i % 4] = (x, dtheta, len);
        self.entries.set(a);
        self.next.set(i + 1);
    }
    pub(super) fn get(&self, x: f64) -> Option<(f64, f64)> {
        self.entries
            .get()
            .iter()
            .find(|e| e.0 == x)
            .map(|e| (e.1, e.2))
    }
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

/// Which side of p's reflected parallel psi = -psi_p the end psi_p + dpsi lies on: -1, 1, or 0 on
/// it (to the rounding with which the full search snaps twins, 4 eps). A bound path that crosses
/// it is no longer minimal past it, and its twin may be (theory.md 10.2a); just before the
/// crossing the full search can skip the twin's root (it lies in its family's dip), so a margin
/// or lower bound from that search does not cover it. Continuations that follow a bound path
/// stop at such a crossing.
pub(crate) fn reflected_side(psi_p: f64, dpsi: f64) -> i8 {
    let x = 2.0 * psi_p + dpsi;
    if x.abs() <= 4.0 * f64::EPSILON {
        0
    } else if x > 0.0 {
        1
    } else {
        -1
    }
}
