//! Equilibrium analysis of control potentials on T2 (docs/theory.md sections 8 and 13).
//!
//! Critical points of a smooth potential V on T2 are found numerically, without using any known case
//! list: Levenberg-Marquardt/Newton iterations on the gradient (Jacobian = Hessian) from every node of a
//! uniform seed grid, deduplicated on the torus, then classified by the Hessian eigenvalues: Morse index
//! = number of negative eigenvalues (0 stable, 1 saddle, 2 unstable). Degenerate critical points are
//! followed by continuation along the Hessian's kernel; when that traces a curve of critical points the
//! set is reported as non-isolated ([`CriticalCurve`]) instead of as sample points.
//! Betti numbers of T2 are (1, 2, 1); the Morse inequalities (c_0 >= 1, c_1 - c_0 >= 1,
//! c_2 - c_1 + c_0 = 0 = Euler characteristic) are checked when V is a Morse function.

mod equilibria;
mod linalg;
mod solver;
#[cfg(test)]
mod tests;
mod types;

pub use equilibria::{controller_equilibria, find_equilibria};
pub use linalg::{SymEigen, sym_eigen};
pub use types::{
    AnalysisError, AnalysisOptions, CriticalCurve, Equilibrium, EquilibriumKind, EquilibriumReport,
    TORUS_BETTI,
};
