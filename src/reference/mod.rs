//! References (desired motions) for the controllers (docs/theory.md sections 9 and 14).
//!
//! Every reference maps time t (s) and the current configuration (needed only by [`Direction`], which
//! picks the preimage nearest to it) to a [`RefSample`] (rad, rad/s, rad/s^2).

mod direction;
mod samples;
mod setpoint;
mod sinusoid;
mod waypoints;

pub use direction::{Direction, Preimage};
pub use samples::Samples;
pub use setpoint::Setpoint;
pub use sinusoid::Sinusoid;
pub use waypoints::{Waypoint, Waypoints};

pub use crate::control::RefSample;

/// Why a reference was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// A parameter is NaN or infinite.
    #[error("{reference}: {name} must be finite, got {value}")]
    NonFinite {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A parameter that must be >= 0 (amplitude, frequency) is negative.
    #[error("{reference}: {name} must be >= 0, got {value}")]
    Negative {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A hold time is not > 0.
    #[error("{reference}: {name} must be > 0, got {value}")]
    NotPositive {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A list is empty or too short.
    #[error("{reference}: {name} needs at least {min} entries, got {len}")]
    TooShort {
        reference: &'static str,
        name: &'static str,
        min: usize,
        len: usize,
    },
    /// Parallel arrays differ in length.
    #[error("{reference}: arrays differ in length: t has {t}, theta has {theta}, phi has {phi}")]
    LengthMismatch {
        reference: &'static str,
        t: usize,
        theta: usize,
        phi: usize,
    },
    /// Sample times must increase strictly.
    #[error(
        "{reference}: sample times must increase strictly (t[{index}] = {value} is not above the previous)"
    )]
    NotIncreasing {
        reference: &'static str,
        index: usize,
        value: f64,
    },
    /// A list is longer than [`MAX_REFERENCE_POINTS`].
    #[error("{reference}: {name} has {len} entries; at most {max}")]
    TooLong {
        reference: &'static str,
        name: &'static str,
        max: usize,
        len: usize,
    },
    /// A parameter is outside its closed range.
    #[error("{reference}: {name} must be in [{min}, {max}], got {value}")]
    OutOfRange {
        reference: &'static str,
        name: &'static str,
        min: f64,
        max: f64,
        value: f64,
    },
}

/// Most points a samples or waypoints reference may have.
pub const MAX_REFERENCE_POINTS: usize = 10_000;

pub(crate) fn at_most(
    reference: &'static str,
    name: &'static str,
    len: usize,
) -> Result<(), ReferenceError> {
    if len > MAX_REFERENCE_POINTS {
        return Err(ReferenceError::TooLong {
            reference,
            name,
            max: MAX_REFERENCE_POINTS,
            len,
        });
    }
    Ok(())
}

pub(crate) fn finite(
    reference: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ReferenceError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ReferenceError::NonFinite {
            reference,
            name,
            value,
        })
    }
}

pub(crate) fn nonneg(
    reference: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ReferenceError> {
    finite(reference, name, value)?;
    if value < 0.0 {
        Err(ReferenceError::Negative {
            reference,
            name,
            value,
        })
    } else {
        Ok(())
    }
}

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
