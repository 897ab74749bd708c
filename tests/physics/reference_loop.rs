//! The optimized closed loop against a straightforward implementation of the same loop, kept
//! here: every controller behind `dyn Controller`, the reference sampled and the controller
//! evaluated afresh in every stage, the recorded torque and reference from one more evaluation
//! at the output instant, and the library's integrators (`rk4_step`, `Dopri5`,
//! `implicit_midpoint_step`) used as plain functions. The loop semantics are those of
//! docs/theory.md section 11.4 and the plant protocol of `gimbald::plant`:
//!
//! * continuous control: x = (q, qdot, z) with the controller inside every stage on the true
//!   state; z integrates `integral_rate`; controller scratch (warm starts) carries over from one
//!   evaluation to the next and the recorded torque is evaluated on a copy of it;
//! * sampled control: once per period the sensor measures, the controller runs once, its torque
//!   is held and the integral advances by forward Euler over the period; DOPRI5 restarts there;
//! * friction: the stick/slip mode is set before the first step and updated after every output
//!   interval from the applied torque at the new state; DOPRI5 restarts when that changes
//!   anything;
//! * a controller or reference change restarts DOPRI5 (and zeroes the integral on a controller
//!   change).
//!
//! The simulation must give the same bits: states, times, recorded torques, references and
//! measured states of every sample, and the step statistics.

use std::sync::Arc;

use gimbald::control::{
    AugmentedPd, ComputedTorque, ConstantTorque, ControlContext, Controller, DerivativeMode,
    GeometricPd, GeometricPdFlat, NoControl, Pid, Pointing, RefSample, Scratch,
};
use gimbald::model::{Inertia, State};
use gimbald::plant::{Disturbance, Friction, Plant, Sensor, StickSlip, TorqueLimit};
use gimbald::reference::{Direction, Reference, Samples, Setpoint, Sinusoid, Waypoint, Waypoints};
use gimbald::sim::{
    ControlLoop, Dopri5, MAX_INTERNAL_STEPS_PER_INTERVAL, Method, Sample, SimError, Simulation,
    StepStats, implicit_midpoint_step, rk4_step,
};

/// The straightforward loop.
struct Straight {
    inertia: Inertia,
    method: Method,
    controller: Arc<dyn Controller>,
    reference: Option<Reference>,
    plant: Plant,
    /// Output intervals per control period, and the period (sampled mode).
    sampled: Option<(u64, f64)>,
    t0: f64,
    n: u64,
    state: State,
    integral: [f64; 2],
    scratch: Scratch,
    stick: StickSlip,
    held: [f64; 2],
    held_ref: RefSample,
    measured: State,
    measurements: u64,
    next_update: u64,
    dopri: Option<Dopri5<6>>,
    stats: StepStats,
}

fn x6(s: &State, z: [f64; 2]) -> [f64; 6] {
    [s.theta, s.phi, s.theta_dot, s.phi_dot, z[0], z[1]]
}

impl Straight {
    fn new(
        inertia: Inertia,
        method: Method,
        controller: Arc<dyn Controller>,
        reference: Option<Reference>,
        plant: Plant,
        rate: Option<f64>,
        s0: State,
    ) -> Self {
        let dt = method.dt();
        let sampled = rate.map(|f| {
            let period = 1.0 / f;
            ((period / dt).round() as u64, period)
        });
        let dopri = match method {
            Method::Dopri5 { rtol, atol, .. } => {
                Some(Dopri5::new(0.0, x6(&s0, [0.0; 2]), rtol, atol))
            }
            _ => None,
        };
        let mut me = Self {
            inertia,
            method,
            controller,
            reference,
            plant,
            sampled,
            t0: 0.0,
            n: 0,
            state: s0,
            integral: [0.0; 2],
            scratch: Scratch::default(),
            stick: StickSlip::default(),
            held: [0.0; 2],
            held_ref: RefSample::default(),
            measured: s0,
            measurements: 0,
            next_update: 0,
            dopri,
            stats: StepStats::default(),
        };
        if me.sampled.is_some() {
            me.control_update(0, 0.0);
        }
        if me.plant.friction.is_some() {
            let u = me.actuator(0.0, &me.state.clone());
            let applied = me.plant.applied_torque(0.0, u);
            let mut s = me.state;
            me.stick =
                me.plant
                    .update_stick(&inertia, None, &mut s, applied, &StickSlip::default());
            me.state = s;
        }
        me.restart(0.0);
        me
    }

