//! An exact kinematic plant: bases move exactly as commanded, arms reach their targets at once,
//! localisation is perfect and instantaneous. Its systems declare ideal base dynamics (no
//! delay, no lag, no speed error, no sway), and a controller driving it needs no pose filter.
//!
//! This is the world in which the core's geometric invariants hold *exactly*, so the property
//! tests and the benchmarks drive the controller against it. The embedded simulator
//! ([`crate::sim`]) is the realistic counterpart with lags, noise and delays.

use super::{ArmFeedback, BaseFeedback, Stamped, TickInput, TickOutput};
use crate::control::safety::OperatorInput;
use crate::geometry::wrap_angle;
use crate::geometry::{Iso, move_base};
use crate::system::System;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;
use std::fmt::Write;
use std::sync::Arc;

/// Exact plant state.
#[derive(Clone, Debug)]
pub struct IdealPlant {
    /// Each base's true pose.
    pub world_from_base: Vec<Iso>,
    /// How the bases respond: `None`, exactly as commanded; else the lagged plant below.
    pub lag: Option<LaggedBases>,
    /// Each arm's true EE in its mount frame.
    pub mount_from_ee: Vec<Iso>,
    /// Plant time, seconds.
    pub time: f64,
}

/// Bases that follow their commands through a transport delay and a first-order lag, faster
/// or slower than commanded by a fixed fraction: the dynamics the controller's predictions
/// must keep the targets in reach against.
#[derive(Clone, Debug)]
pub struct LaggedBases {
    /// Command delay, seconds.
    pub delay: f64,
    /// Velocity lag, seconds.
    pub time_constant: f64,
    /// Per base: achieved speed over commanded speed.
    pub speed_factor: Vec<f64>,
    /// Per base: commands with the time they were sent.
    sent: Vec<std::collections::VecDeque<(f64, crate::geometry::BaseVelocity)>>,
    /// Per base: its velocity.
    velocity: Vec<crate::geometry::BaseVelocity>,
}

impl LaggedBases {
    /// Lagged bases, `m` of them.
    pub fn new(delay: f64, time_constant: f64, speed_factor: Vec<f64>) -> Self {
        let m = speed_factor.len();
        LaggedBases {
            delay,
            time_constant,
            speed_factor,
            sent: vec![std::collections::VecDeque::new(); m],
            velocity: vec![crate::geometry::BaseVelocity::ZERO; m],
        }
    }
}

impl IdealPlant {
    /// A plant at the given poses.
    pub fn new(world_from_base: Vec<Iso>, mount_from_ee: Vec<Iso>) -> Self {
        IdealPlant {
            lag: None,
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
                    gripper: None,
                })
                .collect(),
        }
    }

    /// Applies the controller's output for `dt` seconds.
    pub fn apply(&mut self, output: &TickOutput, dt: f64) {
        match self.lag.as_mut() {
            None => {
                for (pose, cmd) in self.world_from_base.iter_mut().zip(&output.base_commands) {
                    *pose = move_base(pose, cmd.displacement(dt));
                }
            }
            Some(lag) => {
                // 1 ms steps: the command in force after the delay, then the lag.
                let steps = (dt / 0.001).round().max(1.0) as usize;
                let h = dt / steps as f64;
                for (j, cmd) in output.base_commands.iter().enumerate() {
                    lag.sent[j].push_back((self.time, *cmd));
                }
                for k in 0..steps {
                    let t = self.time + (k + 1) as f64 * h;
                    for j in 0..self.world_from_base.len() {
                        let sent = &mut lag.sent[j];
                        while sent.len() > 1 && sent[1].0 <= t - lag.delay + 1e-12 {
                            sent.pop_front();
                        }
                        let c = sent
                            .front()
                            .filter(|(at, _)| *at <= t - lag.delay + 1e-12)
                            .map_or(crate::geometry::BaseVelocity::ZERO, |(_, c)| *c);
                        let a = if lag.time_constant > 0.0 {
                            1.0 - (-h / lag.time_constant).exp()
                        } else {
                            1.0
                        };
                        let v = lag.velocity[j].to_array();
                        let c = c.scaled(lag.speed_factor[j]).to_array();
                        let next = crate::geometry::BaseVelocity::from_array(
                            [0, 1, 2].map(|i| v[i] + a * (c[i] - v[i])),
                        );
                        lag.velocity[j] = next;
                        self.world_from_base[j] =
                            move_base(&self.world_from_base[j], next.displacement(h));
                    }
                }
            }
        }
        for (ee, target) in self.mount_from_ee.iter_mut().zip(&output.arm_targets) {
            if let Some(t) = target {
                *ee = *t;
            }
        }
        self.time += dt;
    }
}

