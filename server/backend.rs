//! The interfaces robot and localisation back ends implement, one trait per capability.
//!
//! The control loop talks only to these traits, so the embedded simulator, ROS robots over
//! rosbridge, OptiTrack NatNet and future back ends plug in alike. Every method is called from
//! the control-loop thread once per tick and must return at once: a back end that does network
//! I/O does it on its own task and exchanges the latest values through shared state (never a
//! queue of stale commands).
//!
//! Lifecycle of a back end: built from its config section by the runtime, it may connect in the
//! background; every tick the loop calls `advance` (things with dynamics), reads feedback,
//! then sends commands; on shutdown it is dropped, which must stop its robots (a zero velocity
//! to every base) as far as its transport allows.

use crate::control::Stamped;
use crate::geometry::{BaseVelocity, Iso};
use serde::Serialize;
use std::time::Instant;

/// The console's monotonic clock: seconds since the runtime started. Shared by the control loop
/// and every back end so stamps are comparable.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    epoch: Instant,
}

impl Clock {
    /// A clock starting now.
    pub fn start() -> Self {
        Clock {
            epoch: Instant::now(),
        }
    }

    /// Seconds since the start.
    pub fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Controller time of an instant (negative before the start).
    pub fn at(&self, instant: Instant) -> f64 {
        match instant.checked_duration_since(self.epoch) {
            Some(d) => d.as_secs_f64(),
            None => -(self.epoch.duration_since(instant).as_secs_f64()),
        }
    }
}

/// State of a robot or localisation connection, for the UI and the safety layer.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Link {
    /// True when commands get through and feedback is fresh.
    pub up: bool,
    /// Back end kind: "sim", "rosbridge", "natnet", ...
    pub kind: &'static str,
    /// Short human-readable detail ("connected to ws://…", "reconnecting in 2 s", ...).
    pub detail: String,
}

impl Link {
    /// A link that is up.
    pub fn up(kind: &'static str, detail: impl Into<String>) -> Self {
        Link {
            up: true,
            kind,
            detail: detail.into(),
        }
    }

    /// A link that is down.
    pub fn down(kind: &'static str, detail: impl Into<String>) -> Self {
        Link {
            up: false,
            kind,
            detail: detail.into(),
        }
    }
}

/// Planar odometry of a base, as its driver reports it (display only).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Odometry {
    /// Body-frame velocity.
    pub velocity: BaseVelocity,
    /// When it was measured (controller time).
    pub stamp: f64,
}

/// A mobile base that takes body-frame velocity commands.
pub trait MobileBase: Send {
    /// Sends this tick's velocity (zero means stop). Called every tick.
    fn set_velocity(&mut self, now: f64, velocity: BaseVelocity);
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
    /// Latest odometry, if the back end has any.
    fn odometry(&self) -> Option<Odometry> {
        None
    }
}

/// An arm that takes end-effector targets in its mount frame and reports its EE pose.
pub trait Manipulator: Send {
    /// Sends this tick's EE target (`mount_from_ee`). Called every tick once a target exists.
    fn set_target(&mut self, now: f64, mount_from_ee: &Iso);
    /// Latest EE pose (`mount_from_ee`) with its capture time, if any has arrived.
    fn ee_pose(&self) -> Option<Stamped>;
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
}

/// A source of base localisation (motion capture, ROS pose topics, the simulator).
pub trait PoseSource: Send {
    /// Writes the latest pose of each base's tracked body (`world_from_body`, controller time
    /// stamp of the capture) into `out`, indexed by base; `None` where nothing valid arrived.
    /// Invalid tracking (e.g. NatNet's tracking-valid flag clear) must yield `None`.
    fn poses(&mut self, now: f64, out: &mut [Option<Stamped>]);
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
}

/// Something with its own dynamics, advanced by the control loop before feedback is read
/// (the embedded simulator).
pub trait Steppable: Send {
    /// Advances the dynamics to `now`.
    fn advance(&mut self, now: f64);
}
