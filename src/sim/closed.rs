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

use std::sync::Arc;

use super::error::{LoopError, SimError};
use super::method::{MAX_INTERNAL_STEPS_PER_INTERVAL, Method};
use crate::control::{
    ControlContext, ControlError, Controller, RefSample, Scratch, TrackingError,
    pointing_error_angle, tracking_error,
};
use crate::model::{Inertia, State};
use crate::ode::{Dopri5, StepStats, implicit_midpoint_step, rk4_step};
use crate::plant::{Plant, StickSlip};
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

/// The mutable part of the loop (copied per step so a failed step changes nothing).
#[derive(Debug, Clone)]
struct LoopState {
    integral: [f64; 2],
    stick: StickSlip,
    held: [f64; 2],
    held_ref: (RefSample, Option<Preimage>),
    measured: State,
    measurements: u64,
    next_update: u64,
    dopri: Option<Dopri5<6>>,
    scratch: Scratch,
}

/// The closed-loop machinery owned by a [`super::Simulation`].
#[derive(Debug, Clone)]
pub(super) struct Closed {
    pub(super) control: ControlLoop,
    pub(super) plant: Plant,
    /// Output intervals per control period (sampled mode).
    period_steps: Option<u64>,
    period: f64,
    ls: LoopState,
}

const MIDPOINT_TOL: f64 = 1e-15;
const MIDPOINT_MAX_ITER: u32 = 100;

fn needs_reference(c: &dyn Controller) -> bool {
    c.needs_reference()
}

impl Closed {
    pub(super) fn new(
        _inertia: &Inertia,
        method: &Method,
        control: ControlLoop,
        plant: Plant,
        t0: f64,
        state: &State,
    ) -> Result<Self, SimError> {
        if control.reference.is_none() && needs_reference(control.controller.as_ref()) {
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
        let dopri = match *method {
            Method::Dopri5 { rtol, atol, .. } => {
                Some(Dopri5::new(t0, x6(state, [0.0; 2]), rtol, atol))
            }
            _ => None,
        };
        let ls = LoopState {
            integral: [0.0; 2],
            stick: StickSlip::default(),
            held: [0.0; 2],
            held_ref: (RefSample::default(), None),
            measured: *state,
            measurements: 0,
            next_update: 0,
            dopri,
            scratch: Scratch::default(),
        };
        Ok(Self {
            control,
            plant,
            period_steps,
            period,
            ls,
        })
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
            let mut ls = self.ls.clone();
            self.control_update(inertia, &mut ls, 0, t0, state)?;
            self.ls = ls;
        }
        if self.plant.friction.is_some() {
            let u = self.actuator_now(inertia, &self.ls, t0, state)?;
            let applied = self.plant.applied_torque(t0, u);
            self.ls.stick =
                self.plant
                    .update_stick(inertia, None, state, applied, &StickSlip::default());
        }
        self.restart_adaptive(t0, state);
        Ok(())
    }

    pub(super) fn stats(&self, fixed: &StepStats) -> StepStats {
        self.ls.dopri.as_ref().map_or(*fixed, |d| d.stats())
    }

    pub(super) fn restart_adaptive(&mut self, t: f64, state: &State) {
        let x = x6(state, self.ls.integral);
        if let Some(d) = &mut self.ls.dopri {
            d.restart(t, x);
        }
    }

