//! The rosbridge v2 wire format the robot adapter speaks: the client ops it sends (`advertise`,
//! `publish`, `subscribe`, `unadvertise`, `unsubscribe`, `call_service`, each with an `id`), the
//! server ops it reads (`publish`, `status`, `service_response`), and the JSON of the ROS
//! messages a console exchanges: geometry_msgs/Twist or TwistStamped and
//! geometry_msgs/PoseStamped out, PoseStamped and nav_msgs/Odometry in; and rosapi's
//! `/rosapi/topic_type` service, which tells the type the ROS graph has for a topic.
//!
//! ROS 1 and ROS 2 bridges differ in type names (`geometry_msgs/Twist` vs
//! `geometry_msgs/msg/Twist`) and header stamps (`{secs, nsecs}` vs `{sec, nanosec}`); a ROS 1
//! bridge silently drops what it does not understand, so both are chosen by [`RosVersion`].
//! Pure functions, no I/O. Parsing validates every number (finite, non-zero quaternion) and
//! returns an error for anything malformed; it never panics.

use super::RosVersion;
use crate::geometry::{BaseVelocity, Iso, pose_from_pq, position_of, quaternion_xyzw};
use serde::Deserialize;
use serde_json::{Value, json};
use std::time::{SystemTime, UNIX_EPOCH};

/// Largest incoming frame the adapter parses, bytes (an Odometry is about 1 kB).
pub(crate) const MAX_INCOMING_BYTES: usize = 256 * 1024;

/// The ROS message types the adapter uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum MsgType {
    /// geometry_msgs/Twist: base velocity commands.
    Twist,
    /// geometry_msgs/TwistStamped: base velocity commands with a header.
    TwistStamped,
    /// geometry_msgs/PoseStamped: EE targets, EE feedback, localisation poses.
    PoseStamped,
    /// nav_msgs/Odometry: base odometry.
    Odometry,
    /// std_msgs/Float64: a gripper's opening, metres (command or state).
    Float64,
    /// std_msgs/Bool: a gripper closed (true) or open (command or state).
    Bool,
    /// control_msgs/GripperCommand: a gripper's opening (`position`) and `max_effort`.
    GripperCommand,
}

impl MsgType {
    /// The type name a bridge of `version` resolves.
    pub(crate) fn name(self, version: RosVersion) -> &'static str {
        match (self, version) {
            (MsgType::Twist, RosVersion::Ros1) => "geometry_msgs/Twist",
            (MsgType::Twist, RosVersion::Ros2) => "geometry_msgs/msg/Twist",
            (MsgType::TwistStamped, RosVersion::Ros1) => "geometry_msgs/TwistStamped",
            (MsgType::TwistStamped, RosVersion::Ros2) => "geometry_msgs/msg/TwistStamped",
            (MsgType::PoseStamped, RosVersion::Ros1) => "geometry_msgs/PoseStamped",
            (MsgType::PoseStamped, RosVersion::Ros2) => "geometry_msgs/msg/PoseStamped",
            (MsgType::Odometry, RosVersion::Ros1) => "nav_msgs/Odometry",
            (MsgType::Odometry, RosVersion::Ros2) => "nav_msgs/msg/Odometry",
            (MsgType::Float64, RosVersion::Ros1) => "std_msgs/Float64",
            (MsgType::Float64, RosVersion::Ros2) => "std_msgs/msg/Float64",
            (MsgType::Bool, RosVersion::Ros1) => "std_msgs/Bool",
            (MsgType::Bool, RosVersion::Ros2) => "std_msgs/msg/Bool",
            (MsgType::GripperCommand, RosVersion::Ros1) => "control_msgs/GripperCommand",
            (MsgType::GripperCommand, RosVersion::Ros2) => "control_msgs/msg/GripperCommand",
        }
    }
}

/// `{"op":"advertise","id":…,"topic":…,"type":…}`: the client will publish `topic`.
pub(crate) fn advertise(id: &str, topic: &str, msg_type: &str) -> Value {
    json!({"op": "advertise", "id": id, "topic": topic, "type": msg_type})
}

