//! The `[[unit]]` sections: each unit's base, arm and (for a real robot) rosbridge connection,
//! and the pose syntax the file uses.

use crate::geometry::{Iso, rotation_rpy, unit_quaternion};
pub use crate::system::BaseKind;
use nalgebra::{Translation3, UnitQuaternion};
use serde::Deserialize;
use std::path::PathBuf;

/// One unit: an arm with or without a base, or a base with no arm (`[[unit]]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitConfig {
    /// Stable id used in part ids (`<id>.arm`, `<id>.base`): letters, digits, `_` and `-`.
    pub id: String,
    /// Human-readable description. Default: the id.
    #[serde(default)]
    pub label: Option<String>,
    /// The mobile base, if any.
    #[serde(default)]
    pub base: Option<BaseConfig>,
    /// The arm, if any.
    #[serde(default)]
    pub arm: Option<ArmConfig>,
    /// Drive this unit's robot through rosbridge instead of the simulator.
    #[serde(default)]
    pub rosbridge: Option<RosbridgeConfig>,
}

/// A mobile base (`[unit.base]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseConfig {
    /// "holonomic", "skid_steer" or "legged".
    pub kind: BaseKind,
    /// Length, width, height of the body, metres (drawn as a box). Default [0.6, 0.4, 0.3].
    #[serde(default = "default_base_size")]
    pub size: [f64; 3],
    /// Largest forward, lateral (m/s) and yaw (rad/s) speeds. Default [1.0, 1.0, 1.5].
    #[serde(default = "default_base_max_velocity")]
    pub max_velocity: [f64; 3],
    /// Largest forward, lateral (m/s²) and yaw (rad/s²) accelerations. Default [1.0, 1.0, 2.0].
    #[serde(default = "default_base_max_accel")]
    pub max_accel: [f64; 3],
    /// Motion capture: where the tracked rigid body's frame sits on the base, i.e.
    /// `base_from_body`. The base pose is `world_from_body * inverse(base_from_body)`.
    /// Default identity (markers centred on the base centre).
    #[serde(default)]
    pub base_from_body: PoseConfig,
    /// NatNet: the Motive rigid-body name that tracks this base. Default: the unit id.
    #[serde(default)]
    pub rigid_body: Option<String>,
    /// NatNet: the Motive streaming id, used instead of the name when given.
    #[serde(default)]
    pub rigid_body_id: Option<i32>,
    /// How the base responds to velocity commands: what the controller's predictions use.
    #[serde(default)]
    pub dynamics: DynamicsConfig,
    /// Simulation of this base.
    #[serde(default)]
    pub sim: SimBaseConfig,
}

/// How a base responds to its velocity commands (`[unit.base.dynamics]`): the parameters the
/// controller predicts a base's motion and its stopping distance with. Measure them on the
/// robot (a step response of its velocity command: the time until it starts to move is the
/// delay, the time it then takes to reach 63 % of the commanded speed the time constant).
/// Every field is optional: for a simulated base the default is the simulator's own value
/// (`[unit.base.sim]`), for a real one a conservative value for its kind.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicsConfig {
    /// Command transport delay, seconds. Default: simulated, as `[unit.base.sim]`; real, 0.03
    /// (0.1 legged).
    pub delay_s: Option<f64>,
    /// First-order lag of the velocity behind the command, seconds. Default: simulated, as
    /// `[unit.base.sim]`; real, 0.1 (0.3 legged).
    pub time_constant_s: Option<f64>,
    /// Largest fraction by which the achieved speed may differ from the command: the limits
    /// keep that much room. Default 0.05 (0.1 legged).
    pub speed_tolerance: Option<f64>,
    /// Sideways gait sway amplitude at full speed, metres (legged). Default: simulated, as
    /// `[unit.base.sim]`; real legged, 0.02; others 0.
    pub gait_sway_m: Option<f64>,
    /// Gait frequency, Hz (legged). Default: simulated, as `[unit.base.sim]`; real, 3.
    pub gait_hz: Option<f64>,
    /// The base's own deceleration limit (its driver's), forward, lateral m/s², yaw rad/s²:
    /// the stop predictions then brake no faster. Default: simulated, none (the simulator's
    /// bases brake with their lag alone); real, `max_accel`.
    pub max_decel: Option<[f64; 3]>,
}

fn default_base_size() -> [f64; 3] {
    [0.6, 0.4, 0.3]
}
fn default_base_max_velocity() -> [f64; 3] {
    [1.0, 1.0, 1.5]
}
fn default_base_max_accel() -> [f64; 3] {
    [1.0, 1.0, 2.0]
}

