//! ROS robots through rosbridge v2: configuration of one robot's connection (`[unit.rosbridge]`),
//! its validation, and the adapter built from it.
//!
//! One unit with a `[unit.rosbridge]` section is one [`RosRobot`]: one WebSocket to that robot's
//! rosbridge server (JSON, [`protocol`]), kept open and re-opened by a background task
//! ([`connection`]), and split into the capability halves the control loop drives
//! ([`RosBase`], [`RosArm`]) plus, with `[localisation] source = "ros"`, a [`RosPoses`] source
//! built from the pose topics of every base's unit.

pub mod connection;
pub mod protocol;
pub mod robot;

pub use robot::{RosArm, RosBase, RosPoses, RosRobot};

use crate::config::UnitConfig;
use serde::Deserialize;
use std::fmt;

/// Which ROS the bridge runs: decides type names and stamp fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum RosVersion {
    /// ROS 1: `geometry_msgs/Twist`, stamps `{secs, nsecs}`.
    Ros1,
    /// ROS 2: `geometry_msgs/msg/Twist`, stamps `{sec, nanosec}`.
    Ros2,
}

impl TryFrom<u8> for RosVersion {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            1 => Ok(RosVersion::Ros1),
            2 => Ok(RosVersion::Ros2),
            _ => Err(format!("ros_version must be 1 or 2, got {v}")),
        }
    }
}

impl From<RosVersion> for u8 {
    fn from(v: RosVersion) -> u8 {
        match v {
            RosVersion::Ros1 => 1,
            RosVersion::Ros2 => 2,
        }
    }
}

/// One robot's rosbridge connection (`[unit.rosbridge]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosbridgeConfig {
    /// WebSocket URL of the robot's rosbridge server, e.g. "ws://192.168.0.20:9090".
    pub url: String,
    /// 1 or 2.
    pub ros_version: RosVersion,
    /// Base velocity command topic (geometry_msgs/Twist), e.g. "/cmd_vel". Required with a base.
    #[serde(default)]
    pub cmd_vel_topic: Option<String>,
    /// Arm EE target topic (geometry_msgs/PoseStamped in the mount frame). Required with an arm.
    #[serde(default)]
    pub ee_target_topic: Option<String>,
    /// `frame_id` of the EE targets and of the expected EE feedback. Default "<unit>_arm_mount".
    #[serde(default)]
    pub mount_frame: Option<String>,
    /// EE pose feedback topic (geometry_msgs/PoseStamped, mount frame). Required with an arm.
    #[serde(default)]
    pub ee_pose_topic: Option<String>,
    /// Optional odometry topic (nav_msgs/Odometry), shown in the UI.
    #[serde(default)]
    pub odom_topic: Option<String>,
    /// Localisation pose topic (geometry_msgs/PoseStamped in the world frame, as published by
    /// mocap4ros2 or vrpn_mocap), used when `[localisation] source = "ros"`.
    #[serde(default)]
    pub pose_topic: Option<String>,
    /// Feedback older than this marks the robot's link down (cooperative motion freezes), seconds.
    /// Default 0.5.
    #[serde(default = "default_feedback_timeout")]
    pub feedback_timeout_s: f64,
    /// Throttle for feedback subscriptions, milliseconds (0 = every message). Default 0.
    #[serde(default)]
    pub throttle_ms: u32,
    /// Rate at which the latest command is published, Hz. Default: the control rate.
    #[serde(default)]
    pub publish_rate_hz: Option<f64>,
    /// First wait before reconnecting after a failure, seconds; it doubles on each failure up to
    /// `reconnect_max_s`. Default 0.25.
    #[serde(default = "default_reconnect_min")]
    pub reconnect_min_s: f64,
    /// Longest wait between reconnection attempts, seconds. Default 5.
    #[serde(default = "default_reconnect_max")]
    pub reconnect_max_s: f64,
}

