//! Controller and closed-loop benchmarks (issue 9), all on this machine's core library:
//!
//! * `torque/<controller>`: one torque evaluation through `dyn Controller`;
//! * `closed_loop_rk4/<controller>/<reference>/{library,library_with_sample,library_steps,inlined}`: 1,000
//!   RK4 steps (dt = 1e-3; 20 for the curved geometric PD on a sinusoid) of the closed loop from
//!   its initial state (criterion's throughput line gives steps/s; time / 1,000 is ns/step): `Simulation::advance` (the step alone),
//!   `Simulation::step` (the step and its recorded sample), `Simulation::steps` (the batch the
//!   session and the sweeps run: every sample built and handed to a sink), and a hand-inlined RK4 loop of the
//!   same law, reference and dynamics written out in this file (the target is library <= 1.2x
//!   inlined). The inlined loop follows the library's formulas operation by operation, so the
//!   two agree to the bit; the setup checks that over 2,000 steps;
//! * `log_warm/curved_setpoint`: one warm log map, the unit of the curved geometric PD's target
//!   (<= 1.2x inlined + one warm log);
//! * `closed_loop_10s_rk4_dt1e-3/<controller>`: a 10 s closed loop through `step` (as before);
//! * `pd_10s/rk4_dt1e-3_10000_samples`: the PD case end to end (setup, 10,000 steps,
//!   every sample recorded into a kept buffer) and `pd_10s/c_port_rk4_dt1e-3` the Rust port of the
//!   plain C RK4 PD loop (nothing recorded) as the reproducible baseline;
//! * `pd_10s/dopri5_rtol1e-9_1000_samples`: the same case with DOPRI5 at rtol = atol = 1e-9 and
//!   1,000 outputs; the setup prints its error against rtol = atol = 1e-13 and its evaluations;
//! * `pd_sinusoid_100s/dopri5_rtol1e-9_10000_samples`: PD tracking a sinusoid for 100 s with
//!   10,000 outputs (the service case, without the service).
//!
//! Run: `cargo bench --bench control` (or `-- closed_loop_rk4` etc. for one group).

#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

use std::f64::consts::TAU;
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use gimbald::control::{
    AugmentedPd, ComputedTorque, ConstantTorque, ControlContext, Controller, GeometricPd,
    GeometricPdFlat, NoControl, Pid, Pointing, RefSample,
};
use gimbald::geometry::log::{LogHint, log_warm};
use gimbald::geometry::transport::transport_along_geodesic;
use gimbald::model::{Inertia, State};
use gimbald::plant::Plant;
use gimbald::reference::{Reference, Setpoint, Sinusoid};
use gimbald::sim::{ControlLoop, Method, Sample, SimError, Simulation};
use gimbald::torus::{Config, shortest_diff};

const DT: f64 = 1e-3;

fn flat() -> Inertia {
    Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap()
}

/// The law of one benchmark, with its parameters, for the hand-inlined loop.
#[derive(Clone, Copy)]
enum Law {
    None,
    Constant([f64; 2]),
    Pid {
        kp: [f64; 2],
        ki: [f64; 2],
        kd: [f64; 2],
        lim: [f64; 2],
        unwrapped: bool,
    },
    ComputedTorque {
        kp: [f64; 2],
        kd: [f64; 2],
    },
    Pointing {
        kp: f64,
        kd: [f64; 2],
    },
    AugmentedPd {
        k: f64,
        kd: [f64; 2],
    },
    GeometricFlat {
        beta: f64,
        alpha: f64,
    },
    GeometricCurved {
        beta: f64,
        alpha: f64,
    },
}

const PID: Law = Law::Pid {
    kp: [4.0, 4.0],
    ki: [0.5, 0.5],
    kd: [4.0, 4.0],
    lim: [1.0, 1.0],
    unwrapped: false,
};

