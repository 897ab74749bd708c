//! Geometric PD on the DGT for any inertia (docs/theory.md section 9.6, after Bullo and Lewis).
//!
//! With v = log_q(r) (the exact log map, warm-started between calls) and P the parallel
//! transport from r to q along the minimal geodesic:
//!
//! ```text
//! u = M(q) [ beta v - alpha (qdot - P rdot) + P (rddot + Gamma(r)(rdot, rdot)) ]
//! ```
//!
//! The last term is the feedforward: the covariant acceleration of the reference, transported to
//! q. It is the covariant derivative of P rdot along q up to terms of order dist(q, r) |rdot|^2 K
//! (exact for setpoints, where rdot = rddot = 0, and on the flat torus). With rdot = 0 the
//! mechanism is a spring-damper along the geodesic to r: started at rest, q stays on that geodesic.
//!
//! On the cut locus of r the log map has several values; [`crate::geometry::log`] picks the
//! geodesic with the smallest counter-clockwise frame angle (deterministic), and the state
//! reports `on_cut_locus`. Units: beta 1/s^2, alpha 1/s.

use super::law::{ControlContext, ControlError, Controller, Scratch, check_inputs, q_qdot};
use crate::geometry::{log::log_warm, transport::transport_along_geodesic};
use crate::model::{Inertia, christoffel};
use crate::torus::Config;

const NAME: &str = "geometric_pd";

/// Geometric PD with exact log map; any inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometricPd {
    beta: f64,
    alpha: f64,
}

impl GeometricPd {
    /// Validated gains (finite, >= 0).
    pub fn new(beta: f64, alpha: f64) -> Result<Self, ControlError> {
        super::law::check_nonneg(NAME, "beta", beta)?;
        super::law::check_nonneg(NAME, "alpha", alpha)?;
        Ok(Self { beta, alpha })
    }

    /// The torque, with the log map warm-started from `scratch`.
    pub fn torque_warm(
        &self,
        ctx: &ControlContext,
        scratch: &mut Scratch,
    ) -> Result<[f64; 2], ControlError> {
        check_inputs(NAME, ctx)?;
        let inertia: &Inertia = ctx.inertia;
        let (q, qdot) = q_qdot(ctx.measured);
        let r = ctx.reference;
        let (qc, rc) = (Config::new(q[0], q[1]), Config::new(r.q[0], r.q[1]));
        let l = log_warm(inertia, qc, rc, &mut scratch.log_hint)
            .map_err(|e| geometry(e.to_string()))?;
        scratch.on_cut_locus = l.on_cut_locus;
        let moving = r.qdot != [0.0; 2] || r.qddot != [0.0; 2];
        let (w, ff) = if moving {
            let g = christoffel(inertia, r.q[1]).contract(r.qdot, r.qdot);
            let acc = [r.qddot[0] + g[0], r.qddot[1] + g[1]];
            let w = transport_along_geodesic(inertia, rc, qc, r.qdot)
                .map_err(|e| geometry(e.to_string()))?;
            let f = transport_along_geodesic(inertia, rc, qc, acc)
                .map_err(|e| geometry(e.to_string()))?;
            (w.vector, f.vector)
        } else {
            ([0.0; 2], [0.0; 2])
        };
        let m = [inertia.a(q[1]), inertia.jy()];
        let v = l.velocity;
        Ok(std::array::from_fn(|i| {
            m[i] * (self.beta * v[i] - self.alpha * (qdot[i] - w[i]) + ff[i])
        }))
    }
}

fn geometry(detail: String) -> ControlError {
    ControlError::Geometry {
        controller: NAME,
        detail,
    }
}

impl Controller for GeometricPd {
    fn torque(&self, ctx: &ControlContext) -> Result<[f64; 2], ControlError> {
        self.torque_warm(ctx, &mut Scratch::default())
    }

    fn torque_with(
        &self,
        ctx: &ControlContext,
        scratch: &mut Scratch,
    ) -> Result<[f64; 2], ControlError> {
        self.torque_warm(ctx, scratch)
    }

    fn name(&self) -> &'static str {
        NAME
    }
}
