//! ROS robots through rosbridge v2: configuration of one robot's connection (`[unit.rosbridge]`).

use serde::Deserialize;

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
}

fn default_feedback_timeout() -> f64 {
    0.5
}