/// `{"op":"unadvertise","id":…,"topic":…}`.
pub(crate) fn unadvertise(id: &str, topic: &str) -> Value {
    json!({"op": "unadvertise", "id": id, "topic": topic})
}

/// `{"op":"publish","id":…,"topic":…,"msg":…}`.
pub(crate) fn publish(id: &str, topic: &str, msg: Value) -> Value {
    json!({"op": "publish", "id": id, "topic": topic, "msg": msg})
}

/// `{"op":"subscribe",…}` with a throttle (ms between messages) and a queue length.
pub(crate) fn subscribe(
    id: &str,
    topic: &str,
    msg_type: &str,
    throttle_rate_ms: u32,
    queue_length: u32,
) -> Value {
    json!({
        "op": "subscribe",
        "id": id,
        "topic": topic,
        "type": msg_type,
        "throttle_rate": throttle_rate_ms,
        "queue_length": queue_length,
    })
}

/// `{"op":"unsubscribe","id":…,"topic":…}` (the id of the subscription).
pub(crate) fn unsubscribe(id: &str, topic: &str) -> Value {
    json!({"op": "unsubscribe", "id": id, "topic": topic})
}

/// rosapi's service that answers the type of a topic (`{"topic"}` → `{"type"}`, `""` when the
/// graph has no such topic); there on ROS 1 and ROS 2 bridges alike.
pub(crate) const TOPIC_TYPE_SERVICE: &str = "/rosapi/topic_type";

/// `{"op":"call_service","id":…,"service":…,"args":…}`.
pub(crate) fn call_service(id: &str, service: &str, args: Value) -> Value {
    json!({"op": "call_service", "id": id, "service": service, "args": args})
}

/// The `call_service` op that asks rosapi the type of `topic`.
pub(crate) fn topic_type_query(id: &str, topic: &str) -> Value {
    call_service(id, TOPIC_TYPE_SERVICE, json!({"topic": topic}))
}

/// A ROS time: seconds and nanoseconds since the Unix epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct RosTime {
    /// Whole seconds.
    pub secs: u32,
    /// Nanoseconds, below 1e9.
    pub nsecs: u32,
}

impl RosTime {
    /// Wall-clock time now (what ROS time is without simulated time).
    pub(crate) fn now() -> Self {
        let d = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        RosTime {
            secs: u32::try_from(d.as_secs()).unwrap_or(u32::MAX),
            nsecs: d.subsec_nanos(),
        }
    }

    /// The header stamp JSON: `{secs, nsecs}` for ROS 1, `{sec, nanosec}` for ROS 2.
    pub(crate) fn to_json(self, version: RosVersion) -> Value {
        match version {
            RosVersion::Ros1 => json!({"secs": self.secs, "nsecs": self.nsecs}),
            RosVersion::Ros2 => json!({"sec": self.secs, "nanosec": self.nsecs}),
        }
    }
}

/// geometry_msgs/Twist of a base velocity: linear x forward, y left, angular z yaw rate.
/// The caller passes finite values.
pub(crate) fn twist(v: BaseVelocity) -> Value {
    json!({
        "linear": {"x": v.forward, "y": v.lateral, "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": v.yaw_rate},
    })
}

/// geometry_msgs/TwistStamped of a base velocity in frame `frame_id`, stamped `stamp`.
pub(crate) fn twist_stamped(
    version: RosVersion,
    frame_id: &str,
    stamp: RosTime,
    v: BaseVelocity,
) -> Value {
    json!({"header": header(version, frame_id, stamp), "twist": twist(v)})
}

/// A std_msgs/Header. A ROS 1 header also carries `seq` (0: the publisher fills it in).
fn header(version: RosVersion, frame_id: &str, stamp: RosTime) -> Value {
    match version {
        RosVersion::Ros1 => {
            json!({"seq": 0, "stamp": stamp.to_json(version), "frame_id": frame_id})
        }
        RosVersion::Ros2 => json!({"stamp": stamp.to_json(version), "frame_id": frame_id}),
    }
}

