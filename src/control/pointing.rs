//! Gravity-like pointing (docs/theory.md section 9.3; article (35)-(37), (41), (42)).
//!
//! A virtual uniform field g = Kp (cos psi cos alpha, cos psi sin alpha, sin psi) pulls a unit mass at
//! the tip of the LOS. Potential (sign as in docs/theory.md (38); the article's printed (38) has a
//! sign typo, docs/theory.md section 15)
//!
//!   V = -LOS . g = -Kp (sin phi sin psi + cos(alpha - theta) cos phi cos psi)          [J]
//!
//! and u = -dV - Kd qdot:
//!
//!   u_theta = Kp cos psi cos phi sin(alpha - theta) - kd_theta thetadot
//!   u_phi   = Kp (cos phi sin psi - cos(alpha - theta) cos psi sin phi) - kd_phi phidot.
//!
//! Kp (N m) is the field strength, kd (N m s/rad) per axis. The target direction (alpha, psi)
//! (azimuth, elevation, rad) is read from the reference: `ctx.reference.q` is taken as (alpha, psi),
//! unless the controller was built with a fixed direction ([`Pointing::with_direction`]). Because V
//! depends on the direction only through LOS(alpha, psi), either preimage (alpha, psi) or
//! (alpha + pi, pi - psi) of a direction reference gives the same torque, and any configuration
//! reference r means "point where r points". The reference velocity is ignored (regulation design).
//! alpha - theta is taken through `shortest_diff`.

use super::law::{
    ControlContext, ControlError, Controller, Potential, RefSample, check_inputs, check_nonneg,
    check_nonneg2,
};
use crate::torus::shortest_diff;

/// The gravity-like pointing controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Pointing {
    kp: f64,
    kd: [f64; 2],
    direction: Option<[f64; 2]>,
}

const NAME: &str = "pointing";

impl Pointing {
    /// Field strength kp >= 0 (N m), damping kd >= 0 per axis (N m s/rad), all finite.
    pub fn new(kp: f64, kd: [f64; 2]) -> Result<Self, ControlError> {
        check_nonneg(NAME, "kp", kp)?;
        check_nonneg2(NAME, "kd", kd)?;
        Ok(Self {
            kp,
            kd,
            direction: None,
        })
    }

    /// Fix the target direction [alpha, psi] (rad) instead of reading it from the reference.
    pub fn with_direction(mut self, direction: [f64; 2]) -> Result<Self, ControlError> {
        for (i, &value) in direction.iter().enumerate() {
            if !value.is_finite() {
                return Err(ControlError::NonFinite {
                    controller: NAME,
                    name: "direction",
                    axis: Some(i),
                    value,
                });
            }
        }
        self.direction = Some(direction);
        Ok(self)
    }

    pub fn kp(&self) -> f64 {
        self.kp
    }
    pub fn kd(&self) -> [f64; 2] {
        self.kd
    }
    pub fn fixed_direction(&self) -> Option<[f64; 2]> {
        self.direction
    }

    /// The target (alpha, psi) used for reference `r`.
    #[inline]
    pub fn target(&self, r: &RefSample) -> [f64; 2] {
        self.direction.unwrap_or(r.q)
    }

    /// -dV/dq at q for target (alpha, psi): the stiffness part of the torque.
    #[inline]
    fn restoring(&self, q: [f64; 2], target: [f64; 2]) -> [f64; 2] {
        self.restoring_with(q[0], q[1].sin_cos(), target[0], target[1].sin_cos())
    }

    /// [`Pointing::restoring`] given (sin phi, cos phi) of q and (sin psi, cos psi) of the
    /// target elevation.
    #[inline(always)]
    fn restoring_with(
        &self,
        theta: f64,
        (sp, cp): (f64, f64),
        alpha: f64,
        (ss, cs): (f64, f64),
    ) -> [f64; 2] {
        let (sd, cd) = shortest_diff(alpha, theta).sin_cos();
        [self.kp * cs * cp * sd, self.kp * (cp * ss - cd * cs * sp)]
    }

    /// [`Controller::torque`] given (sin phi, cos phi) of the measured phi, with the target
    /// elevation's sine and cosine taken from `memo` when it holds them for this elevation
    /// (and stored there otherwise): the same bits, one `sin_cos` fewer per evaluation while
    /// the target stays put.
    #[inline(always)]
    pub fn torque_memo(
        &self,
        ctx: &ControlContext,
        sin_cos_phi: (f64, f64),
        memo: &mut TargetTrig,
    ) -> Result<[f64; 2], ControlError> {
        check_inputs(NAME, ctx)?;
        let s = ctx.measured;
        let [alpha, psi] = self.target(ctx.reference);
        let f = self.restoring_with(s.theta, sin_cos_phi, alpha, memo.of(psi));
        Ok([
            f[0] - self.kd[0] * s.theta_dot,
            f[1] - self.kd[1] * s.phi_dot,
        ])
    }
}

