//! The TOML configuration file: its format, its defaults, and errors that name file, line and field.
//!
//! A config describes one system (its units, arms and bases, paper section 2) and how the console
//! runs it (control rates, speeds, follower gains, back ends). Every struct denies unknown fields
//! so a typo is an error, not a silently ignored setting. Every default is documented on its field
//! and in the README. Semantic validation (at least two arms, positive radii, ...) happens when the
//! [`crate::system::System`] is built; both kinds of error come back as a [`ConfigError`] that
//! points at the offending line.

use crate::geometry::{Iso, rotation_rpy};
use nalgebra::{Translation3, UnitQuaternion};
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// The whole configuration file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// What the system is called in the UI. Default: the file name.
    #[serde(default)]
    pub name: Option<String>,
    /// Control-loop settings.
    #[serde(default)]
    pub control: ControlConfig,
    /// HTTP/WebSocket server settings.
    #[serde(default)]
    pub server: ServerConfig,
    /// Where base poses come from.
    #[serde(default)]
    pub localisation: LocalisationConfig,
    /// The embedded simulator (drives every unit without a `rosbridge` section).
    #[serde(default)]
    pub simulator: SimulatorConfig,
    /// A gamepad plugged into the server machine (gilrs).
    #[serde(default)]
    pub gamepad: GamepadConfig,
    /// The units of the system, in the order that numbers them (arm and base indices follow it).
    #[serde(default, rename = "unit")]
    pub units: Vec<UnitConfig>,
}

/// Control-loop settings (`[control]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Control loop rate in Hz, 1 to 1000. Default 250.
    pub rate_hz: f64,
    /// An operator command older than this counts as zero (watchdog), seconds. Default 0.2.
    pub watchdog_s: f64,
    /// A base pose older than this is stale: cooperative motion freezes, seconds. Default 0.25.
    pub localisation_timeout_s: f64,
    /// In the stop prediction that limits every cooperative step, how long the requested step
    /// is assumed to go on before every base brakes, seconds (0: one tick). Longer is more
    /// cautious. Default 0.1.
    pub reach_lookahead_s: f64,
    /// Extrapolate each base pose from its capture time to now with the base's commanded
    /// velocity, so localisation latency does not strain the object. Default true.
    pub extrapolate_localisation: bool,
    /// Axes of the object's translation in group 4: "world" or "local" (the object's). Default "world".
    pub object_translation_axes: crate::geometry::AxesFrame,
    /// Axes of the object's rotation in group 4: "local" (about the object's own axes) or "world".
    /// Default "local".
    pub object_rotation_axes: crate::geometry::AxesFrame,
    /// Speeds at full stick deflection.
    pub speeds: SpeedConfig,
    /// How follower bases keep formation in groups 5 and 6.
    pub follower: FollowerConfig,
    /// Margins of the predictive limits.
    pub limits: LimitsConfig,
    /// The measured strain guard.
    pub strain: StrainConfig,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            rate_hz: 250.0,
            watchdog_s: 0.2,
            localisation_timeout_s: 0.25,
            reach_lookahead_s: 0.1,
            extrapolate_localisation: true,
            object_translation_axes: crate::geometry::AxesFrame::World,
            object_rotation_axes: crate::geometry::AxesFrame::Local,
            speeds: SpeedConfig::default(),
            follower: FollowerConfig::default(),
            limits: LimitsConfig::default(),
            strain: StrainConfig::default(),
        }
    }
}

/// Speeds at full stick deflection (`[control.speeds]`); each axis of the command in [-1, 1]
/// multiplies one of these.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedConfig {
    /// Group 1, end-effector translation, m/s. Default 0.10.
    pub arm_linear: f64,
    /// Group 1, end-effector rotation, rad/s. Default 0.5.
    pub arm_angular: f64,
    /// Group 4, object translation, m/s. Default 0.08.
    pub object_linear: f64,
    /// Group 4, object rotation, rad/s. Default 0.3.
    pub object_angular: f64,
    /// Base forward and lateral speed, m/s (further capped by each base's own limit). Default 0.3.
    pub base_linear: f64,
    /// Base yaw rate, rad/s (further capped by each base's own limit). Default 0.4.
    pub base_angular: f64,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        SpeedConfig {
            arm_linear: 0.10,
            arm_angular: 0.5,
            object_linear: 0.08,
            object_angular: 0.3,
            base_linear: 0.3,
            base_angular: 0.4,
        }
    }
}

