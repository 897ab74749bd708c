//! Wire types of the sessions API (JSON, angles in radians, SI units) and their parsing into
//! validated core types ("parse, don't validate").

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::error::ApiError;
use crate::model::{
    self, FreeMotion, Inertia, State, clairaut_momentum, classify, kinetic_energy, line_of_sight,
};
use crate::reference::Preimage;
use crate::session::RunRate;
use crate::session::{
    ControlSpecs, DEFAULT_HISTORY_CAPACITY, MAX_HISTORY_CAPACITY, Session, SessionConfig, Snapshot,
};
use crate::sim::{ControlReport, Input, Method, Sample, StepStats};
pub use crate::spec::{ControllerSpec, PlantSpec, ReferenceSpec};
use crate::torus::wrap_2pi;

/// Inertia parameters, kg m^2, all finite and > 0.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"iz": 2.0, "jx": 1.0, "jy": 4.0, "jz": 2.0}))]
pub struct InertiaSpec {
    /// Outer gimbal about the outer axis.
    #[schema(exclusive_minimum = 0.0)]
    pub iz: f64,
    /// Inner gimbal about the line-of-sight axis.
    #[schema(exclusive_minimum = 0.0)]
    pub jx: f64,
    /// Inner gimbal about its rotation axis.
    #[schema(exclusive_minimum = 0.0)]
    pub jy: f64,
    /// Inner gimbal about the remaining principal axis.
    #[schema(exclusive_minimum = 0.0)]
    pub jz: f64,
}

impl InertiaSpec {
    /// Validate into an [`Inertia`] (422 on non-positive values).
    pub fn parse(&self) -> Result<Inertia, ApiError> {
        Inertia::new(self.iz, self.jx, self.jy, self.jz)
            .map_err(|e| ApiError::invalid(format!("inertia: {e}")))
    }
}

impl From<&Inertia> for InertiaSpec {
    fn from(i: &Inertia) -> Self {
        Self {
            iz: i.iz(),
            jx: i.jx(),
            jy: i.jy(),
            jz: i.jz(),
        }
    }
}

/// A state of the mechanism; omitted fields are 0.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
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
    fn parse(&self) -> Result<State, ApiError> {
        let s = State::new(self.theta, self.phi, self.theta_dot, self.phi_dot);
        let bound = 1e12;
        if s.to_array()
            .iter()
            .any(|x| !x.is_finite() || x.abs() > bound)
        {
            return Err(ApiError::invalid(format!(
                "initial: every component must be finite with magnitude <= {bound:e}"
            )));
        }
        Ok(s)
    }
}

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MethodName {
    /// Classic RK4, fixed step `dt`.
    Rk4,
    /// Adaptive Dormand-Prince 5(4) with dense output; `dt` is the output interval.
    Dopri5,
    /// Symplectic implicit midpoint (canonical coordinates), fixed step `dt`.
    ImplicitMidpoint,
}

/// Integrator settings. `dt` (s) is the step for rk4 / implicit_midpoint and the output
/// interval for dopri5, in [1e-9, 1000]. `rtol` (default 1e-9, in [1e-14, 1]) and `atol`
/// (default 1e-12, in [0, 1]) apply to dopri5 only.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSpec {
    /// The method.
    pub method: MethodName,
    /// Step or output interval, s.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Relative tolerance (dopri5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtol: Option<f64>,
    /// Absolute tolerance (dopri5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
}

fn default_dt() -> f64 {
    0.01
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        Self {
            method: MethodName::Dopri5,
            dt: 0.01,
            rtol: Some(1e-9),
            atol: Some(1e-12),
        }
    }
}

impl IntegratorSpec {
    /// Warnings about settings that the method ignores (so switching `method` stays a
    /// one-field change).
    pub fn warnings(&self) -> Vec<String> {
        if self.method != MethodName::Dopri5 && (self.rtol.is_some() || self.atol.is_some()) {
            vec![format!(
                "integrator: rtol/atol are ignored by the fixed-step method {:?}",
                self.method
            )]
        } else {
            Vec::new()
        }
    }

