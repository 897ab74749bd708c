//! The sweep spec: a base session (the body of `POST /v1/sessions`), axes that vary paths into
//! it, how the axes combine into runs, the duration and the metrics. Parsed into a
//! [`Plan`](crate::sweep::Plan) that builds any run from its index alone.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use utoipa::ToSchema;

use super::session::CreateSession;
use super::{ApiError, ProblemType};
use crate::plant::SplitMix64;
use crate::sweep::{Plan, RunSetup, SetupError};

/// Most runs in one sweep.
pub const MAX_RUNS: u64 = 10_000_000;
/// Most output intervals of one run.
pub const MAX_RUN_STEPS: u64 = 100_000_000;
/// Most axes.
pub const MAX_AXES: usize = 8;
/// Most values of one grid axis.
pub const MAX_AXIS_VALUES: u64 = 1_000_000;
/// Values of each grid axis applied and parsed on their own before a sweep starts (beyond,
/// an invalid value fails its own runs, `status = failed`).
pub const CHECKED: usize = 10_000;

/// Body of `POST /v1/sweeps` (and the file `gimbald sweep run` reads).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "name": "augmented PD basin map",
    "base": {
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "integrator": {"method": "rk4", "dt": 0.01},
        "controller": {"type": "augmented_pd", "k": 4, "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 0, "phi": 0}
    },
    "axes": [
        {"path": "initial.theta", "linspace": {"start": 0, "stop": std::f64::consts::TAU, "num": 16, "endpoint": false}},
        {"path": "initial.phi", "linspace": {"start": 0, "stop": std::f64::consts::TAU, "num": 16, "endpoint": false}}
    ],
    "combine": {"rule": "product"},
    "duration": 30
}))]
pub struct SweepSpec {
    /// Optional label, at most 200 characters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 200)]
    pub name: Option<String>,
    /// The session every run starts from, as `POST /v1/sessions` takes it.
    pub base: CreateSession,
    /// What varies: each axis sets one path of `base` (1 to 8 axes).
    #[schema(min_items = 1, max_items = 8)]
    pub axes: Vec<AxisSpec>,
    /// How the axes' values combine into runs (default: the full product).
    #[serde(default)]
    pub combine: CombineSpec,
    /// Simulated time of every run, s (at most 100,000,000 output intervals of the run's dt).
    #[schema(exclusive_minimum = 0.0, maximum = 1e9)]
    pub duration: f64,
    /// Seed of the random draws (`combine.rule = random`) and of the runs' own seeds when
    /// neither `base.seed` nor a `seed` axis gives them (default 0).
    #[serde(
        default,
        deserialize_with = "super::integer::opt_u64",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(minimum = 0, maximum = 9223372036854775807_u64)]
    pub seed: Option<u64>,
    /// Settling band, a fraction of the initial tracking error norm (default 0.02).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub settling_band: Option<f64>,
    /// A run at rest (speeds at most this, rad/s) within this distance (rad, per angle) of an
    /// equilibrium of the controller's potential converged to it (default 0.01).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub equilibrium_tolerance: Option<f64>,
}

/// One axis: a path into the base session and exactly one of the value sources.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Dotted path into `base`, with `[k]` for array items: `initial.theta`,
    /// `controller.kp[0]`, `inertia.jy`, `seed`. Missing objects on the way are created;
    /// array items must exist in `base`.
    #[schema(min_length = 1, max_length = 200)]
    pub path: String,
    /// Explicit values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_items = 1)]
    pub values: Option<Vec<f64>>,
    /// `num` evenly spaced values from `start` to `stop`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linspace: Option<Spacing>,
    /// `num` values from `start` to `stop` (both > 0) evenly spaced in their logarithm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub logspace: Option<Spacing>,
    /// Uniform on [low, high) (random combination only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniform: Option<Range>,
    /// Log-uniform on [low, high), 0 < low < high (random combination only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_uniform: Option<Range>,
    /// Normal with this mean and standard deviation (random combination only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<Normal>,
}

/// A grid between two values.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Spacing {
    /// First value.
    pub start: f64,
    /// Last value (excluded when `endpoint` is false).
    pub stop: f64,
    /// Number of values, 1 to 1,000,000.
    #[serde(deserialize_with = "super::integer::u64")]
    #[schema(minimum = 1, maximum = 1000000)]
    pub num: u64,
    /// Whether `stop` is one of the values (default true; false for a periodic angle grid).
    #[serde(default = "yes")]
    pub endpoint: bool,
}

