use super::*;
use crate::model::State;
use crate::model::{Inertia, clairaut_momentum, kinetic_energy};
use approx::assert_relative_eq;

fn fig10() -> Inertia {
    Inertia::figure10()
}

fn run(sim: &mut Simulation, n: usize) -> Vec<Sample> {
    (0..n).map(|_| sim.step().expect("step")).collect()
}

#[test]
fn flat_free_motion_is_a_straight_line() {
    let flat = Inertia::new(1.5, 0.7, 2.0, 0.7).unwrap();
    let s0 = State::new(0.3, -1.0, 0.8, -0.45);
    for method in [
        Method::Rk4 { dt: 0.01 },
        Method::Dopri5 {
            dt: 0.1,
            rtol: 1e-10,
            atol: 1e-12,
        },
        Method::ImplicitMidpoint { dt: 0.01 },
    ] {
        let mut sim = Simulation::new(flat, method, Input::None, 0.0, s0).unwrap();
        for smp in run(&mut sim, 500) {
            // M is constant, so qddot = 0 and q(t) = q0 + qdot0 t (errors: rounding only).
            assert_relative_eq!(smp.state.theta, 0.3 + 0.8 * smp.t, epsilon = 1e-11);
            assert_relative_eq!(smp.state.phi, -1.0 - 0.45 * smp.t, epsilon = 1e-11);
            assert_relative_eq!(smp.state.theta_dot, 0.8, epsilon = 1e-13);
            assert_relative_eq!(smp.state.phi_dot, -0.45, epsilon = 1e-13);
        }
    }
}

#[test]
fn dopri5_conserves_energy_and_clairaut_over_100_s() {
    let inertia = fig10();
    for s0 in [
        State::new(0.0, 1.0, 0.7794, 0.0),    // bound
        State::new(0.0, 0.0, 0.6123, 0.3535), // near the separatrix
        State::new(0.2, 0.4, 0.3, 0.9),       // crossing
    ] {
        let method = Method::Dopri5 {
            dt: 0.5,
            rtol: 1e-10,
            atol: 1e-12,
        };
        let mut sim = Simulation::new(inertia, method, Input::None, 0.0, s0).unwrap();
        let (e0, c0) = (
            kinetic_energy(&inertia, &s0),
            clairaut_momentum(&inertia, &s0),
        );
        for smp in run(&mut sim, 200) {
            let e = kinetic_energy(&inertia, &smp.state);
            let c = clairaut_momentum(&inertia, &smp.state);
            assert!(
                ((e - e0) / e0).abs() < 1e-8,
                "energy drift {} at t={}",
                (e - e0) / e0,
                smp.t
            );
            assert!(
                ((c - c0) / c0).abs() < 1e-8,
                "clairaut drift {} at t={}",
                (c - c0) / c0,
                smp.t
            );
        }
        assert_relative_eq!(sim.time(), 100.0, epsilon = 1e-12);
        assert!(sim.stats().steps > 0);
    }
}

