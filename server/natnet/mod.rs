//! OptiTrack Motive over NatNet: configuration of the client (`[localisation.natnet]`), and the
//! adapter that turns Motive's rigid bodies into base localisation.
//!
//! - [`wire`]: a pure, panic-free parser of NatNet packets (bitstreams 2.0-2.11, 3.x, 4.x);
//! - [`encode`]: building packets (the client's requests; frames and model definitions for
//!   tests and fake servers);
//! - [`client`]: the tokio UDP client (multicast or unicast, works with frames alone);
//! - [`tracker`]: rigid bodies to bases, Motive's Y-up frame to our z-up world;
//! - [`source`]: [`NatNetPoses`], the [`crate::backend::PoseSource`] the runtime uses:
//!   `NatNetPoses::start(runtime_handle, &config, &system, clock)?`;
//! - [`cli`]: `coop-teleop natnet listen|decode`.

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

impl NatNetConfig {
    /// Unicast from this machine to a (fake) Motive listening on `127.0.0.1:command_port`.
    #[cfg(test)]
    pub(crate) fn loopback_unicast(command_port: u16) -> Self {
        NatNetConfig {
            server: "127.0.0.1".into(),
            local: "127.0.0.1".into(),
            transport: Transport::Unicast,
            command_port,
            ..NatNetConfig::default()
        }
    }
}

pub mod calibrate;
pub mod cli;
pub mod client;
pub mod discover;
pub mod encode;
pub mod source;
pub mod tracker;
pub mod wire;

pub use client::NatNetError;
pub use source::NatNetPoses;
