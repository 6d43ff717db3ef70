//! An exact kinematic plant: bases move exactly as commanded, arms reach their targets at once,
//! localisation is perfect and instantaneous.
//!
//! This is the world in which the core's geometric invariants hold *exactly*, so the property
//! tests and the benchmarks drive the controller against it. The embedded simulator
//! ([`crate::sim`]) is the realistic counterpart with lags, noise and delays.

use super::{ArmFeedback, BaseFeedback, Stamped, TickInput, TickOutput};
use crate::control::safety::OperatorInput;
use crate::geometry::{Iso, move_base};
use crate::system::System;

/// Exact plant state.
#[derive(Clone, Debug)]
pub struct IdealPlant {
    /// Each base's true pose.
    pub world_from_base: Vec<Iso>,
    /// Each arm's true EE in its mount frame.
    pub mount_from_ee: Vec<Iso>,
    /// Plant time, seconds.
    pub time: f64,
}

impl IdealPlant {
    /// A plant at the given poses.
    pub fn new(world_from_base: Vec<Iso>, mount_from_ee: Vec<Iso>) -> Self {
        IdealPlant {
            world_from_base,
            mount_from_ee,
            time: 0.0,
        }
    }

    /// Exact feedback for the controller (the tracked body is the base: identity calibration
    /// is undone here so any `base_from_body` in the system is honoured).
    pub fn input(
        &self,
        system: &System,
        operator: OperatorInput,
        events: Vec<super::Event>,
    ) -> TickInput {
        TickInput {
            time: self.time,
            operator,
            events,
            bases: self
                .world_from_base
                .iter()
                .zip(&system.bases)
                .map(|(w, b)| BaseFeedback {
                    world_from_body: Some(Stamped {
                        pose: w * b.base_from_body,
                        stamp: self.time,
                    }),
                    link_ok: true,
                })
                .collect(),
            arms: self
                .mount_from_ee
                .iter()
                .map(|e| ArmFeedback {
                    mount_from_ee: Some(Stamped {
                        pose: *e,
                        stamp: self.time,
                    }),
                    link_ok: true,
                })
                .collect(),
        }
    }

    /// Applies the controller's output for `dt` seconds.
    pub fn apply(&mut self, output: &TickOutput, dt: f64) {
        for (pose, cmd) in self.world_from_base.iter_mut().zip(&output.base_commands) {
            *pose = move_base(pose, cmd.displacement(dt));
        }
        for (ee, target) in self.mount_from_ee.iter_mut().zip(&output.arm_targets) {
            if let Some(t) = target {
                *ee = *t;
            }
        }
        self.time += dt;
    }

    /// World pose of arm `i`'s EE.
    pub fn world_from_ee(&self, system: &System, i: usize) -> Iso {
        match &system.arms[i].mount {
            crate::system::Mount::Fixed { world_from_mount } => {
                world_from_mount * self.mount_from_ee[i]
            }
            crate::system::Mount::OnBase {
                base,
                base_from_mount,
            } => self.world_from_base[*base] * base_from_mount * self.mount_from_ee[i],
        }
    }
}
