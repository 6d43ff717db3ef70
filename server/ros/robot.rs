//! The rosbridge robot as the control loop sees it: [`RosRobot`] (one per unit with a
//! `[unit.rosbridge]` section, owning its connection), its capability halves [`RosBase`]
//! ([`MobileBase`]) and [`RosArm`] ([`Manipulator`]), and [`RosPoses`] ([`PoseSource`]) for
//! `[localisation] source = "ros"`.
//!
//! Lifecycle, as the runtime drives it:
//! 1. `RosRobot::connect` takes the robot's plan (its section, checked by the config loader)
//!    and spawns the connection task on the given tokio runtime; it returns at once, the task
//!    connects in the background and keeps reconnecting.
//! 2. `take_base` / `take_arm` hand out the halves the control loop calls every tick;
//!    `RosPoses::new` gathers the localisation topics of every base, as the plan assigns them.
//! 3. Dropping a `RosBase` sends one zero Twist; dropping everything (or `RosRobot::close`) sends
//!    a zero Twist if connected, withdraws the topics and closes the WebSocket.

use super::RobotParts;
use super::connection::{Connection, KIND, Need, Spec};
use crate::backend::{Clock, Detail, Gripper, Link, Manipulator, MobileBase, Odometry, PoseSource};
use crate::config::RobotPlan;
use crate::control::Stamped;
use crate::control::gripper::GripperState;
use crate::geometry::{BaseVelocity, Iso, pose_is_finite};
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
    gripper_taken: bool,
}