    /// Validate into a [`Method`].
    pub fn parse(&self) -> Result<Method, ApiError> {
        let m = match self.method {
            MethodName::Dopri5 => Method::Dopri5 {
                dt: self.dt,
                rtol: self.rtol.unwrap_or(1e-9),
                atol: self.atol.unwrap_or(1e-12),
            },
            MethodName::Rk4 => Method::Rk4 { dt: self.dt },
            MethodName::ImplicitMidpoint => Method::ImplicitMidpoint { dt: self.dt },
        };
        m.validate()
            .map_err(|e| ApiError::invalid(format!("integrator: {e}")))?;
        Ok(m)
    }

    fn from_method(m: &Method) -> Self {
        match *m {
            Method::Rk4 { dt } => Self {
                method: MethodName::Rk4,
                dt,
                rtol: None,
                atol: None,
            },
            Method::ImplicitMidpoint { dt } => Self {
                method: MethodName::ImplicitMidpoint,
                dt,
                rtol: None,
                atol: None,
            },
            Method::Dopri5 { dt, rtol, atol } => Self {
                method: MethodName::Dopri5,
                dt,
                rtol: Some(rtol),
                atol: Some(atol),
            },
        }
    }
}

/// The torque input.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InputSpec {
    /// Free motion (u = 0).
    #[default]
    None,
    /// Constant joint torques, N m.
    ConstantTorque {
        /// Torque on the outer axis.
        theta: f64,
        /// Torque on the inner axis.
        phi: f64,
    },
}

impl InputSpec {
    fn parse(&self) -> Result<Input, ApiError> {
        Ok(match *self {
            InputSpec::None => Input::None,
            InputSpec::ConstantTorque { theta, phi } => {
                if !(theta.is_finite() && phi.is_finite() && theta.abs() <= 1e9 && phi.abs() <= 1e9)
                {
                    return Err(ApiError::invalid(
                        "input: torques must be finite, |u| <= 1e9 N m",
                    ));
                }
                Input::ConstantTorque([theta, phi])
            }
        })
    }
}

/// Body of `POST /v1/sessions`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
    "initial": {"theta": 0, "phi": 0, "theta_dot": 0.6123, "phi_dot": 0.3535},
    "integrator": {"method": "dopri5", "dt": 0.01, "rtol": 1e-10, "atol": 1e-12},
    "input": {"type": "none"}
}))]
pub struct CreateSession {
    /// Optional label, at most 200 characters.
    #[serde(default)]
    pub name: Option<String>,
    /// Inertia parameters.
    pub inertia: InertiaSpec,
    /// Initial state at t = 0 (default: at rest at the origin).
    #[serde(default)]
    pub initial: StateSpec,
    /// Integrator (default: dopri5, dt 0.01, rtol 1e-9, atol 1e-12).
    #[serde(default)]
    pub integrator: IntegratorSpec,
    /// Open-loop torque input (default: none). Kept for compatibility: prefer `controller`
    /// (`none` and `constant_torque` are controllers too); giving both is an error.
    #[serde(default)]
    pub input: Option<InputSpec>,
    /// The controller (default: none).
    #[serde(default)]
    pub controller: Option<ControllerSpec>,
    /// The reference the controller tracks (required by every controller but `none` and
    /// `constant_torque`).
    #[serde(default)]
    pub reference: Option<ReferenceSpec>,
    /// Realism options (all off by default).
    #[serde(default)]
    pub plant: PlantSpec,
    /// Run the controller as sampled-data firmware at this rate (zero-order hold); the period
    /// must be a whole multiple of `integrator.dt`. Required with a sensor model. Default:
    /// continuous (evaluated in every integrator stage).
    #[serde(default)]
    pub control_rate_hz: Option<f64>,
    /// Seed of every random stream (default: drawn at creation and reported, so any session
    /// can be replayed bit-for-bit).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Samples kept in the history ring buffer (default 10000, at most 200000).
    #[serde(default)]
    pub history_capacity: Option<usize>,
}