fn yes() -> bool {
    true
}

/// An interval.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Lower end.
    pub low: f64,
    /// Upper end (> low).
    pub high: f64,
}

/// A normal distribution.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Normal {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (>= 0).
    pub std: f64,
}

/// How the axes combine.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CombineSpec {
    /// `product`: every combination of the grids (the first axis varies slowest); `zip`: the
    /// grids side by side (all of one length); `random`: `samples` runs, each axis drawn
    /// independently (a grid axis picks one of its values).
    pub rule: CombineRule,
    /// Runs of a random combination.
    #[serde(
        default,
        deserialize_with = "super::integer::opt_u64",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(minimum = 1, maximum = 10000000)]
    pub samples: Option<u64>,
}

/// The combination rule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CombineRule {
    /// Every combination.
    #[default]
    Product,
    /// Side by side.
    Zip,
    /// Independent random draws.
    Random,
}

/// One step of a path.
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

fn parse_path(path: &str) -> Result<Vec<Segment>, String> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!("path `{path}`: `{part}` is not a field name"));
        }
        out.push(Segment::Key(key.to_string()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .ok_or_else(|| format!("path `{path}`: unclosed `[`"))?;
            let k: usize = rest[1..close]
                .parse()
                .map_err(|_| format!("path `{path}`: `{}` is not an index", &rest[1..close]))?;
            out.push(Segment::Index(k));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!("path `{path}`: unexpected `{rest}`"));
            }
        }
    }
    Ok(out)
}

fn set_path(root: &mut Value, path: &[Segment], value: Value, name: &str) -> Result<(), String> {
    let mut at = root;
    for (k, seg) in path.iter().enumerate() {
        let last = k + 1 == path.len();
        at = match seg {
            Segment::Key(key) => {
                let Some(obj) = at.as_object_mut() else {
                    return Err(format!("path `{name}`: `{key}` is not inside an object"));
                };
                if last {
                    obj.insert(key.clone(), value);
                    return Ok(());
                }
                obj.entry(key.clone())
                    .or_insert_with(|| Value::Object(Default::default()))
            }
            Segment::Index(i) => {
                let Some(arr) = at.as_array_mut() else {
                    return Err(format!("path `{name}`: [{i}] is not inside an array"));
                };
                let n = arr.len();
                let Some(item) = arr.get_mut(*i) else {
                    return Err(format!(
                        "path `{name}`: index {i} is out of range (the array has {n} items)"
                    ));
                };
                if last {
                    *item = value;
                    return Ok(());
                }
                item
            }
        };
    }
    Ok(())
}

/// An axis' values.
#[derive(Debug, Clone)]
enum Source {
    Grid(Vec<f64>),
    Uniform(f64, f64),
    LogUniform(f64, f64),
    Normal(f64, f64),
}

#[derive(Debug, Clone)]
struct Axis {
    path: Vec<Segment>,
    name: String,
    source: Source,
    seed: bool,
}

fn finite(name: &str, what: &str, x: f64) -> Result<f64, String> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("axis `{name}`: {what} must be finite"))
    }
}

fn spacing(name: &str, s: &Spacing, log: bool) -> Result<Vec<f64>, String> {
    let (a, b) = (
        finite(name, "start", s.start)?,
        finite(name, "stop", s.stop)?,
    );
    if s.num == 0 || s.num > MAX_AXIS_VALUES {
        return Err(format!(
            "axis `{name}`: num must be in [1, {MAX_AXIS_VALUES}], got {}",
            s.num
        ));
    }
    if log && (a <= 0.0 || b <= 0.0) {
        return Err(format!("axis `{name}`: logspace needs start, stop > 0"));
    }
    let (la, lb) = if log { (a.ln(), b.ln()) } else { (a, b) };
    let n = s.num;
    let div = if s.endpoint {
        n.saturating_sub(1).max(1)
    } else {
        n
    } as f64;
    Ok((0..n)
        .map(|k| {
            if k == 0 {
                a
            } else if s.endpoint && k + 1 == n {
                b
            } else {
                let x = la + (lb - la) * (k as f64 / div);
                if log { x.exp() } else { x }
            }
        })
        .collect())
}