    fn restart(&mut self, t: f64) {
        let x = x6(&self.state, self.integral);
        if let Some(d) = &mut self.dopri {
            d.restart(t, x);
        }
    }

    fn time(&self) -> f64 {
        self.t0 + self.n as f64 * self.method.dt()
    }

    fn sample_ref(&self, t: f64, q: [f64; 2]) -> RefSample {
        self.reference
            .as_ref()
            .map_or(RefSample::default(), |r| r.sample(t, q))
    }

    fn control_update(&mut self, n: u64, t: f64) {
        let (m, period) = self.sampled.unwrap();
        let measured = self.plant.measure(&self.state, self.measurements);
        self.measurements += 1;
        let r = self.sample_ref(t, [measured.theta, measured.phi]);
        let ctx = ControlContext {
            t,
            measured: &measured,
            reference: &r,
            inertia: &self.inertia,
            integral: self.integral,
        };
        let u = self
            .controller
            .torque_with(&ctx, &mut self.scratch)
            .unwrap();
        let rate = self.controller.integral_rate(&ctx);
        self.integral = [
            self.integral[0] + rate[0] * period,
            self.integral[1] + rate[1] * period,
        ];
        self.held = u;
        self.held_ref = r;
        self.measured = measured;
        self.next_update = n + m;
    }

    /// The controller's torque at (t, s) on a copy of the scratch.
    fn actuator(&self, t: f64, s: &State) -> [f64; 2] {
        if self.sampled.is_some() {
            return self.held;
        }
        let r = self.sample_ref(t, [s.theta, s.phi]);
        let ctx = ControlContext {
            t,
            measured: s,
            reference: &r,
            inertia: &self.inertia,
            integral: self.integral,
        };
        let mut scratch = self.scratch;
        self.controller.torque_with(&ctx, &mut scratch).unwrap()
    }

    fn step(&mut self) -> Sample {
        let dt = self.method.dt();
        let (n, t) = (self.n, self.time());
        let t1 = self.t0 + (n + 1) as f64 * dt;
        if self.sampled.is_some() && n >= self.next_update {
            self.control_update(n, t);
            self.restart(t);
        }
        let sampled = self.sampled.is_some();
        let (held, stick) = (self.held, self.stick);
        let mut scratch = self.scratch;
        let controller = self.controller.clone();
        let (inertia, plant, reference) = (self.inertia, &self.plant, &self.reference);
        let mut f = |tt: f64, x: &[f64; 6]| -> [f64; 6] {
            let s = State::new(x[0], x[1], x[2], x[3]);
            let (u_c, dz) = if sampled {
                (held, [0.0; 2])
            } else {
                let r = reference
                    .as_ref()
                    .map_or(RefSample::default(), |r| r.sample(tt, [s.theta, s.phi]));
                let ctx = ControlContext {
                    t: tt,
                    measured: &s,
                    reference: &r,
                    inertia: &inertia,
                    integral: [x[4], x[5]],
                };
                let u = controller.torque_with(&ctx, &mut scratch).unwrap();
                (u, controller.integral_rate(&ctx))
            };
            let u = plant.applied_torque(tt, u_c);
            let d = plant.derivative(&inertia, &s, u, &stick);
            [d.theta, d.phi, d.theta_dot, d.phi_dot, dz[0], dz[1]]
        };
        let x0 = x6(&self.state, self.integral);
        let x1 = match self.method {
            Method::Rk4 { .. } => {
                self.stats.steps += 1;
                self.stats.evaluations += 4;
                rk4_step(&mut f, t, &x0, t1 - t)
            }
            Method::ImplicitMidpoint { .. } => {
                let (x, it) = implicit_midpoint_step(&mut f, t, &x0, t1 - t, 1e-15, 100).unwrap();
                self.stats.steps += 1;
                self.stats.evaluations += u64::from(it) + 1;
                x
            }
            Method::Dopri5 { .. } => self
                .dopri
                .as_mut()
                .unwrap()
                .advance_to(&mut f, t1, MAX_INTERNAL_STEPS_PER_INTERVAL)
                .unwrap(),
        };
        if !sampled {
            self.scratch = scratch;
            self.integral = [x1[4], x1[5]];
        }
        let prev = self.state;
        let mut next = State::new(x1[0], x1[1], x1[2], x1[3]);
        if self.plant.friction.is_some() {
            let u = self.actuator(t1, &next);
            let applied = self.plant.applied_torque(t1, u);
            let before = (self.stick, next);
            self.stick =
                self.plant
                    .update_stick(&inertia, Some(&prev), &mut next, applied, &self.stick);
            self.state = next;
            if (self.stick, next) != before {
                self.restart(t1);
            }
        }
        self.state = next;
        self.n += 1;
        self.record(t1)
    }