/// Which law drives follower bases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FollowerLaw {
    /// Feed-forward of the leader's rigid-body velocity plus PI feedback on the measured pose
    /// error (a unicycle tracking law for skid-steer bases). The default.
    ClosedLoop,
    /// The paper's follower: the leader's velocity carried to the follower, no feedback.
    /// Kept as the baseline for benchmarks.
    OpenLoop,
}

/// Follower gains (`[control.follower]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerConfig {
    /// "closed_loop" (default) or "open_loop" (the paper's baseline).
    pub law: FollowerLaw,
    /// Proportional gain on the (predicted) position error, 1/s. Default 2.5.
    pub kp: f64,
    /// Integral gain on position error, 1/s². Default 1.0.
    pub ki: f64,
    /// Proportional gain on heading error, 1/s. Default 2.5.
    pub kp_yaw: f64,
    /// Integral gain on heading error, 1/s². Default 1.0.
    pub ki_yaw: f64,
    /// Saturation of each integral term's contribution, m/s (rad/s for yaw). Default 0.1.
    pub integral_limit: f64,
    /// Unicycle law (skid-steer followers): gain on the lateral error, rad/m². Default 4.0.
    pub unicycle_ky: f64,
    /// Unicycle law: gain on the heading error, 1/m. Default 2.0.
    pub unicycle_ktheta: f64,
    /// With the formation at rest, position errors up to this are not corrected, metres.
    /// Default 0.003.
    pub deadband_m: f64,
    /// With the formation at rest, heading errors up to this are not corrected, radians.
    /// Default 0.005.
    pub deadband_rad: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        FollowerConfig {
            law: FollowerLaw::ClosedLoop,
            kp: 4.0,
            ki: 2.0,
            kp_yaw: 4.0,
            ki_yaw: 2.0,
            integral_limit: 0.1,
            unicycle_ky: 4.0,
            unicycle_ktheta: 2.0,
            deadband_m: 0.003,
            deadband_rad: 0.005,
        }
    }
}

/// Margins of the predictive limits (`[control.limits]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// The margin every grasping target keeps from its reach boundary, metres: the motion
    /// stops where a target would come closer if every base braked now. Default 0.005.
    pub reach_floor_m: f64,
    /// Motion slows down over this much more margin before it stops, metres. Default 0.03.
    pub reach_soft_m: f64,
    /// Fraction of each arm's EE speed kept free (for gait sway, noise and the arm's own
    /// feedback): the step's steady-state EE speed stays below the rest. Default 0.15.
    pub arm_speed_headroom: f64,
    /// Fraction of each follower's velocity and acceleration limits kept free for its
    /// feedback: the step's feed-forward stays below the rest. Default 0.25.
    pub follower_headroom: f64,
    /// An arm that lags its target by more than this (measured EE vs target) slows the step,
    /// metres. Default 0.01.
    pub arm_lag_slow_m: f64,
    /// ... and stops it when it lags by this much, metres. Default 0.03.
    pub arm_lag_stop_m: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            reach_floor_m: 0.005,
            reach_soft_m: 0.03,
            arm_speed_headroom: 0.15,
            follower_headroom: 0.25,
            arm_lag_slow_m: 0.01,
            arm_lag_stop_m: 0.03,
        }
    }
}

/// The measured strain guard (`[control.strain]`): the pairwise distances of the grasping EEs
/// (from their feedback and the bases' poses) against their values when the object was
/// established.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrainConfig {
    /// Above this the state warns, metres. Default 0.006.
    pub warn_m: f64,
    /// Above this cooperative motion freezes (until the strain is back below `warn_m`),
    /// metres. Default 0.015.
    pub freeze_m: f64,
}

impl Default for StrainConfig {
    fn default() -> Self {
        StrainConfig {
            warn_m: 0.006,
            freeze_m: 0.015,
        }
    }
}

/// HTTP/WebSocket server settings (`[server]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Address to listen on. Default "127.0.0.1:8080" (use "0.0.0.0:8080" for other machines).
    pub bind: String,
    /// State broadcast rate to every client, Hz (1 to 200). Default 30.
    pub broadcast_hz: f64,
    /// Per-client queue of state messages; when full the oldest is dropped. Default 4.
    pub client_queue: usize,
    /// Largest accepted client message, bytes. Default 8192.
    pub max_message_bytes: usize,
    /// Most client messages accepted per second per connection before `rate_limited`. Default 400.
    pub max_messages_per_s: u32,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: "127.0.0.1:8080".into(),
            broadcast_hz: 30.0,
            client_queue: 4,
            max_message_bytes: 8192,
            max_messages_per_s: 400,
        }
    }
}

