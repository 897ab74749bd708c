//! Closed-loop physics through the library's `Simulation` (the code path sessions use), each
//! checked against a closed form or an independent integration written here. Controllers,
//! references and plants are built with the core constructors.

use std::f64::consts::PI;
use std::sync::Arc;

use gimbald::control::{
    ComputedTorque, ConstantTorque, Controller, GeometricPd, GeometricPdFlat, NoControl, Pid,
    Pointing,
};
use gimbald::model::{Inertia, State, line_of_sight};
use gimbald::plant::{BandLimitedNoise, Disturbance, Friction, Plant, Sensor, TorqueLimit};
use gimbald::reference::{Direction, Reference, Setpoint, Sinusoid, Waypoint, Waypoints};
use gimbald::sim::{ControlLoop, Dopri5, Method, Sample, Simulation};

fn closed(
    inertia: Inertia,
    method: Method,
    controller: Arc<dyn Controller>,
    reference: Option<Reference>,
    plant: Plant,
    rate: Option<f64>,
    s0: State,
) -> Simulation {
    let control = ControlLoop {
        controller,
        reference: reference.map(Arc::new),
        control_rate_hz: rate,
    };
    Simulation::with_control(inertia, method, control, plant, 0.0, s0).unwrap()
}

fn pid(kp: [f64; 2], ki: [f64; 2], kd: [f64; 2]) -> Pid {
    Pid::new(kp, ki, kd).unwrap()
}

fn setpoint(theta: f64, phi: f64) -> Option<Reference> {
    Some(Reference::Setpoint(Setpoint::new(theta, phi).unwrap()))
}

fn run(sim: &mut Simulation, n: usize) -> Vec<Sample> {
    (0..n).map(|_| sim.step().unwrap()).collect()
}

fn wrap(x: f64) -> f64 {
    gimbald::torus::wrap_pi(x)
}

#[test]
fn pd_to_setpoint_matches_an_independent_integration() {
    // The reference case: pid with ki = 0, kp = kd = 4, from rest at (0, 0) to (1, 0.5), Figure 10
    // inertia, RK4 dt = 1e-3 for 10 s, against the PD law written out here and integrated with
    // Dormand-Prince at 1e-12.
    let i = Inertia::figure10();
    let pid = pid([4.0, 4.0], [0.0, 0.0], [4.0, 4.0]);
    let mut sim = closed(
        i,
        Method::Rk4 { dt: 1e-3 },
        Arc::new(pid),
        setpoint(1.0, 0.5),
        Plant::default(),
        None,
        State::default(),
    );
    let end = run(&mut sim, 10_000).pop().unwrap().state;

    let (a_cap, d, jy) = (i.cap_a(), i.cap_d(), i.jy());
    let mut f = |_t: f64, x: &[f64; 4]| {
        let u = [
            -4.0 * wrap(x[0] - 1.0) - 4.0 * x[2],
            -4.0 * wrap(x[1] - 0.5) - 4.0 * x[3],
        ];
        let a = a_cap + d * x[1].cos().powi(2);
        let da = -d * (2.0 * x[1]).sin();
        [
            x[2],
            x[3],
            (u[0] - da * x[2] * x[3]) / a,
            (u[1] + 0.5 * da * x[2] * x[2]) / jy,
        ]
    };
    let mut dp = Dopri5::new(0.0, [0.0; 4], 1e-12, 1e-14);
    let x = dp.advance_to(&mut f, 10.0, 10_000_000).unwrap();
    for (k, (a, b)) in end.to_array().iter().zip(x).enumerate() {
        assert!((a - b).abs() < 1e-9, "component {k}: {a} vs {b}");
    }
    assert!(
        (end.theta - 1.0).abs() < 0.05,
        "converging to the setpoint: {end:?}"
    );
}