    fn record(&self, t: f64) -> Sample {
        let s = self.state;
        let (u, r, measured) = if self.sampled.is_some() {
            (self.held, self.held_ref, self.measured)
        } else {
            (
                self.actuator(t, &s),
                self.sample_ref(t, [s.theta, s.phi]),
                s,
            )
        };
        Sample {
            t,
            state: s,
            torque: self.plant.saturate(u),
            control: Some(gimbald::sim::SampleControl {
                reference: self
                    .reference
                    .as_ref()
                    .map(|_| [r.q[0], r.q[1], r.qdot[0], r.qdot[1]]),
                measured: (measured != s).then_some(measured),
            }),
        }
    }

    fn set_reference(&mut self, reference: Option<Reference>) {
        self.reference = reference;
        self.resync();
    }

    fn set_controller(&mut self, controller: Arc<dyn Controller>) {
        self.controller = controller;
        self.integral = [0.0; 2];
        self.resync();
    }

    fn resync(&mut self) {
        let t = self.time();
        if let Some((m, _)) = self.sampled {
            self.control_update(self.next_update.saturating_sub(m), t);
        }
        self.restart(t);
    }
}

/// Every number of a sample, as bits.
fn bits(s: &Sample) -> Vec<u64> {
    let mut v = vec![s.t.to_bits()];
    v.extend(s.state.to_array().map(f64::to_bits));
    v.extend(s.torque.map(f64::to_bits));
    if let Some(c) = &s.control {
        v.push(1);
        if let Some(r) = c.reference {
            v.push(2);
            v.extend(r.map(f64::to_bits));
        }
        if let Some(m) = c.measured {
            v.push(3);
            v.extend(m.to_array().map(f64::to_bits));
        }
    }
    v
}

/// A change applied to both loops after a number of output intervals.
#[derive(Clone)]
enum Change {
    Reference(Option<Reference>),
    Controller(Arc<dyn Controller>),
}

struct Case {
    name: String,
    inertia: Inertia,
    method: Method,
    controller: Arc<dyn Controller>,
    reference: Option<Reference>,
    plant: Plant,
    rate: Option<f64>,
    s0: State,
    steps: usize,
    change: Option<(usize, Change)>,
}

