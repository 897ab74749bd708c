//! The closed loop: controller + reference + realism options around the mechanism.
//!
//! ODE state x = (theta, phi, thetadot, phidot, z_theta, z_phi), z being the controller's integral
//! states. Two execution modes:
//! * continuous (default): the controller is evaluated inside every integrator stage on the true
//!   state, so results match an ODE solver to its tolerance;
//! * sampled (`control_rate_hz`): every control period (a whole number of output intervals) the
//!   sensor model measures the state, the controller runs once and its torque is held (zero-order
//!   hold); its integral states advance by forward Euler over the period, as firmware does.
//!
//! Friction's stick/slip mode is discrete state, updated after each output interval (see
//! [`crate::plant`]); an adaptive integrator restarts whenever the right-hand side jumps (control
//! update, stick/slip transition, controller or reference change).

//!
//! The hot path ([`Closed::step`]) is compiled per controller type ([`Law`], [`StageLaw`]), and
//! its common case (continuous control without friction on RK4 or DOPRI5) in a function of its
//! own, `continuous`, apart from sampled control, friction and the implicit midpoint, compiled
//! once more for a setpoint reference (`SP`: its zero velocity and acceleration are constants in
//! the law's arithmetic, and its finiteness checks fold away; 4-13% of a step): no
//! virtual call per stage, the torque and the integral rate from one evaluation. Per interval it
//! hoists what the stages share (the plant's options, whether the reference depends on time
//! alone, so that stages at the same time share one reference sample; the law's memo of what
//! it derives from the reference lives across a batch). Each stage evaluates sin phi and cos
//! phi once for the law and the dynamics, and samples no reference for a law that ignores it.
//! In continuous control the loop is evaluated once at the new instant: that evaluation gives
//! the sample's torque and reference and is the next interval's first stage (RK4's k1, the
//! implicit midpoint's predictor), so nothing is evaluated twice. Nothing is allocated or
//! cloned per step; a failed step commits nothing. Batches of intervals ([`Closed::run`],
//! behind `Simulation::steps`) run that common case in one loop compiled per controller and
//! caller, so no result or sample is returned and copied between intervals.
//!
//! Why one file of some 1,000 lines: the continuous and sampled modes, the stage evaluation and
//! the live changes all work on the private loop state (`LoopState`) whose copy-and-commit
//! discipline makes a failed step change nothing; split apart, that state and its invariants
//! would have to become crate-visible.

use std::sync::Arc;

use super::error::{LoopError, SimError};
use super::method::{MAX_INTERNAL_STEPS_PER_INTERVAL, Method};
use super::stepper::{Flow, Stages, Stepper};
use crate::control::{
    ControlContext, ControlError, Controller, Law, RefSample, Scratch, StageLaw, TrackingError,
    pointing_error_angle, tracking_error,
};
use crate::model::{Inertia, State, state_derivative_with};
use crate::ode::{OdeError, StepStats, rk4_step};
use crate::plant::{Disturbance, Plant, StickSlip};
use crate::reference::{Preimage, Reference};

/// Controller, reference and execution rate of a closed loop.
#[derive(Debug, Clone)]
pub struct ControlLoop {
    /// The feedback law.
    pub controller: Arc<dyn Controller>,
    /// The desired motion (required by every controller except `none` and `constant_torque`).
    pub reference: Option<Arc<Reference>>,
    /// Sampled-data rate, Hz (`None`: continuous).
    pub control_rate_hz: Option<f64>,
}

/// What the loop is doing at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlReport {
    /// Actuator torque after saturation (without disturbance), N m.
    pub torque: [f64; 2],
    /// Disturbance torque, N m.
    pub disturbance: [f64; 2],
    /// The reference sample the controller uses (None without a reference).
    pub reference: Option<RefSample>,
    /// For a direction reference, which preimage configuration was chosen.
    pub preimage: Option<Preimage>,
    /// The state the controller sees (the true state unless a sensor model is on).
    pub measured: State,
    /// Tracking error of the measured state against the reference.
    pub tracking: Option<TrackingError>,
    /// Angle between the true LOS and the target direction (direction references), rad.
    pub pointing_error: Option<f64>,
    /// The controller's potential energy where it has one, J.
    pub potential: Option<f64>,
    /// The controller's integral states.
    pub integral: [f64; 2],
    /// For the geometric PD: the state is on (or within tolerance of) the cut locus of the
    /// reference, where the log map is multi-valued and a documented tie-break applies.
    pub on_cut_locus: Option<bool>,
}

/// The mutable part of the loop besides the integrator.
#[derive(Debug, Clone, Copy)]
struct LoopState {
    integral: [f64; 2],
    stick: StickSlip,
    held: [f64; 2],
    held_ref: (RefSample, Option<Preimage>),
    measured: State,
    measurements: u64,
    next_update: u64,
    scratch: Scratch,
}

