//! The state of the mechanism and its dynamics: mass matrix, Christoffel symbols, Coriolis
//! terms, curvature, line of sight, energy, Clairaut momentum, forward and inverse dynamics
//! (docs/theory.md sections 1-4).

use super::inertia::Inertia;

/// The state of the mechanism: configuration and joint velocities (time is kept by the caller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Outer gimbal angle, rad (may be unwrapped).
    pub theta: f64,
    /// Inner gimbal angle, rad (may be unwrapped).
    pub phi: f64,
    /// d theta / dt, rad/s.
    pub theta_dot: f64,
    /// d phi / dt, rad/s.
    pub phi_dot: f64,
}

impl State {
    /// A state from its four components.
    pub const fn new(theta: f64, phi: f64, theta_dot: f64, phi_dot: f64) -> Self {
        Self {
            theta,
            phi,
            theta_dot,
            phi_dot,
        }
    }

    /// True when all four components are finite.
    pub fn is_finite(&self) -> bool {
        self.theta.is_finite()
            && self.phi.is_finite()
            && self.theta_dot.is_finite()
            && self.phi_dot.is_finite()
    }

    /// The state as the array [theta, phi, theta_dot, phi_dot].
    pub const fn to_array(self) -> [f64; 4] {
        [self.theta, self.phi, self.theta_dot, self.phi_dot]
    }

    /// A state from the array [theta, phi, theta_dot, phi_dot].
    pub const fn from_array(x: [f64; 4]) -> Self {
        Self::new(x[0], x[1], x[2], x[3])
    }
}

/// Nonzero Christoffel symbols of the kinetic-energy metric (docs/theory.md (T3), section 3; article Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Christoffel {
    /// Gamma^theta_{theta phi} = Gamma^theta_{phi theta} = a'(phi) / (2 a(phi)).
    pub theta_theta_phi: f64,
    /// Gamma^phi_{theta theta} = -a'(phi) / (2 jy).
    pub phi_theta_theta: f64,
}

impl Christoffel {
    /// Gamma(q)(v, w)^i = Gamma^i_{jk} v^j w^k, returned as [theta, phi] components.
    #[inline]
    pub fn contract(&self, v: [f64; 2], w: [f64; 2]) -> [f64; 2] {
        [
            self.theta_theta_phi * (v[0] * w[1] + v[1] * w[0]),
            self.phi_theta_theta * v[0] * w[0],
        ]
    }
}

/// Mass matrix M(phi) = diag(a(phi), jy), (7).
#[inline]
pub fn mass_matrix(inertia: &Inertia, phi: f64) -> [[f64; 2]; 2] {
    [[inertia.a(phi), 0.0], [0.0, inertia.jy()]]
}

/// Christoffel symbols at inner angle `phi` (the metric depends on phi only).
#[inline]
pub fn christoffel(inertia: &Inertia, phi: f64) -> Christoffel {
    christoffel_with_cos(inertia, phi, phi.cos())
}

/// [`christoffel`] given cos phi (the same bits).
#[inline]
pub fn christoffel_with_cos(inertia: &Inertia, phi: f64, cos_phi: f64) -> Christoffel {
    let a = inertia.a_of_cos(cos_phi);
    let da = inertia.da(phi);
    Christoffel {
        theta_theta_phi: da / (2.0 * a),
        phi_theta_theta: -da / (2.0 * inertia.jy()),
    }
}

/// The Coriolis/centrifugal torque C(q, qdot) qdot = (a' thetadot phidot, -a'/2 thetadot^2), (13).
#[inline]
pub fn coriolis(inertia: &Inertia, s: &State) -> [f64; 2] {
    let da = inertia.da(s.phi);
    [
        da * s.theta_dot * s.phi_dot,
        -0.5 * da * s.theta_dot * s.theta_dot,
    ]
}

