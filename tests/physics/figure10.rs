//! The article's Figure 10 initial conditions (docs/theory.md section 5), classified from their
//! invariants c and E, and checked against integration.

use std::f64::consts::FRAC_PI_2;

use gimbald::model::{FreeMotion, Inertia, State, clairaut_momentum, classify, kinetic_energy};
use gimbald::sim::{Input, Method, Simulation};

fn fig10() -> Inertia {
    Inertia::figure10()
}

/// rho = c^2 / (2E), the a-value of the turning parallels.
fn rho(s: &State) -> f64 {
    let i = fig10();
    let c = clairaut_momentum(&i, s);
    c * c / (2.0 * kinetic_energy(&i, s))
}

#[test]
fn parallel_case_is_the_unstable_parallel_at_pi_over_2() {
    // phi = pi/2 is an a_min parallel (D = jz - jx = 1 > 0): a(pi/2) = iz + jx = 3 = a_min.
    let s = State::new(0.0, FRAC_PI_2, 0.8164, 0.0);
    match classify(&fig10(), &s) {
        FreeMotion::Parallel { phi, stable } => {
            assert!((phi - FRAC_PI_2).abs() < 1e-15);
            assert_eq!(stable, Some(false));
        }
        other => panic!("expected parallel, got {other:?}"),
    }
    // E = a_min thetadot^2 / 2 = 1.5 * 0.8164^2 = 0.99978..., "close to 1".
    assert!((kinetic_energy(&fig10(), &s) - 1.5 * 0.8164_f64.powi(2)).abs() < 1e-15);
}