/// The continuous loop evaluated at the current instant (t_n, x_n): the controller's torque,
/// the reference, the right-hand side there, and the scratch after that evaluation.
#[derive(Debug, Clone, Copy)]
struct Here {
    u: [f64; 2],
    k: [f64; 6],
}

/// What a sample records of the loop at the end of an interval.
#[derive(Debug, Clone, Copy)]
pub(super) struct Recorded {
    /// The actuator torque (saturated), N m.
    pub(super) torque: [f64; 2],
    /// The reference the controller used, if the loop has one.
    pub(super) reference: Option<RefSample>,
    /// The measured state, when it differs from the true one.
    pub(super) measured: Option<State>,
}

/// Everything that changes as the loop runs.
#[derive(Debug, Clone)]
struct Run {
    ls: LoopState,
    stepper: Stepper<6>,
    /// The loop at the current instant, when known (continuous control).
    here: Option<Here>,
    /// The scratch after that evaluation (laws with [`StageLaw::USES_SCRATCH`]).
    here_scratch: Scratch,
}

/// The closed-loop machinery owned by a [`super::Simulation`].
#[derive(Debug, Clone)]
pub(super) struct Closed {
    pub(super) control: ControlLoop,
    pub(super) plant: Plant,
    /// The controller by concrete type (the hot path's dispatch).
    law: Law,
    /// Output intervals per control period (sampled mode).
    period_steps: Option<u64>,
    period: f64,
    run: Run,
}

/// The loop's configuration, borrowed for one operation.
struct Cfg<'a> {
    control: &'a ControlLoop,
    plant: &'a Plant,
    period_steps: Option<u64>,
    period: f64,
}

/// One output interval [t, t1] (index n -> n + 1) and whether its sample is wanted.
struct Interval<'a> {
    inertia: &'a Inertia,
    n: u64,
    t: f64,
    t1: f64,
    record: bool,
}

impl Cfg<'_> {
    /// The reference is a setpoint: the continuous loop is compiled for it (`SP`).
    fn setpoint(&self) -> bool {
        matches!(
            self.control.reference.as_deref(),
            Some(Reference::Setpoint(_))
        )
    }

    fn sample_reference(&self, t: f64, q: [f64; 2]) -> (RefSample, Option<Preimage>) {
        match &self.control.reference {
            Some(r) => r.sample_with_preimage(t, q),
            None => (RefSample::default(), None),
        }
    }

    /// One sampled-data control update at output index `n`, time `t`.
    fn control_update(
        &self,
        inertia: &Inertia,
        ls: &mut LoopState,
        n: u64,
        t: f64,
        state: &State,
    ) -> Result<(), SimError> {
        let measured = self.plant.measure(state, ls.measurements);
        ls.measurements += 1;
        let (r, pre) = self.sample_reference(t, [measured.theta, measured.phi]);
        let ctx = ControlContext {
            t,
            measured: &measured,
            reference: &r,
            inertia,
            integral: ls.integral,
        };
        let u = self.control.controller.torque_with(&ctx, &mut ls.scratch)?;
        let rate = self.control.controller.integral_rate(&ctx);
        ls.integral = [
            ls.integral[0] + rate[0] * self.period,
            ls.integral[1] + rate[1] * self.period,
        ];
        ls.held = u;
        ls.held_ref = (r, pre);
        ls.measured = measured;
        ls.next_update = n + self.period_steps.unwrap_or(1);
        Ok(())
    }

    /// The controller's (unsaturated) torque at (t, state) in the current mode, on a copy of
    /// the scratch.
    fn actuator_now(
        &self,
        inertia: &Inertia,
        run: &Run,
        t: f64,
        s: &State,
    ) -> Result<[f64; 2], ControlError> {
        if self.period_steps.is_some() {
            return Ok(run.ls.held);
        }
        if let Some(h) = &run.here {
            return Ok(h.u);
        }
        let (r, _) = self.sample_reference(t, [s.theta, s.phi]);
        let ctx = ControlContext {
            t,
            measured: s,
            reference: &r,
            inertia,
            integral: run.ls.integral,
        };
        let mut scratch = run.ls.scratch;
        self.control.controller.torque_with(&ctx, &mut scratch)
    }
}

/// `$call` with `$l` bound to the controller behind `$law` by its concrete type: one
/// monomorphization of the call per controller type (dynamic dispatch for a foreign one).
macro_rules! by_law {
    ($law:expr, |$l:ident| $call:expr) => {
        match $law {
            Law::None($l) => $call,
            Law::ConstantTorque($l) => $call,
            Law::Pid($l) => $call,
            Law::ComputedTorque($l) => $call,
            Law::Pointing($l) => $call,
            Law::AugmentedPd($l) => $call,
            Law::GeometricPdFlat($l) => $call,
            Law::GeometricPd($l) => $call,
            Law::Other(other) => {
                let $l = other.as_ref();
                $call
            }
        }
    };
}

