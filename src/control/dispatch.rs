//! Static dispatch over the controllers of this crate, for the simulator's hot path.
//!
//! A loop holds its controller as `Arc<dyn Controller>` (the configuration's form). Per stage the
//! simulator wants no virtual call and one evaluation that gives both the torque and the
//! integral rate; [`Law::of`] recovers the concrete type once (when the loop is built or the
//! controller changes) and [`StageLaw`] is that combined evaluation. A controller of another type
//! (a test double, say) keeps working through [`Law::Other`], by dynamic dispatch.

use std::any::Any;
use std::sync::Arc;

use super::augmented_pd::AugmentedPd;
use super::computed_torque::ComputedTorque;
use super::constant_torque::ConstantTorque;
use super::geometric_pd::GeometricPd;
use super::geometric_pd_flat::GeometricPdFlat;
use super::law::{ControlContext, ControlError, Controller, Scratch};
use super::none::NoControl;
use super::pid::Pid;
use super::pointing::{Pointing, TargetTrig};

/// One stage's evaluation of a law: the torque and the rate of its integral states, in one go.
/// Gives exactly the bits of [`Controller::torque_with`] and [`Controller::integral_rate`].
pub trait StageLaw {
    /// Whether the law reads or writes its [`Scratch`] (warm starts); a simulator may skip
    /// carrying the scratch of a law that does not.
    const USES_SCRATCH: bool = false;
    /// Whether the law reads the reference; a simulator may leave it unsampled at the stages
    /// of a law that does not (it still records it), passing a default sample instead.
    const READS_REFERENCE: bool = true;
    /// What the law computes from the reference alone, kept by the caller from one stage to
    /// the next so that stages seeing the same reference (every stage, for a setpoint) reuse
    /// it. Keyed by the reference's bits, so it is never stale and needs no roll-back; `()`
    /// for a law with nothing worth keeping.
    type Memo: Copy + Default;
    /// The evaluation at `ctx`; `sin_cos_phi` is (sin phi, cos phi) of the measured phi, which
    /// the caller computes anyway for the dynamics (a law reading a(phi) or the line of sight
    /// takes them from here rather than evaluating them again).
    fn stage(
        &self,
        ctx: &ControlContext,
        sin_cos_phi: (f64, f64),
        scratch: &mut Scratch,
        memo: &mut Self::Memo,
    ) -> Result<([f64; 2], [f64; 2]), ControlError>;
}

/// A law without integral states, scratch or memo: the torque, and a zero rate (none of these
/// overrides `torque_with`, so `torque` gives its bits). `plain` laws read no trigonometry of
/// phi; `at` laws take (sin phi, cos phi) through their `torque_at`.
macro_rules! stateless {
    (@torque plain, $law:ident, $ctx:ident, $trig:ident) => {{
        let _ = $trig; // a `plain` law does not read it
        $law.torque($ctx)
    }};
    (@torque at, $law:ident, $ctx:ident, $trig:ident) => {
        $law.torque_at($ctx, $trig)
    };
    ($kind:ident, reads_reference: $reads:expr; $($t:ty),*) => {$(
        impl StageLaw for $t {
            const READS_REFERENCE: bool = $reads;
            type Memo = ();
            #[inline(always)]
            fn stage(
                &self,
                ctx: &ControlContext,
                sin_cos_phi: (f64, f64),
                _scratch: &mut Scratch,
                _memo: &mut (),
            ) -> Result<([f64; 2], [f64; 2]), ControlError> {
                Ok((stateless!(@torque $kind, self, ctx, sin_cos_phi)?, [0.0; 2]))
            }
        }
    )*};
}
// The open-loop inputs ignore the reference.
stateless!(plain, reads_reference: false; NoControl, ConstantTorque);
stateless!(at, reads_reference: true; ComputedTorque, AugmentedPd, GeometricPdFlat);

impl StageLaw for Pointing {
    /// sin and cos of the target elevation.
    type Memo = TargetTrig;
    #[inline(always)]
    fn stage(
        &self,
        ctx: &ControlContext,
        sin_cos_phi: (f64, f64),
        _scratch: &mut Scratch,
        memo: &mut TargetTrig,
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        Ok((self.torque_memo(ctx, sin_cos_phi, memo)?, [0.0; 2]))
    }
}

impl StageLaw for GeometricPd {
    const USES_SCRATCH: bool = true;
    type Memo = ();
    #[inline(always)]
    fn stage(
        &self,
        ctx: &ControlContext,
        _sin_cos_phi: (f64, f64),
        scratch: &mut Scratch,
        _memo: &mut (),
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        Ok((self.torque_warm(ctx, scratch)?, [0.0; 2]))
    }
}

impl StageLaw for Pid {
    type Memo = ();
    #[inline(always)]
    fn stage(
        &self,
        ctx: &ControlContext,
        _sin_cos_phi: (f64, f64),
        _scratch: &mut Scratch,
        _memo: &mut (),
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        self.torque_and_rate(ctx)
    }
}

impl StageLaw for dyn Controller {
    const USES_SCRATCH: bool = true;
    type Memo = ();
    #[inline]
    fn stage(
        &self,
        ctx: &ControlContext,
        _sin_cos_phi: (f64, f64),
        scratch: &mut Scratch,
        _memo: &mut (),
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        let u = self.torque_with(ctx, scratch)?;
        Ok((u, self.integral_rate(ctx)))
    }
}