impl AxisSpec {
    /// The number of values of a grid axis (`None` for a distribution), without building it.
    fn len(&self) -> Option<u64> {
        if let Some(v) = &self.values {
            return Some(v.len() as u64);
        }
        self.linspace.or(self.logspace).map(|s| s.num)
    }

    fn parse(&self) -> Result<Axis, String> {
        let name = &self.path;
        let path = parse_path(name)?;
        let mut sources = Vec::new();
        if let Some(v) = &self.values {
            if v.is_empty() {
                return Err(format!("axis `{name}`: values is empty"));
            }
            if v.len() as u64 > MAX_AXIS_VALUES {
                return Err(format!("axis `{name}`: more than {MAX_AXIS_VALUES} values"));
            }
            for &x in v {
                finite(name, "every value", x)?;
            }
            sources.push(Source::Grid(v.clone()));
        }
        if let Some(s) = &self.linspace {
            sources.push(Source::Grid(spacing(name, s, false)?));
        }
        if let Some(s) = &self.logspace {
            sources.push(Source::Grid(spacing(name, s, true)?));
        }
        for (r, log) in [(&self.uniform, false), (&self.log_uniform, true)] {
            if let Some(r) = r {
                let (lo, hi) = (finite(name, "low", r.low)?, finite(name, "high", r.high)?);
                if lo >= hi {
                    return Err(format!("axis `{name}`: low must be below high"));
                }
                if log {
                    if lo <= 0.0 {
                        return Err(format!("axis `{name}`: log_uniform needs low > 0"));
                    }
                    sources.push(Source::LogUniform(lo, hi));
                } else {
                    sources.push(Source::Uniform(lo, hi));
                }
            }
        }
        if let Some(n) = &self.normal {
            let (m, s) = (finite(name, "mean", n.mean)?, finite(name, "std", n.std)?);
            if s < 0.0 {
                return Err(format!("axis `{name}`: std must be >= 0"));
            }
            sources.push(Source::Normal(m, s));
        }
        if sources.len() != 1 {
            return Err(format!(
                "axis `{name}`: give exactly one of values, linspace, logspace, uniform, \
                 log_uniform, normal (got {})",
                sources.len()
            ));
        }
        let source = sources.pop().expect("one source");
        let seed = path == [Segment::Key("seed".into())];
        if seed {
            let Source::Grid(v) = &source else {
                return Err(format!(
                    "axis `{name}`: seeds are a grid (values or linspace); a random sweep \
                     without a seed axis gives every run its own seed"
                ));
            };
            if let Some(x) = v
                .iter()
                .find(|x| **x < 0.0 || x.fract() != 0.0 || **x > 9.0e15)
            {
                return Err(format!(
                    "axis `{name}`: seeds are whole numbers in [0, 9e15], got {x}"
                ));
            }
        }
        Ok(Axis {
            path,
            name: name.clone(),
            source,
            seed,
        })
    }
}

