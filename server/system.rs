//! The system model: units, their arms and bases, and the part ids that address them (DESIGN §1).
//!
//! Built once by the config loader ([`crate::config::Plan`]) from a checked file; after that it
//! is immutable and shared by every module. Arms and bases are numbered in config order; those numbers are the bits of the target
//! sets in [`crate::modes`]. A part id is `<unit>.arm` or `<unit>.base`.

use crate::control::dynamics::BaseDynamics;
use crate::geometry::{BaseVelocity, Iso};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Largest number of arms, and of bases, a system may have (target sets are 64-bit masks).
pub const MAX_PARTS: usize = 64;

/// Kind of mobile base: what motions it can make and how the simulator models it.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum BaseKind {
    /// Moves in any planar direction (e.g. Clearpath Dingo-O).
    Holonomic,
    /// Differential/skid steering: forward and yaw only, lateral commands are ignored (Husky).
    SkidSteer,
    /// A quadruped: omnidirectional with velocity lag, gait oscillation and command delay.
    Legged,
}

impl BaseKind {
    /// True when the base can move sideways.
    pub fn holonomic(self) -> bool {
        !matches!(self, BaseKind::SkidSteer)
    }
}

/// A validated system.
#[derive(Clone, Debug)]
pub struct System {
    /// Display name.
    pub name: String,
    /// Units in config order.
    pub units: Vec<Unit>,
    /// Arms, numbered in config order.
    pub arms: Vec<Arm>,
    /// Bases, numbered in config order.
    pub bases: Vec<Base>,
}

/// One unit of the system.
#[derive(Clone, Debug, Serialize)]
pub struct Unit {
    /// Stable id from the config.
    pub id: String,
    /// Human-readable description.
    pub label: String,
    /// Index of its arm, if any.
    pub arm: Option<usize>,
    /// Index of its base, if any.
    pub base: Option<usize>,
}

/// Where an arm is mounted.
#[derive(Clone, Debug)]
pub enum Mount {
    /// On a mobile base, at a fixed pose in the base frame.
    OnBase {
        /// Index of the base.
        base: usize,
        /// The mount frame in the base frame.
        base_from_mount: Iso,
    },
    /// Fixed in the world.
    Fixed {
        /// The mount frame in the world frame.
        world_from_mount: Iso,
    },
}

/// Reach model in the mount frame: a spherical shell about the shoulder cut by a height range.
#[derive(Clone, Copy, Debug, Serialize, schemars::JsonSchema)]
pub struct Reach {
    /// Shoulder point, mount frame.
    pub shoulder: [f64; 3],
    /// Smallest shoulder-to-EE distance, metres.
    pub min_radius: f64,
    /// Largest shoulder-to-EE distance, metres.
    pub max_radius: f64,
    /// Lowest EE height, mount frame, metres.
    pub z_min: f64,
    /// Highest EE height, mount frame, metres.
    pub z_max: f64,
}

impl Reach {
    /// Signed distance of a mount-frame point to the reach boundary: positive inside, metres.
    pub fn margin(&self, p_mount: &Vector3<f64>) -> f64 {
        let s = Vector3::from(self.shoulder);
        let r = (p_mount - s).norm();
        (r - self.min_radius)
            .min(self.max_radius - r)
            .min(p_mount.z - self.z_min)
            .min(self.z_max - p_mount.z)
    }

    /// The nearest point inside the reach (alternating projections onto the shell and the slab;
    /// exact when only one constraint is active, within a micrometre otherwise).
    pub fn clamp(&self, p_mount: &Vector3<f64>) -> Vector3<f64> {
        self.clamp_inside(p_mount, 0.0)
    }

    /// The nearest point at least `inset` metres inside the reach (see [`Reach::clamp`]).
    pub fn clamp_inside(&self, p_mount: &Vector3<f64>, inset: f64) -> Vector3<f64> {
        // Aim a nanometre further in, so the clamped point is never outside by rounding.
        let inside = inset.max(0.0) + 1e-9;
        let s = Vector3::from(self.shoulder);
        let mut p = *p_mount;
        // A reach too small for the inset shrinks it to what fits.
        let inside = inside
            .min(0.5 * (self.max_radius - self.min_radius))
            .min(0.5 * (self.z_max - self.z_min))
            .max(0.0);
        for _ in 0..32 {
            if self.margin(&p) >= inside - 1e-9 {
                break;
            }
            p.z = p.z.clamp(self.z_min + inside, self.z_max - inside);
            let d = p - s;
            let r = d.norm();
            if r > self.max_radius - inside {
                p = s + d * ((self.max_radius - inside) / r);
            } else if r < self.min_radius + inside {
                let dir = if r > 1e-12 { d / r } else { Vector3::x() };
                p = s + dir * (self.min_radius + inside);
            }
        }
        p
    }
}