/// Gaussian curvature K(phi) = D (D cos^4 phi + 2 A cos^2 phi - A) / (jy a(phi)^2), docs/theory.md (T5), section 4.
#[inline]
pub fn gaussian_curvature(inertia: &Inertia, phi: f64) -> f64 {
    let (a_cap, d) = (inertia.cap_a(), inertia.cap_d());
    let c2 = phi.cos().powi(2);
    let a = inertia.a(phi);
    d * (d * c2 * c2 + 2.0 * a_cap * c2 - a_cap) / (inertia.jy() * a * a)
}

/// Line of sight (6): (cos phi cos theta, cos phi sin theta, sin phi), a unit vector in the base frame.
#[inline]
pub fn line_of_sight(theta: f64, phi: f64) -> [f64; 3] {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    [cp * ct, cp * st, sp]
}

/// Kinetic energy E = 1/2 (a(phi) thetadot^2 + jy phidot^2), J.
#[inline]
pub fn kinetic_energy(inertia: &Inertia, s: &State) -> f64 {
    0.5 * (inertia.a(s.phi) * s.theta_dot * s.theta_dot + inertia.jy() * s.phi_dot * s.phi_dot)
}

/// Clairaut momentum p_theta = a(phi) thetadot, conserved in free motion (theta is cyclic).
#[inline]
pub fn clairaut_momentum(inertia: &Inertia, s: &State) -> f64 {
    inertia.a(s.phi) * s.theta_dot
}

/// Forward dynamics qddot = M^-1 (u - C(q, qdot) qdot), (13):
/// thetaddot = (u_theta - a' thetadot phidot) / a, phiddot = (u_phi + a'/2 thetadot^2) / jy.
#[inline(always)]
pub fn forward_dynamics(inertia: &Inertia, s: &State, u: [f64; 2]) -> [f64; 2] {
    forward_dynamics_with(inertia, s, u, s.phi.sin_cos())
}

/// [`forward_dynamics`] given (sin phi, cos phi) of `s.phi`.
#[inline(always)]
fn forward_dynamics_with(
    inertia: &Inertia,
    s: &State,
    u: [f64; 2],
    (sp, cp): (f64, f64),
) -> [f64; 2] {
    let a = inertia.a_of_cos(cp);
    let da = -2.0 * inertia.cap_d() * sp * cp;
    [
        (u[0] - da * s.theta_dot * s.phi_dot) / a,
        (u[1] + 0.5 * da * s.theta_dot * s.theta_dot) / inertia.jy(),
    ]
}

/// Inverse dynamics u = M(q) qddot + C(q, qdot) qdot.
#[inline]
pub fn inverse_dynamics(inertia: &Inertia, s: &State, qddot: [f64; 2]) -> [f64; 2] {
    inverse_dynamics_with_cos(inertia, s, qddot, s.phi.cos())
}

/// [`inverse_dynamics`] given cos phi of `s` (the same bits).
#[inline]
pub fn inverse_dynamics_with_cos(
    inertia: &Inertia,
    s: &State,
    qddot: [f64; 2],
    cos_phi: f64,
) -> [f64; 2] {
    let c = coriolis(inertia, s);
    [
        inertia.a_of_cos(cos_phi) * qddot[0] + c[0],
        inertia.jy() * qddot[1] + c[1],
    ]
}

/// The state derivative d/dt (theta, phi, thetadot, phidot) under torque `u`.
#[inline(always)]
pub fn state_derivative(inertia: &Inertia, s: &State, u: [f64; 2]) -> State {
    state_derivative_with(inertia, s, u, s.phi.sin_cos())
}

/// [`state_derivative`] given (sin phi, cos phi) of `s.phi`, for a caller that has them already
/// (the closed loop computes them before its controller, so that a law reading cos phi or
/// sin phi shares the one evaluation). The same bits.
#[inline(always)]
pub fn state_derivative_with(
    inertia: &Inertia,
    s: &State,
    u: [f64; 2],
    sin_cos_phi: (f64, f64),
) -> State {
    let acc = forward_dynamics_with(inertia, s, u, sin_cos_phi);
    State::new(s.theta_dot, s.phi_dot, acc[0], acc[1])
}