/// geometry_msgs/PoseStamped of `pose` in frame `frame_id`, stamped `stamp`. The caller passes
/// a finite pose.
pub(crate) fn pose_stamped(
    version: RosVersion,
    frame_id: &str,
    stamp: RosTime,
    pose: &Iso,
) -> Value {
    let header = header(version, frame_id, stamp);
    let [x, y, z] = position_of(pose);
    let [qx, qy, qz, qw] = quaternion_xyzw(pose);
    json!({
        "header": header,
        "pose": {
            "position": {"x": x, "y": y, "z": z},
            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
    })
}

/// Why an incoming frame or message was rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub(crate) enum MsgError {
    /// Larger than [`MAX_INCOMING_BYTES`].
    #[error("frame of {0} bytes is too large")]
    TooLarge(usize),
    /// Not valid JSON (this includes Python's `NaN` and `Infinity` literals).
    #[error("not valid JSON: {0}")]
    Json(String),
    /// Valid JSON, but not an object with a string `op`.
    #[error("not a rosbridge op: no string `op`")]
    NoOp,
    /// An op without a field it needs.
    #[error("`{op}` op without a valid `{field}`")]
    MissingField {
        /// The op.
        op: &'static str,
        /// The field.
        field: &'static str,
    },
    /// The message does not have the shape of its type.
    #[error("not a {msg_type}: {detail}")]
    Shape {
        /// The expected type.
        msg_type: &'static str,
        /// What serde found.
        detail: String,
    },
    /// A number is NaN or infinite.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    /// The orientation quaternion is zero.
    #[error("orientation is a zero quaternion")]
    ZeroQuaternion,
}

/// A server op the adapter acts on.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Incoming {
    /// A message on a subscribed topic.
    Publish {
        /// The topic.
        topic: String,
        /// The message, still untyped.
        msg: Value,
    },
    /// A status report (ROS 2 bridges send these on errors; ROS 1 bridges send none).
    Status {
        /// "error", "warning", "info", ...
        level: String,
        /// The id of the op it is about, if any.
        id: Option<String>,
        /// The text.
        msg: String,
    },
    /// The answer to a `call_service`.
    ServiceResponse {
        /// The id of the call.
        id: Option<String>,
        /// The call succeeded.
        result: bool,
        /// Its values (on failure, a ROS 1 bridge puts the error text here).
        values: Value,
    },
    /// Any other op (ignored).
    Other {
        /// Its `op`.
        op: String,
    },
}

/// Parses one text frame from the bridge.
pub(crate) fn parse_incoming(text: &str) -> Result<Incoming, MsgError> {
    if text.len() > MAX_INCOMING_BYTES {
        return Err(MsgError::TooLarge(text.len()));
    }
    let value: Value = serde_json::from_str(text).map_err(|e| MsgError::Json(e.to_string()))?;
    let Value::Object(mut map) = value else {
        return Err(MsgError::NoOp);
    };
    let op = match map.get("op") {
        Some(Value::String(op)) => op.clone(),
        _ => return Err(MsgError::NoOp),
    };
    let text_field = |map: &serde_json::Map<String, Value>, key: &str| match map.get(key) {
        Some(Value::String(s)) => Some(s.clone()),
        _ => None,
    };
    match op.as_str() {
        "publish" => {
            let topic = text_field(&map, "topic").ok_or(MsgError::MissingField {
                op: "publish",
                field: "topic",
            })?;
            match map.remove("msg") {
                Some(msg @ Value::Object(_)) => Ok(Incoming::Publish { topic, msg }),
                _ => Err(MsgError::MissingField {
                    op: "publish",
                    field: "msg",
                }),
            }
        }
        "service_response" => Ok(Incoming::ServiceResponse {
            id: text_field(&map, "id"),
            // Bridges before the `result` field answered only on success.
            result: !matches!(map.get("result"), Some(Value::Bool(false))),
            values: map.remove("values").unwrap_or(Value::Null),
        }),
        "status" => Ok(Incoming::Status {
            level: text_field(&map, "level").unwrap_or_default(),
            id: text_field(&map, "id"),
            msg: text_field(&map, "msg").unwrap_or_default(),
        }),
        _ => Ok(Incoming::Other { op }),
    }
}

