//! The reference (desired motion) of a session on the wire, and its parsing into a core
//! [`Reference`].

// The schema bounds of `elevation` are pi/2 written out: schema attributes take literals only.
#![allow(clippy::approx_constant)]

use std::f64::consts::FRAC_PI_2;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::{MAX_ANGLE, MAX_FREQUENCY_HZ, angles_schema, bounded, phase_schema};
use super::pair::Pair;
use super::problem::ApiError;
use crate::reference::{
    Direction, MAX_REFERENCE_POINTS, Reference, Samples, Setpoint, Sinusoid, Waypoint, Waypoints,
};

/// One waypoint of a setpoint-to-setpoint maneuver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// rad.
    #[schema(minimum = -1e6, maximum = 1e6)]
    pub theta: f64,
    /// rad.
    #[schema(minimum = -1e6, maximum = 1e6)]
    pub phi: f64,
    /// How long this setpoint is held before the next, s (the last is held for ever).
    #[schema(exclusive_minimum = 0.0, maximum = 1e9)]
    pub hold: f64,
}

/// One sample of a samples reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SamplePoint {
    /// Time, s.
    #[schema(minimum = -1e9, maximum = 1e9)]
    pub t: f64,
    /// rad.
    #[schema(minimum = -1e6, maximum = 1e6)]
    pub theta: f64,
    /// rad.
    #[schema(minimum = -1e6, maximum = 1e6)]
    pub phi: f64,
}

/// A reference (desired motion).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
#[schema(example = json!({"type": "setpoint", "theta": 1.0, "phi": 0.5}))]
pub enum ReferenceSpec {
    /// A fixed configuration.
    #[schema(title = "SetpointReference")]
    Setpoint {
        /// rad.
        #[schema(minimum = -1e6, maximum = 1e6)]
        theta: f64,
        /// rad.
        #[schema(minimum = -1e6, maximum = 1e6)]
        phi: f64,
    },
    /// r(t) = center + amplitude sin(2 pi f t + phase) per axis, analytic rdot and rddot.
    #[schema(title = "SinusoidReference")]
    Sinusoid {
        /// rad.
        #[schema(schema_with = angles_schema)]
        center: Pair,
        /// rad (>= 0).
        #[schema(schema_with = amplitude_schema)]
        amplitude: Pair,
        /// Hz (>= 0).
        #[schema(schema_with = super::bounds::frequency_schema)]
        frequency_hz: Pair,
        /// rad (default 0).
        #[serde(default)]
        #[schema(schema_with = phase_schema)]
        phase: Pair,
    },
    /// Setpoints switched in order after their hold times (Figure 17).
    #[schema(title = "WaypointsReference")]
    Waypoints {
        /// At least one, at most 10,000.
        #[schema(min_items = 1, max_items = 10000)]
        points: Vec<WaypointSpec>,
    },
    /// Time-stamped angles, interpolated by cubic Hermite (continuous first derivative). The
    /// points are taken in order of time (a warning says when they had to be sorted); of
    /// points within 1e-9 s of each other the last one given counts; a single distinct point
    /// is held.
    #[schema(title = "SamplesReference")]
    Samples {
        /// The samples.
        #[schema(min_items = 1, max_items = 10000)]
        points: Vec<SamplePoint>,
    },
    /// A LOS target on S2: azimuth alpha and elevation psi, rad. The pointing controller uses
    /// it directly; the others get the preimage configuration nearest to the current one.
    #[schema(title = "DirectionReference")]
    Direction {
        /// rad.
        #[schema(minimum = -1e6, maximum = 1e6)]
        azimuth: f64,
        /// rad, in [-pi/2, pi/2].
        #[schema(minimum = -1.5707963267948966, maximum = 1.5707963267948966)]
        elevation: f64,
    },
}

/// Sinusoid amplitudes, rad, in [0, MAX_ANGLE].
fn amplitude_schema() -> utoipa::openapi::Object {
    super::bounds::pair_in(
        "Amplitudes",
        0.0,
        MAX_ANGLE,
        "Per-axis amplitudes (theta, phi), rad, >= 0.",
    )
}