#[test]
fn implicit_midpoint_energy_error_is_bounded_over_a_million_steps() {
    let inertia = fig10();
    let s0 = State::new(0.0, 0.2, 0.5, 0.6);
    let mut sim = Simulation::new(
        inertia,
        Method::ImplicitMidpoint { dt: 0.02 },
        Input::None,
        0.0,
        s0,
    )
    .unwrap();
    let (e0, c0) = (
        kinetic_energy(&inertia, &s0),
        clairaut_momentum(&inertia, &s0),
    );
    let n = 1_000_000;
    let window = n / 10;
    let (mut first, mut last, mut worst_c) = (0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..n {
        let smp = sim.step().expect("midpoint step");
        let de = ((kinetic_energy(&inertia, &smp.state) - e0) / e0).abs();
        if k < window {
            first = first.max(de);
        }
        if k >= n - window {
            last = last.max(de);
        }
        worst_c = worst_c.max(((clairaut_momentum(&inertia, &smp.state) - c0) / c0).abs());
    }
    // Symplectic: the energy error oscillates at O(dt^2) and does not grow; a drifting method
    // (explicit Euler, or RK4 over 2e4 s at this dt) would show last >> first.
    assert!(
        first > 0.0 && first < 1e-3,
        "first-window energy error {first}"
    );
    assert!(
        last <= 1.5 * first,
        "energy drift: first window {first}, last window {last}"
    );
    // p_theta' = 0 is a linear invariant, conserved by any Runge-Kutta method up to rounding
    // (and the solver's tolerance): random-walk growth over 1e6 steps stays far below 1e-9.
    assert!(worst_c < 1e-9, "clairaut error {worst_c}");
}

#[test]
fn rk4_converges_with_order_four() {
    let inertia = fig10();
    let s0 = State::new(0.1, 0.3, 0.9, 0.7);
    let input = Input::ConstantTorque([0.2, -0.1]);
    let t_end = 4.0;
    let reference = {
        let m = Method::Dopri5 {
            dt: t_end,
            rtol: 1e-14,
            atol: 1e-16,
        };
        let mut sim = Simulation::new(inertia, m, input.clone(), 0.0, s0).unwrap();
        sim.step().unwrap().state
    };
    let err = |dt: f64| {
        let n = (t_end / dt).round() as usize;
        let mut sim = Simulation::new(inertia, Method::Rk4 { dt }, input.clone(), 0.0, s0).unwrap();
        let s = run(&mut sim, n).last().unwrap().state;
        let d = [
            s.theta - reference.theta,
            s.phi - reference.phi,
            s.theta_dot - reference.theta_dot,
            s.phi_dot - reference.phi_dot,
        ];
        d.iter().map(|x| x * x).sum::<f64>().sqrt()
    };
    let (e1, e2, e3) = (err(0.04), err(0.02), err(0.01));
    for ratio in [e1 / e2, e2 / e3] {
        assert!(
            (14.0..18.5).contains(&ratio),
            "error ratio {ratio} (errors {e1:e} {e2:e} {e3:e})"
        );
    }
}

#[test]
fn dense_output_matches_direct_integration_to_each_output_time() {
    let inertia = Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap();
    let s0 = State::new(0.0, 0.4, 1.1, -0.3);
    let dt = 0.37;
    let m = Method::Dopri5 {
        dt,
        rtol: 1e-11,
        atol: 1e-13,
    };
    let mut sim =
        Simulation::new(inertia, m, Input::ConstantTorque([0.05, 0.02]), 0.0, s0).unwrap();
    let samples = run(&mut sim, 30);
    // The output grid does not shorten internal steps: one output at the end takes exactly the
    // same accepted and rejected steps as thirty intermediate outputs.
    let one = Method::Dopri5 {
        dt: 30.0 * dt,
        rtol: 1e-11,
        atol: 1e-13,
    };
    let mut single =
        Simulation::new(inertia, one, Input::ConstantTorque([0.05, 0.02]), 0.0, s0).unwrap();
    let end = single.step().unwrap();
    assert_eq!(single.stats().steps, sim.stats().steps);
    assert_eq!(single.stats().rejected, sim.stats().rejected);
    assert_relative_eq!(end.state.theta, samples[29].state.theta, epsilon = 1e-9);
    // Independent: RK4 with 3700 steps per output interval (error ~1e-13 here).
    let h = dt / 3700.0;
    let mut f = |_t: f64, x: &[f64; 4]| {
        crate::model::state_derivative(&inertia, &State::from_array(*x), [0.05, 0.02]).to_array()
    };
    let mut x = s0.to_array();
    let mut t = 0.0;
    for smp in &samples {
        for _ in 0..3700 {
            x = rk4_step(&mut f, t, &x, h);
            t += h;
        }
        let y = smp.state.to_array();
        for i in 0..4 {
            assert!(
                (x[i] - y[i]).abs() < 2e-9,
                "component {i} at t={}: {} vs {}",
                smp.t,
                x[i],
                y[i]
            );
        }
    }
}

#[test]
fn bad_settings_are_rejected() {
    let s0 = State::default();
    for m in [
        Method::Rk4 { dt: 0.0 },
        Method::Rk4 { dt: -1.0 },
        Method::Rk4 { dt: f64::NAN },
        Method::ImplicitMidpoint { dt: 1e9 },
        Method::Dopri5 {
            dt: 0.1,
            rtol: 0.0,
            atol: 1e-9,
        },
        Method::Dopri5 {
            dt: 0.1,
            rtol: 1e-9,
            atol: -1.0,
        },
    ] {
        assert!(
            Simulation::new(fig10(), m, Input::None, 0.0, s0).is_err(),
            "{m:?}"
        );
    }
    let bad = State::new(f64::NAN, 0.0, 0.0, 0.0);
    assert!(Simulation::new(fig10(), Method::Rk4 { dt: 0.1 }, Input::None, 0.0, bad).is_err());
}

#[test]
fn recorded_samples_do_not_depend_on_the_unrecorded_steps_between_them() {
    use crate::control::{ConstantTorque, Controller, NoControl, Pid};
    use crate::plant::Plant;
    use crate::reference::{Reference, Sinusoid};
    use std::sync::Arc;

    let sinusoid = Sinusoid::new([0.1, -0.2], [0.5, 0.2], [0.2, 0.1], [0.3, 0.0]).unwrap();
    let laws: [Arc<dyn Controller>; 3] = [
        Arc::new(NoControl),
        Arc::new(ConstantTorque::new([0.1, -0.05]).unwrap()),
        Arc::new(Pid::new([4.0; 2], [0.5; 2], [4.0; 2]).unwrap()),
    ];
    let methods = [
        Method::Rk4 { dt: 1e-3 },
        Method::Dopri5 {
            dt: 1e-2,
            rtol: 1e-9,
            atol: 1e-9,
        },
    ];
    for law in laws {
        for method in methods {
            let sim = || {
                let control = ControlLoop {
                    controller: law.clone(),
                    reference: Some(Arc::new(Reference::Sinusoid(sinusoid))),
                    control_rate_hz: None,
                };
                let s0 = State::new(0.3, -0.2, 0.0, 0.0);
                Simulation::with_control(fig10(), method, control, Plant::default(), 0.0, s0)
                    .unwrap()
            };
            let (mut every, mut alternate) = (sim(), sim());
            for k in 0..300 {
                let recorded = every.step().unwrap();
                if k % 2 == 0 {
                    // Not recorded: the sample below must not miss what this skipped.
                    alternate.advance().unwrap();
                    continue;
                }
                assert_eq!(alternate.step().unwrap(), recorded, "{method:?}, step {k}");
                // The recorded reference is the reference at the sample's time, whether or
                // not the law reads it.
                let r = sinusoid.sample(recorded.t);
                let want = [r.q[0], r.q[1], r.qdot[0], r.qdot[1]];
                assert_eq!(recorded.control.unwrap().reference, Some(want));
            }
        }
    }
}
