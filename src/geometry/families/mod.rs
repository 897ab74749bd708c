//! Geodesic families between two points and their one-unknown solves (docs/theory.md section 10.2):
//! the candidates that [`minimal`](crate::geometry::minimal) minimizes over.
//!
//! * monotone arcs (phi monotone: crossing, or bound without turning point), s = c^2 in
//!   [0, min over the arc of a); dtheta -> infinity when the arc meets an a_min parallel;
//! * bound paths with n >= 1 turning points, leaving up or down, when both ends lie in the same
//!   band, s in (a_min, min(a(psi_p), a(psi_r))]; dtheta -> infinity as s -> a_min;
//! * meridians (dtheta = 0, c = 0) and parallels (both ends on the same critical parallel).
//!
//! Each family is bracketed and solved by Brent's method in a variable chosen for precision:
//! c itself for small c, top = a_max - s near the a_max parallel, eps = a_min - s near the
//! separatrix, and v = -ln(eps / eps_0) where dtheta grows like log(1/eps) (linear in v).
//! In the crossing regime (no turning point) safeguarded Newton steps with the analytic
//! derivative dI1/ds replace Brent: in c, and in v for arcs through an a_min parallel.
//! A constant-a model gives the first guess, or, for a sequence of nearby targets, the root
//! of the previous solve (`Hints`: secant steps from it for bound families). Lifts are pruned
//! with the flat bounds sqrt(a_min dtheta^2 + jy dphi^2) <= L <= sqrt(a_max dtheta^2 + jy dphi^2),
//! and bound families also by their total phi variation (see `candidates_hinted`).
//!
//! Split by job: [`common`] holds the types and tolerances the solvers share (a leaf),
//! [`monotone`] and [`bound`] solve one family each, and [`candidates`] enumerates the lifts and
//! families of a target and collects their solutions.

pub(crate) mod bound;
pub(crate) mod candidates;
pub(crate) mod common;
pub(crate) mod monotone;
