//! The control core: a pure, deterministic step from the operator's high-level command and the
//! robots' feedback to base velocities and end-effector targets (DESIGN §2-§6).
//!
//! No I/O, no clock, no threads: time is an input. Given the same [`System`], config and sequence
//! of [`TickInput`]s the controller produces the same [`TickOutput`]s, so runs can be recorded and
//! replayed. Lifecycle: [`Controller::new`] once, then [`Controller::step`] once per control tick.
//!
//! Each tick:
//! 1. discrete operator events (cycle, select, e-stop, reset) are applied in arrival order;
//! 2. localisation is checked for freshness, calibrated (`world_from_body * body_from_base`) and
//!    extrapolated to now with the base's last commanded velocity;
//! 3. the safety gate (deadman, watchdog, e-stop, re-arm) decides whether motion is allowed,
//!    and after a mode change the command counts as zero until the sticks are back at centre;
//! 4. the current mode turns the command into motion: group 1 moves one arm target or one base;
//!    groups 2-6 evolve the held object's pose and drive the leader (and followers), and every
//!    grasping arm gets `mount_from_ee* = inverse(world_from_mount) * world_from_object *
//!    object_from_ee` from its base's *measured* pose;
//! 5. the whole cooperative step is scaled to the largest fraction that keeps every grasping
//!    arm's target inside its reach (checked one tick and `reach_lookahead_s` ahead), every EE
//!    within its speed, and every follower within its velocity limits.

pub mod formation;
pub mod ideal;
pub mod limits;
pub mod object;
#[cfg(test)]
mod proptests;
pub mod safety;

use crate::config::ControlConfig;
use crate::geometry::{AxesFrame, BaseVelocity, Iso, Planar, Twist, apply_twist, move_base};
use crate::modes::{Group, Mode, ModeError, ModeSelector, bits};
use crate::system::{Part, System};
use formation::{Follower, FollowerInput, carried_velocity, follower_command};
use limits::{Limit, LimitKind, cap_velocity, largest_feasible, limit_acceleration};
use nalgebra::Vector3;
use object::{GraspError, HeldObject};
use safety::{OperatorInput, Safety, SafetyStatus};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A pose with the time it was measured (controller time, seconds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamped {
    /// The pose.
    pub pose: Iso,
    /// Capture time.
    pub stamp: f64,
}

/// Feedback about one base for one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseFeedback {
    /// Latest localisation of the tracked rigid body (`world_from_body`), if any.
    pub world_from_body: Option<Stamped>,
    /// The base's robot connection is up.
    pub link_ok: bool,
}

/// Feedback about one arm for one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmFeedback {
    /// Latest EE pose reported by the arm's driver (`mount_from_ee`), if any.
    pub mount_from_ee: Option<Stamped>,
    /// The arm's robot connection is up.
    pub link_ok: bool,
}

/// A discrete operator request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// Next mode group (paper's first button).
    CycleGroup,
    /// Next target inside the group (paper's second button).
    CycleTarget,
    /// Direct selection of a group and a target set (part ids).
    Select {
        /// Group number 1-6.
        group: u64,
        /// Part ids; empty selects the group's default target.
        targets: Vec<String>,
    },
    /// Latch the e-stop.
    Estop,
    /// Clear the e-stop.
    Reset,
    /// Choose the axes of group-4 object motion.
    Frames {
        /// Translation axes, if changed.
        translation: Option<AxesFrame>,
        /// Rotation axes, if changed.
        rotation: Option<AxesFrame>,
    },
}

/// Why an event was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EventError {
    /// The mode selection is invalid.
    #[error(transparent)]
    Mode(#[from] ModeError),
}

impl EventError {
    /// The protocol's error code.
    pub fn code(&self) -> &'static str {
        match self {
            EventError::Mode(ModeError::NoSuchGroup(_)) => "no_such_group",
            EventError::Mode(ModeError::GroupAbsent { .. }) => "group_absent",
            EventError::Mode(ModeError::UnknownPart(_)) => "unknown_part",
            EventError::Mode(ModeError::BadTargets { .. }) => "bad_targets",
            EventError::Mode(_) => "bad_mode",
        }
    }
}