fn default_feedback_timeout() -> f64 {
    0.5
}
fn default_reconnect_min() -> f64 {
    0.25
}
fn default_reconnect_max() -> f64 {
    5.0
}

/// Which capabilities the unit of a rosbridge section has: decides the topics it needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RobotParts {
    /// The unit has a mobile base (needs `cmd_vel_topic`).
    pub base: bool,
    /// The unit has an arm (needs `ee_target_topic` and `ee_pose_topic`).
    pub arm: bool,
}

impl RobotParts {
    /// The parts of a configured unit.
    pub fn of(unit: &UnitConfig) -> Self {
        RobotParts {
            base: unit.base.is_some(),
            arm: unit.arm.is_some(),
        }
    }
}

/// One problem with a `[unit.rosbridge]` section.
#[derive(Clone, Debug, PartialEq)]
pub struct RosConfigIssue {
    /// Id of the unit.
    pub unit: String,
    /// Key inside `[unit.rosbridge]` (e.g. "cmd_vel_topic"), or "rosbridge" for the section.
    pub field: &'static str,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for RosConfigIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field == "rosbridge" {
            write!(f, "unit `{}`: rosbridge: {}", self.unit, self.message)
        } else {
            write!(
                f,
                "unit `{}`: rosbridge.{}: {}",
                self.unit, self.field, self.message
            )
        }
    }
}

/// Every problem found in one or more `[unit.rosbridge]` sections.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct RosConfigError {
    /// The problems, in the order found.
    pub issues: Vec<RosConfigIssue>,
}

impl fmt::Display for RosConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.issues.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{issue}")?;
        }
        Ok(())
    }
}

impl RosbridgeConfig {
    /// The `frame_id` of EE targets and EE feedback: `mount_frame`, or `<unit>_arm_mount`.
    pub fn mount_frame_for(&self, unit_id: &str) -> String {
        self.mount_frame
            .clone()
            .unwrap_or_else(|| format!("{unit_id}_arm_mount"))
    }

    /// The command publishing rate: `publish_rate_hz`, or the control rate.
    pub fn publish_rate(&self, control_rate_hz: f64) -> f64 {
        self.publish_rate_hz.unwrap_or(control_rate_hz)
    }

