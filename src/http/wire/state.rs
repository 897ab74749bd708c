//! The state of a session on the wire: one [`SampleView`] that every view shares (a trajectory
//! sample is exactly one; the REST state and the stream frame flatten it and add their own
//! fields), and the initial state of a create request.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::bounds::{MAX_ANGLE, MAX_RATE, bounded};
use super::pair::Pair;
use super::problem::ApiError;
use super::rate::RateSpec;
use crate::control::{RefSample, TrackingError, tracking_error};
use crate::model::{
    FreeMotion, Inertia, State, clairaut_momentum, classify, kinetic_energy, line_of_sight,
};
use crate::reference::Preimage;
use crate::session::Snapshot;
use crate::sim::{ControlReport, Sample, StepStats};
use crate::torus::wrap_2pi;

/// A state of the mechanism: angles (rad, unwrapped allowed) and rates (rad/s). As a request
/// (a session's `initial`) each component is within 1e6 ([`initial_state_schema`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
#[schema(example = json!({"theta": 0.0, "phi": 0.0, "theta_dot": 0.6123, "phi_dot": 0.3535}))]
pub struct StateSpec {
    /// Outer angle, rad.
    pub theta: f64,
    /// Inner angle, rad.
    pub phi: f64,
    /// Outer rate, rad/s.
    pub theta_dot: f64,
    /// Inner rate, rad/s.
    pub phi_dot: f64,
}

impl StateSpec {
    /// Validate into a core [`State`].
    pub fn parse(&self, what: &str) -> Result<State, ApiError> {
        Ok(State::new(
            bounded(&format!("{what}.theta"), self.theta, -MAX_ANGLE, MAX_ANGLE)?,
            bounded(&format!("{what}.phi"), self.phi, -MAX_ANGLE, MAX_ANGLE)?,
            bounded(
                &format!("{what}.theta_dot"),
                self.theta_dot,
                -MAX_RATE,
                MAX_RATE,
            )?,
            bounded(
                &format!("{what}.phi_dot"),
                self.phi_dot,
                -MAX_RATE,
                MAX_RATE,
            )?,
        ))
    }

    /// The wire form of a core state.
    pub fn of(s: &State) -> Self {
        Self {
            theta: s.theta,
            phi: s.phi,
            theta_dot: s.theta_dot,
            phi_dot: s.phi_dot,
        }
    }
}

/// A reference sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct ReferenceView {
    /// rad (as the reference gives it, possibly unwrapped).
    pub theta: f64,
    /// rad.
    pub phi: f64,
    /// rad/s.
    pub theta_dot: f64,
    /// rad/s.
    pub phi_dot: f64,
    /// For a direction reference: which preimage configuration was chosen (REST state only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preimage: Option<PreimageView>,
}

impl ReferenceView {
    fn of(r: &RefSample, preimage: Option<Preimage>) -> Self {
        Self {
            theta: r.q[0],
            phi: r.q[1],
            theta_dot: r.qdot[0],
            phi_dot: r.qdot[1],
            preimage: preimage.map(PreimageView::of),
        }
    }
}

/// Which preimage configuration of a direction: `primary` (azimuth, elevation) or `flipped`
/// (azimuth + pi, pi - elevation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PreimageView {
    /// (azimuth, elevation).
    Primary,
    /// (azimuth + pi, pi - elevation).
    Flipped,
}

impl PreimageView {
    fn of(p: Preimage) -> Self {
        match p {
            Preimage::Primary => Self::Primary,
            Preimage::Flipped => Self::Flipped,
        }
    }
}

/// Tracking error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct TrackingErrorView {
    /// shortest_diff(theta, theta_r), rad.
    pub theta: f64,
    /// shortest_diff(phi, phi_r), rad.
    pub phi: f64,
    /// sqrt(a(phi) e_theta^2 + jy e_phi^2).
    pub norm: f64,
}

impl TrackingErrorView {
    fn of(e: &TrackingError) -> Self {
        Self {
            theta: e.e[0],
            phi: e.e[1],
            norm: e.norm,
        }
    }
}

