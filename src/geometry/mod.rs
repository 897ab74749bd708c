//! Exact geometry of the double-gimbal torus (docs/theory.md sections 4-7 and 10).
//!
//! Pure functions of an [`Inertia`](crate::model::Inertia) and points/vectors: minimal geodesics
//! and distance ([`minimal`]), exp and log maps ([`exp`], [`log`]), parallel transport and
//! holonomy ([`transport`]), the cut locus ([`cut_locus`]) and the injectivity radius
//! ([`injectivity`]). Independent checks: geodesic shooting ([`shooting`]) and a grid Dijkstra
//! upper bound ([`dijkstra`]).
//!
//! Layout: the types the solvers share are in leaf files that import nothing from this module,
//! [`geodesic`] ([`Geodesic`](geodesic::Geodesic), [`Family`](geodesic::Family), the tie
//! tolerances) and [`error`]; the family solves behind [`minimal`] are in [`families`]. No file of
//! the module imports from this mod.rs (check: `scripts/module_cycles.py`).
//!
//! Conventions: points are [`Config`](crate::torus::Config) (theta, phi) in radians, velocities
//! `[theta_dot, phi_dot]`. No I/O, no threads, no allocation beyond result vectors.

pub mod clairaut;
pub mod cut_locus;
pub mod dijkstra;
pub mod error;
pub mod exp;
pub mod families;
pub mod flat;
pub mod geodesic;
pub mod injectivity;
pub mod log;
pub mod minimal;
pub mod ode;
pub mod path;
pub mod quad;
pub mod roots;
pub mod shooting;
pub mod transport;

#[cfg(test)]
pub(crate) mod testutil;

pub use crate::model::{Christoffel, christoffel, gaussian_curvature};

pub use error::{GeometryError, Result};
