//! What a simulation records per output interval.

use super::closed::ControlReport;
use crate::model::State;

/// One recorded instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Simulated time, s.
    pub t: f64,
    /// State with unwrapped angles.
    pub state: State,
    /// Actuator torque at this instant (after saturation, without disturbance), N m.
    pub torque: [f64; 2],
    /// Closed-loop details (reference, measured state), absent in open loop. Kept compact (80
    /// bytes) so histories stay small and recording a sample allocates nothing.
    pub control: Option<SampleControl>,
}

/// What a closed-loop sample records beyond the true state and torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleControl {
    /// Reference (theta_r, phi_r, theta_r_dot, phi_r_dot), if there is a reference.
    pub reference: Option<[f64; 4]>,
    /// The measured state, when a sensor model makes it differ from the true one.
    pub measured: Option<State>,
}

impl SampleControl {
    /// The compact record of a report at true state `truth`.
    pub fn of(report: &ControlReport, truth: &State) -> Self {
        Self {
            reference: report
                .reference
                .map(|r| [r.q[0], r.q[1], r.qdot[0], r.qdot[1]]),
            measured: (report.measured != *truth).then_some(report.measured),
        }
    }
}