/// A system of units evenly spaced on a circle around a shared object, each facing it, with
/// every arm's EE on the object's sphere: the standard fixture of property tests and benchmarks.
#[derive(Clone, Debug)]
pub struct CircleSpec {
    /// Per unit: (has base, base kind: 0 holonomic, 1 legged, 2 skid-steer, has arm).
    pub units: Vec<(bool, usize, bool)>,
    /// Distance of the units from the object centre, metres.
    pub radius: f64,
    /// Radius of the object's sphere, metres.
    pub object_radius: f64,
    /// Height of the object centre, metres.
    pub object_height: f64,
    /// Per unit: offsets of x, y (metres) and heading (radians) from the even arrangement.
    pub jitter: Vec<(f64, f64, f64)>,
    /// How much room each arm's reach leaves around its start, metres.
    pub reach_slack: f64,
    /// The bases' command delay and velocity lag, seconds, as their configs declare them
    /// (`(0, 0)`: ideal bases).
    pub lag: (f64, f64),
}

const MOUNT_HEIGHT: f64 = 0.4;
const MOUNT_FORWARD: f64 = 0.2;

/// Builds the system (through its TOML config, so the config path is exercised) and an exact
/// plant at its initial poses.
pub fn circle_system(spec: &CircleSpec) -> (Arc<System>, IdealPlant) {
    let kinds = ["holonomic", "legged", "skid_steer"];
    let k = spec.units.len();
    let mut text = String::new();
    let mut bases = Vec::new();
    let mut ees = Vec::new();
    let centre = Vector3::new(0.0, 0.0, spec.object_height);
    for (i, (has_base, kind, has_arm)) in spec.units.iter().enumerate() {
        let (jx, jy, jyaw) = spec.jitter[i];
        let theta = 2.0 * PI * i as f64 / k as f64;
        let pos = Vector3::new(
            spec.radius * theta.cos() + jx,
            spec.radius * theta.sin() + jy,
            0.0,
        );
        let facing = wrap_angle(theta + PI + jyaw);
        let world_from_unit = Iso::from_parts(
            Translation3::from(pos),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), facing),
        );
        let _ = writeln!(text, "[[unit]]\nid = \"u{i}\"");
        if *has_base {
            let _ = writeln!(
                text,
                "[unit.base]\nkind = \"{}\"\nmax_velocity = [1.0, 1.0, 1.5]\nmax_accel = [3.0, 3.0, 6.0]\n\
                 dynamics = {{ delay_s = {}, time_constant_s = {}, speed_tolerance = {}, gait_sway_m = 0 }}",
                kinds[*kind],
                spec.lag.0,
                spec.lag.1,
                if spec.lag == (0.0, 0.0) { 0.0 } else { 0.1 }
            );
            bases.push(world_from_unit);
        }
        if *has_arm {
            let mount = Iso::translation(MOUNT_FORWARD, 0.0, MOUNT_HEIGHT);
            let world_from_mount = world_from_unit * mount;
            // The EE on the sphere, on the side facing this unit, pointing at the centre.
            let dir = (pos - centre).normalize();
            let p = centre + dir * spec.object_radius;
            let world_from_ee = Iso::from_parts(
                Translation3::from(p),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), facing),
            );
            let mount_from_ee = world_from_mount.inverse() * world_from_ee;
            // A reach that leaves `reach_slack` of room around the start.
            let e = mount_from_ee.translation.vector;
            let r = (e - Vector3::new(0.0, 0.0, 0.1)).norm();
            let slack = spec.reach_slack;
            let reach = format!(
                "reach = {{ shoulder = [0, 0, 0.1], min_radius = {}, max_radius = {}, z_min = {}, z_max = {} }}",
                (r - slack - 0.2).max(0.0),
                r + slack,
                e.z - slack - 0.1,
                e.z + slack
            );
            let speeds = format!(
                "max_speed = {}\nmax_angular_speed = {}",
                0.1 + 5.0 * slack,
                0.5 + 10.0 * slack
            );
            if *has_base {
                let _ = writeln!(
                    text,
                    "[unit.arm]\nbase_from_mount = {{ p = [{MOUNT_FORWARD}, 0, {MOUNT_HEIGHT}] }}\n{reach}\n{speeds}"
                );
            } else {
                let t = world_from_mount.translation.vector;
                let _ = writeln!(
                    text,
                    "[unit.arm]\nworld_from_mount = {{ p = [{}, {}, {}], rpy_deg = [0, 0, {}] }}\n{reach}\n{speeds}",
                    t.x,
                    t.y,
                    t.z,
                    facing.to_degrees()
                );
            }
            ees.push(mount_from_ee);
        }
    }
    let plan = crate::config::from_text(&text, std::path::Path::new("prop.toml"))
        .expect("circle_system writes a valid config");
    (Arc::new(plan.system), IdealPlant::new(bases, ees))
}
