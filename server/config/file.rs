//! The file format, top level: the `Config` a TOML file deserialises into, and its control,
//! server, simulator and gamepad sections (units: [`super::unit`]; localisation:
//! [`super::localisation`]).
//!
//! Every struct denies unknown fields, so a typo is an error rather than a silently ignored
//! setting; every default is documented on its field and in the README. Nothing here checks
//! values: [`super::validate`] does, and [`super::plan`] builds from a checked file.

use super::localisation::LocalisationConfig;
use super::unit::UnitConfig;
use serde::Deserialize;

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
    /// Recording sessions to MCAP.
    #[serde(default)]
    pub record: RecordConfig,
    /// The live Foxglove WebSocket feed (off unless `bind` is set).
    #[serde(default)]
    pub foxglove: FoxgloveConfig,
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
#[derive(Clone, Debug, Deserialize, serde::Serialize, schemars::JsonSchema)]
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
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema,
)]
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
    /// How often the operator's console sends its command (it is told so in `hello`), Hz,
    /// 10 to 200. Three periods must fit in `control.watchdog_s`. Default 50.
    pub command_rate_hz: f64,
    /// Open client connections at most, HTTP and WebSocket together (8 to 65536; lowered at
    /// start to what the open-file limit allows). When full, the oldest idle connection is
    /// closed to make room, so a newcomer always gets in. Default 512.
    pub max_connections: usize,
    /// Observer WebSockets at most (1 to `max_connections` − 8); the operator's always gets
    /// in. Default 200.
    pub max_observers: usize,
    /// Host names the console answers to besides IP addresses, `localhost` and this machine's
    /// name (a request naming another host is refused: DNS rebinding). Default none.
    pub allowed_hosts: Vec<String>,
    /// Web origins (`http[s]://host[:port]`) whose pages may open a WebSocket besides the
    /// console's own. Default none.
    pub allowed_origins: Vec<String>,
    /// Any observer may latch the e-stop (never reset it, never move anything), as at every
    /// station of a machine; `false` keeps observers fully read-only. Default true.
    pub observer_estop: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: "127.0.0.1:8080".into(),
            broadcast_hz: 30.0,
            client_queue: 4,
            max_message_bytes: 8192,
            max_messages_per_s: 400,
            command_rate_hz: 50.0,
            max_connections: 512,
            max_observers: 200,
            allowed_hosts: Vec::new(),
            allowed_origins: Vec::new(),
            observer_estop: true,
        }
    }
}
/// Recording (`[record]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Where recordings go (relative to the working directory). Default "recordings".
    pub dir: String,
    /// Record from the start (as `serve --record DIR` does). Default false.
    pub on_start: bool,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            dir: "recordings".into(),
            on_start: false,
        }
    }
}

/// The live Foxglove WebSocket feed (`[foxglove]`): the recording's channels, read-only, on a
/// port of its own.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveConfig {
    /// Address to serve the feed on, e.g. "127.0.0.1:8765" (`serve --foxglove ADDR` sets or
    /// overrides it). Default none: the feed is off.
    pub bind: Option<String>,
    /// How often `/coop/state` and `/tf` are sent, Hz (1 to 250, at most one per control
    /// tick); `/scene` goes at most at 30 Hz, `/events` as they happen. Default 50.
    pub rate_hz: f64,
    /// Feed clients at most (1 to 64); one more is refused. Default 8.
    pub max_clients: usize,
    /// Web origins (`http[s]://host[:port]`) whose pages may connect, e.g.
    /// "https://app.foxglove.dev" for the Foxglove app in a browser. A client that sends no
    /// `Origin` (a program, not a page) always may. Default none.
    pub allowed_origins: Vec<String>,
}

impl Default for FoxgloveConfig {
    fn default() -> Self {
        FoxgloveConfig {
            bind: None,
            rate_hz: 50.0,
            max_clients: 8,
            allowed_origins: Vec::new(),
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
    /// Rumble when a limit starts acting, the grasp strain reaches its warning level or motion
    /// freezes, on a pad that supports force feedback. Default true.
    pub rumble: bool,
}

impl Default for GamepadConfig {
    fn default() -> Self {
        GamepadConfig {
            enabled: false,
            deadzone: 0.1,
            rumble: true,
        }
    }
}
