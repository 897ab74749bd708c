//! Exact geometry of the double-gimbal torus (docs/theory.md sections 4-7 and 10).
//!
//! Pure functions of an [`Inertia`](crate::model::Inertia) and points/vectors: minimal geodesics
//! and distance ([`minimal`]), exp and log maps ([`exp`], [`log`]), parallel transport and
//! holonomy ([`transport`]), the cut locus ([`cut_locus`]) and the injectivity radius
//! ([`injectivity`]). Independent checks: geodesic shooting ([`shooting`]) and a grid Dijkstra
//! upper bound ([`dijkstra`]).
//!
//! Conventions: points are [`Config`](crate::torus::Config) (theta, phi) in radians, velocities
//! `[theta_dot, phi_dot]`. No I/O, no threads, no allocation beyond result vectors.

pub mod clairaut;
pub mod cut_locus;
pub mod dijkstra;
pub mod exp;
pub mod families;
pub mod flat;
pub mod injectivity;
pub mod log;
pub mod minimal;
pub mod ode;
pub mod quad;
pub mod roots;
pub mod shooting;
pub mod transport;

#[cfg(test)]
pub(crate) mod testutil;

pub use crate::model::{Christoffel, christoffel, gaussian_curvature};

/// Why a geometric computation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// An input coordinate or vector was NaN or infinite.
    #[error("non-finite input: {what}")]
    NonFinite { what: &'static str },
    /// An iteration did not reach its tolerance.
    #[error("{what} did not converge after {iterations} iterations (residual {residual:e})")]
    NotConverged {
        what: &'static str,
        iterations: usize,
        residual: f64,
    },
    /// An argument is outside its documented range.
    #[error("invalid argument: {what}")]
    InvalidArgument { what: &'static str },
}

/// Result alias for this module.
pub type Result<T> = std::result::Result<T, GeometryError>;

pub(crate) fn check_finite(x: &[f64], what: &'static str) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GeometryError::NonFinite { what })
    }
}