impl CreateSession {
    fn control_specs(&self) -> Result<ControlSpecs, ApiError> {
        let controller = match (&self.input, &self.controller) {
            (Some(_), Some(_)) => {
                return Err(ApiError::invalid(
                    "give either `input` or `controller`, not both",
                ));
            }
            (Some(i), None) => {
                i.parse()?;
                match *i {
                    InputSpec::None => ControllerSpec::None,
                    InputSpec::ConstantTorque { theta, phi } => {
                        ControllerSpec::ConstantTorque { theta, phi }
                    }
                }
            }
            (None, Some(c)) => c.clone(),
            (None, None) => ControllerSpec::None,
        };
        Ok(ControlSpecs {
            controller,
            reference: self.reference.clone(),
            plant: self.plant,
            control_rate_hz: self.control_rate_hz,
        })
    }

    /// Validate into a [`SessionConfig`].
    pub fn parse(&self) -> Result<SessionConfig, ApiError> {
        if let Some(n) = &self.name
            && n.chars().count() > 200
        {
            return Err(ApiError::invalid("name: at most 200 characters"));
        }
        let history_capacity = self.history_capacity.unwrap_or(DEFAULT_HISTORY_CAPACITY);
        if !(1..=MAX_HISTORY_CAPACITY).contains(&history_capacity) {
            return Err(ApiError::invalid(format!(
                "history_capacity must be in [1, {MAX_HISTORY_CAPACITY}], got {history_capacity}"
            )));
        }
        Ok(SessionConfig {
            name: self.name.clone(),
            inertia: self.inertia.parse()?,
            method: self.integrator.parse()?,
            control: self.control_specs()?,
            seed: self
                .seed
                .unwrap_or_else(|| uuid::Uuid::new_v4().as_u64_pair().0 >> 11),
            initial: self.initial.parse()?,
            history_capacity,
            notes: self.integrator.warnings(),
        })
    }
}

/// Body of `POST /v1/sessions/{id}/step`: exactly one of `duration` (s, rounded up to whole
/// output intervals) or `steps` (output intervals). At most 1,000,000 intervals and 2,000,000
/// internal adaptive steps per request; larger requests get 422 `work-limit`.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"duration": 20.0}))]
pub struct StepRequest {
    /// Simulated seconds to advance.
    #[serde(default)]
    pub duration: Option<f64>,
    /// Output intervals to advance.
    #[serde(default)]
    pub steps: Option<u64>,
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
/// (docs/theory.md section 5). It describes the motion the state would follow with zero torque.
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

/// A torque pair, N m.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct Torque {
    /// Outer axis.
    pub theta: f64,
    /// Inner axis.
    pub phi: f64,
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

/// The current state of a session.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StateView {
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
    /// Line of sight [x, y, z] in the base frame.
    pub los: [f64; 3],
    /// Free-motion classification of the current state.
    pub classification: Classification,
    /// Torque applied now.
    pub torque: Torque,
    /// Integrator work since creation (restarts when a live change rebuilds the loop).
    pub integrator_stats: WorkView,
    /// The controller's name.
    pub controller: &'static str,
    /// The reference sample the controller tracks now.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceView>,
    /// Tracking error: shortest signed differences q - r and their metric norm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracking_error: Option<TrackingErrorView>,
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
    /// The state the controller sees (present when it differs from the true one: sensor model on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured: Option<StateSpec>,
    /// Disturbance torque now, N m (present when a disturbance is configured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Torque>,
    /// Advancing on its own (`POST .../run`).
    pub running: bool,
    /// Rate of the current or last run: a number (x wall clock) or "max".
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub rate: Option<RateSpec>,
    /// Simulated seconds the run trails wall clock x rate.
    pub lag: f64,
    /// Why the last run stopped by itself, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_stopped: Option<String>,
    /// Samples evicted from the history ring buffer so far.
    pub evicted: u64,
}

/// A reference sample.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct ReferenceView {
    /// rad (as the reference gives it, possibly unwrapped).
    pub theta: f64,
    /// rad.
    pub phi: f64,
    /// rad/s.
    pub theta_dot: f64,
    /// rad/s.
    pub phi_dot: f64,
    /// For a direction reference: which preimage configuration was chosen, `primary`
    /// (azimuth, elevation) or `flipped` (azimuth + pi, pi - elevation).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preimage: Option<&'static str>,
}