#[test]
fn computed_torque_error_obeys_the_linear_error_system() {
    // e'' + kd e' + kp e = 0 per axis; kp = 4, kd = 4 is critically damped (double root -2):
    // e(t) = (e0 + (e0' + 2 e0) t) exp(-2 t).
    let i = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
    let r = Reference::Sinusoid(Sinusoid::new([0.0; 2], [0.5, 0.3], [0.2, 0.1], [0.0; 2]).unwrap());
    let ct = Arc::new(ComputedTorque::new([4.0, 4.0], [4.0, 4.0]).unwrap());
    let m = Method::Dopri5 {
        dt: 0.01,
        rtol: 1e-12,
        atol: 1e-14,
    };
    let s0 = State::new(0.3, -0.2, 0.0, 0.0);
    let mut sim = closed(i, m, ct, Some(r), Plant::default(), None, s0);
    let e0 = [0.3, -0.2];
    let ed0 = [-2.0 * PI * 0.2 * 0.5, -2.0 * PI * 0.1 * 0.3];
    let mut worst = 0.0_f64;
    for smp in run(&mut sim, 1000) {
        let t = smp.t;
        let rq = [
            0.5 * (2.0 * PI * 0.2 * t).sin(),
            0.3 * (2.0 * PI * 0.1 * t).sin(),
        ];
        let q = [smp.state.theta, smp.state.phi];
        for k in 0..2 {
            let exact = (e0[k] + (ed0[k] + 2.0 * e0[k]) * t) * (-2.0 * t).exp();
            worst = worst.max((wrap(q[k] - rq[k]) - exact).abs());
        }
    }
    assert!(
        worst < 1e-7,
        "max deviation from the analytic error {worst:e}"
    );
}

#[test]
fn flat_geometric_pd_error_obeys_its_error_system() {
    // e'' + alpha e' + beta e = 0 with beta = 4, alpha = 5: roots -1 and -4.
    let i = Inertia::new(1.0, 0.5, 2.0, 0.5).unwrap();
    // A flat inertia: the closed-form geometric PD.
    assert!(i.is_flat());
    let g = Arc::new(GeometricPdFlat::new(4.0, 5.0).unwrap());
    let r = setpoint(3.0, -2.5);
    let m = Method::Dopri5 {
        dt: 0.01,
        rtol: 1e-12,
        atol: 1e-14,
    };
    // Start across the seam from the setpoint in theta: the minimal displacement wraps.
    let s0 = State::new(-3.0, 2.9, 0.1, 0.0);
    let mut sim = closed(i, m, g, r, Plant::default(), None, s0);
    let e0 = [wrap(-3.0 - 3.0), wrap(2.9 + 2.5)];
    let ed0 = [0.1, 0.0];
    let mut worst = 0.0_f64;
    for smp in run(&mut sim, 1000) {
        let t = smp.t;
        for k in 0..2 {
            let c2 = -(ed0[k] + e0[k]) / 3.0;
            let c1 = e0[k] - c2;
            let exact = c1 * (-t).exp() + c2 * (-4.0 * t).exp();
            let q = [smp.state.theta, smp.state.phi][k];
            worst = worst.max((wrap(q - [3.0, -2.5][k]) - exact).abs());
        }
    }
    assert!(worst < 1e-7, "max deviation {worst:e}");
}

#[test]
fn pointing_brings_the_los_to_the_target_from_random_rest_states() {
    let i = Inertia::figure10();
    let (alpha, psi) = (0.7, 0.4);
    let target = line_of_sight(alpha, psi);
    let mut rng = gimbald::plant::Xoshiro256StarStar::seed_from_u64(42);
    for _ in 0..20 {
        let th = rng.next_f64() * 2.0 * PI;
        let ph = rng.next_f64() * 2.0 * PI;
        let p = Arc::new(Pointing::new(4.0, [3.0, 3.0]).unwrap());
        let r = Reference::Direction(Direction::new(alpha, psi).unwrap());
        let m = Method::Dopri5 {
            dt: 1.0,
            rtol: 1e-10,
            atol: 1e-12,
        };
        let mut sim = closed(
            i,
            m,
            p,
            Some(r),
            Plant::default(),
            None,
            State::new(th, ph, 0.0, 0.0),
        );
        let end = run(&mut sim, 80).pop().unwrap();
        let reported = sim.control_report().unwrap().pointing_error.unwrap();
        let los = line_of_sight(end.state.theta, end.state.phi);
        let c = (los[0] * target[0] + los[1] * target[1] + los[2] * target[2]).clamp(-1.0, 1.0);
        let err = (1.0 - c).max(0.0).sqrt() * 2f64.sqrt(); // ~ angle for small angles

        assert!(
            reported < 1e-6,
            "from ({th}, {ph}): pointing error {reported}"
        );
        assert!(err < 1e-5);
    }
}

