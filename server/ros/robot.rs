//! The rosbridge robot as the control loop sees it: [`RosRobot`] (one per unit with a
//! `[unit.rosbridge]` section, owning its connection), its capability halves [`RosBase`]
//! ([`MobileBase`]) and [`RosArm`] ([`Manipulator`]), and [`RosPoses`] ([`PoseSource`]) for
//! `[localisation] source = "ros"`.
//!
//! Lifecycle, as the runtime drives it:
//! 1. `RosRobot::for_unit` (or `RosRobot::connect`) validates the section and spawns the
//!    connection task on the given tokio runtime; it returns at once, the task connects in the
//!    background and keeps reconnecting.
//! 2. `take_base` / `take_arm` hand out the halves the control loop calls every tick;
//!    `RosPoses::new` gathers the localisation topics of every base's unit.
//! 3. Dropping a `RosBase` sends one zero Twist; dropping everything (or `RosRobot::close`) sends
//!    a zero Twist if connected, withdraws the topics and closes the WebSocket.

use super::connection::{Connection, Feed, KIND, Spec};
use super::{RobotParts, RosConfigError, RosConfigIssue, RosbridgeConfig};
use crate::backend::{Clock, Link, Manipulator, MobileBase, Odometry, PoseSource};
use crate::config::UnitConfig;
use crate::control::Stamped;
use crate::geometry::{BaseVelocity, Iso, pose_is_finite};
use crate::system::System;
use std::sync::Arc;
use std::time::Duration;
use tracing::warn;

/// One ROS robot (one unit) behind one rosbridge WebSocket.
#[derive(Debug)]
pub struct RosRobot {
    conn: Arc<Connection>,
    parts: RobotParts,
    base_taken: bool,
    arm_taken: bool,
}

impl RosRobot {
    /// Validates `config` for a unit with `parts` and starts its connection task on `handle`.
    /// Commands are published at `publish_rate_hz` if configured, else at `control_rate_hz`.
    /// Returns at once; the connection comes up in the background.
    pub fn connect(
        handle: &tokio::runtime::Handle,
        clock: Clock,
        unit_id: &str,
        parts: RobotParts,
        config: &RosbridgeConfig,
        control_rate_hz: f64,
    ) -> Result<RosRobot, RosConfigError> {
        let rate = config.publish_rate(control_rate_hz);
        let mut issues = match config.validate(unit_id, parts) {
            Ok(()) => Vec::new(),
            Err(e) => e.issues,
        };
        if config.publish_rate_hz.is_none() && !(rate.is_finite() && (1.0..=1000.0).contains(&rate))
        {
            issues.push(RosConfigIssue {
                unit: unit_id.to_string(),
                field: "publish_rate_hz",
                message: format!(
                    "the control rate ({rate} Hz) cannot be the publish rate; set 1 to 1000 Hz"
                ),
            });
        }
        if !issues.is_empty() {
            return Err(RosConfigError { issues });
        }
        let spec = Spec::new(unit_id, parts, config, rate);
        Ok(RosRobot {
            conn: Arc::new(Connection::start(handle, clock, spec)),
            parts,
            base_taken: false,
            arm_taken: false,
        })
    }

    /// The robot of a configured unit: `None` when the unit has no `[unit.rosbridge]` section
    /// (the simulator drives it).
    pub fn for_unit(
        handle: &tokio::runtime::Handle,
        clock: Clock,
        unit: &UnitConfig,
        control_rate_hz: f64,
    ) -> Result<Option<RosRobot>, RosConfigError> {
        let Some(config) = &unit.rosbridge else {
            return Ok(None);
        };
        let parts = RobotParts::of(unit);
        RosRobot::connect(handle, clock, &unit.id, parts, config, control_rate_hz).map(Some)
    }

    /// The unit id.
    pub fn unit_id(&self) -> &str {
        &self.conn.spec.unit
    }

    /// The base half, once; `None` if the unit has no base or it was taken already.
    pub fn take_base(&mut self) -> Option<RosBase> {
        if !self.parts.base || self.base_taken {
            return None;
        }
        self.base_taken = true;
        Some(RosBase {
            conn: Arc::clone(&self.conn),
            warned: false,
        })
    }

    /// The arm half, once; `None` if the unit has no arm or it was taken already.
    pub fn take_arm(&mut self) -> Option<RosArm> {
        if !self.parts.arm || self.arm_taken {
            return None;
        }
        self.arm_taken = true;
        Some(RosArm {
            conn: Arc::clone(&self.conn),
            warned: false,
        })
    }

    /// True when the section has a `pose_topic` (localisation through ROS).
    pub fn has_pose_topic(&self) -> bool {
        self.conn.spec.pose_topic.is_some()
    }

    /// Latest localisation pose (`world_from_body`, stamped at receipt), if any arrived.
    pub fn pose(&self) -> Option<Stamped> {
        self.conn.pose()
    }

    /// The connection alone: up while connected.
    pub fn link(&self, now: f64) -> Link {
        self.conn.link(None, now)
    }

    /// The localisation link: up while connected and the pose topic is fresh.
    pub fn pose_link(&self, now: f64) -> Link {
        self.conn.link(Some(Feed::Pose), now)
    }