fn laws() -> Vec<(&'static str, Law, Inertia)> {
    let fig10 = Inertia::figure10();
    let mut pid_unwrapped = PID;
    if let Law::Pid { unwrapped, .. } = &mut pid_unwrapped {
        *unwrapped = true;
    }
    vec![
        ("none", Law::None, fig10),
        ("constant_torque", Law::Constant([0.1, 0.0]), fig10),
        ("pid", PID, fig10),
        ("pid_unwrapped", pid_unwrapped, fig10),
        (
            "computed_torque",
            Law::ComputedTorque {
                kp: [4.0, 4.0],
                kd: [4.0, 4.0],
            },
            fig10,
        ),
        (
            "pointing",
            Law::Pointing {
                kp: 4.0,
                kd: [3.0, 3.0],
            },
            fig10,
        ),
        (
            "augmented_pd",
            Law::AugmentedPd {
                k: 4.0,
                kd: [3.0, 3.0],
            },
            fig10,
        ),
        (
            "geometric_pd_flat",
            Law::GeometricFlat {
                beta: 4.0,
                alpha: 4.0,
            },
            flat(),
        ),
        (
            "geometric_pd_curved",
            Law::GeometricCurved {
                beta: 4.0,
                alpha: 4.0,
            },
            fig10,
        ),
    ]
}

fn controller(law: Law) -> Arc<dyn Controller> {
    match law {
        Law::None => Arc::new(NoControl),
        Law::Constant(u) => Arc::new(ConstantTorque::new(u).unwrap()),
        Law::Pid {
            kp,
            ki,
            kd,
            lim,
            unwrapped,
        } => Arc::new(
            Pid::new(kp, ki, kd)
                .unwrap()
                .with_integral_limit(lim)
                .unwrap()
                .with_unwrapped(unwrapped),
        ),
        Law::ComputedTorque { kp, kd } => Arc::new(ComputedTorque::new(kp, kd).unwrap()),
        Law::Pointing { kp, kd } => Arc::new(Pointing::new(kp, kd).unwrap()),
        Law::AugmentedPd { k, kd } => Arc::new(AugmentedPd::new(k, kd).unwrap()),
        Law::GeometricFlat { beta, alpha } => Arc::new(GeometricPdFlat::new(beta, alpha).unwrap()),
        Law::GeometricCurved { beta, alpha } => Arc::new(GeometricPd::new(beta, alpha).unwrap()),
    }
}

/// The reference of one benchmark, for the hand-inlined loop.
#[derive(Clone, Copy)]
enum Ref {
    Setpoint([f64; 2]),
    Sinusoid {
        center: [f64; 2],
        amplitude: [f64; 2],
        frequency_hz: [f64; 2],
        phase: [f64; 2],
    },
}

const SETPOINT: Ref = Ref::Setpoint([1.0, 0.5]);
const SINUSOID: Ref = Ref::Sinusoid {
    center: [0.0, 0.0],
    amplitude: [0.5, 0.2],
    frequency_hz: [0.2, 0.1],
    phase: [0.0, 0.0],
};

fn reference(r: Ref) -> Reference {
    match r {
        Ref::Setpoint(q) => Reference::Setpoint(Setpoint::new(q[0], q[1]).unwrap()),
        Ref::Sinusoid {
            center,
            amplitude,
            frequency_hz,
            phase,
        } => Reference::Sinusoid(Sinusoid::new(center, amplitude, frequency_hz, phase).unwrap()),
    }
}

/// A reference written out for the inlined loop: t -> (q, qdot, qddot).
trait InlineRef: Copy {
    fn at(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]);
}

#[derive(Clone, Copy)]
struct SetpointR([f64; 2]);
impl InlineRef for SetpointR {
    #[inline(always)]
    fn at(&self, _t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        (self.0, [0.0; 2], [0.0; 2])
    }
}