    /// Checks the section for a unit with `parts`: every topic the unit needs is given, no topic
    /// is given for a part the unit lacks, names and numbers are sane. Lists every problem.
    pub fn validate(&self, unit_id: &str, parts: RobotParts) -> Result<(), RosConfigError> {
        let mut issues = Vec::new();
        let mut issue = |field: &'static str, message: String| {
            issues.push(RosConfigIssue {
                unit: unit_id.to_string(),
                field,
                message,
            })
        };
        if let Err(e) = check_url(&self.url) {
            issue("url", e);
        }
        // Topics of a part: (field, topic, the unit has the part, part, example if required).
        let per_part = [
            (
                "cmd_vel_topic",
                &self.cmd_vel_topic,
                parts.base,
                "base",
                Some("/cmd_vel"),
            ),
            (
                "ee_target_topic",
                &self.ee_target_topic,
                parts.arm,
                "arm",
                Some("/ee_target"),
            ),
            (
                "ee_pose_topic",
                &self.ee_pose_topic,
                parts.arm,
                "arm",
                Some("/ee_pose"),
            ),
            ("odom_topic", &self.odom_topic, parts.base, "base", None),
            ("pose_topic", &self.pose_topic, parts.base, "base", None),
        ];
        for (field, topic, has_part, part, required) in per_part {
            match (topic, has_part, required) {
                (None, true, Some(example)) => {
                    let article = if part == "arm" { "an" } else { "a" };
                    issue(
                        field,
                        format!(
                            "required: the unit has {article} {part}; give its topic, e.g. \"{example}\""
                        ),
                    )
                }
                (Some(_), false, _) => {
                    issue(field, format!("the unit has no {part}; remove this topic"))
                }
                _ => {}
            }
        }
        let topics = [
            ("cmd_vel_topic", &self.cmd_vel_topic),
            ("ee_target_topic", &self.ee_target_topic),
            ("ee_pose_topic", &self.ee_pose_topic),
            ("odom_topic", &self.odom_topic),
            ("pose_topic", &self.pose_topic),
        ];
        for (i, (field, topic)) in topics.iter().enumerate() {
            let Some(topic) = topic else { continue };
            if let Err(e) = check_name(topic, true) {
                issue(field, e);
            } else if let Some((other, _)) = topics[..i]
                .iter()
                .find(|(_, t)| t.as_deref() == Some(topic.as_str()))
            {
                issue(
                    field,
                    format!("`{topic}` is also `{other}`; each topic carries one kind of message"),
                );
            }
        }
        if let Some(frame) = &self.mount_frame
            && let Err(e) = check_name(frame, false)
        {
            issue("mount_frame", e);
        }
        let t = self.feedback_timeout_s;
        if !(t.is_finite() && t > 0.0 && t <= 10.0) {
            issue(
                "feedback_timeout_s",
                format!("must be > 0 and <= 10 seconds (got {t})"),
            );
        } else if f64::from(self.throttle_ms) / 1000.0 >= t {
            issue(
                "throttle_ms",
                format!(
                    "{} ms throttles feedback below the feedback timeout ({t} s): the link would never be up",
                    self.throttle_ms
                ),
            );
        }
        if let Some(r) = self.publish_rate_hz
            && !(r.is_finite() && (1.0..=1000.0).contains(&r))
        {
            issue(
                "publish_rate_hz",
                format!("must be between 1 and 1000 Hz (got {r})"),
            );
        }
        let (lo, hi) = (self.reconnect_min_s, self.reconnect_max_s);
        if !(lo.is_finite() && lo > 0.0 && lo <= 60.0) {
            issue(
                "reconnect_min_s",
                format!("must be > 0 and <= 60 seconds (got {lo})"),
            );
        }
        if !(hi.is_finite() && hi >= lo && hi <= 600.0) {
            issue(
                "reconnect_max_s",
                format!("must be at least reconnect_min_s ({lo}) and <= 600 seconds (got {hi})"),
            );
        }
        if issues.is_empty() {
            Ok(())
        } else {
            Err(RosConfigError { issues })
        }
    }
}

/// A `ws://host:port` URL the client can dial.
fn check_url(url: &str) -> Result<(), String> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    if url.starts_with("wss://") {
        return Err(format!(
            "`{url}`: wss:// (TLS) is not supported by this build; use ws:// (e.g. through a tunnel)"
        ));
    }
    if !url.starts_with("ws://") {
        return Err(format!(
            "`{url}` must be a WebSocket URL such as \"ws://192.168.0.20:9090\""
        ));
    }
    url.into_client_request()
        .map(|_| ())
        .map_err(|e| format!("`{url}` is not a valid URL: {e}"))
}