impl Closed {
    pub(super) fn new(
        method: &Method,
        control: ControlLoop,
        plant: Plant,
        t0: f64,
        state: &State,
    ) -> Result<Self, SimError> {
        if control.reference.is_none() && control.controller.needs_reference() {
            return Err(LoopError::NeedsReference {
                controller: control.controller.name(),
            }
            .into());
        }
        let dt = method.dt();
        let (period_steps, period) = match control.control_rate_hz {
            None => {
                if plant.sensor.is_some() {
                    return Err(LoopError::SensorNeedsSampling.into());
                }
                (None, 0.0)
            }
            Some(f) => {
                if !f.is_finite() || f <= 0.0 {
                    return Err(LoopError::InvalidRate { hz: f }.into());
                }
                let period = 1.0 / f;
                let m = period / dt;
                let mr = m.round();
                if mr < 1.0 || (m - mr).abs() > 1e-9 * m.max(1.0) || mr > 1e9 {
                    return Err(LoopError::PeriodNotMultiple { period, dt }.into());
                }
                (Some(mr as u64), period)
            }
        };
        let ls = LoopState {
            integral: [0.0; 2],
            stick: StickSlip::default(),
            held: [0.0; 2],
            held_ref: (RefSample::default(), None),
            measured: *state,
            measurements: 0,
            next_update: 0,
            scratch: Scratch::default(),
        };
        Ok(Self {
            law: Law::of(&control.controller),
            control,
            plant,
            period_steps,
            period,
            run: Run {
                ls,
                stepper: Stepper::new(method, t0, x6(state, [0.0; 2])),
                here: None,
                here_scratch: Scratch::default(),
            },
        })
    }

    /// The configuration, the law and the run state, borrowed apart (for the hot path).
    #[inline(always)]
    fn split(&mut self) -> (Cfg<'_>, &Law, &mut Run) {
        let Self {
            control,
            plant,
            law,
            period_steps,
            period,
            run,
        } = self;
        let cfg = Cfg {
            control,
            plant,
            period_steps: *period_steps,
            period: *period,
        };
        (cfg, law, run)
    }

