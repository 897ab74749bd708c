//! Geometric PD on the flat DGT (docs/theory.md section 9.5; article (61)-(73)). Flat inertias only (jz = jx,
//! [`crate::model::Inertia::is_flat`]); a curved inertia is an error ([`ControlError::NonFlatInertia`]).
//!
//! On the flat DGT M = diag(a, jy) is constant and the minimal displacement from r to q is the
//! componentwise shortest difference e = shortest_diff(q, r) (dist^2 = a e_theta^2 + jy e_phi^2).
//! With phi_err = beta/2 dist^2(r, q):
//!
//!   u = M (rddot - beta e - alpha edot),   edot = qdot - rdot,   so   eddot + alpha edot + beta e = 0  (73).
//!
//! beta in 1/s^2, alpha in 1/s (scalars, >= 0). Undefined on the cut locus of r (e_i = pi): there the
//! minimal displacement jumps; this implementation then uses e_i = +pi (shortest_diff's convention).

use super::law::{
    Checked, ControlContext, ControlError, Controller, Potential, RefSample, check_nonneg,
    checked_error, wrapped_error,
};
use crate::model::Inertia;

/// The flat-torus geometric PD.
#[derive(Debug, Clone, PartialEq)]
pub struct GeometricPdFlat {
    beta: f64,
    alpha: f64,
}

const NAME: &str = "geometric_pd";

impl GeometricPdFlat {
    /// beta >= 0 (1/s^2), alpha >= 0 (1/s), finite.
    pub fn new(beta: f64, alpha: f64) -> Result<Self, ControlError> {
        check_nonneg(NAME, "beta", beta)?;
        check_nonneg(NAME, "alpha", alpha)?;
        Ok(Self { beta, alpha })
    }
    pub fn beta(&self) -> f64 {
        self.beta
    }
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
    /// The control potential V = beta/2 dist^2(r, q) = beta/2 (a e_theta^2 + jy e_phi^2) (J), gradient
    /// beta M e, Hessian beta M; flat inertias only. Not smooth on the cut locus of r (e_i = pi), so the
    /// trait's [`Controller::potential`] (which has no inertia argument) returns None for this controller.
    pub fn potential_energy(
        &self,
        inertia: &Inertia,
        q: [f64; 2],
        r: &RefSample,
    ) -> Result<Potential, ControlError> {
        Self::check_inertia(inertia)?;
        let e = wrapped_error(q, r.q);
        let (a, jy, b) = (inertia.a(q[1]), inertia.jy(), self.beta);
        Ok(Potential {
            value: 0.5 * b * (a * e[0] * e[0] + jy * e[1] * e[1]),
            gradient: [b * a * e[0], b * jy * e[1]],
            hessian: [[b * a, 0.0], [0.0, b * jy]],
        })
    }

    /// [`Controller::torque`] given (sin phi, cos phi) of the measured phi (the same bits).
    #[inline(always)]
    pub fn torque_at(
        &self,
        ctx: &ControlContext,
        (_, cos_phi): (f64, f64),
    ) -> Result<[f64; 2], ControlError> {
        Self::check_inertia(ctx.inertia)?;
        let Checked { qdot, e, .. } = checked_error(NAME, ctx)?;
        let r = ctx.reference;
        let m = [ctx.inertia.a_of_cos(cos_phi), ctx.inertia.jy()];
        Ok(std::array::from_fn(|i| {
            m[i] * (r.qddot[i] - self.beta * e[i] - self.alpha * (qdot[i] - r.qdot[i]))
        }))
    }

    /// Err unless `inertia` is flat. Call at configuration time to reject early.
    #[inline]
    pub fn check_inertia(inertia: &Inertia) -> Result<(), ControlError> {
        if inertia.is_flat() {
            Ok(())
        } else {
            Err(ControlError::NonFlatInertia {
                controller: NAME,
                jx: inertia.jx(),
                jz: inertia.jz(),
            })
        }
    }
}

impl Controller for GeometricPdFlat {
    #[inline(always)]
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        self.torque_at(ctx, ctx.measured.phi.sin_cos())
    }

    fn name(&self) -> &'static str {
        NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::testing::{ClosedLoop, linear_error, sinusoid, trajectory};
    use crate::model::State;

    #[test]
    fn error_obeys_eddot_alpha_edot_beta_e() {
        let inertia = Inertia::new(2.0, 1.5, 4.0, 1.5).unwrap();
        assert!(inertia.is_flat());
        let (beta, alpha) = (6.0, 3.0);
        let c = GeometricPdFlat::new(beta, alpha).unwrap();
        let start = State::new(1.2, -0.5, 0.0, 0.4);
        let r0 = sinusoid(0.0);
        let e0 = [start.theta - r0.q[0], start.phi - r0.q[1]];
        let v0 = [start.theta_dot - r0.qdot[0], start.phi_dot - r0.qdot[1]];
        let dt = 1e-3;
        let traj = trajectory(&ClosedLoop::new(&c, &inertia, sinusoid), start, dt, 10_000);
        let mut worst: f64 = 0.0;
        for (k, x) in traj.iter().enumerate().step_by(50) {
            let t = k as f64 * dt;
            let r = sinusoid(t);
            for i in 0..2 {
                let e = crate::torus::shortest_diff(x[i], r.q[i]);
                worst = worst.max((e - linear_error(beta, alpha, e0[i], v0[i], t)).abs());
            }
        }
        assert!(worst < 1e-7, "{worst}");
    }

    #[test]
    fn non_flat_inertia_is_an_error_and_bad_gains_rejected() {
        let c = GeometricPdFlat::new(1.0, 1.0).unwrap();
        let inertia = Inertia::figure10();
        let s = State::default();
        let r = RefSample::default();
        let ctx = ControlContext {
            t: 0.0,
            measured: &s,
            reference: &r,
            inertia: &inertia,
            integral: [0.0; 2],
        };
        assert!(matches!(
            c.torque(&ctx),
            Err(ControlError::NonFlatInertia { .. })
        ));
        assert!(c.potential_energy(&inertia, [0.0; 2], &r).is_err());
        let flat = Inertia::new(1.0, 2.0, 3.0, 2.0).unwrap();
        let p = c.potential_energy(&flat, [0.5, -0.25], &r).unwrap();
        // a = iz + jx = 3, jy = 3: V = 1/2 (3 * 0.25 + 3 * 0.0625).
        assert!((p.value - 0.5 * (0.75 + 0.1875)).abs() < 1e-15);
        assert!(GeometricPdFlat::new(-1.0, 1.0).is_err());
        assert!(GeometricPdFlat::new(1.0, f64::NAN).is_err());
    }
}