    pub(super) fn set_controller(
        &mut self,
        inertia: &Inertia,
        controller: Arc<dyn Controller>,
        t: f64,
        state: &mut State,
    ) -> Result<(), SimError> {
        if self.control.reference.is_none() && needs_reference(controller.as_ref()) {
            return Err(LoopError::NeedsReference {
                controller: controller.name(),
            }
            .into());
        }
        let old = std::mem::replace(&mut self.control.controller, controller);
        let saved = self.ls.clone();
        self.ls.integral = [0.0; 2];
        if let Err(e) = self.resync(inertia, t, state) {
            self.control.controller = old;
            self.ls = saved;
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
        if reference.is_none() && needs_reference(self.control.controller.as_ref()) {
            return Err(LoopError::NeedsReference {
                controller: self.control.controller.name(),
            }
            .into());
        }
        let old = std::mem::replace(&mut self.control.reference, reference.map(Arc::new));
        let saved = self.ls.clone();
        if let Err(e) = self.resync(inertia, t, state) {
            self.control.reference = old;
            self.ls = saved;
            return Err(e);
        }
        Ok(())
    }

    /// After a change: a sampled loop takes a fresh control update now (its sampling clock keeps
    /// its phase: the next regular update stays where it was).
    fn resync(&mut self, inertia: &Inertia, t: f64, state: &mut State) -> Result<(), SimError> {
        if self.period_steps.is_some() {
            let mut ls = self.ls.clone();
            let n = ls
                .next_update
                .saturating_sub(self.period_steps.unwrap_or(1));
            self.control_update(inertia, &mut ls, n, t, state)?;
            self.ls = ls;
        } else {
            // Evaluate once so a controller that cannot run here is refused now.
            self.actuator_now(inertia, &self.ls, t, state)?;
        }
        self.restart_adaptive(t, state);
        Ok(())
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

    /// The controller's (unsaturated) torque at (t, state) in the current mode.
    fn actuator_now(
        &self,
        inertia: &Inertia,
        ls: &LoopState,
        t: f64,
        s: &State,
    ) -> Result<[f64; 2], ControlError> {
        if self.period_steps.is_some() {
            return Ok(ls.held);
        }
        let (r, _) = self.sample_reference(t, [s.theta, s.phi]);
        let ctx = ControlContext {
            t,
            measured: s,
            reference: &r,
            inertia,
            integral: ls.integral,
        };
        let mut scratch = ls.scratch;
        self.control.controller.torque_with(&ctx, &mut scratch)
    }

    /// Advance one output interval [t, t1] (output index n -> n + 1); commits only on success.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step(
        &mut self,
        inertia: &Inertia,
        method: &Method,
        n: u64,
        t: f64,
        t1: f64,
        state: &mut State,
        fixed_stats: &mut StepStats,
    ) -> Result<(), SimError> {
        let mut ls = self.ls.clone();
        let mut restart = false;
        if self.period_steps.is_some() && n >= ls.next_update {
            self.control_update(inertia, &mut ls, n, t, state)?;
            restart = true;
        }
        if restart && let Some(d) = &mut ls.dopri {
            d.restart(t, x6(state, ls.integral));
        }
        let sampled = self.period_steps.is_some();
        let mut failure: Option<ControlError> = None;
        let (held, stick, integral0) = (ls.held, ls.stick, ls.integral);
        let mut scratch = ls.scratch;
        let controller = self.control.controller.as_ref();
        let plant = &self.plant;
        let this = &*self;
        let mut f = |tt: f64, x: &[f64; 6]| -> [f64; 6] {
            let s = State::new(x[0], x[1], x[2], x[3]);
            let (u_c, dz) = if sampled {
                (held, [0.0; 2])
            } else {
                let (r, _) = this.sample_reference(tt, [s.theta, s.phi]);
                let ctx = ControlContext {
                    t: tt,
                    measured: &s,
                    reference: &r,
                    inertia,
                    integral: [x[4], x[5]],
                };
                match controller.torque_with(&ctx, &mut scratch) {
                    Ok(u) => (u, controller.integral_rate(&ctx)),
                    Err(e) => {
                        failure.get_or_insert(e);
                        ([0.0; 2], [0.0; 2])
                    }
                }
            };
            let u = plant.applied_torque(tt, u_c);
            let d = plant.derivative(inertia, &s, u, &stick);
            [d.theta, d.phi, d.theta_dot, d.phi_dot, dz[0], dz[1]]
        };
        let x0 = x6(state, integral0);
        let dt = t1 - t;
        let x1 = match *method {
            Method::Rk4 { .. } => {
                fixed_stats.steps += 1;
                fixed_stats.evaluations += 4;
                rk4_step(&mut f, t, &x0, dt)
            }
            Method::ImplicitMidpoint { .. } => {
                let (x, it) =
                    implicit_midpoint_step(&mut f, t, &x0, dt, MIDPOINT_TOL, MIDPOINT_MAX_ITER)?;
                fixed_stats.steps += 1;
                fixed_stats.evaluations += u64::from(it) + 1;
                x
            }
            Method::Dopri5 { .. } => {
                let d = ls.dopri.as_mut().expect("dopri5 loops own a Dopri5");
                d.advance_to(&mut f, t1, MAX_INTERNAL_STEPS_PER_INTERVAL)?
            }
        };
        if let Some(e) = failure {
            return Err(SimError::Control(e));
        }
        if !sampled {
            ls.scratch = scratch;
        }
        let mut next = State::new(x1[0], x1[1], x1[2], x1[3]);
        if !next.is_finite() || !x1[4].is_finite() || !x1[5].is_finite() {
            return Err(crate::ode::OdeError::NonFinite { t: t1 }.into());
        }
        if !sampled {
            ls.integral = [x1[4], x1[5]];
        }
        if self.plant.friction.is_some() {
            let u = self.actuator_now(inertia, &ls, t1, &next)?;
            let applied = self.plant.applied_torque(t1, u);
            let before = (ls.stick, next);
            ls.stick = self
                .plant
                .update_stick(inertia, Some(state), &mut next, applied, &ls.stick);
            if (ls.stick, next) != before
                && let Some(d) = &mut ls.dopri
            {
                d.restart(t1, x6(&next, ls.integral));
            }
        }
        *state = next;
        self.ls = ls;
        Ok(())
    }

    /// The loop's report at (t, state).
    pub(super) fn report(&self, inertia: &Inertia, t: f64, state: &State) -> ControlReport {
        let ls = &self.ls;
        let (measured, (r, pre), u) = if self.period_steps.is_some() {
            (ls.measured, ls.held_ref, ls.held)
        } else {
            let rp = self.sample_reference(t, [state.theta, state.phi]);
            let ctx = ControlContext {
                t,
                measured: state,
                reference: &rp.0,
                inertia,
                integral: ls.integral,
            };
            let mut scratch = ls.scratch;
            let u = self
                .control
                .controller
                .torque_with(&ctx, &mut scratch)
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

fn x6(s: &State, z: [f64; 2]) -> [f64; 6] {
    [s.theta, s.phi, s.theta_dot, s.phi_dot, z[0], z[1]]
}
