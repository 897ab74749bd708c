//! Sessions on the wire: the create request (inertia, integrator, controller, reference,
//! plant), the session view, step and run requests, the trajectory and events.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::bounds::{
    MAX_GEOMETRY_INERTIA, MAX_INERTIA, MIN_GEOMETRY_INERTIA, MIN_INERTIA, bounded,
};
use super::controller::ControllerSpec;
use super::plant::PlantSpec;
use super::problem::ApiError;
use super::rate::{RateSpec, rate_schema};
use super::reference::ReferenceSpec;
use super::state::{SampleView, StateSpec, StateView, WorkView};
use crate::model::Inertia;
use crate::session::{
    ChangeKind, Control, ControlEcho, DEFAULT_HISTORY_CAPACITY, Event, MAX_HISTORY_CAPACITY,
    Session, SessionConfig,
};
use crate::sim::Method;

/// Inertia parameters, kg m^2, each in [1e-6, 1e6] (see the README's "Ranges").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"iz": 2.0, "jx": 1.0, "jy": 4.0, "jz": 2.0}))]
pub struct InertiaSpec {
    /// Outer gimbal about the outer axis.
    #[schema(minimum = 1e-6, maximum = 1e6)]
    pub iz: f64,
    /// Inner gimbal about the line-of-sight axis.
    #[schema(minimum = 1e-6, maximum = 1e6)]
    pub jx: f64,
    /// Inner gimbal about its rotation axis.
    #[schema(minimum = 1e-6, maximum = 1e6)]
    pub jy: f64,
    /// Inner gimbal about the remaining principal axis.
    #[schema(minimum = 1e-6, maximum = 1e6)]
    pub jz: f64,
}

impl InertiaSpec {
    /// Validate into an [`Inertia`] (422 outside [MIN_INERTIA, MAX_INERTIA]).
    pub fn parse(&self) -> Result<Inertia, ApiError> {
        for (name, v) in [
            ("iz", self.iz),
            ("jx", self.jx),
            ("jy", self.jy),
            ("jz", self.jz),
        ] {
            bounded(&format!("inertia.{name}"), v, MIN_INERTIA, MAX_INERTIA)?;
        }
        Ok(Inertia::new(self.iz, self.jx, self.jy, self.jz)?)
    }

    /// Validate for a geometry request: each parameter in [MIN_GEOMETRY_INERTIA,
    /// MAX_GEOMETRY_INERTIA] (anisotropy at most 1e4, where the exact solvers answer within
    /// seconds; see the README's "Ranges").
    pub fn parse_geometry(&self) -> Result<Inertia, ApiError> {
        for (name, v) in [
            ("iz", self.iz),
            ("jx", self.jx),
            ("jy", self.jy),
            ("jz", self.jz),
        ] {
            bounded(
                &format!("inertia.{name}"),
                v,
                MIN_GEOMETRY_INERTIA,
                MAX_GEOMETRY_INERTIA,
            )?;
        }
        self.parse()
    }

    /// The wire form of a core inertia.
    pub fn of(i: &Inertia) -> Self {
        Self {
            iz: i.iz(),
            jx: i.jx(),
            jy: i.jy(),
            jz: i.jz(),
        }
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
/// interval for dopri5. `rtol` (default 1e-9) and `atol` (default 1e-12) apply to dopri5 only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"method": "rk4", "dt": 0.001}))]
pub struct IntegratorSpec {
    /// The method.
    pub method: MethodName,
    /// Step or output interval, s.
    #[serde(default = "default_dt")]
    #[schema(minimum = 1e-9, maximum = 1000.0)]
    pub dt: f64,
    /// Relative tolerance (dopri5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-14, maximum = 1.0)]
    pub rtol: Option<f64>,
    /// Absolute tolerance (dopri5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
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
        m.validate().map_err(|e| ApiError::field("integrator", e))?;
        Ok(m)
    }

    /// The wire form of a core method.
    pub fn of(m: &Method) -> Self {
        let (method, rtol, atol) = match *m {
            Method::Rk4 { .. } => (MethodName::Rk4, None, None),
            Method::ImplicitMidpoint { .. } => (MethodName::ImplicitMidpoint, None, None),
            Method::Dopri5 { rtol, atol, .. } => (MethodName::Dopri5, Some(rtol), Some(atol)),
        };
        Self {
            method,
            dt: m.dt(),
            rtol,
            atol,
        }
    }
}

/// The torque input (kept for compatibility: prefer `controller`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InputSpec {
    /// Free motion (u = 0).
    #[default]
    #[schema(title = "NoInput")]
    None,
    /// Constant joint torques, N m.
    #[schema(title = "ConstantTorqueInput")]
    ConstantTorque {
        /// Torque on the outer axis.
        #[schema(minimum = -1e9, maximum = 1e9)]
        theta: f64,
        /// Torque on the inner axis.
        #[schema(minimum = -1e9, maximum = 1e9)]
        phi: f64,
    },
}

