//! ROS robots through rosbridge v2: the adapter built from a robot's plan
//! ([`crate::config::RobotPlan`], checked from its `[unit.rosbridge]` section).
//!
//! One unit with a `[unit.rosbridge]` section is one [`RosRobot`]: one WebSocket to that robot's
//! rosbridge server (JSON, [`protocol`]), kept open and re-opened by a background task
//! ([`connection`]), and split into the capability halves the control loop drives
//! ([`RosBase`], [`RosArm`]) plus, with `[localisation] source = "ros"`, a [`RosPoses`] source
//! built from the pose topics of every base's unit.

pub(crate) mod connection;
pub(crate) mod protocol;
pub(crate) mod robot;

pub use crate::config::{RobotParts, RosVersion, RosbridgeConfig};
pub use robot::{RosArm, RosBase, RosGripper, RosPoses, RosRobot};