/// Simulation parameters of a base (`[unit.base.sim]`).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimBaseConfig {
    /// Initial pose in the world (`p`, and `rpy_deg` or `q`). Default: origin.
    pub initial: PoseConfig,
    /// First-order lag of the velocity behind its command, seconds. Default 0.05 (0.25 legged).
    pub time_constant_s: Option<f64>,
    /// Command transport delay, seconds. Default 0 (0.06 legged).
    pub delay_s: Option<f64>,
    /// Gait frequency while walking, Hz (legged only). Default 2.5.
    pub gait_hz: Option<f64>,
    /// Lateral sway amplitude while walking at full speed, metres (legged only). Default 0.02.
    pub gait_sway_m: Option<f64>,
    /// Systematic error of the achieved speed: 0.05 means 5 % faster than commanded. Default 0
    /// (0.06 legged), a cause of the paper's open-loop follower drift.
    pub speed_error: Option<f64>,
}

/// An arm (`[unit.arm]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Human-readable arm model, e.g. "Kinova Jaco 7-DoF".
    #[serde(default)]
    pub label: Option<String>,
    /// Mount frame on the base (`base_from_mount`); required when the unit has a base.
    #[serde(default)]
    pub base_from_mount: Option<PoseConfig>,
    /// Mount frame in the world (`world_from_mount`); required for a fixed arm (no base).
    #[serde(default)]
    pub world_from_mount: Option<PoseConfig>,
    /// Reach model in the mount frame.
    pub reach: ReachConfig,
    /// Largest end-effector speed, m/s. Default 0.25.
    #[serde(default = "default_arm_speed")]
    pub max_speed: f64,
    /// Largest end-effector angular speed, rad/s. Default 1.0.
    #[serde(default = "default_arm_angular_speed")]
    pub max_angular_speed: f64,
    /// Reach shell drawing and link drawing: a few joints from mount to EE, for the 3D view only.
    #[serde(default)]
    pub dof: Option<u32>,
    /// Simulation of this arm.
    #[serde(default)]
    pub sim: SimArmConfig,
    /// Its gripper, if it has one the console opens and closes.
    #[serde(default)]
    pub gripper: Option<GripperConfig>,
}

/// An arm's gripper (`[unit.arm.gripper]`). A simulated arm's gripper takes `close_time_s` and
/// `start_closed`; a rosbridge arm's takes the topic keys. Every key is optional except a
/// rosbridge gripper's `topic`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// Simulator: seconds from fully open to closed (and from closed to open). Default 0.5.
    #[serde(default)]
    pub close_time_s: Option<f64>,
    /// Simulator: the gripper starts closed (on the object) instead of open. Default false.
    #[serde(default)]
    pub start_closed: Option<bool>,
    /// rosbridge: the command topic, e.g. "/gripper/command". Required for a rosbridge arm.
    #[serde(default)]
    pub topic: Option<String>,
    /// rosbridge: the message type of `topic`: "float64" (std_msgs/Float64, the opening in
    /// metres; default), "bool" (std_msgs/Bool, true = closed) or "gripper_command"
    /// (control_msgs/GripperCommand: `position` the opening in metres, `max_effort`).
    #[serde(default, rename = "type")]
    pub msg_type: Option<GripperMsgType>,
    /// rosbridge: the opening that means open, metres (float64, gripper_command). Default 0.08.
    #[serde(default)]
    pub open_m: Option<f64>,
    /// rosbridge: the opening that means closed, metres (float64, gripper_command). Default 0.
    #[serde(default)]
    pub closed_m: Option<f64>,
    /// rosbridge, gripper_command: the `max_effort` sent with each command, newtons. Default 20.
    #[serde(default)]
    pub max_effort: Option<f64>,
    /// rosbridge: a topic the gripper reports its state on (optional). Without one the console
    /// takes the gripper to do what it was told, and says its state is not reported.
    #[serde(default)]
    pub state_topic: Option<String>,
    /// rosbridge: the message type of `state_topic`: "float64" (std_msgs/Float64, the opening
    /// in metres) or "bool" (std_msgs/Bool, true = closed). Default "bool" with `type = "bool"`,
    /// else "float64".
    #[serde(default)]
    pub state_type: Option<GripperStateType>,
    /// rosbridge, float64 state: an opening at or below this counts as closed (a gripper stops
    /// on the object before it is fully closed), metres. Default `closed_m` plus 10 % of the
    /// range.
    #[serde(default)]
    pub closed_below_m: Option<f64>,
    /// rosbridge, float64 state: an opening at or above this counts as open, metres. Default
    /// `open_m` less 10 % of the range.
    #[serde(default)]
    pub open_above_m: Option<f64>,
}

