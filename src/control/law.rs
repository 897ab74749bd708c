//! The controller trait and what every law shares: the context a law sees, the reference
//! sample, potentials, per-loop scratch, the error type and its checks, and the tracking error.

use crate::model::{Inertia, State};

/// Desired motion at one instant. q may be unwrapped (lifted) angles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefSample {
    /// Reference configuration (theta_r, phi_r), rad.
    pub q: [f64; 2],
    /// Reference velocity, rad/s.
    pub qdot: [f64; 2],
    /// Reference acceleration, rad/s^2.
    pub qddot: [f64; 2],
}

/// Everything a controller may read at one evaluation.
pub struct ControlContext<'a> {
    /// Time, s.
    pub t: f64,
    /// The state the controller sees (the measured one when a sensor model is on).
    pub measured: &'a State,
    /// The reference at time t.
    pub reference: &'a RefSample,
    /// The inertia the controller's model uses.
    pub inertia: &'a Inertia,
    /// the controller's internal integral states (PID integral), owned by the simulator's ODE state
    pub integral: [f64; 2],
}

/// A control potential V(q; r) on T2 with its derivatives (J, N m, N m / rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Potential {
    /// V(q), J.
    pub value: f64,
    /// dV/dq = (dV/dtheta, dV/dphi), N m.
    pub gradient: [f64; 2],
    /// d^2 V / dq^2, symmetric, N m / rad.
    pub hessian: [[f64; 2]; 2],
}

/// A feedback law u = u(t, measured state, reference, integral states).
///
/// `Any` lets the simulator recover the concrete type once per loop and dispatch statically
/// in its hot path ([`crate::control::Law`]).
pub trait Controller: std::any::Any + Send + Sync + std::fmt::Debug {
    /// Torque (u_theta, u_phi). Pure given ctx, so it can be evaluated in every integrator stage.
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError>;
    /// d/dt of the internal integral states (PID: the error, with anti-windup clamping). Default zero.
    fn integral_rate(&self, _ctx: &ControlContext) -> [f64; 2] {
        [0.0; 2]
    }
    /// The control potential at configuration q for reference r, if the controller has one.
    fn potential(&self, _q: [f64; 2], _r: &RefSample) -> Option<Potential> {
        None
    }
    /// True when [`Controller::potential`] is a smooth (C2) function on all of T2, so that the
    /// equilibrium analysis ([`crate::analysis`]) applies. Default false.
    fn has_smooth_potential(&self) -> bool {
        false
    }
    fn name(&self) -> &'static str;
    /// True when the law tracks a reference (every controller but the open-loop inputs).
    fn needs_reference(&self) -> bool {
        self.open_loop_torque().is_none()
    }
    /// For an open-loop input (a torque that ignores state and reference): that torque, so a
    /// simulation on the ideal plant can take its fast path. Default `None` (feedback).
    fn open_loop_torque(&self) -> Option<[f64; 2]> {
        None
    }
    /// The torque with per-loop scratch state (warm starts) that the simulator owns and carries
    /// from one evaluation to the next. Default: [`Controller::torque`].
    fn torque_with(
        &self,
        ctx: &ControlContext,
        _scratch: &mut Scratch,
    ) -> Result<[f64; 2], ControlError> {
        self.torque(ctx)
    }
}

/// Per-loop scratch state of a controller (owned by the simulator, part of the loop state so a
/// failed step rolls it back): warm-start hints and what the last evaluation found.
#[derive(Debug, Clone, Copy, Default)]
pub struct Scratch {
    /// Warm start of the log map (geometric PD).
    pub log_hint: crate::geometry::log::LogHint,
    /// The last evaluation found the state on the cut locus of the reference (geometric PD).
    pub on_cut_locus: bool,
}

/// Why a controller could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A gain or parameter is NaN or infinite. `axis` is 0 (theta) or 1 (phi) for per-axis gains.
    #[error("{controller}: parameter {name}{} must be finite, got {value}", axis_suffix(*.axis))]
    NonFinite {
        controller: &'static str,
        name: &'static str,
        axis: Option<usize>,
        value: f64,
    },
    /// A gain that must be >= 0 is negative.
    #[error("{controller}: gain {name}{} must be >= 0, got {value}", axis_suffix(*.axis))]
    Negative {
        controller: &'static str,
        name: &'static str,
        axis: Option<usize>,
        value: f64,
    },
    /// A gain that must be > 0 is zero or negative.
    #[error("{controller}: gain {name}{} must be > 0, got {value}", axis_suffix(*.axis))]
    NotPositive {
        controller: &'static str,
        name: &'static str,
        axis: Option<usize>,
        value: f64,
    },
    /// The controller needs a flat inertia (jz = jx) and got a curved one.
    #[error(
        "{controller} needs a flat inertia (|jz - jx| <= 1e-12 relative), got jx = {jx}, jz = {jz}; \
         curved inertias use the geometric PD on the exact log map (docs/theory.md section 9.6)"
    )]
    NonFlatInertia {
        controller: &'static str,
        jx: f64,
        jz: f64,
    },
    /// A geometric computation (log map, transport) failed.
    #[error("{controller}: geometry failed: {detail}")]
    Geometry {
        controller: &'static str,
        detail: String,
    },
    /// The state or reference handed to the controller is not finite.
    #[error("{controller}: non-finite input {what}")]
    NonFiniteInput {
        controller: &'static str,
        what: &'static str,
    },
}