    fn cfg(&self) -> Cfg<'_> {
        Cfg {
            control: &self.control,
            plant: &self.plant,
            period_steps: self.period_steps,
            period: self.period,
        }
    }

    /// Before the first step: the friction mode of the initial state and, when sampled, the
    /// first control update.
    pub(super) fn init(
        &mut self,
        inertia: &Inertia,
        t0: f64,
        state: &mut State,
    ) -> Result<(), SimError> {
        if self.period_steps.is_some() {
            let mut ls = self.run.ls;
            self.cfg().control_update(inertia, &mut ls, 0, t0, state)?;
            self.run.ls = ls;
        }
        if self.plant.friction.is_some() {
            let u = self.cfg().actuator_now(inertia, &self.run, t0, state)?;
            let applied = self.plant.applied_torque(t0, u);
            self.run.ls.stick =
                self.plant
                    .update_stick(inertia, None, state, applied, &StickSlip::default());
        }
        self.restart_adaptive(t0, state);
        Ok(())
    }

    pub(super) fn stats(&self) -> StepStats {
        self.run.stepper.stats()
    }

    pub(super) fn set_interrupt(&mut self, interrupt: crate::ode::Interrupt) {
        self.run.stepper.set_interrupt(interrupt);
    }

    fn restart_adaptive(&mut self, t: f64, state: &State) {
        self.run.stepper.restart(t, x6(state, self.run.ls.integral));
    }

    pub(super) fn set_controller(
        &mut self,
        inertia: &Inertia,
        controller: Arc<dyn Controller>,
        t: f64,
        state: &mut State,
    ) -> Result<(), SimError> {
        if self.control.reference.is_none() && controller.needs_reference() {
            return Err(LoopError::NeedsReference {
                controller: controller.name(),
            }
            .into());
        }
        let law = std::mem::replace(&mut self.law, Law::of(&controller));
        let old = std::mem::replace(&mut self.control.controller, controller);
        let saved = (self.run.ls, self.run.here.take());
        self.run.ls.integral = [0.0; 2];
        if let Err(e) = self.resync(inertia, t, state) {
            self.control.controller = old;
            self.law = law;
            (self.run.ls, self.run.here) = saved;
            return Err(e);
        }
        Ok(())
    }

    pub(super) fn set_reference(
        &mut self,
        inertia: &Inertia,
        reference: Option<Reference>,
        t: f64,
        state: &mut State,
    ) -> Result<(), SimError> {
        if reference.is_none() && self.control.controller.needs_reference() {
            return Err(LoopError::NeedsReference {
                controller: self.control.controller.name(),
            }
            .into());
        }
        let old = std::mem::replace(&mut self.control.reference, reference.map(Arc::new));
        let saved = (self.run.ls, self.run.here.take());
        if let Err(e) = self.resync(inertia, t, state) {
            self.control.reference = old;
            (self.run.ls, self.run.here) = saved;
            return Err(e);
        }
        Ok(())
    }

    /// After a change: a sampled loop takes a fresh control update now (its sampling clock keeps
    /// its phase: the next regular update stays where it was).
    fn resync(&mut self, inertia: &Inertia, t: f64, state: &mut State) -> Result<(), SimError> {
        if let Some(m) = self.period_steps {
            let mut ls = self.run.ls;
            let n = ls.next_update.saturating_sub(m);
            self.cfg().control_update(inertia, &mut ls, n, t, state)?;
            self.run.ls = ls;
        } else {
            // Evaluate once so a controller that cannot run here is refused now.
            self.cfg().actuator_now(inertia, &self.run, t, state)?;
        }
        self.restart_adaptive(t, state);
        Ok(())
    }

    /// Advance one output interval [t, t1] (output index n -> n + 1); commits only on success.
    /// With `record`, also returns what the sample at t1 records.
    #[inline]
    pub(super) fn step(
        &mut self,
        inertia: &Inertia,
        (n, t, t1): (u64, f64, f64),
        state: &mut State,
        record: bool,
    ) -> Result<Option<Recorded>, SimError> {
        // The common case, on the continuous path (the rule the batches use).
        let fast = self.runs_in_batches();
        let (cfg, law, run) = self.split();
        let i = Interval {
            inertia,
            n,
            t,
            t1,
            record,
        };
        if fast {
            let rk4 = matches!(run.stepper, Stepper::Rk4 { .. });
            return match (rk4, cfg.setpoint()) {
                (true, true) => by_law!(law, |l| continuous::<_, true, true>(
                    l, &cfg, run, &i, state
                )),
                (true, false) => {
                    by_law!(law, |l| continuous::<_, true, false>(
                        l, &cfg, run, &i, state
                    ))
                }
                (false, true) => {
                    by_law!(law, |l| continuous::<_, false, true>(
                        l, &cfg, run, &i, state
                    ))
                }
                (false, false) => {
                    by_law!(law, |l| continuous::<_, false, false>(
                        l, &cfg, run, &i, state
                    ))
                }
            };
        }
        by_law!(law, |l| step_with(l, &cfg, run, &i, state))
    }

    /// Whether [`Closed::run`] takes this loop (continuous control without friction on RK4 or
    /// DOPRI5); otherwise the caller steps interval by interval.
    pub(super) fn runs_in_batches(&self) -> bool {
        self.period_steps.is_none()
            && self.plant.friction.is_none()
            && !matches!(self.run.stepper, Stepper::ImplicitMidpoint { .. })
    }

    /// `count` intervals from `clock.n` in one loop (see `continuous_run`); only when
    /// [`Closed::runs_in_batches`]. Returns the intervals done.
    pub(super) fn run<E, F>(
        &mut self,
        inertia: &Inertia,
        clock: Clock<'_>,
        (count, state): (u64, &mut State),
        sink: &mut F,
    ) -> Result<u64, E>
    where
        E: From<SimError>,
        F: FnMut(f64, &State, Recorded, &StepStats) -> Result<bool, E>,
    {
        debug_assert!(self.runs_in_batches());
        let (cfg, law, run) = self.split();
        let work = (count, state);
        match (matches!(run.stepper, Stepper::Rk4 { .. }), cfg.setpoint()) {
            (true, true) => by_law!(law, |l| continuous_run::<_, true, true, E, F>(
                l, &cfg, run, inertia, clock, work, sink
            )),
            (true, false) => by_law!(law, |l| continuous_run::<_, true, false, E, F>(
                l, &cfg, run, inertia, clock, work, sink
            )),
            (false, true) => by_law!(law, |l| continuous_run::<_, false, true, E, F>(
                l, &cfg, run, inertia, clock, work, sink
            )),
            (false, false) => by_law!(law, |l| continuous_run::<_, false, false, E, F>(
                l, &cfg, run, inertia, clock, work, sink
            )),
        }
    }

    /// The actuator torque that applies now (saturated).
    pub(super) fn current_torque(&self, inertia: &Inertia, t: f64, state: &State) -> [f64; 2] {
        let u = self
            .cfg()
            .actuator_now(inertia, &self.run, t, state)
            .unwrap_or([0.0; 2]);
        self.plant.saturate(u)
    }

    /// The loop's report at (t, state).
    pub(super) fn report(&self, inertia: &Inertia, t: f64, state: &State) -> ControlReport {
        let ls = &self.run.ls;
        let cfg = self.cfg();
        let (measured, (r, pre), u) = if self.period_steps.is_some() {
            (ls.measured, ls.held_ref, ls.held)
        } else {
            let rp = cfg.sample_reference(t, [state.theta, state.phi]);
            let u = cfg
                .actuator_now(inertia, &self.run, t, state)
                .unwrap_or([0.0; 2]);
            (*state, rp, u)
        };
        let has_ref = self.control.reference.is_some();
        ControlReport {
            torque: self.plant.saturate(u),
            disturbance: self.plant.disturbance.torque(t),
            reference: has_ref.then_some(r),
            preimage: pre,
            measured,
            tracking: has_ref.then(|| tracking_error(inertia, &measured, &r)),
            pointing_error: self
                .control
                .reference
                .as_ref()
                .and_then(|r| r.direction())
                .map(|d| pointing_error_angle([state.theta, state.phi], d)),
            potential: self
                .control
                .controller
                .potential([measured.theta, measured.phi], &r)
                .map(|p| p.value),
            integral: ls.integral,
            on_cut_locus: (self.control.controller.name() == "geometric_pd")
                .then_some(ls.scratch.on_cut_locus),
        }
    }
}