/// Tracking error.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct TrackingErrorView {
    /// shortest_diff(theta, theta_r), rad.
    pub theta: f64,
    /// shortest_diff(phi, phi_r), rad.
    pub phi: f64,
    /// sqrt(a(phi) e_theta^2 + jy e_phi^2).
    pub norm: f64,
}

impl StateView {
    /// The view of a simulation snapshot.
    pub fn of(snap: &Snapshot) -> Self {
        let sim = &snap.sim;
        let (i, s) = (sim.inertia(), sim.state());
        let u = sim.current_torque();
        Self {
            t: sim.time(),
            theta: wrap_2pi(s.theta),
            phi: wrap_2pi(s.phi),
            theta_unwrapped: s.theta,
            phi_unwrapped: s.phi,
            theta_dot: s.theta_dot,
            phi_dot: s.phi_dot,
            energy: kinetic_energy(i, s),
            clairaut_momentum: clairaut_momentum(i, s),
            los: line_of_sight(s.theta, s.phi),
            classification: classify(i, s).into(),
            torque: Torque {
                theta: u[0],
                phi: u[1],
            },
            integrator_stats: sim.stats().into(),
            controller: sim.control().map_or(
                match sim.input() {
                    Input::None => "none",
                    Input::ConstantTorque(_) => "constant_torque",
                },
                |c| c.controller.name(),
            ),
            reference: None,
            tracking_error: None,
            pointing_error: None,
            potential_energy: None,
            on_cut_locus: None,
            measured: None,
            disturbance: None,
            running: snap.run.running,
            rate: snap.run.rate.map(RateSpec::from),
            lag: snap.run.lag,
            run_stopped: snap.run.stopped.clone(),
            evicted: snap.evicted,
        }
        .with_report(
            sim.control_report(),
            !sim.plant().disturbance.eq(&Default::default()),
        )
    }

    fn with_report(mut self, report: Option<ControlReport>, disturbed: bool) -> Self {
        let Some(r) = report else { return self };
        self.reference = r.reference.map(|x| ReferenceView {
            theta: x.q[0],
            phi: x.q[1],
            theta_dot: x.qdot[0],
            phi_dot: x.qdot[1],
            preimage: r.preimage.map(preimage_name),
        });
        self.tracking_error = r.tracking.map(|e| TrackingErrorView {
            theta: e.e[0],
            phi: e.e[1],
            norm: e.norm,
        });
        self.pointing_error = r.pointing_error;
        self.potential_energy = r.potential;
        self.on_cut_locus = r.on_cut_locus;
        let m = r.measured;
        if m.to_array()
            != [
                self.theta_unwrapped,
                self.phi_unwrapped,
                self.theta_dot,
                self.phi_dot,
            ]
        {
            self.measured = Some(StateSpec {
                theta: m.theta,
                phi: m.phi,
                theta_dot: m.theta_dot,
                phi_dot: m.phi_dot,
            });
        }
        if disturbed {
            self.disturbance = Some(Torque {
                theta: r.disturbance[0],
                phi: r.disturbance[1],
            });
        }
        self
    }
}

fn preimage_name(p: Preimage) -> &'static str {
    match p {
        Preimage::Primary => "primary",
        Preimage::Flipped => "flipped",
    }
}

/// A session.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SessionView {
    /// Identifier.
    pub id: Uuid,
    /// Label.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Inertia.
    pub inertia: InertiaSpec,
    /// Initial state (t = 0).
    pub initial: StateSpec,
    /// Integrator settings (defaults filled in).
    pub integrator: IntegratorSpec,
    /// The controller now.
    pub controller: ControllerSpec,
    /// The reference now.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceSpec>,
    /// Realism options.
    pub plant: PlantSpec,
    /// Sampled-data control rate, Hz (absent: continuous).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control_rate_hz: Option<f64>,
    /// Seed of every random stream.
    pub seed: u64,
    /// History ring-buffer capacity.
    pub history_capacity: usize,
    /// Warnings (e.g. an inertia that no rigid body has).
    pub warnings: Vec<String>,
    /// Current state.
    pub state: StateView,
}

