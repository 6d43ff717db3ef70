//! Builds the back ends a config asks for: the simulator for every unit without a `rosbridge`
//! section, rosbridge robots for the others, and the localisation source.

use super::control_loop::Backends;
use crate::backend::{Clock, Manipulator, MobileBase, PoseSource, Steppable};
use crate::config::{Config, LocalisationSource};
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
    let _ = (handle, clock);
    let simulated = |unit: usize| config.units[unit].rosbridge.is_none();
    let sim = crate::sim::needed(config)
        .then(|| SharedWorld::new(SimWorld::new(Arc::clone(system), config)));
    if config.localisation.source == LocalisationSource::Simulator
        && let Some(b) = system.bases.iter().find(|b| !simulated(b.unit))
    {
        bail!(
            "[localisation] source = \"simulator\" cannot localise {}, which is a real robot (it has a rosbridge section): \
             use source = \"natnet\" or \"ros\"",
            b.id
        );
    }
    let mut bases: Vec<Box<dyn MobileBase>> = Vec::new();
    for (j, b) in system.bases.iter().enumerate() {
        match (&sim, simulated(b.unit)) {
            (Some(w), true) => bases.push(Box::new(w.base(j))),
            _ => bail!(
                "{}: rosbridge robots are not wired into the runtime yet",
                b.id
            ),
        }
    }
    let mut arms: Vec<Box<dyn Manipulator>> = Vec::new();
    for (i, a) in system.arms.iter().enumerate() {
        match (&sim, simulated(a.unit)) {
            (Some(w), true) => arms.push(Box::new(w.arm(i))),
            _ => bail!(
                "{}: rosbridge robots are not wired into the runtime yet",
                a.id
            ),
        }
    }
    let poses: Box<dyn PoseSource> = match (config.localisation.source, &sim) {
        (LocalisationSource::Simulator, Some(w)) => Box::new(w.mocap()),
        (source, _) => bail!("localisation source {source:?} is not wired into the runtime yet"),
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
        sim,
    })
}
