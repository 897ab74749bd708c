//! Regression tests for issue 14 (exact geometry in every regime), one per fault, each checked
//! against an independent source written here: a curve's length integrated in the test (an
//! upper bound on the distance), conservation of the Clairaut integral and the energy along a
//! returned path, the closed-form equilibria of the pointing potential, the first integrals of
//! a free motion.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use gimbald::analysis::{AnalysisOptions, EquilibriumKind, controller_equilibria};
use gimbald::control::{Pointing, RefSample};
use gimbald::geometry::{cut_locus, injectivity, log, minimal};
use gimbald::model::{FreeMotion, Inertia, State, classify};
use gimbald::sim::{Input, Method, Simulation};
use gimbald::torus::Config;

/// Riemannian length of the straight coordinate segment a -> b, by 8-point Gauss-Legendre on
/// `panels` panels (the integrand sqrt(a(phi) dtheta^2 + jy dphi^2) is analytic: the rule's
/// error is far below the tolerances used with it).
fn segment_length(i: &Inertia, a: Config, b: Config, panels: usize) -> f64 {
    const X: [f64; 4] = [
        0.183_434_642_495_649_8,
        0.525_532_409_916_329,
        0.796_666_477_413_626_7,
        0.960_289_856_497_536_3,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.313_706_645_877_887_3,
        0.222_381_034_453_374_5,
        0.101_228_536_290_376_3,
    ];
    let (dt, dp) = (b.theta - a.theta, b.phi - a.phi);
    let h = 1.0 / panels as f64;
    let mut s = 0.0;
    for k in 0..panels {
        let mid = (k as f64 + 0.5) * h;
        for (x, w) in X.iter().zip(W) {
            for sg in [-1.0, 1.0] {
                let phi = a.phi + (mid + 0.5 * h * sg * x) * dp;
                s += 0.5 * h * w * (i.a(phi) * dt * dt + i.jy() * dp * dp).sqrt();
            }
        }
    }
    s
}

/// Length of the polyline through `pts` (each segment a straight coordinate segment).
fn polyline_length(i: &Inertia, pts: &[Config]) -> f64 {
    pts.windows(2)
        .map(|w| segment_length(i, w[0], w[1], 2))
        .sum()
}

/// A curve from p to the lift p + (dtheta, dphi) that goes along a meridian to the parallel
/// phi_via, along that parallel, and along a meridian to the end: its exact length (the metric
/// is constant along each piece) is an upper bound on the distance.
fn meridian_parallel_meridian(i: &Inertia, p: Config, d: [f64; 2], phi_via: f64) -> f64 {
    let phi_end = p.phi + d[1];
    i.jy().sqrt() * ((phi_via - p.phi).abs() + (phi_end - phi_via).abs())
        + i.a(phi_via).sqrt() * d[0].abs()
}

fn tiny_jy() -> Inertia {
    Inertia::new(1.0, 0.5, 0.001, 2.0).unwrap()
}

#[test]
fn winding_class_hugging_the_separatrix_is_not_missed_when_jy_is_far_below_a_min() {
    // Issue 14, fault 1: an exactly antipodal pair on jy / a_min ~ 1e-3. The shortest curves
    // run along the a_min parallel (phi = -pi/2 here, a = iz + jx = 1.5): an upper bound is the
    // meridian-parallel-meridian curve through it, and a polyline along the minimal geodesic
    // (below) tightens it. gimbald answered 3.99667 (windings (-1, -2), ...), above both.
    let i = tiny_jy();
    let p = Config::new(-0.14351893802056148, -2.0806853569509918);
    let r = Config::new(2.9980737155692316, 1.0609072966388013);
    let m = minimal::minimal_geodesics(&i, p, r).unwrap();
    let dt = r.theta - p.theta; // = pi - 1e-16: antipodal in theta
    let upper = meridian_parallel_meridian(&i, p, [dt, r.phi - p.phi], -FRAC_PI_2);
    assert!(m.distance <= upper, "{} > {upper}", m.distance);
    // the tied minimal geodesics: the reflection theta -> 2 theta_p - theta and the period pi of
    // a give four, with windings (0, 0), (0, -1), (-1, 0), (-1, -1)
    let mut w: Vec<[i64; 2]> = m.geodesics.iter().map(|g| g.winding).collect();
    w.sort();
    assert_eq!(w, vec![[-1, -1], [-1, 0], [0, -1], [0, 0]], "{m:?}");
    // each returned path is a curve from p to r: its length bounds the distance from above,
    // and it agrees with the reported one to the polyline's O(h^2) (here < 1e-6)
    for g in &m.geodesics {
        let path = minimal::sample_path(&i, p, g, 4001).unwrap();
        let l = polyline_length(&i, &path);
        assert!(
            l >= m.distance - 1e-12 && l - m.distance < 1e-6,
            "{l} {}",
            m.distance
        );
    }
    // the log map inherits the distance
    let lg = log::log(&i, p, r).unwrap();
    assert!((lg.distance - m.distance).abs() <= 1e-12 && lg.on_cut_locus);
}

