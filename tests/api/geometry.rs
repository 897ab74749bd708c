//! Exact geometry over HTTP, checked against closed forms and independent integrations.

use std::f64::consts::{PI, TAU};

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{TestApp, assert_problem, f, fig10_inertia as fig10};

#[tokio::test]
async fn distance_closed_forms_and_figure_9() {
    let app = TestApp::spawn().await;
    // Flat (jz = jx): dist^2 = a wrap(dtheta)^2 + jy wrap(dphi)^2, across the seam too.
    let flat = json!({"iz": 1.5, "jx": 0.5, "jy": 3.0, "jz": 0.5});
    for (from, to) in [
        ((0.0, 0.0), (0.0, PI)),
        ((6.2, 0.1), (0.05, 6.0)),
        ((-3.0, 2.0), (3.0, -2.5)),
    ] {
        let (s, v) = app.distance(&json!({"inertia": flat, "from": {"theta": from.0, "phi": from.1}, "to": {"theta": to.0, "phi": to.1}})).await.parts();
        assert_eq!(s, StatusCode::OK, "{v}");
        let w = |x: f64| gimbald::torus::wrap_pi(x);
        let exact = (2.0 * w(to.0 - from.0).powi(2) + 3.0 * w(to.1 - from.1).powi(2)).sqrt();
        assert!((f(&v["distance"]) - exact).abs() < 1e-13, "{v} vs {exact}");
    }
    // Figure 9: dist((0,0),(0,pi)) = pi sqrt(jy), reached by two meridians (up and down): (0, pi)
    // lies on the antipodal parallel, so it is a cut point.
    let (_, v) = app.distance(&json!({"inertia": fig10(), "from": {"theta": 0, "phi": 0}, "to": {"theta": 0, "phi": PI}, "path_points": 50})).await.parts();
    assert!((f(&v["distance"]) - PI * 2.0).abs() < 1e-12, "{v}");
    assert_eq!(v["on_cut_locus"], true);
    let gs = v["geodesics"].as_array().unwrap();
    assert_eq!(gs.len(), 2);
    for g in gs {
        // Unit speed in the metric: a(0) td^2 + jy pd^2 = 1 with td = 0, so pd = +-1/2.
        assert!(f(&g["initial_velocity"]["theta_dot"]).abs() < 1e-12);
        assert!((f(&g["initial_velocity"]["phi_dot"]).abs() - 0.5).abs() < 1e-12);
        let path = g["path"].as_array().unwrap();
        assert_eq!(path.len(), 50);
        assert!((f(&path[49]["phi"]).abs() - PI).abs() < 1e-9);
    }
}

#[tokio::test]
async fn log_exp_round_trip_and_curvature() {
    let app = TestApp::spawn().await;
    let inertia = json!({"iz": 0.3, "jx": 0.2, "jy": 1.5, "jz": 5.0});
    let (from, to) = (
        json!({"theta": 0.3, "phi": 0.2}),
        json!({"theta": 2.5, "phi": -1.1}),
    );
    let (s, l) = app
        .log(&json!({"inertia": inertia, "from": from, "to": to}))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{l}");
    let (td, pd) = (f(&l["velocity"]["theta_dot"]), f(&l["velocity"]["phi_dot"]));
    let a = 0.5 + 4.8 * 0.2_f64.cos().powi(2);
    assert!(
        ((a * td * td + 1.5 * pd * pd).sqrt() - f(&l["distance"])).abs() < 1e-10,
        "|log|_g = dist"
    );
    let (s, e) = app.geodesic(&json!({"inertia": inertia, "from": from, "velocity": l["velocity"], "duration": 1.0, "path_points": 10})).await.parts();
    assert_eq!(s, StatusCode::OK, "{e}");
    let d = |x: f64, y: f64| gimbald::torus::shortest_diff(x, y).abs();
    assert!(
        d(f(&e["end"]["theta"]), 2.5) < 1e-9 && d(f(&e["end"]["phi"]), -1.1) < 1e-9,
        "{e}"
    );
    // Energy of the geodesic = dist^2 / 2 (duration 1).
    assert!((f(&e["energy"]) - 0.5 * f(&l["distance"]).powi(2)).abs() < 1e-9);
    // Curvature: K = (1 - a_min a_max / a^2) / jy.
    let (s, k) = app
        .curvature(&json!({"inertia": fig10(), "phi": 0.4}))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK);
    let a = 3.0 + 0.4_f64.cos().powi(2);
    assert!((f(&k["gaussian_curvature"]) - (1.0 - 12.0 / (a * a)) / 4.0).abs() < 1e-14);
    let da = -(0.8_f64).sin();
    assert!((f(&k["christoffel"]["theta_theta_phi"]) - da / (2.0 * a)).abs() < 1e-15);
}