#[test]
fn saturation_is_never_exceeded() {
    let i = Inertia::figure10();
    let pid = pid([20.0, 20.0], [0.0; 2], [5.0, 5.0]);
    let plant = Plant {
        torque_limit: Some(TorqueLimit::new([0.5, 0.3]).unwrap()),
        ..Default::default()
    };
    let mut sim = closed(
        i,
        Method::Rk4 { dt: 1e-3 },
        Arc::new(pid),
        setpoint(2.0, -1.0),
        plant,
        None,
        State::default(),
    );
    let samples = run(&mut sim, 20_000);
    let mut hit = false;
    for s in &samples {
        assert!(
            s.torque[0].abs() <= 0.5 && s.torque[1].abs() <= 0.3,
            "{:?}",
            s.torque
        );
        hit |= s.torque[0].abs() == 0.5;
    }
    assert!(
        hit,
        "the limit was never reached: the test would not test anything"
    );
}

#[test]
fn stiction_holds_below_breakaway_and_releases_above() {
    let i = Inertia::figure10();
    let friction = Friction::new([0.0; 2], [0.5, 0.5], [1.0, 1.0]).unwrap();
    let plant = Plant {
        friction: Some(friction),
        ..Default::default()
    };
    let s0 = State::new(0.2, 0.3, 0.0, 0.0);
    let below = Arc::new(ConstantTorque::new([0.9, -0.9]).unwrap());
    let mut sim = closed(
        i,
        Method::Rk4 { dt: 1e-3 },
        below,
        None,
        plant.clone(),
        None,
        s0,
    );
    for s in run(&mut sim, 2000) {
        assert_eq!(s.state, s0, "moved under a torque below breakaway");
    }
    // Above breakaway on theta only: theta accelerates at (u - coulomb) / a(phi). phi stays stuck
    // (its drive torque a'/2 thetadot^2 stays far below breakaway), so a is constant, the Coriolis
    // term a' thetadot phidot vanishes, and thetadot(t) = (1.2 - 0.5) t / a(0.3): constant
    // acceleration, which RK4 integrates exactly (rounding only).
    let above = Arc::new(ConstantTorque::new([1.2, 0.0]).unwrap());
    let mut sim = closed(i, Method::Rk4 { dt: 1e-3 }, above, None, plant, None, s0);
    let end = run(&mut sim, 1000).pop().unwrap();
    assert_eq!(end.state.phi, 0.3);
    let expected = 0.7 / i.a(0.3);
    assert!(
        (end.state.theta_dot - expected).abs() < 1e-12 * expected,
        "{} vs {expected}",
        end.state.theta_dot
    );
}

