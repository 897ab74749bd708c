//! The channels a session has in Foxglove, their schemas and their messages. The live endpoint
//! and MCAP recordings share them, so a recording opens with the same layout as a live session.
//!
//! Frames (README, "Watching in Foxglove"): `world` is the base, z up along the outer axis; `outer_gimbal`
//! turns by theta about world z; `inner_gimbal` turns by phi about the outer gimbal's y axis,
//! with the sign that lifts the line of sight (a rotation by -phi about y, so +x of the inner
//! gimbal is LOS(theta, phi) = (cos phi cos theta, cos phi sin theta, sin phi)); `payload` is
//! fixed to the inner gimbal, its +x the line of sight.

use std::sync::LazyLock;

use serde::Serialize;
use serde_json::{Value, json};

use crate::http::wire::state::SampleView;
use crate::session::{ChangeKind, Event};

/// One of a session's channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// The state, as a trajectory sample (schema `gimbald.Sample`).
    State,
    /// The gimbal's frames (`foxglove.FrameTransforms`).
    Tf,
    /// The rings, the line of sight and the target direction (`foxglove.SceneUpdate`).
    Scene,
    /// Controller and reference changes (`gimbald.Event`).
    Events,
}

impl Topic {
    /// Every topic, in advertising order.
    pub const ALL: [Topic; 4] = [Topic::State, Topic::Tf, Topic::Scene, Topic::Events];

    /// The last part of the topic name.
    pub fn suffix(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Tf => "tf",
            Topic::Scene => "scene",
            Topic::Events => "events",
        }
    }

    /// The topic name of session `id`.
    pub fn name(self, id: &uuid::Uuid) -> String {
        format!("/sessions/{id}/{}", self.suffix())
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::State => "gimbald.Sample",
            Topic::Tf => "foxglove.FrameTransforms",
            Topic::Scene => "foxglove.SceneUpdate",
            Topic::Events => "gimbald.Event",
        }
    }

    /// The JSON Schema text (schema encoding `jsonschema`).
    pub fn schema(self) -> &'static str {
        match self {
            Topic::State => &STATE_SCHEMA,
            Topic::Tf => &FRAME_TRANSFORMS_SCHEMA,
            Topic::Scene => &SCENE_UPDATE_SCHEMA,
            Topic::Events => &EVENT_SCHEMA,
        }
    }
}

/// Message encoding of every channel.
pub const ENCODING: &str = "json";
/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";

// Foxglove's well-known types, described here in JSON Schema with Foxglove's names and fields
// (Foxglove recognises a channel by its schema name; the CI's Foxglove test checks these
// messages against the official `@foxglove/schemas` definitions).
static FRAME_TRANSFORMS_SCHEMA: LazyLock<String> = LazyLock::new(|| {
    let mut defs = common_defs();
    defs.insert(
        "FrameTransform".into(),
        object(
            "foxglove.FrameTransform",
            json!({
                "timestamp": {"$ref": "#/$defs/Time"},
                "parent_frame_id": {"type": "string"},
                "child_frame_id": {"type": "string"},
                "translation": {"$ref": "#/$defs/Vector3"},
                "rotation": {"$ref": "#/$defs/Quaternion"},
            }),
        ),
    );
    let mut s = object(
        "foxglove.FrameTransforms",
        json!({"transforms": {"type": "array", "items": {"$ref": "#/$defs/FrameTransform"}}}),
    );
    s["$defs"] = Value::Object(defs);
    s.to_string()
});