/// Where base poses come from (`[localisation]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// "simulator" (default: the simulator's ground truth through its motion-capture model),
    /// "natnet" (OptiTrack Motive) or "ros" (pose topics of each unit's rosbridge section).
    pub source: LocalisationSource,
    /// The simulated motion-capture system.
    pub simulator: SimMocapConfig,
    /// OptiTrack NatNet client settings.
    pub natnet: crate::natnet::NatNetConfig,
    /// The pose filter every base pose goes through.
    pub filter: FilterConfig,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        LocalisationConfig {
            source: LocalisationSource::Simulator,
            simulator: SimMocapConfig::default(),
            natnet: crate::natnet::NatNetConfig::default(),
            filter: FilterConfig::default(),
        }
    }
}

/// The pose filter (`[localisation.filter]`), a Kalman filter per base (see
/// [`crate::control::filter`]). The noise figures are what the filter assumes: set them to what
/// your motion capture delivers (Motive shows its residuals), and raise the process noises if
/// your bases do much the dynamics model does not know.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Filter base poses. Default true.
    pub enabled: bool,
    /// Standard deviation of one position sample, per axis, metres. Default 0.0005.
    pub position_noise_m: f64,
    /// Standard deviation of one orientation sample, per axis, radians. Default 0.002.
    pub angle_noise_rad: f64,
    /// Acceleration the base's dynamics model does not predict (white noise), m/s² per √Hz.
    /// Higher follows surprises faster and smooths less. Default 0.3.
    pub acceleration_noise: f64,
    /// Yaw acceleration the model does not predict, rad/s² per √Hz. Default 0.05.
    pub yaw_acceleration_noise: f64,
    /// Roll and pitch acceleration (a base tilting), rad/s² per √Hz: bases stay level, so
    /// their tilt can be smoothed hard. Default 0.001.
    pub tilt_acceleration_noise: f64,
    /// Track legged bases' gait sway at their gait frequency (`[unit.base.dynamics] gait_hz`).
    /// Default true.
    pub track_sway: bool,
    /// How fast the sway's amplitude and phase may wander, as a fraction of the amplitude
    /// expected at the base's speed, per √s. Default 2.
    pub sway_noise: f64,
    /// How far the base's speed may be from what its dynamics model says when the filter
    /// starts, m/s (rad/s; a tenth of it for roll and pitch). Default 0.05.
    pub initial_speed_sigma: f64,
    /// A sample further than this from the estimate restarts the filter, metres. Default 0.2.
    pub reset_distance_m: f64,
    /// A sample turned further than this from the estimate restarts the filter, radians.
    /// Default 0.35.
    pub reset_angle_rad: f64,
    /// A gap between samples longer than this restarts the filter, seconds. Default 0.5.
    pub reset_gap_s: f64,
    /// After a (re)start the filter settles this long before an object is established from
    /// its estimate (cooperative modes wait, saying so), seconds. Default 1.
    pub settle_s: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            enabled: true,
            position_noise_m: 0.0005,
            angle_noise_rad: 0.002,
            acceleration_noise: 0.001,
            yaw_acceleration_noise: 0.003,
            tilt_acceleration_noise: 0.0003,
            track_sway: true,
            sway_noise: 0.5,
            initial_speed_sigma: 0.05,
            reset_distance_m: 0.2,
            reset_angle_rad: 0.35,
            reset_gap_s: 0.5,
            settle_s: 1.0,
        }
    }
}

/// The localisation back end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalisationSource {
    /// Simulated motion capture of the embedded simulator.
    Simulator,
    /// OptiTrack Motive over NatNet.
    Natnet,
    /// Pose topics through rosbridge.
    Ros,
}

/// Simulated motion capture (`[localisation.simulator]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimMocapConfig {
    /// Sample rate, Hz. Default 120 (the paper's OptiTrack rate).
    pub rate_hz: f64,
    /// Standard deviation of position noise per axis, metres. Default 0.0003.
    pub noise_position_m: f64,
    /// Standard deviation of orientation noise per axis, radians. Default 0.001.
    pub noise_angle_rad: f64,
    /// Delay between capture and delivery, seconds. Default 0.
    pub latency_s: f64,
    /// Probability that a sample of a body is lost. Default 0.
    pub dropout_probability: f64,
}

