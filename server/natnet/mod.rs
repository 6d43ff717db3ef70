//! OptiTrack Motive over NatNet: configuration of the client (`[localisation.natnet]`).

use serde::Deserialize;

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
    /// Local interface address to receive on (and join the multicast group on). Default "0.0.0.0".
    pub local: String,
    /// "multicast" (default) or "unicast".
    pub transport: Transport,
    /// Multicast group. Default "239.255.42.99".
    pub multicast_group: String,
    /// Motive's command port. Default 1510.
    pub command_port: u16,
    /// Motive's data port. Default 1511.
    pub data_port: u16,
    /// Motive's up axis: "y" (default) or "z".
    pub up_axis: UpAxis,
    /// Unicast keep-alive period, seconds. Default 1.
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

pub mod cli;