#[tokio::test]
async fn transport_around_a_parallel_matches_direct_integration() {
    let app = TestApp::spawn().await;
    let phi0: f64 = 0.7;
    let (s, v) = app
        .transport(&json!({
            "inertia": fig10(),
            "path": [{"theta": 0, "phi": phi0}, {"theta": TAU, "phi": phi0}],
            "vector": {"theta_dot": 0, "phi_dot": 1}
        }))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{v}");
    // Independent: RK4 on (20) along sigma(tau) = (tau, phi0): dv^th = -G1 v^ph, dv^ph = -G2 v^th,
    // G1 = a'/(2a), G2 = -a'/(2 jy).
    let a = 3.0 + phi0.cos().powi(2);
    let da = -(2.0 * phi0).sin();
    let (g1, g2) = (da / (2.0 * a), -da / 8.0);
    let rhs = |v: [f64; 2]| [-g1 * v[1], -g2 * v[0]];
    let mut x = [0.0, 1.0];
    let n = 20_000;
    let h = TAU / n as f64;
    for _ in 0..n {
        let k1 = rhs(x);
        let k2 = rhs([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]]);
        let k3 = rhs([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]]);
        let k4 = rhs([x[0] + h * k3[0], x[1] + h * k3[1]]);
        for i in 0..2 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
    assert!(
        (f(&v["vector"]["theta_dot"]) - x[0]).abs() < 1e-10,
        "{v} vs {x:?}"
    );
    assert!((f(&v["vector"]["phi_dot"]) - x[1]).abs() < 1e-10);
    // The holonomy angle is the rotation in the orthonormal frame (e_th/sqrt(a), e_ph/2).
    let ang = |v: [f64; 2]| (2.0 * v[1]).atan2(a.sqrt() * v[0]);
    let rot = gimbald::torus::wrap_pi(ang(x) - ang([0.0, 1.0]));
    let hol = f(&v["holonomy_angle"]);
    assert!(
        gimbald::torus::shortest_diff(hol, rot).abs() < 1e-9,
        "holonomy {hol} vs {rot}"
    );
    // Norm preserved: g(v, v) = jy at the start.
    let g = a * x[0] * x[0] + 4.0 * x[1] * x[1];
    assert!((g - 4.0).abs() < 1e-10);
    // Along the minimal geodesic between two points.
    let (s, v) = app
        .transport(&json!({
            "inertia": fig10(), "path": [{"theta": 0, "phi": 0}, {"theta": 1, "phi": 0.5}],
            "vector": {"theta_dot": 0.3, "phi_dot": -0.2}, "along": "geodesic"
        }))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{v}");
    let (td, pd) = (f(&v["vector"]["theta_dot"]), f(&v["vector"]["phi_dot"]));
    let a1 = 3.0 + 0.5_f64.cos().powi(2);
    assert!(((a1 * td * td + 4.0 * pd * pd) - (4.0 * 0.09 + 4.0 * 0.04)).abs() < 1e-10);
    assert!(v.get("holonomy_angle").is_none());
}

