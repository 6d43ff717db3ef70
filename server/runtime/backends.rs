//! Starts the back ends a plan names: the simulator, one rosbridge robot per real unit, and the
//! localisation source, and hands the control loop one [`Backends`] of capability trait objects.
//!
//! The plan has resolved every assignment already (which back end drives each base and arm,
//! which localises them), so the only errors left are the machine's: a NatNet socket that
//! cannot be opened.

use super::control_loop::Backends;
use crate::backend::{Clock, Gripper, Manipulator, MobileBase, PoseSource, Steppable};
use crate::config::{BackendPlan, Drive, LocalisationPlan};
use crate::natnet::NatNetPoses;
use crate::ros::{RosPoses, RosRobot};
use crate::sim::{SharedWorld, SimWorld};
use crate::system::System;
use anyhow::Context;
use std::sync::Arc;

/// Starts every back end of `plan`; network back ends connect on `handle` in the background.
pub(super) fn start(
    plan: &BackendPlan,
    system: &Arc<System>,
    handle: &tokio::runtime::Handle,
    clock: Clock,
) -> anyhow::Result<Backends> {
    let mut robots: Vec<RosRobot> = plan
        .robots
        .iter()
        .map(|r| RosRobot::connect(handle, clock, r))
        .collect();
    let sim = plan
        .simulator
        .as_ref()
        .map(|s| SharedWorld::new(SimWorld::new(Arc::clone(system), s)));
    let simulated = || {
        sim.as_ref()
            .context("the plan drives a part with the simulator but has no simulator")
    };
    let mut bases: Vec<Box<dyn MobileBase>> = Vec::new();
    for (j, drive) in plan.bases.iter().enumerate() {
        let base: Box<dyn MobileBase> = match drive {
            Drive::Simulator => Box::new(simulated()?.base(j)),
            Drive::Robot(r) => Box::new(
                robots
                    .get_mut(*r)
                    .and_then(RosRobot::take_base)
                    .context("the plan drives a base with a robot that has none")?,
            ),
        };
        bases.push(base);
    }
    let mut arms: Vec<Box<dyn Manipulator>> = Vec::new();
    for (i, drive) in plan.arms.iter().enumerate() {
        let arm: Box<dyn Manipulator> = match drive {
            Drive::Simulator => Box::new(simulated()?.arm(i)),
            Drive::Robot(r) => Box::new(
                robots
                    .get_mut(*r)
                    .and_then(RosRobot::take_arm)
                    .context("the plan drives an arm with a robot that has none")?,
            ),
        };
        arms.push(arm);
    }
    let mut grippers: Vec<Option<Box<dyn Gripper>>> = Vec::new();
    for (i, drive) in plan.arms.iter().enumerate() {
        let gripper: Option<Box<dyn Gripper>> = match drive {
            Drive::Simulator => simulated()?
                .gripper(i)
                .map(|g| Box::new(g) as Box<dyn Gripper>),
            Drive::Robot(r) => robots
                .get_mut(*r)
                .and_then(RosRobot::take_gripper)
                .map(|g| Box::new(g) as Box<dyn Gripper>),
        };
        grippers.push(gripper);
    }
    let poses: Box<dyn PoseSource> = match &plan.localisation {
        LocalisationPlan::Simulator => Box::new(simulated()?.mocap()),
        LocalisationPlan::Ros(per_base) => {
            let sources = per_base
                .iter()
                .map(|r| robots.get(*r))
                .collect::<Option<Vec<_>>>()
                .context("the plan localises a base with a robot it does not start")?;
            Box::new(RosPoses::new(&sources))
        }
        LocalisationPlan::NatNet(natnet) => Box::new(NatNetPoses::start(handle, natnet, clock)?),
    };
    let steppers: Vec<Box<dyn Steppable>> = sim
        .iter()
        .map(|w| Box::new(w.stepper()) as Box<dyn Steppable>)
        .collect();
    Ok(Backends {
        bases,
        arms,
        grippers,
        poses,
        steppers,
    })
}