/// A uniform draw in [0, 1) for (seed, run, axis, k): counter-based, so a run's draws do not
/// depend on which runs are computed before it.
fn unit(seed: u64, run: u64, axis: usize, k: u64) -> f64 {
    let mut g = SplitMix64::new(
        seed ^ run.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ ((axis as u64) << 48).wrapping_add(k.wrapping_mul(0xD1B5_4A32_D192_ED03)),
    );
    g.next_u64();
    (g.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

struct Expansion {
    axes: Vec<Axis>,
    rule: CombineRule,
    seed: u64,
    base_seed: Option<u64>,
    duration: f64,
    max_run_steps: u64,
}

impl Expansion {
    /// The axis values of run `i`.
    fn values(&self, i: u64) -> Vec<f64> {
        match self.rule {
            CombineRule::Product => {
                let mut rest = i;
                let mut out = vec![0.0; self.axes.len()];
                for (k, a) in self.axes.iter().enumerate().rev() {
                    let Source::Grid(v) = &a.source else {
                        unreachable!("checked")
                    };
                    let n = v.len() as u64;
                    out[k] = v[(rest % n) as usize];
                    rest /= n;
                }
                out
            }
            CombineRule::Zip => self
                .axes
                .iter()
                .map(|a| match &a.source {
                    Source::Grid(v) => v[i as usize],
                    _ => unreachable!("checked"),
                })
                .collect(),
            CombineRule::Random => self
                .axes
                .iter()
                .enumerate()
                .map(|(k, a)| {
                    let u = unit(self.seed, i, k, 0);
                    match &a.source {
                        Source::Grid(v) => v[((u * v.len() as f64) as usize).min(v.len() - 1)],
                        Source::Uniform(lo, hi) => lo + u * (hi - lo),
                        Source::LogUniform(lo, hi) => (lo.ln() + u * (hi.ln() - lo.ln())).exp(),
                        Source::Normal(m, s) => {
                            // Box-Muller from two independent draws; 1 - u keeps the log finite.
                            let u2 = unit(self.seed, i, k, 1);
                            m + s
                                * (-2.0 * (1.0 - u).ln()).sqrt()
                                * (std::f64::consts::TAU * u2).cos()
                        }
                    }
                })
                .collect(),
        }
    }
}

fn invalid(detail: String) -> ApiError {
    ApiError::new(ProblemType::InvalidParameters, detail)
}

impl SweepSpec {
    /// The spec's identity: hex SHA-256 of its normalized JSON.
    pub fn sha256(&self) -> String {
        let bytes = serde_json::to_vec(self).expect("a spec serializes");
        Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Validate into a plan with the command line's limits.
    pub fn plan(&self) -> Result<Plan, ApiError> {
        self.plan_within(MAX_RUNS, MAX_RUN_STEPS)
    }

    /// Validate into a plan of at most `max_runs` runs of at most `max_run_steps` output
    /// intervals each; every error is found before anything runs.
    pub fn plan_within(&self, max_runs: u64, max_run_steps: u64) -> Result<Plan, ApiError> {
        if let Some(n) = &self.name
            && n.chars().count() > 200
        {
            return Err(invalid("name: at most 200 characters".into()));
        }
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 1e9) {
            return Err(invalid(format!(
                "duration must be in (0, 1e9] s, got {}",
                self.duration
            )));
        }
        let band = self.settling_band.unwrap_or(0.02);
        if !(band > 0.0 && band <= 1.0) {
            return Err(invalid(format!(
                "settling_band must be in (0, 1], got {band}"
            )));
        }
        let tol = self.equilibrium_tolerance.unwrap_or(0.01);
        if !(tol > 0.0 && tol <= 1.0) {
            return Err(invalid(format!(
                "equilibrium_tolerance must be in (0, 1], got {tol}"
            )));
        }
        if self.axes.is_empty() || self.axes.len() > MAX_AXES {
            return Err(invalid(format!(
                "axes: give 1 to {MAX_AXES} axes, got {}",
                self.axes.len()
            )));
        }
        // The run count from the axes' lengths, before any grid is built.
        let rule = self.combine.rule;
        let mut lens = Vec::new();
        for a in &self.axes {
            if a.len() == Some(0) {
                return Err(invalid(format!("axis `{}`: its grid is empty", a.path)));
            }
            lens.push(a.len());
        }
        let runs = match rule {
            CombineRule::Product | CombineRule::Zip => {
                if self.combine.samples.is_some() {
                    return Err(invalid("combine.samples goes with the random rule".into()));
                }
                let mut grid = Vec::new();
                for (a, n) in self.axes.iter().zip(&lens) {
                    grid.push(n.ok_or_else(|| {
                        invalid(format!(
                            "axis `{}` is a distribution: use combine.rule = random",
                            a.path
                        ))
                    })?);
                }
                if rule == CombineRule::Zip {
                    if grid.iter().any(|&n| n != grid[0]) {
                        return Err(invalid(format!(
                            "zip needs axes of one length, got {grid:?}"
                        )));
                    }
                    grid[0]
                } else {
                    grid.iter()
                        .try_fold(1u64, |acc, &n| acc.checked_mul(n))
                        .filter(|&n| n <= max_runs)
                        .ok_or_else(|| {
                            invalid(format!(
                                "the product of the axes ({}) is more than {max_runs} runs",
                                grid.iter()
                                    .map(|n| n.to_string())
                                    .collect::<Vec<_>>()
                                    .join(" x ")
                            ))
                        })?
                }
            }
            CombineRule::Random => self
                .combine
                .samples
                .ok_or_else(|| invalid("combine.rule = random needs combine.samples".into()))?,
        };
        if runs == 0 || runs > max_runs {
            return Err(invalid(format!(
                "this sweep has {runs} runs; at most {max_runs} here{}",
                if max_runs < MAX_RUNS {
                    " (the command line, `gimbald sweep run --shard`, takes more)"
                } else {
                    ""
                }
            )));
        }
        let axes = self
            .axes
            .iter()
            .map(AxisSpec::parse)
            .collect::<Result<Vec<_>, _>>()
            .map_err(invalid)?;
        for (k, a) in axes.iter().enumerate() {
            if axes[..k].iter().any(|b| b.name == a.name) {
                return Err(invalid(format!("axis `{}` appears twice", a.name)));
            }
        }
        // The longest run fits the per-run work limit: at the smallest dt any run can have.
        let base_dt = self
            .base
            .integrator
            .parse()
            .map_err(|e| invalid(e.detail().to_string()))?
            .dt();
        let min_dt = axes
            .iter()
            .filter(|a| a.path == [Segment::Key("integrator".into()), Segment::Key("dt".into())])
            .map(|a| match &a.source {
                Source::Grid(v) => v.iter().copied().fold(f64::INFINITY, f64::min),
                Source::Uniform(lo, _) | Source::LogUniform(lo, _) => *lo,
                Source::Normal(..) => crate::sim::MIN_DT,
            })
            .fold(base_dt, f64::min)
            .max(crate::sim::MIN_DT);
        let steps_per_run = (self.duration / min_dt - 1e-9).ceil().max(1.0);
        if steps_per_run > max_run_steps as f64 {
            return Err(invalid(format!(
                "duration / dt = {steps_per_run:.3e} output intervals per run (at the smallest \
                 dt, {min_dt:e} s), more than {max_run_steps} here"
            )));
        }
        let base = Arc::new(serde_json::to_value(&self.base).expect("a session body serializes"));
        let expansion = Arc::new(Expansion {
            axes,
            rule,
            seed: self.seed.unwrap_or(0),
            base_seed: self.base.seed,
            duration: self.duration,
            max_run_steps,
        });
        let build = {
            let (expansion, base) = (expansion.clone(), base.clone());
            move |i: u64| -> Result<RunSetup, SetupError> {
                build_run(&base, &expansion, i, expansion.values(i))
            }
        };
        // Grid values one by one (the others at their first; the first CHECKED of each axis),
        // so that an unknown path or an invalid value is refused now, not found in run 7,000.
        let first = expansion.values(0);
        build(0).map_err(|e| invalid(e.message))?;
        for (k, a) in expansion.axes.iter().enumerate() {
            if let Source::Grid(v) = &a.source {
                for &x in v.iter().take(CHECKED) {
                    let mut vals = first.clone();
                    vals[k] = x;
                    build_run(&base, &expansion, 0, vals).map_err(|e| invalid(e.message))?;
                }
            }
        }
        let names = expansion.axes.iter().map(|a| a.name.clone()).collect();
        Ok(Plan::new(
            runs,
            self.duration,
            band,
            tol,
            names,
            self.sha256(),
            steps_per_run,
            Arc::new(build),
        ))
    }
}

/// Where a sweep stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SweepStatus {
    /// Waiting for a slot of the heavy-work gate.
    Queued,
    /// Computing.
    Running,
    /// Every run computed (each run's own `status` says how it ended).
    Succeeded,
    /// Stopped by an error of the service (the runs done are kept).
    Failed,
    /// Cancelled (the runs done are kept).
    Cancelled,
}

/// Statistics of one metric over the runs that have it.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct MetricStatistics {
    /// Runs with a finite value.
    pub count: u64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// How many runs reached one equilibrium.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EquilibriumCount {
    /// Index in the run's equilibria analysis (`/v1/analysis/equilibria`).
    pub index: i32,
    /// `stable`, `saddle`, `unstable` or `degenerate`.
    pub kind: &'static str,
    /// Runs that converged to it.
    pub runs: u64,
}