#[derive(Deserialize)]
struct XyzIn {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize)]
struct QuatIn {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Deserialize)]
struct PoseIn {
    position: XyzIn,
    orientation: QuatIn,
}

#[derive(Deserialize, Default)]
struct HeaderIn {
    #[serde(default)]
    frame_id: String,
}

#[derive(Deserialize)]
struct PoseStampedIn {
    #[serde(default)]
    header: HeaderIn,
    pose: PoseIn,
}

#[derive(Deserialize)]
struct PoseWithCovarianceIn {
    pose: PoseIn,
}

#[derive(Deserialize)]
struct TwistIn {
    linear: XyzIn,
    angular: XyzIn,
}

#[derive(Deserialize)]
struct TwistWithCovarianceIn {
    twist: TwistIn,
}

#[derive(Deserialize)]
struct OdometryIn {
    #[serde(default)]
    header: HeaderIn,
    #[serde(default)]
    child_frame_id: String,
    pose: PoseWithCovarianceIn,
    twist: TwistWithCovarianceIn,
}

fn shape<'a, T: Deserialize<'a>>(msg: &'a Value, msg_type: &'static str) -> Result<T, MsgError> {
    T::deserialize(msg).map_err(|e| MsgError::Shape {
        msg_type,
        detail: e.to_string(),
    })
}

fn pose_of(p: &PoseIn) -> Result<Iso, MsgError> {
    let pos = [p.position.x, p.position.y, p.position.z];
    if !pos.iter().all(|v| v.is_finite()) {
        return Err(MsgError::NotFinite("position"));
    }
    let o = &p.orientation;
    let q = [o.x, o.y, o.z, o.w];
    if !q.iter().all(|v| v.is_finite()) {
        return Err(MsgError::NotFinite("orientation"));
    }
    pose_from_pq(pos, q).ok_or(MsgError::ZeroQuaternion)
}

/// A parsed geometry_msgs/PoseStamped.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PoseStampedMsg {
    /// `header.frame_id` ("" when absent).
    pub frame_id: String,
    /// The pose (`frame_from_body`), quaternion normalised.
    pub pose: Iso,
}

/// Parses and validates a geometry_msgs/PoseStamped (either ROS version: the stamp is not used).
pub(crate) fn parse_pose_stamped(msg: &Value) -> Result<PoseStampedMsg, MsgError> {
    let m: PoseStampedIn = shape(msg, "geometry_msgs/PoseStamped")?;
    Ok(PoseStampedMsg {
        pose: pose_of(&m.pose)?,
        frame_id: m.header.frame_id,
    })
}

/// `std_msgs/Float64` `{"data": v}`.
pub(crate) fn float64(v: f64) -> Value {
    json!({ "data": v })
}

/// `std_msgs/Bool` `{"data": b}`.
pub(crate) fn bool_msg(b: bool) -> Value {
    json!({ "data": b })
}

/// `control_msgs/GripperCommand` `{"position": opening, "max_effort": effort}`.
pub(crate) fn gripper_command(position: f64, max_effort: f64) -> Value {
    json!({ "position": position, "max_effort": max_effort })
}

#[derive(Deserialize)]
struct DataIn<T> {
    data: T,
}

/// Parses a std_msgs/Float64 (finite).
pub(crate) fn parse_float64(msg: &Value) -> Result<f64, MsgError> {
    let m: DataIn<f64> = shape(msg, "std_msgs/Float64")?;
    if m.data.is_finite() {
        Ok(m.data)
    } else {
        Err(MsgError::NotFinite("data"))
    }
}

/// Parses a std_msgs/Bool.
pub(crate) fn parse_bool(msg: &Value) -> Result<bool, MsgError> {
    let m: DataIn<bool> = shape(msg, "std_msgs/Bool")?;
    Ok(m.data)
}

/// A parsed nav_msgs/Odometry.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct OdometryMsg {
    /// `header.frame_id` (the odometry frame).
    pub frame_id: String,
    /// `child_frame_id` (the body frame the twist is in).
    pub child_frame_id: String,
    /// `pose.pose`: the base in the odometry frame.
    pub pose: Iso,
    /// `twist.twist` as a planar body velocity (linear x, linear y, angular z).
    pub velocity: BaseVelocity,
}