/// A ROS graph name (`topic`) or a frame id: letters, digits, `_`, `/` (and `~` for topics).
fn check_name(name: &str, topic: bool) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '/' || (topic && c == '~');
    match name.chars().find(|c| !ok(*c)) {
        Some(c) => Err(format!(
            "`{name}` contains {c:?}; use letters, digits, `_` and `/`"
        )),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOTH: RobotParts = RobotParts {
        base: true,
        arm: true,
    };

    fn section(text: &str) -> RosbridgeConfig {
        toml::from_str(text).expect("parses")
    }

    #[test]
    fn defaults_and_derived_values() {
        let c =
            section("url = \"ws://10.0.0.2:9090\"\nros_version = 1\ncmd_vel_topic = \"/cmd_vel\"");
        assert_eq!(c.feedback_timeout_s, 0.5);
        assert_eq!((c.throttle_ms, c.publish_rate_hz), (0, None));
        assert_eq!((c.reconnect_min_s, c.reconnect_max_s), (0.25, 5.0));
        assert_eq!(c.mount_frame_for("husky"), "husky_arm_mount");
        assert_eq!(c.publish_rate(250.0), 250.0);
        let parts = RobotParts {
            base: true,
            arm: false,
        };
        assert_eq!(c.validate("husky", parts), Ok(()));
        assert!(toml::from_str::<RosbridgeConfig>("url = \"ws://h:1\"\nros_version = 3").is_err());
        assert!(
            toml::from_str::<RosbridgeConfig>(
                "url = \"ws://h:1\"\nros_version = 1\ncmd_vel = \"/c\""
            )
            .is_err(),
            "unknown fields are refused"
        );
    }

    #[test]
    fn missing_topics_name_unit_and_field() {
        let c = section("url = \"ws://10.0.0.2:9090\"\nros_version = 2");
        let err = c.validate("husky", BOTH).expect_err("topics missing");
        let fields: Vec<&str> = err.issues.iter().map(|i| i.field).collect();
        assert_eq!(
            fields,
            ["cmd_vel_topic", "ee_target_topic", "ee_pose_topic"]
        );
        assert!(err.issues.iter().all(|i| i.unit == "husky"));
        let text = err.to_string();
        assert!(
            text.contains("unit `husky`: rosbridge.cmd_vel_topic: required: the unit has a base"),
            "{text}"
        );
        assert!(
            text.contains("rosbridge.ee_pose_topic: required: the unit has an arm"),
            "{text}"
        );
    }

    #[test]
    fn refuses_bad_values() {
        let c = section(
            r#"
url = "http://10.0.0.2:9090"
ros_version = 1
cmd_vel_topic = "/cmd vel"
ee_target_topic = "/ee"
ee_pose_topic = "/ee"
mount_frame = ""
feedback_timeout_s = 0.2
throttle_ms = 300
publish_rate_hz = 0
reconnect_min_s = 2
reconnect_max_s = 1
"#,
        );
        let err = c.validate("dingo", BOTH).expect_err("invalid");
        let fields: Vec<&str> = err.issues.iter().map(|i| i.field).collect();
        assert_eq!(
            fields,
            [
                "url",
                "cmd_vel_topic",
                "ee_pose_topic",
                "mount_frame",
                "throttle_ms",
                "publish_rate_hz",
                "reconnect_max_s"
            ],
            "{err}"
        );
        let wss = section("url = \"wss://h:9090\"\nros_version = 1");
        let parts = RobotParts {
            base: false,
            arm: false,
        };
        let msg = wss.validate("u", parts).expect_err("wss").to_string();
        assert!(
            msg.contains("rosbridge.url") && msg.contains("wss://"),
            "{msg}"
        );
        let nan = section("url = \"ws://h:9090\"\nros_version = 1\nfeedback_timeout_s = nan");
        assert_eq!(
            nan.validate("u", parts).expect_err("nan").issues[0].field,
            "feedback_timeout_s"
        );
    }

    #[test]
    fn topics_for_absent_parts_are_refused() {
        let c = section(
            "url = \"ws://h:9090\"\nros_version = 1\ncmd_vel_topic = \"/cmd_vel\"\nee_target_topic = \"/t\"\nee_pose_topic = \"/p\"",
        );
        let arm_only = RobotParts {
            base: false,
            arm: true,
        };
        let err = c.validate("arm1", arm_only).expect_err("no base");
        assert_eq!(err.issues.len(), 1);
        let odom = section(
            "url = \"ws://h:9090\"\nros_version = 1\nodom_topic = \"/odom\"\npose_topic = \"/p\"",
        );
        let fixed = odom
            .validate("arm1", arm_only)
            .expect_err("no base")
            .to_string();
        assert!(
            fixed.contains("rosbridge.odom_topic: the unit has no base")
                && fixed.contains("rosbridge.pose_topic"),
            "{fixed}"
        );
        assert_eq!(
            err.issues[0].to_string(),
            "unit `arm1`: rosbridge.cmd_vel_topic: the unit has no base; remove this topic"
        );
    }
}