/// A sweep, as `GET /v1/sweeps/{id}` shows it.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(example = json!({"id": "0b6f2c1e-0000-4000-8000-000000000000", "name": "basin map",
    "status": "running", "axes": ["initial.theta", "initial.phi"], "runs": 256, "runs_done": 128, "progress": 0.5, "elapsed_seconds": 1.2,
    "eta_seconds": 1.2, "spec_sha256": "4f0c...", "statuses": {"ok": 128},
    "equilibria": [{"index": 0, "kind": "stable", "runs": 120}], "statistics": {},
    "results": "/v1/sweeps/0b6f2c1e-0000-4000-8000-000000000000/results"}))]
pub struct SweepView {
    /// Sweep id (UUID).
    pub id: String,
    /// The spec's label.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Where it stands.
    pub status: SweepStatus,
    /// The axes' paths, in the spec's order (the axis columns of the results).
    pub axes: Vec<String>,
    /// Runs in the sweep.
    pub runs: u64,
    /// Runs computed.
    pub runs_done: u64,
    /// runs_done / runs.
    pub progress: f64,
    /// Wall time since it was accepted (until it ended), s.
    pub elapsed_seconds: f64,
    /// Estimated wall time left, s (while running, once runs are done).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_seconds: Option<f64>,
    /// Identity of the spec (hex SHA-256 of its normalized JSON; the Parquet metadata's too).
    pub spec_sha256: String,
    /// Runs done by their `status` (ok, diverged, work_limit, failed).
    pub statuses: std::collections::BTreeMap<String, u64>,
    /// Runs by the equilibrium they converged to.
    pub equilibria: Vec<EquilibriumCount>,
    /// Per-metric statistics over the runs done.
    pub statistics: std::collections::BTreeMap<String, MetricStatistics>,
    /// Where the results are (`?format=parquet|csv`).
    pub results: String,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Query of `GET /v1/sweeps/{id}/results`.
#[derive(Debug, Clone, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ResultsQuery {
    /// `parquet` (default) or `csv`.
    #[serde(default)]
    pub format: Option<ResultsFormat>,
}

