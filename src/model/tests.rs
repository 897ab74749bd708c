use super::*;
use approx::assert_relative_eq;

fn inertias() -> Vec<Inertia> {
    vec![
        Inertia::figure10(),
        Inertia::new(1.0, 3.0, 2.0, 0.5).unwrap(), // D < 0
        Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap(), // strongly anisotropic
    ]
}

/// Central difference of a scalar function, error O(h^2).
fn fd(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
    (f(x + h) - f(x - h)) / (2.0 * h)
}

#[test]
fn validation_rejects_bad_values_and_warns_on_triangle() {
    assert!(matches!(
        Inertia::new(f64::NAN, 1.0, 1.0, 1.0),
        Err(InertiaError::NonFinite { name: "iz", .. })
    ));
    assert!(matches!(
        Inertia::new(1.0, -1.0, 1.0, 1.0),
        Err(InertiaError::NonPositive { name: "jx", .. })
    ));
    assert!(matches!(
        Inertia::new(1.0, 1.0, 0.0, 1.0),
        Err(InertiaError::NonPositive { .. })
    ));
    assert!(Inertia::new(1.0, 1.0, 1.0, f64::INFINITY).is_err());
    // Figure 10: jy = 4 > jx + jz = 3.
    let w = Inertia::figure10().warnings();
    assert_eq!(
        w,
        vec![InertiaWarning::NotPhysicallyRealizable {
            violated: "jy <= jx + jz"
        }]
    );
    assert!(
        Inertia::new(1.0, 1.0, 1.5, 1.0)
            .unwrap()
            .warnings()
            .is_empty()
    );
}

#[test]
fn christoffel_matches_finite_differences_of_the_mass_matrix() {
    // Gamma^i_jk = 1/2 g^il (d_j g_lk + d_k g_lj - d_l g_jk); only d_phi g_theta_theta = a' is nonzero.
    for inertia in inertias() {
        for k in 0..40 {
            let phi = -3.0 + 0.15 * k as f64;
            let da = fd(|p| mass_matrix(&inertia, p)[0][0], phi, 1e-5);
            let g = christoffel(&inertia, phi);
            assert_relative_eq!(g.theta_theta_phi, 0.5 * da / inertia.a(phi), epsilon = 1e-9);
            assert_relative_eq!(g.phi_theta_theta, -0.5 * da / inertia.jy(), epsilon = 1e-9);
            assert_relative_eq!(inertia.da(phi), da, epsilon = 1e-9);
        }
    }
}

#[test]
fn coriolis_matches_lagrangian_finite_differences() {
    // C(q, qdot) qdot = d/dt(M qdot) - 1/2 d/dq (qdot^T M qdot), with d/dt M = (dM/dphi) phidot.
    for inertia in inertias() {
        for k in 0..25 {
            let s = State::new(
                0.1 * k as f64,
                -2.0 + 0.17 * k as f64,
                0.7 - 0.05 * k as f64,
                0.3 + 0.02 * k as f64,
            );
            let dm = fd(|p| mass_matrix(&inertia, p)[0][0], s.phi, 1e-5);
            let expected_theta = dm * s.phi_dot * s.theta_dot;
            let lag = |p: f64| 0.5 * mass_matrix(&inertia, p)[0][0] * s.theta_dot * s.theta_dot;
            let expected_phi = -fd(lag, s.phi, 1e-5);
            let c = coriolis(&inertia, &s);
            assert_relative_eq!(c[0], expected_theta, epsilon = 1e-8);
            assert_relative_eq!(c[1], expected_phi, epsilon = 1e-8);
            // And forward/inverse dynamics are mutual inverses.
            let u = [0.3, -0.2];
            let acc = forward_dynamics(&inertia, &s, u);
            let back = inverse_dynamics(&inertia, &s, acc);
            assert_relative_eq!(back[0], u[0], epsilon = 1e-13);
            assert_relative_eq!(back[1], u[1], epsilon = 1e-13);
        }
    }
}

#[test]
fn curvature_agrees_with_both_formulas_of_section_4() {
    for inertia in inertias() {
        for k in 0..60 {
            let phi = -3.1 + 0.105 * k as f64;
            let kk = gaussian_curvature(&inertia, phi);
            let a = inertia.a(phi);
            let closed = (1.0 - inertia.a_min() * inertia.a_max() / (a * a)) / inertia.jy();
            assert_relative_eq!(kk, closed, epsilon = 1e-13, max_relative = 1e-12);
            // K = -(sqrt a)'' / (jy sqrt a), second difference with h = 1e-4 (error ~ h^2).
            let h = 1e-4;
            let sq = |p: f64| inertia.a(p).sqrt();
            let dd = (sq(phi + h) - 2.0 * sq(phi) + sq(phi - h)) / (h * h);
            assert_relative_eq!(kk, -dd / (inertia.jy() * sq(phi)), epsilon = 1e-6);
        }
        let kmax = (0..10_000)
            .map(|k| gaussian_curvature(&inertia, k as f64 * std::f64::consts::TAU / 10_000.0))
            .fold(f64::MIN, f64::max);
        assert_relative_eq!(kmax, inertia.k_max(), max_relative = 1e-9);
    }
    let flat = Inertia::new(1.0, 2.0, 3.0, 2.0).unwrap();
    assert!(flat.is_flat());
    assert_eq!(gaussian_curvature(&flat, 0.4), 0.0);
}

#[test]
fn line_of_sight_is_unit_and_two_to_one() {
    for k in 0..30 {
        let (t, p) = (0.3 * k as f64, -1.4 + 0.1 * k as f64);
        let l = line_of_sight(t, p);
        assert_relative_eq!(
            l[0] * l[0] + l[1] * l[1] + l[2] * l[2],
            1.0,
            epsilon = 1e-15
        );
        let m = line_of_sight(t + std::f64::consts::PI, std::f64::consts::PI - p);
        for i in 0..3 {
            assert_relative_eq!(l[i], m[i], epsilon = 1e-14);
        }
    }
}
