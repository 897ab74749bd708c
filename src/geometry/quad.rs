//! Fixed-node Gauss-Legendre quadrature (16 points per panel) on composite equal panels.
//!
//! Nodes and weights are the roots of P_16 and w_i = 2 / ((1 - x_i^2) P_16'(x_i)^2)
//! (Abramowitz & Stegun 25.4.29, table 25.4), computed by Newton's method in double precision.
//! For an integrand analytic in the ellipse with foci at the panel ends and semi-axis sum rho
//! (times the half-length) the error is O(rho^-32) (Trefethen, "Is Gauss quadrature better than
//! Clenshaw-Curtis?", SIAM Review 2008); callers pick panel lengths so that rho >= 2.7.
//!
//! Crate-internal fast paths for the Clairaut integrands (same nodes and panels):
//! `panel_sin2_from0` (integrands of sin^2 x on one panel [0, hi]; node sines by the addition
//! theorem from a polynomial sin/cos of the node offsets, or a table for fixed intervals) and
//! `integrate3_exp` (integrands of e^u; node exponentials as products of shared ones).

/// Positive nodes of the 16-point rule on [-1, 1] (the rule is symmetric).
pub(crate) const X16: [f64; 8] = [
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
pub(crate) const W16: [f64; 8] = [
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

/// One 16-node panel on [0, hi] of f(sin^2 x) (the integrand's only dependence on x), with the
/// node sines from sin(m +- d) = sin m cos d +- cos m sin d (m = hi / 2): 9 sincos instead of
/// 16 sines. `table` optionally holds the 16 values sin^2 x for this `hi` (fixed intervals).
#[inline]
pub(crate) fn panel_sin2_from0(
    hi: f64,
    table: Option<&[f64; 16]>,
    mut f: impl FnMut(f64) -> (f64, f64, f64),
) -> (f64, f64, f64) {
    if hi == 0.0 || !hi.is_finite() {
        return (0.0, 0.0, 0.0);
    }
    let half = 0.5 * hi;
    let (mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0);
    let (sm, cm) = if table.is_none() {
        half.sin_cos()
    } else {
        (0.0, 0.0)
    };
    for i in 0..8 {
        let (u, v) = match table {
            Some(t) => (t[2 * i], t[2 * i + 1]),
            None => {
                let (sd, cd) = sin_cos_small(half * X16[i]);
                let (a, b) = (sm * cd - cm * sd, sm * cd + cm * sd);
                (a * a, b * b)
            }
        };
        let (a1, a2, a3) = f(u);
        let (b1, b2, b3) = f(v);
        s1 += W16[i] * (a1 + b1);
        s2 += W16[i] * (a2 + b2);
        s3 += W16[i] * (a3 + b3);
    }
    (s1 * half, s2 * half, s3 * half)
}

/// (sin y, cos y) for |y| <= pi/4 (larger |y| falls back to the library) by Taylor
/// polynomials in y^2 through y^17 and y^18 (truncation below 1e-17 there).
#[inline]
fn sin_cos_small(y: f64) -> (f64, f64) {
    if y.abs() > std::f64::consts::FRAC_PI_4 {
        return y.sin_cos();
    }
    let z = y * y;
    // 1/(2k+1)! and 1/(2k)!
    const S: [f64; 9] = [
        1.0,
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
    ];
    const C: [f64; 10] = [
        1.0,
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 20_922_789_888_000.0,
        -1.0 / 6_402_373_705_728_000.0,
    ];
    let mut ps = S[8];
    for k in (0..8).rev() {
        ps = ps * z + S[k];
    }
    let mut pc = C[9];
    for k in (0..9).rev() {
        pc = pc * z + C[k];
    }
    (y * ps, pc)
}

/// sin^2 at the 16 nodes (ordered -, + for each of [`X16`]) of one panel on [0, hi].
pub(crate) fn sin2_table(hi: f64) -> [f64; 16] {
    let half = 0.5 * hi;
    let mut t = [0.0; 16];
    for i in 0..8 {
        let dx = half * X16[i];
        t[2 * i] = (half - dx).sin().powi(2);
        t[2 * i + 1] = (half + dx).sin().powi(2);
    }
    t
}

/// Composite rule of [`integrate3`] (same panels) of f(e^u, e^-u): the node values
/// e^(m +- d) = e^m e^(+-d) share 8 exponentials over all panels plus one per panel.
#[inline]
pub(crate) fn integrate3_exp(
    lo: f64,
    hi: f64,
    hmax: f64,
    mut f: impl FnMut(f64, f64) -> (f64, f64, f64),
) -> (f64, f64, f64) {
    let len = hi - lo;
    if len == 0.0 || !len.is_finite() {
        return (0.0, 0.0, 0.0);
    }
    let n = ((len.abs() / hmax).ceil() as usize).clamp(1, 4096);
    let h = len / n as f64;
    let half = 0.5 * h;
    let mut ep = [0.0; 8];
    let mut em = [0.0; 8];
    for i in 0..8 {
        ep[i] = (half * X16[i]).exp();
        em[i] = 1.0 / ep[i];
    }
    let (mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0);
    for p in 0..n {
        let mid = lo + (p as f64 + 0.5) * h;
        let e = mid.exp();
        let ei = 1.0 / e;
        for i in 0..8 {
            // nodes mid - dx and mid + dx, with e^u and e^-u
            let (a1, a2, a3) = f(e * em[i], ei * ep[i]);
            let (b1, b2, b3) = f(e * ep[i], ei * em[i]);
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
    fn small_sin_cos_matches_the_library() {
        for k in 0..=2000 {
            let y = std::f64::consts::FRAC_PI_4 * (k as f64 / 1000.0 - 1.0);
            let (s, c) = sin_cos_small(y);
            assert!(
                (s - y.sin()).abs() <= 2.5e-16 && (c - y.cos()).abs() <= 2.5e-16,
                "{y}"
            );
        }
    }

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