#[tokio::test]
async fn cut_locus_and_injectivity_radius() {
    let app = TestApp::spawn().await;
    let (s, c) = app.cut_locus(&json!({"inertia": fig10(), "point": {"theta": 0.4, "phi": 0.3}, "points_per_branch": 32}),
    )
    .await.parts();
    assert_eq!(s, StatusCode::OK, "{c}");
    let kinds: Vec<&str> = c["branches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["kind"].as_str().unwrap())
        .collect();
    assert!(
        kinds.contains(&"antipodal_meridian") && kinds.contains(&"antipodal_parallel"),
        "{kinds:?}"
    );
    let mut shortest_to_a_sample = f64::INFINITY;
    for b in c["branches"].as_array().unwrap() {
        for p in b["points"].as_array().unwrap() {
            let l: Vec<f64> = p["lengths"].as_array().unwrap().iter().map(f).collect();
            assert!(l.len() >= 2);
            shortest_to_a_sample = shortest_to_a_sample.min(l[0]);
            assert!(l.iter().all(|x| (x - l[0]).abs() <= 1e-9 * l[0]), "{l:?}");
            let d = p["directions"].as_array().unwrap();
            assert!(d.len() >= 2);
            if b["kind"] == "antipodal_meridian" {
                assert!(gimbald::torus::shortest_diff(f(&p["theta"]), 0.4 + PI).abs() < 1e-12);
            }
            if b["kind"] == "antipodal_parallel" {
                assert!(gimbald::torus::shortest_diff(f(&p["phi"]), 0.3 + PI).abs() < 1e-12);
            }
        }
    }
    // Injectivity radius of the article's inertia: the a_min parallel (a = 3) is the shortest
    // closed geodesic (2 pi sqrt 3 < 2 pi sqrt jy = 4 pi), and i = l / 2 = pi sqrt 3; the
    // article's estimate pi sqrt(jy) = 2 pi is too large here.
    let (s, r) = app
        .injectivity_radius(&json!({"inertia": fig10()}))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{r}");
    assert!(
        (f(&r["injectivity_radius"]) - PI * 3f64.sqrt()).abs() < 1e-9,
        "{r}"
    );
    assert!((f(&r["shortest_closed_geodesic_length"]) - TAU * 3f64.sqrt()).abs() < 1e-12);
    assert!((f(&r["article_estimate"]) - TAU).abs() < 1e-12);
    // dist(p, C(p)) lies between the injectivity radius (its infimum over p) and the distance to
    // any sampled cut point, and the distance endpoint agrees at the reported closest point.
    let d = f(&c["distance_to_cut_locus"]);
    assert!(
        d >= PI * 3f64.sqrt() - 1e-9,
        "{d} below the injectivity radius"
    );
    assert!(
        d <= shortest_to_a_sample * (1.0 + 1e-9),
        "{d} beyond a sampled cut point at {shortest_to_a_sample}"
    );
    let (s, v) = app
        .distance(&json!({"inertia": fig10(), "from": {"theta": 0.4, "phi": 0.3}, "to": c["closest_point"]}))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{v}");
    assert!((f(&v["distance"]) - d).abs() < 1e-9 * d, "{v} vs {d}");
    // Flat: pi min(sqrt(a), sqrt(jy)).
    let (_, r) = app
        .injectivity_radius(&json!({"inertia": {"iz": 1, "jx": 1, "jy": 9, "jz": 1}}))
        .await
        .parts();
    assert!(
        (f(&r["injectivity_radius"]) - PI * 2f64.sqrt()).abs() < 1e-9,
        "{r}"
    );
}

#[tokio::test]
async fn geometry_requests_are_validated() {
    let app = TestApp::spawn().await;
    let p = json!({"theta": 0, "phi": 0});
    let (params, body) = ("invalid-parameters", "invalid-body");
    for (endpoint, req, slug) in [
        (
            "cut-locus",
            json!({"inertia": fig10(), "point": p, "points_per_branch": 100000}),
            params,
        ),
        (
            "distance",
            json!({"inertia": fig10(), "from": p, "to": p, "path_points": 1}),
            params,
        ),
        (
            "distance",
            json!({"inertia": fig10(), "from": p, "to": {"theta": 1e300, "phi": 0}}),
            params,
        ),
        (
            "distance",
            json!({"inertia": {"iz": -2, "jx": 1, "jy": 4, "jz": 2}, "from": p, "to": p}),
            params,
        ),
        (
            "parallel-transport",
            json!({"inertia": fig10(), "path": [p], "vector": {"theta_dot": 1, "phi_dot": 0}}),
            params,
        ),
        (
            "parallel-transport",
            json!({"inertia": fig10(), "path": [p, p, p], "vector": {"theta_dot": 1, "phi_dot": 0}, "along": "geodesic"}),
            params,
        ),
        (
            "geodesic",
            json!({"inertia": fig10(), "from": p, "velocity": {"theta_dot": 1, "phi_dot": 0}, "duration": 1e9}),
            params,
        ),
        (
            "geodesic",
            json!({"inertia": fig10(), "from": p, "velocity": {"theta_dot": 1, "phi_dot": 0}, "duration": -1}),
            params,
        ),
        ("log", json!({"inertia": fig10(), "from": p}), body),
    ] {
        let r = match endpoint {
            "cut-locus" => app.cut_locus(&req).await,
            "distance" => app.distance(&req).await,
            "parallel-transport" => app.transport(&req).await,
            "geodesic" => app.geodesic(&req).await,
            "log" => app.log(&req).await,
            _ => unreachable!(),
        };
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{endpoint} {req}: {}",
            r.text
        );
        assert_problem(&r, StatusCode::UNPROCESSABLE_ENTITY, slug);
    }
}