impl Default for SimMocapConfig {
    fn default() -> Self {
        SimMocapConfig {
            rate_hz: 120.0,
            noise_position_m: 0.0003,
            noise_angle_rad: 0.001,
            latency_s: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// The embedded simulator (`[simulator]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulatorConfig {
    /// Seed of every random process (noise, dropouts, gait phase): same seed, same run. Default 1.
    pub seed: u64,
}

impl Default for SimulatorConfig {
    fn default() -> Self {
        SimulatorConfig { seed: 1 }
    }
}

/// A gamepad on the server machine (`[gamepad]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GamepadConfig {
    /// Look for gamepads on the server machine (gilrs). Default false.
    pub enabled: bool,
    /// Stick deadzone, 0 to 0.9. Default 0.1.
    pub deadzone: f64,
}

impl Default for GamepadConfig {
    fn default() -> Self {
        GamepadConfig {
            enabled: false,
            deadzone: 0.1,
        }
    }
}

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
    pub rosbridge: Option<crate::ros::RosbridgeConfig>,
}

/// Kind of mobile base: what motions it can make and how the simulator models it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseKind {
    /// Moves in any planar direction (e.g. Clearpath Dingo-O).
    Holonomic,
    /// Differential/skid steering: forward and yaw only, lateral commands are ignored (Husky).
    SkidSteer,
    /// A quadruped: omnidirectional with velocity lag, gait oscillation and command delay.
    Legged,
}

impl BaseKind {
    /// True when the base can move sideways.
    pub fn holonomic(self) -> bool {
        !matches!(self, BaseKind::SkidSteer)
    }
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

/// The simulator's model of one base, defaults applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBaseModel {
    /// Velocity lag, seconds.
    pub time_constant_s: f64,
    /// Command delay, seconds.
    pub delay_s: f64,
    /// Systematic speed error (fraction).
    pub speed_error: f64,
    /// Gait frequency, Hz.
    pub gait_hz: f64,
    /// Sway amplitude at full speed, metres (0 unless legged).
    pub gait_sway_m: f64,
}

impl SimBaseConfig {
    /// The simulator's model of a base of `kind` with this section (its defaults applied).
    pub fn model(&self, kind: BaseKind) -> SimBaseModel {
        let legged = kind == BaseKind::Legged;
        SimBaseModel {
            time_constant_s: self
                .time_constant_s
                .unwrap_or(if legged { 0.25 } else { 0.05 }),
            delay_s: self.delay_s.unwrap_or(if legged { 0.06 } else { 0.0 }),
            speed_error: self.speed_error.unwrap_or(if legged { 0.06 } else { 0.0 }),
            gait_hz: self.gait_hz.unwrap_or(2.5),
            gait_sway_m: if legged {
                self.gait_sway_m.unwrap_or(0.02)
            } else {
                0.0
            },
        }
    }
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
#[derive(Clone, Debug, Default, Deserialize)]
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
            (None, Some(q)) => {
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if !q.iter().all(|v| v.is_finite()) || n < 1e-9 {
                    return Err("`q` must be a finite, non-zero quaternion [x, y, z, w]".into());
                }
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]))
            }
            (None, None) => UnitQuaternion::identity(),
        };
        Ok(Iso::from_parts(
            Translation3::new(self.p[0], self.p[1], self.p[2]),
            rotation,
        ))
    }
}

/// One step of a path to a config value, for error messages and line lookup.
#[derive(Clone, Debug, PartialEq)]
pub enum PathStep {
    /// A table key.
    Key(String),
    /// An index into an array of tables (e.g. the n-th `[[unit]]`).
    Index(usize),
}

/// A path to a config value, e.g. `unit[1].arm.reach.max_radius`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FieldPath(pub Vec<PathStep>);

impl FieldPath {
    /// Path made of table keys only.
    pub fn keys(keys: &[&str]) -> Self {
        FieldPath(
            keys.iter()
                .map(|k| PathStep::Key((*k).to_string()))
                .collect(),
        )
    }

    /// Path of a field of the `index`-th unit, e.g. `unit(1, &["arm", "reach"])`.
    pub fn unit(index: usize, keys: &[&str]) -> Self {
        let mut steps = vec![PathStep::Key("unit".into()), PathStep::Index(index)];
        steps.extend(keys.iter().map(|k| PathStep::Key((*k).to_string())));
        FieldPath(steps)
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for step in &self.0 {
            match step {
                PathStep::Key(k) => {
                    if !first {
                        f.write_str(".")?;
                    }
                    f.write_str(k)?;
                }
                PathStep::Index(i) => write!(f, "[{i}]")?,
            }
            first = false;
        }
        Ok(())
    }
}

/// One problem found in a config.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigIssue {
    /// Where: the field's path (empty for the whole file).
    pub path: FieldPath,
    /// The unit concerned, when there is one (its id, or its index when the id is the problem).
    pub unit: Option<String>,
    /// What is wrong and what to do about it.
    pub message: String,
}