/// One output interval of the loop with law `L`: compiled per controller type (one function
/// each, so that the stages inline into it). The loop state is updated in place once nothing
/// can fail any more; a law without scratch never copies it.
#[inline(never)]
fn step_with<L: StageLaw + ?Sized>(
    law: &L,
    cfg: &Cfg,
    run: &mut Run,
    i: &Interval,
    state: &mut State,
) -> Result<Option<Recorded>, SimError> {
    let (inertia, t, t1) = (i.inertia, i.t, i.t1);
    let plant = cfg.plant;
    let sampled = cfg.period_steps.is_some();
    // A sampled update at the start of the interval works on a copy, committed on success.
    let mut update = None;
    if sampled && i.n >= run.ls.next_update {
        let mut ls = run.ls;
        cfg.control_update(inertia, &mut ls, i.n, t, state)?;
        run.stepper.restart(t, x6(state, ls.integral));
        update = Some(ls);
    }
    let (integral, stick, held) = match &update {
        Some(ls) => (ls.integral, ls.stick, ls.held),
        None => (run.ls.integral, run.ls.stick, run.ls.held),
    };
    let fsal = run.stepper.starts_with_f_at_start();
    let here = if sampled { None } else { run.here.as_ref() };
    let first = here.filter(|_| fsal).map(|h| h.k);
    let mut scratch = carried_scratch::<L>(run, here.is_some());
    let reference = cfg.control.reference.as_deref();
    let mut flow = LoopFlow::<L, false>::new(law, cfg, inertia, stick, &mut scratch);
    flow.held = sampled.then_some(held);
    flow.first = first;
    // Friction decides after the interval, where the controller may still fail: keep the
    // integrator to put back (friction is not the fast path).
    let backup = plant.friction.is_some().then(|| run.stepper.clone());
    let x0 = x6(state, integral);
    let x1 = run.stepper.advance(&mut flow, t, &x0, t1)?;
    let mut next = State::new(x1[0], x1[1], x1[2], x1[3]);
    let integral = if sampled { integral } else { [x1[4], x1[5]] };
    let mut stick = stick;
    if plant.friction.is_some() {
        // The friction mode from the applied torque at the new state (on a copy of the
        // scratch).
        let u = if sampled {
            Ok(held)
        } else {
            let mut probe = *flow.scratch;
            flow.at
                .eval(t1, &next, next.phi.sin_cos(), integral, &mut probe)
                .map(|(u, _, _)| u)
        };
        let u = match u {
            Ok(u) => u,
            Err(e) => {
                if let Some(b) = backup {
                    run.stepper = b;
                }
                return Err(e.into());
            }
        };
        let applied = plant.applied_torque(t1, u);
        let before = (stick, next);
        stick = plant.update_stick(inertia, Some(state), &mut next, applied, &stick);
        if (stick, next) != before {
            run.stepper.restart(t1, x6(&next, integral));
        }
        flow.stick = stick;
    }
    // Committed from here on: nothing below fails.
    *state = next;
    if let Some(ls) = update {
        run.ls = ls;
    }
    run.ls.integral = integral;
    run.ls.stick = stick;
    run.here = None;
    if sampled {
        let ls = &run.ls;
        return Ok(i.record.then(|| Recorded {
            torque: plant.saturate(ls.held),
            reference: reference.is_some().then_some(ls.held_ref.0),
            measured: (ls.measured != next).then_some(ls.measured),
        }));
    }
    if L::USES_SCRATCH {
        run.ls.scratch = *flow.scratch;
    }
    // The loop at the new instant: the sample's torque and reference and, for the one-step
    // methods, the next interval's first stage.
    if !i.record && !fsal {
        return Ok(None);
    }
    Ok(here_at_end(&mut flow, run, i, &next, integral, fsal))
}