/// Checks a returned path of `g`: ends at the end lift to 1e-9, its polyline length converges
/// to the reported length (excess >= 0 up to rounding, shrinking ~4x when the points double:
/// the points are on a curve of that length), and the Clairaut integral a(phi) dtheta/ds is the
/// reported constant along it (finite differences at the midpoints of segments).
fn check_path(i: &Inertia, p: Config, g: &minimal::Geodesic, n: usize) {
    let end = Config::new(p.theta + g.displacement[0], p.phi + g.displacement[1]);
    let path = minimal::sample_path(i, p, g, n).unwrap();
    let fine = minimal::sample_path(i, p, g, 2 * n - 1).unwrap();
    let last = path.last().unwrap();
    assert!(
        (last.theta - end.theta).abs() <= 1e-9 && (last.phi - end.phi).abs() <= 1e-9,
        "{last:?} {end:?}"
    );
    assert_eq!(path.len(), n);
    let (l1, l2) = (polyline_length(i, &path), polyline_length(i, &fine));
    let (e1, e2) = (l1 - g.length, l2 - g.length);
    let tol = 1e-11 * g.length.max(1.0);
    assert!(e1 >= -tol && e2 >= -tol, "{e1} {e2}");
    assert!(
        e2 <= 0.3 * e1 + tol,
        "excess {e1} then {e2}: not on a curve of the length"
    );
    // Clairaut: a(phi) dtheta/ds = c, from the spacing h = L / (n - 1) (midpoint difference)
    let h = g.length / (n - 1) as f64;
    let mut worst: f64 = 0.0;
    for w in fine.windows(2) {
        let phi = 0.5 * (w[0].phi + w[1].phi);
        let c = i.a(phi) * (w[1].theta - w[0].theta) / (0.5 * h);
        worst = worst.max((c - g.clairaut).abs());
    }
    assert!(
        worst < 1e-3 * g.clairaut.abs().max(1.0),
        "clairaut off by {worst}"
    );
}

#[test]
fn path_of_a_minimal_geodesic_ends_at_the_target_near_the_separatrix() {
    // Issue 14, fault 2: the right distance but a last path point 0.74 rad from `to`.
    let i = tiny_jy();
    let p = Config::new(0.2, 2.3139140750005467);
    let r = Config::new(2.4, 2.3139140750005467);
    let m = minimal::minimal_geodesics(&i, p, r).unwrap();
    // upper bound: through the a_min parallel phi = pi/2
    let upper = meridian_parallel_meridian(&i, p, [2.2, 0.0], FRAC_PI_2);
    assert!(m.distance <= upper);
    for g in &m.geodesics {
        check_path(&i, p, g, 4001);
    }
    // and a few more tiny-jy pairs, all families
    let mut x: u64 = 77;
    let mut u = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 * TAU
    };
    for _ in 0..6 {
        let (p, r) = (Config::new(u(), u()), Config::new(u(), u()));
        let m = minimal::minimal_geodesics(&i, p, r).unwrap();
        for g in &m.geodesics {
            check_path(&i, p, g, 801);
        }
    }
}

#[test]
fn pointing_equilibria_next_to_the_zenith_are_eight_nondegenerate_points() {
    // Issue 14, fault 3: 1e-4 rad from the zenith gimbald returned 4 "degenerate" points.
    // The closed form (docs/theory.md (41), (42)): minima (alpha, psi), (alpha + pi, pi - psi),
    // maxima (alpha, psi + pi), (alpha + pi, -psi), saddles (alpha +- pi/2, +-pi/2); the small
    // eigenvalue of a minimum is kp cos^2 psi (theta direction at phi = psi).
    let c = Pointing::new(4.0, [3.0, 3.0]).unwrap();
    let (alpha, psi) = (-1.0, 1.5706963267948966);
    let r = RefSample {
        q: [alpha, psi],
        ..Default::default()
    };
    let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
    assert_eq!(rep.counts, [2, 4, 2], "{:?}", rep.equilibria);
    assert!(rep.non_isolated.is_empty() && rep.morse_function);
    let small = 4.0 * psi.cos().powi(2);
    for e in &rep.equilibria {
        assert_ne!(e.kind, EquilibriumKind::Degenerate);
        let neg = e.hessian_eigenvalues.iter().filter(|&&l| l < 0.0).count();
        assert_eq!(e.morse_index, neg, "{e:?}");
        if e.kind == EquilibriumKind::Stable {
            assert!(
                (e.hessian_eigenvalues[0] - small).abs() < 1e-3 * small,
                "{e:?}"
            );
        }
    }
    for want in [[alpha + TAU, psi], [alpha + PI, PI - psi]] {
        assert!(
            rep.equilibria
                .iter()
                .any(|e| e.kind == EquilibriumKind::Stable
                    && (e.q[0] - want[0]).abs() < 1e-9
                    && (e.q[1] - want[1]).abs() < 1e-9),
            "minimum {want:?} missing: {:?}",
            rep.equilibria
        );
    }
}