/// Body of `POST /v1/sessions`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "name": "figure-10 bound geodesic",
    "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
    "initial": {"theta": 0, "phi": 0, "theta_dot": 0.6123, "phi_dot": 0.3535},
    "integrator": {"method": "dopri5", "dt": 0.01, "rtol": 1e-10, "atol": 1e-12}
}))]
pub struct CreateSession {
    /// Optional label, at most 200 characters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 200)]
    pub name: Option<String>,
    /// Inertia parameters.
    pub inertia: InertiaSpec,
    /// Initial state at t = 0 (default: at rest at the origin).
    #[serde(default)]
    #[schema(schema_with = super::state::initial_state_schema)]
    pub initial: StateSpec,
    /// Integrator (default: dopri5, dt 0.01, rtol 1e-9, atol 1e-12).
    #[serde(default)]
    pub integrator: IntegratorSpec,
    /// Open-loop torque input (default: none). Kept for compatibility: prefer `controller`
    /// (`none` and `constant_torque` are controllers too); giving both is an error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<InputSpec>,
    /// The controller (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    /// The reference the controller tracks (required by every controller but `none` and
    /// `constant_torque`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceSpec>,
    /// Realism options (all off by default).
    #[serde(default)]
    pub plant: PlantSpec,
    /// Run the controller as sampled-data firmware at this rate (zero-order hold); the period
    /// must be a whole multiple of `integrator.dt`. Required with a sensor model. Default:
    /// continuous (evaluated in every integrator stage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1e9)]
    pub control_rate_hz: Option<f64>,
    /// Seed of every random stream (default: drawn at creation and reported, so any session
    /// can be replayed bit-for-bit).
    #[serde(
        default,
        deserialize_with = "super::integer::opt_u64",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(minimum = 0, maximum = 9223372036854775807_u64)]
    pub seed: Option<u64>,
    /// Samples kept in the history ring buffer (default 10000).
    #[serde(
        default,
        deserialize_with = "super::integer::opt_usize",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(minimum = 1, maximum = 200000)]
    pub history_capacity: Option<usize>,
}

impl CreateSession {
    fn controller(&self) -> Result<ControllerSpec, ApiError> {
        Ok(match (&self.input, &self.controller) {
            (Some(_), Some(_)) => {
                return Err(ApiError::invalid(
                    "give either `input` or `controller`, not both",
                ));
            }
            (Some(InputSpec::None), None) | (None, None) => ControllerSpec::None,
            (Some(InputSpec::ConstantTorque { theta, phi }), None) => {
                ControllerSpec::ConstantTorque {
                    theta: *theta,
                    phi: *phi,
                }
            }
            (None, Some(c)) => c.clone(),
        })
    }

    /// The request a store keeps to rebuild the session: this one with the seed it was given.
    pub fn with_seed(&self, seed: u64) -> serde_json::Value {
        let mut r = self.clone();
        r.seed = Some(seed);
        serde_json::to_value(&r).expect("a create request serializes")
    }

