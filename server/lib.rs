//! coop-teleop: an operator console for cooperative teleoperation of several optically
//! localised mobile manipulators, after Peers & Zhou, "Bimanual Telemanipulation Framework
//! Utilising Multiple Optically Localised Cooperative Mobile Manipulators".
//!
//! The shape: a pure, deterministic control core at the centre ([`modes`], [`control`]) that
//! never does I/O, and adapters around it: the embedded simulator, ROS robots through
//! rosbridge, OptiTrack NatNet, a gamepad on the server (gilrs), and the HTTP/WebSocket server
//! that streams state to the web console.

#![warn(unreachable_pub)]

pub mod backend;
pub mod bench;
pub mod cli;
pub mod config;
pub mod control;
pub(crate) mod foxglove;
#[cfg(feature = "fuzzing")]
#[doc(hidden)]
pub mod fuzzing;
pub(crate) mod gamepad;
pub mod geometry;
pub mod loadtest;
pub mod modes;
pub mod natnet;
pub mod plot;
pub mod protocol;
pub mod replay;
pub mod ros;
pub(crate) mod rumble;
pub mod runtime;
pub mod sets;
pub(crate) mod sim;
pub mod system;
pub(crate) mod web;