/// (sin psi, cos psi) of the last target elevation psi, by psi's bits (see
/// [`Pointing::torque_memo`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct TargetTrig {
    key: Option<u64>,
    sin_cos: (f64, f64),
}

impl TargetTrig {
    /// (sin psi, cos psi), from the memo when it holds this psi.
    #[inline(always)]
    pub fn of(&mut self, psi: f64) -> (f64, f64) {
        if self.key != Some(psi.to_bits()) {
            self.key = Some(psi.to_bits());
            self.sin_cos = psi.sin_cos();
        }
        self.sin_cos
    }
}

impl Controller for Pointing {
    #[inline(always)]
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        self.torque_memo(ctx, ctx.measured.phi.sin_cos(), &mut TargetTrig::default())
    }

    fn potential(&self, q: [f64; 2], r: &RefSample) -> Option<Potential> {
        let [alpha, psi] = self.target(r);
        let (sd, cd) = shortest_diff(alpha, q[0]).sin_cos();
        let (sp, cp) = q[1].sin_cos();
        let (ss, cs) = psi.sin_cos();
        let k = self.kp;
        let value = -k * (sp * ss + cd * cp * cs);
        let g = self.restoring(q, [alpha, psi]);
        // d/dtheta sin(alpha - theta) = -cos(alpha - theta), d/dtheta cos(alpha - theta) = sin(alpha - theta).
        let h_tt = k * cs * cp * cd;
        let h_tp = k * cs * sp * sd;
        let h_pp = k * (sp * ss + cd * cp * cs);
        Some(Potential {
            value,
            gradient: [-g[0], -g[1]],
            hessian: [[h_tt, h_tp], [h_tp, h_pp]],
        })
    }

    fn has_smooth_potential(&self) -> bool {
        true
    }

    fn name(&self) -> &'static str {
        NAME
    }
}

