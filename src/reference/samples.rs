//! Time-stamped samples interpolated by a cubic Hermite spline with Catmull-Rom (finite-difference)
//! tangents m_i = (p_{i+1} - p_{i-1}) / (t_{i+1} - t_{i-1}) (one-sided at the ends): the position and
//! its first derivative are continuous (C1); the second derivative is piecewise linear and may jump at
//! the knots. Angles are interpolated on the real line as given (pass unwrapped angles for motions of
//! more than half a turn between samples). Outside [t_0, t_n] the end sample holds with zero velocity.
//! Times in s (strictly increasing), angles in rad.

use super::error::{ReferenceError, finite};
use crate::control::RefSample;

/// Interpolated sample reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    t: Vec<f64>,
    theta: Vec<f64>,
    phi: Vec<f64>,
    tangents: [Vec<f64>; 2],
}

const NAME: &str = "samples";

impl Samples {
    /// At least one sample; equal lengths; finite values; strictly increasing times.
    pub fn new(t: Vec<f64>, theta: Vec<f64>, phi: Vec<f64>) -> Result<Self, ReferenceError> {
        super::error::at_most(NAME, "t", t.len())?;
        if t.len() != theta.len() || t.len() != phi.len() {
            return Err(ReferenceError::LengthMismatch {
                reference: NAME,
                t: t.len(),
                theta: theta.len(),
                phi: phi.len(),
            });
        }
        if t.is_empty() {
            return Err(ReferenceError::TooShort {
                reference: NAME,
                name: "t",
                min: 1,
                len: 0,
            });
        }
        for i in 0..t.len() {
            finite(NAME, "t", t[i])?;
            finite(NAME, "theta", theta[i])?;
            finite(NAME, "phi", phi[i])?;
            if i > 0 && t[i] <= t[i - 1] {
                return Err(ReferenceError::NotIncreasing {
                    reference: NAME,
                    index: i,
                    value: t[i],
                });
            }
        }
        let tangents = [tangents(&t, &theta), tangents(&t, &phi)];
        Ok(Self {
            t,
            theta,
            phi,
            tangents,
        })
    }

    pub fn t(&self) -> &[f64] {
        &self.t
    }
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }
    pub fn phi(&self) -> &[f64] {
        &self.phi
    }

    pub fn sample(&self, t: f64) -> RefSample {
        let n = self.t.len();
        if n == 1 || t <= self.t[0] {
            return RefSample {
                q: [self.theta[0], self.phi[0]],
                ..Default::default()
            };
        }
        if t >= self.t[n - 1] {
            return RefSample {
                q: [self.theta[n - 1], self.phi[n - 1]],
                ..Default::default()
            };
        }
        let k = self.t.partition_point(|&tk| tk <= t) - 1;
        let h = self.t[k + 1] - self.t[k];
        let s = (t - self.t[k]) / h;
        let (s2, s3) = (s * s, s * s * s);
        let b = [
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        ];
        let db = [
            6.0 * s2 - 6.0 * s,
            3.0 * s2 - 4.0 * s + 1.0,
            -6.0 * s2 + 6.0 * s,
            3.0 * s2 - 2.0 * s,
        ];
        let ddb = [
            12.0 * s - 6.0,
            6.0 * s - 4.0,
            -12.0 * s + 6.0,
            6.0 * s - 2.0,
        ];
        let mut r = RefSample::default();
        for (axis, p) in [&self.theta, &self.phi].into_iter().enumerate() {
            let m = &self.tangents[axis];
            let c = [p[k], h * m[k], p[k + 1], h * m[k + 1]];
            let dot = |w: &[f64; 4]| w[0] * c[0] + w[1] * c[1] + w[2] * c[2] + w[3] * c[3];
            r.q[axis] = dot(&b);
            r.qdot[axis] = dot(&db) / h;
            r.qddot[axis] = dot(&ddb) / (h * h);
        }
        r
    }
}

fn tangents(t: &[f64], p: &[f64]) -> Vec<f64> {
    let n = t.len();
    (0..n)
        .map(|i| {
            if n == 1 {
                0.0
            } else if i == 0 {
                (p[1] - p[0]) / (t[1] - t[0])
            } else if i == n - 1 {
                (p[n - 1] - p[n - 2]) / (t[n - 1] - t[n - 2])
            } else {
                (p[i + 1] - p[i - 1]) / (t[i + 1] - t[i - 1])
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_is_c1_and_reproduces_quadratics_on_a_uniform_grid() {
        let t: Vec<f64> = (0..11).map(|k| 0.5 * k as f64).collect();
        let theta: Vec<f64> = t.iter().map(|&x| x * x - 2.0 * x + 0.5).collect();
        let phi: Vec<f64> = t.iter().map(|&x| (0.7 * x).sin()).collect();
        let s = Samples::new(t.clone(), theta, phi).unwrap();
        for (k, &tk) in t.iter().enumerate() {
            assert!((s.sample(tk).q[1] - (0.7 * tk).sin()).abs() < 1e-14);
            if k > 0 && k < t.len() - 1 {
                let (l, r) = (s.sample(tk - 1e-9), s.sample(tk + 1e-9));
                assert!(
                    (l.qdot[0] - r.qdot[0]).abs() < 1e-6 && (l.qdot[1] - r.qdot[1]).abs() < 1e-6
                );
            }
        }
        // Central differences are exact for quadratics, and a cubic Hermite with exact tangents
        // reproduces them: interior intervals [t_1, t_{n-1}] are exact.
        for k in 0..80 {
            let x = 0.5 + 4.0 * k as f64 / 80.0;
            let r = s.sample(x);
            assert!((r.q[0] - (x * x - 2.0 * x + 0.5)).abs() < 1e-12);
            assert!((r.qdot[0] - (2.0 * x - 2.0)).abs() < 1e-12);
            assert!((r.qddot[0] - 2.0).abs() < 1e-10);
        }
        assert_eq!(s.sample(100.0).qdot, [0.0, 0.0]);
    }

    #[test]
    fn validation() {
        assert!(Samples::new(vec![0.0, 1.0], vec![0.0], vec![0.0, 1.0]).is_err());
        assert!(Samples::new(vec![0.0, 0.0], vec![0.0; 2], vec![0.0; 2]).is_err());
        assert!(Samples::new(vec![], vec![], vec![]).is_err());
        assert!(Samples::new(vec![0.0, 1.0], vec![0.0, f64::NAN], vec![0.0; 2]).is_err());
        assert_eq!(
            Samples::new(vec![1.0], vec![2.0], vec![3.0])
                .unwrap()
                .sample(5.0)
                .q,
            [2.0, 3.0]
        );
    }
}