/// The continuous loop at the end of an interval, at (t1, next, integral): what the sample
/// records and, when the method starts with f at its start (`fsal`), the next interval's
/// first stage.
#[inline(always)]
fn here_at_end<L: StageLaw + ?Sized, const SP: bool>(
    flow: &mut LoopFlow<'_, '_, L, SP>,
    run: &mut Run,
    i: &Interval,
    next: &State,
    integral: [f64; 2],
    fsal: bool,
) -> Option<Recorded> {
    let (t1, plant, reference) = (i.t1, flow.plant, flow.at.reference);
    let trig = next.phi.sin_cos();
    let evaluated = flow.at.eval(t1, next, trig, integral, flow.scratch);
    let evaluated_ok = evaluated.is_ok();
    let (u, r) = match evaluated {
        Ok((u, dz, r)) => {
            if fsal {
                let k = flow.derivative(t1, next, trig, u, dz);
                run.here = Some(Here { u, k });
                if L::USES_SCRATCH {
                    run.here_scratch = *flow.scratch;
                }
            }
            (u, r)
        }
        // As the report does: a controller that fails here records zero torque (and the next
        // interval fails at its first stage).
        Err(_) => ([0.0; 2], RefSample::default()),
    };
    if !i.record {
        return None;
    }
    // The sample records the reference even where the law does not read it (or failed); an
    // interval that is not recorded (`Simulation::advance`) skips that evaluation.
    let r = if L::READS_REFERENCE && evaluated_ok {
        r
    } else {
        flow.at.reference_at(t1, [next.theta, next.phi])
    };
    Some(Recorded {
        torque: plant.saturate(u),
        reference: reference.is_some().then_some(r),
        measured: None,
    })
}

/// [`step_with`] for the common case, continuous control without friction integrated by RK4
/// (`RK4`) or DOPRI5, in a function of its own: the general one carries the implicit midpoint,
/// the sampled mode and friction's roll-back, and compiled together their spills cost this
/// path as much as its arithmetic. Same operations in the same order, so the same bits.
#[inline(never)]
fn continuous<L: StageLaw + ?Sized, const RK4: bool, const SP: bool>(
    law: &L,
    cfg: &Cfg,
    run: &mut Run,
    i: &Interval,
    state: &mut State,
) -> Result<Option<Recorded>, SimError> {
    continuous_interval::<L, RK4, SP>(law, cfg, run, i, state, &mut L::Memo::default())
}

/// `count` intervals of [`continuous`] in one loop compiled per controller and sink: the
/// interval's body, the sample and the caller's per-interval work inline into it, so nothing
/// is returned or copied between intervals. Each interval commits (and advances `clock.n`)
/// before `sink` sees it, with the interval's end time; `sink` returning `false` stops after
/// that interval.
#[inline(never)]
fn continuous_run<L, const RK4: bool, const SP: bool, E, F>(
    law: &L,
    cfg: &Cfg,
    run: &mut Run,
    inertia: &Inertia,
    clock: Clock<'_>,
    (count, state): (u64, &mut State),
    sink: &mut F,
) -> Result<u64, E>
where
    L: StageLaw + ?Sized,
    E: From<SimError>,
    F: FnMut(f64, &State, Recorded, &StepStats) -> Result<bool, E>,
{
    // The law's memo lives across the batch's intervals.
    let mut memo = L::Memo::default();
    for done in 1..=count {
        let n = *clock.n;
        let i = Interval {
            inertia,
            n,
            t: clock.time(n),
            t1: clock.time(n + 1),
            record: true,
        };
        let recorded = continuous_interval::<L, RK4, SP>(law, cfg, run, &i, state, &mut memo)?;
        *clock.n = n + 1;
        let Some(recorded) = recorded else {
            unreachable!("an interval asked to record returns its record")
        };
        if !sink(i.t1, state, recorded, &run.stepper.stats())? {
            return Ok(done);
        }
    }
    Ok(count)
}

/// Output instants t0 + n dt (the formula of [`super::Simulation::time`]) and the output index.
pub(super) struct Clock<'a> {
    pub(super) t0: f64,
    pub(super) dt: f64,
    pub(super) n: &'a mut u64,
}

impl Clock<'_> {
    #[inline(always)]
    fn time(&self, n: u64) -> f64 {
        self.t0 + n as f64 * self.dt
    }
}