/// An arm.
#[derive(Clone, Debug)]
pub struct Arm {
    /// Index of its unit.
    pub unit: usize,
    /// Part id, `<unit>.arm`.
    pub id: String,
    /// Human-readable arm model.
    pub label: String,
    /// Where it is mounted.
    pub mount: Mount,
    /// Its reach in the mount frame.
    pub reach: Reach,
    /// Largest EE speed, m/s.
    pub max_speed: f64,
    /// Largest EE angular speed, rad/s.
    pub max_angular_speed: f64,
    /// Degrees of freedom (display only).
    pub dof: u32,
    /// It has a gripper (`[unit.arm.gripper]`) the console opens and closes.
    pub gripper: bool,
}

impl Arm {
    /// Its mount frame in the world: the config's pose for a fixed arm, else its base's pose
    /// (as `world_from_base` gives it, `None` when unknown) composed with `base_from_mount`.
    pub fn world_from_mount(
        &self,
        world_from_base: impl FnOnce(usize) -> Option<Iso>,
    ) -> Option<Iso> {
        match &self.mount {
            Mount::Fixed { world_from_mount } => Some(*world_from_mount),
            Mount::OnBase {
                base,
                base_from_mount,
            } => world_from_base(*base).map(|w| w * base_from_mount),
        }
    }

    /// The base it rides on, if any.
    pub fn base(&self) -> Option<usize> {
        match self.mount {
            Mount::OnBase { base, .. } => Some(base),
            Mount::Fixed { .. } => None,
        }
    }
}

/// A mobile base.
#[derive(Clone, Debug)]
pub struct Base {
    /// Index of its unit.
    pub unit: usize,
    /// Part id, `<unit>.base`.
    pub id: String,
    /// Kind (what it can do).
    pub kind: BaseKind,
    /// Box size for display, metres.
    pub size: [f64; 3],
    /// Largest velocity per axis (forward, lateral, yaw).
    pub max_velocity: BaseVelocity,
    /// Largest acceleration per axis.
    pub max_accel: BaseVelocity,
    /// Where the tracked rigid body sits on the base.
    pub base_from_body: Iso,
    /// How it responds to velocity commands.
    pub dynamics: BaseDynamics,
    /// Arms mounted on it.
    pub arms: Vec<usize>,
}

/// A part of a unit, the thing a mode targets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    /// Arm by index.
    Arm(usize),
    /// Base by index.
    Base(usize),
}

impl System {
    /// Number of arms (`n`).
    pub fn n(&self) -> usize {
        self.arms.len()
    }

    /// Number of bases (`m`).
    pub fn m(&self) -> usize {
        self.bases.len()
    }

    /// The id of a part.
    pub fn part_id(&self, part: Part) -> &str {
        match part {
            Part::Arm(i) => &self.arms[i].id,
            Part::Base(i) => &self.bases[i].id,
        }
    }

    /// Looks a part up by id (`husky.arm`).
    pub fn part(&self, id: &str) -> Option<Part> {
        let (unit, kind) = id.rsplit_once('.')?;
        let u = self.units.iter().find(|u| u.id == unit)?;
        match kind {
            "arm" => u.arm.map(Part::Arm),
            "base" => u.base.map(Part::Base),
            _ => None,
        }
    }

    /// The unit id of a base.
    pub fn base_unit_id(&self, base: usize) -> &str {
        &self.units[self.bases[base].unit].id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_clamp_lands_inside() {
        let r = Reach {
            shoulder: [0.0, 0.0, 0.2],
            min_radius: 0.1,
            max_radius: 0.8,
            z_min: -0.1,
            z_max: 0.7,
        };
        for p in [
            Vector3::new(2.0, 0.0, 0.2),
            Vector3::new(0.0, 0.0, 0.2),
            Vector3::new(0.5, 0.5, 5.0),
            Vector3::new(0.3, -0.1, -3.0),
        ] {
            let c = r.clamp(&p);
            assert!(
                r.margin(&c) >= -1e-6,
                "{p:?} -> {c:?} margin {}",
                r.margin(&c)
            );
        }
        let inside = Vector3::new(0.4, 0.1, 0.3);
        assert_eq!(r.clamp(&inside), inside);
    }
}
