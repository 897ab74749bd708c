use super::*;
use crate::geometry::geodesic::TIE_TOLERANCE;
use crate::geometry::log::{LogHint, log, log_warm};
use crate::geometry::testutil::{Rng, test_inertias};

fn check_certified(i: &Inertia, p: Config, c: &CutPoint) {
    assert!(c.lengths.len() >= 2 && c.directions.len() == c.lengths.len());
    let l0 = c.lengths[0];
    for l in &c.lengths {
        assert!((l - l0).abs() <= 1e-9 * l0.max(1.0));
    }
    // distinct directions in the orthonormal frame
    let f = |v: [f64; 2]| [i.a(p.phi).sqrt() * v[0], i.jy().sqrt() * v[1]];
    let (a, b) = (f(c.directions[0]), f(c.directions[1]));
    assert!(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() > 1e-7);
}

#[test]
fn two_rings_present_and_every_point_certified() {
    let n = if cfg!(debug_assertions) { 6 } else { 24 };
    for (name, i) in test_inertias() {
        let mut rng = Rng(41);
        for _ in 0..if cfg!(debug_assertions) { 2 } else { 6 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let c = cut_locus_with_search(&i, p, n, 0).unwrap();
            assert_eq!(c.uncertified, 0, "{name} {p:?}");
            let mer = c
                .branches
                .iter()
                .find(|b| b.kind == BranchKind::AntipodalMeridian)
                .unwrap();
            let par = c
                .branches
                .iter()
                .find(|b| b.kind == BranchKind::AntipodalParallel)
                .unwrap();
            assert_eq!(mer.points.len(), n);
            assert_eq!(par.points.len(), n);
            for b in &c.branches {
                for pt in &b.points {
                    check_certified(&i, p, pt);
                }
            }
            assert!(c.distance_to_cut_locus > 0.0 && c.distance_to_cut_locus.is_finite());
        }
    }
}

#[test]
fn points_slightly_off_the_rings_have_one_minimal_geodesic() {
    for (name, i) in test_inertias() {
        let p = Config::new(0.4, 0.9);
        for k in 0..if cfg!(debug_assertions) { 4 } else { 16 } {
            let u = 0.37 + TAU * k as f64 / 16.0;
            for off in [1e-4, -1e-4] {
                // off the antipodal meridian (not on the reflected parallel or antipodal parallel)
                let x = Config::new(p.theta + PI + off, p.phi + u);
                if (shortest_diff(x.phi, p.phi + PI)).abs() > 1e-2
                    && reflected_parallel(&i, p)
                        .is_none_or(|f| shortest_diff(x.phi, f).abs() > 1e-2)
                {
                    let m = minimal_geodesics(&i, p, x).unwrap();
                    assert_eq!(m.geodesics.len(), 1, "{name} {x:?} {m:?}");
                }
                let y = Config::new(p.theta + u, p.phi + PI + off);
                if shortest_diff(y.theta, p.theta + PI).abs() > 1e-2 {
                    let m = minimal_geodesics(&i, p, y).unwrap();
                    assert_eq!(m.geodesics.len(), 1, "{name} {y:?} {m:?}");
                }
            }
        }
    }
}

#[test]
fn reflected_parallel_arc_absent_for_figure10_present_for_anisotropic() {
    // docs/theory.md section 7: no arc for the article's inertias (Loki's figure shows two rings),
    // an arc for strongly anisotropic sets.
    let f = Inertia::figure10();
    for &phi in &[0.3, 0.7, 1.2, 2.0] {
        assert_eq!(
            reflected_arc_half_width(&f, Config::new(0.0, phi)).unwrap(),
            0.0,
            "phi {phi}"
        );
    }
    let a = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
    let p = Config::new(0.0, 0.7);
    let w = reflected_arc_half_width(&a, p).unwrap();
    assert!(w > 0.05, "half width {w}");
    let c = cut_locus_with_search(&a, p, 9, 0).unwrap();
    let arc = c
        .branches
        .iter()
        .find(|b| b.kind == BranchKind::ReflectedParallelArc)
        .unwrap();
    assert!(arc.points.len() >= 7);
    for pt in &arc.points {
        check_certified(&a, p, pt);
        assert!(shortest_diff(pt.point.phi, -0.7).abs() < 1e-12);
    }
    // just beyond the leaf: a single minimal geodesic
    let beyond = Config::new(PI + w + 1e-3, -0.7);
    assert_eq!(minimal_geodesics(&a, p, beyond).unwrap().geodesics.len(), 1);
}

