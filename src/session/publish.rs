//! The latest state of a session, published through a `watch` channel to every stream.
//!
//! Latest-wins: a publisher overwrites the value, a reader takes the newest; nothing queues, so
//! a slow reader skips states and never slows the simulation or grows memory.

use crate::control::{RefSample, TrackingError};
use crate::model::{State, kinetic_energy};

use super::history::History;
use super::run::{RunInfo, RunRate};
use crate::sim::Simulation;

/// One published state.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// Increases by one per publication (state change or run-state change).
    pub version: u64,
    /// Output intervals recorded so far (the step index of this state).
    pub steps: u64,
    /// Simulated time, s.
    pub t: f64,
    /// True state, unwrapped angles.
    pub state: State,
    /// Actuator torque, N m.
    pub torque: [f64; 2],
    /// Reference, if any.
    pub reference: Option<RefSample>,
    /// Tracking error, if there is a reference.
    pub error: Option<TrackingError>,
    /// Pointing error (direction references), rad.
    pub pointing_error: Option<f64>,
    /// Kinetic energy, J.
    pub energy: f64,
    /// Running on its own.
    pub running: bool,
    /// Rate of the run.
    pub rate: Option<RunRate>,
    /// Real-time lag, simulated s.
    pub lag: f64,
    /// Live changes (controller, reference) made so far.
    pub changes: u64,
}

impl Published {
    pub(super) fn placeholder() -> Self {
        Self {
            version: 0,
            steps: 0,
            t: 0.0,
            state: State::default(),
            torque: [0.0; 2],
            reference: None,
            error: None,
            pointing_error: None,
            energy: 0.0,
            running: false,
            rate: None,
            lag: 0.0,
            changes: 0,
        }
    }

    pub(super) fn of(
        version: u64,
        sim: &Simulation,
        history: &History,
        run: &RunInfo,
        changes: u64,
    ) -> Self {
        let report = sim.control_report();
        Self {
            version,
            steps: history.recorded().saturating_sub(1),
            t: sim.time(),
            state: *sim.state(),
            torque: sim.current_torque(),
            reference: report.and_then(|r| r.reference),
            error: report.and_then(|r| r.tracking),
            pointing_error: report.and_then(|r| r.pointing_error),
            energy: kinetic_energy(sim.inertia(), sim.state()),
            running: run.running,
            rate: run.rate,
            lag: run.lag,
            changes,
        }
    }
}
