//! ODE integrators on fixed-size states `[f64; N]` (pure, allocation-free), shared by the
//! simulation (`sim`) and the geometry (`geometry`: exp map, geodesic shooting).
//!
//! * [`rk4_step`]: the classic fourth-order Runge-Kutta step.
//! * [`Dopri5`]: adaptive Dormand-Prince 5(4) with error control on the 4th-order embedded
//!   solution and Hairer's 4th-order continuous extension (dense output), so values at requested
//!   output times are interpolated inside accepted steps instead of shortening them
//!   (E. Hairer, S. Norsett, G. Wanner, *Solving ODEs I*, section II.5-6, code DOPRI5).
//! * [`implicit_midpoint_step`]: the symplectic implicit midpoint rule y1 = y0 + h f((y0 + y1)/2),
//!   solved by fixed-point iteration; symplectic when applied in canonical coordinates.

// Index loops over several same-length arrays read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

/// Why an integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdeError {
    /// An implicit solve did not converge.
    #[error(
        "implicit solve did not converge after {iterations} iterations (residual {residual:e})"
    )]
    NotConverged { iterations: u32, residual: f64 },
    /// The adaptive step size fell below the resolvable minimum.
    #[error("adaptive step size underflow at t = {t} (h = {h:e})")]
    StepSizeUnderflow { t: f64, h: f64 },
    /// The step budget of one call was exhausted.
    #[error("work limit of {steps} internal steps reached")]
    WorkLimit { steps: u64 },
    /// The state became NaN or infinite.
    #[error("state became non-finite at t = {t}")]
    NonFinite { t: f64 },
    /// The caller's [`Interrupt`] asked the integration to stop (at `t`, mid-call).
    #[error("integration interrupted at t = {t}")]
    Interrupted { t: f64 },
}

/// A caller's way to stop a long adaptive call between steps: a predicate [`Dopri5`] asks
/// every [`Interrupt::EVERY`] steps of one call (never otherwise), so that an output interval
/// needing up to its whole step budget (a stiff system can take seconds) can still be cut
/// short by whoever owns the wall clock. The integrator stays pure: what the predicate reads
/// (a deadline, a cancel flag) is the caller's business. None by default.
#[derive(Clone, Default)]
pub struct Interrupt(Option<std::sync::Arc<dyn Fn() -> bool + Send + Sync>>);

impl Interrupt {
    /// Steps of one call between two questions to the predicate.
    pub const EVERY: u64 = 1024;

    /// Ask `stop` every [`Interrupt::EVERY`] steps; it returns true to stop.
    pub fn new(stop: impl Fn() -> bool + Send + Sync + 'static) -> Self {
        Self(Some(std::sync::Arc::new(stop)))
    }

    /// Never stop.
    pub fn none() -> Self {
        Self(None)
    }

    fn raised(&self) -> bool {
        self.0.as_ref().is_some_and(|stop| stop())
    }
}

impl std::fmt::Debug for Interrupt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Interrupt(set)"
        } else {
            "Interrupt(none)"
        })
    }
}

/// A right-hand side y' = f(t, y) as the integrators call it: any `FnMut(f64, &[f64; N]) ->
/// [f64; N]` closure, or a type that implements it directly (so that a long right-hand side is
/// inlined into the integrator's stages instead of called through a closure).
pub trait Rhs<const N: usize> {
    /// f(t, y).
    fn eval(&mut self, t: f64, y: &[f64; N]) -> [f64; N];
}

impl<const N: usize, F: FnMut(f64, &[f64; N]) -> [f64; N]> Rhs<N> for F {
    #[inline(always)]
    fn eval(&mut self, t: f64, y: &[f64; N]) -> [f64; N] {
        self(t, y)
    }
}

