//! [`Reference`]: any one of the kinds of desired motion, dispatched.

use super::direction::{Direction, Preimage};
use super::error::ReferenceError;
use super::samples::Samples;
use super::setpoint::Setpoint;
use super::sinusoid::Sinusoid;
use super::waypoints::Waypoints;
use crate::control::RefSample;

/// Any reference.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    Setpoint(Setpoint),
    Sinusoid(Sinusoid),
    Waypoints(Waypoints),
    Samples(Samples),
    Direction(Direction),
}

impl Reference {
    /// The desired motion at time t; `current` is the current configuration (theta, phi).
    #[inline]
    pub fn sample(&self, t: f64, current: [f64; 2]) -> RefSample {
        match self {
            Reference::Setpoint(r) => r.sample(),
            Reference::Sinusoid(r) => r.sample(t),
            Reference::Waypoints(r) => r.sample(t),
            Reference::Samples(r) => r.sample(t),
            Reference::Direction(r) => r.sample(current).0,
        }
    }

    /// As [`Reference::sample`], and for a direction reference which preimage was chosen.
    pub fn sample_with_preimage(&self, t: f64, current: [f64; 2]) -> (RefSample, Option<Preimage>) {
        match self {
            Reference::Direction(r) => {
                let (s, p) = r.sample(current);
                (s, Some(p))
            }
            other => (other.sample(t, current), None),
        }
    }

    /// Re-check the invariants (the constructors already enforce them; useful after deserialization).
    pub fn validate(&self) -> Result<(), ReferenceError> {
        match self {
            Reference::Setpoint(r) => Setpoint::new(r.theta, r.phi).map(|_| ()),
            Reference::Sinusoid(r) => {
                Sinusoid::new(r.center, r.amplitude, r.frequency_hz, r.phase).map(|_| ())
            }
            Reference::Waypoints(r) => Waypoints::new(r.points().to_vec()).map(|_| ()),
            Reference::Samples(r) => {
                Samples::new(r.t().to_vec(), r.theta().to_vec(), r.phi().to_vec()).map(|_| ())
            }
            Reference::Direction(r) => Direction::new(r.azimuth, r.elevation).map(|_| ()),
        }
    }

    /// The target direction (alpha, psi) for a direction reference.
    pub fn direction(&self) -> Option<[f64; 2]> {
        match self {
            Reference::Direction(d) => Some([d.azimuth, d.elevation]),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::waypoints::Waypoint;
    use super::*;

    #[test]
    fn the_enum_dispatches_and_revalidates() {
        let refs = [
            Reference::Setpoint(Setpoint::new(1.0, 0.5).unwrap()),
            Reference::Sinusoid(Sinusoid::new([0.0; 2], [1.0; 2], [0.5; 2], [0.0; 2]).unwrap()),
            Reference::Waypoints(
                Waypoints::new(vec![Waypoint {
                    q: [1.0, 0.5],
                    hold: 2.0,
                }])
                .unwrap(),
            ),
            Reference::Samples(
                Samples::new(vec![0.0, 1.0], vec![1.0, 1.0], vec![0.5, 0.5]).unwrap(),
            ),
            Reference::Direction(Direction::new(1.0, 0.5).unwrap()),
        ];
        for r in &refs {
            r.validate().unwrap();
            let (s, p) = r.sample_with_preimage(0.5, [1.0, 0.5]);
            assert_eq!(p.is_some(), r.direction().is_some());
            if !matches!(r, Reference::Sinusoid(_)) {
                assert_eq!(s.q, [1.0, 0.5]);
            }
        }
        // Public fields can be set out of range; validate catches it.
        let bad = Reference::Setpoint(Setpoint {
            theta: f64::NAN,
            phi: 0.0,
        });
        assert!(matches!(
            bad.validate(),
            Err(ReferenceError::NonFinite { name: "theta", .. })
        ));
        let bad = Reference::Sinusoid(Sinusoid {
            center: [0.0; 2],
            amplitude: [-1.0, 0.0],
            frequency_hz: [1.0; 2],
            phase: [0.0; 2],
        });
        assert!(bad.validate().is_err());
    }
}
