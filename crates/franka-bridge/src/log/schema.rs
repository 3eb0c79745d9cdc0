//! The log's channels: topics, their JSON schemas (jsonschema encoding) and the JSON messages.
//!
//! Two channels use Foxglove's schemas so that Foxglove's 3-D panel shows them as they are
//! (`foxglove.PoseInFrame` for the end-effector, `foxglove.SceneUpdate` with one sphere for the
//! obstacle in use); the others use our `dsreach.*` JSON schemas, which Foxglove's plot and raw
//! message panels read. The schemas are written here after Foxglove's published JSON schemas
//! (their subset of fields that we fill).

use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// The end-effector pose: `foxglove.PoseInFrame`.
pub const TOPIC_POSE: &str = "/end_effector/pose";
/// Each accepted obstacle datagram, as received: `dsreach.Obstacle` (what the replay reads).
pub const TOPIC_OBSTACLE_STREAM: &str = "/obstacle/stream";
/// The sphere the tick used (after the watchdog's inflation): `foxglove.SceneUpdate`.
pub const TOPIC_OBSTACLE_SCENE: &str = "/obstacle/scene";
/// The nominal twist f(x): `dsreach.Twist`.
pub const TOPIC_TWIST_NOMINAL: &str = "/twist/nominal";
/// The filtered twist: `dsreach.Twist`.
pub const TOPIC_TWIST_FILTERED: &str = "/twist/filtered";
/// The value V and the safety function h: `dsreach.Safety`.
pub const TOPIC_SAFETY: &str = "/safety";
/// The filter's status: `dsreach.FilterStatus`.
pub const TOPIC_FILTER_STATUS: &str = "/filter/status";
/// The watchdog's state, command scale and sphere: `dsreach.Watchdog`.
pub const TOPIC_WATCHDOG: &str = "/watchdog";
/// The tick's index and timing: `dsreach.TickTiming`. Written first in every tick.
pub const TOPIC_TICK_TIMING: &str = "/tick/timing";

/// The channels every tick writes, in the order they are written.
pub const TICK_TOPICS: [&str; 8] = [
    TOPIC_TICK_TIMING,
    TOPIC_POSE,
    TOPIC_OBSTACLE_SCENE,
    TOPIC_TWIST_NOMINAL,
    TOPIC_TWIST_FILTERED,
    TOPIC_SAFETY,
    TOPIC_FILTER_STATUS,
    TOPIC_WATCHDOG,
];

/// Each topic with its schema name and JSON schema.
pub(crate) const CHANNELS: [(&str, &str, &str); 9] = [
    (TOPIC_TICK_TIMING, "dsreach.TickTiming", TICK_TIMING_SCHEMA),
    (TOPIC_POSE, "foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA),
    (
        TOPIC_OBSTACLE_SCENE,
        "foxglove.SceneUpdate",
        SCENE_UPDATE_SCHEMA,
    ),
    (TOPIC_TWIST_NOMINAL, "dsreach.Twist", TWIST_SCHEMA),
    (TOPIC_TWIST_FILTERED, "dsreach.Twist", TWIST_SCHEMA),
    (TOPIC_SAFETY, "dsreach.Safety", SAFETY_SCHEMA),
    (
        TOPIC_FILTER_STATUS,
        "dsreach.FilterStatus",
        FILTER_STATUS_SCHEMA,
    ),
    (TOPIC_WATCHDOG, "dsreach.Watchdog", WATCHDOG_SCHEMA),
    (TOPIC_OBSTACLE_STREAM, "dsreach.Obstacle", OBSTACLE_SCHEMA),
];

macro_rules! vector3 {
    () => {
        r#"{"title":"foxglove.Vector3","type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#
    };
}

macro_rules! pose {
    () => {
        concat!(
            r#"{"title":"foxglove.Pose","type":"object","properties":{"position":"#,
            vector3!(),
            r#","orientation":{"title":"foxglove.Quaternion","type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#
        )
    };
}

macro_rules! time {
    () => {
        r#"{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#
    };
}

const POSE_IN_FRAME_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.PoseInFrame","description":"A timestamped pose for an object or reference frame in 3D space","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","frame_id":{"type":"string","description":"Frame of reference for pose position and orientation"},"pose":"#,
    pose!(),
    r#"}}"#
);