/// Everything the controller needs for one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct TickInput {
    /// Controller time, seconds (monotonic).
    pub time: f64,
    /// The operator and their latest command.
    pub operator: OperatorInput,
    /// Discrete requests since the last tick, in arrival order.
    pub events: Vec<Event>,
    /// Per base, in system order.
    pub bases: Vec<BaseFeedback>,
    /// Per arm, in system order.
    pub arms: Vec<ArmFeedback>,
}

/// Why cooperative motion is frozen on this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Freeze {
    /// No fresh pose for a base the mode needs.
    StaleLocalisation(usize),
    /// A needed robot's connection is down.
    LinkDown(Part),
    /// A grasping arm has reported no EE pose.
    NoFeedback(usize),
    /// The grasp set's EEs do not define an object.
    DegenerateGrasp(usize, usize),
}

/// The held object as reported each tick.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectStatus {
    /// Held (established and not released); otherwise a preview from the current EEs.
    pub held: bool,
    /// Object frame in the world.
    pub world_from_object: Iso,
    /// Diameter, metres.
    pub diameter: f64,
    /// Largest change of a pairwise EE distance since establishment, metres.
    pub strain: f64,
    /// The grasp set (bit i = arm i).
    pub grasp: u64,
}

/// What the controller decided on one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct TickOutput {
    /// Tick number, from 1.
    pub tick: u64,
    /// Controller time of the tick.
    pub time: f64,
    /// Velocity command per base (base frame).
    pub base_commands: Vec<BaseVelocity>,
    /// EE target per arm (`mount_from_ee`); `None` until the arm has reported a pose.
    pub arm_targets: Vec<Option<Iso>>,
    /// One result per input event, in order.
    pub event_results: Vec<Result<(), EventError>>,
    /// The mode after the events.
    pub mode: Mode,
    /// The safety gate.
    pub safety: SafetyStatus,
    /// Every base the mode needs is localised (a base's localisation is independent of its
    /// robot link: motion capture sees a robot whose driver is down).
    pub tracking_ok: bool,
    /// Reasons cooperative motion is frozen (empty when it is not).
    pub freeze: Vec<Freeze>,
    /// Limits acting on this tick, worst first.
    pub limits: Vec<Limit>,
    /// Fraction of the commanded step applied (1 when nothing limits).
    pub step_scale: f64,
    /// The object (held, or a preview of what would be established).
    pub object: Option<ObjectStatus>,
    /// Per base: the pose used this tick (calibrated, extrapolated), if fresh.
    pub world_from_base: Vec<Option<Iso>>,
    /// Per base: desired pose of a follower in groups 5 and 6.
    pub formation_targets: Vec<Option<Planar>>,
    /// Motion is being commanded (some base command or target changed because of the operator).
    pub moving: bool,
    /// The mode changed while the sticks were deflected: centre them to move in the new mode.
    pub recentre: bool,
}

/// The control core's state. See the module documentation for the tick.
#[derive(Clone, Debug)]
pub struct Controller {
    system: Arc<System>,
    config: ControlConfig,
    modes: ModeSelector,
    safety: Safety,
    object: Option<HeldObject>,
    targets: Vec<Option<Iso>>,
    commands: Vec<BaseVelocity>,
    /// Followers of the current base-set mode, captured at its entry.
    formation: Option<Vec<Follower>>,
    /// `leader_from_object` while a group 3/5 mode carries the object with its leader.
    carry: Option<Iso>,
    translation_axes: AxesFrame,
    rotation_axes: AxesFrame,
    last_time: Option<f64>,
    tick: u64,
    /// The mode of the previous tick: a change resets formation and carry anchors.
    last_mode: Mode,
    /// After a mode change the command counts as zero until every axis is back near centre,
    /// so a stick held through a mode switch never becomes motion in the new mode.
    recentre: bool,
}

/// Largest axis deflection that counts as "centred" after a mode change.
pub const CENTRED: f64 = 0.05;