    /// Validate into a [`SessionConfig`] of core values.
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
        let method = self.integrator.parse()?;
        let mut notes = self.integrator.warnings();
        let control_rate_hz = self
            .control_rate_hz
            .map(|hz| sampling_rate(hz, method.dt(), &mut notes))
            .transpose()?;
        let inertia = self.inertia.parse()?;
        let seed = self
            .seed
            .unwrap_or_else(|| Uuid::new_v4().as_u64_pair().0 >> 11);
        let controller = self.controller()?;
        let control = Control {
            controller: controller.build(&inertia)?,
            reference: self
                .reference
                .as_ref()
                .map(|r| r.build(&mut notes))
                .transpose()?
                .map(Into::into),
            plant: self.plant.build(seed, &mut notes)?,
            control_rate_hz,
        };
        Ok(SessionConfig {
            name: self.name.clone(),
            inertia,
            method,
            control,
            echo: ControlEcho {
                controller: controller.echo(),
                reference: self.reference.as_ref().map(ReferenceSpec::echo),
                plant: self.plant.echo(),
            },
            seed,
            initial: self.initial.parse("initial")?,
            history_capacity,
            notes,
        })
    }
}

/// Most integrator steps in one control period.
const MAX_PERIOD_STEPS: f64 = 1e9;

/// The sampled-control rate a session runs at: the control period 1/hz rounded to a whole
/// number n of integrator steps (1 <= n <= 1e9), so the rate is 1/(n dt); a note says so when
/// that differs from the rate asked for by more than 1e-9 relative.
fn sampling_rate(hz: f64, dt: f64, notes: &mut Vec<String>) -> Result<f64, ApiError> {
    if !(hz.is_finite() && hz > 0.0 && hz <= 1e9) {
        return Err(ApiError::invalid(format!(
            "control_rate_hz must be finite and in (0, 1e9], got {hz}"
        )));
    }
    let n = (1.0 / (hz * dt)).round().clamp(1.0, MAX_PERIOD_STEPS);
    let effective = 1.0 / (n * dt);
    if ((effective - hz) / hz).abs() > 1e-9 {
        notes.push(format!(
            "control_rate_hz: {hz} Hz is not a whole number of integrator steps of dt = {dt} s; \
             the controller runs every {n} steps, at {effective} Hz"
        ));
    }
    Ok(effective)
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
    pub fn of(session: &Session) -> Result<Self, ApiError> {
        let snap = session.snapshot();
        let (echo, _) = session.control_echo();
        let c = &session.config;
        Ok(Self {
            id: session.id,
            name: c.name.clone(),
            inertia: InertiaSpec::of(&c.inertia),
            initial: StateSpec::of(&c.initial),
            integrator: IntegratorSpec::of(snap.sim.method()),
            controller: ControllerSpec::from_echo(&echo.controller),
            reference: echo.reference.as_ref().and_then(ReferenceSpec::from_echo),
            plant: PlantSpec::from_echo(&echo.plant),
            control_rate_hz: c.control.control_rate_hz,
            seed: c.seed,
            history_capacity: c.history_capacity,
            warnings: session.warnings.clone(),
            state: StateView::of(&snap)?,
        })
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

/// Body of `POST /v1/sessions/{id}/step`: exactly one of `duration` (s, rounded up to whole
/// output intervals) or `steps` (output intervals). At most 1,000,000 intervals and 2,000,000
/// internal adaptive steps per request; larger requests get 422 `work-limit`.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(untagged)]
#[schema(example = json!({"duration": 1.0}))]
pub enum StepRequest {
    /// Advance by simulated seconds.
    #[schema(title = "StepByDuration")]
    Duration(StepDuration),
    /// Advance by output intervals.
    #[schema(title = "StepByCount")]
    Steps(StepCount),
}

/// Advance by simulated seconds (rounded up to whole output intervals).
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StepDuration {
    /// Simulated seconds, > 0.
    #[schema(exclusive_minimum = 0.0, maximum = 1e9)]
    pub duration: f64,
}

/// Advance by a number of output intervals.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StepCount {
    /// Output intervals, >= 1.
    #[serde(deserialize_with = "super::integer::u64")]
    #[schema(minimum = 1, maximum = 1000000)]
    pub steps: u64,
}

impl StepRequest {
    /// The amount in the session layer's terms.
    pub fn amount(&self) -> crate::session::StepAmount {
        match *self {
            StepRequest::Duration(d) => crate::session::StepAmount::Duration(d.duration),
            StepRequest::Steps(s) => crate::session::StepAmount::Steps(s.steps),
        }
    }
}

/// Result of a step request.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StepResponse {
    /// State after the step.
    pub state: StateView,
    /// Output intervals advanced (each recorded as one sample).
    pub intervals: u64,
    /// Samples this step pushed out of the history ring buffer (oldest first); see
    /// `history_capacity`.
    pub evicted: u64,
    /// Warnings about this step (e.g. history evicted).
    pub warnings: Vec<String>,
    /// Integrator work of this request.
    pub work: WorkView,
}

