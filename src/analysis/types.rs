//! The inputs and results of the equilibrium analysis: options, errors, the classified critical
//! points and curves and the report. A leaf (no imports from the rest of the module), shared by
//! the search ([`super::equilibria`]) and the numerical kernels ([`super::solver`]).

/// Betti numbers of T2 (b_0, b_1, b_2), docs/theory.md section 8.
pub const TORUS_BETTI: [usize; 3] = [1, 2, 1];

/// Why an analysis could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// The controller has no smooth control potential on T2.
    #[error(
        "controller {controller} has no smooth control potential on T2 (analysis supports pointing and augmented_pd)"
    )]
    NoSmoothPotential { controller: &'static str },
    /// Options out of range.
    #[error("analysis option {name} is invalid: {value}")]
    BadOption { name: &'static str, value: f64 },
}

/// Numerical settings; the defaults suit potentials with a few oscillations per turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalysisOptions {
    /// Seeds per axis of the uniform grid on [0, 2 pi)^2.
    pub grid: usize,
    /// Converged when |grad V| <= gradient_tol * scale (scale: largest |grad| or |Hessian| on the grid).
    pub gradient_tol: f64,
    /// Two critical points closer than this on the torus (rad, max norm) are the same.
    pub dedup_distance: f64,
    /// An eigenvalue with |lambda| <= (degenerate_tol + r) * scale counts as zero, r the last
    /// Newton step at the point (rad; its position uncertainty, over which H changes at about
    /// scale per radian): the rounding of the Hessian plus what the position leaves unresolved.
    pub degenerate_tol: f64,
    /// Continuation step along a critical curve (rad).
    pub curve_step: f64,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            grid: 24,
            gradient_tol: 1e-11,
            dedup_distance: 1e-6,
            degenerate_tol: 1e-13,
            curve_step: 0.05,
        }
    }
}

/// Stability label from the Morse index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EquilibriumKind {
    /// Index 0 (a minimum of V: asymptotically stable with damping).
    Stable,
    /// Index 1.
    Saddle,
    /// Index 2 (a maximum).
    Unstable,
    /// A zero Hessian eigenvalue: not a Morse critical point.
    Degenerate,
}

/// An isolated critical point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// (theta, phi) wrapped into [0, 2 pi).
    pub q: [f64; 2],
    /// V(q), J.
    pub value: f64,
    /// Number of negative Hessian eigenvalues (for a degenerate point: of the nonzero ones).
    pub morse_index: usize,
    /// Ascending, N m / rad.
    pub hessian_eigenvalues: [f64; 2],
    pub kind: EquilibriumKind,
    /// The LOS is vertical here (cos phi = 0): the outer angle is lost.
    pub gimbal_lock: bool,
}

/// A curve of critical points (not isolated), e.g. pointing at the zenith: phi = pi/2 for every theta.
#[derive(Debug, Clone, PartialEq)]
pub struct CriticalCurve {
    /// V on the curve (constant along a connected critical set), J.
    pub value: f64,
    /// Points along the curve, spaced about `curve_step`, wrapped into [0, 2 pi).
    pub points: Vec<[f64; 2]>,
    /// The curve closes on itself.
    pub closed: bool,
    /// Length in the coordinate (flat) metric, rad.
    pub length: f64,
    /// The Hessian eigenvalue across the curve (at the first point).
    pub normal_eigenvalue: f64,
    /// Stable (V minimal across the curve), Unstable (maximal) or Degenerate.
    pub kind: EquilibriumKind,
    /// Every point of the curve is at gimbal lock.
    pub gimbal_lock: bool,
}

/// The result of [`find_equilibria`].
#[derive(Debug, Clone, PartialEq)]
pub struct EquilibriumReport {
    /// Isolated critical points, sorted by (morse index, theta, phi), degenerate ones last;
    /// coordinates compare at 1e-9 rad, so equal-theta points are ordered by phi.
    pub equilibria: Vec<Equilibrium>,
    /// Non-isolated critical sets (reported instead of sample points).
    pub non_isolated: Vec<CriticalCurve>,
    /// Number of nondegenerate isolated critical points of index 0, 1, 2.
    pub counts: [usize; 3],
    /// (1, 2, 1).
    pub betti_numbers: [usize; 3],
    /// Every critical point is isolated and nondegenerate.
    pub morse_function: bool,
    /// The Morse inequalities for T2; None when V is not a Morse function.
    pub morse_inequalities_hold: Option<bool>,
}