/// Per-tick measurements derived from the feedback.
struct Measured {
    base_link_ok: Vec<bool>,
    arm_link_ok: Vec<bool>,
    world_from_base: Vec<Option<Iso>>,
    world_from_mount: Vec<Option<Iso>>,
    mount_from_ee: Vec<Option<Iso>>,
}

impl Controller {
    /// A controller for `system`, starting in group 1 on the first arm with the e-stop clear.
    pub fn new(system: Arc<System>, config: ControlConfig) -> Self {
        let (n, m) = (system.n(), system.m());
        Controller {
            modes: ModeSelector::new(n, m),
            safety: Safety::default(),
            object: None,
            targets: vec![None; n],
            commands: vec![BaseVelocity::ZERO; m],
            formation: None,
            carry: None,
            translation_axes: config.object_translation_axes,
            rotation_axes: config.object_rotation_axes,
            last_time: None,
            tick: 0,
            last_mode: ModeSelector::new(n, m).mode(),
            recentre: false,
            system,
            config,
        }
    }

    /// The system this controller drives.
    pub fn system(&self) -> &Arc<System> {
        &self.system
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.modes.mode()
    }

    /// The current grasp set.
    pub fn grasp(&self) -> u64 {
        self.modes.grasp()
    }

    /// The held object, if any.
    pub fn object(&self) -> Option<&HeldObject> {
        self.object.as_ref()
    }

    /// Current axes of group-4 object translation and rotation.
    pub fn object_axes(&self) -> (AxesFrame, AxesFrame) {
        (self.translation_axes, self.rotation_axes)
    }