fn check(case: Case) {
    let control = ControlLoop {
        controller: case.controller.clone(),
        reference: case.reference.clone().map(Arc::new),
        control_rate_hz: case.rate,
    };
    let mut sim = Simulation::with_control(
        case.inertia,
        case.method,
        control,
        case.plant.clone(),
        0.0,
        case.s0,
    )
    .unwrap();
    let mut straight = Straight::new(
        case.inertia,
        case.method,
        case.controller.clone(),
        case.reference.clone(),
        case.plant.clone(),
        case.rate,
        case.s0,
    );
    assert_eq!(
        bits(&straight.record(0.0))[1..7],
        bits(&Sample {
            t: 0.0,
            state: *sim.state(),
            torque: sim.current_torque(),
            control: None
        })[1..7],
        "{}: initial state and torque",
        case.name
    );
    let mut batched = sim.clone();
    let mut samples = Vec::with_capacity(case.steps);
    let mut change = case.change;
    let batched_change = change.clone();
    for k in 0..case.steps {
        if let Some((at, _)) = &change
            && *at == k
        {
            match change.take().unwrap().1 {
                Change::Reference(r) => {
                    sim.set_reference(r.clone()).unwrap();
                    straight.set_reference(r);
                }
                Change::Controller(c) => {
                    sim.set_controller(c.clone()).unwrap();
                    straight.set_controller(c);
                }
            }
        }
        let a = sim
            .step()
            .unwrap_or_else(|e| panic!("{}: step {k}: {e}", case.name));
        let b = straight.step();
        samples.push(bits(&a));
        assert_eq!(
            bits(&a),
            bits(&b),
            "{}: sample {k} differs:\n  sim      {a:?}\n  straight {b:?}",
            case.name
        );
        assert_eq!(
            sim.current_torque().map(f64::to_bits),
            a.torque.map(f64::to_bits),
            "{}: current torque after sample {k}",
            case.name
        );
    }
    let expected = match case.method {
        Method::Dopri5 { .. } => straight.dopri.as_ref().unwrap().stats(),
        _ => straight.stats,
    };
    assert_eq!(sim.stats(), expected, "{}: step statistics", case.name);
    // The same intervals through `Simulation::steps` (the batch the session and the sweeps
    // use), in batches of assorted sizes up to the change and after it: the same samples, bit
    // for bit, and the same statistics; a sink that stops ends the batch after that interval.
    let mut got = Vec::with_capacity(case.steps);
    let sizes = [1u64, 2, 5, 16, 37, 100];
    let mut change = batched_change;
    let mut b = 0;
    while got.len() < case.steps {
        let k = got.len();
        if let Some((at, _)) = &change
            && *at == k
        {
            match change.take().unwrap().1 {
                Change::Reference(r) => batched.set_reference(r).unwrap(),
                Change::Controller(c) => batched.set_controller(c).unwrap(),
            }
        }
        let until = change.as_ref().map_or(case.steps, |(at, _)| *at);
        let ask = sizes[b % sizes.len()].min((until - k) as u64);
        // Every third batch is stopped by its sink after its first interval.
        let stop_early = b % 3 == 2;
        b += 1;
        let done = batched
            .steps(ask, |smp, _| {
                got.push(bits(smp));
                Ok::<_, SimError>(!stop_early)
            })
            .unwrap_or_else(|e| panic!("{}: steps from {k}: {e}", case.name));
        assert_eq!(done, if stop_early { 1 } else { ask }, "{}", case.name);
    }
    for (k, (a, b)) in samples.iter().zip(&got).enumerate() {
        assert_eq!(a, b, "{}: batched sample {k} differs", case.name);
    }
    assert_eq!(
        batched.stats(),
        expected,
        "{}: batched statistics",
        case.name
    );
    assert_eq!(
        batched.state().to_array().map(f64::to_bits),
        sim.state().to_array().map(f64::to_bits),
        "{}",
        case.name
    );
}

fn sinusoid() -> Reference {
    Reference::Sinusoid(Sinusoid::new([0.1, -0.2], [0.5, 0.2], [0.2, 0.1], [0.3, 0.0]).unwrap())
}

fn setpoint() -> Reference {
    Reference::Setpoint(Setpoint::new(1.0, 0.5).unwrap())
}