/// The body of [`continuous`] (inlined into it and into [`continuous_run`]); `memo` is the
/// law's memo, carried in and out.
#[inline(always)]
fn continuous_interval<L: StageLaw + ?Sized, const RK4: bool, const SP: bool>(
    law: &L,
    cfg: &Cfg,
    run: &mut Run,
    i: &Interval,
    state: &mut State,
    memo: &mut L::Memo,
) -> Result<Option<Recorded>, SimError> {
    let (inertia, t, t1) = (i.inertia, i.t, i.t1);
    // Only RK4 (which starts with f at its start) keeps the loop at the current instant.
    let here = if RK4 { run.here.as_ref() } else { None };
    let mut scratch = carried_scratch::<L>(run, here.is_some());
    let integral = run.ls.integral;
    let mut flow = LoopFlow::<L, SP>::new(law, cfg, inertia, run.ls.stick, &mut scratch);
    flow.first = here.map(|h| h.k);
    flow.at.memo = *memo;
    let x0 = x6(state, integral);
    let x1 = match &mut run.stepper {
        Stepper::Rk4 { stats } if RK4 => {
            let x1 = rk4_step(&mut Stages(&mut flow), t, &x0, t1 - t);
            flow.check(t1, &x1)?;
            stats.steps += 1;
            stats.evaluations += 4;
            x1
        }
        Stepper::Dopri5(d) if !RK4 => {
            if t1 <= d.time() {
                // Inside the last accepted step: dense output only, nothing changes.
                let x1 =
                    d.advance_to(&mut Stages(&mut flow), t1, MAX_INTERNAL_STEPS_PER_INTERVAL)?;
                flow.check(t1, &x1)?;
                x1
            } else {
                let backup = d.clone();
                let x1 = d
                    .advance_to(&mut Stages(&mut flow), t1, MAX_INTERNAL_STEPS_PER_INTERVAL)
                    .map_err(SimError::from)
                    .and_then(|x1| flow.check(t1, &x1).map(|()| x1));
                match x1 {
                    Ok(x1) => x1,
                    Err(e) => {
                        *d = backup;
                        return Err(e);
                    }
                }
            }
        }
        _ => unreachable!("continuous::<RK4> is called for its own stepper"),
    };
    let next = State::new(x1[0], x1[1], x1[2], x1[3]);
    let integral = [x1[4], x1[5]];
    // Committed from here on: nothing below fails.
    *state = next;
    run.ls.integral = integral;
    run.here = None;
    if L::USES_SCRATCH {
        run.ls.scratch = *flow.scratch;
    }
    if !i.record && !RK4 {
        *memo = flow.at.memo;
        return Ok(None);
    }
    let recorded = here_at_end(&mut flow, run, i, &next, integral, RK4);
    *memo = flow.at.memo;
    Ok(recorded)
}

/// The last reference sample of a time-only reference, by time (stages at the same time share
/// it: RK4's two midpoint stages, DOPRI5's last two, the end of one interval and the start of
/// the next).
#[derive(Clone, Copy)]
struct RefCache {
    /// The reference depends on time alone (every kind but `direction`).
    time_only: bool,
    valid: bool,
    t: f64,
    r: RefSample,
}

impl RefCache {
    #[inline(always)]
    fn new(reference: Option<&Reference>) -> Self {
        Self {
            time_only: reference.is_some_and(|r| r.direction().is_none()),
            valid: false,
            t: 0.0,
            r: RefSample::default(),
        }
    }
}

/// The controller side of one evaluation: law, reference and the model inertia.
/// `SP`: the reference is a setpoint (the caller checked), so the stages see its sample with
/// the zero velocity and acceleration as constants, folded into the law where it reads them.
struct At<'a, L: StageLaw + ?Sized, const SP: bool> {
    law: &'a L,
    reference: Option<&'a Reference>,
    inertia: &'a Inertia,
    cache: RefCache,
    /// The law's memo of reference-only terms (see [`StageLaw::Memo`]).
    memo: L::Memo,
}

impl<L: StageLaw + ?Sized, const SP: bool> At<'_, L, SP> {
    #[inline(always)]
    fn reference_at(&mut self, t: f64, q: [f64; 2]) -> RefSample {
        if SP {
            let Some(Reference::Setpoint(sp)) = self.reference else {
                unreachable!("At::<SP = true> is built for a setpoint reference")
            };
            return sp.sample();
        }
        let Some(reference) = self.reference else {
            return RefSample::default();
        };
        // The commonest reference, a constant, without the call through the enum.
        if let Reference::Setpoint(sp) = reference {
            return sp.sample();
        }
        if !self.cache.time_only {
            return reference.sample(t, q);
        }
        if self.cache.valid && self.cache.t.to_bits() == t.to_bits() {
            return self.cache.r;
        }
        let r = reference.sample(t, q);
        self.cache.valid = true;
        self.cache.t = t;
        self.cache.r = r;
        r
    }

    /// The controller at (t, s, z) with `scratch`: torque, integral rate and the reference the
    /// law saw (a default sample for a law that does not read it); `sin_cos_phi` is (sin phi,
    /// cos phi) of `s`.
    #[inline(always)]
    fn eval(
        &mut self,
        t: f64,
        s: &State,
        sin_cos_phi: (f64, f64),
        integral: [f64; 2],
        scratch: &mut Scratch,
    ) -> Result<([f64; 2], [f64; 2], RefSample), ControlError> {
        let r = if L::READS_REFERENCE {
            self.reference_at(t, [s.theta, s.phi])
        } else {
            RefSample::default()
        };
        let ctx = ControlContext {
            t,
            measured: s,
            reference: &r,
            inertia: self.inertia,
            integral,
        };
        let (u, dz) = self.law.stage(&ctx, sin_cos_phi, scratch, &mut self.memo)?;
        Ok((u, dz, r))
    }
}