/// One instant of a session: the fields every view of a state shares. A trajectory sample is
/// exactly this; the REST state and the stream frame add their own fields beside it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct SampleView {
    /// Simulated time, s.
    pub t: f64,
    /// Outer angle wrapped to [0, 2 pi).
    pub theta: f64,
    /// Inner angle wrapped to [0, 2 pi).
    pub phi: f64,
    /// Outer angle, unwrapped (keeps the winding).
    pub theta_unwrapped: f64,
    /// Inner angle, unwrapped.
    pub phi_unwrapped: f64,
    /// rad/s.
    pub theta_dot: f64,
    /// rad/s.
    pub phi_dot: f64,
    /// Kinetic energy, J.
    pub energy: f64,
    /// p_theta = a(phi) theta_dot, kg m^2 / s.
    pub clairaut_momentum: f64,
    /// Actuator torque (after saturation, without disturbance), N m.
    pub torque: Pair,
    /// The reference sample the controller tracks (closed loop with a reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceView>,
    /// Tracking error of the measured state: shortest signed differences q - r and their
    /// metric norm (with a reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracking_error: Option<TrackingErrorView>,
    /// The state the controller sees (present when a sensor model makes it differ from the
    /// true one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured: Option<StateSpec>,
}

impl SampleView {
    /// The shared fields of a state `s` at `t` under `torque`.
    pub fn bare(inertia: &Inertia, t: f64, s: &State, torque: [f64; 2]) -> Self {
        Self {
            t,
            theta: wrap_2pi(s.theta),
            phi: wrap_2pi(s.phi),
            theta_unwrapped: s.theta,
            phi_unwrapped: s.phi,
            theta_dot: s.theta_dot,
            phi_dot: s.phi_dot,
            energy: kinetic_energy(inertia, s),
            clairaut_momentum: clairaut_momentum(inertia, s),
            torque: Pair::of(torque),
            reference: None,
            tracking_error: None,
            measured: None,
        }
    }

    /// The view of a recorded sample.
    pub fn of(inertia: &Inertia, s: &Sample) -> Self {
        let mut v = Self::bare(inertia, s.t, &s.state, s.torque);
        if let Some(c) = &s.control {
            let seen = c.measured.unwrap_or(s.state);
            if let Some(r) = c.reference {
                let rs = RefSample {
                    q: [r[0], r[1]],
                    qdot: [r[2], r[3]],
                    qddot: [0.0; 2],
                };
                v.reference = Some(ReferenceView::of(&rs, None));
                v.tracking_error =
                    Some(TrackingErrorView::of(&tracking_error(inertia, &seen, &rs)));
            }
            v.measured = c.measured.map(|m| StateSpec::of(&m));
        }
        v
    }

    /// The view of the current state of a simulation, with its control report.
    fn of_report(
        inertia: &Inertia,
        t: f64,
        s: &State,
        r: Option<&ControlReport>,
        torque: [f64; 2],
    ) -> Self {
        let mut v = Self::bare(inertia, t, s, torque);
        if let Some(r) = r {
            v.reference = r.reference.map(|x| ReferenceView::of(&x, r.preimage));
            v.tracking_error = r.tracking.as_ref().map(TrackingErrorView::of);
            if r.measured != *s {
                v.measured = Some(StateSpec::of(&r.measured));
            }
        }
        v
    }

    /// CSV header for samples with the given optional parts.
    pub fn csv_header(parts: CsvParts) -> String {
        let mut h = String::from(
            "t,theta,phi,theta_unwrapped,phi_unwrapped,theta_dot,phi_dot,energy,clairaut_momentum,torque_theta,torque_phi",
        );
        if parts.reference {
            h.push_str(",reference_theta,reference_phi,reference_theta_dot,reference_phi_dot,tracking_error_theta,tracking_error_phi,tracking_error_norm");
        }
        if parts.measured {
            h.push_str(",measured_theta,measured_phi,measured_theta_dot,measured_phi_dot");
        }
        h
    }

