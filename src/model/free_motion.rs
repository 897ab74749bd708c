//! Classification of free motions (geodesics) from their invariants (docs/theory.md section 5,
//! article Table 2 and Figure 10).
//!
//! Along a free motion the energy E and the Clairaut momentum c = a(phi) thetadot are constant and
//! jy phidot^2 = 2E - c^2 / a(phi), so phi can only be where a(phi) >= rho := c^2 / (2E). Writing
//! a(phi) = a_max - |D| sin^2(phi - phi*) around an a_max parallel phi*, the turning parallels of a
//! bound motion are phi* +- psi_t with sin^2 psi_t = (a_max - rho) / |D|.

use std::f64::consts::{FRAC_PI_2, PI};

use super::dynamics::{State, clairaut_momentum, kinetic_energy};
use super::inertia::Inertia;
use crate::torus::wrap_2pi;

/// Relative tolerance on rho against a_min / a_max and on the critical-point test of a'(phi).
pub const CLASSIFICATION_TOLERANCE: f64 = 1e-12;

/// A state is on a critical parallel when what sets it apart from the parallel's own motion is
/// below this fraction of its energy: the phi kinetic energy, jy phidot^2 / 2 <= tol E, and the
/// offset in a, |a(phi) - a(parallel)| = |D| sin^2(offset) <= tol a(phi) (the change of the
/// theta kinetic energy c^2 / (2a) at fixed c). Both are quadratic in the offset, so a state
/// started on the parallel at a rounded phi (pi/2 is not a double: a'(phi) = 1e-16 |D|) and
/// drifted off it by rounding or integration error, 1e-9 rad after 20 s on the unstable
/// parallel of Figure 10, stays `parallel` (at 1e-12 of the energy: offsets up to ~1e-6 rad
/// and phi rates up to ~1e-6 sqrt(E / jy)). An asymptotic motion that has come that close to
/// its limit parallel is classified as the parallel too: the invariants (c, E) of the two agree
/// to that tolerance.
pub const PARALLEL_ENERGY_TOLERANCE: f64 = 1e-12;

/// The kind of free motion through a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FreeMotion {
    /// Zero velocity: the mechanism stays where it is.
    Rest,
    /// theta constant (c = 0).
    Meridian,
    /// phi constant at a critical point of a. `stable` is true on an a_max parallel, false on an
    /// a_min parallel, and `None` on the flat torus (every parallel is neutral).
    Parallel { phi: f64, stable: Option<bool> },
    /// phi oscillates between the turning parallels [lo, hi] (lo < current phi < hi, as lifts
    /// around the wrapped current phi in [0, 2 pi)).
    Bound { turning_parallels: [f64; 2] },
    /// c^2/(2E) = a_min off the a_min parallel: phi tends to `limit_parallel` (in [0, 2 pi)).
    Asymptotic { limit_parallel: f64 },
    /// c^2/(2E) < a_min (or a straight line with both velocities nonzero on the flat torus):
    /// phi runs monotonically around the circle.
    Crossing,
}

impl FreeMotion {
    /// The wire name of the kind.
    pub fn kind(&self) -> &'static str {
        match self {
            FreeMotion::Rest => "rest",
            FreeMotion::Meridian => "meridian",
            FreeMotion::Parallel { .. } => "parallel",
            FreeMotion::Bound { .. } => "bound",
            FreeMotion::Asymptotic { .. } => "asymptotic",
            FreeMotion::Crossing => "crossing",
        }
    }
}

/// Classify the free motion through state `s` from its invariants c and E.
pub fn classify(inertia: &Inertia, s: &State) -> FreeMotion {
    let e = kinetic_energy(inertia, s);
    let c = clairaut_momentum(inertia, s);
    if e == 0.0 {
        return FreeMotion::Rest;
    }
    let phi_w = wrap_2pi(s.phi);
    if s.theta_dot == 0.0 {
        return FreeMotion::Meridian;
    }
    if inertia.is_flat() {
        return if s.phi_dot == 0.0 {
            FreeMotion::Parallel {
                phi: phi_w,
                stable: None,
            }
        } else {
            FreeMotion::Crossing
        };
    }
    let tol = CLASSIFICATION_TOLERANCE;
    let (a_min, a_max) = (inertia.a_min(), inertia.a_max());
    let d = inertia.cap_d().abs();
    // Nearest a_max parallel phi* to the current phi, and the offset psi = phi - phi* in [-pi/2, pi/2].
    let star0 = inertia.a_max_parallel();
    let phi_star = star0 + ((phi_w - star0) / PI).round() * PI;
    let psi = phi_w - phi_star;
    // on (or within PARALLEL_ENERGY_TOLERANCE of) a critical parallel: the a_max one (psi = 0)
    // or an a_min one (psi = +-pi/2); the offset measured in a, see the constant's docs
    let a = inertia.a(s.phi);
    let stable = psi.abs() < FRAC_PI_2 / 2.0;
    let a_offset = if stable { a_max - a } else { a - a_min };
    let ptol = PARALLEL_ENERGY_TOLERANCE;
    let near_parallel =
        a_offset.abs() <= ptol * a && inertia.jy() * s.phi_dot * s.phi_dot <= 2.0 * ptol * e;
    if near_parallel {
        return FreeMotion::Parallel {
            phi: wrap_2pi(
                phi_star
                    + if stable {
                        0.0
                    } else {
                        psi.signum() * FRAC_PI_2
                    },
            ),
            stable: Some(stable),
        };
    }
    let rho = c * c / (2.0 * e);
    if (rho - a_min).abs() <= tol * a_max {
        // The unstable parallel phi is heading to: the a_min parallel on the side phidot points.
        let dir = if s.phi_dot > 0.0 { 1.0 } else { -1.0 };
        // Whether phi first crosses phi* or not, it ends on the a_min parallel a quarter turn
        // beyond phi* in the direction of motion (phi is monotone until it gets there).
        return FreeMotion::Asymptotic {
            limit_parallel: wrap_2pi(phi_star + dir * FRAC_PI_2),
        };
    }
    if rho < a_min {
        return FreeMotion::Crossing;
    }
    // Bound: a_min < rho <= a_max.
    let s2 = ((a_max - rho) / d).clamp(0.0, 1.0);
    let psi_t = s2.sqrt().asin();
    FreeMotion::Bound {
        turning_parallels: [phi_star - psi_t, phi_star + psi_t],
    }
}