const SCENE_UPDATE_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.SceneUpdate","description":"An update to the entities displayed in a 3D scene","type":"object","properties":{"deletions":{"type":"array","items":{"title":"foxglove.SceneEntityDeletion","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","type":{"title":"foxglove.SceneEntityDeletionType","description":"0: MATCHING_ID, 1: ALL","oneOf":[{"title":"MATCHING_ID","const":0},{"title":"ALL","const":1}]},"id":{"type":"string"}}}},"entities":{"type":"array","items":{"title":"foxglove.SceneEntity","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"type":"object","title":"duration","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_locked":{"type":"boolean"},"metadata":{"type":"array","items":{"type":"object","properties":{"key":{"type":"string"},"value":{"type":"string"}}}},"arrows":{"type":"array"},"cubes":{"type":"array"},"spheres":{"type":"array","items":{"title":"foxglove.SpherePrimitive","type":"object","properties":{"pose":"#,
    pose!(),
    r#","size":"#,
    vector3!(),
    r#","color":{"title":"foxglove.Color","type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}}}},"cylinders":{"type":"array"},"lines":{"type":"array"},"triangles":{"type":"array"},"texts":{"type":"array"},"models":{"type":"array"}}}}}}"#
);

const TWIST_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.Twist","description":"A twist in the robot base frame: linear m/s, angular rad/s","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","frame_id":{"type":"string"},"linear":"#,
    vector3!(),
    r#","angular":"#,
    vector3!(),
    r#"}}"#
);

const SAFETY_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.Safety","description":"The reachability value V(x) and the safety function h(x) at the tick's state, m (>= 0 is safe)","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","value":{"type":"number","description":"V(x), m"},"safety":{"type":"number","description":"h(x), m"}}}"#
);

const FILTER_STATUS_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.FilterStatus","description":"The safety filter's outcome","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","status":{"type":"string","enum":["passthrough","corrected","infeasible_priority","infeasible_stop","failed"]},"kept":{"type":"integer","minimum":0,"description":"infeasible_priority: constraints kept"}},"required":["status"]}"#
);

const WATCHDOG_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.Watchdog","description":"The obstacle stream watchdog: state, command scale in [0, 1], and the sphere in use (radius inflated by the aging bound)","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","state":{"type":"string","enum":["fresh","aging","stale"]},"fresh_frames":{"type":"integer","minimum":0},"scale":{"type":"number","minimum":0,"maximum":1},"obstacle":{"oneOf":[{"type":"null"},{"type":"object","properties":{"body":{"type":"integer"},"centre":"#,
    vector3!(),
    r#","radius":{"type":"number","description":"m"},"inflation":{"type":"number","description":"m"},"age_ns":{"type":"integer","minimum":0}}}]}}}"#
);

const TICK_TIMING_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.TickTiming","description":"A control tick's index and timing","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","tick":{"type":"integer","minimum":0},"time_ns":{"type":"integer","minimum":0,"description":"since the run's start"},"period_ns":{"type":"integer","minimum":0,"description":"since the previous tick"},"compute_ns":{"type":"integer","minimum":0,"description":"the tick's own computation"}}}"#
);

const OBSTACLE_SCHEMA: &str = concat!(
    r#"{"title":"dsreach.Obstacle","description":"An accepted obstacle datagram (franka_bridge::stream) and when it was received","type":"object","properties":{"timestamp":"#,
    time!(),
    r#","received_ns":{"type":"integer","minimum":0,"description":"since the run's start"},"sequence":{"type":"integer","minimum":0},"source_time_ns":{"type":"integer","minimum":0},"body":{"type":"integer","minimum":0},"centre":"#,
    vector3!(),
    r#","radius":{"type":"number","description":"m"},"valid":{"type":"boolean"}}}"#
);