#[derive(Clone, Copy)]
struct SinusoidR {
    center: [f64; 2],
    amplitude: [f64; 2],
    frequency_hz: [f64; 2],
    phase: [f64; 2],
}
impl InlineRef for SinusoidR {
    #[inline(always)]
    fn at(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let (mut q, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for i in 0..2 {
            let w = TAU * self.frequency_hz[i];
            let (s, c) = (w * t + self.phase[i]).sin_cos();
            q[i] = self.center[i] + self.amplitude[i] * s;
            v[i] = self.amplitude[i] * w * c;
            a[i] = -self.amplitude[i] * w * w * s;
        }
        (q, v, a)
    }
}

/// The inertia's constants, read once.
#[derive(Clone, Copy)]
struct Consts {
    big_a: f64,
    d: f64,
    jy: f64,
}

impl Consts {
    fn of(i: &Inertia) -> Self {
        Self {
            big_a: i.cap_a(),
            d: i.cap_d(),
            jy: i.jy(),
        }
    }
    /// a(phi) = A + D cos^2 phi (the library's formula).
    #[inline(always)]
    fn a(&self, phi: f64) -> f64 {
        let c = phi.cos();
        self.big_a + self.d * c * c
    }
    /// a'(phi) = -D sin 2 phi (the library's formula).
    #[inline(always)]
    fn da(&self, phi: f64) -> f64 {
        -self.d * (2.0 * phi).sin()
    }
}

/// What one law reads at one stage.
struct At<'a> {
    k: &'a Consts,
    inertia: &'a Inertia,
    q: [f64; 2],
    qd: [f64; 2],
    z: [f64; 2],
    rq: [f64; 2],
    rv: [f64; 2],
    ra: [f64; 2],
}

/// A law written out for the inlined loop: (torque, integral rate).
trait InlineLaw: Copy {
    fn eval(&self, at: &At, hint: &mut LogHint) -> ([f64; 2], [f64; 2]);
}

#[derive(Clone, Copy)]
struct NoneL;
impl InlineLaw for NoneL {
    #[inline(always)]
    fn eval(&self, _: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        ([0.0; 2], [0.0; 2])
    }
}

#[derive(Clone, Copy)]
struct ConstantL([f64; 2]);
impl InlineLaw for ConstantL {
    #[inline(always)]
    fn eval(&self, _: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        (self.0, [0.0; 2])
    }
}

#[derive(Clone, Copy)]
struct PidL {
    kp: [f64; 2],
    ki: [f64; 2],
    kd: [f64; 2],
    lim: [f64; 2],
    unwrapped: bool,
}
impl InlineLaw for PidL {
    #[inline(always)]
    fn eval(&self, at: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let (q, rq) = (at.q, at.rq);
        let e = if self.unwrapped {
            [q[0] - rq[0], q[1] - rq[1]]
        } else {
            [shortest_diff(q[0], rq[0]), shortest_diff(q[1], rq[1])]
        };
        let (mut u, mut dz) = ([0.0; 2], [0.0; 2]);
        for i in 0..2 {
            let lim = self.lim[i];
            let integ = at.z[i].clamp(-lim, lim);
            u[i] = -self.kp[i] * e[i] - self.ki[i] * integ - self.kd[i] * (at.qd[i] - at.rv[i]);
            let z = at.z[i];
            let winding = (z >= lim && e[i] > 0.0) || (z <= -lim && e[i] < 0.0);
            dz[i] = if winding { 0.0 } else { e[i] };
        }
        (u, dz)
    }
}

#[derive(Clone, Copy)]
struct ComputedTorqueL {
    kp: [f64; 2],
    kd: [f64; 2],
}
impl InlineLaw for ComputedTorqueL {
    #[inline(always)]
    fn eval(&self, at: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let (q, qd) = (at.q, at.qd);
        let e = [shortest_diff(q[0], at.rq[0]), shortest_diff(q[1], at.rq[1])];
        let acc: [f64; 2] =
            std::array::from_fn(|i| at.ra[i] - self.kp[i] * e[i] - self.kd[i] * (qd[i] - at.rv[i]));
        let da = at.k.da(q[1]);
        (
            [
                at.k.a(q[1]) * acc[0] + da * qd[0] * qd[1],
                at.k.jy * acc[1] + -0.5 * da * qd[0] * qd[0],
            ],
            [0.0; 2],
        )
    }
}

