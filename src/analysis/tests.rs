//! Tests of the equilibrium analysis against closed forms (docs/theory.md sections 8, 9.3, 9.4 and 13).

use super::equilibria::*;
use super::solver::{norm2, torus_dist};
use super::types::*;
use crate::control::{AugmentedPd, Pointing};
use crate::control::{Potential, RefSample};
use crate::model::line_of_sight;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

fn near(a: [f64; 2], b: [f64; 2]) -> bool {
    torus_dist(a, b) < 1e-8
}

#[test]
fn pointing_has_two_minima_four_saddles_two_maxima() {
    let c = Pointing::new(3.0, [1.0; 2]).unwrap();
    for (alpha, psi) in [(0.6, 0.35), (0.0, 0.0), (-2.0, -1.2), (4.0, 1.5)] {
        let r = RefSample {
            q: [alpha, psi],
            ..Default::default()
        };
        let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
        assert!(rep.non_isolated.is_empty());
        assert_eq!(
            rep.counts,
            [2, 4, 2],
            "({alpha}, {psi}): {:?}",
            rep.equilibria
        );
        assert_eq!(rep.equilibria.len(), 8);
        assert!(rep.morse_function);
        assert_eq!(rep.morse_inequalities_hold, Some(true));
        let target = line_of_sight(alpha, psi);
        for e in &rep.equilibria {
            let los = line_of_sight(e.q[0], e.q[1]);
            let dot: f64 = (0..3).map(|i| los[i] * target[i]).sum();
            match e.kind {
                // Minima point at the target, maxima away from it, saddles straight up or down.
                EquilibriumKind::Stable => assert!((dot - 1.0).abs() < 1e-12),
                EquilibriumKind::Unstable => assert!((dot + 1.0).abs() < 1e-12),
                EquilibriumKind::Saddle => {
                    assert!(e.gimbal_lock && (los[2].abs() - 1.0).abs() < 1e-12)
                }
                EquilibriumKind::Degenerate => panic!("no degenerate points expected"),
            }
        }
        // Cross-check against the article's list (41), (42).
        let expected = [
            [alpha, psi],
            [alpha + PI, PI - psi],
            [alpha, psi + PI],
            [alpha + PI, -psi],
            [alpha + FRAC_PI_2, FRAC_PI_2],
            [alpha - FRAC_PI_2, FRAC_PI_2],
            [alpha + FRAC_PI_2, -FRAC_PI_2],
            [alpha - FRAC_PI_2, -FRAC_PI_2],
        ];
        for x in expected {
            assert!(rep.equilibria.iter().any(|e| near(e.q, x)), "missing {x:?}");
        }
    }
}

#[test]
fn pointing_at_the_zenith_has_two_critical_circles() {
    let c = Pointing::new(2.0, [1.0; 2]).unwrap();
    for psi in [FRAC_PI_2, -FRAC_PI_2] {
        let r = RefSample {
            q: [0.4, psi],
            ..Default::default()
        };
        let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
        assert!(rep.equilibria.is_empty(), "{:?}", rep.equilibria);
        assert_eq!(rep.non_isolated.len(), 2);
        assert!(!rep.morse_function);
        assert_eq!(rep.morse_inequalities_hold, None);
        let mut kinds: Vec<_> = rep.non_isolated.iter().map(|c| c.kind).collect();
        kinds.sort_by_key(|k| *k as u8);
        assert_eq!(
            kinds,
            vec![EquilibriumKind::Stable, EquilibriumKind::Unstable]
        );
        for curve in &rep.non_isolated {
            // V = -kp sin phi sin psi: circles phi = +-pi/2, full turns in theta, V = -+ kp.
            assert!(curve.closed && curve.gimbal_lock);
            assert!((curve.length - TAU).abs() < 0.1, "{}", curve.length);
            assert!((curve.value.abs() - 2.0).abs() < 1e-12);
            assert!((curve.normal_eigenvalue.abs() - 2.0).abs() < 1e-9);
        }
    }
}