/// A results format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ResultsFormat {
    /// Apache Parquet.
    Parquet,
    /// Comma-separated values with a header row.
    Csv,
}

/// Query of `GET /v1/sweeps/{id}/map.png`.
#[derive(Debug, Clone, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct MapQuery {
    /// The axis across (an axis path of the sweep; default its first axis).
    #[serde(default)]
    pub x: Option<String>,
    /// The axis up (default its second axis).
    #[serde(default)]
    pub y: Option<String>,
    /// `equilibrium` (the basin map, default) or a metric column (`settling_time`, ...).
    #[serde(default)]
    pub metric: Option<String>,
}

fn build_run(
    base: &Value,
    expansion: &Expansion,
    i: u64,
    values: Vec<f64>,
) -> Result<RunSetup, SetupError> {
    let seed_axis = expansion
        .axes
        .iter()
        .zip(&values)
        .find(|(a, _)| a.seed)
        .map(|(_, x)| *x as u64);
    let seed = seed_axis.or(expansion.base_seed).unwrap_or_else(|| {
        SplitMix64::new(expansion.seed ^ i.wrapping_mul(0xA076_1D64_78BD_642F)).next_u64() >> 11
    });
    let fail = |message: String| SetupError {
        axes: values.clone(),
        seed,
        message,
    };
    let mut v = base.clone();
    for (a, &x) in expansion.axes.iter().zip(&values) {
        let value = if a.seed {
            Value::from(x as u64)
        } else {
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| fail(format!("axis `{}`: value {x} is not finite", a.name)))?
        };
        set_path(&mut v, &a.path, value, &a.name).map_err(fail)?;
    }
    v["seed"] = Value::from(seed);
    let body: CreateSession = serde_json::from_value(v).map_err(|e| fail(format!("base: {e}")))?;
    let config = body.parse().map_err(|e| fail(e.detail().to_string()))?;
    let steps = (expansion.duration / config.method.dt() - 1e-9).ceil();
    if steps > expansion.max_run_steps as f64 {
        return Err(fail(format!(
            "{steps:.3e} output intervals, more than {} per run",
            expansion.max_run_steps
        )));
    }
    Ok(RunSetup {
        config,
        axes: values,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(axes: Value, combine: Value) -> SweepSpec {
        serde_json::from_value(serde_json::json!({
            "base": {
                "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                "integrator": {"method": "rk4", "dt": 0.01},
                "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
                "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5}
            },
            "axes": axes,
            "combine": combine,
            "duration": 1.0
        }))
        .unwrap()
    }

    #[test]
    fn product_runs_the_last_axis_fastest_and_sets_the_paths() {
        let s = spec(
            serde_json::json!([
                {"path": "controller.kp[0]", "values": [1, 2, 3]},
                {"path": "initial.theta", "linspace": {"start": 0, "stop": 1, "num": 2}}
            ]),
            serde_json::json!({"rule": "product"}),
        );
        let plan = s.plan().unwrap();
        assert_eq!(plan.runs, 6);
        let r = plan.setup(3).unwrap();
        assert_eq!(r.axes, vec![2.0, 1.0]);
        assert_eq!(r.config.initial.theta, 1.0);
        assert_eq!(r.config.echo.controller["kp"][0], 2.0);
    }

    #[test]
    fn bad_specs_are_refused_before_anything_runs() {
        let cases = [
            (
                serde_json::json!([{"path": "initial.thta", "values": [1]}]),
                "unknown field",
            ),
            (
                serde_json::json!([{"path": "controller.kp[5]", "values": [1]}]),
                "out of range",
            ),
            (
                serde_json::json!([{"path": "initial.theta", "values": []}]),
                "empty",
            ),
            (
                serde_json::json!([{"path": "inertia.jy", "values": [1, -1]}]),
                "jy",
            ),
            (
                serde_json::json!([
                    {"path": "initial.theta", "linspace": {"start": 0, "stop": 1, "num": 1000000}},
                    {"path": "initial.phi", "linspace": {"start": 0, "stop": 1, "num": 1000000}}
                ]),
                "more than",
            ),
            (
                serde_json::json!([{"path": "initial.theta", "uniform": {"low": 0, "high": 1}}]),
                "random",
            ),
        ];
        for (axes, needle) in cases {
            let e = spec(axes.clone(), serde_json::json!({"rule": "product"}))
                .plan()
                .unwrap_err();
            assert!(e.detail().contains(needle), "{axes}: {}", e.detail());
        }
        let mut s = spec(
            serde_json::json!([{"path": "initial.theta", "values": [1]}]),
            serde_json::json!({"rule": "product"}),
        );
        s.duration = -1.0;
        assert!(s.plan().unwrap_err().detail().contains("duration"));
    }

    #[test]
    fn random_draws_depend_on_the_run_alone_and_follow_their_distribution() {
        let s = spec(
            serde_json::json!([
                {"path": "initial.theta", "uniform": {"low": -1, "high": 1}},
                {"path": "initial.phi", "normal": {"mean": 0.5, "std": 0.1}}
            ]),
            serde_json::json!({"rule": "random", "samples": 20000}),
        );
        let plan = s.plan().unwrap();
        let a: Vec<Vec<f64>> = (0..20000).map(|i| plan.setup(i).unwrap().axes).collect();
        // The same run twice, and in another order, gives the same values.
        assert_eq!(plan.setup(12345).unwrap().axes, a[12345]);
        let n = a.len() as f64;
        let mean_u = a.iter().map(|v| v[0]).sum::<f64>() / n;
        let mean_n = a.iter().map(|v| v[1]).sum::<f64>() / n;
        let var_n = a.iter().map(|v| (v[1] - mean_n).powi(2)).sum::<f64>() / n;
        // Standard errors: uniform on [-1, 1) has sd 1/sqrt(3); 5 sigma bounds.
        assert!(
            mean_u.abs() < 5.0 * (1.0 / 3f64.sqrt()) / n.sqrt(),
            "{mean_u}"
        );
        assert!((mean_n - 0.5).abs() < 5.0 * 0.1 / n.sqrt(), "{mean_n}");
        // var of the sample variance of a normal: 2 sigma^4 / n.
        assert!(
            (var_n - 0.01).abs() < 5.0 * (2.0f64).sqrt() * 0.01 / n.sqrt(),
            "{var_n}"
        );
        // Runs get distinct seeds of their own.
        assert_ne!(
            plan.setup(0).unwrap().config.seed,
            plan.setup(1).unwrap().config.seed
        );
    }

    #[test]
    fn shards_without_runs_merge_too() {
        use crate::sweep::table::{ShardInfo, batch, merge, parquet_bytes, schema};
        let plan = spec(
            serde_json::json!([{"path": "initial.theta", "values": [0.5, 1.5]}]),
            serde_json::json!({"rule": "product"}),
        )
        .plan()
        .unwrap();
        let mut cache = crate::sweep::exec::Cache::default();
        // 2 runs over 4 shards: shards 0 and 2 hold none.
        let parts: Vec<(String, Vec<u8>)> = (0..4)
            .map(|k| {
                let rows: Vec<_> = plan
                    .shard(k, 4)
                    .map(|i| crate::sweep::run_one(&plan, i, &mut cache))
                    .collect();
                let info = ShardInfo {
                    spec_sha256: plan.spec_sha256.clone(),
                    index: k,
                    count: 4,
                    runs: plan.runs,
                };
                let b = batch(&plan, &rows).unwrap();
                (
                    format!("part-{k}"),
                    parquet_bytes(schema(&plan), &[b], &info).unwrap(),
                )
            })
            .collect();
        assert_eq!(plan.shard(0, 4).count(), 0);
        let (info, _, batches) = merge(parts.clone()).unwrap();
        assert_eq!((info.index, info.count), (0, 1));
        assert_eq!(batches.iter().map(|b| b.num_rows()).sum::<usize>(), 2);
        // A shard count from a stray file's metadata is not an allocation.
        let mut few = parts;
        few.truncate(3);
        let e = merge(few).unwrap_err();
        assert!(e.contains("1 of 4 shards missing: 3"), "{e}");
    }

    #[test]
    fn a_run_whose_setup_fails_keeps_its_axis_values_and_seed() {
        let plan = spec(
            serde_json::json!([{"path": "inertia.jy", "values": [4.0, 3.0]}]),
            serde_json::json!({"rule": "product"}),
        )
        .plan()
        .unwrap();
        assert!(plan.setup(1).is_ok());
        // A random sweep whose draws can be invalid (negative inertia) fails those runs only.
        let plan = spec(
            serde_json::json!([{"path": "inertia.jy", "uniform": {"low": -1.0, "high": 1.0}}]),
            serde_json::json!({"rule": "random", "samples": 50}),
        )
        .plan();
        // Run 0 is checked: if its draw is invalid the spec is refused, else later ones fail alone.
        if let Ok(plan) = plan {
            let mut cache = crate::sweep::exec::Cache::default();
            let bad = (0..50)
                .map(|i| crate::sweep::run_one(&plan, i, &mut cache))
                .find(|r| r.status == crate::sweep::Status::Failed)
                .expect("some draws are negative");
            assert!(bad.axes[0] <= 0.0, "{bad:?}");
            assert_ne!(bad.seed, 0);
            assert!(bad.message.unwrap().contains("jy"));
        }
    }

    #[test]
    fn a_dt_axis_counts_in_the_work_per_run() {
        let mut s = spec(
            serde_json::json!([{"path": "integrator.dt", "values": [0.01, 1e-8]}]),
            serde_json::json!({"rule": "product"}),
        );
        s.duration = 100.0;
        let e = s.plan().unwrap_err();
        assert!(
            e.detail().contains("output intervals per run"),
            "{}",
            e.detail()
        );
        s.duration = 1.0;
        let plan = s.plan().unwrap();
        assert_eq!(plan.steps_per_run, 1e8);
        assert_eq!(plan.total_steps(), 2e8);
    }

    #[test]
    fn grids_are_exact_at_their_ends() {
        let v = spacing(
            "x",
            &Spacing {
                start: 1e-3,
                stop: 10.0,
                num: 5,
                endpoint: true,
            },
            true,
        )
        .unwrap();
        assert_eq!(v[0], 1e-3);
        assert_eq!(v[4], 10.0);
        assert!((v[1] - 1e-2).abs() < 1e-15);
        let p = spacing(
            "x",
            &Spacing {
                start: 0.0,
                stop: std::f64::consts::TAU,
                num: 4,
                endpoint: false,
            },
            false,
        )
        .unwrap();
        assert_eq!(
            p,
            vec![
                0.0,
                std::f64::consts::FRAC_PI_2,
                std::f64::consts::PI,
                4.71238898038469
            ]
        );
    }
}