/// A config that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the config file: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML is malformed or a field has the wrong type or name.
    #[error("{file}:{line}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// The TOML is well formed but describes an invalid system.
    #[error("{}", format_issues(.file, .issues))]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Each problem with its line (when the field is present in the file).
        issues: Vec<(Option<usize>, ConfigIssue)>,
    },
}

fn format_issues(file: &Path, issues: &[(Option<usize>, ConfigIssue)]) -> String {
    let mut out = String::new();
    for (i, (line, issue)) in issues.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        let loc = match line {
            Some(l) => format!("{}:{l}", file.display()),
            None => file.display().to_string(),
        };
        let unit = issue
            .unit
            .as_ref()
            .map(|u| format!("unit `{u}`: "))
            .unwrap_or_default();
        if issue.path.0.is_empty() {
            out.push_str(&format!("{loc}: {unit}{}", issue.message));
        } else {
            out.push_str(&format!("{loc}: {unit}{}: {}", issue.path, issue.message));
        }
    }
    out
}

/// The name a config's system gets in the UI when it has no `name`.
pub fn default_name(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "system".into())
}

/// Parses a config from text; `file` is used in error messages only.
pub fn parse(text: &str, file: &Path) -> Result<Config, ConfigError> {
    toml::from_str::<Config>(text).map_err(|e| {
        let line = e.span().map(|s| line_of_offset(text, s.start)).unwrap_or(1);
        ConfigError::Parse {
            file: file.to_path_buf(),
            line,
            message: e.message().trim().to_string(),
        }
    })
}

/// Reads and parses a config file (no semantic validation).
pub fn read(file: &Path) -> Result<(Config, String), ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Io {
        file: file.to_path_buf(),
        source,
    })?;
    let config = parse(&text, file)?;
    Ok((config, text))
}

/// Turns validation issues into an error with a line number for each issue whose field (or the
/// nearest enclosing table present in the file) can be found in `text`.
pub fn invalid(file: &Path, text: &str, issues: Vec<ConfigIssue>) -> ConfigError {
    let doc = text.parse::<toml_edit::Document<String>>().ok();
    let issues = issues
        .into_iter()
        .map(|issue| {
            let line = doc
                .as_ref()
                .and_then(|d| span_of(d, &issue.path))
                .map(|offset| line_of_offset(text, offset));
            (line, issue)
        })
        .collect();
    ConfigError::Invalid {
        file: file.to_path_buf(),
        issues,
    }
}

fn line_of_offset(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Byte offset of the deepest item of `path` present in the document.
fn span_of(doc: &toml_edit::Document<String>, path: &FieldPath) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best: Option<usize> = None;
    for step in &path.0 {
        let next = match step {
            PathStep::Key(k) => item.get(k.as_str()),
            PathStep::Index(i) => item.get(*i),
        };
        match next {
            Some(n) => {
                if let Some(span) = n.span() {
                    best = Some(span.start);
                } else if let Some(t) = n.as_table() {
                    // Tables opened with a header have no value span; use their first key.
                    if let Some(span) = t.span() {
                        best = Some(span.start);
                    }
                }
                item = n;
            }
            None => break,
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_field_is_an_error_with_a_line() {
        let text = "name = \"x\"\n[control]\nrate_hz = 100\nratehz = 3\n";
        let err = parse(text, Path::new("x.toml")).expect_err("unknown field");
        match err {
            ConfigError::Parse { line, message, .. } => {
                assert_eq!(line, 4, "{message}");
                assert!(message.contains("ratehz"), "{message}");
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn pose_config_rejects_two_rotations() {
        let p = PoseConfig {
            p: [0.0; 3],
            rpy_deg: Some([0.0; 3]),
            q: Some([0.0, 0.0, 0.0, 1.0]),
        };
        assert!(p.to_iso().is_err());
    }

    #[test]
    fn line_lookup_finds_nested_unit_fields() {
        let text = "[[unit]]\nid = \"a\"\n[unit.arm]\nreach = { max_radius = 1.0 }\n\n[[unit]]\nid = \"b\"\n[unit.arm.reach]\nmax_radius = -1\n";
        let doc = text.parse::<toml_edit::Document<String>>().expect("toml");
        let path = FieldPath::unit(1, &["arm", "reach", "max_radius"]);
        let line = span_of(&doc, &path).map(|o| line_of_offset(text, o));
        assert_eq!(line, Some(9));
        let path = FieldPath::unit(0, &["arm", "reach", "max_radius"]);
        assert_eq!(
            span_of(&doc, &path).map(|o| line_of_offset(text, o)),
            Some(4)
        );
    }
}