#[test]
fn flat_cut_locus_is_the_two_rings_and_distance_is_half_the_shorter_circle() {
    let i = Inertia::new(1.0, 0.5, 3.0, 0.5).unwrap();
    let p = Config::new(1.0, 2.0);
    let c = cut_locus(&i, p, 8).unwrap();
    assert_eq!(c.branches.len(), 2);
    let want = PI * i.a(0.0).sqrt().min(i.jy().sqrt());
    assert!(
        (c.distance_to_cut_locus - want).abs() < 1e-9,
        "{} {want}",
        c.distance_to_cut_locus
    );
    let _ = TIE_TOLERANCE;
}

#[test]
fn grid_search_finds_no_branch_beyond_the_known_ones_for_figure10() {
    let i = Inertia::figure10();
    let p = Config::new(0.0, 0.7);
    let x_e = reflected_arc_half_width(&i, p).unwrap();
    let extra =
        search_extra_branches(&i, p, if cfg!(debug_assertions) { 8 } else { 24 }, x_e).unwrap();
    assert!(extra.is_empty(), "{extra:?}");
}

/// The branch points certified by following their tied geodesics ([`Follow`]) are what a full
/// search at each point returns: the same minimal geodesics (count, lengths to 1e-12, directions
/// to 1e-6: where p lies next to a bound path's turning point the direction's phi component
/// goes like sqrt(v) in the family's root v, so two solves of the same family to the same
/// dtheta tolerance, seeded differently, give directions up to ~2e-7 apart there).
///
/// Also at the benchmark's 256 points per branch for the anisotropic set at (0.3, 0.7), where
/// the tie along the reflected-parallel arc has a competitor a few steps above it, followed
/// beside the tie.
#[test]
fn followed_branch_points_match_a_full_search() {
    let n = if cfg!(debug_assertions) { 12 } else { 64 };
    let mut checked = 0;
    let mut cases: Vec<(&str, Inertia, Config, usize)> = Vec::new();
    for (name, i) in test_inertias() {
        let mut rng = Rng(7);
        for _ in 0..if cfg!(debug_assertions) { 1 } else { 4 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            cases.push((name, i, p, n));
        }
    }
    if !cfg!(debug_assertions) {
        let i = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
        cases.push(("anisotropic, 256", i, Config::new(0.3, 0.7), 256));
    }
    for (name, i, p, n) in cases {
        let c = cut_locus_with_search(&i, p, n, 0).unwrap();
        for b in &c.branches {
            for pt in &b.points {
                let m = minimal_geodesics(&i, p, pt.point).unwrap();
                assert!(m.on_cut_locus, "{name} {p:?} {:?}", pt.point);
                assert_eq!(m.geodesics.len(), pt.lengths.len(), "{name} {p:?} {pt:?}");
                for (l, d) in pt.lengths.iter().zip(&pt.directions) {
                    let tol = 1e-12 * l.max(1.0);
                    assert!(
                        m.geodesics.iter().any(|g| (g.length - l).abs() <= tol
                            && (g.initial_velocity[0] - d[0]).abs() <= 1e-6
                            && (g.initial_velocity[1] - d[1]).abs() <= 1e-6),
                        "{name} {p:?} {pt:?} {m:?}"
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 0);
}

/// The search grid solves half its columns and mirrors the others (theta -> 2 theta_p - theta
/// fixes p): every mirrored node agrees with a full search at that node (distance and margin to
/// 1e-12 relative; the frame angle of its minimal geodesic to 1e-6, where the margin makes that
/// geodesic the only one).
#[test]
fn mirrored_grid_nodes_match_a_full_search() {
    let n = if cfg!(debug_assertions) { 6 } else { 16 };
    let mut checked = 0;
    for (name, i) in test_inertias() {
        let mut rng = Rng(19);
        for _ in 0..if cfg!(debug_assertions) { 1 } else { 3 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let (ang, dist, margin) = grid_nodes(&i, p, n).unwrap();
            for ci in n / 2..n {
                for j in 0..n {
                    let x = grid_point(p, n, ci, j);
                    let m = minimal_geodesics(&i, p, x).unwrap();
                    let k = ci * n + j;
                    let tol = 1e-12 * m.distance.max(1.0);
                    assert!((dist[k] - m.distance).abs() <= tol, "{name} {p:?} {x:?}");
                    assert!((margin[k] - m.margin).abs() <= 1e-9, "{name} {p:?} {x:?}");
                    if m.margin > 1e-6 {
                        let a = frame_angle(&i, p.phi, m.geodesics[0].initial_velocity);
                        assert!(wrap_pi(ang[k] - a).abs() <= 1e-6, "{name} {p:?} {x:?}");
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 0);
}

/// The cut locus's dist(p, C(p)), refined from its branch samples, is the standalone
/// minimization's (which samples each branch afresh), to 1e-12 relative.
#[test]
fn distance_from_branch_samples_matches_the_standalone_minimization() {
    let n = if cfg!(debug_assertions) { 12 } else { 64 };
    for (name, i) in test_inertias() {
        let mut rng = Rng(23);
        for _ in 0..if cfg!(debug_assertions) { 2 } else { 8 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let c = cut_locus_with_search(&i, p, n, 0).unwrap();
            let (d, _) = distance_to_cut_locus(&i, p).unwrap();
            let rel = (c.distance_to_cut_locus - d).abs() / d;
            assert!(
                rel <= 1e-12,
                "{name} {p:?}: {} against {d}",
                c.distance_to_cut_locus
            );
            let at = minimal_geodesics(&i, p, c.closest_point).unwrap();
            assert!((at.distance - d).abs() <= 1e-12 * d, "{name} {p:?}");
        }
    }
}

/// A warm walk across the reflected parallel next to an end of its cut-locus arc. There the
/// twin of the followed one-turn path past the arc is a root that the full search skips
/// (in its family's dip, theory.md 10.2a), so the margin does not see it; the walk must not
/// carry the followed path past the arc, where it is no longer minimal. Every step is
/// compared with a cold log: the same distance to 1e-12.
/// (Before the walk stopped at the crossing, it carried a path 3.6e-6 too long past it.)
#[test]
fn warm_log_across_the_reflected_parallel_next_to_an_arc_end_stays_minimal() {
    // warm steps before and after the crossing (k < 100, k > 100)
    let mut warm_steps = [0usize; 2];
    for (name, i) in test_inertias() {
        let (warm_before, mut steps) = (warm_steps, 0usize);
        let mut rng = Rng(41);
        for _ in 0..if cfg!(debug_assertions) { 1 } else { 3 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let phi_r = reflected_parallel(&i, p).unwrap();
            let x_e = reflected_arc_half_width(&i, p).unwrap();
            for frac in [0.9999, 0.999, 0.99, 0.95, 0.8] {
                for side in [1.0, -1.0] {
                    for dir in [1.0, -1.0] {
                        let theta = p.theta + PI + side * frac * x_e;
                        let mut hint = LogHint::default();
                        for k in 0..=200 {
                            let phi = phi_r + dir * 2e-3 * (k as f64 / 100.0 - 1.0);
                            let r = Config::new(theta, phi);
                            let warm = log_warm(&i, p, r, &mut hint).unwrap();
                            let cold = log(&i, p, r).unwrap();
                            if warm.warm && k != 100 {
                                warm_steps[usize::from(k > 100)] += 1;
                            }
                            steps += 1;
                            let err =
                                (warm.distance - cold.distance).abs() / cold.distance.max(1.0);
                            assert!(
                                err <= 1e-12,
                                "{name} {p:?} {r:?} frac {frac} step {k}: warm {warm:?} cold {cold:?}"
                            );
                        }
                    }
                }
            }
        }
        let w = [0, 1].map(|j| warm_steps[j] - warm_before[j]);
        eprintln!("{name}: warm before / after the crossing {w:?} of {steps} steps");
    }
    // The walks are warm on both sides of the crossing, so the warm path is exercised up to it
    // and again past it. Next to the arc the margins are small on the side where the twins are
    // both found, so many steps are cold: in release, none of Figure 10's, 7,856 of D < 0's and
    // 11,540 of the anisotropic set's 12,060 are warm.
    assert!(
        warm_steps[0] > 0 && warm_steps[1] > 0,
        "warm before / after the crossing {warm_steps:?}"
    );
}