/// The message type of a rosbridge gripper's command topic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperMsgType {
    /// std_msgs/Float64: the opening, metres (`open_m` or `closed_m`).
    #[default]
    Float64,
    /// std_msgs/Bool: true = closed.
    Bool,
    /// control_msgs/GripperCommand: `position` (the opening, metres) and `max_effort`.
    GripperCommand,
}

/// The message type of a rosbridge gripper's state topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperStateType {
    /// std_msgs/Float64: the opening, metres.
    Float64,
    /// std_msgs/Bool: true = closed.
    Bool,
}

fn default_arm_speed() -> f64 {
    0.25
}
fn default_arm_angular_speed() -> f64 {
    1.0
}

/// Reach model (`[unit.arm.reach]`), in the mount frame: a spherical shell about the shoulder
/// cut by a height range.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachConfig {
    /// Shoulder point in the mount frame, metres. Default [0, 0, 0].
    #[serde(default)]
    pub shoulder: [f64; 3],
    /// Smallest distance of the EE from the shoulder, metres. Default 0.
    #[serde(default)]
    pub min_radius: f64,
    /// Largest distance of the EE from the shoulder, metres.
    pub max_radius: f64,
    /// Lowest EE height in the mount frame, metres. Default -max_radius.
    #[serde(default)]
    pub z_min: Option<f64>,
    /// Highest EE height in the mount frame, metres. Default +max_radius.
    #[serde(default)]
    pub z_max: Option<f64>,
}

/// Simulation parameters of an arm (`[unit.arm.sim]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimArmConfig {
    /// Initial end effector pose in the mount frame (`mount_from_ee`). Default: 0.4 m ahead of
    /// the shoulder at shoulder height, tool pointing forward.
    pub initial_ee: Option<PoseConfig>,
    /// Time constant of the EE's convergence on its target, seconds. Default 0.04.
    pub time_constant_s: f64,
}

impl Default for SimArmConfig {
    fn default() -> Self {
        SimArmConfig {
            initial_ee: None,
            time_constant_s: 0.04,
        }
    }
}

/// A pose in a config file: position `p` (metres) and either `rpy_deg` (roll, pitch, yaw in
/// degrees, extrinsic x-y-z) or `q` (quaternion x, y, z, w). Both absent means no rotation.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Position, metres. Default [0, 0, 0].
    #[serde(default)]
    pub p: [f64; 3],
    /// Roll, pitch, yaw in degrees.
    #[serde(default)]
    pub rpy_deg: Option<[f64; 3]>,
    /// Quaternion [x, y, z, w] (normalised on load).
    #[serde(default)]
    pub q: Option<[f64; 4]>,
}

