//! The exponential map: the geodesic from q with initial velocity v, followed for time t
//! (geodesic equations (14), (15): theta'' = -(a'/a) theta' phi', phi'' = a'/(2 jy) theta'^2),
//! and its free-motion kind from c = a theta' and E = 1/2 g(v, v) (docs/theory.md section 5).
//!
//! Integration: Dormand-Prince 5(4) at rtol = atol = 1e-13 (non-flat); straight lines (flat).
//! Energy and the Clairaut integral are conserved; the tests check both.

use super::error::{Result, check_finite};
use super::ode::dopri5;
use crate::model::Inertia;
use crate::torus::Config;

/// Free-motion kind of a geodesic (docs/theory.md section 5, article Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeodesicKind {
    /// v = 0.
    Stationary,
    /// theta constant (c = 0).
    Meridian,
    /// phi constant on a critical parallel; `stable` when a = a_max there.
    Parallel { stable: bool },
    /// a_min < c^2/(2E) < a_max: phi oscillates between two parallels.
    Bound,
    /// c^2/(2E) = a_min off the unstable parallel: phi tends to it.
    Asymptotic,
    /// c^2/(2E) < a_min: phi runs monotonically around the circle.
    Crossing,
    /// Flat inertia, neither meridian nor parallel: a straight line (18), (19).
    Straight,
}

/// Result of [`exp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpResult {
    /// End point, unwrapped (continuous from q).
    pub end: Config,
    /// Velocity at the end.
    pub end_velocity: [f64; 2],
    /// Kind of the geodesic.
    pub kind: GeodesicKind,
    /// E = 1/2 (a theta'^2 + jy phi'^2).
    pub energy: f64,
    /// p_theta = a(phi) theta'.
    pub clairaut_momentum: f64,
}

/// Relative tolerance of the separatrix / parallel classification.
pub const KIND_TOLERANCE: f64 = 1e-9;

/// Classify the geodesic through q with velocity v.
pub fn classify(inertia: &Inertia, q: Config, v: [f64; 2]) -> GeodesicKind {
    let a = inertia.a(q.phi);
    let e = 0.5 * (a * v[0] * v[0] + inertia.jy() * v[1] * v[1]);
    if e == 0.0 {
        return GeodesicKind::Stationary;
    }
    let c = a * v[0];
    let h = c * c / (2.0 * e);
    let tol = KIND_TOLERANCE * inertia.a_max();
    if h <= tol * 1e-3 {
        return GeodesicKind::Meridian;
    }
    let phi_still = inertia.jy() * v[1] * v[1] <= 2.0 * e * KIND_TOLERANCE;
    // on a critical parallel when the offset, measured in a (|D| sin^2 of the angle), is below
    // the same fraction of a: robust to the rounding of phi (pi/2 is not a double) and to a
    // drift off an unstable parallel (quadratic in the offset; cf. model::free_motion)
    let d = inertia.cap_d().abs();
    let off = (q.phi - inertia.a_max_parallel())
        .sin()
        .powi(2)
        .min((q.phi - inertia.a_max_parallel()).cos().powi(2));
    let on_critical = d * off <= KIND_TOLERANCE * a;
    if inertia.is_flat() {
        return if phi_still {
            GeodesicKind::Parallel { stable: true }
        } else {
            GeodesicKind::Straight
        };
    }
    if on_critical && phi_still {
        return GeodesicKind::Parallel {
            stable: (a - inertia.a_max()).abs() <= tol,
        };
    }
    if (h - inertia.a_min()).abs() <= tol {
        GeodesicKind::Asymptotic
    } else if h < inertia.a_min() {
        GeodesicKind::Crossing
    } else {
        GeodesicKind::Bound
    }
}

/// Right-hand side of the geodesic equations for y = [theta, phi, theta', phi'].
#[inline]
pub fn geodesic_rhs(inertia: &Inertia, y: &[f64; 4]) -> [f64; 4] {
    let a = inertia.a(y[1]);
    let da = inertia.da(y[1]);
    [
        y[2],
        y[3],
        -da / a * y[2] * y[3],
        0.5 * da / inertia.jy() * y[2] * y[2],
    ]
}

