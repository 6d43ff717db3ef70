//! The `[localisation]` section: where base poses come from (the simulator's motion capture,
//! OptiTrack Motive over NatNet, or ROS pose topics) and the pose filter they all go through.

use serde::Deserialize;

/// Where base poses come from (`[localisation]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// "simulator" (default: the simulator's ground truth through its motion-capture model),
    /// "natnet" (OptiTrack Motive) or "ros" (each unit's rosbridge section: its world-frame
    /// `pose_topic`, or its odometry anchored at a start pose, `localise_from = "odometry"`).
    pub source: LocalisationSource,
    /// The simulated motion-capture system.
    pub simulator: SimMocapConfig,
    /// OptiTrack NatNet client settings.
    pub natnet: NatNetConfig,
    /// The pose filter every base pose goes through.
    pub filter: FilterConfig,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        LocalisationConfig {
            source: LocalisationSource::Simulator,
            simulator: SimMocapConfig::default(),
            natnet: NatNetConfig::default(),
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
#[derive(Clone, Debug, Deserialize, PartialEq)]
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

/// How frames reach us.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Transport {
    /// Frames to a multicast group (Motive's default).
    Multicast,
    /// Frames to the socket that sent CONNECT; needs keep-alives.
    Unicast,
}

/// Which axis of Motive's frame points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpAxis {
    /// Motive's default: y up. Poses are rotated into our z-up world (x stays, y_motive -> z).
    Y,
    /// Motive set to z up: poses are used as they are.
    Z,
}

/// NatNet client settings (`[localisation.natnet]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NatNetConfig {
    /// Address of the Motive machine (commands and, in unicast, frames). Default "127.0.0.1".
    pub server: String,
    /// Local interface address (IPv4): the command socket binds it and the multicast group is
    /// joined on it (the data socket itself binds `0.0.0.0:data_port`, as multicast needs).
    /// Default "0.0.0.0" (the system picks the interface).
    pub local: String,
    /// "multicast" (default) or "unicast".
    pub transport: Transport,
    /// Multicast group. Default "239.255.42.99".
    pub multicast_group: String,
    /// Motive's command port. Default 1510.
    pub command_port: u16,
    /// Motive's data port, bound (with SO_REUSEADDR) to receive multicast frames; frames sent
    /// straight to it are taken too. Unused in unicast. Default 1511.
    pub data_port: u16,
    /// Motive's up axis: "y" (default) or "z".
    pub up_axis: UpAxis,
    /// Unicast keep-alive period, seconds (at least 0.05). Default 1.
    pub keepalive_s: f64,
}

impl Default for NatNetConfig {
    fn default() -> Self {
        NatNetConfig {
            server: "127.0.0.1".into(),
            local: "0.0.0.0".into(),
            transport: Transport::Multicast,
            multicast_group: "239.255.42.99".into(),
            command_port: 1510,
            data_port: 1511,
            up_axis: UpAxis::Y,
            keepalive_s: 1.0,
        }
    }
}