/// One classic RK4 step of size `h` from (t, x).
#[inline(always)]
pub fn rk4_step<const N: usize>(f: &mut impl Rhs<N>, t: f64, x: &[f64; N], h: f64) -> [f64; N] {
    let k1 = f.eval(t, x);
    let k2 = f.eval(t + 0.5 * h, &axpy(x, 0.5 * h, &k1));
    let k3 = f.eval(t + 0.5 * h, &axpy(x, 0.5 * h, &k2));
    let k4 = f.eval(t + h, &axpy(x, h, &k3));
    let mut out = *x;
    for i in 0..N {
        out[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    out
}

#[inline(always)]
fn axpy<const N: usize>(x: &[f64; N], a: f64, k: &[f64; N]) -> [f64; N] {
    let mut out = *x;
    for i in 0..N {
        out[i] += a * k[i];
    }
    out
}

/// Implicit midpoint step y1 = y0 + h f(t + h/2, (y0 + y1)/2), by fixed-point iteration
/// started from an explicit Euler predictor, until the update is below
/// `tol * (1 + |y|)` in every component. Returns the new state and the iteration count.
pub fn implicit_midpoint_step<const N: usize>(
    f: &mut impl Rhs<N>,
    t: f64,
    y0: &[f64; N],
    h: f64,
    tol: f64,
    max_iterations: u32,
) -> Result<([f64; N], u32), OdeError> {
    let k0 = f.eval(t, y0);
    let mut y1 = axpy(y0, h, &k0);
    let mut residual = f64::INFINITY;
    let mut previous = f64::INFINITY;
    for it in 1..=max_iterations {
        let mut mid = *y0;
        for i in 0..N {
            mid[i] = 0.5 * (y0[i] + y1[i]);
        }
        let k = f.eval(t + 0.5 * h, &mid);
        let next = axpy(y0, h, &k);
        residual = 0.0_f64;
        for i in 0..N {
            residual = residual.max((next[i] - y1[i]).abs() / (1.0 + next[i].abs()));
        }
        y1 = next;
        if !residual.is_finite() {
            break;
        }
        // Converged, or stagnating at the rounding level (the iteration cannot do better).
        if residual <= tol || (residual <= STAGNATION_LEVEL && residual >= previous) {
            return Ok((y1, it));
        }
        previous = residual;
    }
    Err(OdeError::NotConverged {
        iterations: max_iterations,
        residual,
    })
}

/// Residual below which a non-decreasing fixed-point iteration is taken as converged: it is then
/// limited by rounding, about 100 ulp.
const STAGNATION_LEVEL: f64 = 2e-14;

/// Integrate y' = f(t, y) from `t0` to `t1` (either direction; backward by the substitution
/// s = -t) with adaptive Dormand-Prince at (rtol, atol), landing exactly on `t1`.
pub fn integrate<const N: usize>(
    f: impl Fn(f64, &[f64; N]) -> [f64; N],
    t0: f64,
    t1: f64,
    y0: [f64; N],
    rtol: f64,
    atol: f64,
    max_steps: u64,
) -> Result<[f64; N], OdeError> {
    if t1 == t0 {
        return Ok(y0);
    }
    if t1 > t0 {
        let mut g = |t: f64, y: &[f64; N]| f(t, y);
        Dopri5::new(t0, y0, rtol, atol).advance_exactly_to(&mut g, t1, max_steps)
    } else {
        let mut g = |s: f64, y: &[f64; N]| f(-s, y).map(|v| -v);
        Dopri5::new(-t0, y0, rtol, atol).advance_exactly_to(&mut g, -t1, max_steps)
    }
}

/// Step counts an integrator reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (adaptive methods only).
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evaluations: u64,
}

// Dormand-Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer's CONTD5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Adaptive Dormand-Prince 5(4) integrator with dense output.
///
/// The integrator owns its current point (t, x), which may lie *past* the last requested output
/// time: [`Dopri5::advance_to`] steps until the current step covers the output time and
/// interpolates there, so the internal step sequence does not depend on the output grid.
/// Call [`Dopri5::restart`] when the right-hand side changes discontinuously.
#[derive(Debug, Clone)]
pub struct Dopri5<const N: usize> {
    rtol: f64,
    atol: f64,
    t: f64,
    x: [f64; N],
    /// Proposed next step size (0 = not yet chosen).
    h: f64,
    /// f(t, x) (first-same-as-last), valid when `have_k1`.
    k1: [f64; N],
    have_k1: bool,
    /// Dense-output data of the last accepted step [t_old, t_old + h_old].
    t_old: f64,
    h_old: f64,
    rcont: [[f64; N]; 5],
    have_dense: bool,
    stats: StepStats,
    interrupt: Interrupt,
}

impl<const N: usize> Dopri5<N> {
    /// Smallest step allowed relative to |t| before the integrator reports failure.
    const MIN_STEP_FACTOR: f64 = 1e-14;

    /// A new integrator at (t0, x0) with relative and absolute tolerances.
    pub fn new(t0: f64, x0: [f64; N], rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol,
            t: t0,
            x: x0,
            h: 0.0,
            k1: [0.0; N],
            have_k1: false,
            t_old: t0,
            h_old: 0.0,
            rcont: [[0.0; N]; 5],
            have_dense: false,
            stats: StepStats::default(),
            interrupt: Interrupt::none(),
        }
    }

    /// Install (or, with [`Interrupt::none`], remove) the predicate asked during long calls.
    /// A call it stops returns [`OdeError::Interrupted`] having taken the steps before it: the
    /// integrator is consistent there and a later call goes on from it.
    pub fn set_interrupt(&mut self, interrupt: Interrupt) {
        self.interrupt = interrupt;
    }

    /// Restart at (t, x), discarding FSAL and dense data but keeping the step-size guess.
    pub fn restart(&mut self, t: f64, x: [f64; N]) {
        self.t = t;
        self.x = x;
        self.have_k1 = false;
        self.have_dense = false;
    }

    /// Accumulated step statistics.
    pub fn stats(&self) -> StepStats {
        self.stats
    }

    /// The integrator's internal time (may be past the last output time).
    pub fn time(&self) -> f64 {
        self.t
    }

    fn error_norm(&self, x0: &[f64; N], x1: &[f64; N], err: &[f64; N]) -> f64 {
        let mut s = 0.0;
        for i in 0..N {
            let sc = self.atol + self.rtol * x0[i].abs().max(x1[i].abs());
            let r = err[i] / sc;
            s += r * r;
        }
        (s / N as f64).sqrt()
    }

    fn initial_step(&mut self, f: &mut impl Rhs<N>, span: f64) -> f64 {
        // Hairer's HINIT: h from the sizes of x and f(x), then from a second derivative estimate.
        let (mut dnf, mut dny) = (0.0, 0.0);
        for i in 0..N {
            let sk = self.atol + self.rtol * self.x[i].abs();
            dnf += (self.k1[i] / sk).powi(2);
            dny += (self.x[i] / sk).powi(2);
        }
        let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        };
        h = h.min(span.abs());
        let x1 = axpy(&self.x, h, &self.k1);
        let f1 = f.eval(self.t + h, &x1);
        self.stats.evaluations += 1;
        let mut der2 = 0.0;
        for i in 0..N {
            let sk = self.atol + self.rtol * self.x[i].abs();
            der2 += ((f1[i] - self.k1[i]) / sk).powi(2);
        }
        der2 = der2.sqrt() / h;
        let der12 = der2.max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(0.2)
        };
        (100.0 * h).min(h1).min(span.abs())
    }

    /// Advance until the current accepted step covers `t_out` and return x(t_out), interpolated
    /// with the dense output. `max_steps` bounds the work (accepted + rejected steps) of this call.
    pub fn advance_to(
        &mut self,
        f: &mut impl Rhs<N>,
        t_out: f64,
        max_steps: u64,
    ) -> Result<[f64; N], OdeError> {
        self.advance(f, t_out, max_steps, false)
    }

    /// Advance to exactly `t_out` (the last step is shortened to land on it) and return the
    /// step's solution there, not an interpolation: for a single end point at full accuracy.
    pub fn advance_exactly_to(
        &mut self,
        f: &mut impl Rhs<N>,
        t_out: f64,
        max_steps: u64,
    ) -> Result<[f64; N], OdeError> {
        self.advance(f, t_out, max_steps, true)
    }

    fn advance(
        &mut self,
        f: &mut impl Rhs<N>,
        t_out: f64,
        max_steps: u64,
        exact: bool,
    ) -> Result<[f64; N], OdeError> {
        if self.have_dense && t_out >= self.t_old && t_out <= self.t {
            return Ok(self.dense(t_out));
        }
        if !self.have_dense && t_out == self.t {
            return Ok(self.x);
        }
        if !self.have_k1 {
            self.k1 = f.eval(self.t, &self.x);
            self.stats.evaluations += 1;
            self.have_k1 = true;
        }
        if self.h <= 0.0 {
            self.h = self.initial_step(f, t_out - self.t);
        }
        let mut work = 0u64;
        while self.t < t_out {
            if work >= max_steps {
                return Err(OdeError::WorkLimit { steps: work });
            }
            if work % Interrupt::EVERY == Interrupt::EVERY - 1 && self.interrupt.raised() {
                return Err(OdeError::Interrupted { t: self.t });
            }
            work += 1;
            let landing = exact && self.t + self.h >= t_out;
            let h = if landing { t_out - self.t } else { self.h };
            if h.abs() <= Self::MIN_STEP_FACTOR * self.t.abs().max(1.0) || !h.is_finite() {
                return Err(OdeError::StepSizeUnderflow { t: self.t, h });
            }
            let (t, x, k1) = (self.t, self.x, self.k1);
            let k2 = f.eval(t + C2 * h, &lin(&x, h, &[(A21, &k1)]));
            let k3 = f.eval(t + C3 * h, &lin(&x, h, &[(A31, &k1), (A32, &k2)]));
            let k4 = f.eval(
                t + C4 * h,
                &lin(&x, h, &[(A41, &k1), (A42, &k2), (A43, &k3)]),
            );
            let k5 = f.eval(
                t + C5 * h,
                &lin(&x, h, &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]),
            );
            let x6 = lin(
                &x,
                h,
                &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
            );
            let k6 = f.eval(t + h, &x6);
            let x1 = lin(
                &x,
                h,
                &[(A71, &k1), (A73, &k3), (A74, &k4), (A75, &k5), (A76, &k6)],
            );
            let k7 = f.eval(t + h, &x1);
            self.stats.evaluations += 6;
            let mut err = [0.0; N];
            for i in 0..N {
                err[i] = h
                    * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            }
            let en = self.error_norm(&x, &x1, &err);
            if !en.is_finite() {
                self.stats.rejected += 1;
                self.h *= 0.1;
                continue;
            }
            let fac = if en == 0.0 {
                5.0
            } else {
                (0.9 * en.powf(-0.2)).clamp(0.2, 5.0)
            };
            if en <= 1.0 {
                // Accept; store the dense-output polynomial.
                let mut rc = [[0.0; N]; 5];
                for i in 0..N {
                    let ydiff = x1[i] - x[i];
                    let bspl = h * k1[i] - ydiff;
                    rc[0][i] = x[i];
                    rc[1][i] = ydiff;
                    rc[2][i] = bspl;
                    rc[3][i] = ydiff - h * k7[i] - bspl;
                    rc[4][i] = h
                        * (D1 * k1[i]
                            + D3 * k3[i]
                            + D4 * k4[i]
                            + D5 * k5[i]
                            + D6 * k6[i]
                            + D7 * k7[i]);
                }
                self.rcont = rc;
                self.t_old = t;
                self.h_old = h;
                self.have_dense = true;
                self.t = t + h;
                self.x = x1;
                self.k1 = k7;
                self.stats.steps += 1;
                self.h = if landing {
                    self.h.max(h * fac)
                } else {
                    h * fac
                };
                if landing {
                    // Land exactly (t + (t_out - t) may differ from t_out by rounding).
                    self.t = t_out;
                    return Ok(self.x);
                }
            } else {
                self.stats.rejected += 1;
                self.h = h * fac.min(1.0);
            }
        }
        Ok(self.dense(t_out))
    }

    fn dense(&self, t: f64) -> [f64; N] {
        if !self.have_dense || self.h_old == 0.0 {
            return self.x;
        }
        let s = (t - self.t_old) / self.h_old;
        let s1 = 1.0 - s;
        let rc = &self.rcont;
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = rc[0][i] + s * (rc[1][i] + s1 * (rc[2][i] + s * (rc[3][i] + s1 * rc[4][i])));
        }
        out
    }
}

