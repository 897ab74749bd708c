//! Scalar root finding and minimization: Brent's methods (R. P. Brent, "Algorithms for
//! Minimization without Derivatives", 1973, chapters 4 and 5).

/// Brent's root finder on a bracket (a, f(a)), (b, f(b)) with f(a) f(b) <= 0.
/// Returns (x, iterations) with |interval| <= 2 tol + 4 eps |x| or |f(x)| <= ftol, or None
/// after `max_iter`.
pub fn brent_root(
    mut f: impl FnMut(f64) -> f64,
    (mut a, mut fa): (f64, f64),
    (mut b, mut fb): (f64, f64),
    tol: f64,
    ftol: f64,
    max_iter: usize,
) -> Option<(f64, usize)> {
    if fa == 0.0 {
        return Some((a, 0));
    }
    if fb == 0.0 {
        return Some((b, 0));
    }
    if fa * fb > 0.0 || !fa.is_finite() || !fb.is_finite() {
        return None;
    }
    let (mut c, mut fc) = (a, fa);
    let mut d = b - a;
    let mut e = d;
    for it in 0..max_iter {
        if fb * fc > 0.0 {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol1 = 2.0 * f64::EPSILON * b.abs() + 0.5 * tol;
        let xm = 0.5 * (c - b);
        if xm.abs() <= tol1 || fb.abs() <= ftol {
            return Some((b, it));
        }
        if e.abs() >= tol1 && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * xm * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * xm * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            }
            p = p.abs();
            if 2.0 * p < (3.0 * xm * q - (tol1 * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = xm;
                e = d;
            }
        } else {
            d = xm;
            e = d;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol1 { d } else { tol1.copysign(xm) };
        fb = f(b);
        if !fb.is_finite() {
            return None;
        }
    }
    None
}

/// Brent's minimizer (golden section + parabolic steps) of f on [a, b].
/// Returns (x_min, f(x_min)).
pub fn brent_min(mut f: impl FnMut(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> (f64, f64) {
    const CG: f64 = 0.381_966_011_250_105_1;
    let mut x = a + CG * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e): (f64, f64) = (0.0, 0.0);
    for _ in 0..200 {
        let xm = 0.5 * (a + b);
        let tol1 = tol * x.abs() + 1e-14;
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            if p.abs() < (0.5 * q * e).abs() && p > q * (a - x) && p < q * (b - x) {
                e = d;
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CG * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u >= x {
                a = x
            } else {
                b = x
            }
            v = w;
            fv = fw;
            w = x;
            fw = fx;
            x = u;
            fx = fu;
        } else {
            if u < x {
                a = u
            } else {
                b = u
            }
            if fu <= fw || w == x {
                v = w;
                fv = fw;
                w = u;
                fw = fu;
            } else if fu <= fv || v == x || v == w {
                v = u;
                fv = fu;
            }
        }
    }
    (x, fx)
}

/// Minimize f over [a, b] by sampling `n` points and refining the best with [`brent_min`].
pub fn sampled_min(
    mut f: impl FnMut(f64) -> f64,
    a: f64,
    b: f64,
    n: usize,
    tol: f64,
) -> (f64, f64) {
    let n = n.max(2);
    let h = (b - a) / (n - 1) as f64;
    let mut best = (a, f(a));
    for i in 1..n {
        let x = a + h * i as f64;
        let fx = f(x);
        if fx < best.1 {
            best = (x, fx);
        }
    }
    refine_min(f, (a, b), best, h, tol)
}

/// Refine `best`, the least of samples of f spaced `h` apart over [a, b], with [`brent_min`]
/// between its neighbours (as [`sampled_min`] does).
pub fn refine_min(
    mut f: impl FnMut(f64) -> f64,
    (a, b): (f64, f64),
    best: (f64, f64),
    h: f64,
    tol: f64,
) -> (f64, f64) {
    // A minimum at an end of the range (common: minima on symmetry lines) is accepted when
    // f increases into the range (one-sided probe), instead of a slow Brent search.
    let probe = 1e-7 * (b - a);
    if best.0 == a && f(a + probe) >= best.1 || best.0 == b && f(b - probe) >= best.1 {
        return best;
    }
    let lo = (best.0 - h).max(a);
    let hi = (best.0 + h).min(b);
    let r = brent_min(&mut f, lo, hi, tol);
    if r.1 <= best.1 { r } else { best }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_roots_and_minima() {
        let f = |x: f64| x.cos() - x;
        let (x, _) = brent_root(f, (0.0, f(0.0)), (1.0, f(1.0)), 1e-15, 0.0, 100).unwrap();
        assert!((x - 0.739_085_133_215_160_6).abs() < 1e-14);
        let (xm, fm) = brent_min(|x| (x - 1.3).powi(2) + 0.5, 0.0, 3.0, 1e-10);
        assert!((xm - 1.3).abs() < 1e-8 && (fm - 0.5).abs() < 1e-15);
        let (xs, _) = sampled_min(|x: f64| x.sin(), 0.0, 6.0, 13, 1e-10);
        assert!((xs - 1.5 * std::f64::consts::PI).abs() < 1e-7);
    }
}