/// A controller by its concrete type.
#[derive(Debug, Clone)]
pub enum Law {
    None(NoControl),
    ConstantTorque(ConstantTorque),
    Pid(Pid),
    ComputedTorque(ComputedTorque),
    Pointing(Pointing),
    AugmentedPd(AugmentedPd),
    GeometricPdFlat(GeometricPdFlat),
    GeometricPd(GeometricPd),
    /// A controller of a type this crate does not know: dynamic dispatch.
    Other(Arc<dyn Controller>),
}

impl Law {
    /// The concrete law behind `controller`.
    pub fn of(controller: &Arc<dyn Controller>) -> Self {
        let any: &dyn Any = controller.as_ref();
        if let Some(c) = any.downcast_ref::<Pid>() {
            Law::Pid(c.clone())
        } else if let Some(c) = any.downcast_ref::<ComputedTorque>() {
            Law::ComputedTorque(c.clone())
        } else if let Some(c) = any.downcast_ref::<Pointing>() {
            Law::Pointing(c.clone())
        } else if let Some(c) = any.downcast_ref::<AugmentedPd>() {
            Law::AugmentedPd(c.clone())
        } else if let Some(c) = any.downcast_ref::<GeometricPdFlat>() {
            Law::GeometricPdFlat(c.clone())
        } else if let Some(c) = any.downcast_ref::<GeometricPd>() {
            Law::GeometricPd(*c)
        } else if let Some(c) = any.downcast_ref::<ConstantTorque>() {
            Law::ConstantTorque(*c)
        } else if let Some(c) = any.downcast_ref::<NoControl>() {
            Law::None(*c)
        } else {
            Law::Other(controller.clone())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::law::RefSample;
    use crate::model::{Inertia, State};

    #[derive(Debug)]
    struct Foreign;
    impl Controller for Foreign {
        fn torque(&self, _ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
            Ok([1.0, 2.0])
        }
        fn integral_rate(&self, _ctx: &ControlContext) -> [f64; 2] {
            [3.0, 4.0]
        }
        fn name(&self) -> &'static str {
            "foreign"
        }
    }

    /// `stage` as the closed loop calls it: a law that does not read the reference gets a
    /// default sample in its place (so comparing with the trait on the real reference checks
    /// that it indeed ignores it).
    fn as_the_loop_calls<L: StageLaw + ?Sized>(
        law: &L,
        ctx: &ControlContext,
        scratch: &mut Scratch,
    ) -> Result<([f64; 2], [f64; 2]), ControlError> {
        let none = RefSample::default();
        let ctx = ControlContext {
            reference: if L::READS_REFERENCE {
                ctx.reference
            } else {
                &none
            },
            ..*ctx
        };
        let trig = ctx.measured.phi.sin_cos();
        law.stage(&ctx, trig, scratch, &mut L::Memo::default())
    }

    #[test]
    fn every_controller_is_recovered_and_stage_matches_the_trait() {
        let pid = Pid::new([4.0; 2], [1.0; 2], [2.0; 2])
            .unwrap()
            .with_integral_limit([0.1, 0.2])
            .unwrap();
        let all: Vec<Arc<dyn Controller>> = vec![
            Arc::new(NoControl),
            Arc::new(ConstantTorque::new([0.1, 0.2]).unwrap()),
            Arc::new(pid.clone()),
            Arc::new(pid.with_unwrapped(true)),
            Arc::new(ComputedTorque::new([1.0; 2], [2.0; 2]).unwrap()),
            Arc::new(Pointing::new(1.0, [1.0; 2]).unwrap()),
            Arc::new(AugmentedPd::new(1.0, [1.0; 2]).unwrap()),
            Arc::new(GeometricPdFlat::new(1.0, 2.0).unwrap()),
            Arc::new(GeometricPd::new(1.0, 2.0).unwrap()),
            Arc::new(Foreign),
        ];
        let flat = Inertia::new(2.0, 1.0, 4.0, 1.0).unwrap();
        let s = State::new(3.0, -0.2, 0.1, 0.05);
        let r = RefSample {
            q: [-2.9, 0.3],
            qdot: [0.1, -0.1],
            qddot: [0.0, 0.02],
        };
        for c in all {
            let law = Law::of(&c);
            assert_eq!(
                matches!(law, Law::Other(_)),
                c.name() == "foreign",
                "{}",
                c.name()
            );
            for integral in [[0.0, 0.0], [0.15, -0.3], [-0.15, 0.05]] {
                let ctx = ControlContext {
                    t: 1.0,
                    measured: &s,
                    reference: &r,
                    inertia: &flat,
                    integral,
                };
                let (mut a, mut b) = (Scratch::default(), Scratch::default());
                let want = (c.torque_with(&ctx, &mut a).unwrap(), c.integral_rate(&ctx));
                let got = match &law {
                    Law::None(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::ConstantTorque(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::Pid(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::ComputedTorque(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::Pointing(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::AugmentedPd(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::GeometricPdFlat(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::GeometricPd(l) => as_the_loop_calls(l, &ctx, &mut b),
                    Law::Other(l) => as_the_loop_calls(l.as_ref(), &ctx, &mut b),
                }
                .unwrap();
                assert_eq!(
                    (want.0.map(f64::to_bits), want.1.map(f64::to_bits)),
                    (got.0.map(f64::to_bits), got.1.map(f64::to_bits)),
                    "{}",
                    c.name()
                );
            }
        }
    }
}