    /// Stops the robot and closes the connection, waiting up to `limit` for the zero Twist and
    /// the close to go out; true when the task finished in time. Blocks the calling thread (use
    /// it from the control thread at shutdown, not from async code). The halves stay usable but
    /// their links report "closed".
    pub fn close(&self, limit: Duration) -> bool {
        self.conn.close(limit)
    }
}

/// The base half of a [`RosRobot`]: geometry_msgs/Twist on `cmd_vel_topic`.
#[derive(Debug)]
pub struct RosBase {
    conn: Arc<Connection>,
    warned: bool,
}

impl MobileBase for RosBase {
    fn set_velocity(&mut self, _now: f64, velocity: BaseVelocity) {
        if velocity.to_array().iter().all(|v| v.is_finite()) {
            self.conn.set_velocity(velocity);
        } else {
            if !self.warned {
                warn!(unit = %self.conn.spec.unit, "non-finite base velocity {velocity:?}: sending zero");
                self.warned = true;
            }
            self.conn.set_velocity(BaseVelocity::ZERO);
        }
    }

    /// Up when connected and, if `odom_topic` is set, odometry is fresh.
    fn link(&self, now: f64) -> Link {
        let need = self.conn.spec.odom_topic.as_ref().map(|_| Feed::Odometry);
        self.conn.link(need, now)
    }

    fn odometry(&self) -> Option<Odometry> {
        self.conn.odometry()
    }
}

impl Drop for RosBase {
    fn drop(&mut self) {
        self.conn.release_base();
    }
}

/// The arm half of a [`RosRobot`]: geometry_msgs/PoseStamped targets on `ee_target_topic`,
/// EE feedback from `ee_pose_topic`.
#[derive(Debug)]
pub struct RosArm {
    conn: Arc<Connection>,
    warned: bool,
}

impl Manipulator for RosArm {
    fn set_target(&mut self, _now: f64, mount_from_ee: &Iso) {
        if pose_is_finite(mount_from_ee) {
            self.conn.set_target(*mount_from_ee);
        } else if !self.warned {
            warn!(unit = %self.conn.spec.unit, "non-finite EE target ignored");
            self.warned = true;
        }
    }

    /// Latest EE feedback, stamped in controller time at receipt.
    fn ee_pose(&self) -> Option<Stamped> {
        self.conn.ee_pose()
    }

    /// Up when connected and an EE pose arrived within `feedback_timeout_s`.
    fn link(&self, now: f64) -> Link {
        self.conn.link(Some(Feed::EePose), now)
    }
}

impl Drop for RosArm {
    fn drop(&mut self) {
        self.conn.release_arm();
    }
}

/// Localisation from ROS pose topics (`[localisation] source = "ros"`): base `j` is localised
/// by the `pose_topic` of its unit's rosbridge section.
#[derive(Debug)]
pub struct RosPoses {
    /// Per base, in system order.
    sources: Vec<Arc<Connection>>,
}

impl RosPoses {
    /// Gathers, for every base of `system`, the robot of its unit; errors name every base unit
    /// without a rosbridge section or without a `pose_topic`.
    pub fn new<'a>(
        system: &System,
        robots: impl IntoIterator<Item = &'a RosRobot>,
    ) -> Result<RosPoses, RosConfigError> {
        let robots: Vec<&RosRobot> = robots.into_iter().collect();
        let mut sources = Vec::new();
        let mut issues = Vec::new();
        for j in 0..system.m() {
            let unit = system.base_unit_id(j);
            let issue = |field, message: &str| RosConfigIssue {
                unit: unit.to_string(),
                field,
                message: message.to_string(),
            };
            match robots.iter().find(|r| r.unit_id() == unit) {
                None => issues.push(issue(
                    "rosbridge",
                    "localisation source is \"ros\", but this base's unit has no [unit.rosbridge] section",
                )),
                Some(r) if !r.has_pose_topic() => issues.push(issue(
                    "pose_topic",
                    "required with localisation source \"ros\": the world-frame PoseStamped topic of this base (e.g. from mocap4ros2 or vrpn_mocap)",
                )),
                Some(r) => sources.push(Arc::clone(&r.conn)),
            }
        }
        if issues.is_empty() {
            Ok(RosPoses { sources })
        } else {
            Err(RosConfigError { issues })
        }
    }
}

impl PoseSource for RosPoses {
    fn poses(&mut self, _now: f64, out: &mut [Option<Stamped>]) {
        for (slot, source) in out.iter_mut().zip(&self.sources) {
            *slot = source.pose();
        }
    }

    /// Up when every pose topic is fresh; otherwise the detail names each failing unit.
    fn link(&self, now: f64) -> Link {
        let down: Vec<String> = self
            .sources
            .iter()
            .filter_map(|s| {
                let l = s.link(Some(Feed::Pose), now);
                (!l.up).then(|| format!("{}: {}", s.spec.unit, l.detail))
            })
            .collect();
        if down.is_empty() {
            Link::up(KIND, format!("{} pose topic(s) fresh", self.sources.len()))
        } else {
            Link::down(KIND, down.join("; "))
        }
    }
}