static SCENE_UPDATE_SCHEMA: LazyLock<String> = LazyLock::new(|| {
    let mut defs = common_defs();
    let pose = json!({"$ref": "#/$defs/Pose"});
    let color = json!({"$ref": "#/$defs/Color"});
    let list = |d: &str| json!({"type": "array", "items": {"$ref": format!("#/$defs/{d}")}});
    let numbers = |names: &[&str]| {
        Value::Object(
            names
                .iter()
                .map(|n| (n.to_string(), json!({"type": "number"})))
                .collect(),
        )
    };
    let with = |mut base: Value, extra: Value| {
        if let (Some(b), Value::Object(e)) = (base.as_object_mut(), extra) {
            b.extend(e);
        }
        base
    };
    let shapes = [
        (
            "ArrowPrimitive",
            with(
                json!({"pose": pose, "color": color}),
                numbers(&[
                    "shaft_length",
                    "shaft_diameter",
                    "head_length",
                    "head_diameter",
                ]),
            ),
        ),
        (
            "CubePrimitive",
            json!({"pose": pose, "size": {"$ref": "#/$defs/Vector3"}, "color": color}),
        ),
        (
            "SpherePrimitive",
            json!({"pose": pose, "size": {"$ref": "#/$defs/Vector3"}, "color": color}),
        ),
        (
            "CylinderPrimitive",
            with(
                json!({"pose": pose, "size": {"$ref": "#/$defs/Vector3"}, "color": color}),
                numbers(&["bottom_scale", "top_scale"]),
            ),
        ),
        (
            "LinePrimitive",
            json!({
                "type": {"type": "integer", "enum": [0, 1, 2], "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
                "pose": pose, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
                "points": list("Vector3"), "color": color, "colors": list("Color"),
                "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}},
            }),
        ),
        (
            "TriangleListPrimitive",
            json!({
                "pose": pose, "points": list("Vector3"), "color": color, "colors": list("Color"),
                "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}},
            }),
        ),
        (
            "TextPrimitive",
            json!({
                "pose": pose, "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
                "scale_invariant": {"type": "boolean"}, "color": color, "text": {"type": "string"},
            }),
        ),
        (
            "ModelPrimitive",
            json!({
                "pose": pose, "scale": {"$ref": "#/$defs/Vector3"}, "color": color,
                "override_color": {"type": "boolean"}, "url": {"type": "string"},
                "media_type": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"},
            }),
        ),
    ];
    for (name, props) in shapes {
        defs.insert(name.into(), object(&format!("foxglove.{name}"), props));
    }
    defs.insert(
        "KeyValuePair".into(),
        object(
            "foxglove.KeyValuePair",
            json!({"key": {"type": "string"}, "value": {"type": "string"}}),
        ),
    );
    defs.insert(
        "SceneEntityDeletion".into(),
        object(
            "foxglove.SceneEntityDeletion",
            json!({
                "timestamp": {"$ref": "#/$defs/Time"},
                "type": {"type": "integer", "enum": [0, 1], "description": "0 MATCHING_ID, 1 ALL"},
                "id": {"type": "string"},
            }),
        ),
    );
    defs.insert(
        "SceneEntity".into(),
        object(
            "foxglove.SceneEntity",
            json!({
                "timestamp": {"$ref": "#/$defs/Time"},
                "frame_id": {"type": "string"},
                "id": {"type": "string"},
                "lifetime": {"$ref": "#/$defs/Duration"},
                "frame_locked": {"type": "boolean"},
                "metadata": list("KeyValuePair"),
                "arrows": list("ArrowPrimitive"),
                "cubes": list("CubePrimitive"),
                "spheres": list("SpherePrimitive"),
                "cylinders": list("CylinderPrimitive"),
                "lines": list("LinePrimitive"),
                "triangles": list("TriangleListPrimitive"),
                "texts": list("TextPrimitive"),
                "models": list("ModelPrimitive"),
            }),
        ),
    );
    let mut s = object(
        "foxglove.SceneUpdate",
        json!({"deletions": list("SceneEntityDeletion"), "entities": list("SceneEntity")}),
    );
    s["$defs"] = Value::Object(defs);
    s.to_string()
});

/// An object schema titled `title` whose every property is required.
fn object(title: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    json!({"title": title, "type": "object", "properties": properties, "required": required})
}

/// The small types every Foxglove schema here uses.
fn common_defs() -> serde_json::Map<String, Value> {
    let xyz = |t: &str, names: &[&str]| {
        object(
            t,
            Value::Object(
                names
                    .iter()
                    .map(|n| (n.to_string(), json!({"type": "number"})))
                    .collect(),
            ),
        )
    };
    let mut d = serde_json::Map::new();
    d.insert(
        "Time".into(),
        object(
            "time",
            json!({"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}),
        ),
    );
    d.insert(
        "Duration".into(),
        object(
            "duration",
            json!({"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}),
        ),
    );
    d.insert("Vector3".into(), xyz("foxglove.Vector3", &["x", "y", "z"]));
    d.insert(
        "Quaternion".into(),
        xyz("foxglove.Quaternion", &["x", "y", "z", "w"]),
    );
    d.insert("Color".into(), xyz("foxglove.Color", &["r", "g", "b", "a"]));
    d.insert(
        "Pose".into(),
        object(
            "foxglove.Pose",
            json!({"position": {"$ref": "#/$defs/Vector3"}, "orientation": {"$ref": "#/$defs/Quaternion"}}),
        ),
    );
    d
}

static STATE_SCHEMA: LazyLock<String> = LazyLock::new(|| {
    let (own, named) = components::<SampleView>();
    schema_from_components("gimbald.Sample", &own, &named).to_string()
});

static EVENT_SCHEMA: LazyLock<String> = LazyLock::new(|| {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "gimbald.Event",
        "description": "A live change of a session's controller or reference, at simulated time t",
        "type": "object",
        "required": ["t", "kind", "value", "notes"],
        "properties": {
            "t": {"type": "number", "description": "Simulated time of the change, s"},
            "kind": {"type": "string", "enum": ["controller", "reference"]},
            "value": {"description": "The new controller or reference as it was given (null: the reference was removed)"},
            "notes": {"type": "array", "items": {"type": "string"}, "description": "Warnings found in the change"}
        }
    })
    .to_string()
});

/// The schema of `T` as the OpenAPI document has it, and the named schemas it refers to.
pub fn components<T: utoipa::ToSchema>() -> (Value, serde_json::Map<String, Value>) {
    let mut deps = Vec::new();
    T::schemas(&mut deps);
    let own = serde_json::to_value(T::schema()).unwrap_or_default();
    let named = deps
        .into_iter()
        .map(|(n, s)| (n, serde_json::to_value(s).unwrap_or_default()))
        .collect();
    (own, named)
}

/// A self-contained JSON Schema for `root`, a schema fragment whose `$ref`s point to the
/// OpenAPI document's components (OpenAPI 3.1 schemas are JSON Schema 2020-12), found in
/// `named`: every one it reaches is copied into `$defs` and the references rewritten to them.
pub fn schema_from_components(
    title: &str,
    root: &Value,
    named: &serde_json::Map<String, Value>,
) -> Value {
    fn rewrite(v: &mut Value, wanted: &mut Vec<String>) {
        match v {
            Value::Object(o) => {
                if let Some(Value::String(r)) = o.get_mut("$ref")
                    && let Some(name) = r.strip_prefix("#/components/schemas/")
                {
                    let name = name.to_string();
                    *r = format!("#/$defs/{name}");
                    wanted.push(name);
                }
                o.values_mut().for_each(|x| rewrite(x, wanted));
            }
            Value::Array(a) => a.iter_mut().for_each(|x| rewrite(x, wanted)),
            _ => {}
        }
    }
    let mut out = root.clone();
    let mut wanted = Vec::new();
    rewrite(&mut out, &mut wanted);
    let mut defs = serde_json::Map::new();
    while let Some(name) = wanted.pop() {
        if defs.contains_key(&name) {
            continue;
        }
        let mut s = named.get(&name).cloned().unwrap_or(json!({}));
        rewrite(&mut s, &mut wanted);
        defs.insert(name, s);
    }
    let Value::Object(mut o) = out else {
        return out;
    };
    o.insert(
        "$schema".into(),
        json!("https://json-schema.org/draft/2020-12/schema"),
    );
    o.insert("title".into(), json!(title));
    o.insert("$defs".into(), Value::Object(defs));
    Value::Object(o)
}

/// Simulated time `t` (s, >= 0) in nanoseconds: the stamp of every message.
pub fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

#[derive(Serialize)]
struct Time {
    sec: u64,
    nsec: u64,
}

impl Time {
    fn of(t: f64) -> Self {
        let ns = nanos(t);
        Self {
            sec: ns / 1_000_000_000,
            nsec: ns % 1_000_000_000,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

const IDENTITY: Quat = Quat {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};
const ORIGIN: Vec3 = Vec3 {
    x: 0.0,
    y: 0.0,
    z: 0.0,
};

/// The rotation by `theta` about z.
fn about_z(theta: f64) -> Quat {
    let (s, c) = (theta / 2.0).sin_cos();
    Quat {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// The inner gimbal's rotation: by -`phi` about y (so +x rises to elevation phi).
fn elevation(phi: f64) -> Quat {
    let (s, c) = (phi / 2.0).sin_cos();
    Quat {
        x: 0.0,
        y: -s,
        z: 0.0,
        w: c,
    }
}

/// The product a b (first b, then a).
fn mul(a: Quat, b: Quat) -> Quat {
    Quat {
        w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
        x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
    }
}

#[derive(Serialize)]
struct Transform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Vec3,
    rotation: Quat,
}

#[derive(Serialize)]
struct Transforms<'a> {
    transforms: [Transform<'a>; 3],
}

/// The frame names, parent first.
pub const FRAMES: [&str; 4] = ["world", "outer_gimbal", "inner_gimbal", "payload"];

/// A message on `state`: the trajectory sample's JSON.
pub fn state(sample: &SampleView) -> Vec<u8> {
    serde_json::to_vec(sample).unwrap_or_default()
}

/// A message on `tf` at simulated time `t` for angles `theta`, `phi` (rad).
pub fn tf(t: f64, theta: f64, phi: f64) -> Vec<u8> {
    let [world, outer, inner, payload] = FRAMES;
    let m = Transforms {
        transforms: [
            Transform {
                timestamp: Time::of(t),
                parent_frame_id: world,
                child_frame_id: outer,
                translation: ORIGIN,
                rotation: about_z(theta),
            },
            Transform {
                timestamp: Time::of(t),
                parent_frame_id: outer,
                child_frame_id: inner,
                translation: ORIGIN,
                rotation: elevation(phi),
            },
            Transform {
                timestamp: Time::of(t),
                parent_frame_id: inner,
                child_frame_id: payload,
                translation: ORIGIN,
                rotation: IDENTITY,
            },
        ],
    };
    serde_json::to_vec(&m).unwrap_or_default()
}

/// Radius of the outer ring (scene units: the LOS arrow is 1.5 long).
const OUTER_RADIUS: f64 = 1.2;
/// Radius of the inner ring.
const INNER_RADIUS: f64 = 1.0;
/// Points per ring.
const RING_POINTS: usize = 48;

/// A circle in the y-z plane of its frame (the plane holding the ring's pivots on y).
fn ring(radius: f64) -> Vec<Vec3> {
    (0..RING_POINTS)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / RING_POINTS as f64;
            Vec3 {
                x: 0.0,
                y: radius * a.cos(),
                z: radius * a.sin(),
            }
        })
        .collect()
}

fn color(r: f64, g: f64, b: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": 1.0})
}

fn entity(t: f64, frame: &str, id: &str, lines: Vec<Value>, arrows: Vec<Value>) -> Value {
    json!({
        "timestamp": Time::of(t),
        "frame_id": frame,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": true,
        "metadata": [],
        "arrows": arrows,
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [],
        "models": [],
    })
}

fn line_loop(points: Vec<Vec3>, rgb: (f64, f64, f64)) -> Value {
    json!({
        "type": 1, // LINE_LOOP
        "pose": {"position": ORIGIN, "orientation": IDENTITY},
        "thickness": 0.04,
        "scale_invariant": false,
        "points": points,
        "color": color(rgb.0, rgb.1, rgb.2),
        "colors": [],
        "indices": [],
    })
}

fn arrow(orientation: Quat, length: f64, rgb: (f64, f64, f64)) -> Value {
    json!({
        "pose": {"position": ORIGIN, "orientation": orientation},
        "shaft_length": length * 0.8,
        "shaft_diameter": 0.05,
        "head_length": length * 0.2,
        "head_diameter": 0.12,
        "color": color(rgb.0, rgb.1, rgb.2),
    })
}

/// The target direction of a reference at angles (`theta_r`, `phi_r`).
pub type Target = Option<[f64; 2]>;

/// A message on `scene` at `t`: the two rings (locked to their gimbals), the line of sight
/// (locked to the payload) and, with a reference, the target direction LOS(theta_r, phi_r) in
/// the world frame (removed when there is none).
pub fn scene(t: f64, target: Target) -> Vec<u8> {
    let mut entities = vec![
        entity(
            t,
            FRAMES[1],
            "outer_ring",
            vec![line_loop(ring(OUTER_RADIUS), (0.55, 0.6, 0.7))],
            vec![],
        ),
        entity(
            t,
            FRAMES[2],
            "inner_ring",
            vec![line_loop(ring(INNER_RADIUS), (0.95, 0.65, 0.2))],
            vec![],
        ),
        entity(
            t,
            FRAMES[3],
            "line_of_sight",
            vec![],
            vec![arrow(IDENTITY, 1.5, (0.2, 0.8, 0.3))],
        ),
    ];
    let mut deletions = vec![];
    match target {
        Some([theta, phi]) => entities.push(entity(
            t,
            FRAMES[0],
            "target",
            vec![],
            vec![arrow(
                mul(about_z(theta), elevation(phi)),
                1.7,
                (0.9, 0.2, 0.2),
            )],
        )),
        None => deletions.push(json!({"timestamp": Time::of(t), "type": 0, "id": "target"})),
    }
    serde_json::to_vec(&json!({"deletions": deletions, "entities": entities})).unwrap_or_default()
}

/// When a scene is due: at the first message, when the target moves, and once per simulated
/// second (so a recording or a late subscriber has it within a second).
#[derive(Debug, Clone, Copy, Default)]
pub struct SceneClock {
    last: Option<(f64, Target)>,
}

/// Simulated seconds between scenes when nothing changes.
pub const SCENE_PERIOD: f64 = 1.0;

impl SceneClock {
    /// True when a scene is due at `t` with `target` (and counts it as sent). A target counts
    /// as moved when its direction does (by more than 1e-9 rad): a direction reference's angles
    /// may switch between the two preimages of the same line of sight.
    pub fn due(&mut self, t: f64, target: Target) -> bool {
        let due = match self.last {
            None => true,
            Some((t0, g)) => !(same_direction(g, target) && t - t0 < SCENE_PERIOD && t >= t0),
        };
        if due {
            self.last = Some((t, target));
        }
        due
    }
}

fn same_direction(a: Target, b: Target) -> bool {
    let los =
        |[theta, phi]: [f64; 2]| [phi.cos() * theta.cos(), phi.cos() * theta.sin(), phi.sin()];
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            let (u, v) = (los(a), los(b));
            (0..3).map(|k| (u[k] - v[k]).abs()).fold(0.0, f64::max) <= 1e-9
        }
        _ => false,
    }
}

/// The target of a sample: its reference's angles.
pub fn target_of(sample: &SampleView) -> Target {
    sample.reference.map(|r| [r.theta, r.phi])
}

/// A message on `events`.
pub fn event(e: &Event) -> Vec<u8> {
    let kind = match e.kind {
        ChangeKind::Controller => "controller",
        ChangeKind::Reference => "reference",
    };
    serde_json::to_vec(&json!({
        "t": e.t,
        "kind": kind,
        "value": e.echo,
        "notes": e.notes,
    }))
    .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: Quat, v: [f64; 3]) -> [f64; 3] {
        let p = Quat {
            x: v[0],
            y: v[1],
            z: v[2],
            w: 0.0,
        };
        let c = Quat {
            x: -q.x,
            y: -q.y,
            z: -q.z,
            w: q.w,
        };
        let r = mul(mul(q, p), c);
        [r.x, r.y, r.z]
    }

    #[test]
    fn payload_x_is_the_line_of_sight() {
        // The article's LOS (6) against the composed frames, over a grid of angles.
        for i in 0..13 {
            for j in 0..13 {
                let theta = -3.0 + 0.5 * i as f64;
                let phi = -3.0 + 0.5 * j as f64;
                let los = rotate(mul(about_z(theta), elevation(phi)), [1.0, 0.0, 0.0]);
                let want = [phi.cos() * theta.cos(), phi.cos() * theta.sin(), phi.sin()];
                for k in 0..3 {
                    assert!((los[k] - want[k]).abs() < 1e-15, "{theta} {phi}");
                }
            }
        }
    }

    #[test]
    fn messages_match_their_schemas() {
        let check = |topic: Topic, msg: &[u8]| {
            let schema: Value = serde_json::from_str(topic.schema()).unwrap();
            let v = jsonschema::validator_for(&schema).unwrap();
            let m: Value = serde_json::from_slice(msg).unwrap();
            let errors: Vec<String> = v.iter_errors(&m).map(|e| e.to_string()).collect();
            assert!(errors.is_empty(), "{topic:?}: {errors:?}");
        };
        check(Topic::Tf, &tf(1.25, 0.3, -0.7));
        check(Topic::Scene, &scene(1.25, Some([0.1, 0.2])));
        check(Topic::Scene, &scene(0.0, None));
        let inertia = crate::model::Inertia::new(1.0, 1.0, 1.0, 1.0).unwrap();
        let s = SampleView::bare(&inertia, 0.5, &crate::model::State::default(), [0.1, 0.2]);
        check(Topic::State, &state(&s));
        let e = Event {
            t: 2.0,
            kind: ChangeKind::Reference,
            echo: None,
            notes: vec![],
        };
        check(Topic::Events, &event(&e));
    }

    #[test]
    fn stamps_split_into_seconds_and_nanoseconds() {
        assert_eq!(nanos(1.5), 1_500_000_000);
        let t = Time::of(2.000_000_001);
        assert_eq!((t.sec, t.nsec), (2, 1));
        assert_eq!(nanos(-1.0), 0);
    }

    #[test]
    fn scenes_are_due_on_change_and_once_a_second() {
        let mut c = SceneClock::default();
        assert!(c.due(0.0, None));
        assert!(!c.due(0.5, None));
        assert!(c.due(0.6, Some([0.0, 0.1])));
        assert!(!c.due(1.0, Some([0.0, 0.1])));
        assert!(c.due(1.6, Some([0.0, 0.1])));
        // The other preimage of the same line of sight is the same target.
        let pi = std::f64::consts::PI;
        assert!(!c.due(1.7, Some([pi, pi - 0.1])));
        assert!(c.due(1.8, Some([pi, 0.1])));
    }

    #[test]
    fn every_schema_is_an_object_schema() {
        for t in Topic::ALL {
            let s: Value = serde_json::from_str(t.schema()).unwrap();
            assert_eq!(s["type"], "object", "{t:?}");
        }
    }
}
