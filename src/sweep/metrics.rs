//! What a sweep keeps of one run: figures accumulated sample by sample, never the trajectory.
//!
//! Definitions (the README's "Sweeps" section documents the same):
//! * tracking error per axis e_i = q_i - r_i wrapped into (-pi, pi]; its norm is the metric
//!   norm |e|_g = sqrt(a(phi) e_theta^2 + jy e_phi^2) the service reports everywhere;
//! * `settling_time`: the last time |e|_g is outside the band `band * |e(0)|_g` (the absolute
//!   band `band` when the run starts on the reference), interpolated linearly between samples;
//!   0 when it never leaves, `None` when it is outside at the end;
//! * `overshoot_i`: the largest excursion past the reference against the initial error,
//!   max(0, max_t -e_i(t) e_i(0) / e_i(0)^2), a fraction (`None` when e_i(0) = 0);
//! * `rise_time_i`: from the first time |e_i| <= 0.9 |e_i(0)| to the first time |e_i| <= 0.1
//!   |e_i(0)| (10 to 90% of the step), interpolated linearly; `None` if not reached;
//! * `peak_torque_i`: max |u_i| over the samples (the actuator torque after saturation);
//! * `saturated_time_i`: total time |u_i| sits at the torque limit (each output interval whose
//!   end sample is at the limit counts whole); `None` without a limit;
//! * `control_energy`: the integral of u_theta^2 + u_phi^2 over the run (trapezoidal rule on the
//!   output samples), N^2 m^2 s.

use crate::model::{Inertia, State};

/// The figures of one run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// Simulated time reached, s.
    pub final_t: f64,
    /// Final state, angles wrapped into [0, 2 pi).
    pub final_state: [f64; 4],
    /// Tracking error norm at the end (`None` without a reference).
    pub final_error: Option<f64>,
    /// Settling time, s.
    pub settling_time: Option<f64>,
    /// Overshoot per axis (fraction of the initial error).
    pub overshoot: [Option<f64>; 2],
    /// 10-90% rise time per axis, s.
    pub rise_time: [Option<f64>; 2],
    /// Peak |torque| per axis, N m.
    pub peak_torque: [f64; 2],
    /// Time at the torque limit per axis, s (`None` without a limit).
    pub saturated_time: [Option<f64>; 2],
    /// Integral of |u|^2, N^2 m^2 s.
    pub control_energy: f64,
}

/// Accumulates [`Metrics`] one sample at a time.
#[derive(Debug, Clone)]
pub struct Accumulator {
    inertia: Inertia,
    band: f64,
    limit: Option<[f64; 2]>,
    /// Initial error per axis and its norm (set by the first sample with a reference).
    e0: Option<([f64; 2], f64)>,
    /// The settling band and its square; 1 / e0 per axis (0 where e0 = 0).
    band_abs: f64,
    band2: f64,
    gain: [f64; 2],
    last_t: f64,
    last_u: [f64; 2],
    last_state: State,
    /// |e|_g^2 of the last sample.
    last_norm2: f64,
    /// When |e| last entered the band (interpolated), and whether it is outside now.
    settled_from: f64,
    outside: bool,
    last_abs: [f64; 2],
    crossed_90: [Option<f64>; 2],
    crossed_10: [Option<f64>; 2],
    excursion: [f64; 2],
    m: Metrics,
    started: bool,
}

/// x wrapped into (-pi, pi]: the angle differences of a run are within a turn or two of the
/// reference nearly always, so a subtraction does instead of the division of
/// [`wrap_pi`](crate::torus::wrap_pi), which handles the rest.
#[inline]
fn wrapped(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let y = if x > PI {
        x - TAU
    } else if x <= -PI {
        x + TAU
    } else {
        return x;
    };
    if y > -PI && y <= PI {
        y
    } else {
        crate::torus::wrap_pi(x)
    }
}

/// Where a linear interpolation between (t0, y0) and (t1, y1) meets `level`.
fn crossing(t0: f64, y0: f64, t1: f64, y1: f64, level: f64) -> f64 {
    if y1 == y0 {
        return t1;
    }
    let s = ((level - y0) / (y1 - y0)).clamp(0.0, 1.0);
    t0 + s * (t1 - t0)
}