impl PoseConfig {
    /// The pose, or a message saying what is wrong with it.
    pub fn to_iso(&self) -> Result<Iso, String> {
        if !self.p.iter().all(|v| v.is_finite()) {
            return Err("position `p` must be finite".into());
        }
        let rotation = match (self.rpy_deg, self.q) {
            (Some(_), Some(_)) => return Err("give either `rpy_deg` or `q`, not both".into()),
            (Some(rpy), None) => {
                if !rpy.iter().all(|v| v.is_finite()) {
                    return Err("`rpy_deg` must be finite".into());
                }
                let r = rpy.map(f64::to_radians);
                rotation_rpy(r[0], r[1], r[2])
            }
            (None, Some(q)) => unit_quaternion(q)
                .ok_or("`q` must be a finite, non-zero quaternion [x, y, z, w]")?,
            (None, None) => UnitQuaternion::identity(),
        };
        Ok(Iso::from_parts(
            Translation3::new(self.p[0], self.p[1], self.p[2]),
            rotation,
        ))
    }
}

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
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RosbridgeConfig {
    /// WebSocket URL of the robot's rosbridge server: "ws://192.168.0.20:9090", or
    /// "wss://robot.lab.example:9090" for a bridge behind TLS.
    pub url: String,
    /// With a `wss://` URL: a PEM file of the certificate authorities to trust besides the
    /// system's (e.g. the lab's own CA, or the bridge's self-signed certificate). A relative path
    /// is taken from the config file's folder. Default: the built-in web roots only.
    #[serde(default)]
    pub ca_file: Option<PathBuf>,
    /// 1 or 2.
    pub ros_version: RosVersion,
    /// Base velocity command topic, e.g. "/cmd_vel". Required with a base.
    #[serde(default)]
    pub cmd_vel_topic: Option<String>,
    /// Message type of `cmd_vel_topic`: "twist" (geometry_msgs/Twist, default) or
    /// "twist_stamped" (geometry_msgs/TwistStamped, as ROS 2 Jazzy's navigation and many newer
    /// drivers take; needs `cmd_vel_frame`).
    #[serde(default)]
    pub cmd_vel_type: CmdVelType,
    /// `header.frame_id` of TwistStamped base commands, e.g. "base_link". Required with
    /// `cmd_vel_type = "twist_stamped"`.
    #[serde(default)]
    pub cmd_vel_frame: Option<String>,
    /// Arm EE target topic (geometry_msgs/PoseStamped in the mount frame). Required with an arm.
    #[serde(default)]
    pub ee_target_topic: Option<String>,
    /// `frame_id` of the EE targets and of the expected EE feedback. Default "<unit>_arm_mount".
    #[serde(default)]
    pub mount_frame: Option<String>,
    /// EE pose feedback topic (geometry_msgs/PoseStamped, mount frame). Required with an arm.
    #[serde(default)]
    pub ee_pose_topic: Option<String>,
    /// Odometry topic (nav_msgs/Odometry): shown in the UI, watched for freshness (the base's
    /// link is down while it is stale), and with `localise_from = "odometry"` the base's pose.
    #[serde(default)]
    pub odom_topic: Option<String>,
    /// Localisation pose topic (geometry_msgs/PoseStamped in the world frame, as published by
    /// mocap4ros2 or vrpn_mocap), used when `[localisation] source = "ros"` and
    /// `localise_from = "pose_topic"`.
    #[serde(default)]
    pub pose_topic: Option<String>,
    /// With `[localisation] source = "ros"`: what localises this base, "pose_topic" (default:
    /// a world-frame pose, e.g. motion capture through ROS) or "odometry" (`odom_topic`, anchored
    /// to the world at `odom_start`: relative, so it drifts, and the console says so).
    #[serde(default)]
    pub localise_from: LocaliseFrom,
    /// With `localise_from = "odometry"`: where the base stands in the world
    /// (`world_from_base`) when its first odometry message arrives; the odometry is anchored
    /// there. Required with odometry localisation.
    #[serde(default)]
    pub odom_start: Option<PoseConfig>,
    /// Feedback older than this marks the robot's link down (cooperative motion freezes), seconds.
    /// Default 0.5.
    #[serde(default = "default_feedback_timeout")]
    pub feedback_timeout_s: f64,
    /// Throttle for feedback subscriptions, milliseconds (0 = every message). Default 0.
    #[serde(default)]
    pub throttle_ms: u32,
    /// Rate at which the latest command is republished while it stays the same, Hz; a change to
    /// or from zero goes out at once, whatever the rate. Default 50 (kind to the Python bridge).
    #[serde(default = "default_publish_rate")]
    pub publish_rate_hz: f64,
    /// First wait before reconnecting after a failure, seconds; it doubles on each failure up to
    /// `reconnect_max_s`. The same backoff paces the retries of a refused advertisement or
    /// subscription. Default 0.25.
    #[serde(default = "default_reconnect_min")]
    pub reconnect_min_s: f64,
    /// Longest wait between reconnection (and re-announcement) attempts, seconds. Default 5.
    #[serde(default = "default_reconnect_max")]
    pub reconnect_max_s: f64,
}

/// The message type of a base's velocity command topic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CmdVelType {
    /// geometry_msgs/Twist.
    #[default]
    Twist,
    /// geometry_msgs/TwistStamped (header frame `cmd_vel_frame`).
    TwistStamped,
}

/// What localises a ROS base under `[localisation] source = "ros"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocaliseFrom {
    /// `pose_topic`: a world-frame PoseStamped.
    #[default]
    PoseTopic,
    /// `odom_topic` anchored at `odom_start`: relative, drifting.
    Odometry,
}

fn default_publish_rate() -> f64 {
    50.0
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

impl RosbridgeConfig {
    /// The `frame_id` of EE targets and EE feedback: `mount_frame`, or `<unit>_arm_mount`.
    pub fn mount_frame_for(&self, unit_id: &str) -> String {
        self.mount_frame
            .clone()
            .unwrap_or_else(|| format!("{unit_id}_arm_mount"))
    }
}