/// The closed-loop right-hand side of one interval.
struct LoopFlow<'a, 's, L: StageLaw + ?Sized, const SP: bool> {
    at: At<'a, L, SP>,
    plant: &'a Plant,
    /// No saturation, disturbance or friction: the torque goes straight to the dynamics.
    ideal: bool,
    stick: StickSlip,
    /// The held torque (sampled control).
    held: Option<[f64; 2]>,
    scratch: &'s mut Scratch,
    failure: Option<ControlError>,
    /// f(t, x) at the start of the interval, when already known.
    first: Option<[f64; 6]>,
}

/// The scratch the stages of an interval carry: the one after the evaluation at its start
/// when that is known (`here_known`), else the committed one (none for a law without scratch).
#[inline(always)]
fn carried_scratch<L: StageLaw + ?Sized>(run: &Run, here_known: bool) -> Scratch {
    match (L::USES_SCRATCH, here_known) {
        (false, _) => Scratch::default(),
        (true, true) => run.here_scratch,
        (true, false) => run.ls.scratch,
    }
}

impl<'a, 's, L: StageLaw + ?Sized, const SP: bool> LoopFlow<'a, 's, L, SP> {
    /// The continuous loop's right-hand side for one interval, in friction mode `stick`
    /// (callers set `held` for sampled control and `first` when f at the start is known).
    #[inline(always)]
    fn new(
        law: &'a L,
        cfg: &Cfg<'a>,
        inertia: &'a Inertia,
        stick: StickSlip,
        scratch: &'s mut Scratch,
    ) -> Self {
        let (plant, reference) = (cfg.plant, cfg.control.reference.as_deref());
        Self {
            at: At {
                law,
                reference,
                inertia,
                cache: RefCache::new(reference),
                memo: L::Memo::default(),
            },
            plant,
            ideal: plant.torque_limit.is_none()
                && matches!(plant.disturbance, Disturbance::None)
                && plant.friction.is_none(),
            stick,
            held: None,
            scratch,
            failure: None,
            first: None,
        }
    }
}

impl<L: StageLaw + ?Sized, const SP: bool> LoopFlow<'_, '_, L, SP> {
    /// The derivative of (q, qdot, z) under controller torque `u_c` and integral rate `dz`;
    /// `trig` is (sin phi, cos phi) of `s`, computed by the caller once for the controller
    /// (see [`StageLaw::stage`]) and the dynamics.
    #[inline(always)]
    fn derivative(
        &self,
        t: f64,
        s: &State,
        trig: (f64, f64),
        u_c: [f64; 2],
        dz: [f64; 2],
    ) -> [f64; 6] {
        let d = if self.ideal {
            // `applied_torque` adds the zero disturbance; so does this (it turns -0 into +0).
            state_derivative_with(self.at.inertia, s, [u_c[0] + 0.0, u_c[1] + 0.0], trig)
        } else {
            let u = self.plant.applied_torque(t, u_c);
            self.plant.derivative(self.at.inertia, s, u, &self.stick)
        };
        [d.theta, d.phi, d.theta_dot, d.phi_dot, dz[0], dz[1]]
    }
}

impl<L: StageLaw + ?Sized, const SP: bool> Flow<6> for LoopFlow<'_, '_, L, SP> {
    #[inline(always)]
    fn rhs(&mut self, t: f64, x: &[f64; 6]) -> [f64; 6] {
        if let Some(k) = self.first.take() {
            return k;
        }
        let s = State::new(x[0], x[1], x[2], x[3]);
        let trig = s.phi.sin_cos();
        let (u_c, dz) = match self.held {
            Some(u) => (u, [0.0; 2]),
            None => match self.at.eval(t, &s, trig, [x[4], x[5]], self.scratch) {
                Ok((u, dz, _)) => (u, dz),
                Err(e) => {
                    self.failure.get_or_insert(e);
                    ([0.0; 2], [0.0; 2])
                }
            },
        };
        self.derivative(t, &s, trig, u_c, dz)
    }

    #[inline(always)]
    fn check(&mut self, t1: f64, x1: &[f64; 6]) -> Result<(), SimError> {
        if let Some(e) = self.failure.take() {
            return Err(SimError::Control(e));
        }
        if x1.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(OdeError::NonFinite { t: t1 }.into())
        }
    }
}

fn x6(s: &State, z: [f64; 2]) -> [f64; 6] {
    [s.theta, s.phi, s.theta_dot, s.phi_dot, z[0], z[1]]
}