#[test]
fn bound_case_turns_at_phi_plus_minus_one() {
    // phidot = 0, so rho = c^2/(2E) = a(1) exactly, whatever the velocity's rounding:
    // the turning parallels are phi = -1 and phi = 1.
    let s = State::new(0.0, 1.0, 0.7794, 0.0);
    assert!((rho(&s) - fig10().a(1.0)).abs() < 1e-14);
    let FreeMotion::Bound {
        turning_parallels: [lo, hi],
    } = classify(&fig10(), &s)
    else {
        panic!("expected bound, got {:?}", classify(&fig10(), &s));
    };
    assert!(
        (lo + 1.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12,
        "[{lo}, {hi}]"
    );
    // Integrate 40 s (several oscillations): phi must stay in [lo, hi] and reach both ends.
    let m = Method::Dopri5 {
        dt: 1e-3,
        rtol: 1e-12,
        atol: 1e-14,
    };
    let mut sim = Simulation::new(fig10(), m, Input::None, 0.0, s).unwrap();
    let (mut min, mut max) = (f64::MAX, f64::MIN);
    for _ in 0..40_000 {
        let p = sim.step().unwrap().state.phi;
        min = min.min(p);
        max = max.max(p);
    }
    // Sampling at 1 ms near a turning point (phidot ~ 0, phiddot = O(0.1)) misses it by < 1e-6.
    assert!(
        min >= lo - 1e-9 && max <= hi + 1e-9,
        "left the band: [{min}, {max}]"
    );
    assert!(
        (min - lo).abs() < 1e-6 && (max - hi).abs() < 1e-6,
        "turns at [{min}, {max}]"
    );
}

#[test]
fn rounded_asymptotic_case_is_really_bound_just_inside_the_separatrix() {
    // c = a(0) thetadot = 4 * 0.6123, E = 2 (0.6123^2 + 0.3535^2): rho slightly above a_min = 3,
    // so the article's rounded numbers give a bound motion with turning parallels close to pi/2.
    let s = State::new(0.0, 0.0, 0.6123, 0.3535);
    let r = rho(&s);
    assert!(r > 3.0 && r < 3.0001, "rho = {r}");
    let FreeMotion::Bound {
        turning_parallels: [lo, hi],
    } = classify(&fig10(), &s)
    else {
        panic!("expected bound, got {:?}", classify(&fig10(), &s));
    };
    // a(phi) = 3 + cos^2 phi = rho  =>  phi_t = acos(sqrt(rho - 3)).
    let phi_t = (r - 3.0).sqrt().acos();
    assert!((hi - phi_t).abs() < 1e-12 && (lo + phi_t).abs() < 1e-12);
    assert!(
        FRAC_PI_2 - hi < 1e-2,
        "turning parallel {hi} should be near pi/2"
    );
    // Integration: phi rises toward hi, turns there (never crosses pi/2), and comes back.
    let m = Method::Dopri5 {
        dt: 1e-3,
        rtol: 1e-12,
        atol: 1e-14,
    };
    let mut sim = Simulation::new(fig10(), m, Input::None, 0.0, s).unwrap();
    let mut max = f64::MIN;
    let mut came_back = false;
    for _ in 0..100_000 {
        let p = sim.step().unwrap().state.phi;
        max = max.max(p);
        if max > hi - 1e-3 && p < 0.0 {
            came_back = true;
            break;
        }
    }
    assert!(
        max <= hi + 1e-9,
        "crossed the turning parallel: {max} > {hi}"
    );
    assert!((max - hi).abs() < 1e-6, "turned at {max}, predicted {hi}");
    assert!(
        came_back,
        "phi did not return from the turning parallel within 100 s"
    );
}

#[test]
fn exact_asymptotic_velocity_from_the_defining_condition() {
    // c^2/(2E) = a_min with phi = 0, thetadot fixed: a0^2 td^2 = a_min (a0 td^2 + jy pd^2), so
    // pd = td sqrt(a0 (a0 - a_min) / (a_min jy)) = td / sqrt(3) for a0 = 4, a_min = 3, jy = 4.
    let i = fig10();
    let td: f64 = 0.6123;
    let a0 = i.a(0.0);
    let pd = td * (a0 * (a0 - i.a_min()) / (i.a_min() * i.jy())).sqrt();
    assert!((pd - td / 3.0_f64.sqrt()).abs() < 1e-15);
    assert!(
        (pd - 0.3535).abs() < 5e-5,
        "the article's 0.3535 is pd rounded: {pd}"
    );
    let s = State::new(0.0, 0.0, td, pd);
    match classify(&i, &s) {
        FreeMotion::Asymptotic { limit_parallel } => {
            assert!((limit_parallel - FRAC_PI_2).abs() < 1e-15)
        }
        other => panic!("expected asymptotic, got {other:?}"),
    }
    // Moving the other way in phi, the limit is the parallel 3 pi / 2.
    let down = State::new(0.0, 0.0, td, -pd);
    assert_eq!(
        classify(&i, &down),
        FreeMotion::Asymptotic {
            limit_parallel: 3.0 * FRAC_PI_2
        }
    );
    // Integration: phi increases monotonically toward pi/2 without reaching it in 20 s.
    let m = Method::Dopri5 {
        dt: 1e-2,
        rtol: 1e-12,
        atol: 1e-14,
    };
    let mut sim = Simulation::new(i, m, Input::None, 0.0, s).unwrap();
    let mut prev = 0.0;
    for _ in 0..2000 {
        let p = sim.step().unwrap().state.phi;
        assert!(p >= prev - 1e-12 && p < FRAC_PI_2, "phi {p} after {prev}");
        prev = p;
    }
    assert!(FRAC_PI_2 - prev < 0.05, "phi approached only {prev}");
}

#[test]
fn crossing_and_meridian_and_rest() {
    let i = fig10();
    // rho < a_min: a large phidot.
    assert_eq!(
        classify(&i, &State::new(0.0, 0.0, 0.3, 1.0)),
        FreeMotion::Crossing
    );
    assert_eq!(
        classify(&i, &State::new(0.0, 0.4, 0.0, 1.0)),
        FreeMotion::Meridian
    );
    assert_eq!(
        classify(&i, &State::new(0.0, 0.4, 0.0, 0.0)),
        FreeMotion::Rest
    );
    // Stable parallel phi = 0 (a_max for D > 0).
    assert_eq!(
        classify(&i, &State::new(1.0, 0.0, 0.5, 0.0)),
        FreeMotion::Parallel {
            phi: 0.0,
            stable: Some(true)
        }
    );
    // D < 0: phi = 0 is unstable, pi/2 is stable.
    let neg = Inertia::new(1.0, 3.0, 2.0, 1.0).unwrap();
    assert_eq!(
        classify(&neg, &State::new(0.0, 0.0, 0.5, 0.0)),
        FreeMotion::Parallel {
            phi: 0.0,
            stable: Some(false)
        }
    );
    assert_eq!(
        classify(&neg, &State::new(0.0, FRAC_PI_2, 0.5, 0.0)),
        FreeMotion::Parallel {
            phi: FRAC_PI_2,
            stable: Some(true)
        }
    );
    // Flat: a straight line is a crossing motion, a horizontal one a neutral parallel.
    let flat = Inertia::new(1.0, 2.0, 1.0, 2.0).unwrap();
    assert_eq!(
        classify(&flat, &State::new(0.0, 0.3, 0.5, 0.2)),
        FreeMotion::Crossing
    );
    assert_eq!(
        classify(&flat, &State::new(0.0, 0.3, 0.5, 0.0)),
        FreeMotion::Parallel {
            phi: 0.3,
            stable: None
        }
    );
}
