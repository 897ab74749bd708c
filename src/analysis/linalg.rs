//! Symmetric 2x2 eigen-decomposition (closed form).

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 2x2 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymEigen {
    pub values: [f64; 2],
    pub vectors: [[f64; 2]; 2],
}

/// [[a, b], [b, d]]: lambda = (a + d)/2 -+ sqrt(((a - d)/2)^2 + b^2).
pub fn sym_eigen(h: [[f64; 2]; 2]) -> SymEigen {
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
        // A multiple of the identity: any basis.
        (None, None) => [[1.0, 0.0], [0.0, 1.0]],
    };
    SymEigen { values, vectors }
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
}