/// The controllers; `clamp` puts the PID's anti-windup limit where the loop reaches it (a
/// right-hand side that switches, on which the implicit midpoint's fixed point does not settle).
fn controllers(flat: &Inertia, clamp: bool) -> Vec<(&'static str, Arc<dyn Controller>, Inertia)> {
    let fig10 = Inertia::figure10();
    let limit = if clamp {
        [0.05, 1.0]
    } else {
        [f64::INFINITY; 2]
    };
    let pid = Pid::new([4.0, 3.0], [0.5, 0.7], [4.0, 3.5])
        .unwrap()
        .with_integral_limit(limit)
        .unwrap();
    vec![
        ("none", Arc::new(NoControl), fig10),
        (
            "constant_torque",
            Arc::new(ConstantTorque::new([0.1, -0.05]).unwrap()),
            fig10,
        ),
        ("pid", Arc::new(pid.clone()), fig10),
        (
            "pid_unwrapped",
            Arc::new(pid.clone().with_unwrapped(true)),
            fig10,
        ),
        (
            "pid_on_measurement",
            Arc::new(pid.with_derivative(DerivativeMode::OnMeasurement)),
            fig10,
        ),
        (
            "computed_torque",
            Arc::new(ComputedTorque::new([4.0, 9.0], [2.0, 6.0]).unwrap()),
            fig10,
        ),
        (
            "pointing",
            Arc::new(Pointing::new(4.0, [3.0, 2.0]).unwrap()),
            fig10,
        ),
        (
            "augmented_pd",
            Arc::new(AugmentedPd::new(4.0, [3.0, 2.5]).unwrap()),
            fig10,
        ),
        (
            "geometric_pd_flat",
            Arc::new(GeometricPdFlat::new(4.0, 3.0).unwrap()),
            *flat,
        ),
        (
            "geometric_pd",
            Arc::new(GeometricPd::new(4.0, 4.0).unwrap()),
            fig10,
        ),
    ]
}

fn methods() -> [Method; 3] {
    [
        Method::Rk4 { dt: 1e-2 },
        Method::Dopri5 {
            dt: 1e-2,
            rtol: 1e-9,
            atol: 1e-9,
        },
        Method::ImplicitMidpoint { dt: 1e-2 },
    ]
}

#[test]
fn optimized_closed_loop_is_bit_identical_to_the_straightforward_loop() {
    let flat = Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap();
    let s0 = State::new(0.3, -0.2, 0.1, -0.05);
    for method in methods() {
        let clamp = !matches!(method, Method::ImplicitMidpoint { .. });
        for (name, controller, inertia) in controllers(&flat, clamp) {
            let mut refs = vec![("setpoint", setpoint()), ("sinusoid", sinusoid())];
            if name == "pointing" {
                refs.push((
                    "direction",
                    Reference::Direction(Direction::new(0.5, 0.3).unwrap()),
                ));
            }
            for (rname, reference) in refs {
                {
                    let steps = if name == "geometric_pd" { 60 } else { 300 };
                    check(Case {
                        name: format!("{name}/{rname}/{}", method.name()),
                        inertia,
                        method,
                        controller: controller.clone(),
                        reference: Some(reference.clone()),
                        plant: Plant::default(),
                        rate: None,
                        s0,
                        steps,
                        change: None,
                    });
                }
            }
        }
    }
}