#[derive(Clone, Copy)]
struct PointingL {
    kp: f64,
    kd: [f64; 2],
}
impl InlineLaw for PointingL {
    #[inline(always)]
    fn eval(&self, at: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let (q, qd, rq) = (at.q, at.qd, at.rq);
        let (sd, cd) = shortest_diff(rq[0], q[0]).sin_cos();
        let (sp, cp) = q[1].sin_cos();
        let (ss, cs) = rq[1].sin_cos();
        (
            [
                self.kp * cs * cp * sd - self.kd[0] * qd[0],
                self.kp * (cp * ss - cd * cs * sp) - self.kd[1] * qd[1],
            ],
            [0.0; 2],
        )
    }
}

#[derive(Clone, Copy)]
struct AugmentedPdL {
    k: f64,
    kd: [f64; 2],
}
impl InlineLaw for AugmentedPdL {
    #[inline(always)]
    fn eval(&self, at: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let (q, qd, rv) = (at.q, at.qd, at.rv);
        let e = [shortest_diff(q[0], at.rq[0]), shortest_diff(q[1], at.rq[1])];
        let (a, da) = (at.k.a(q[1]), at.k.da(q[1]));
        let (g0, g1) = (da / (2.0 * a), -da / (2.0 * at.k.jy));
        let gamma = [g0 * (qd[0] * rv[1] + qd[1] * rv[0]), g1 * qd[0] * rv[0]];
        let m = [at.k.a(q[1]), at.k.jy];
        (
            std::array::from_fn(|i| {
                -self.k * e[i].sin() - self.kd[i] * (qd[i] - rv[i]) + m[i] * (at.ra[i] + gamma[i])
            }),
            [0.0; 2],
        )
    }
}

#[derive(Clone, Copy)]
struct GeometricFlatL {
    beta: f64,
    alpha: f64,
}
impl InlineLaw for GeometricFlatL {
    #[inline(always)]
    fn eval(&self, at: &At, _: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let q = at.q;
        let e = [shortest_diff(q[0], at.rq[0]), shortest_diff(q[1], at.rq[1])];
        let m = [at.k.a(q[1]), at.k.jy];
        (
            std::array::from_fn(|i| {
                m[i] * (at.ra[i] - self.beta * e[i] - self.alpha * (at.qd[i] - at.rv[i]))
            }),
            [0.0; 2],
        )
    }
}

#[derive(Clone, Copy)]
struct GeometricCurvedL {
    beta: f64,
    alpha: f64,
}
impl InlineLaw for GeometricCurvedL {
    #[inline(always)]
    fn eval(&self, at: &At, hint: &mut LogHint) -> ([f64; 2], [f64; 2]) {
        let (q, qd, rq, rv, ra) = (at.q, at.qd, at.rq, at.rv, at.ra);
        let (qc, rc) = (Config::new(q[0], q[1]), Config::new(rq[0], rq[1]));
        let l = log_warm(at.inertia, qc, rc, hint).unwrap();
        let (w, ff) = if rv != [0.0; 2] || ra != [0.0; 2] {
            let (a_r, da_r) = (at.k.a(rq[1]), at.k.da(rq[1]));
            let (g0, g1) = (da_r / (2.0 * a_r), -da_r / (2.0 * at.k.jy));
            let g = [g0 * (rv[0] * rv[1] + rv[1] * rv[0]), g1 * rv[0] * rv[0]];
            let acc = [ra[0] + g[0], ra[1] + g[1]];
            let w = transport_along_geodesic(at.inertia, rc, qc, rv).unwrap();
            let f = transport_along_geodesic(at.inertia, rc, qc, acc).unwrap();
            (w.vector, f.vector)
        } else {
            ([0.0; 2], [0.0; 2])
        };
        let m = [at.k.a(q[1]), at.k.jy];
        let v = l.velocity;
        (
            std::array::from_fn(|i| {
                m[i] * (self.beta * v[i] - self.alpha * (qd[i] - w[i]) + ff[i])
            }),
            [0.0; 2],
        )
    }
}

