//! Builds the back ends a config asks for: the simulator for every unit without a `rosbridge`
//! section, rosbridge robots for the others, and the localisation source.

use super::control_loop::Backends;
use crate::backend::{Clock, Manipulator, MobileBase, PoseSource, Steppable};
use crate::config::{Config, LocalisationSource};
use crate::natnet::NatNetPoses;
use crate::ros::{RosPoses, RosRobot};
use crate::sim::{SharedWorld, SimWorld};
use crate::system::System;
use anyhow::bail;
use std::sync::Arc;

/// Builds every back end; network back ends start connecting on `handle` in the background.
pub fn build(
    config: &Config,
    system: &Arc<System>,
    handle: &tokio::runtime::Handle,
    clock: Clock,
) -> anyhow::Result<Backends> {
    let mut robots: Vec<Option<RosRobot>> = config
        .units
        .iter()
        .map(|u| RosRobot::for_unit(handle, clock, u, config.control.rate_hz))
        .collect::<Result<_, _>>()?;
    let sim = crate::sim::needed(config)
        .then(|| SharedWorld::new(SimWorld::new(Arc::clone(system), config)));
    if config.localisation.source == LocalisationSource::Simulator
        && let Some(b) = system.bases.iter().find(|b| robots[b.unit].is_some())
    {
        bail!(
            "[localisation] source = \"simulator\" cannot localise {}, which is a real robot (it has a \
             rosbridge section): use source = \"natnet\" or \"ros\"",
            b.id
        );
    }
    let mut bases: Vec<Box<dyn MobileBase>> = Vec::new();
    for (j, b) in system.bases.iter().enumerate() {
        match (robots[b.unit].as_mut().and_then(RosRobot::take_base), &sim) {
            (Some(ros), _) => bases.push(Box::new(ros)),
            (None, Some(w)) => bases.push(Box::new(w.base(j))),
            (None, None) => bail!(
                "{}: no back end (neither rosbridge nor the simulator)",
                b.id
            ),
        }
    }
    let mut arms: Vec<Box<dyn Manipulator>> = Vec::new();
    for (i, a) in system.arms.iter().enumerate() {
        match (robots[a.unit].as_mut().and_then(RosRobot::take_arm), &sim) {
            (Some(ros), _) => arms.push(Box::new(ros)),
            (None, Some(w)) => arms.push(Box::new(w.arm(i))),
            (None, None) => bail!(
                "{}: no back end (neither rosbridge nor the simulator)",
                a.id
            ),
        }
    }
    let poses: Box<dyn PoseSource> = match (config.localisation.source, &sim) {
        (LocalisationSource::Simulator, Some(w)) => Box::new(w.mocap()),
        (LocalisationSource::Simulator, None) => {
            bail!("[localisation] source = \"simulator\" needs simulated units")
        }
        (LocalisationSource::Ros, _) => Box::new(RosPoses::new(system, robots.iter().flatten())?),
        (LocalisationSource::Natnet, _) => {
            Box::new(NatNetPoses::start(handle, config, system, clock)?)
        }
    };
    let steppers: Vec<Box<dyn Steppable>> = sim
        .iter()
        .map(|w| Box::new(w.stepper()) as Box<dyn Steppable>)
        .collect();
    Ok(Backends {
        bases,
        arms,
        poses,
        steppers,
    })
}
