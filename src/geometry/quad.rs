//! Fixed-node Gauss-Legendre quadrature (16 points per panel) on composite equal panels.
//!
//! Nodes and weights are the roots of P_16 and w_i = 2 / ((1 - x_i^2) P_16'(x_i)^2)
//! (Abramowitz & Stegun 25.4.29, table 25.4), computed by Newton's method in double precision.
//! For an integrand analytic in the ellipse with foci at the panel ends and semi-axis sum rho
//! (times the half-length) the error is O(rho^-32) (Trefethen, "Is Gauss quadrature better than
//! Clenshaw-Curtis?", SIAM Review 2008); callers pick panel lengths so that rho >= 2.7.

/// Positive nodes of the 16-point rule on [-1, 1] (the rule is symmetric).
const X16: [f64; 8] = [
    0.9894009349916499,
    0.9445750230732326,
    0.8656312023878318,
    0.755404408355003,
    0.6178762444026438,
    0.45801677765722737,
    0.2816035507792589,
    0.09501250983763744,
];
/// Weights matching [`X16`].
const W16: [f64; 8] = [
    0.027152459411754058,
    0.062253523938647776,
    0.0951585116824929,
    0.12462897125553395,
    0.14959598881657682,
    0.16915651939500256,
    0.1826034150449236,
    0.18945061045506847,
];

/// Integrate a pair-valued `f` over [lo, hi] with `ceil((hi - lo) / hmax)` panels of 16 nodes.
/// Returns 0 for an empty interval; `hi < lo` gives the negated integral.
#[inline]
pub fn integrate2(lo: f64, hi: f64, hmax: f64, mut f: impl FnMut(f64) -> (f64, f64)) -> (f64, f64) {
    let len = hi - lo;
    if len == 0.0 || !len.is_finite() {
        return (0.0, 0.0);
    }
    let n = ((len.abs() / hmax).ceil() as usize).clamp(1, 4096);
    let h = len / n as f64;
    let half = 0.5 * h;
    let (mut s1, mut s2) = (0.0, 0.0);
    for p in 0..n {
        let mid = lo + (p as f64 + 0.5) * h;
        for i in 0..8 {
            let dx = half * X16[i];
            let (a1, a2) = f(mid - dx);
            let (b1, b2) = f(mid + dx);
            s1 += W16[i] * (a1 + b1);
            s2 += W16[i] * (a2 + b2);
        }
    }
    (s1 * half, s2 * half)
}

/// Triple-valued version of [`integrate2`].
#[inline]
pub fn integrate3(
    lo: f64,
    hi: f64,
    hmax: f64,
    mut f: impl FnMut(f64) -> (f64, f64, f64),
) -> (f64, f64, f64) {
    let len = hi - lo;
    if len == 0.0 || !len.is_finite() {
        return (0.0, 0.0, 0.0);
    }
    let n = ((len.abs() / hmax).ceil() as usize).clamp(1, 4096);
    let h = len / n as f64;
    let half = 0.5 * h;
    let (mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0);
    for p in 0..n {
        let mid = lo + (p as f64 + 0.5) * h;
        for i in 0..8 {
            let dx = half * X16[i];
            let (a1, a2, a3) = f(mid - dx);
            let (b1, b2, b3) = f(mid + dx);
            s1 += W16[i] * (a1 + b1);
            s2 += W16[i] * (a2 + b2);
            s3 += W16[i] * (a3 + b3);
        }
    }
    (s1 * half, s2 * half, s3 * half)
}

/// Scalar version of [`integrate2`].
#[inline]
pub fn integrate(lo: f64, hi: f64, hmax: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    integrate2(lo, hi, hmax, |x| (f(x), 0.0)).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_sum_to_two_and_integrate_polynomials_exactly() {
        let s: f64 = W16.iter().sum::<f64>() * 2.0;
        assert!((s - 2.0).abs() < 1e-15);
        // degree 31 is exact: int_0^1 x^31 = 1/32
        let v = integrate(0.0, 1.0, 2.0, |x| x.powi(31));
        assert!((v - 1.0 / 32.0).abs() < 1e-15);
        // analytic integrand: int_0^pi sin = 2
        let v = integrate(0.0, std::f64::consts::PI, 1.0, f64::sin);
        assert!((v - 2.0).abs() < 1e-14);
    }
}