/// Angle (rad) between LOS(q) and the direction (alpha, psi), computed as atan2(|a x b|, a . b) so it is
/// accurate near zero.
pub fn pointing_error_angle(q: [f64; 2], direction: [f64; 2]) -> f64 {
    let a = crate::model::line_of_sight(q[0], q[1]);
    let b = crate::model::line_of_sight(direction[0], direction[1]);
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let cross = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    cross.atan2(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::testing::{ClosedLoop, simulate};
    use crate::model::{Inertia, State};
    use crate::plant::rng::Xoshiro256StarStar;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    #[test]
    fn a_memo_carried_across_changing_targets_gives_the_formula_bits() {
        // One memo through targets that change, repeat and come back (as a loop's stages see
        // them); every torque must be the module's formula evaluated afresh.
        let c = Pointing::new(1.7, [0.4, 0.9]).unwrap();
        let inertia = Inertia::figure10();
        let s = State::new(2.9, -0.7, 0.3, -0.2);
        let (sp, cp) = s.phi.sin_cos();
        let mut memo = TargetTrig::default();
        for psi in [0.4, 0.4, -1.2, 0.4, 0.0, -0.0, 1.5, 1.5] {
            let r = RefSample {
                q: [-2.8, psi],
                ..RefSample::default()
            };
            let ctx = ControlContext {
                t: 0.0,
                measured: &s,
                reference: &r,
                inertia: &inertia,
                integral: [0.0; 2],
            };
            let got = c.torque_memo(&ctx, (sp, cp), &mut memo).unwrap();
            let (sd, cd) = shortest_diff(-2.8, s.theta).sin_cos();
            let (ss, cs) = psi.sin_cos();
            let want = [
                1.7 * cs * cp * sd - 0.4 * s.theta_dot,
                1.7 * (cp * ss - cd * cs * sp) - 0.9 * s.phi_dot,
            ];
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "psi {psi}");
        }
    }

    fn torque_at_rest(c: &Pointing, q: [f64; 2], r: &RefSample) -> [f64; 2] {
        let s = State::new(q[0], q[1], 0.0, 0.0);
        let inertia = Inertia::figure10();
        c.torque(&ControlContext {
            t: 0.0,
            measured: &s,
            reference: r,
            inertia: &inertia,
            integral: [0.0; 2],
        })
        .unwrap()
    }

    #[test]
    fn torque_is_minus_the_gradient_of_v_and_hessian_matches() {
        let c = Pointing::new(2.5, [0.0; 2]).unwrap();
        let r = RefSample {
            q: [0.7, 0.4],
            ..Default::default()
        };
        let h = 1e-5;
        for k in 0..30 {
            let q = [-3.0 + 0.21 * k as f64, -1.5 + 0.1 * k as f64];
            let v = |q: [f64; 2]| c.potential(q, &r).unwrap().value;
            let fd0 = (v([q[0] + h, q[1]]) - v([q[0] - h, q[1]])) / (2.0 * h);
            let fd1 = (v([q[0], q[1] + h]) - v([q[0], q[1] - h])) / (2.0 * h);
            let u = torque_at_rest(&c, q, &r);
            assert!((u[0] + fd0).abs() < 1e-8 && (u[1] + fd1).abs() < 1e-8);
            // V = -LOS . g directly.
            let los = crate::model::line_of_sight(q[0], q[1]);
            let g = crate::model::line_of_sight(0.7, 0.4);
            let direct = -2.5 * (los[0] * g[0] + los[1] * g[1] + los[2] * g[2]);
            assert!((v(q) - direct).abs() < 1e-14);
            let p = c.potential(q, &r).unwrap();
            let gr = |q: [f64; 2]| c.potential(q, &r).unwrap().gradient;
            for j in 0..2 {
                let mut qp = q;
                let mut qm = q;
                qp[j] += h;
                qm[j] -= h;
                for i in 0..2 {
                    assert!((p.hessian[i][j] - (gr(qp)[i] - gr(qm)[i]) / (2.0 * h)).abs() < 1e-8);
                }
            }
        }
    }

    #[test]
    fn gimbal_lock_saddles_and_maxima_give_zero_torque_at_rest() {
        let (alpha, psi) = (0.6, 0.35);
        let c = Pointing::new(3.0, [1.0; 2]).unwrap();
        let r = RefSample {
            q: [alpha, psi],
            ..Default::default()
        };
        let eq = [
            [alpha, psi],
            [alpha + PI, PI - psi],
            [alpha, psi + PI],
            [alpha + PI, -psi],
            [alpha + FRAC_PI_2, FRAC_PI_2],
            [alpha + FRAC_PI_2, -FRAC_PI_2],
            [alpha - FRAC_PI_2, FRAC_PI_2],
            [alpha - FRAC_PI_2, -FRAC_PI_2],
        ];
        for q in eq {
            let u = torque_at_rest(&c, q, &r);
            assert!(u[0].abs() < 1e-14 && u[1].abs() < 1e-14, "{q:?} -> {u:?}");
        }
        // And a generic configuration is not an equilibrium.
        let u = torque_at_rest(&c, [0.0, 0.0], &r);
        assert!(u[0].abs() + u[1].abs() > 0.1);
    }

    #[test]
    fn from_100_random_rest_configurations_the_los_reaches_the_target() {
        let inertia = Inertia::figure10();
        let (alpha, psi) = (1.1, 0.5);
        // Near critical damping at the minimum: kd_phi = 2 sqrt(kp jy), kd_theta ~ 2 sqrt(kp cos^2 psi a(psi)).
        let c = Pointing::new(4.0, [7.0, 8.0]).unwrap();
        let r = RefSample {
            q: [alpha, psi],
            ..Default::default()
        };
        let mut rng = Xoshiro256StarStar::seed_from_u64(2008);
        let mut failures = Vec::new();
        for _ in 0..100 {
            let q0 = [rng.next_f64() * TAU, rng.next_f64() * TAU];
            let end = simulate(
                &ClosedLoop::new(&c, &inertia, |_| r),
                State::new(q0[0], q0[1], 0.0, 0.0),
                0.01,
                6_000,
            );
            let err = pointing_error_angle([end.x[0], end.x[1]], [alpha, psi]);
            if err >= 1e-6 {
                failures.push((q0, end.x, err));
            }
        }
        // Only the measure-zero stable manifolds of the saddles/maxima can fail; random draws miss them.
        assert!(failures.is_empty(), "{failures:?}");
    }

    #[test]
    fn direction_through_either_preimage_gives_the_same_torque() {
        let c = Pointing::new(2.0, [0.5; 2]).unwrap();
        let a = RefSample {
            q: [0.3, 0.2],
            ..Default::default()
        };
        let b = RefSample {
            q: [0.3 + PI, PI - 0.2],
            ..Default::default()
        };
        let fixed = c.clone().with_direction([0.3, 0.2]).unwrap();
        for q in [[0.0, 0.0], [2.0, -1.0], [4.0, 2.5]] {
            let (ua, ub, uf) = (
                torque_at_rest(&c, q, &a),
                torque_at_rest(&c, q, &b),
                torque_at_rest(&fixed, q, &b),
            );
            for i in 0..2 {
                assert!((ua[i] - ub[i]).abs() < 1e-14 && (ua[i] - uf[i]).abs() < 1e-14);
            }
        }
        assert!(Pointing::new(-1.0, [0.0; 2]).is_err());
        assert!(Pointing::new(f64::NAN, [0.0; 2]).is_err());
        assert!(Pointing::new(1.0, [0.0, -2.0]).is_err());
        assert!(c.with_direction([f64::NAN, 0.0]).is_err());
    }
}