impl Accumulator {
    /// For a plant of `inertia`, settling band `band` (relative) and actuator `limit`.
    pub fn new(inertia: Inertia, band: f64, limit: Option<[f64; 2]>) -> Self {
        Self {
            inertia,
            band,
            limit,
            e0: None,
            band_abs: 0.0,
            band2: 0.0,
            gain: [0.0; 2],
            last_t: 0.0,
            last_u: [0.0; 2],
            last_state: State::default(),
            last_norm2: 0.0,
            settled_from: 0.0,
            outside: false,
            last_abs: [0.0; 2],
            crossed_90: [None; 2],
            crossed_10: [None; 2],
            excursion: [0.0; 2],
            m: Metrics::default(),
            started: false,
        }
    }

    /// Add the sample at time `t`: true state `s`, actuator torque `u`, reference configuration
    /// `r` (if any).
    #[inline]
    pub fn push(&mut self, t: f64, s: &State, u: [f64; 2], r: Option<[f64; 2]>) {
        let sq = u[0] * u[0] + u[1] * u[1];
        if self.started {
            let h = t - self.last_t;
            let sq0 = self.last_u[0] * self.last_u[0] + self.last_u[1] * self.last_u[1];
            self.m.control_energy += 0.5 * h * (sq0 + sq);
            if let Some(l) = self.limit {
                for i in 0..2 {
                    if u[i].abs() >= l[i] {
                        *self.m.saturated_time[i].get_or_insert(0.0) += h;
                    }
                }
            }
        } else if self.limit.is_some() {
            self.m.saturated_time = [Some(0.0); 2];
        }
        for (peak, ui) in self.m.peak_torque.iter_mut().zip(u) {
            *peak = peak.max(ui.abs());
        }
        if let Some(r) = r {
            self.error(t, s, r);
        }
        self.m.final_t = t;
        self.last_state = *s;
        self.last_t = t;
        self.last_u = u;
        self.started = true;
    }

    #[inline]
    fn error(&mut self, t: f64, s: &State, r: [f64; 2]) {
        let e = [wrapped(s.theta - r[0]), wrapped(s.phi - r[1])];
        // The squared norm: a square root only where the band is crossed.
        let norm2 = self.inertia.a(s.phi) * e[0] * e[0] + self.inertia.jy() * e[1] * e[1];
        let abs = [e[0].abs(), e[1].abs()];
        let Some((e0, _)) = self.e0 else {
            let n0 = norm2.sqrt();
            self.e0 = Some((e, n0));
            self.band_abs = if n0 > 0.0 { self.band * n0 } else { self.band };
            self.band2 = self.band_abs * self.band_abs;
            self.gain = e.map(|x| if x == 0.0 { 0.0 } else { 1.0 / x });
            self.outside = norm2 > self.band2;
            self.settled_from = if self.outside { f64::NAN } else { t };
            self.last_norm2 = norm2;
            self.last_abs = abs;
            return;
        };
        let outside = norm2 > self.band2;
        if outside != self.outside {
            if !outside {
                self.settled_from = crossing(
                    self.last_t,
                    self.last_norm2.sqrt(),
                    t,
                    norm2.sqrt(),
                    self.band_abs,
                );
            }
            self.outside = outside;
        }
        for i in 0..2 {
            if e0[i] == 0.0 {
                continue;
            }
            let a0 = e0[i].abs();
            if self.crossed_10[i].is_none() {
                if self.crossed_90[i].is_none() && abs[i] <= 0.9 * a0 {
                    self.crossed_90[i] =
                        Some(crossing(self.last_t, self.last_abs[i], t, abs[i], 0.9 * a0));
                }
                if abs[i] <= 0.1 * a0 {
                    self.crossed_10[i] =
                        Some(crossing(self.last_t, self.last_abs[i], t, abs[i], 0.1 * a0));
                }
            }
            self.excursion[i] = self.excursion[i].max(-e[i] * self.gain[i]);
        }
        self.last_norm2 = norm2;
        self.last_abs = abs;
    }

    /// The figures so far.
    pub fn finish(&self) -> Metrics {
        let mut m = self.m;
        let st = &self.last_state;
        m.final_state = [
            crate::torus::wrap_2pi(st.theta),
            crate::torus::wrap_2pi(st.phi),
            st.theta_dot,
            st.phi_dot,
        ];
        if let Some((e0, _)) = self.e0 {
            m.final_error = Some(self.last_norm2.sqrt());
            m.settling_time = (!self.outside).then_some(self.settled_from);
            for (i, e) in e0.iter().enumerate() {
                if *e != 0.0 {
                    m.overshoot[i] = Some(self.excursion[i].max(0.0));
                    m.rise_time[i] = match (self.crossed_90[i], self.crossed_10[i]) {
                        (Some(a), Some(b)) => Some(b - a),
                        _ => None,
                    };
                }
            }
        }
        m
    }
}