/// Regression: a displacement whose square underflows (1e-168 rad) still has a unit direction
/// (it came back as `null` components), and a geodesic followed for 2e-16 s lands where the
/// first-order Taylor step says (the integrator's step size used to underflow).
#[tokio::test]
async fn tiny_displacements_and_durations_have_finite_answers() {
    let app = TestApp::spawn().await;
    let flat = json!({"iz": 0.01, "jx": 0.01, "jy": 0.01, "jz": 0.01});
    let (s, v) = app
        .distance(&json!({"inertia": flat, "from": {"theta": 0.0, "phi": 0.0},
                          "to": {"theta": 1e-168, "phi": 0.0}}))
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{v}");
    // Unit speed in the metric a = iz + jz = 0.02 along theta: theta_dot = 1/sqrt(0.02).
    let g = &v["geodesics"][0];
    assert!(
        (f(&g["initial_velocity"]["theta_dot"]) - 1.0 / 0.02f64.sqrt()).abs() < 1e-12,
        "{v}"
    );
    assert_eq!(f(&g["initial_velocity"]["phi_dot"]), 0.0);

    let (t, w) = (2.220446049250313e-16, [-43.57770648069054, 0.25]);
    let (s, v) = app
        .geodesic(
            &json!({"inertia": fig10(), "from": {"theta": -2.9, "phi": 0.4},
                          "velocity": {"theta_dot": w[0], "phi_dot": w[1]}, "duration": t}),
        )
        .await
        .parts();
    assert_eq!(s, StatusCode::OK, "{v}");
    // Over 2e-16 s the second-order term is ~1e-29 rad: the end is q + v t to rounding.
    assert!(
        (f(&v["end"]["theta"]) - (-2.9 + w[0] * t)).abs() < 1e-15,
        "{v}"
    );
    assert!(
        (f(&v["end"]["phi"]) - (0.4 + w[1] * t)).abs() < 1e-15,
        "{v}"
    );
    assert!(
        (f(&v["end_velocity"]["theta_dot"]) - w[0]).abs() < 1e-9,
        "{v}"
    );
}
