use super::*;
use crate::geometry::clairaut::{Band, Param};
use crate::geometry::exp::exp;
use crate::geometry::shooting::shoot_distance;
use crate::geometry::testutil::{Rng, test_inertias};
use std::f64::consts::{PI, TAU};

#[test]
fn flat_closed_form_to_1e14_including_across_the_seam() {
    let i = Inertia::new(1.5, 0.7, 2.3, 0.7).unwrap();
    assert!(i.is_flat());
    let a = i.a(0.3);
    let mut rng = Rng(7);
    for _ in 0..500 {
        let p = Config::new(rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0));
        let r = Config::new(rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0));
        let dt = shortest_diff(r.theta, p.theta);
        let dp = shortest_diff(r.phi, p.phi);
        let want = (a * dt * dt + i.jy() * dp * dp).sqrt();
        let m = minimal_geodesics(&i, p, r).unwrap();
        assert!((m.distance - want).abs() <= 1e-14 * want.max(1.0));
        for g in &m.geodesics {
            let n = a * g.initial_velocity[0].powi(2) + i.jy() * g.initial_velocity[1].powi(2);
            assert!((n - 1.0).abs() < 1e-14);
        }
    }
    // across the seam: theta 0.1 and 2 pi - 0.1 are 0.2 apart
    let d = distance(&i, Config::new(0.1, 0.0), Config::new(TAU - 0.1, 0.0)).unwrap();
    assert!((d - 0.2 * a.sqrt()).abs() < 1e-14);
    // Figure 9: dist((0,0),(0,pi)) = pi sqrt(jy), with two minimal geodesics (up and down)
    let m = minimal_geodesics(&i, Config::new(0.0, 0.0), Config::new(0.0, PI)).unwrap();
    assert!((m.distance - PI * i.jy().sqrt()).abs() < 1e-14);
    assert_eq!(m.geodesics.len(), 2);
    assert!(m.on_cut_locus);
}

#[test]
fn figure9_example_on_figure10_inertia_is_the_meridian() {
    // On the non-flat article set the meridian is still a geodesic; the shortest lift of
    // (0, pi) from (0, 0) is half a meridian either way (up or down), length pi sqrt(jy).
    let i = Inertia::figure10();
    let m = minimal_geodesics(&i, Config::new(0.0, 0.0), Config::new(0.0, PI)).unwrap();
    assert!((m.distance - PI * 2.0).abs() < 1e-12, "{m:?}");
}

#[test]
fn unit_speed_and_clairaut_of_every_returned_geodesic() {
    for (_, i) in test_inertias() {
        let mut rng = Rng(11);
        for _ in 0..50 {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let r = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let m = minimal_geodesics(&i, p, r).unwrap();
            for g in &m.geodesics {
                let v = g.initial_velocity;
                let n = i.a(p.phi) * v[0] * v[0] + i.jy() * v[1] * v[1];
                assert!((n - 1.0).abs() < 1e-12);
                assert!((i.a(p.phi) * v[0] - g.clairaut).abs() < 1e-12);
                assert!((g.length - m.distance).abs() <= TIE_TOLERANCE * m.distance.max(1.0));
            }
        }
    }
}

#[test]
fn clairaut_agrees_with_shooting_to_1e10() {
    // Release runs 1,020 random pairs (340 per inertia set); debug runs a smaller sample.
    let n = if cfg!(debug_assertions) { 6 } else { 340 };
    let mut worst: f64 = 0.0;
    for (name, i) in test_inertias() {
        let mut rng = Rng(2024);
        for _ in 0..n {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let r = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let m = minimal_geodesics(&i, p, r).unwrap();
            let s = shoot_distance(&i, p, r, 96)
                .unwrap_or_else(|e| panic!("{name} {p:?} {r:?} {e} clairaut {m:?}"));
            let err = (m.distance - s.length).abs();
            worst = worst.max(err);
            assert!(
                err < 1e-10,
                "{name} p={p:?} r={r:?} clairaut={} shooting={}",
                m.distance,
                s.length
            );
        }
    }
    eprintln!("worst |clairaut - shooting| = {worst:e}");
}