#[test]
fn optimized_closed_loop_is_bit_identical_with_plant_options_sampling_and_changes() {
    let fig10 = Inertia::figure10();
    let s0 = State::new(0.3, -0.2, 0.0, 0.0);
    let pid_with = |limit: f64| -> Arc<dyn Controller> {
        Arc::new(
            Pid::new([6.0, 5.0], [1.0, 1.0], [3.0, 3.0])
                .unwrap()
                .with_integral_limit([limit; 2])
                .unwrap(),
        )
    };
    let waypoints = Reference::Waypoints(
        Waypoints::new(vec![
            Waypoint {
                q: [1.0, 0.5],
                hold: 1.0,
            },
            Waypoint {
                q: [-0.5, 0.2],
                hold: 1.0,
            },
        ])
        .unwrap(),
    );
    let samples = Reference::Samples(
        Samples::new(
            vec![0.0, 0.7, 1.5, 2.2],
            vec![0.0, 0.6, 0.2, 1.0],
            vec![0.0, -0.3, 0.4, 0.1],
        )
        .unwrap(),
    );
    let saturated = Plant {
        torque_limit: Some(TorqueLimit::new([0.8, 0.6]).unwrap()),
        disturbance: Disturbance::sinusoid([0.2, 0.1], [1.5, 0.7], [0.0, 1.0]).unwrap(),
        ..Default::default()
    };
    let friction = Plant {
        friction: Some(Friction::new([0.05, 0.05], [0.3, 0.3], [0.4, 0.4]).unwrap()),
        ..Default::default()
    };
    let sensor = Plant {
        sensor: Some(Sensor::new(1e-3, 1e-2, Some(4096), 11).unwrap()),
        disturbance: Disturbance::constant([0.05, -0.02]).unwrap(),
        ..Default::default()
    };
    let flat = Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap();
    for method in methods() {
        let m = method.name();
        let pid = match method {
            Method::ImplicitMidpoint { .. } => pid_with(f64::INFINITY),
            _ => pid_with(0.2),
        };
        let cases = [
            (
                "waypoints",
                pid.clone(),
                waypoints.clone(),
                Plant::default(),
                None,
                None,
            ),
            (
                "samples",
                pid.clone(),
                samples.clone(),
                Plant::default(),
                None,
                None,
            ),
            (
                "saturated",
                pid.clone(),
                sinusoid(),
                saturated.clone(),
                None,
                None,
            ),
            (
                "friction",
                pid.clone(),
                setpoint(),
                friction.clone(),
                None,
                None,
            ),
            (
                "sampled",
                pid.clone(),
                setpoint(),
                sensor.clone(),
                Some(20.0),
                None,
            ),
            (
                "reference_change",
                pid.clone(),
                sinusoid(),
                Plant::default(),
                None,
                Some((70, Change::Reference(Some(setpoint())))),
            ),
            (
                "controller_change",
                pid.clone(),
                sinusoid(),
                Plant::default(),
                None,
                Some((
                    90,
                    Change::Controller(Arc::new(AugmentedPd::new(4.0, [3.0, 2.5]).unwrap())),
                )),
            ),
            (
                "sampled_reference_change",
                pid.clone(),
                sinusoid(),
                sensor.clone(),
                Some(25.0),
                Some((37, Change::Reference(Some(setpoint())))),
            ),
            (
                "curved_waypoints",
                Arc::new(GeometricPd::new(4.0, 4.0).unwrap()) as Arc<dyn Controller>,
                waypoints.clone(),
                Plant::default(),
                None,
                None,
            ),
            (
                "flat_samples_change",
                Arc::new(GeometricPdFlat::new(4.0, 3.0).unwrap()) as Arc<dyn Controller>,
                samples.clone(),
                saturated.clone(),
                None,
                Some((50, Change::Reference(Some(sinusoid())))),
            ),
        ];
        for (name, controller, reference, plant, rate, change) in cases {
            let inertia = if name.starts_with("flat") {
                flat
            } else {
                fig10
            };
            check(Case {
                name: format!("{name}/{m}"),
                inertia,
                method,
                controller,
                reference: Some(reference),
                plant,
                rate,
                s0,
                steps: if name.starts_with("curved") { 150 } else { 300 },
                change,
            });
        }
    }
}

#[test]
fn open_loop_inputs_in_the_closed_loop_are_bit_identical_without_a_reference() {
    // `none` and `constant_torque` need no reference: the loop then samples none.
    let s0 = State::new(0.3, -0.2, 0.4, 0.1);
    for method in methods() {
        for (name, c) in [
            ("none", Arc::new(NoControl) as Arc<dyn Controller>),
            (
                "constant",
                Arc::new(ConstantTorque::new([0.2, 0.1]).unwrap()),
            ),
        ] {
            check(Case {
                name: format!("{name}/no_reference/{}", method.name()),
                inertia: Inertia::figure10(),
                method,
                controller: c,
                reference: None,
                plant: Plant {
                    torque_limit: Some(TorqueLimit::new([0.15, 0.15]).unwrap()),
                    ..Default::default()
                },
                rate: None,
                s0,
                steps: 300,
                change: None,
            });
        }
    }
}