    /// One CSV row. Every number is written as a float (`0.0`, never `0`) with the shortest
    /// representation that reads back to the same f64; an absent optional part is empty.
    pub fn csv_row(&self, parts: CsvParts, out: &mut String) {
        use std::fmt::Write;
        let mut put = |x: Option<f64>, first: bool| {
            if !first {
                out.push(',');
            }
            if let Some(x) = x {
                let _ = write!(out, "{x:?}");
            }
        };
        let base = [
            self.t,
            self.theta,
            self.phi,
            self.theta_unwrapped,
            self.phi_unwrapped,
            self.theta_dot,
            self.phi_dot,
            self.energy,
            self.clairaut_momentum,
            self.torque.theta,
            self.torque.phi,
        ];
        for (i, x) in base.into_iter().enumerate() {
            put(Some(x), i == 0);
        }
        if parts.reference {
            let r = self.reference;
            let e = self.tracking_error;
            for x in [
                r.map(|r| r.theta),
                r.map(|r| r.phi),
                r.map(|r| r.theta_dot),
                r.map(|r| r.phi_dot),
                e.map(|e| e.theta),
                e.map(|e| e.phi),
                e.map(|e| e.norm),
            ] {
                put(x, false);
            }
        }
        if parts.measured {
            let m = self.measured;
            for x in [
                m.map(|m| m.theta),
                m.map(|m| m.phi),
                m.map(|m| m.theta_dot),
                m.map(|m| m.phi_dot),
            ] {
                put(x, false);
            }
        }
        out.push('\n');
    }
}

/// Which optional column groups a CSV has (those some sample of the download has; found by
/// the encoder's first pass, `http::download`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CsvParts {
    /// Reference and tracking-error columns.
    pub reference: bool,
    /// Measured-state columns.
    pub measured: bool,
}

/// Kind of free motion.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotionKind {
    /// At rest.
    Rest,
    /// theta constant.
    Meridian,
    /// phi constant at a critical point of a(phi).
    Parallel,
    /// phi oscillates between two turning parallels.
    Bound,
    /// phi tends to an unstable parallel.
    Asymptotic,
    /// phi runs around the circle.
    Crossing,
}

/// The free-motion (geodesic) classification of a state, from its invariants c and E
/// (docs/theory.md section 5). It describes the motion the state would follow with zero
/// torque.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Classification {
    /// The kind.
    pub kind: MotionKind,
    /// For parallels: true on an a_max parallel, false on an a_min one; absent when flat.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stable: Option<bool>,
    /// For parallels: the parallel's phi in [0, 2 pi).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phi: Option<f64>,
    /// For bound motions: [phi_lo, phi_hi], lifts bracketing the wrapped phi.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub turning_parallels: Option<[f64; 2]>,
    /// For asymptotic motions: the limit parallel in [0, 2 pi).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit_parallel: Option<f64>,
}

impl From<FreeMotion> for Classification {
    fn from(m: FreeMotion) -> Self {
        let mut c = Classification {
            kind: MotionKind::Rest,
            stable: None,
            phi: None,
            turning_parallels: None,
            limit_parallel: None,
        };
        match m {
            FreeMotion::Rest => {}
            FreeMotion::Meridian => c.kind = MotionKind::Meridian,
            FreeMotion::Parallel { phi, stable } => {
                c.kind = MotionKind::Parallel;
                c.phi = Some(phi);
                c.stable = stable;
            }
            FreeMotion::Bound { turning_parallels } => {
                c.kind = MotionKind::Bound;
                c.turning_parallels = Some(turning_parallels);
            }
            FreeMotion::Asymptotic { limit_parallel } => {
                c.kind = MotionKind::Asymptotic;
                c.limit_parallel = Some(limit_parallel);
            }
            FreeMotion::Crossing => c.kind = MotionKind::Crossing,
        }
        c
    }
}

/// Integrator work counts.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct WorkView {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (dopri5).
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evaluations: u64,
}

impl From<StepStats> for WorkView {
    fn from(s: StepStats) -> Self {
        Self {
            steps: s.steps,
            rejected: s.rejected,
            evaluations: s.evaluations,
        }
    }
}