#[test]
fn near_separatrix_pairs_agree_with_shooting() {
    // Points within 1e-3 .. 1e-9 of an a_min parallel (and of the a_max parallel), where the
    // Clairaut integrals are nearly singular.
    let n = if cfg!(debug_assertions) { 3 } else { 40 };
    for (name, i) in test_inertias() {
        let mut rng = Rng(77);
        let pmin = i.a_min_parallel();
        let pmax = i.a_max_parallel();
        for _ in 0..n {
            let off = |rng: &mut Rng| {
                10f64.powf(rng.uniform(-9.0, -3.0))
                    * if rng.uniform(0.0, 1.0) < 0.5 {
                        -1.0
                    } else {
                        1.0
                    }
            };
            let base = |rng: &mut Rng| {
                if rng.uniform(0.0, 1.0) < 0.7 {
                    pmin
                } else {
                    pmax
                }
            };
            let p = Config::new(rng.uniform(0.0, TAU), base(&mut rng) + off(&mut rng));
            let r = Config::new(
                rng.uniform(0.0, TAU),
                base(&mut rng) + off(&mut rng) + if rng.uniform(0.0, 1.0) < 0.5 { 0.0 } else { PI },
            );
            let m = minimal_geodesics(&i, p, r).unwrap();
            let s = shoot_distance(&i, p, r, 96).unwrap();
            assert!(
                (m.distance - s.length).abs() < 1e-10,
                "{name} {p:?} {r:?} {} {}",
                m.distance,
                s.length
            );
        }
    }
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    fn inertia(k: usize) -> Inertia {
        test_inertias()[k % 3].1
    }
    fn d(i: &Inertia, a: (f64, f64), b: (f64, f64)) -> f64 {
        distance(i, Config::new(a.0, a.1), Config::new(b.0, b.1)).unwrap()
    }
    const TOL: f64 = 1e-11;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(debug_assertions) { 24 } else { 400 }))]

        #[test]
        fn symmetric(k in 0usize..3, t0 in 0.0..TAU, f0 in 0.0..TAU, t1 in 0.0..TAU, f1 in 0.0..TAU) {
            let i = inertia(k);
            prop_assert!((d(&i, (t0, f0), (t1, f1)) - d(&i, (t1, f1), (t0, f0))).abs() < TOL);
        }

        #[test]
        fn triangle_inequality(k in 0usize..3, a in (0.0..TAU, 0.0..TAU), b in (0.0..TAU, 0.0..TAU), c in (0.0..TAU, 0.0..TAU)) {
            let i = inertia(k);
            prop_assert!(d(&i, a, c) <= d(&i, a, b) + d(&i, b, c) + TOL);
        }

        #[test]
        fn theta_shift_and_phi_plus_pi_and_reflections(k in 0usize..3, t0 in 0.0..TAU, f0 in 0.0..TAU, t1 in 0.0..TAU, f1 in 0.0..TAU, s in -20.0f64..20.0) {
            let i = inertia(k);
            let base = d(&i, (t0, f0), (t1, f1));
            // theta -> theta + s (theta is cyclic), phi -> phi + pi (a has period pi)
            prop_assert!((d(&i, (t0 + s, f0), (t1 + s, f1)) - base).abs() < TOL);
            prop_assert!((d(&i, (t0, f0 + PI), (t1, f1 + PI)) - base).abs() < TOL);
            // reflections theta -> -theta, phi -> -phi, phi -> pi - phi (a is even about 0, pi/2)
            prop_assert!((d(&i, (-t0, f0), (-t1, f1)) - base).abs() < TOL);
            prop_assert!((d(&i, (t0, -f0), (t1, -f1)) - base).abs() < TOL);
            prop_assert!((d(&i, (t0, PI - f0), (t1, PI - f1)) - base).abs() < TOL);
            // unwrapped inputs give the same point of the torus
            prop_assert!((d(&i, (t0 + TAU, f0 - 2.0 * TAU), (t1 - TAU, f1)) - base).abs() < TOL);
        }

        #[test]
        fn log_norm_is_distance_and_exp_log_returns(k in 0usize..3, t0 in 0.0..TAU, f0 in 0.0..TAU, t1 in 0.0..TAU, f1 in 0.0..TAU) {
            let i = inertia(k);
            let (q, r) = (Config::new(t0, f0), Config::new(t1, f1));
            let l = crate::geometry::log::log(&i, q, r).unwrap();
            let n = (i.a(f0) * l.velocity[0].powi(2) + i.jy() * l.velocity[1].powi(2)).sqrt();
            prop_assert!((n - d(&i, (t0, f0), (t1, f1))).abs() < 1e-11 * n.max(1.0));
            let e = crate::geometry::exp::exp(&i, q, l.velocity, 1.0).unwrap().end;
            prop_assert!(shortest_diff(e.theta, t1).abs() < 1e-9 && shortest_diff(e.phi, f1).abs() < 1e-9);
        }
    }
}

