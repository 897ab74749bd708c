//! [`Stepper`]: the one integrator dispatch of the simulation, shared by the open loop (state
//! (q, qdot)) and the closed loop (state (q, qdot, z)).
//!
//! A [`Flow`] is the right-hand side as the stepper sees it. The implicit midpoint rule may work
//! in other coordinates than the state's (the open loop uses the canonical (q, p), where it is
//! symplectic); a flow says so through [`Flow::midpoint_of_state`], [`Flow::state_from_midpoint`] and
//! [`Flow::midpoint_rhs`], which default to the state's own coordinates.

use super::error::SimError;
use super::method::{MAX_INTERNAL_STEPS_PER_INTERVAL, Method};
use crate::ode::{Dopri5, Interrupt, OdeError, Rhs, StepStats, implicit_midpoint_step, rk4_step};

/// Fixed-point tolerance of the implicit midpoint solve (relative, per component).
const MIDPOINT_TOL: f64 = 1e-15;
/// Iteration limit of the implicit midpoint solve.
const MIDPOINT_MAX_ITER: u32 = 100;

/// A right-hand side x' = f(t, x) on `[f64; N]`.
pub(super) trait Flow<const N: usize> {
    /// f(t, x).
    fn rhs(&mut self, t: f64, x: &[f64; N]) -> [f64; N];
    /// The implicit midpoint's coordinates of state x (default: x itself).
    #[inline(always)]
    fn midpoint_of_state(&self, x: &[f64; N]) -> [f64; N] {
        *x
    }
    /// The state of midpoint coordinates y (default: y itself).
    #[inline(always)]
    fn state_from_midpoint(&self, y: &[f64; N]) -> [f64; N] {
        *y
    }
    /// The right-hand side in the midpoint's coordinates (default: [`Flow::rhs`]).
    #[inline(always)]
    fn midpoint_rhs(&mut self, t: f64, y: &[f64; N]) -> [f64; N] {
        self.rhs(t, y)
    }
    /// Whether the interval that ended at (t1, x1) may be committed (default: x1 finite).
    #[inline(always)]
    fn check(&mut self, t1: f64, x1: &[f64; N]) -> Result<(), SimError> {
        if x1.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(OdeError::NonFinite { t: t1 }.into())
        }
    }
}

/// A flow's right-hand side as the integrators call it (inlined into their stages).
pub(super) struct Stages<'a, F>(pub(super) &'a mut F);

impl<const N: usize, F: Flow<N>> Rhs<N> for Stages<'_, F> {
    #[inline(always)]
    fn eval(&mut self, t: f64, y: &[f64; N]) -> [f64; N] {
        self.0.rhs(t, y)
    }
}

/// A flow's right-hand side in the implicit midpoint's coordinates.
struct MidpointStages<'a, F>(&'a mut F);

impl<const N: usize, F: Flow<N>> Rhs<N> for MidpointStages<'_, F> {
    #[inline(always)]
    fn eval(&mut self, t: f64, y: &[f64; N]) -> [f64; N] {
        self.0.midpoint_rhs(t, y)
    }
}

/// The integrator of one simulation with everything it carries between output intervals.
#[derive(Debug, Clone)]
pub(super) enum Stepper<const N: usize> {
    /// One classic RK4 step per output interval.
    Rk4 { stats: StepStats },
    /// Adaptive Dormand-Prince 5(4); outputs from its dense output.
    Dopri5(Dopri5<N>),
    /// One implicit midpoint step per output interval.
    ImplicitMidpoint { stats: StepStats },
}

impl<const N: usize> Stepper<N> {
    /// The stepper of `method` (validated) starting at (t0, x0).
    pub(super) fn new(method: &Method, t0: f64, x0: [f64; N]) -> Self {
        match *method {
            Method::Rk4 { .. } => Stepper::Rk4 {
                stats: StepStats::default(),
            },
            Method::Dopri5 { rtol, atol, .. } => Stepper::Dopri5(Dopri5::new(t0, x0, rtol, atol)),
            Method::ImplicitMidpoint { .. } => Stepper::ImplicitMidpoint {
                stats: StepStats::default(),
            },
        }
    }

    /// Accumulated step statistics.
    pub(super) fn stats(&self) -> StepStats {
        match self {
            Stepper::Rk4 { stats } | Stepper::ImplicitMidpoint { stats } => *stats,
            Stepper::Dopri5(d) => d.stats(),
        }
    }

    /// Install an adaptive integrator's [`Interrupt`] (the one-step methods take one step per
    /// interval: nothing to interrupt).
    pub(super) fn set_interrupt(&mut self, interrupt: Interrupt) {
        if let Stepper::Dopri5(d) = self {
            d.set_interrupt(interrupt);
        }
    }

    /// The right-hand side jumps at (t, x): an adaptive integrator drops its first-same-as-last
    /// and dense data (keeping its step-size guess). Nothing to do for the one-step methods.
    #[inline]
    pub(super) fn restart(&mut self, t: f64, x: [f64; N]) {
        if let Stepper::Dopri5(d) = self {
            d.restart(t, x);
        }
    }

    /// True when the first right-hand-side evaluation of the next [`Stepper::advance`] is
    /// f(t, x) at its start (RK4's k1, the implicit midpoint's predictor), so a caller that
    /// already has that value may hand it over instead of evaluating again.
    #[inline]
    pub(super) fn starts_with_f_at_start(&self) -> bool {
        !matches!(self, Stepper::Dopri5(_))
    }

    /// Advance the output interval [t, t1] from x(t) = x and return x(t1), checked by
    /// [`Flow::check`]. On error the stepper is unchanged (and its statistics with it).
    #[inline(always)]
    pub(super) fn advance<F: Flow<N>>(
        &mut self,
        flow: &mut F,
        t: f64,
        x: &[f64; N],
        t1: f64,
    ) -> Result<[f64; N], SimError> {
        let dt = t1 - t;
        match self {
            Stepper::Rk4 { stats } => {
                let x1 = rk4_step(&mut Stages(flow), t, x, dt);
                flow.check(t1, &x1)?;
                stats.steps += 1;
                stats.evaluations += 4;
                Ok(x1)
            }
            Stepper::ImplicitMidpoint { stats } => {
                let y0 = flow.midpoint_of_state(x);
                let (y1, it) = implicit_midpoint_step(
                    &mut MidpointStages(flow),
                    t,
                    &y0,
                    dt,
                    MIDPOINT_TOL,
                    MIDPOINT_MAX_ITER,
                )?;
                let x1 = flow.state_from_midpoint(&y1);
                flow.check(t1, &x1)?;
                stats.steps += 1;
                stats.evaluations += u64::from(it) + 1;
                Ok(x1)
            }
            Stepper::Dopri5(d) => {
                if t1 <= d.time() {
                    // Inside the last accepted step: dense output only, nothing changes.
                    let x1 =
                        d.advance_to(&mut Stages(flow), t1, MAX_INTERNAL_STEPS_PER_INTERVAL)?;
                    flow.check(t1, &x1)?;
                    return Ok(x1);
                }
                let backup = d.clone();
                let x1 = d
                    .advance_to(&mut Stages(flow), t1, MAX_INTERNAL_STEPS_PER_INTERVAL)
                    .map_err(SimError::from)
                    .and_then(|x1| flow.check(t1, &x1).map(|()| x1));
                if x1.is_err() {
                    *d = backup;
                }
                x1
            }
        }
    }
}