    /// Runs one control tick.
    pub fn step(&mut self, input: &TickInput) -> TickOutput {
        let nominal = 1.0 / self.config.rate_hz;
        let dt = match self.last_time {
            Some(t) if input.time > t => (input.time - t).min(0.1),
            Some(_) => 0.0,
            None => nominal,
        };
        self.last_time = Some(input.time.max(self.last_time.unwrap_or(f64::NEG_INFINITY)));
        self.tick += 1;

        let event_results = input.events.iter().map(|e| self.apply_event(e)).collect();
        let mode = self.modes.mode();
        if mode != self.last_mode {
            self.formation = None;
            self.carry = None;
            self.last_mode = mode;
            self.recentre = true;
        }

        let measured = self.measure(input);
        for (target, ee) in self.targets.iter_mut().zip(&measured.mount_from_ee) {
            if target.is_none() {
                *target = *ee;
            }
        }
        let safety = self
            .safety
            .evaluate(input.time, &input.operator, self.config.watchdog_s);
        let mut axes = match input.operator.command {
            Some(c) if safety.active && c.axes.iter().all(|a| a.is_finite()) => {
                c.axes.map(|a| a.clamp(-1.0, 1.0))
            }
            _ => [0.0; 6],
        };
        if self.recentre {
            if axes.iter().all(|a| a.abs() <= CENTRED) {
                self.recentre = false;
            } else {
                axes = [0.0; 6];
            }
        }

        let mut out = TickOutput {
            tick: self.tick,
            time: input.time,
            base_commands: vec![BaseVelocity::ZERO; self.system.m()],
            arm_targets: Vec::new(),
            event_results,
            mode,
            safety,
            tracking_ok: true,
            freeze: Vec::new(),
            limits: Vec::new(),
            step_scale: 1.0,
            object: None,
            world_from_base: measured.world_from_base.clone(),
            formation_targets: vec![None; self.system.m()],
            moving: false,
            recentre: self.recentre,
        };
        if safety.estop {
            // Nothing moves: bases stop, every arm target stays where it is in its mount frame.
            self.carry = None;
        } else if mode.group == Group::Individual {
            self.individual(mode, safety.active, axes, dt, &mut out);
        } else {
            self.cooperative(&measured, mode, safety.active, axes, dt, &mut out);
        }
        self.commands.clone_from(&out.base_commands);
        out.arm_targets.clone_from(&self.targets);
        out.object = self.object_status(&measured);
        out.limits.sort_by(|a, b| {
            a.margin
                .partial_cmp(&b.margin)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        out
    }

    fn apply_event(&mut self, event: &Event) -> Result<(), EventError> {
        match event {
            Event::CycleGroup => {
                self.modes.cycle_group();
            }
            Event::CycleTarget => {
                self.modes.cycle_target();
            }
            Event::Select { group, targets } => {
                self.modes.select(&self.system, *group, targets)?;
            }
            Event::Estop => self.safety.estop(),
            Event::Reset => self.safety.reset(),
            Event::Frames {
                translation,
                rotation,
            } => {
                if let Some(t) = translation {
                    self.translation_axes = *t;
                }
                if let Some(r) = rotation {
                    self.rotation_axes = *r;
                }
            }
        }
        Ok(())
    }

    fn measure(&self, input: &TickInput) -> Measured {
        let sys = &self.system;
        let fresh = |s: &Stamped| {
            let age = input.time - s.stamp;
            (age <= self.config.localisation_timeout_s && age > -1.0).then_some(age.max(0.0))
        };
        let world_from_base: Vec<Option<Iso>> = sys
            .bases
            .iter()
            .enumerate()
            .map(|(j, base)| {
                let fb = input.bases.get(j)?;
                let s = fb.world_from_body?;
                let age = fresh(&s)?;
                if !crate::geometry::pose_is_finite(&s.pose) {
                    return None;
                }
                let world_from_base = s.pose * base.base_from_body.inverse();
                Some(if self.config.extrapolate_localisation && age > 0.0 {
                    move_base(&world_from_base, self.commands[j].displacement(age))
                } else {
                    world_from_base
                })
            })
            .collect();
        let world_from_mount = sys
            .arms
            .iter()
            .map(|arm| arm.world_from_mount(|b| world_from_base[b]))
            .collect();
        let mount_from_ee = (0..sys.n())
            .map(|i| {
                let fb = input.arms.get(i)?;
                fb.mount_from_ee
                    .filter(|s| fb.link_ok && crate::geometry::pose_is_finite(&s.pose))
                    .map(|s| s.pose)
            })
            .collect();
        Measured {
            base_link_ok: (0..sys.m())
                .map(|j| input.bases.get(j).is_some_and(|b| b.link_ok))
                .collect(),
            arm_link_ok: (0..sys.n())
                .map(|i| input.arms.get(i).is_some_and(|a| a.link_ok))
                .collect(),
            world_from_base,
            world_from_mount,
            mount_from_ee,
        }
    }

    /// The operator's velocity request for base `j` (paper Eq. 3), capped and acceleration-limited.
    fn base_request(
        &self,
        j: usize,
        axes: [f64; 6],
        dt: f64,
        limits: &mut Vec<Limit>,
    ) -> BaseVelocity {
        let base = &self.system.bases[j];
        let s = &self.config.speeds;
        let request = BaseVelocity {
            forward: axes[0] * s.base_linear,
            lateral: if base.kind.holonomic() {
                axes[1] * s.base_linear
            } else {
                0.0
            },
            yaw_rate: axes[5] * s.base_angular,
        };
        self.limit_base(j, request, dt, limits)
    }

    fn limit_base(
        &self,
        j: usize,
        request: BaseVelocity,
        dt: f64,
        limits: &mut Vec<Limit>,
    ) -> BaseVelocity {
        let base = &self.system.bases[j];
        let (v, m) = cap_velocity(request, base.max_velocity);
        if let Some(margin) = m {
            limits.push(Limit {
                part: Part::Base(j),
                kind: LimitKind::BaseVelocity,
                margin,
            });
        }
        let (v, m) = limit_acceleration(v, self.commands[j], base.max_accel, dt);
        if let Some(margin) = m {
            limits.push(Limit {
                part: Part::Base(j),
                kind: LimitKind::BaseAccel,
                margin,
            });
        }
        v
    }

    fn release_if_grasping(&mut self, part: Part) {
        let grasp = self.modes.grasp();
        let touches = match part {
            Part::Arm(i) => grasp & (1 << i) != 0,
            Part::Base(j) => self.system.bases[j]
                .arms
                .iter()
                .any(|a| grasp & (1 << a) != 0),
        };
        if touches {
            self.object = None;
        }
    }

    /// Group 1: one arm's target or one base's velocity; nothing else moves.
    fn individual(
        &mut self,
        mode: Mode,
        active: bool,
        axes: [f64; 6],
        dt: f64,
        out: &mut TickOutput,
    ) {
        let Some(part) = mode.parts().first().copied() else {
            return;
        };
        match part {
            Part::Arm(i) => {
                if !active || axes.iter().all(|a| *a == 0.0) {
                    return;
                }
                let Some(target) = self.targets[i] else {
                    return;
                };
                let arm = &self.system.arms[i];
                let s = &self.config.speeds;
                let v = s.arm_linear.min(arm.max_speed);
                let w = s.arm_angular.min(arm.max_angular_speed);
                let twist = Twist {
                    linear: Vector3::new(axes[0], axes[1], axes[2]) * v,
                    angular: Vector3::new(axes[3], axes[4], axes[5]) * w,
                };
                let mut next = apply_twist(&target, &twist, dt, AxesFrame::World, AxesFrame::World);
                let p = next.translation.vector;
                let margin = arm.reach.margin(&p);
                if margin < 0.0 {
                    next.translation.vector = arm.reach.clamp(&p);
                    out.limits.push(Limit {
                        part,
                        kind: LimitKind::Reach,
                        margin,
                    });
                }
                self.release_if_grasping(part);
                out.moving = true;
                self.targets[i] = Some(next);
            }
            Part::Base(j) => {
                if !active {
                    return;
                }
                let v = self.base_request(j, axes, dt, &mut out.limits);
                if !v.is_zero() {
                    self.release_if_grasping(part);
                    out.moving = true;
                }
                out.base_commands[j] = v;
            }
        }
    }

    /// Groups 2-6: every grasping arm follows the object; the object and bases move per group.
    fn cooperative(
        &mut self,
        m: &Measured,
        mode: Mode,
        active: bool,
        axes: [f64; 6],
        dt: f64,
        out: &mut TickOutput,
    ) {
        let sys = Arc::clone(&self.system);
        let grasp = self.modes.grasp();
        let mut needed = mode.moving_bases();
        for a in bits(grasp) {
            if let Some(b) = sys.arms[a].base() {
                needed |= 1 << b;
            }
        }
        for b in bits(needed) {
            if !m.base_link_ok[b] {
                out.freeze.push(Freeze::LinkDown(Part::Base(b)));
            } else if m.world_from_base[b].is_none() {
                out.freeze.push(Freeze::StaleLocalisation(b));
                out.tracking_ok = false;
            }
        }
        for a in bits(grasp) {
            if !m.arm_link_ok[a] {
                out.freeze.push(Freeze::LinkDown(Part::Arm(a)));
            } else if m.mount_from_ee[a].is_none() {
                out.freeze.push(Freeze::NoFeedback(a));
            }
        }
        if self.object.as_ref().is_some_and(|o| o.grasp != grasp) {
            self.object = None;
        }
        if !out.freeze.is_empty() {
            self.carry = None;
            return;
        }
        let world_from_ee =
            |a: usize| -> Option<Iso> { Some(m.world_from_mount[a]? * m.mount_from_ee[a]?) };
        if self.object.is_none() {
            let ees: Vec<(usize, Iso)> = bits(grasp)
                .filter_map(|a| Some((a, world_from_ee(a)?)))
                .collect();
            match HeldObject::establish(grasp, &ees) {
                Ok(obj) => {
                    // Grasping arms now follow the object: start from where they are.
                    for (a, _) in &ees {
                        self.targets[*a] = m.mount_from_ee[*a];
                    }
                    self.object = Some(obj);
                }
                Err(GraspError::Coincident(a, b)) => {
                    out.freeze.push(Freeze::DegenerateGrasp(a, b));
                    return;
                }
                Err(GraspError::TooFew) => return,
            }
        }
        let Some(object) = self.object.clone() else {
            return;
        };

        // Formation for base sets, captured at mode entry.
        let leader = mode.leader();
        let base_set = matches!(
            mode.group,
            Group::BasesCarryObject | Group::BasesObjectFixed
        );
        if base_set
            && self.formation.is_none()
            && let Some(l) = leader
        {
            let wl = m.world_from_base[l].map(|p| Planar::from_pose(&p));
            let followers = bits(mode.moving_bases())
                .filter(|b| *b != l)
                .filter_map(|b| {
                    let wf = Planar::from_pose(&m.world_from_base[b]?);
                    Some(Follower {
                        base: b,
                        leader_from_follower: wl?.inverse().compose(wf),
                        integral: Default::default(),
                    })
                })
                .collect();
            self.formation = Some(followers);
        }

        // The requested step.
        let s = &self.config.speeds;
        let mut u_req = match leader {
            Some(l) if active => self.base_request(l, axes, dt, &mut out.limits),
            _ => BaseVelocity::ZERO,
        };
        let mut xi_req = if mode.group == Group::Cooperative && active {
            Twist {
                linear: Vector3::new(axes[0], axes[1], axes[2]) * s.object_linear,
                angular: Vector3::new(axes[3], axes[4], axes[5]) * s.object_angular,
            }
        } else {
            Twist::zero()
        };
        let carrying = matches!(
            mode.group,
            Group::BaseCarriesObject | Group::BasesCarryObject
        );
        let leader_now = leader.and_then(|l| m.world_from_base[l]);
        if carrying {
            match (active, leader_now) {
                (true, Some(wl)) => {
                    if self.carry.is_none() {
                        self.carry = Some(wl.inverse() * object.world_from_object);
                    }
                }
                _ => self.carry = None,
            }
        }
        let world_from_object = match (self.carry, leader_now) {
            (Some(lo), Some(wl)) if carrying => wl * lo,
            _ => object.world_from_object,
        };

        // Scale the whole step so every constraint holds.
        let step = StepModel {
            system: &sys,
            object: &object,
            world_from_object,
            world_from_base: &m.world_from_base,
            group: mode.group,
            leader,
            moving: mode.moving_bases(),
            u: u_req,
            xi: xi_req,
            axes: (self.translation_axes, self.rotation_axes),
        };
        let moving_request = !u_req.is_zero() || !xi_req.is_zero();
        let alpha = if moving_request {
            let alpha =
                step.largest_fraction(dt, self.config.reach_lookahead_s.max(dt), &mut out.limits);
            out.step_scale = alpha;
            alpha
        } else {
            1.0
        };
        u_req = u_req.scaled(alpha);
        xi_req = xi_req.scaled(alpha);
        out.moving = moving_request && alpha > 0.0;

        // Evolve the object.
        let world_from_object = if mode.group == Group::Cooperative {
            apply_twist(
                &world_from_object,
                &xi_req,
                dt,
                self.translation_axes,
                self.rotation_axes,
            )
        } else {
            world_from_object
        };
        if let Some(o) = self.object.as_mut() {
            o.world_from_object = world_from_object;
        }

        // Bases: leader, followers, everybody else still.
        if let Some(l) = leader {
            out.base_commands[l] = u_req;
        }
        if let Some(wl) = leader_now {
            let wl = Planar::from_pose(&wl);
            let mut formation = self.formation.take();
            for f in formation.iter_mut().flatten() {
                let desired = f.desired(wl);
                out.formation_targets[f.base] = Some(desired);
                let Some(measured) = m.world_from_base[f.base].map(|p| Planar::from_pose(&p))
                else {
                    continue;
                };
                // Followers move (and integrate) only while the operator commands motion: a
                // zero command moves nothing, not even to close a residual formation error.
                if !moving_request {
                    continue;
                }
                let input = FollowerInput {
                    desired,
                    measured,
                    feed_forward: carried_velocity(wl, u_req, desired.xy()),
                    holonomic: sys.bases[f.base].kind.holonomic(),
                    dt,
                };
                let cmd = follower_command(&self.config.follower, &input, &mut f.integral);
                out.base_commands[f.base] = self.limit_base(f.base, cmd, dt, &mut out.limits);
                if !out.base_commands[f.base].is_zero() {
                    out.moving = true;
                }
            }
            self.formation = formation;
        }

        // Every grasping arm: the one rule, from its base's measured pose.
        for (a, g) in &object.object_from_ee {
            if let Some(wm) = m.world_from_mount[*a] {
                self.targets[*a] = Some(wm.inverse() * world_from_object * g);
            }
        }
    }

    fn object_status(&self, m: &Measured) -> Option<ObjectStatus> {
        let grasp = self.modes.grasp();
        let ees: Vec<(usize, Iso)> = bits(grasp)
            .filter_map(|a| Some((a, m.world_from_mount[a]? * m.mount_from_ee[a]?)))
            .collect();
        let complete = ees.len() == grasp.count_ones() as usize;
        match &self.object {
            Some(o) => {
                let positions: Vec<Vector3<f64>> =
                    ees.iter().map(|(_, p)| p.translation.vector).collect();
                Some(ObjectStatus {
                    held: true,
                    world_from_object: o.world_from_object,
                    diameter: o.diameter,
                    strain: if complete { o.strain(&positions) } else { 0.0 },
                    grasp: o.grasp,
                })
            }
            None if complete => {
                let preview = HeldObject::establish(grasp, &ees).ok()?;
                Some(ObjectStatus {
                    held: false,
                    world_from_object: preview.world_from_object,
                    diameter: preview.diameter,
                    strain: 0.0,
                    grasp,
                })
            }
            None => None,
        }
    }
}

/// The prediction used to scale a cooperative step: where every grasping arm's target would be
/// if a fraction `alpha` of the requested step were applied for `h` seconds.
struct StepModel<'a> {
    system: &'a System,
    object: &'a HeldObject,
    world_from_object: Iso,
    world_from_base: &'a [Option<Iso>],
    group: Group,
    leader: Option<usize>,
    moving: u64,
    u: BaseVelocity,
    xi: Twist,
    axes: (AxesFrame, AxesFrame),
}

impl StepModel<'_> {
    /// Predicted `mount_from_ee` target of every grasping arm (arm order).
    fn predict(&self, alpha: f64, h: f64, out: &mut Vec<(usize, Iso)>) {
        out.clear();
        let leader_now = self.leader.and_then(|l| self.world_from_base[l]);
        let leader_next = leader_now.map(|wl| move_base(&wl, self.u.scaled(alpha).displacement(h)));
        // The rigid motion the leader makes, applied to everything that moves with it.
        let carried = match (leader_now, leader_next) {
            (Some(now), Some(next)) => next * now.inverse(),
            _ => Iso::identity(),
        };
        let world_from_object = match self.group {
            Group::Cooperative => apply_twist(
                &self.world_from_object,
                &self.xi.scaled(alpha),
                h,
                self.axes.0,
                self.axes.1,
            ),
            Group::BaseCarriesObject | Group::BasesCarryObject => carried * self.world_from_object,
            _ => self.world_from_object,
        };
        for (a, g) in &self.object.object_from_ee {
            // Bases that move with the leader are predicted to move rigidly with it.
            let predicted = |b: usize| {
                let wb = self.world_from_base[b]?;
                Some(if self.moving & (1 << b) != 0 {
                    carried * wb
                } else {
                    wb
                })
            };
            let Some(world_from_mount) = self.system.arms[*a].world_from_mount(predicted) else {
                continue;
            };
            out.push((*a, world_from_mount.inverse() * world_from_object * g));
        }
    }