fn integrate(inertia: &Inertia, y0: [f64; 4], t: f64) -> Result<[f64; 4]> {
    // Geodesics are affinely parametrized: the one with velocity v followed for t is the one
    // with velocity t v followed for 1. A very short time is integrated that way, so the
    // step size never falls below what the time axis resolves.
    if t != 0.0 && t.abs() < 1e-6 {
        let y = integrate(inertia, [y0[0], y0[1], y0[2] * t, y0[3] * t], 1.0)?;
        return Ok([y[0], y[1], y[2] / t, y[3] / t]);
    }
    let speed = (inertia.a(y0[1]) * y0[2] * y0[2] + inertia.jy() * y0[3] * y0[3]).sqrt();
    // Steps scale with the length and, through the phi oscillation's frequency, with the
    // anisotropy sqrt(a_max / min(a_min, jy)) of the metric.
    let anisotropy = (inertia.a_max() / inertia.a_min().min(inertia.jy())).sqrt();
    let steps = 10_000 + (2000.0 * speed * t.abs() * anisotropy).min(1e8) as usize;
    dopri5(
        |_, y| geodesic_rhs(inertia, y),
        0.0,
        t,
        y0,
        1e-13,
        1e-13,
        steps,
    )
}

/// exp_q(t v): follow the geodesic from q with velocity v for time t (t may be negative).
pub fn exp(inertia: &Inertia, q: Config, v: [f64; 2], t: f64) -> Result<ExpResult> {
    check_finite(&[q.theta, q.phi, v[0], v[1], t], "exp input")?;
    let kind = classify(inertia, q, v);
    let a = inertia.a(q.phi);
    let energy = 0.5 * (a * v[0] * v[0] + inertia.jy() * v[1] * v[1]);
    let clairaut_momentum = a * v[0];
    let (end, end_velocity) = if inertia.is_flat() || kind == GeodesicKind::Stationary {
        (Config::new(q.theta + t * v[0], q.phi + t * v[1]), v)
    } else {
        let y = integrate(inertia, [q.theta, q.phi, v[0], v[1]], t)?;
        (Config::new(y[0], y[1]), [y[2], y[3]])
    };
    Ok(ExpResult {
        end,
        end_velocity,
        kind,
        energy,
        clairaut_momentum,
    })
}

/// The geodesic from q with velocity v sampled at `n` >= 2 equally spaced times in [0, t]
/// (unwrapped angles).
pub fn exp_path(
    inertia: &Inertia,
    q: Config,
    v: [f64; 2],
    t: f64,
    n: usize,
) -> Result<Vec<Config>> {
    check_finite(&[q.theta, q.phi, v[0], v[1], t], "exp input")?;
    let n = n.max(2);
    let mut out = Vec::with_capacity(n);
    out.push(q);
    let mut y = [q.theta, q.phi, v[0], v[1]];
    let dt = t / (n - 1) as f64;
    for i in 1..n {
        if inertia.is_flat() {
            let ti = dt * i as f64;
            out.push(Config::new(q.theta + ti * v[0], q.phi + ti * v[1]));
        } else {
            y = integrate(inertia, y, dt)?;
            out.push(Config::new(y[0], y[1]));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{State, clairaut_momentum, kinetic_energy};

    #[test]
    fn figure10_initial_conditions_classify_as_the_article_says() {
        // docs/theory.md section 5: (0, pi/2, .8164, 0) parallel (unstable, a = a_min = 3);
        // (0, 1, .7794, 0) bound; asymptotic: c^2/(2E) = a_min exactly.
        let i = Inertia::figure10();
        let pi2 = std::f64::consts::FRAC_PI_2;
        assert_eq!(
            classify(&i, Config::new(0.0, pi2), [0.8164, 0.0]),
            GeodesicKind::Parallel { stable: false }
        );
        assert_eq!(
            classify(&i, Config::new(0.0, 1.0), [0.7794, 0.0]),
            GeodesicKind::Bound
        );
        // rounded article numbers (0.6123, 0.3535) at phi = 0: c^2/2E slightly off a_min
        let k = classify(&i, Config::new(0.0, 0.0), [0.6123, 0.3535]);
        assert!(matches!(k, GeodesicKind::Crossing | GeodesicKind::Bound));
        // exact asymptotic: a(0) = 4, E = 1: theta' = sqrt(3)/4... c^2/(2E) = 16 td^2 / 2 = 3
        let td = (3.0f64 / 8.0).sqrt();
        let pd = ((2.0 - 4.0 * td * td) / 4.0).sqrt();
        assert_eq!(
            classify(&i, Config::new(0.0, 0.0), [td, pd]),
            GeodesicKind::Asymptotic
        );
    }

    #[test]
    fn exp_conserves_energy_and_clairaut() {
        let i = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
        let q = Config::new(0.3, 0.4);
        let v = [0.5, -0.7];
        let r = exp(&i, q, v, 7.0).unwrap();
        let s = State::new(r.end.theta, r.end.phi, r.end_velocity[0], r.end_velocity[1]);
        assert!((kinetic_energy(&i, &s) - r.energy).abs() < 1e-11);
        assert!((clairaut_momentum(&i, &s) - r.clairaut_momentum).abs() < 1e-11);
    }
}