/// Parses and validates a nav_msgs/Odometry.
pub(crate) fn parse_odometry(msg: &Value) -> Result<OdometryMsg, MsgError> {
    let m: OdometryIn = shape(msg, "nav_msgs/Odometry")?;
    let t = &m.twist.twist;
    let all = [
        t.linear.x,
        t.linear.y,
        t.linear.z,
        t.angular.x,
        t.angular.y,
        t.angular.z,
    ];
    if !all.iter().all(|v| v.is_finite()) {
        return Err(MsgError::NotFinite("twist"));
    }
    Ok(OdometryMsg {
        pose: pose_of(&m.pose.pose)?,
        frame_id: m.header.frame_id,
        child_frame_id: m.child_frame_id,
        velocity: BaseVelocity {
            forward: t.linear.x,
            lateral: t.linear.y,
            yaw_rate: t.angular.z,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation_rpy;
    use nalgebra::Translation3;

    const T: RosTime = RosTime {
        secs: 1_700_000_000,
        nsecs: 250_000_000,
    };

    fn pose() -> Iso {
        Iso::from_parts(
            Translation3::new(0.4, -0.1, 0.3),
            rotation_rpy(0.1, 0.2, 0.3),
        )
    }

    #[test]
    fn type_names_per_version() {
        use RosVersion::*;
        assert_eq!(MsgType::Twist.name(Ros1), "geometry_msgs/Twist");
        assert_eq!(MsgType::Twist.name(Ros2), "geometry_msgs/msg/Twist");
        assert_eq!(MsgType::PoseStamped.name(Ros1), "geometry_msgs/PoseStamped");
        assert_eq!(
            MsgType::PoseStamped.name(Ros2),
            "geometry_msgs/msg/PoseStamped"
        );
        assert_eq!(MsgType::Odometry.name(Ros1), "nav_msgs/Odometry");
        assert_eq!(MsgType::Odometry.name(Ros2), "nav_msgs/msg/Odometry");
    }

    #[test]
    fn ops_carry_id_and_fields() {
        let a = advertise("u/adv/cmd_vel", "/cmd_vel", "geometry_msgs/Twist");
        assert_eq!(
            a,
            json!({"op":"advertise","id":"u/adv/cmd_vel","topic":"/cmd_vel","type":"geometry_msgs/Twist"})
        );
        let s = subscribe("u/sub/ee", "/ee", "geometry_msgs/msg/PoseStamped", 20, 1);
        assert_eq!(s["op"], "subscribe");
        assert_eq!(s["id"], "u/sub/ee");
        assert_eq!(s["type"], "geometry_msgs/msg/PoseStamped");
        assert_eq!(s["throttle_rate"], 20);
        assert_eq!(s["queue_length"], 1);
        let p = publish("u/pub/cmd_vel", "/cmd_vel", json!({}));
        assert_eq!(
            (p["op"].as_str(), p["id"].as_str()),
            (Some("publish"), Some("u/pub/cmd_vel"))
        );
        assert_eq!(
            unadvertise("i", "/t"),
            json!({"op":"unadvertise","id":"i","topic":"/t"})
        );
        assert_eq!(
            unsubscribe("i", "/t"),
            json!({"op":"unsubscribe","id":"i","topic":"/t"})
        );
    }

    #[test]
    fn twist_stamped_and_topic_type_query() {
        let v = BaseVelocity {
            forward: 0.5,
            lateral: 0.0,
            yaw_rate: 0.25,
        };
        let m = twist_stamped(RosVersion::Ros2, "base_link", T, v);
        assert_eq!(m["twist"], twist(v));
        assert_eq!(m["header"]["frame_id"], "base_link");
        assert_eq!(
            m["header"]["stamp"],
            json!({"sec": 1_700_000_000u32, "nanosec": 250_000_000u32})
        );
        assert_eq!(
            twist_stamped(RosVersion::Ros1, "b", T, v)["header"]["seq"],
            0
        );
        assert_eq!(
            MsgType::TwistStamped.name(RosVersion::Ros1),
            "geometry_msgs/TwistStamped"
        );
        assert_eq!(
            topic_type_query("q1", "/cmd_vel"),
            json!({"op":"call_service","id":"q1","service":"/rosapi/topic_type","args":{"topic":"/cmd_vel"}})
        );
    }

    #[test]
    fn twist_json() {
        let t = twist(BaseVelocity {
            forward: 0.5,
            lateral: -0.1,
            yaw_rate: 0.25,
        });
        assert_eq!(
            t,
            json!({"linear":{"x":0.5,"y":-0.1,"z":0.0},"angular":{"x":0.0,"y":0.0,"z":0.25}})
        );
    }

    #[test]
    fn pose_stamped_ros1_stamp_and_frame() {
        let m = pose_stamped(RosVersion::Ros1, "husky_arm_mount", T, &pose());
        let h = &m["header"];
        assert_eq!(
            h["stamp"],
            json!({"secs": 1_700_000_000u32, "nsecs": 250_000_000u32})
        );
        assert_eq!(h["frame_id"], "husky_arm_mount");
        assert_eq!(h["seq"], 0);
        assert_eq!(m["pose"]["position"], json!({"x":0.4,"y":-0.1,"z":0.3}));
        let back = parse_pose_stamped(&m).expect("own output parses");
        assert_eq!(back.frame_id, "husky_arm_mount");
        assert!((back.pose.translation.vector - pose().translation.vector).norm() < 1e-12);
        assert!(back.pose.rotation.angle_to(&pose().rotation) < 1e-12);
    }

    #[test]
    fn pose_stamped_ros2_stamp_and_frame() {
        let m = pose_stamped(RosVersion::Ros2, "mount", T, &pose());
        let h = &m["header"];
        assert_eq!(
            h["stamp"],
            json!({"sec": 1_700_000_000u32, "nanosec": 250_000_000u32})
        );
        assert!(h.get("seq").is_none(), "ROS 2 headers have no seq: {h}");
        assert_eq!(h["frame_id"], "mount");
        let q = &m["pose"]["orientation"];
        let n: f64 = ["x", "y", "z", "w"]
            .iter()
            .map(|k| q[*k].as_f64().expect("number").powi(2))
            .sum();
        assert!((n - 1.0).abs() < 1e-12 && q["w"].as_f64() >= Some(0.0));
    }

    #[test]
    fn ros_time_now_is_wall_clock() {
        let t = RosTime::now();
        assert!(t.secs > 1_600_000_000 && t.nsecs < 1_000_000_000);
    }

    #[test]
    fn parses_incoming_ops() {
        let p = parse_incoming(r#"{"op":"publish","topic":"/ee","msg":{"a":1}}"#).expect("ok");
        assert_eq!(
            p,
            Incoming::Publish {
                topic: "/ee".into(),
                msg: json!({"a":1})
            }
        );
        let s = parse_incoming(
            r#"{"op":"status","level":"error","id":"u/pub/cmd_vel","msg":"unknown topic"}"#,
        )
        .expect("ok");
        assert_eq!(
            s,
            Incoming::Status {
                level: "error".into(),
                id: Some("u/pub/cmd_vel".into()),
                msg: "unknown topic".into()
            }
        );
        assert_eq!(
            parse_incoming(
                r#"{"op":"service_response","id":"q","service":"/rosapi/topic_type","values":{"type":"geometry_msgs/Twist"},"result":true}"#
            ),
            Ok(Incoming::ServiceResponse {
                id: Some("q".into()),
                result: true,
                values: json!({"type": "geometry_msgs/Twist"})
            })
        );
        assert_eq!(
            parse_incoming(r#"{"op":"service_response","values":"no service","result":false}"#),
            Ok(Incoming::ServiceResponse {
                id: None,
                result: false,
                values: json!("no service")
            })
        );
        assert_eq!(
            parse_incoming(r#"{"op":"png"}"#),
            Ok(Incoming::Other { op: "png".into() })
        );
    }

    #[test]
    fn rejects_malformed_frames() {
        for bad in [
            "",
            "not json",
            "[1,2]",
            r#"{"topic":"/x"}"#,
            r#"{"op":7}"#,
            r#"{"op":"publish","msg":{}}"#,
            r#"{"op":"publish","topic":"/x"}"#,
            r#"{"op":"publish","topic":"/x","msg":"text"}"#,
            // Python's json emits NaN literals: not JSON, so rejected as a whole.
            r#"{"op":"publish","topic":"/x","msg":{"x":NaN}}"#,
            r#"{"op":"publish","topic":"/x","msg":{"x":1e999}}"#,
        ] {
            assert!(parse_incoming(bad).is_err(), "accepted {bad:?}");
        }
        let huge = format!(
            r#"{{"op":"publish","topic":"/x","msg":{{"s":"{}"}}}}"#,
            "a".repeat(MAX_INCOMING_BYTES)
        );
        assert!(matches!(parse_incoming(&huge), Err(MsgError::TooLarge(_))));
    }

    fn ros_pose(x: Value, q: [Value; 4]) -> Value {
        json!({
            "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "world"},
            "pose": {"position": {"x": x, "y": 0.0, "z": 1.0},
                     "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
        })
    }

    #[test]
    fn validates_pose_stamped() {
        let one = || Value::from(1.0);
        let zero = || Value::from(0.0);
        let ok = parse_pose_stamped(&ros_pose(one(), [zero(), zero(), zero(), Value::from(2.0)]))
            .expect("valid");
        assert_eq!(ok.frame_id, "world");
        assert!(
            (ok.pose.rotation.coords.norm() - 1.0).abs() < 1e-12,
            "normalised"
        );
        assert_eq!(
            parse_pose_stamped(&ros_pose(one(), [zero(), zero(), zero(), zero()])),
            Err(MsgError::ZeroQuaternion)
        );
        // Non-finite values cannot come from JSON text but can from other producers.
        assert_eq!(
            parse_pose_stamped(&ros_pose(one(), [zero(), zero(), zero(), Value::Null])).map(|_| ()),
            Err(MsgError::Shape {
                msg_type: "geometry_msgs/PoseStamped",
                detail: "invalid type: null, expected f64".into()
            })
        );
        assert!(
            parse_pose_stamped(&ros_pose(Value::from("1"), [zero(), zero(), zero(), one()]))
                .is_err()
        );
        assert!(parse_pose_stamped(&json!({"header": {}})).is_err());
        // A missing header is tolerated (frame ""); ROS 1 stamps parse too.
        let no_header = json!({"pose": {"position": {"x":0,"y":0,"z":0}, "orientation": {"x":0,"y":0,"z":0,"w":1}}});
        assert_eq!(parse_pose_stamped(&no_header).expect("ok").frame_id, "");
        let ros1 = pose_stamped(RosVersion::Ros1, "m", T, &pose());
        assert!(parse_pose_stamped(&ros1).is_ok());
    }

    fn odometry(vx: Value) -> Value {
        json!({
            "header": {"seq": 4, "stamp": {"secs": 1, "nsecs": 2}, "frame_id": "odom"},
            "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": 1.0, "y": 2.0, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                     "covariance": vec![0.0; 36]},
            "twist": {"twist": {"linear": {"x": vx, "y": 0.1, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": -0.3}},
                      "covariance": vec![0.0; 36]},
        })
    }

    #[test]
    fn parses_odometry() {
        let o = parse_odometry(&odometry(Value::from(0.5))).expect("valid");
        assert_eq!(
            o.velocity,
            BaseVelocity {
                forward: 0.5,
                lateral: 0.1,
                yaw_rate: -0.3
            }
        );
        assert_eq!(
            (o.frame_id.as_str(), o.child_frame_id.as_str()),
            ("odom", "base_link")
        );
        assert_eq!(o.pose.translation.vector.x, 1.0);
        assert!(parse_odometry(&odometry(Value::from("fast"))).is_err());
        let mut no_twist = odometry(Value::from(0.5));
        no_twist.as_object_mut().expect("object").remove("twist");
        assert!(parse_odometry(&no_twist).is_err());
        // A PoseStamped is not an Odometry.
        assert!(parse_odometry(&pose_stamped(RosVersion::Ros2, "m", T, &pose())).is_err());
    }
}
