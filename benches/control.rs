//! Controller benchmarks: one torque evaluation per controller, and a 10 s closed-loop
//! simulation per controller (RK4, dt = 1e-3, Figure 10 inertia).
//!
//! Run: `cargo bench --bench control`.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use gimbald::control::{ControlContext, RefSample};
use gimbald::http::wire::{ControllerSpec, Pair as Axes, ReferenceSpec};
use gimbald::model::{Inertia, State};
use gimbald::plant::Plant;
use gimbald::sim::{ControlLoop, Method, Simulation};

fn cases() -> Vec<(&'static str, ControllerSpec, ReferenceSpec, Inertia)> {
    let fig10 = Inertia::figure10();
    let flat = Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap();
    let sin = ReferenceSpec::Sinusoid {
        center: Axes {
            theta: 0.0,
            phi: 0.0,
        },
        amplitude: Axes {
            theta: 0.5,
            phi: 0.2,
        },
        frequency_hz: Axes {
            theta: 0.2,
            phi: 0.1,
        },
        phase: Axes::default(),
    };
    let pid = |unwrapped| ControllerSpec::Pid {
        kp: [4.0, 4.0],
        ki: [0.5, 0.5],
        kd: [4.0, 4.0],
        unwrapped,
        derivative: Default::default(),
        integral_limit: Some([1.0, 1.0]),
    };
    vec![
        ("none", ControllerSpec::None, sin.clone(), fig10),
        (
            "constant_torque",
            ControllerSpec::ConstantTorque {
                theta: 0.1,
                phi: 0.0,
            },
            sin.clone(),
            fig10,
        ),
        ("pid", pid(false), sin.clone(), fig10),
        ("pid_unwrapped", pid(true), sin.clone(), fig10),
        (
            "computed_torque",
            ControllerSpec::ComputedTorque {
                kp: [4.0, 4.0],
                kd: [4.0, 4.0],
            },
            sin.clone(),
            fig10,
        ),
        (
            "pointing",
            ControllerSpec::Pointing {
                kp: 4.0,
                kd: [3.0, 3.0],
            },
            ReferenceSpec::Direction {
                azimuth: 0.5,
                elevation: 0.3,
            },
            fig10,
        ),
        (
            "augmented_pd",
            ControllerSpec::AugmentedPd {
                k: 4.0,
                kd: [3.0, 3.0],
            },
            sin.clone(),
            fig10,
        ),
        (
            "geometric_pd_flat",
            ControllerSpec::GeometricPd {
                beta: 4.0,
                alpha: 4.0,
            },
            sin,
            flat,
        ),
    ]
}

fn torque(c: &mut Criterion) {
    let mut g = c.benchmark_group("torque");
    for (name, spec, _, inertia) in cases() {
        let ctl = spec.build(&inertia).unwrap();
        let s = State::new(0.3, -0.2, 0.1, 0.05);
        let r = RefSample {
            q: [0.5, 0.3],
            qdot: [0.1, -0.1],
            qddot: [0.0, 0.02],
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let ctx = ControlContext {
                    t: 1.0,
                    measured: black_box(&s),
                    reference: black_box(&r),
                    inertia: &inertia,
                    integral: [0.01, 0.02],
                };
                black_box(ctl.torque(&ctx).unwrap())
            })
        });
    }
    g.finish();
}

fn closed_loop_10s(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop_10s_rk4_dt1e-3");
    g.sample_size(10);
    for (name, spec, reference, inertia) in cases() {
        let control = ControlLoop {
            controller: spec.build(&inertia).unwrap(),
            reference: Some(Arc::new(reference.build(&mut Vec::new()).unwrap())),
            control_rate_hz: None,
        };
        let sim = Simulation::with_control(
            inertia,
            Method::Rk4 { dt: 1e-3 },
            control,
            Plant::default(),
            0.0,
            State::new(0.3, -0.2, 0.0, 0.0),
        )
        .unwrap();
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut s = sim.clone();
                for _ in 0..10_000 {
                    black_box(s.step().unwrap());
                }
                black_box(s.state().theta)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, torque, closed_loop_10s);
criterion_main!(benches);