/// Unit vector of azimuth / elevation.
fn los(az: f64, el: f64) -> [f64; 3] {
    [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
}

#[test]
fn equilibria_from_fifty_directions_down_to_1e_6_of_the_poles() {
    // 40 directions of a Fibonacci sphere plus 1e-2 ... 1e-6 rad from the zenith and the nadir;
    // counts (2, 4, 2) with each index the number of negative eigenvalues, except exactly at
    // the poles (two critical circles, reported as non-isolated sets).
    let c = Pointing::new(4.0, [3.0, 3.0]).unwrap();
    let mut dirs: Vec<(f64, f64)> = (0..40)
        .map(|k| {
            let z = 1.0 - (2.0 * k as f64 + 1.0) / 40.0;
            (k as f64 * PI * (3.0 - 5f64.sqrt()), z.asin())
        })
        .collect();
    for d in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
        dirs.push((0.7, FRAC_PI_2 - d));
        dirs.push((-2.2, -FRAC_PI_2 + d));
    }
    assert_eq!(dirs.len(), 50);
    for (az, el) in dirs {
        let r = RefSample {
            q: [az, el],
            ..Default::default()
        };
        let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
        assert_eq!(rep.counts, [2, 4, 2], "({az}, {el}): {:?}", rep.equilibria);
        assert!(rep.non_isolated.is_empty() && rep.morse_function);
        let target = los(az, el);
        for e in &rep.equilibria {
            let neg = e.hessian_eigenvalues.iter().filter(|&&l| l < 0.0).count();
            assert_eq!(e.morse_index, neg, "({az}, {el}): {e:?}");
            let l = los(e.q[0], e.q[1]);
            let dot: f64 = (0..3).map(|k| l[k] * target[k]).sum();
            match e.morse_index {
                0 => assert!((dot - 1.0).abs() < 1e-12),
                2 => assert!((dot + 1.0).abs() < 1e-12),
                _ => assert!((l[2].abs() - 1.0).abs() < 1e-12),
            }
        }
    }
    for el in [FRAC_PI_2, -FRAC_PI_2] {
        let r = RefSample {
            q: [0.3, el],
            ..Default::default()
        };
        let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
        assert!(rep.equilibria.is_empty() && rep.non_isolated.len() == 2);
        assert!(!rep.morse_function);
    }
}

#[test]
fn free_motion_started_on_the_unstable_parallel_stays_parallel() {
    // Issue 14, fault 5: (0, pi/2, .8164, 0) on Figure 10 is the unstable parallel (a(pi/2) =
    // a_min = 3); pi/2 is not a double, so the integration drifts off it, ~1e-12 rad at
    // t = 20 (growth rate sqrt(a''(pi/2) / (2 jy)) thetadot = 0.41 /s from an offset of 6e-17).
    // The invariants: c = a_min thetadot and E = c^2 / (2 a_min) are those of the parallel.
    let i = Inertia::figure10();
    let s0 = State::new(0.0, FRAC_PI_2, 0.8164, 0.0);
    for m in [
        Method::Rk4 { dt: 1e-2 },
        Method::Dopri5 {
            dt: 1e-2,
            rtol: 1e-10,
            atol: 1e-12,
        },
        Method::ImplicitMidpoint { dt: 1e-2 },
    ] {
        let mut sim = Simulation::new(i, m, Input::None, 0.0, s0).unwrap();
        let mut s = s0;
        for _ in 0..2000 {
            s = sim.step().unwrap().state;
        }
        match classify(&i, &s) {
            FreeMotion::Parallel { phi, stable } => {
                assert!((phi - FRAC_PI_2).abs() < 1e-15);
                assert_eq!(stable, Some(false));
            }
            other => panic!("{m:?}: at t = 20 {s:?} classified {other:?}"),
        }
    }
    // a motion really off the parallel is still what its invariants say
    let off = State::new(0.0, FRAC_PI_2 - 1e-3, 0.8164, 0.0);
    assert!(matches!(classify(&i, &off), FreeMotion::Bound { .. }));
}