#[test]
fn sampled_paths_end_at_the_lift_and_have_the_reported_length() {
    for (_, i) in test_inertias() {
        let mut rng = Rng(13);
        for _ in 0..if cfg!(debug_assertions) { 4 } else { 40 } {
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let r = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let m = minimal_geodesics(&i, p, r).unwrap();
            for g in &m.geodesics {
                let path = sample_path(&i, p, g, 200).unwrap();
                let end = path[path.len() - 1];
                assert!((end.theta - p.theta - g.displacement[0]).abs() < 1e-9);
                assert!((end.phi - p.phi - g.displacement[1]).abs() < 1e-9);
                assert!(shortest_diff(end.theta, r.theta).abs() < 1e-9);
                // winding numbers describe the same lift
                let dt = shortest_diff(r.theta, p.theta) + TAU * g.winding[0] as f64;
                assert!((dt - g.displacement[0]).abs() < 1e-12);
                // polyline length approaches the geodesic length from below
                let mut len = 0.0;
                for w in path.windows(2) {
                    let pm = 0.5 * (w[0].phi + w[1].phi);
                    len += (i.a(pm) * (w[1].theta - w[0].theta).powi(2)
                        + i.jy() * (w[1].phi - w[0].phi).powi(2))
                    .sqrt();
                }
                assert!((len - g.length).abs() < 1e-3 * g.length.max(1.0));
            }
        }
    }
}

#[test]
fn nearly_flat_inertia_is_continuous_with_the_closed_form_and_never_nan() {
    let flat = Inertia::new(1.0, 0.7, 2.0, 0.7).unwrap();
    let near = Inertia::new(1.0, 0.7, 2.0, 0.7 + 1e-7).unwrap();
    assert!(!near.is_flat());
    let mut rng = Rng(21);
    for _ in 0..if cfg!(debug_assertions) { 20 } else { 200 } {
        let p = Config::new(rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0));
        let r = Config::new(rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0));
        let a = distance(&flat, p, r).unwrap();
        let b = distance(&near, p, r).unwrap();
        assert!(b.is_finite() && (a - b).abs() < 1e-6, "{a} {b}");
    }
    assert!(distance(&near, Config::new(f64::NAN, 0.0), Config::new(0.0, 0.0)).is_err());
}