impl SessionView {
    /// The view of a session.
    pub fn of(session: &Session) -> Self {
        let snap = session.snapshot();
        let (specs, _) = session.control_specs();
        let c = &session.config;
        Self {
            id: session.id,
            name: c.name.clone(),
            inertia: (&c.inertia).into(),
            initial: StateSpec {
                theta: c.initial.theta,
                phi: c.initial.phi,
                theta_dot: c.initial.theta_dot,
                phi_dot: c.initial.phi_dot,
            },
            integrator: IntegratorSpec::from_method(snap.sim.method()),
            controller: specs.controller,
            reference: specs.reference,
            plant: specs.plant,
            control_rate_hz: specs.control_rate_hz,
            seed: c.seed,
            history_capacity: c.history_capacity,
            warnings: session.warnings.clone(),
            state: StateView::of(&snap),
        }
    }
}

/// `GET /v1/sessions`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SessionList {
    /// Live sessions, sorted by id.
    pub sessions: Vec<SessionView>,
    /// Cap on live sessions.
    pub max_sessions: usize,
}

/// Result of a step request.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StepResponse {
    /// State after the step.
    pub state: StateView,
    /// Output intervals advanced (each recorded as one sample).
    pub intervals: u64,
    /// Integrator work of this request.
    pub work: WorkView,
}

/// One recorded sample (same fields as the CSV columns).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct SampleView {
    /// s.
    pub t: f64,
    /// Wrapped to [0, 2 pi).
    pub theta: f64,
    /// Wrapped to [0, 2 pi).
    pub phi: f64,
    /// Unwrapped.
    pub theta_unwrapped: f64,
    /// Unwrapped.
    pub phi_unwrapped: f64,
    /// rad/s.
    pub theta_dot: f64,
    /// rad/s.
    pub phi_dot: f64,
    /// J.
    pub energy: f64,
    /// kg m^2/s.
    pub clairaut_momentum: f64,
    /// N m.
    pub torque_theta: f64,
    /// N m.
    pub torque_phi: f64,
    /// Reference theta, rad (closed loop with a reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta_ref: Option<f64>,
    /// Reference phi, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phi_ref: Option<f64>,
    /// Measured theta (the controller's view; sensor model on), rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_theta: Option<f64>,
    /// Measured phi, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_phi: Option<f64>,
    /// Measured theta_dot, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_theta_dot: Option<f64>,
    /// Measured phi_dot, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_phi_dot: Option<f64>,
}

/// CSV header, in the order of [`SampleView`]'s fields.
/// Optional columns are empty when absent.
pub const CSV_HEADER: &str = "t,theta,phi,theta_unwrapped,phi_unwrapped,theta_dot,phi_dot,energy,clairaut_momentum,torque_theta,torque_phi,theta_ref,phi_ref,measured_theta,measured_phi,measured_theta_dot,measured_phi_dot";

impl SampleView {
    /// The view of a sample.
    pub fn of(inertia: &Inertia, s: &Sample) -> Self {
        let st = &s.state;
        let mut v = Self {
            t: s.t,
            theta: wrap_2pi(st.theta),
            phi: wrap_2pi(st.phi),
            theta_unwrapped: st.theta,
            phi_unwrapped: st.phi,
            theta_dot: st.theta_dot,
            phi_dot: st.phi_dot,
            energy: model::kinetic_energy(inertia, st),
            clairaut_momentum: model::clairaut_momentum(inertia, st),
            torque_theta: s.torque[0],
            torque_phi: s.torque[1],
            theta_ref: None,
            phi_ref: None,
            measured_theta: None,
            measured_phi: None,
            measured_theta_dot: None,
            measured_phi_dot: None,
        };
        if let Some(c) = &s.control {
            if let Some(r) = c.reference {
                v.theta_ref = Some(r[0]);
                v.phi_ref = Some(r[1]);
            }
            if let Some(m) = c.measured {
                v.measured_theta = Some(m.theta);
                v.measured_phi = Some(m.phi);
                v.measured_theta_dot = Some(m.theta_dot);
                v.measured_phi_dot = Some(m.phi_dot);
            }
        }
        v
    }