#[test]
fn same_seed_replays_bit_for_bit_and_another_seed_differs() {
    let i = Inertia::figure10();
    let pid = pid([4.0, 4.0], [0.5, 0.5], [3.0, 3.0])
        .with_integral_limit([0.1, 0.1])
        .unwrap();
    // The sensor and the noise draw from independent streams derived from one seed, as a
    // session derives them (so these are the trajectories a session with that seed runs).
    let plant = |seed: u64| Plant {
        sensor: Some(Sensor::new(1e-3, 1e-2, Some(4096), seed ^ 0x5e05_0000_0000_0001).unwrap()),
        disturbance: Disturbance::BandLimitedNoise(
            BandLimitedNoise::new([0.05, 0.05], 5.0, seed ^ 0xd157_0000_0000_0002).unwrap(),
        ),
        ..Default::default()
    };
    let go = |seed| {
        let mut sim = closed(
            i,
            Method::Rk4 { dt: 1e-3 },
            Arc::new(pid.clone()),
            setpoint(1.0, 0.5),
            plant(seed),
            Some(100.0),
            State::default(),
        );
        run(&mut sim, 10_000)
            .iter()
            .map(|s| s.state.to_array())
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (go(7), go(7), go(8));
    assert_eq!(a, b);
    assert_ne!(a, c);
    // Sanity: the noisy loop still reaches the setpoint neighbourhood.
    let last = a.last().unwrap();
    assert!(
        (last[0] - 1.0).abs() < 0.05 && (last[1] - 0.5).abs() < 0.05,
        "{last:?}"
    );
}

#[test]
fn unwrapped_pid_goes_the_long_way_and_wrapped_crosses_the_seam() {
    let i = Inertia::figure10();
    let s0 = State::new(PI - 0.1, 0.0, 0.0, 0.0);
    let go = |unwrapped| {
        let pid = pid([4.0, 4.0], [0.0; 2], [4.0, 4.0]).with_unwrapped(unwrapped);
        let mut sim = closed(
            i,
            Method::Rk4 { dt: 1e-3 },
            Arc::new(pid),
            setpoint(-PI + 0.1, 0.0),
            Plant::default(),
            None,
            s0,
        );
        run(&mut sim, 30_000)
            .iter()
            .map(|s| s.state.theta)
            .collect::<Vec<_>>()
    };
    let long = go(true);
    let short = go(false);
    // Unwrapped: theta (unwrapped) passes through 0 on its way from pi - 0.1 down to -pi + 0.1.
    assert!(
        long.iter().any(|t| t.abs() < 1e-2),
        "unwrapped PID never passed theta = 0"
    );
    assert!((long.last().unwrap() - (-PI + 0.1)).abs() < 1e-3);
    // Wrapped: theta rises across the seam at pi to pi + 0.1 (= -pi + 0.1) and never nears 0.
    assert!(
        short.iter().all(|t| *t > PI - 0.2),
        "wrapped PID went the long way"
    );
    assert!(
        short.iter().any(|t| *t > PI),
        "wrapped PID did not cross the seam"
    );
    assert!((short.last().unwrap() - (PI + 0.1)).abs() < 1e-3);
}

#[test]
fn sampled_control_without_rate_for_a_sensor_is_refused() {
    let i = Inertia::figure10();
    let control = ControlLoop {
        controller: Arc::new(NoControl),
        reference: None,
        control_rate_hz: None,
    };
    let plant = Plant {
        sensor: Some(Sensor::new(0.0, 0.0, None, 1).unwrap()),
        ..Default::default()
    };
    assert!(
        Simulation::with_control(
            i,
            Method::Rk4 { dt: 1e-3 },
            control,
            plant,
            0.0,
            State::default()
        )
        .is_err()
    );
}

#[test]
fn geometric_pd_waypoints_follow_the_minimal_geodesics() {
    // Figure 17: setpoint-to-setpoint maneuvers with the non-flat geometric PD, critically
    // damped (alpha = 2 sqrt(beta)). Started at rest, q moves along the minimal geodesic to each
    // setpoint (the closed loop leaves that geodesic invariant), up to integration error.
    use gimbald::geometry::minimal::{minimal_geodesics, sample_path};
    use gimbald::torus::Config;
    let i = Inertia::figure10();
    let pts = [(1.5, 1.0), (3.5, -0.5)];
    let hold = 8.0;
    let r = Reference::Waypoints(
        Waypoints::new(
            pts.iter()
                .map(|&(theta, phi)| Waypoint {
                    q: [theta, phi],
                    hold,
                })
                .collect(),
        )
        .unwrap(),
    );
    // A curved inertia: the geometric PD on the exact log map.
    assert!(!i.is_flat());
    let g = Arc::new(GeometricPd::new(4.0, 4.0).unwrap());
    let m = Method::Dopri5 {
        dt: 0.01,
        rtol: 1e-10,
        atol: 1e-12,
    };
    let s0 = State::new(0.2, 0.3, 0.0, 0.0);
    let mut sim = closed(i, m, g, Some(r), Plant::default(), None, s0);
    let samples = run(&mut sim, 1600);
    let mut start = Config::new(s0.theta, s0.phi);
    let mut worst = 0.0_f64;
    for (leg, &(tt, pp)) in pts.iter().enumerate() {
        let target = Config::new(tt, pp);
        let mg = minimal_geodesics(&i, start, target).unwrap();
        let path = sample_path(&i, start, &mg.geodesics[0], 4001).unwrap();
        let leg_samples: Vec<_> = samples
            .iter()
            .filter(|s| s.t > leg as f64 * hold && s.t <= (leg + 1) as f64 * hold)
            .collect();
        for s in &leg_samples {
            let q = (s.state.theta, s.state.phi);
            // Distance to the polyline in the metric at q (scaled coordinates), with lifts.
            let (sa, sj) = (i.a(q.1).sqrt(), i.jy().sqrt());
            let mut best = f64::INFINITY;
            for w in path.windows(2) {
                let lift = |c: Config| {
                    (
                        q.0 + gimbald::torus::shortest_diff(c.theta, q.0),
                        q.1 + gimbald::torus::shortest_diff(c.phi, q.1),
                    )
                };
                let (a, b) = (lift(w[0]), lift(w[1]));
                let (ax, ay, bx, by, px, py) =
                    (a.0 * sa, a.1 * sj, b.0 * sa, b.1 * sj, q.0 * sa, q.1 * sj);
                let (dx, dy) = (bx - ax, by - ay);
                let len2 = dx * dx + dy * dy;
                let u = if len2 > 0.0 {
                    (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (cx, cy) = (ax + u * dx - px, ay + u * dy - py);
                best = best.min((cx * cx + cy * cy).sqrt());
            }
            worst = worst.max(best);
        }
        let last = leg_samples.last().unwrap().state;
        assert!(
            gimbald::torus::shortest_diff(last.theta, tt).abs() < 1e-4,
            "leg {leg} ended at {last:?}"
        );
        start = Config::new(last.theta, last.phi);
    }
    // Reported figure: the deviation from the geodesic (metric units); chords of the 4000-point
    // polyline alone account for ~1e-7.
    println!("geometric PD waypoint maneuver: max distance from the minimal geodesic = {worst:e}");
    assert!(worst < 1e-4, "q left the minimal geodesic by {worst}");
}

/// An output interval stopped part-way by an interrupt (what a session does when a deadline
/// passes or a request waits) is undone: time, state and step counters are those before it,
/// and doing it again gives the same bits as a simulation never interrupted, through `step`
/// and through the batched `steps`, in closed loop (a stiff geometric PD, over 1,500 DOPRI5
/// steps per interval) and in open loop (a fast free spin).
#[test]
fn an_interrupted_interval_is_undone_and_redone_to_the_bit() {
    use gimbald::ode::Interrupt;
    use gimbald::sim::{Input, OdeError, SimError};
    let method = Method::Dopri5 {
        dt: 0.05,
        rtol: 1e-10,
        atol: 1e-12,
    };
    let fig10 = Inertia::figure10();
    let stiff = closed(
        fig10,
        method,
        Arc::new(GeometricPd::new(0.0, 1e5).unwrap()),
        setpoint(1.0, 0.5),
        Plant::default(),
        None,
        State::new(0.0, 0.0, 0.6123, 0.3535),
    );
    let spin = Simulation::new(
        fig10,
        Method::Dopri5 {
            dt: 1.0,
            rtol: 1e-10,
            atol: 1e-12,
        },
        Input::None,
        0.0,
        State::new(0.0, 0.3, 200.0, 100.0),
    )
    .unwrap();
    for (name, sim) in [("closed loop", stiff), ("open loop", spin)] {
        for batched in [false, true] {
            let mut cut = sim.clone();
            let mut whole = sim.clone();
            let advance = |s: &mut Simulation, n: u64| -> Result<Vec<Sample>, SimError> {
                if batched {
                    let mut v = Vec::new();
                    s.steps(n, |smp: &Sample, _| {
                        v.push(*smp);
                        Ok::<bool, SimError>(true)
                    })?;
                    Ok(v)
                } else {
                    (0..n).map(|_| s.step()).collect()
                }
            };
            cut.set_interrupt(Interrupt::new(|| true));
            match advance(&mut cut, 2) {
                Err(SimError::Ode(OdeError::Interrupted { t })) => {
                    assert!(t > 0.0, "{name}: stopped at {t}")
                }
                other => panic!("{name}: not interrupted: {other:?}"),
            }
            assert_eq!(cut.time(), 0.0, "{name}");
            assert_eq!(cut.state(), sim.state(), "{name}");
            assert_eq!(cut.stats(), sim.stats(), "{name}");
            cut.set_interrupt(Interrupt::none());
            let redone = advance(&mut cut, 2).unwrap();
            let once = advance(&mut whole, 2).unwrap();
            assert_eq!(redone, once, "{name}, batched {batched}");
            assert_eq!(cut.stats(), whole.stats(), "{name}");
            let per = whole.stats().steps / 2;
            println!("{name}, batched {batched}: {per} steps per interval");
            assert!(per > Interrupt::EVERY, "{name}: {per} steps per interval");
        }
    }
}
