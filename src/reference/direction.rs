//! A line-of-sight target on S2: azimuth alpha and elevation psi (rad), i.e. the unit vector
//! LOS(alpha, psi) = (cos psi cos alpha, cos psi sin alpha, sin psi) (docs/theory.md (6)).
//!
//! LOS is two-to-one (docs/theory.md section 1): the preimages are (alpha, psi) ([`Preimage::Primary`]) and
//! (alpha + pi, pi - psi) ([`Preimage::Flipped`]). [`Direction::sample`] returns the one nearest to the
//! current configuration in the flat torus distance sqrt(d_theta^2 + d_phi^2) of shortest differences
//! (ties go to Primary), lifted next to the current angles, with zero velocity and acceleration.
//! The pointing controller reads it as (alpha, psi); because it depends only on LOS(r), either
//! preimage gives the same pointing torque.

use super::error::{ReferenceError, finite};
use crate::control::RefSample;
use crate::torus::{lift_near, shortest_diff};
use std::f64::consts::{FRAC_PI_2, PI};

/// Which of the two configurations pointing along the target was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preimage {
    /// (alpha, psi).
    Primary,
    /// (alpha + pi, pi - psi).
    Flipped,
}

/// A direction target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Direction {
    pub azimuth: f64,
    pub elevation: f64,
}

impl Direction {
    pub fn new(azimuth: f64, elevation: f64) -> Result<Self, ReferenceError> {
        finite("direction", "azimuth", azimuth)?;
        finite("direction", "elevation", elevation)?;
        if elevation.abs() > FRAC_PI_2 {
            return Err(ReferenceError::OutOfRange {
                reference: "direction",
                name: "elevation",
                min: -FRAC_PI_2,
                max: FRAC_PI_2,
                value: elevation,
            });
        }
        Ok(Self { azimuth, elevation })
    }

    /// The configuration of a preimage (not lifted).
    pub fn preimage(&self, which: Preimage) -> [f64; 2] {
        match which {
            Preimage::Primary => [self.azimuth, self.elevation],
            Preimage::Flipped => [self.azimuth + PI, PI - self.elevation],
        }
    }

    /// The preimage nearest to `current`, lifted next to it, and which one it is.
    pub fn sample(&self, current: [f64; 2]) -> (RefSample, Preimage) {
        let d2 = |q: [f64; 2]| {
            shortest_diff(q[0], current[0]).powi(2) + shortest_diff(q[1], current[1]).powi(2)
        };
        let (p, f) = (
            self.preimage(Preimage::Primary),
            self.preimage(Preimage::Flipped),
        );
        let (q, which) = if d2(f) < d2(p) {
            (f, Preimage::Flipped)
        } else {
            (p, Preimage::Primary)
        };
        let q = [lift_near(q[0], current[0]), lift_near(q[1], current[1])];
        (
            RefSample {
                q,
                ..Default::default()
            },
            which,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::line_of_sight;

    #[test]
    fn chooses_the_nearest_preimage_and_both_point_the_same_way() {
        let d = Direction::new(0.5, 0.3).unwrap();
        let (r, w) = d.sample([0.4, 0.2]);
        assert_eq!(w, Preimage::Primary);
        assert!((r.q[0] - 0.5).abs() < 1e-15 && (r.q[1] - 0.3).abs() < 1e-15);
        let (r, w) = d.sample([0.5 + PI + 0.1, PI - 0.3 - 0.1]);
        assert_eq!(w, Preimage::Flipped);
        let (a, b) = (line_of_sight(r.q[0], r.q[1]), line_of_sight(0.5, 0.3));
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-14);
        }
        // Lifted next to the current (unwrapped) configuration.
        let (r, _) = d.sample([0.4 + 4.0 * PI, 0.2]);
        assert!((r.q[0] - (0.5 + 4.0 * PI)).abs() < 1e-12);
        assert!(Direction::new(f64::NAN, 0.0).is_err());
    }
}