/// The anisotropic set's reflected-parallel arc of p = (0.4, 0.3) (issue 14, fault 4): the
/// inertia, p, the arc's half-width x_e and the point of the arc at theta offset x from p's
/// antipodal meridian (x = x_e is the arc's end).
fn reflected_arc_end() -> (Inertia, Config, f64, impl Fn(f64) -> Config) {
    let i = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
    let p = Config::new(0.4, 0.3);
    let x_e = cut_locus::reflected_arc_half_width(&i, p).unwrap();
    let phi_r = cut_locus::reflected_parallel(&i, p).unwrap();
    (i, p, x_e, move |x: f64| {
        Config::new(p.theta + PI + x, phi_r)
    })
}

#[test]
fn cut_locus_arc_ends_are_conjugate_points_of_the_tie() {
    // Issue 14, fault 4 (p = (0.4, 0.3) on the anisotropic set): the end of the reflected
    // parallel arc is where its two tied minimal geodesics merge. Just inside, the two are
    // distinct and equally long; their initial directions close like sqrt(distance to the end)
    // (a fold), so the angle between them squared is linear in theta and extrapolates to 0 at
    // the reported end.
    let (i, p, x_e, target) = reflected_arc_end();
    assert!(x_e > 0.0 && x_e < PI);
    let angle2 = |x: f64| {
        let m = minimal::minimal_geodesics(&i, p, target(x)).unwrap();
        assert!(m.on_cut_locus, "{x}: {m:?}");
        let a: Vec<f64> = m
            .geodesics
            .iter()
            .map(|g| log::frame_angle(&i, p.phi, g.initial_velocity))
            .collect();
        let d = (a[0] - a[1]).abs();
        d.min(TAU - d).powi(2)
    };
    // (close enough that the O(h) curvature of angle^2 moves the extrapolated zero < 1e-12)
    let (h1, h2) = (1e-7, 2e-7);
    let (a1, a2) = (angle2(x_e - h1), angle2(x_e - h2));
    // linear extrapolation of angle^2 to its zero
    let zero = (x_e - h1) + a1 * (h2 - h1) / (a2 - a1);
    assert!((zero - x_e).abs() < 1e-9, "end {x_e}, extrapolated {zero}");
    // and the bisection-resolved end of the predicate (a tie with distinct directions) agrees
    let (mut lo, mut hi) = (x_e - 1e-3, x_e + 1e-3);
    let cut = |x: f64| {
        minimal::minimal_geodesics(&i, p, target(x))
            .unwrap()
            .on_cut_locus
    };
    assert!(cut(lo) && !cut(hi));
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if cut(mid) { lo = mid } else { hi = mid }
    }
    assert!((lo - x_e).abs() < 1e-9, "bisected {lo}, reported {x_e}");
}

#[test]
fn distance_is_lipschitz_just_past_a_reflected_arc_end() {
    // Past the end of the reflected-parallel arc the minimal geodesic is the monotone arc that
    // meets the one-turn bound paths at their common end. Solved at a target phi rounded off the
    // reflected parallel (3e-16 here), the monotone arc ended 2e-8 (relative) away from them, and
    // for 2.5e-8 rad past the end neither reached the target: the distance jumped from 4.05 to
    // 6.28. dist is Lipschitz in the target: |d(x) - d(x_e)| <= sqrt(a_max) |x - x_e|.
    let (i, p, x_e, target) = reflected_arc_end();
    let d = |x: f64| minimal::distance(&i, p, target(x)).unwrap();
    let d_e = d(x_e);
    for k in 1..=40 {
        let dx = k as f64 * 1e-9;
        let dd = (d(x_e + dx) - d_e).abs();
        assert!(
            dd <= i.a_max().sqrt() * dx + 1e-12,
            "{dx}: {} vs {d_e}",
            d(x_e + dx)
        );
    }
}

#[test]
fn injectivity_radius_with_roots_next_to_a_turning_point() {
    // Schemathesis found POST /v1/geometry/injectivity-radius failing ("did not converge") for
    // this inertia: along the distance minimization the bound families' roots fall to v ~ 1e-17,
    // where the slope is lost to the rounding of k^2, and a warm Newton step from there jumped
    // past the search range. Klingenberg: l / 2 >= inj >= min(pi / sqrt(K_max), l / 2), and here
    // l / 2 is the smaller, so inj = l / 2 (l the shortest closed geodesic).
    let i = Inertia::new(2.0, 1.0, 4.0, 0.01).unwrap();
    let r = injectivity::injectivity_radius(&i).unwrap();
    let half = 0.5 * r.shortest_closed_geodesic_length;
    assert!(r.conjugate_radius_bound.unwrap() > half);
    assert!((r.injectivity_radius - half).abs() <= 1e-9 * half, "{r:?}");
}