/// The bound paths whose dtheta dips below its value at v = 0, where the full search's end
/// rule can skip roots, are exactly those that reach the reflected parallel psi = -psi_p
/// after their first turning point, and they are never minimal (theory.md 10.2a):
/// - the lemma, checked with the geodesic equations: the one-turn paths leaving up and down
///   with the same v both reach the reflected parallel at the same point, with the same
///   length (so a path that goes on past that point is not minimal);
/// - every sampled geodesic of such a family, over the whole range of v (including the dip),
///   is at least as long as the distance to its end, on log-uniform random inertias: the
///   search that skips their roots loses no minimal geodesic;
/// - the search still solves these families where the end rule lets it: none of the
///   minimal geodesics it returns for random pairs is one of them.
#[test]
fn bound_paths_past_the_reflected_parallel_are_never_minimal() {
    let mut rng = Rng(21);
    let mut sets: Vec<Inertia> = test_inertias().into_iter().map(|(_, i)| i).collect();
    sets.push(Inertia::new(1.0, 0.5, 0.001, 2.0).unwrap());
    let log_uniform = |r: &mut Rng| 10f64.powf(r.uniform(-3.0, 3.0));
    for _ in 0..if cfg!(debug_assertions) { 2 } else { 12 } {
        let (iz, jx) = (log_uniform(&mut rng), log_uniform(&mut rng));
        let (jy, jz) = (log_uniform(&mut rng), log_uniform(&mut rng));
        sets.push(Inertia::new(iz, jx, jy, jz).unwrap());
    }
    let per_set = if cfg!(debug_assertions) { 4 } else { 24 };
    let (mut sampled, mut dipped, mut one_turn) = (0, 0, 0);
    for i in sets {
        let b = Band::new(&i);
        for _ in 0..per_set {
            let psi_p = rng.uniform(-1.45, 1.45);
            let p = Config::new(rng.uniform(-3.0, 3.0), b.phi_star + psi_p);
            let a_p = i.a(p.phi);
            // the lemma
            let v = rng.uniform(0.01, 4.0);
            let sin2 = psi_p.sin().powi(2);
            let c = Param::bound(&b, sin2, psi_p.cos().powi(2), v);
            for up in [true, false] {
                let (d, l) = b.dtheta_length(c, b.bound(c, psi_p, -psi_p, 1, up));
                let phidot = ((1.0 - c.s / a_p) / i.jy()).sqrt();
                let v0 = [c.s.sqrt() / a_p, if up { phidot } else { -phidot }];
                let end = exp(&i, p, v0, l).unwrap().end;
                let tol = 1e-8 * l.max(1.0);
                let case = format!("{i:?} {p:?} v {v} up {up}");
                assert!(
                    (end.theta - p.theta - d).abs() <= tol,
                    "{case}: {end:?} {d}"
                );
                assert!(
                    (end.phi - b.phi_star + psi_p).abs() <= tol,
                    "{case}: {end:?}"
                );
            }
            // every geodesic of a family past the reflected parallel
            let psi_t = rng.uniform(-1.45, 1.45);
            let turns = 1 + (rng.uniform(0.0, 3.0) as u32);
            let up = if turns == 1 {
                psi_t < -psi_p
            } else {
                rng.uniform(0.0, 1.0) < 0.5
            };
            let sin2 = sin2.max(psi_t.sin().powi(2));
            let cos2 = psi_p.cos().powi(2).min(psi_t.cos().powi(2));
            let at = |v: f64| {
                let c = Param::bound(&b, sin2, cos2, v);
                b.dtheta_length(c, b.bound(c, psi_p, psi_t, turns, up))
            };
            let d0 = at(0.0).0;
            for k in 1..=16 {
                let v = 6.0 * (k as f64 / 16.0).powi(2);
                let (d, l) = at(v);
                let r = Config::new(p.theta + d, b.phi_star + psi_t);
                let dist = distance(&i, p, r).unwrap();
                // longer than the distance by more than a tie (the samples' least excess is
                // 1e-3 relative)
                assert!(
                    l > dist + TIE_TOLERANCE * dist.max(1.0),
                    "{i:?} {p:?} {r:?} turns {turns} up {up} v {v}: {l} vs {dist}"
                );
                sampled += 1;
                dipped += usize::from(d < d0);
            }
            let r = Config::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0));
            for g in minimal_geodesics(&i, p, r).unwrap().geodesics {
                if let Family::Bound { turns, up } = g.family {
                    let psi_t = psi_p + g.displacement[1];
                    let past = if up { psi_t < -psi_p } else { psi_t > -psi_p };
                    assert!(turns == 1 && !past, "{i:?} {p:?} {r:?} {g:?}");
                    one_turn += 1;
                }
            }
        }
    }
    // (release: 129 minimal geodesics over 408 pairs)
    assert!(
        one_turn >= if cfg!(debug_assertions) { 1 } else { 40 },
        "{one_turn}"
    );
    // the dip (roots the end rule skips) is sampled too
    assert!(dipped * 5 > sampled, "{dipped} of {sampled}");
}