/// The hand-inlined loop of one law and reference: state, step count and warm start.
struct Inlined<L: InlineLaw, R: InlineRef> {
    law: L,
    r: R,
    k: Consts,
    inertia: Inertia,
    hint: LogHint,
    n: u64,
    x: [f64; 6],
}

impl<L: InlineLaw, R: InlineRef> Inlined<L, R> {
    fn new(law: L, r: R, inertia: Inertia, s0: State) -> Self {
        Self {
            law,
            r,
            k: Consts::of(&inertia),
            inertia,
            hint: LogHint::default(),
            n: 0,
            x: [s0.theta, s0.phi, s0.theta_dot, s0.phi_dot, 0.0, 0.0],
        }
    }

    /// The closed-loop right-hand side: reference, law, and the dynamics (13) with the
    /// library's formulas.
    #[inline(always)]
    fn rhs(&mut self, t: f64, x: &[f64; 6]) -> [f64; 6] {
        let (rq, rv, ra) = self.r.at(t);
        let at = At {
            k: &self.k,
            inertia: &self.inertia,
            q: [x[0], x[1]],
            qd: [x[2], x[3]],
            z: [x[4], x[5]],
            rq,
            rv,
            ra,
        };
        let (u, dz) = self.law.eval(&at, &mut self.hint);
        let k = &self.k;
        let (sp, cp) = x[1].sin_cos();
        let a = k.big_a + k.d * cp * cp;
        let da = -2.0 * k.d * sp * cp;
        [
            x[2],
            x[3],
            (u[0] - da * x[2] * x[3]) / a,
            (u[1] + 0.5 * da * x[2] * x[2]) / k.jy,
            dz[0],
            dz[1],
        ]
    }

    /// One RK4 step (the operation order of the library's RK4).
    #[inline(always)]
    fn step(&mut self) {
        let t = self.n as f64 * DT;
        let h = (self.n + 1) as f64 * DT - t;
        let x = self.x;
        let axpy = |a: f64, k: &[f64; 6]| -> [f64; 6] { std::array::from_fn(|i| x[i] + a * k[i]) };
        let k1 = self.rhs(t, &x);
        let k2 = self.rhs(t + 0.5 * h, &axpy(0.5 * h, &k1));
        let k3 = self.rhs(t + 0.5 * h, &axpy(0.5 * h, &k2));
        let k4 = self.rhs(t + h, &axpy(h, &k3));
        self.x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
        self.n += 1;
    }

    /// `steps` steps, compiled for this law and reference alone.
    #[inline(never)]
    fn run(&mut self, steps: u64) {
        for _ in 0..steps {
            self.step();
        }
    }
}

fn library(law: Law, r: Ref, inertia: Inertia, s0: State) -> Simulation {
    let control = ControlLoop {
        controller: controller(law),
        reference: Some(Arc::new(reference(r))),
        control_rate_hz: None,
    };
    Simulation::with_control(
        inertia,
        Method::Rk4 { dt: DT },
        control,
        Plant::default(),
        0.0,
        s0,
    )
    .unwrap()
}

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

fn quick<'a>(c: &'a mut Criterion, name: &str) -> Group<'a> {
    let mut g = c.benchmark_group(name);
    g.warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_millis(1500));
    g
}