    /// One CSV row (shortest round-trip float formatting).
    pub fn csv_row(&self, out: &mut String) {
        use std::fmt::Write;
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{}",
            self.t,
            self.theta,
            self.phi,
            self.theta_unwrapped,
            self.phi_unwrapped,
            self.theta_dot,
            self.phi_dot,
            self.energy,
            self.clairaut_momentum,
            self.torque_theta,
            self.torque_phi
        );
        for x in [
            self.theta_ref,
            self.phi_ref,
            self.measured_theta,
            self.measured_phi,
            self.measured_theta_dot,
            self.measured_phi_dot,
        ] {
            out.push(',');
            if let Some(x) = x {
                let _ = write!(out, "{x}");
            }
        }
        out.push('\n');
    }
}

/// Trajectory output format.
#[derive(Debug, Clone, Copy, Default, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryFormat {
    /// JSON `{samples, evicted, recorded}`.
    #[default]
    Json,
    /// CSV with a header row.
    Csv,
}

/// A run rate: simulated seconds per wall-clock second (0.01 to 1000), or "max".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RateSpec {
    /// x wall clock.
    Factor(f64),
    /// "max": as fast as possible.
    Word(MaxWord),
}

/// The word "max".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MaxWord {
    /// As fast as possible.
    Max,
}

impl From<RunRate> for RateSpec {
    fn from(r: RunRate) -> Self {
        match r {
            RunRate::Realtime(f) => RateSpec::Factor(f),
            RunRate::Max => RateSpec::Word(MaxWord::Max),
        }
    }
}

impl From<RateSpec> for RunRate {
    fn from(r: RateSpec) -> Self {
        match r {
            RateSpec::Factor(f) => RunRate::Realtime(f),
            RateSpec::Word(_) => RunRate::Max,
        }
    }
}

/// Body of `POST /v1/sessions/{id}/run`.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"rate": 1.0, "until": 30.0}))]
pub struct RunRequest {
    /// Simulated seconds per wall-clock second (0.01 to 1000, default 1) or "max" (needs `until`).
    #[serde(default = "default_rate")]
    #[schema(value_type = Object)]
    pub rate: RateSpec,
    /// Stop at this simulated time, s.
    #[serde(default)]
    pub until: Option<f64>,
}

fn default_rate() -> RateSpec {
    RateSpec::Factor(1.0)
}

/// Query of `GET /v1/sessions/{id}/trajectory`.
#[derive(Debug, Clone, Copy, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryQuery {
    /// `json` (default) or `csv`.
    #[serde(default)]
    pub format: TrajectoryFormat,
    /// Only samples with t > since (resume after a reconnect without gaps).
    #[serde(default)]
    pub since: Option<f64>,
}

/// The recorded history.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Trajectory {
    /// Kept samples, oldest first; the first is t = 0 unless evicted.
    pub samples: Vec<SampleView>,
    /// Samples evicted from the ring buffer (oldest first).
    pub evicted: u64,
    /// Live controller/reference changes, stamped with their simulated time.
    pub events: Vec<EventView>,
}

/// A live change to a session.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EventView {
    /// Simulated time of the change, s: samples with t > this time ran under the new setting.
    pub t: f64,
    /// `controller` or `reference`.
    pub kind: &'static str,
    /// The new controller (kind = controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    /// The new reference (kind = reference; absent when it was removed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceSpec>,
}

impl From<&crate::session::Event> for EventView {
    fn from(e: &crate::session::Event) -> Self {
        use crate::session::Change;
        match &e.change {
            Change::Controller(c) => Self {
                t: e.t,
                kind: "controller",
                controller: Some(c.clone()),
                reference: None,
            },
            Change::Reference(r) => Self {
                t: e.t,
                kind: "reference",
                controller: None,
                reference: r.clone(),
            },
        }
    }
}

/// `GET /healthz`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Health {
    /// Always "ok".
    pub status: &'static str,
    /// Crate version.
    pub version: &'static str,
    /// Live sessions.
    pub sessions: usize,
}
