//! Sweep benchmarks (issue 15): what one sweep run costs against the closed loop it runs.
//!
//! * `sweep_run/augmented_pd_20s_rk4_dt1e-3/run_one`: one run of the basin-map sweep (augmented
//!   PD, setpoint, 20 s, RK4 dt 1e-3: 20,000 steps) through `sweep::run_one`: its setup from the
//!   spec (a session body with the axis values set, parsed), the closed loop through
//!   `Simulation::step`, the metrics accumulated per sample and the equilibrium matched (the
//!   equilibria analysis is cached per worker, as in a sweep);
//! * `.../closed_loop_step`: the same 20,000 steps through `Simulation::step` alone, on a
//!   simulation built once outside the timing (a single session's step cost; the target is
//!   run_one <= 1.2x this).
//!
//! Run: `cargo bench --bench sweep`. Runs per second on every core against one core:
//! `gimbald sweep run` with `--threads 1` and without (README, "Sweeps").

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use gimbald::http::wire::sweep::SweepSpec;
use gimbald::sweep::exec::Cache;
use gimbald::sweep::run_one;
use serde_json::json;

fn spec() -> SweepSpec {
    serde_json::from_value(json!({
        "base": {
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.001},
            "controller": {"type": "augmented_pd", "k": 4, "kd": [4, 4]},
            "reference": {"type": "setpoint", "theta": 0, "phi": 0}
        },
        "axes": [
            {"path": "initial.theta", "linspace": {"start": 0, "stop": std::f64::consts::TAU, "num": 100, "endpoint": false}},
            {"path": "initial.phi", "linspace": {"start": 0, "stop": std::f64::consts::TAU, "num": 100, "endpoint": false}}
        ],
        "duration": 20
    }))
    .unwrap()
}

fn sweep_run(c: &mut Criterion) {
    let plan = spec().plan().unwrap();
    let mut g = c.benchmark_group("sweep_run/augmented_pd_20s_rk4_dt1e-3");
    g.sample_size(30)
        .measurement_time(Duration::from_secs(10))
        .throughput(Throughput::Elements(20_000));
    // A run from a generic start (not on a manifold), the same each iteration.
    let run = 2_345;
    let mut cache = Cache::default();
    let r = run_one(&plan, run, &mut cache);
    assert_eq!(r.metrics.final_t, 20.0);
    assert!(r.equilibrium.is_some(), "{r:?}");
    g.bench_function("run_one", |b| {
        b.iter(|| black_box(run_one(&plan, black_box(run), &mut cache)))
    });
    let setup = Arc::new(plan.setup(run).unwrap());
    g.bench_function("closed_loop_step", |b| {
        b.iter_batched(
            || {
                let c = &setup.config;
                c.control
                    .simulation(c.inertia, c.method, 0.0, c.initial)
                    .unwrap()
            },
            |mut sim| {
                for _ in 0..20_000 {
                    black_box(sim.step().unwrap());
                }
                sim
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

/// Criterion's plots draw with plotters, whose text needs a registered font (the crate's own).
fn config() -> Criterion {
    gimbald::sweep::picture::register_font();
    Criterion::default()
}

criterion_group! {
    name = benches;
    config = config();
    targets = sweep_run
}
criterion_main!(benches);
