//! The double-gimbal mechanism's physics (docs/theory.md sections 2-4; the article's (5)-(17)).
//!
//! Everything here is a pure function of explicit arguments. Conventions: q = (theta, phi) in
//! radians, qdot in rad/s, torques u = (u_theta, u_phi) in N m, inertias in kg m^2.
//!
//! Invariant: an [`Inertia`] exists only through [`Inertia::new`], so every value of it is
//! finite and strictly positive.

mod dynamics;
mod free_motion;
mod inertia;

pub use dynamics::{
    Christoffel, State, christoffel, christoffel_with_cos, clairaut_momentum, coriolis,
    forward_dynamics, gaussian_curvature, inverse_dynamics, inverse_dynamics_with_cos,
    kinetic_energy, line_of_sight, mass_matrix, state_derivative, state_derivative_with,
};
pub use free_motion::{CLASSIFICATION_TOLERANCE, FreeMotion, PARALLEL_ENERGY_TOLERANCE, classify};
pub use inertia::{FLAT_RELATIVE_TOLERANCE, Inertia, InertiaError, InertiaWarning};

#[cfg(test)]
mod tests;