impl RosRobot {
    /// Starts the connection task of the robot `plan` describes on `handle`. Returns at once;
    /// the connection comes up in the background.
    pub fn connect(handle: &tokio::runtime::Handle, clock: Clock, plan: &RobotPlan) -> RosRobot {
        let spec = Spec::new(plan);
        RosRobot {
            conn: Arc::new(Connection::start(handle, clock, spec)),
            parts: plan.parts,
            base_taken: false,
            arm_taken: false,
            gripper_taken: false,
        }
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

    /// The gripper half, once; `None` if the unit's arm has no gripper or it was taken already.
    pub fn take_gripper(&mut self) -> Option<RosGripper> {
        if self.conn.spec.gripper.is_none() || self.gripper_taken {
            return None;
        }
        self.gripper_taken = true;
        Some(RosGripper {
            conn: Arc::clone(&self.conn),
            commanded: None,
        })
    }

    /// Latest localisation pose (`world_from_body`, stamped at receipt), if any arrived.
    pub fn pose(&self) -> Option<Stamped> {
        self.conn.pose()
    }

    /// The connection alone: up while connected.
    pub fn link(&self, now: f64) -> Link {
        self.conn.link(Need::Connection, now)
    }

    /// The localisation link: up while connected and the pose topic (or, localised by
    /// odometry, the odometry) is fresh and of the right type.
    pub fn pose_link(&self, now: f64) -> Link {
        self.conn.link(Need::Localisation, now)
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

    /// Up when connected, the command topic has the expected type at the bridge and, if
    /// `odom_topic` is set, odometry is fresh.
    fn link(&self, now: f64) -> Link {
        self.conn.link(Need::Base, now)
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

    /// Up when connected, the EE topics have the expected types at the bridge and an EE pose
    /// arrived within `feedback_timeout_s`.
    fn link(&self, now: f64) -> Link {
        self.conn.link(Need::Arm, now)
    }
}

impl Drop for RosArm {
    fn drop(&mut self) {
        self.conn.release_arm();
    }
}

/// The gripper half of a [`RosRobot`]: its command on the gripper `topic` in the configured
/// message type, its state from `state_topic` when it has one.
#[derive(Debug)]
pub struct RosGripper {
    conn: Arc<Connection>,
    commanded: Option<bool>,
}

impl Gripper for RosGripper {
    fn command(&mut self, _now: f64, close: bool) {
        self.commanded = Some(close);
        self.conn.set_gripper(close);
    }

    /// Unknown without a state topic, or without a fresh state message in this session.
    fn state(&self, now: f64) -> GripperState {
        self.conn.gripper_state(now, self.commanded)
    }

    fn reports(&self) -> bool {
        self.conn
            .spec
            .gripper
            .as_ref()
            .is_some_and(|g| g.state_topic.is_some())
    }

    /// Up when connected, the command topic has the configured type at the bridge and, with a
    /// state topic, its state is fresh.
    fn link(&self, now: f64) -> Link {
        self.conn.link(Need::Gripper, now)
    }
}

impl Drop for RosGripper {
    fn drop(&mut self) {
        self.conn.release_gripper();
    }
}

/// Localisation from ROS (`[localisation] source = "ros"`): base `j` is localised by the
/// `pose_topic` of its unit's rosbridge section, or by its odometry anchored to the world
/// (`localise_from = "odometry"`), which the link flags as "odometry (drifting)".
#[derive(Debug)]
pub struct RosPoses {
    /// Per base, in system order.
    sources: Vec<Arc<Connection>>,
    /// "N pose topic(s) fresh", or "odometry (drifting): a, b; …".
    fresh: Arc<str>,
    /// "odometry (drifting): a, b; " when some base is localised by odometry.
    drifting: Option<Arc<str>>,
}

impl RosPoses {
    /// Localisation of base `j` by `robots[j]` (the plan's
    /// [`crate::config::LocalisationPlan::Ros`] assignment; the loader has checked that each
    /// has a `pose_topic`, or an `odom_topic` and a start pose).
    pub fn new(robots: &[&RosRobot]) -> RosPoses {
        let (odometry, poses): (Vec<&&RosRobot>, Vec<&&RosRobot>) = robots
            .iter()
            .partition(|r| r.conn.spec.odometry_anchor.is_some());
        let names: Vec<&str> = odometry.iter().map(|r| r.unit_id()).collect();
        let drifting = (!names.is_empty()).then(|| {
            format!(
                "odometry (drifting): {} anchored at their start poses",
                names.join(", ")
            )
        });
        let fresh = match (&drifting, poses.len()) {
            (Some(d), 0) => format!("{d}, fresh"),
            (Some(d), n) => format!("{d}; {n} pose topic(s) fresh"),
            (None, n) => format!("{n} pose topic(s) fresh"),
        };
        RosPoses {
            sources: robots.iter().map(|r| Arc::clone(&r.conn)).collect(),
            fresh: Arc::from(fresh),
            drifting: drifting.map(|d| Arc::from(format!("{d}; "))),
        }
    }
}

impl PoseSource for RosPoses {
    fn poses(&mut self, _now: f64, out: &mut [Option<Stamped>]) {
        for (slot, source) in out.iter_mut().zip(&self.sources) {
            *slot = source.pose();
        }
    }

    fn anchor_odometry(&mut self) -> Vec<usize> {
        self.sources
            .iter()
            .enumerate()
            .filter(|(_, source)| source.anchor_odometry())
            .map(|(j, _)| j)
            .collect()
    }

    /// Up when every pose topic (or odometry) is fresh; otherwise the detail names each
    /// failing unit. Either way it says when odometry localises a base.
    fn link(&self, now: f64) -> Link {
        let mut down = Detail::new();
        for source in &self.sources {
            let l = source.link(Need::Localisation, now);
            if !l.up {
                if !down.is_empty() {
                    down = down.text("; ");
                }
                down = down
                    .shared(&source.spec.texts.unit)
                    .text(": ")
                    .append(&l.detail);
            }
        }
        if down.is_empty() {
            Link::up(KIND, &self.fresh)
        } else if let Some(drifting) = &self.drifting {
            Link::down(KIND, Detail::new().shared(drifting).append(&down))
        } else {
            Link::down(KIND, down)
        }
    }
}
