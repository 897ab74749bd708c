//! 2x2 linear algebra of the analysis on nalgebra: Hessians as [`Matrix2`], their symmetric
//! eigen-decomposition ([`SymmetricEigen`], closed form for 2x2) with a fixed eigenvector
//! orientation, and the small solves of the Newton/Levenberg-Marquardt iterations.

use nalgebra::{Matrix2, SymmetricEigen, Vector2};

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 2x2 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymEigen {
    pub values: [f64; 2],
    pub vectors: [[f64; 2]; 2],
}

/// The row-major array `[[h00, h01], [h10, h11]]` (a [`Potential`](crate::control::Potential)
/// Hessian) as a matrix. (nalgebra's `From<[[f64; 2]; 2]>` reads the inner arrays as columns.)
pub(crate) fn mat2(h: [[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::new(h[0][0], h[0][1], h[1][0], h[1][1])
}

/// The solution x of m x = b, or None when m is singular (determinant 0 or not finite).
pub(crate) fn solve2(m: &Matrix2<f64>, b: Vector2<f64>) -> Option<Vector2<f64>> {
    let det = m.determinant();
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    m.try_inverse().map(|inv| inv * b)
}

/// Eigen-decomposition of the symmetric part of `h` (off-diagonal (h01 + h10) / 2).
///
/// Eigenvalues ascending. Orientation (the continuation of [`super::solver::trace_curve`]
/// follows the sign of the kernel vector, so it is part of the result): the first eigenvector
/// points along the larger of the (unnormalized) eigenvector formulas [b, l - a] and [l - d, b]
/// of [[a, b], [b, d]] at l = its eigenvalue, and the second is the first turned by +90 degrees;
/// a multiple of the identity gives the standard basis. Non-finite input gives NaN.
pub fn sym_eigen(h: [[f64; 2]; 2]) -> SymEigen {
    let (a, b, d) = (h[0][0], 0.5 * (h[0][1] + h[1][0]), h[1][1]);
    if !(a.is_finite() && b.is_finite() && d.is_finite()) {
        // (nalgebra's 2x2 solve unwraps the square root of the discriminant: no NaN inside)
        return SymEigen {
            values: [f64::NAN; 2],
            vectors: [[f64::NAN; 2]; 2],
        };
    }
    let e = SymmetricEigen::new(Matrix2::new(a, b, b, d));
    let lo = if e.eigenvalues[0] <= e.eigenvalues[1] {
        0
    } else {
        1
    };
    let values = [e.eigenvalues[lo], e.eigenvalues[1 - lo]];
    let v = e.eigenvectors.column(lo).normalize();
    let (w1, w2) = (
        Vector2::new(b, values[0] - a),
        Vector2::new(values[0] - d, b),
    );
    let w = if w1.norm() >= w2.norm() { w1 } else { w2 };
    let v0 = if w == Vector2::zeros() {
        // a multiple of the identity (both formulas vanish): the standard basis
        Vector2::new(1.0, 0.0)
    } else if v.dot(&w) < 0.0 {
        -v
    } else {
        v
    };
    SymEigen {
        values,
        vectors: [[v0[0], v0[1]], [-v0[1], v0[0]]],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenpairs_satisfy_h_v_equals_lambda_v() {
        for h in [
            [[2.0, 1.0], [1.0, 3.0]],
            [[0.0, -1.0], [-1.0, 0.0]],
            [[1.0, 0.0], [0.0, -1.0]],
            [[5.0, 0.0], [0.0, 5.0]],
            [[-1.0, 0.0], [0.0, 1.0]],
        ] {
            let e = sym_eigen(h);
            assert!(e.values[0] <= e.values[1]);
            for k in 0..2 {
                let v = e.vectors[k];
                for i in 0..2 {
                    let hv = h[i][0] * v[0] + h[i][1] * v[1];
                    assert!((hv - e.values[k] * v[i]).abs() < 1e-14, "{h:?}");
                }
                assert!((v[0].hypot(v[1]) - 1.0).abs() < 1e-15);
            }
        }
    }

    /// The closed form this module used before nalgebra (the reference for the orientation).
    fn closed_form(h: [[f64; 2]; 2]) -> SymEigen {
        let (a, b, d) = (h[0][0], 0.5 * (h[0][1] + h[1][0]), h[1][1]);
        let m = 0.5 * (a + d);
        let r = (0.5 * (a - d)).hypot(b);
        let values = [m - r, m + r];
        let vec_for = |l: f64| {
            let (v1, v2) = ([b, l - a], [l - d, b]);
            let n1 = v1[0].hypot(v1[1]);
            let n2 = v2[0].hypot(v2[1]);
            if n1 == 0.0 && n2 == 0.0 {
                None
            } else if n1 >= n2 {
                Some([v1[0] / n1, v1[1] / n1])
            } else {
                Some([v2[0] / n2, v2[1] / n2])
            }
        };
        let vectors = match (vec_for(values[0]), vec_for(values[1])) {
            (Some(v0), _) => [v0, [-v0[1], v0[0]]],
            (None, Some(v1)) => [[v1[1], -v1[0]], v1],
            (None, None) => [[1.0, 0.0], [0.0, 1.0]],
        };
        SymEigen { values, vectors }
    }

    #[test]
    fn agrees_with_the_closed_form_up_to_rounding_including_orientation() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let mut cases = vec![
            [[1.0, 0.0], [0.0, 2.0]],
            [[2.0, 0.0], [0.0, 1.0]],
            [[0.0, 0.0], [0.0, 0.0]],
            [[3.0, 0.0], [0.0, 3.0]],
            [[0.0, 1e-9], [1e-9, 0.0]],
            [[1.0, 1.0], [1.0, 1.0]],
        ];
        for _ in 0..2000 {
            let (a, b, d) = (next(), next(), next());
            cases.push([[a, b], [b, d]]);
            cases.push([[a, 0.0], [0.0, d]]);
        }
        for h in cases {
            let (e, c) = (sym_eigen(h), closed_form(h));
            let s = h[0][0]
                .abs()
                .max(h[0][1].abs())
                .max(h[1][1].abs())
                .max(1e-300);
            for k in 0..2 {
                assert!(
                    (e.values[k] - c.values[k]).abs() <= 1e-14 * s,
                    "{h:?} {e:?} {c:?}"
                );
                for i in 0..2 {
                    // eigenvectors of a well-separated pair agree; of a near-double one
                    // only up to rotation
                    let gap = (c.values[1] - c.values[0]) / s;
                    if gap > 1e-6 {
                        assert!(
                            (e.vectors[k][i] - c.vectors[k][i]).abs() <= 1e-12 / gap,
                            "{h:?} {e:?} {c:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn non_finite_input_gives_nan_not_a_panic() {
        let e = sym_eigen([[f64::NAN, 0.0], [0.0, 1.0]]);
        assert!(e.values[0].is_nan() && e.values[1].is_nan());
    }
}