/// The current state of a session: the shared sample fields plus what only the live state has.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StateView {
    /// The shared fields.
    #[serde(flatten)]
    pub sample: SampleView,
    /// Line of sight [x, y, z] in the base frame.
    pub los: [f64; 3],
    /// Free-motion classification of the current state.
    pub classification: Classification,
    /// Integrator work since creation (restarts when a live change rebuilds the loop).
    pub integrator_stats: WorkView,
    /// The controller's name (its `type`).
    pub controller: &'static str,
    /// Angle between the LOS and the target direction (direction references), rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pointing_error: Option<f64>,
    /// The controller's potential energy where it has one, J.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub potential_energy: Option<f64>,
    /// Geometric PD: the state is on (or within tolerance of) the cut locus of the reference,
    /// where the log map is multi-valued and the documented tie-break (smallest
    /// counter-clockwise frame angle) applies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on_cut_locus: Option<bool>,
    /// Disturbance torque now, N m (present when a disturbance is configured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Pair>,
    /// Advancing on its own (`POST .../run`).
    pub running: bool,
    /// Rate of the current or last run: a number (x wall clock) or "max" (absent before the
    /// first run).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = super::rate::rate_schema)]
    pub rate: Option<RateSpec>,
    /// Simulated seconds the run trails wall clock x rate.
    pub lag: f64,
    /// Why the last run stopped by itself, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_stopped: Option<String>,
    /// Samples evicted from the history ring buffer so far.
    pub evicted: u64,
    /// Present when the session was rebuilt from the store after a restart.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub restored: Option<RestoredView>,
}

/// How a session was rebuilt after a restart.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct RestoredView {
    /// Simulated seconds recomputed from the session's log (deterministic replay).
    pub replayed: f64,
    /// Simulated seconds a session that was running may have lost since its last checkpoint:
    /// 0 for a session that was not running or after a clean shutdown, at most rate x the
    /// checkpoint bound (1 s of wall time) otherwise; absent for a max-rate run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost_at_most: Option<f64>,
}

impl StateView {
    /// The view of a session snapshot. Fails (422 `non-finite-result`) when a reported
    /// quantity overflowed.
    pub fn of(snap: &Snapshot) -> Result<Self, ApiError> {
        let sim = &snap.sim;
        let (i, s) = (sim.inertia(), sim.state());
        let report = sim.control_report();
        let disturbed = sim.plant().disturbance != Default::default();
        let v = Self {
            sample: SampleView::of_report(i, sim.time(), s, report.as_ref(), sim.current_torque()),
            los: line_of_sight(s.theta, s.phi),
            classification: classify(i, s).into(),
            integrator_stats: sim.stats().into(),
            controller: snap.controller,
            pointing_error: report.and_then(|r| r.pointing_error),
            potential_energy: report.and_then(|r| r.potential),
            on_cut_locus: report.and_then(|r| r.on_cut_locus),
            disturbance: report
                .filter(|_| disturbed)
                .map(|r| Pair::of(r.disturbance)),
            running: snap.run.running,
            rate: snap.run.rate.map(RateSpec::from),
            lag: snap.run.lag,
            run_stopped: snap.run.stopped.clone(),
            evicted: snap.evicted,
            restored: snap.restored.map(|r| RestoredView {
                replayed: r.replayed,
                lost_at_most: r.lost_at_most,
            }),
        };
        if !(v.sample.energy.is_finite() && v.sample.clairaut_momentum.is_finite()) {
            return Err(ApiError::non_finite("the state's energy or momentum"));
        }
        Ok(v)
    }
}

/// The schema of a create request's `initial` state: each component in [-1e6, 1e6].
pub fn initial_state_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::schema::{ObjectBuilder, SchemaFormat, Type};
    let mut b = ObjectBuilder::new()
        .title(Some("InitialState"))
        .schema_type(Type::Object)
        .description(Some(
            "Initial state at t = 0; omitted fields are 0. Angles rad, rates rad/s, each in \
             [-1e6, 1e6].",
        ));
    for name in ["theta", "phi", "theta_dot", "phi_dot"] {
        b = b.property(
            name,
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .format(Some(SchemaFormat::KnownFormat(
                    utoipa::openapi::KnownFormat::Double,
                )))
                .minimum(Some(-MAX_ANGLE.min(MAX_RATE)))
                .maximum(Some(MAX_ANGLE.min(MAX_RATE))),
        );
    }
    b.build()
}