#[test]
fn augmented_pd_has_exactly_four_equilibria_of_index_0_1_1_2() {
    let c = AugmentedPd::new(5.0, [1.0; 2]).unwrap();
    for rq in [[0.0, 0.0], [1.0, -2.5], [3.0, 0.5]] {
        let r = RefSample {
            q: rq,
            ..Default::default()
        };
        let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
        let idx: Vec<usize> = rep.equilibria.iter().map(|e| e.morse_index).collect();
        assert_eq!(idx, vec![0, 1, 1, 2]);
        assert_eq!(rep.counts, [1, 2, 1]);
        assert_eq!(rep.morse_inequalities_hold, Some(true));
        for e in [[0.0, 0.0], [0.0, PI], [PI, 0.0], [PI, PI]] {
            assert!(
                rep.equilibria
                    .iter()
                    .any(|x| near(x.q, [rq[0] + e[0], rq[1] + e[1]]))
            );
        }
        for e in &rep.equilibria {
            // Hessian diag(k cos e_theta, k cos e_phi): eigenvalues +-5.
            assert!(
                e.hessian_eigenvalues
                    .iter()
                    .all(|l| (l.abs() - 5.0).abs() < 1e-9)
            );
        }
    }
}

#[test]
fn controllers_without_a_smooth_potential_are_refused_and_morse_counts_hold_for_a_generic_potential()
 {
    let pid = crate::control::Pid::new([1.0; 2], [0.0; 2], [1.0; 2]).unwrap();
    assert!(
        controller_equilibria(&pid, &RefSample::default(), &AnalysisOptions::default()).is_err()
    );
    // V = cos theta + 2 cos phi + 0.3 sin(theta + phi): a generic Morse function; whatever its critical
    // points, the counts must satisfy Euler's relation c0 - c1 + c2 = 0 and the inequalities.
    let f = |q: [f64; 2]| {
        let s = (q[0] + q[1]).sin();
        let c = (q[0] + q[1]).cos();
        Potential {
            value: q[0].cos() + 2.0 * q[1].cos() + 0.3 * s,
            gradient: [-q[0].sin() + 0.3 * c, -2.0 * q[1].sin() + 0.3 * c],
            hessian: [
                [-q[0].cos() - 0.3 * s, -0.3 * s],
                [-0.3 * s, -2.0 * q[1].cos() - 0.3 * s],
            ],
        }
    };
    let rep = find_equilibria(f, &AnalysisOptions::default()).unwrap();
    assert_eq!(rep.morse_inequalities_hold, Some(true));
    assert_eq!(rep.counts[0] + rep.counts[2], rep.counts[1]);
    for e in &rep.equilibria {
        assert!(norm2(f(e.q).gradient) < 1e-9);
    }
}

mod properties {
    use super::*;
    use crate::control::{AugmentedPd, Pointing};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        #[test]
        fn pointing_counts_are_2_4_2_for_any_target_below_the_zenith(
            alpha in -PI..PI, psi in -1.5f64..1.5, kp in 0.1f64..10.0,
        ) {
            let c = Pointing::new(kp, [1.0; 2]).unwrap();
            let r = RefSample { q: [alpha, psi], ..Default::default() };
            let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
            prop_assert_eq!(rep.counts, [2, 4, 2]);
            prop_assert!(rep.non_isolated.is_empty());
            prop_assert_eq!(rep.morse_inequalities_hold, Some(true));
            prop_assert_eq!(rep.equilibria.iter().filter(|e| e.gimbal_lock).count(), 4);
        }

        #[test]
        fn augmented_pd_always_has_four(t in -10.0f64..10.0, p in -10.0f64..10.0, k in 0.01f64..100.0) {
            let c = AugmentedPd::new(k, [1.0; 2]).unwrap();
            let r = RefSample { q: [t, p], ..Default::default() };
            let rep = controller_equilibria(&c, &r, &AnalysisOptions::default()).unwrap();
            let idx: Vec<usize> = rep.equilibria.iter().map(|e| e.morse_index).collect();
            prop_assert_eq!(idx, vec![0, 1, 1, 2]);
        }
    }
}
