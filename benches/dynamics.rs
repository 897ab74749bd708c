//! Dynamics benchmarks: one RK4 step through the library's `Simulation` (`advance`: the
//! integrator step alone; `step`: the step plus the recorded sample), free and with constant torque, against a minimal hand-inlined RK4 of the same equations; and one
//! simulated second of DOPRI5 at rtol 1e-9.
//!
//! Run: `cargo bench --bench dynamics`.

#![allow(clippy::needless_range_loop)]

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use gimbald::model::{Inertia, State};
use gimbald::sim::{Input, Method, Simulation};

const DT: f64 = 1e-3;

/// The baseline: RK4 on (theta, phi, thetadot, phidot) with a = A + D cos^2 phi written out.
#[inline(never)]
fn baseline_rk4(x: [f64; 4], u: [f64; 2], big_a: f64, d: f64, jy: f64, h: f64) -> [f64; 4] {
    #[inline(always)]
    fn f(x: &[f64; 4], u: [f64; 2], big_a: f64, d: f64, jy: f64) -> [f64; 4] {
        let (s, c) = x[1].sin_cos();
        let a = big_a + d * c * c;
        let da = -2.0 * d * s * c;
        [
            x[2],
            x[3],
            (u[0] - da * x[2] * x[3]) / a,
            (u[1] + 0.5 * da * x[2] * x[2]) / jy,
        ]
    }
    let k1 = f(&x, u, big_a, d, jy);
    let mut y = x;
    for i in 0..4 {
        y[i] = x[i] + 0.5 * h * k1[i];
    }
    let k2 = f(&y, u, big_a, d, jy);
    for i in 0..4 {
        y[i] = x[i] + 0.5 * h * k2[i];
    }
    let k3 = f(&y, u, big_a, d, jy);
    for i in 0..4 {
        y[i] = x[i] + h * k3[i];
    }
    let k4 = f(&y, u, big_a, d, jy);
    let mut out = x;
    for i in 0..4 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    out
}

fn rk4(c: &mut Criterion) {
    let inertia = Inertia::figure10();
    let s0 = State::new(0.0, 0.0, 0.6123, 0.3535);
    for (name, input, u) in [
        ("free", Input::None, [0.0, 0.0]),
        (
            "constant_torque",
            Input::ConstantTorque([0.2, -0.1]),
            [0.2, -0.1],
        ),
    ] {
        let mut group = c.benchmark_group(format!("rk4_step/{name}"));
        let mut sim = Simulation::new(inertia, Method::Rk4 { dt: DT }, input, 0.0, s0).unwrap();
        // The integrator step alone (what the baseline does), and the step that also records
        // a sample (what a session does).
        group.bench_function("library", |b| {
            b.iter(|| {
                sim.advance().unwrap();
                black_box(sim.state().theta)
            })
        });
        let mut rec = sim.clone();
        group.bench_function("library_with_sample", |b| {
            b.iter(|| black_box(rec.step().unwrap()))
        });
        let (big_a, d, jy) = (inertia.cap_a(), inertia.cap_d(), inertia.jy());
        let mut x = s0.to_array();
        group.bench_function("baseline", |b| {
            b.iter(|| {
                x = baseline_rk4(black_box(x), black_box(u), big_a, d, jy, DT);
                black_box(x[0])
            })
        });
        group.finish();
    }
}

fn dopri5(c: &mut Criterion) {
    let inertia = Inertia::figure10();
    let s0 = State::new(0.0, 0.0, 0.6123, 0.3535);
    let m = Method::Dopri5 {
        dt: 1.0,
        rtol: 1e-9,
        atol: 1e-12,
    };
    let sim = Simulation::new(inertia, m, Input::None, 0.0, s0).unwrap();
    c.bench_function("dopri5/one_simulated_second_rtol_1e-9", |b| {
        b.iter_batched(
            || sim.clone(),
            |mut s| black_box(s.step().unwrap()),
            BatchSize::SmallInput,
        )
    });
}

/// Criterion's plots draw with plotters, whose text needs a registered font (the crate's own).
fn config() -> Criterion {
    gimbald::sweep::picture::register_font();
    Criterion::default()
}

criterion_group! {
    name = benches;
    config = config();
    targets = rk4, dopri5
}
criterion_main!(benches);