/// The library and the inlined loop of one law and reference, side by side.
fn bench_pair<L: InlineLaw, R: InlineRef>(
    g: &mut Group<'_>,
    name: &str,
    law: Law,
    (r, rname, inline_r): (Ref, &str, R),
    inline_law: L,
    inertia: Inertia,
) {
    let s0 = State::new(0.3, -0.2, 0.0, 0.0);
    // The inlined loop is the same law: check it gives the library's bits.
    let mut sim = library(law, r, inertia, s0);
    let mut inl = Inlined::new(inline_law, inline_r, inertia, s0);
    let check_steps = if matches!(law, Law::GeometricCurved { .. }) {
        200
    } else {
        2_000
    };
    let mut worst = 0.0_f64;
    for _ in 0..check_steps {
        sim.advance().unwrap();
        inl.run(1);
        let s = sim.state().to_array();
        for i in 0..4 {
            worst = worst.max((s[i] - inl.x[i]).abs() / s[i].abs().max(1e-300));
        }
    }
    eprintln!(
        "{name}/{rname}: inlined vs library over {check_steps} steps: max rel diff {worst:e}"
    );
    // Batches of `batch` steps from the initial state, so every law is timed on its transient
    // (a loop left running settles on its target, where velocities decay into subnormals).
    let batch: u64 = match (law, rname) {
        (Law::GeometricCurved { .. }, "sinusoid") => 20,
        _ => 1_000,
    };
    g.throughput(Throughput::Elements(batch));
    let proto = library(law, r, inertia, s0);
    g.bench_function(format!("{name}/{rname}/library"), |b| {
        b.iter_batched_ref(
            || proto.clone(),
            |sim| {
                for _ in 0..batch {
                    sim.advance().unwrap();
                }
                black_box(sim.state().theta)
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function(format!("{name}/{rname}/library_with_sample"), |b| {
        b.iter_batched_ref(
            || proto.clone(),
            |sim| {
                for _ in 0..batch {
                    black_box(sim.step().unwrap());
                }
                black_box(sim.state().theta)
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function(format!("{name}/{rname}/library_steps"), |b| {
        b.iter_batched_ref(
            || proto.clone(),
            |sim| {
                sim.steps(batch, |s, _| {
                    black_box(s);
                    Ok::<_, SimError>(true)
                })
                .unwrap();
                black_box(sim.state().theta)
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function(format!("{name}/{rname}/inlined"), |b| {
        b.iter_batched_ref(
            || Inlined::new(inline_law, inline_r, inertia, s0),
            |inl| {
                inl.run(batch);
                black_box(inl.x[0])
            },
            BatchSize::SmallInput,
        )
    });
}

fn bench_law<L: InlineLaw>(
    g: &mut Group<'_>,
    name: &str,
    law: Law,
    inline_law: L,
    inertia: Inertia,
) {
    let Ref::Setpoint(sp) = SETPOINT else {
        unreachable!()
    };
    let Ref::Sinusoid {
        center,
        amplitude,
        frequency_hz,
        phase,
    } = SINUSOID
    else {
        unreachable!()
    };
    let sin = SinusoidR {
        center,
        amplitude,
        frequency_hz,
        phase,
    };
    bench_pair(
        g,
        name,
        law,
        (SETPOINT, "setpoint", SetpointR(sp)),
        inline_law,
        inertia,
    );
    bench_pair(
        g,
        name,
        law,
        (SINUSOID, "sinusoid", sin),
        inline_law,
        inertia,
    );
}

fn closed_loop_rk4(c: &mut Criterion) {
    let mut g = quick(c, "closed_loop_rk4");
    for (name, law, inertia) in laws() {
        let g = &mut g;
        match law {
            Law::None => bench_law(g, name, law, NoneL, inertia),
            Law::Constant(u) => bench_law(g, name, law, ConstantL(u), inertia),
            Law::Pid {
                kp,
                ki,
                kd,
                lim,
                unwrapped,
            } => bench_law(
                g,
                name,
                law,
                PidL {
                    kp,
                    ki,
                    kd,
                    lim,
                    unwrapped,
                },
                inertia,
            ),
            Law::ComputedTorque { kp, kd } => {
                bench_law(g, name, law, ComputedTorqueL { kp, kd }, inertia)
            }
            Law::Pointing { kp, kd } => bench_law(g, name, law, PointingL { kp, kd }, inertia),
            Law::AugmentedPd { k, kd } => bench_law(g, name, law, AugmentedPdL { k, kd }, inertia),
            Law::GeometricFlat { beta, alpha } => {
                bench_law(g, name, law, GeometricFlatL { beta, alpha }, inertia)
            }
            Law::GeometricCurved { beta, alpha } => {
                bench_law(g, name, law, GeometricCurvedL { beta, alpha }, inertia)
            }
        }
    }
    g.finish();
    let mut g = quick(c, "log_warm");
    let inertia = Inertia::figure10();
    let mut hint = LogHint::default();
    let r = Config::new(1.0, 0.5);
    let mut k = 0u64;
    g.bench_function("curved_setpoint", |b| {
        b.iter(|| {
            // A slowly moving q, as in a closed loop (warm start from the previous one).
            k += 1;
            let s = (k % 2000) as f64 * 1e-4;
            let q = Config::new(0.3 + s, -0.2 + 0.5 * s);
            black_box(
                log_warm(&inertia, black_box(q), r, &mut hint)
                    .unwrap()
                    .velocity,
            )
        })
    });
    g.finish();
}

fn torque(c: &mut Criterion) {
    let mut g = quick(c, "torque");
    for (name, law, inertia) in laws() {
        let ctl = controller(law);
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
    for (name, law, inertia) in laws() {
        if matches!(law, Law::GeometricCurved { .. }) {
            continue;
        }
        let r = if name == "pointing" {
            Reference::Direction(gimbald::reference::Direction::new(0.5, 0.3).unwrap())
        } else {
            reference(SINUSOID)
        };
        let control = ControlLoop {
            controller: controller(law),
            reference: Some(Arc::new(r)),
            control_rate_hz: None,
        };
        let sim = Simulation::with_control(
            inertia,
            Method::Rk4 { dt: DT },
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

/// The PD case: kp = kd = 4, ki = 0, from rest at (0, 0) to the setpoint (1, 0.5),
/// Figure 10 inertia, 10 s.
fn pd_sim(method: Method, r: Reference) -> Simulation {
    let control = ControlLoop {
        controller: Arc::new(Pid::new([4.0; 2], [0.0; 2], [4.0; 2]).unwrap()),
        reference: Some(Arc::new(r)),
        control_rate_hz: None,
    };
    Simulation::with_control(
        Inertia::figure10(),
        method,
        control,
        Plant::default(),
        0.0,
        State::default(),
    )
    .unwrap()
}

fn pd_setpoint() -> Reference {
    reference(SETPOINT)
}

/// Run `n` output intervals, recording every sample into `out` (cleared first).
/// `n` samples into `out`, through `Simulation::steps` as the session records them.
fn record(sim: &mut Simulation, n: usize, out: &mut Vec<Sample>) {
    out.clear();
    sim.steps(n as u64, |s, _| {
        out.push(*s);
        Ok::<_, SimError>(true)
    })
    .unwrap();
}

/// The Rust port of the plain C RK4 PD loop (`gcc -O2`, 64.4 ns/step on this machine in the
/// issue): the same system and law, arrays and scalars, nothing recorded. The wrap of the error
/// is the C one, `e - 2 pi floor((e + pi) / (2 pi))`.
#[inline(never)]
fn c_port_pd_rk4(steps: u64, x0: [f64; 4]) -> [f64; 4] {
    // Figure 10 inertia: iz = 2, jx = 1, jy = 4, jz = 2: A = iz + jx = 3, D = jz - jx = 1.
    let (big_a, d, jy) = (3.0, 1.0, 4.0);
    let (kp, kd) = (4.0, 4.0);
    let (r0, r1) = (1.0, 0.5);
    let h = DT;
    fn wrap(e: f64) -> f64 {
        e - TAU * ((e + std::f64::consts::PI) / TAU).floor()
    }
    let f = |x: &[f64; 4]| -> [f64; 4] {
        let u0 = -kp * wrap(x[0] - r0) - kd * x[2];
        let u1 = -kp * wrap(x[1] - r1) - kd * x[3];
        let (s, c) = x[1].sin_cos();
        let a = big_a + d * c * c;
        let da = -2.0 * d * s * c;
        [
            x[2],
            x[3],
            (u0 - da * x[2] * x[3]) / a,
            (u1 + 0.5 * da * x[2] * x[2]) / jy,
        ]
    };
    let mut x = x0;
    for _ in 0..steps {
        let k1 = f(&x);
        let mut y = [0.0; 4];
        for i in 0..4 {
            y[i] = x[i] + 0.5 * h * k1[i];
        }
        let k2 = f(&y);
        for i in 0..4 {
            y[i] = x[i] + 0.5 * h * k2[i];
        }
        let k3 = f(&y);
        for i in 0..4 {
            y[i] = x[i] + h * k3[i];
        }
        let k4 = f(&y);
        for i in 0..4 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

fn max_state_error(a: &[Sample], b: &[Sample]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| {
            let (x, y) = (x.state.to_array(), y.state.to_array());
            (0..4).map(move |i| (x[i] - y[i]).abs())
        })
        .fold(0.0, f64::max)
}

fn pd_10s(c: &mut Criterion) {
    let mut g = c.benchmark_group("pd_10s");
    g.sample_size(20);
    let mut out = Vec::with_capacity(10_000);
    g.bench_function("rk4_dt1e-3_10000_samples", |b| {
        b.iter(|| {
            let mut sim = pd_sim(Method::Rk4 { dt: DT }, pd_setpoint());
            record(&mut sim, 10_000, &mut out);
            black_box(out.last().unwrap().state.theta)
        })
    });
    g.bench_function("c_port_rk4_dt1e-3", |b| {
        b.iter(|| black_box(c_port_pd_rk4(black_box(10_000), [0.0; 4])))
    });
    // The C port and the library solve the same problem (they differ by the wrap's rounding).
    let mut sim = pd_sim(Method::Rk4 { dt: DT }, pd_setpoint());
    record(&mut sim, 10_000, &mut out);
    let cx = c_port_pd_rk4(10_000, [0.0; 4]);
    let lx = out.last().unwrap().state.to_array();
    eprintln!(
        "pd_10s: C port vs library at 10 s: max |diff| {:e}",
        (0..4).map(|i| (cx[i] - lx[i]).abs()).fold(0.0, f64::max)
    );

    let dopri = |tol: f64| Method::Dopri5 {
        dt: 0.01,
        rtol: tol,
        atol: tol,
    };
    let mut truth = Vec::new();
    record(&mut pd_sim(dopri(1e-13), pd_setpoint()), 1_000, &mut truth);
    let mut sim = pd_sim(dopri(1e-9), pd_setpoint());
    let mut got = Vec::new();
    record(&mut sim, 1_000, &mut got);
    eprintln!(
        "pd_10s dopri5 rtol=atol=1e-9, 1000 outputs: max state error vs rtol=atol=1e-13 {:e}, \
         end error {:e}; {:?}",
        max_state_error(&got, &truth),
        max_state_error(&got[999..], &truth[999..]),
        sim.stats()
    );
    let mut out = Vec::with_capacity(1_000);
    g.bench_function("dopri5_rtol1e-9_1000_samples", |b| {
        b.iter(|| {
            let mut sim = pd_sim(dopri(1e-9), pd_setpoint());
            record(&mut sim, 1_000, &mut out);
            black_box(out.last().unwrap().state.theta)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("pd_sinusoid_100s");
    g.sample_size(10);
    let sinus = || {
        Reference::Sinusoid(Sinusoid::new([0.0, 0.0], [1.0, 0.5], [0.1, 0.05], [0.0; 2]).unwrap())
    };
    let mut truth = Vec::new();
    record(&mut pd_sim(dopri(1e-13), sinus()), 10_000, &mut truth);
    let mut sim = pd_sim(dopri(1e-9), sinus());
    let mut got = Vec::new();
    record(&mut sim, 10_000, &mut got);
    eprintln!(
        "pd_sinusoid_100s dopri5 rtol=atol=1e-9, 10000 outputs: max state error vs 1e-13 {:e}; {:?}",
        max_state_error(&got, &truth),
        sim.stats()
    );
    let mut out = Vec::with_capacity(10_000);
    g.bench_function("dopri5_rtol1e-9_10000_samples", |b| {
        b.iter(|| {
            let mut sim = pd_sim(dopri(1e-9), sinus());
            record(&mut sim, 10_000, &mut out);
            black_box(out.last().unwrap().state.theta)
        })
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
    targets = closed_loop_rk4, pd_10s, torque, closed_loop_10s
}
criterion_main!(benches);
