//! OptiTrack Motive over NatNet: the client and the adapter that turns Motive's rigid bodies into
//! base localisation (settings: [`crate::config::NatNetPlan`], from `[localisation.natnet]`).
//!
//! - [`wire`]: a pure, panic-free parser of NatNet packets (bitstreams 2.0-2.11, 3.x, 4.x);
//! - [`encode`]: building packets (the client's requests; frames and model definitions for
//!   tests and fake servers);
//! - [`client`]: the tokio UDP client (multicast or unicast, works with frames alone);
//! - [`tracker`]: rigid bodies to bases, Motive's Y-up frame to our z-up world;
//! - [`source`]: [`NatNetPoses`], the [`crate::backend::PoseSource`] the runtime uses:
//!   `NatNetPoses::start(runtime_handle, &natnet_plan, clock)?`;
//! - [`cli`]: `coop-teleop natnet listen|decode`.

pub use crate::config::{NatNetConfig, NatNetSettings, Transport, UpAxis};

pub(crate) mod calibrate;
pub mod cli;
pub(crate) mod client;
pub(crate) mod discover;
pub mod encode;
pub(crate) mod source;
pub(crate) mod tracker;
pub mod wire;

pub use client::NatNetError;
pub use source::NatNetPoses;