/// Foxglove's time: seconds and nanoseconds since the UNIX epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From ns since the UNIX epoch (seconds saturate in 2106).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

impl From<Vector3> for [f64; 3] {
    fn from(v: Vector3) -> Self {
        [v.x, v.y, v.z]
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct PoseMsg {
    pub position: Vector3,
    pub orientation: Quaternion,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct PoseInFrameMsg<'a> {
    pub timestamp: Time,
    #[serde(borrow)]
    pub frame_id: Cow<'a, str>,
    pub pose: PoseMsg,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct TwistMsg<'a> {
    pub timestamp: Time,
    #[serde(borrow)]
    pub frame_id: Cow<'a, str>,
    pub linear: Vector3,
    pub angular: Vector3,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct SafetyMsg {
    pub timestamp: Time,
    pub value: f64,
    pub safety: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct FilterStatusMsg {
    pub timestamp: Time,
    #[serde(flatten)]
    pub status: super::FilterStatusRecord,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct SphereMsg {
    pub body: u32,
    pub centre: Vector3,
    pub radius: f64,
    pub inflation: f64,
    pub age_ns: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct WatchdogMsg {
    pub timestamp: Time,
    pub state: WatchdogStateName,
    pub fresh_frames: u32,
    pub scale: f64,
    pub obstacle: Option<SphereMsg>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum WatchdogStateName {
    Fresh,
    Aging,
    Stale,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct TickTimingMsg {
    pub timestamp: Time,
    pub tick: u64,
    pub time_ns: u64,
    pub period_ns: u64,
    pub compute_ns: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct ObstacleMsg {
    pub timestamp: Time,
    pub received_ns: u64,
    pub sequence: u64,
    pub source_time_ns: u64,
    pub body: u32,
    pub centre: Vector3,
    pub radius: f64,
    pub valid: bool,
}

/// `foxglove.SceneUpdate` as written: one sphere, or one deletion of everything.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct SceneUpdateOut<'a> {
    pub deletions: &'a [SceneDeletion],
    pub entities: &'a [SceneEntityOut<'a>],
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct SceneDeletion {
    pub timestamp: Time,
    /// 1: ALL.
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: Cow<'static, str>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct DurationMsg {
    pub sec: i32,
    pub nsec: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct SpherePrimitive {
    pub pose: PoseMsg,
    /// Diameters along x, y, z, m.
    pub size: Vector3,
    pub color: Color,
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct SceneEntityOut<'a> {
    pub timestamp: Time,
    pub frame_id: &'a str,
    pub id: &'a str,
    pub lifetime: DurationMsg,
    pub frame_locked: bool,
    pub metadata: &'static [u8],
    pub arrows: &'static [u8],
    pub cubes: &'static [u8],
    pub spheres: [SpherePrimitive; 1],
    pub cylinders: &'static [u8],
    pub lines: &'static [u8],
    pub triangles: &'static [u8],
    pub texts: &'static [u8],
    pub models: &'static [u8],
}

/// `foxglove.SceneUpdate` as read back: the fields we write.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct SceneUpdateIn {
    pub deletions: Vec<SceneDeletion>,
    pub entities: Vec<SceneEntityIn>,
}

#[derive(Clone, Debug, Deserialize)]
pub(crate) struct SceneEntityIn {
    pub spheres: Vec<SpherePrimitive>,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn every_schema_is_json_with_its_title() {
        for (_, name, schema) in CHANNELS {
            let v: serde_json::Value = serde_json::from_str(schema).unwrap();
            assert_eq!(v["title"], name, "{schema}");
            assert_eq!(v["type"], "object");
        }
    }

    #[test]
    fn time_splits_seconds_and_nanoseconds() {
        assert_eq!(Time::from_ns(3_000_000_007), Time { sec: 3, nsec: 7 });
    }
}