impl ReferenceSpec {
    /// Build the core reference.
    pub fn build(&self, notes: &mut Vec<String>) -> Result<Reference, ApiError> {
        let angle =
            |name: &str, x: f64| bounded(&format!("reference.{name}"), x, -MAX_ANGLE, MAX_ANGLE);
        Ok(match self {
            ReferenceSpec::Setpoint { theta, phi } => {
                Reference::Setpoint(Setpoint::new(angle("theta", *theta)?, angle("phi", *phi)?)?)
            }
            ReferenceSpec::Sinusoid {
                center,
                amplitude,
                frequency_hz,
                phase,
            } => Reference::Sinusoid(Sinusoid::new(
                center.bounded("reference.center", -MAX_ANGLE, MAX_ANGLE)?,
                amplitude.bounded("reference.amplitude", 0.0, MAX_ANGLE)?,
                frequency_hz.bounded("reference.frequency_hz", 0.0, MAX_FREQUENCY_HZ)?,
                phase.bounded("reference.phase", -MAX_ANGLE, MAX_ANGLE)?,
            )?),
            ReferenceSpec::Waypoints { points } => {
                let mut pts = Vec::with_capacity(points.len().min(MAX_REFERENCE_POINTS));
                for p in points.iter().take(MAX_REFERENCE_POINTS + 1) {
                    pts.push(Waypoint {
                        q: [angle("theta", p.theta)?, angle("phi", p.phi)?],
                        hold: bounded("reference.hold", p.hold, 0.0, 1e9)?,
                    });
                }
                Reference::Waypoints(Waypoints::new(pts)?)
            }
            ReferenceSpec::Samples { points } => samples(points, notes)?,
            ReferenceSpec::Direction { azimuth, elevation } => {
                Reference::Direction(Direction::new(
                    angle("azimuth", *azimuth)?,
                    bounded("reference.elevation", *elevation, -FRAC_PI_2, FRAC_PI_2)?,
                )?)
            }
        })
    }

    /// The echo kept by the session layer (this spec as JSON).
    pub fn echo(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Read an echo back (it was written by [`ReferenceSpec::echo`]).
    pub fn from_echo(v: &serde_json::Value) -> Option<Self> {
        serde_json::from_value(v.clone()).ok()
    }
}

/// Closest two samples of a samples reference may be, s: closer ones are merged (the later
/// counts), so the interpolant's slopes stay finite (angles differ by at most 2e6 rad).
const MIN_SAMPLE_SPACING: f64 = 1e-9;

/// A samples reference from points in any order: sorted by time (stable, so of equal times the
/// last given is last), equal times collapsed to the last, a single distinct point held.
fn samples(points: &[SamplePoint], notes: &mut Vec<String>) -> Result<Reference, ApiError> {
    if points.is_empty() || points.len() > MAX_REFERENCE_POINTS {
        return Err(ApiError::invalid(format!(
            "reference.points: 1 to {MAX_REFERENCE_POINTS} points"
        )));
    }
    for p in points {
        bounded("reference.points.t", p.t, -1e9, 1e9)?;
        bounded("reference.points.theta", p.theta, -MAX_ANGLE, MAX_ANGLE)?;
        bounded("reference.points.phi", p.phi, -MAX_ANGLE, MAX_ANGLE)?;
    }
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.t.total_cmp(&b.t));
    if sorted != points {
        notes.push("reference.points: the samples were not in time order; sorted by t".into());
    }
    let mut kept: Vec<SamplePoint> = Vec::with_capacity(sorted.len());
    for p in sorted {
        match kept.last_mut() {
            Some(last) if p.t - last.t < MIN_SAMPLE_SPACING => *last = p,
            _ => kept.push(p),
        }
    }
    if kept.len() < points.len() {
        notes.push(format!(
            "reference.points: {} samples lie within {MIN_SAMPLE_SPACING:e} s of a later one \
             and were dropped",
            points.len() - kept.len()
        ));
    }
    if let [only] = kept.as_slice() {
        return Ok(Reference::Setpoint(Setpoint::new(only.theta, only.phi)?));
    }
    Ok(Reference::Samples(Samples::new(
        kept.iter().map(|p| p.t).collect(),
        kept.iter().map(|p| p.theta).collect(),
        kept.iter().map(|p| p.phi).collect(),
    )?))
}