    /// Mask of the grasping arms whose target at fraction `alpha` falls below its floor margin
    /// at any of the horizons.
    fn reach_violations(
        &self,
        alpha: f64,
        horizons: [f64; 2],
        floor: &[f64],
        buf: &mut Vec<(usize, Iso)>,
    ) -> u64 {
        let mut violating = 0u64;
        for h in horizons {
            self.predict(alpha, h, buf);
            for ((a, p), f) in buf.iter().zip(floor) {
                if self.system.arms[*a].reach.margin(&p.translation.vector) < *f {
                    violating |= 1 << a;
                }
            }
        }
        violating
    }

    /// The largest fraction of the step that keeps every grasping target within reach (now and
    /// `lookahead` ahead; a target already outside may not get worse), every EE within its speed
    /// and every follower within its velocity limits. Pushes the limits that acted.
    fn largest_fraction(&self, dt: f64, lookahead: f64, limits: &mut Vec<Limit>) -> f64 {
        let sys = self.system;
        let mut now = Vec::with_capacity(self.object.object_from_ee.len());
        let mut next = Vec::with_capacity(now.capacity());
        self.predict(0.0, dt, &mut now);
        let margin_now: Vec<f64> = now
            .iter()
            .map(|(a, p)| sys.arms[*a].reach.margin(&p.translation.vector))
            .collect();
        for ((a, _), m0) in now.iter().zip(&margin_now) {
            if *m0 < 0.0 {
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::Reach,
                    margin: *m0,
                });
            }
        }

        // EE speed: the target's rate of change due to the command, per arm.
        let mut hi: f64 = 1.0;
        self.predict(1.0, dt, &mut next);
        for ((a, p0), (_, p1)) in now.iter().zip(&next) {
            let arm = &sys.arms[*a];
            let (d, ang) = crate::geometry::pose_delta(p0, p1);
            let (v, w) = (d / dt.max(1e-9), ang / dt.max(1e-9));
            if v > arm.max_speed {
                hi = hi.min(arm.max_speed / v);
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::Speed,
                    margin: arm.max_speed - v,
                });
            }
            if w > arm.max_angular_speed {
                hi = hi.min(arm.max_angular_speed / w);
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::AngularSpeed,
                    margin: arm.max_angular_speed - w,
                });
            }
        }

        // Followers must be able to keep up with the leader.
        if let Some(wl) = self.leader.and_then(|l| self.world_from_base[l]) {
            let wl = Planar::from_pose(&wl);
            for b in bits(self.moving).filter(|b| Some(*b) != self.leader) {
                let Some(wf) = self.world_from_base[b] else {
                    continue;
                };
                let wf = Planar::from_pose(&wf);
                let ff = carried_velocity(wl, self.u, wf.xy());
                let body = nalgebra::Rotation2::new(-wf.yaw) * ff.linear;
                let base = &sys.bases[b];
                let mut req = vec![
                    (body.x.abs(), base.max_velocity.forward),
                    (ff.yaw_rate.abs(), base.max_velocity.yaw_rate),
                ];
                if base.kind.holonomic() {
                    req.push((body.y.abs(), base.max_velocity.lateral));
                }
                for (r, max) in req {
                    if r > max {
                        hi = hi.min(max / r);
                        limits.push(Limit {
                            part: Part::Base(b),
                            kind: LimitKind::FollowerSpeed,
                            margin: if max > 0.0 { 1.0 - r / max } else { -1.0 },
                        });
                    }
                }
            }
        }

        // Reach, one tick and one look-ahead ahead.
        let floor: Vec<f64> = margin_now.iter().map(|m| m.min(0.0) - 1e-12).collect();
        let binding = self.reach_violations(hi, [dt, lookahead], &floor, &mut next);
        let alpha = if binding == 0 {
            hi
        } else {
            largest_feasible(hi, |a| {
                self.reach_violations(a, [dt, lookahead], &floor, &mut next) == 0
            })
        };
        if binding != 0 {
            self.predict(alpha, lookahead, &mut next);
            for (a, p) in next.iter().filter(|(a, _)| binding & (1 << a) != 0) {
                let margin = sys.arms[*a].reach.margin(&p.translation.vector);
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::Reach,
                    margin,
                });
            }
        }
        alpha
    }
}