fn axis_suffix(axis: Option<usize>) -> String {
    match axis {
        Some(0) => "[theta]".to_string(),
        Some(1) => "[phi]".to_string(),
        Some(i) => format!("[{i}]"),
        None => String::new(),
    }
}

/// Require a finite scalar.
pub(crate) fn check_finite(
    controller: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ControlError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ControlError::NonFinite {
            controller,
            name,
            axis: None,
            value,
        })
    }
}

/// Require finite, >= 0 gains on both axes.
pub(crate) fn check_nonneg2(
    controller: &'static str,
    name: &'static str,
    v: [f64; 2],
) -> Result<(), ControlError> {
    for (i, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(ControlError::NonFinite {
                controller,
                name,
                axis: Some(i),
                value,
            });
        }
        if value < 0.0 {
            return Err(ControlError::Negative {
                controller,
                name,
                axis: Some(i),
                value,
            });
        }
    }
    Ok(())
}

/// Require a finite scalar gain >= 0.
pub(crate) fn check_nonneg(
    controller: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ControlError> {
    check_finite(controller, name, value)?;
    if value < 0.0 {
        Err(ControlError::Negative {
            controller,
            name,
            axis: None,
            value,
        })
    } else {
        Ok(())
    }
}

/// Require a finite measured state and reference.
#[inline]
pub(crate) fn check_inputs(
    controller: &'static str,
    ctx: &ControlContext,
) -> Result<(), ControlError> {
    if !ctx.measured.is_finite() {
        return Err(ControlError::NonFiniteInput {
            controller,
            what: "measured state",
        });
    }
    let r = ctx.reference;
    if !r
        .q
        .iter()
        .chain(&r.qdot)
        .chain(&r.qddot)
        .all(|x| x.is_finite())
    {
        return Err(ControlError::NonFiniteInput {
            controller,
            what: "reference",
        });
    }
    Ok(())
}

/// e = q - r, the shortest signed difference per coordinate, each in (-pi, pi].
#[inline]
pub fn wrapped_error(q: [f64; 2], r: [f64; 2]) -> [f64; 2] {
    [
        crate::torus::shortest_diff(q[0], r[0]),
        crate::torus::shortest_diff(q[1], r[1]),
    ]
}

/// Tracking error of a state against a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingError {
    /// e = shortest_diff(q, r) per axis, rad, each in (-pi, pi].
    pub e: [f64; 2],
    /// edot = qdot - rdot, rad/s.
    pub edot: [f64; 2],
    /// |e|_g = sqrt(a(phi) e_theta^2 + jy e_phi^2), the metric norm at q (units sqrt(kg m^2) rad).
    pub norm: f64,
}

/// The tracking error the service reports: shortest signed differences and their metric norm
/// (docs/theory.md section 2, g(v, v) = v^T M(phi) v).
pub fn tracking_error(inertia: &Inertia, s: &State, r: &RefSample) -> TrackingError {
    let e = wrapped_error([s.theta, s.phi], r.q);
    let edot = [s.theta_dot - r.qdot[0], s.phi_dot - r.qdot[1]];
    let norm = (inertia.a(s.phi) * e[0] * e[0] + inertia.jy() * e[1] * e[1]).sqrt();
    TrackingError { e, edot, norm }
}

/// What a law on the wrapped error starts from (see [`checked_error`]).
pub(crate) struct Checked {
    /// The measured configuration, rad.
    pub(crate) q: [f64; 2],
    /// The measured velocity, rad/s.
    pub(crate) qdot: [f64; 2],
    /// e = q - r per coordinate, in (-pi, pi].
    pub(crate) e: [f64; 2],
}

/// The inputs checked ([`check_inputs`]), the measured configuration and velocity, and the
/// wrapped error against the reference.
#[inline(always)]
pub(crate) fn checked_error(
    controller: &'static str,
    ctx: &ControlContext,
) -> Result<Checked, ControlError> {
    check_inputs(controller, ctx)?;
    let (q, qdot) = q_qdot(ctx.measured);
    Ok(Checked {
        q,
        qdot,
        e: wrapped_error(q, ctx.reference.q),
    })
}

/// The measured configuration and velocity as arrays.
#[inline]
pub(crate) fn q_qdot(s: &State) -> ([f64; 2], [f64; 2]) {
    ([s.theta, s.phi], [s.theta_dot, s.phi_dot])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn tracking_error_wraps_and_uses_the_metric() {
        let inertia = Inertia::figure10();
        let s = State::new(PI - 0.1, 0.0, 1.0, 2.0);
        let r = RefSample {
            q: [-PI + 0.1, 0.3],
            qdot: [0.5, 0.5],
            qddot: [0.0; 2],
        };
        let t = tracking_error(&inertia, &s, &r);
        assert!((t.e[0] + 0.2).abs() < 1e-12 && (t.e[1] + 0.3).abs() < 1e-15);
        assert_eq!(t.edot, [0.5, 1.5]);
        // a(0) = iz + jz = 4, jy = 4.
        assert!((t.norm - (4.0 * 0.04 + 4.0 * 0.09f64).sqrt()).abs() < 1e-12);
    }
}