/// Body of `POST /v1/sessions/{id}/run`.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"rate": 1.0}))]
pub struct RunRequest {
    /// Simulated seconds per wall-clock second (0.01 to 1000, default 1) or "max" (needs
    /// `until`).
    #[serde(default = "default_rate")]
    #[schema(schema_with = rate_schema)]
    pub rate: RateSpec,
    /// Stop at this simulated time, s (after the current time).
    #[serde(default)]
    #[schema(maximum = 1e12)]
    pub until: Option<f64>,
}

fn default_rate() -> RateSpec {
    RateSpec::Factor(1.0)
}

/// Trajectory output format.
#[derive(Debug, Clone, Copy, Default, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryFormat {
    /// JSON `{samples, evicted, events}`.
    #[default]
    Json,
    /// CSV with a header row.
    Csv,
    /// MCAP (zstd chunks) with the Foxglove endpoint's channels and schemas, log times =
    /// simulated time: opens in Foxglove.
    Mcap,
}

/// Query of `GET /v1/sessions/{id}/trajectory`.
#[derive(Debug, Clone, Copy, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryQuery {
    /// `json` (default), `csv` or `mcap`.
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

/// What a live change replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The controller.
    Controller,
    /// The reference.
    Reference,
}

/// A live change to a session.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EventView {
    /// Simulated time of the change, s: samples with t > this time ran under the new setting.
    pub t: f64,
    /// `controller` or `reference`.
    pub kind: EventKind,
    /// The new controller (kind = controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    /// The new reference (kind = reference; absent when it was removed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceSpec>,
    /// Warnings about the change (e.g. samples that had to be sorted).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl From<&Event> for EventView {
    fn from(e: &Event) -> Self {
        match e.kind {
            ChangeKind::Controller => Self {
                t: e.t,
                kind: EventKind::Controller,
                controller: e.echo.as_ref().map(ControllerSpec::from_echo),
                reference: None,
                warnings: e.notes.clone(),
            },
            ChangeKind::Reference => Self {
                t: e.t,
                kind: EventKind::Reference,
                controller: None,
                reference: e.echo.as_ref().and_then(ReferenceSpec::from_echo),
                warnings: e.notes.clone(),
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
    /// How busy the runners are, and whether new runs are admitted.
    pub runners: RunnersView,
}

/// The runners' load and run admission (README, "Live runs and streams").
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct RunnersView {
    /// Share of the cores the runners used over the last half second.
    pub load: f64,
    /// Share of the cores the whole server process used (runners, streams, requests).
    pub process_load: f64,
    /// Share of the machine's cores busy, every process counted (0 where not known).
    pub machine_load: f64,
    /// Share of their due frames the streams skipped.
    pub stream_dropped_share: f64,
    /// Above this share new runs are refused (503 `overloaded`).
    pub admission_load: f64,
    /// Running sessions.
    pub running: usize,
    /// Running sessions trailing real time by more than 0.25 simulated s.
    pub lagging: usize,
    /// False while new runs are refused.
    pub admitting: bool,
}
