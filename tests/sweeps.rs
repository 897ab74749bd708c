//! Sweep metrics against closed forms, and the augmented-PD basin map against the stable
//! manifolds of its saddles.

use std::f64::consts::{PI, TAU};
use std::sync::atomic::{AtomicBool, AtomicU64};

use gimbald::analysis::EquilibriumKind;
use gimbald::http::wire::sweep::SweepSpec;
use gimbald::sweep::{RunRecord, Status, run_parallel};
use serde_json::json;

fn run(spec: serde_json::Value) -> Vec<RunRecord> {
    let spec: SweepSpec = serde_json::from_value(spec).unwrap();
    let plan = spec.plan().unwrap();
    run_parallel(
        &plan,
        0..plan.runs,
        0,
        &AtomicBool::new(false),
        &AtomicU64::new(0),
    )
    .unwrap()
}

/// Bisection for a root of `f` in [a, b] (f(a), f(b) of opposite signs), to 1e-14 s.
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    assert!(fa * f(b) <= 0.0, "no sign change on [{a}, {b}]");
    while b - a > 1e-14 {
        let m = 0.5 * (a + b);
        if (f(m) > 0.0) == (fa > 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// Computed torque makes the error obey e'' + kd e' + kp e = 0 per axis. From rest with e(0)
/// = e0 (underdamped, zeta = kd / (2 sqrt kp)): e(t) = e0 exp(-zeta w t) (cos(wd t) + zeta w /
/// wd sin(wd t)); the overshoot is exp(-pi zeta / sqrt(1 - zeta^2)); the rise and settling
/// times are where |e| / |e0| crosses 0.9, 0.1 and (last) the 2% band, found here by
/// bisection on the closed form.
#[test]
fn computed_torque_step_metrics_match_the_second_order_closed_form() {
    for (kp, kd) in [(4.0_f64, 2.0_f64), (9.0, 1.5), (1.0, 1.2)] {
        let theta_r = 1.0;
        let rows = run(json!({
            "base": {
                "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                "integrator": {"method": "rk4", "dt": 0.001},
                "controller": {"type": "computed_torque", "kp": [kp, kp], "kd": [kd, kd]},
                "reference": {"type": "setpoint", "theta": theta_r, "phi": 0.3},
                "initial": {"phi": 0.3}
            },
            "axes": [{"path": "initial.theta", "values": [0.0]}],
            "duration": 20.0
        }));
        let m = &rows[0].metrics;
        assert_eq!(rows[0].status, Status::Ok);
        let w = kp.sqrt();
        let zeta = kd / (2.0 * w);
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let ratio =
            |t: f64| (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
        // First zero of e: tan(wd t) = -wd / (zeta w).
        let t_zero = (PI - (wd / (zeta * w)).atan()) / wd;
        let t90 = bisect(|t| ratio(t) - 0.9, 0.0, t_zero);
        let t10 = bisect(|t| ratio(t) - 0.1, 0.0, t_zero);
        // The last crossing of the band: scan back from where the envelope is inside it.
        let envelope = (1.0 + (zeta * w / wd).powi(2)).sqrt();
        let mut t = (envelope / 0.02).ln() / (zeta * w);
        while ratio(t).abs() < 0.02 {
            t -= 1e-4;
        }
        let settle = bisect(|s| ratio(s).abs() - 0.02, t, t + 1e-4);
        let overshoot = (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
        // RK4 at dt 1e-3 is exact to ~1e-11 here; the crossings are interpolated linearly
        // between samples (error <= |e''| dt^2 / 8 / |e'|, about 1e-6 s at most for these gains) and
        // the peak is the largest sample (relative error <= (wd dt)^2 / 8 < 2e-6).
        let rise = m.rise_time[0].unwrap();
        assert!(
            (rise - (t10 - t90)).abs() < 2e-6,
            "kp {kp}: rise {rise} vs {}",
            t10 - t90
        );
        let st = m.settling_time.unwrap();
        assert!(
            (st - settle).abs() < 2e-6,
            "kp {kp}: settling {st} vs {settle}"
        );
        let os = m.overshoot[0].unwrap();
        assert!(
            (os - overshoot).abs() < 2e-6 * overshoot.max(1.0),
            "kp {kp}: overshoot {os} vs {overshoot}"
        );
        // phi starts on its reference and stays there.
        assert_eq!(m.overshoot[1], None);
        // The final state is the closed form's: theta = theta_r + e0 ratio(T), e0 = -theta_r.
        let want = theta_r - theta_r * ratio(20.0);
        assert!(
            (m.final_state[0] - want).abs() < 1e-9,
            "kp {kp}: {} vs {want}",
            m.final_state[0]
        );
        assert!((m.final_state[1] - 0.3).abs() < 1e-12);
    }
}

/// Augmented PD with a setpoint at the origin: V = k (2 - cos theta - cos phi) has its minimum
/// at (0, 0), saddles at (pi, 0) and (0, pi) and its maximum at (pi, pi). At rest, the
/// line theta = pi is invariant (the theta torque -k sin(theta) vanishes, so theta_dot stays
/// 0) and on it phi settles at 0: it is the rest-plane trace of the stable manifold of the
/// saddle (pi, 0). The line phi = pi is the same for the saddle (0, pi): there the centrifugal
/// term a'(phi) theta_dot^2 / 2 vanishes too (a'(pi) = -D sin 2 pi = 0). Every other state at
/// rest goes to the minimum. So on a 64 x 64 grid of initial angles, every cell must be
/// assigned to the minimum except cells within one cell of those lines, and the cells on them
/// to their saddle (or, at their crossing, the maximum). The check that the lines are the
/// manifolds is by simulation too: runs started on them end at the saddle.
#[test]
fn augmented_pd_basin_map_assigns_every_cell_off_the_saddles_stable_manifolds_to_the_minimum() {
    let n = 64usize;
    let rows = run(json!({
        "base": {
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.01},
            "controller": {"type": "augmented_pd", "k": 4, "kd": [4, 4]},
            "reference": {"type": "setpoint", "theta": 0, "phi": 0}
        },
        "axes": [
            {"path": "initial.theta", "linspace": {"start": 0, "stop": TAU, "num": n, "endpoint": false}},
            {"path": "initial.phi", "linspace": {"start": 0, "stop": TAU, "num": n, "endpoint": false}}
        ],
        "duration": 30.0
    }));
    assert_eq!(rows.len(), n * n);
    let cell = TAU / n as f64;
    let near = |x: f64| gimbald::torus::shortest_diff(x, PI).abs() <= cell * (1.0 + 1e-9);
    let mut off = 0;
    for r in &rows {
        assert_eq!(r.status, Status::Ok, "run {}", r.run);
        let (theta0, phi0) = (r.axes[0], r.axes[1]);
        let e = r
            .equilibrium
            .unwrap_or_else(|| panic!("run {} reached none: {:?}", r.run, r.metrics));
        if e.kind == EquilibriumKind::Stable {
            continue;
        }
        off += 1;
        assert!(
            near(theta0) || near(phi0),
            "run {} from ({theta0}, {phi0}) reached {e:?}, far from both manifolds",
            r.run
        );
        // On a line exactly: its saddle (or the maximum where they cross).
        let on = |x: f64| x == PI;
        let want = match (on(theta0), on(phi0)) {
            (true, true) => EquilibriumKind::Unstable,
            (true, false) | (false, true) => EquilibriumKind::Saddle,
            (false, false) => continue,
        };
        assert_eq!(e.kind, want, "run {} from ({theta0}, {phi0})", r.run);
    }
    // Almost every cell goes to the minimum: at most the three grid lines around each manifold.
    assert!(off <= 6 * n, "{off} of {} cells elsewhere", n * n);
    // The two lines themselves (the grid holds pi exactly) do not.
    assert!(off >= 2 * n - 1, "only {off} cells on the manifolds");
}
