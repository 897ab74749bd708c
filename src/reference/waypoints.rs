//! Waypoints: setpoints with hold times, switched in order (the article's setpoint-to-setpoint
//! maneuver, Figure 17). Point k is the reference on [T_k, T_k + hold_k) with T_k the sum of the
//! earlier holds (s); before t = 0 the first point, after the total time the last point holds.
//! rdot = rddot = 0 throughout (the reference jumps; the controller's own dynamics shape the motion).

use super::error::{ReferenceError, finite};
use crate::control::RefSample;

/// One setpoint (rad) and how long it is held (s, > 0; the last one's hold only matters for `duration`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub q: [f64; 2],
    pub hold: f64,
}

/// An ordered list of waypoints (at least one).
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<Waypoint>,
    /// End time of each point's hold.
    ends: Vec<f64>,
}

impl Waypoints {
    pub fn new(points: Vec<Waypoint>) -> Result<Self, ReferenceError> {
        super::error::at_most("waypoints", "points", points.len())?;
        if points.is_empty() {
            return Err(ReferenceError::TooShort {
                reference: "waypoints",
                name: "points",
                min: 1,
                len: 0,
            });
        }
        let mut ends = Vec::with_capacity(points.len());
        let mut t = 0.0;
        for p in &points {
            finite("waypoints", "theta", p.q[0])?;
            finite("waypoints", "phi", p.q[1])?;
            finite("waypoints", "hold", p.hold)?;
            if p.hold <= 0.0 {
                return Err(ReferenceError::NotPositive {
                    reference: "waypoints",
                    name: "hold",
                    value: p.hold,
                });
            }
            t += p.hold;
            ends.push(t);
        }
        Ok(Self { points, ends })
    }

    pub fn points(&self) -> &[Waypoint] {
        &self.points
    }

    /// Total of the hold times, s.
    pub fn duration(&self) -> f64 {
        *self.ends.last().expect("non-empty")
    }

    /// Index of the active waypoint at time t.
    pub fn active(&self, t: f64) -> usize {
        self.ends
            .partition_point(|&end| end <= t)
            .min(self.points.len() - 1)
    }

    pub fn sample(&self, t: f64) -> RefSample {
        RefSample {
            q: self.points[self.active(t)].q,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switches_in_order_at_hold_ends() {
        let w = Waypoints::new(vec![
            Waypoint {
                q: [0.0, 0.0],
                hold: 1.0,
            },
            Waypoint {
                q: [1.0, 0.5],
                hold: 2.0,
            },
            Waypoint {
                q: [-1.0, 0.2],
                hold: 0.5,
            },
        ])
        .unwrap();
        assert_eq!(w.active(-1.0), 0);
        assert_eq!(w.active(0.999), 0);
        assert_eq!(w.active(1.0), 1);
        assert_eq!(w.active(2.999), 1);
        assert_eq!(w.active(3.0), 2);
        assert_eq!(w.active(100.0), 2);
        assert_eq!(w.sample(1.5).q, [1.0, 0.5]);
        assert_eq!(w.duration(), 3.5);
        assert!(Waypoints::new(vec![]).is_err());
        assert!(
            Waypoints::new(vec![Waypoint {
                q: [0.0; 2],
                hold: 0.0
            }])
            .is_err()
        );
        assert!(
            Waypoints::new(vec![Waypoint {
                q: [f64::NAN, 0.0],
                hold: 1.0
            }])
            .is_err()
        );
    }
}