#[inline(always)]
fn lin<const N: usize>(x: &[f64; N], h: f64, terms: &[(f64, &[f64; N])]) -> [f64; N] {
    let mut out = *x;
    for i in 0..N {
        let mut s = 0.0;
        for (a, k) in terms {
            s += a * k[i];
        }
        out[i] += h * s;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An interrupted call stops at the first question after it is raised (one every
    /// [`Interrupt::EVERY`] steps), with the integrator consistent: going on from there takes exactly the steps an uninterrupted call takes, to
    /// the same bits, and both match the harmonic oscillator's closed form cos t.
    #[test]
    fn an_interrupted_call_goes_on_where_it_stopped() {
        let mut f = |_t: f64, y: &[f64; 2]| [y[1], -y[0]];
        let t_out = 200.0;
        let mut whole = Dopri5::new(0.0, [1.0, 0.0], 1e-12, 1e-14);
        let x_whole = whole.advance_to(&mut f, t_out, 1_000_000).unwrap();
        assert!(
            whole.stats().steps > 2 * Interrupt::EVERY,
            "{:?}",
            whole.stats()
        );

        let asked = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let count = asked.clone();
        let mut cut = Dopri5::new(0.0, [1.0, 0.0], 1e-12, 1e-14);
        // Raised at the second question: asked after EVERY - 1 steps, again EVERY later.
        cut.set_interrupt(Interrupt::new(move || {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed) >= 1
        }));
        let Err(OdeError::Interrupted { t }) = cut.advance_to(&mut f, t_out, 1_000_000) else {
            panic!("not interrupted");
        };
        assert_eq!(asked.load(std::sync::atomic::Ordering::Relaxed), 2);
        let s = cut.stats();
        assert_eq!(s.steps + s.rejected, 2 * Interrupt::EVERY - 1);
        assert!(t > 0.0 && t < t_out && t == cut.time());
        cut.set_interrupt(Interrupt::none());
        let x_cut = cut.advance_to(&mut f, t_out, 1_000_000).unwrap();
        assert_eq!(x_cut, x_whole);
        assert_eq!(cut.stats(), whole.stats());
        assert!((x_whole[0] - t_out.cos()).abs() < 1e-8, "{x_whole:?}");
        assert!((x_whole[1] + t_out.sin()).abs() < 1e-8, "{x_whole:?}");
    }
}
