//! Geometry benchmarks: distance (cold, non-flat), log (cold and warm-started),
//! cut locus at 256 points per branch, injectivity radius, and one non-flat geometric PD torque.
//!
//! Run: `cargo bench --bench geometry`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use gimbald::control::{ControlContext, GeometricPd, RefSample, Scratch};
use gimbald::geometry::{cut_locus, injectivity, log, minimal};
use gimbald::model::{Inertia, State};
use gimbald::torus::Config;

fn inertias() -> Vec<(&'static str, Inertia)> {
    vec![
        ("fig10", Inertia::figure10()),
        ("d_negative", Inertia::new(1.0, 3.0, 2.0, 1.0).unwrap()),
        ("anisotropic", Inertia::new(0.3, 0.2, 1.5, 5.0).unwrap()),
    ]
}

/// A deterministic spread of point pairs.
fn pairs() -> Vec<(Config, Config)> {
    let mut v = Vec::new();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU
    };
    for _ in 0..64 {
        v.push((Config::new(next(), next()), Config::new(next(), next())));
    }
    v
}

fn distance_and_log(c: &mut Criterion) {
    let ps = pairs();
    for (name, i) in inertias() {
        let mut k = 0;
        c.bench_function(&format!("distance_cold/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % ps.len();
                black_box(minimal::distance(&i, ps[k].0, ps[k].1).unwrap())
            })
        });
        let mut k = 0;
        c.bench_function(&format!("log_cold/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % ps.len();
                black_box(log::log(&i, ps[k].0, ps[k].1).unwrap())
            })
        });
        // Warm: a control loop at 10 kHz, q and r moving ~1e-4 rad per call.
        let (q0, r0) = (Config::new(0.3, 0.2), Config::new(2.0, 1.1));
        let mut hint = log::LogHint::default();
        let mut n = 0u64;
        c.bench_function(&format!("log_warm/{name}"), |b| {
            b.iter(|| {
                n += 1;
                let s = (n % 20_000) as f64 * 1e-4;
                let q = Config::new(q0.theta + s, q0.phi + 0.5 * s);
                let r = Config::new(r0.theta - 0.3 * s, r0.phi);
                black_box(log::log_warm(&i, q, r, &mut hint).unwrap())
            })
        });
    }
}

fn cut_locus_and_injectivity(c: &mut Criterion) {
    let mut g = c.benchmark_group("slow");
    g.sample_size(10);
    for (name, i) in inertias() {
        g.bench_function(format!("cut_locus_256/{name}"), |b| {
            b.iter(|| black_box(cut_locus::cut_locus(&i, Config::new(0.3, 0.7), 256).unwrap()))
        });
        g.bench_function(format!("injectivity_radius/{name}"), |b| {
            b.iter(|| black_box(injectivity::injectivity_radius(&i).unwrap()))
        });
    }
    g.finish();
}

fn geometric_pd(c: &mut Criterion) {
    for (name, i) in inertias() {
        let ctl = GeometricPd::new(4.0, 4.0).unwrap();
        let mut scratch = Scratch::default();
        let r = RefSample {
            q: [2.0, 1.1],
            qdot: [0.0; 2],
            qddot: [0.0; 2],
        };
        let mut n = 0u64;
        c.bench_function(&format!("geometric_pd_torque_warm/{name}"), |b| {
            b.iter(|| {
                n += 1;
                let s = (n % 20_000) as f64 * 1e-4;
                let st = State::new(0.3 + s, 0.2 + 0.5 * s, 0.1, 0.05);
                let ctx = ControlContext {
                    t: 0.0,
                    measured: &st,
                    reference: &r,
                    inertia: &i,
                    integral: [0.0; 2],
                };
                black_box(ctl.torque_warm(&ctx, &mut scratch).unwrap())
            })
        });
    }
}

/// Criterion's plots draw with plotters, whose text needs a registered font (the crate's own).
fn config() -> Criterion {
    gimbald::sweep::picture::register_font();
    Criterion::default()
}

criterion_group! {
    name = benches;
    config = config();
    targets = distance_and_log, geometric_pd, cut_locus_and_injectivity
}
criterion_main!(benches);
