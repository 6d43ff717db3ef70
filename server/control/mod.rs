//! The control core: a pure, deterministic step from the operator's high-level command and the
//! robots' feedback to base velocities and end-effector targets (DESIGN §2-§6).
//!
//! No I/O, no clock, no threads: time is an input. Given the same [`System`], config and sequence
//! of [`TickInput`]s the controller produces the same [`TickOutput`]s, so runs can be recorded and
//! replayed. Lifecycle: [`Controller::new`] once, then [`Controller::step`] once per control tick.
//!
//! Each tick:
//! 1. discrete operator events (cycle, select, e-stop, reset) are applied in arrival order;
//! 2. localisation is checked for freshness, calibrated (`world_from_body * body_from_base`),
//!    filtered and predicted to now ([`filter`]: noise out, latency compensated with each
//!    base's dynamics model, [`dynamics`]);
//! 3. the safety gate (deadman, watchdog, e-stop, re-arm) decides whether motion is allowed,
//!    and after a mode change the command counts as zero until the sticks are back at centre;
//! 4. the current mode turns the command into motion: group 1 moves one arm target or one base;
//!    groups 2-6 evolve the held object's pose and drive the leader (and followers), and every
//!    grasping arm gets `mount_from_ee* = inverse(world_from_mount) * world_from_object *
//!    object_from_ee` from its base's *measured* pose;
//! 5. the whole cooperative step is scaled to the largest fraction for which every base could
//!    still stop with every grasping target inside its reach, every EE within its speed, and
//!    every follower within its velocity and acceleration limits ([`step`]); followers track
//!    their formation with a predictive closed-loop law ([`formation`]); the grasp strain
//!    measured from EE feedback freezes cooperative motion beyond a threshold.

mod cooperative;
pub(crate) mod dynamics;
pub(crate) mod filter;
pub(crate) mod formation;
pub mod gripper;
#[cfg(test)]
mod gripper_rule_tests;
pub mod ideal;
pub(crate) mod limits;
pub(crate) mod object;
#[cfg(test)]
mod proptests;
pub mod safety;
pub(crate) mod step;

use crate::config::{ControlConfig, FilterConfig};
use crate::geometry::{AxesFrame, BaseVelocity, Iso, Planar, Twist, apply_twist, move_base};
use crate::modes::{Group, Mode, ModeError, ModeSelector};
use crate::sets::ArmSet;
use crate::system::{Part, System};
use dynamics::CommandLog;
use filter::PoseFilter;
use formation::Follower;
use gripper::{GripperError, GripperFeedback, GripperState, GripperStatus};
use limits::{Limit, LimitKind, cap_velocity, limit_acceleration};
use nalgebra::{Rotation2, Vector2, Vector3};
use object::HeldObject;
use safety::{OperatorInput, Safety, SafetyStatus};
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
    /// Its gripper's feedback, when it has a gripper.
    pub gripper: Option<GripperFeedback>,
}

/// A discrete operator request.
#[derive(Clone, Debug, PartialEq)]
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
    /// Re-anchor the bases localised by odometry at their configured start poses (the
    /// operator has driven them back onto their marks). Refused while anything moves or the
    /// deadman is held; accepted, the formation and object are recaptured from the new poses.
    AnchorOdometry,
    /// Close (`close` true) or open the gripper of an arm (a part id, `husky.arm`).
    Gripper {
        /// The arm's part id.
        arm: String,
        /// Close it (true) or open it.
        close: bool,
    },
    /// The gripper button of the server's gamepad: the grippers of the targeted arms (of a
    /// targeted base's unit too) close, or open when they are all closed.
    GripperToggle,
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
    /// Odometry can only be re-anchored with everything at rest.
    #[error(
        "re-anchoring odometry needs everything at rest: release the deadman and let the bases stop"
    )]
    AnchorWhileMoving,
    /// A gripper request was refused.
    #[error(transparent)]
    Gripper(#[from] GripperError),
    /// A cooperative mode needs every grasping gripper holding; this one does not.
    #[error(
        "group {group} needs every grasping gripper closed: the gripper of {arm} is {state} \
         (close it first)"
    )]
    GripperOpen {
        /// The group that was asked for.
        group: u8,
        /// The arm whose gripper does not hold.
        arm: String,
        /// What its gripper is doing.
        state: &'static str,
    },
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
            EventError::AnchorWhileMoving => "moving",
            EventError::Gripper(g) => g.code(),
            EventError::GripperOpen { .. } => "gripper_open",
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
    /// Base `b`'s pose filter has not settled yet: an object established now would keep the
    /// noise of its first samples.
    Settling(usize),
    /// Base `b` is still moving from before this mode was entered: the mode's motion waits
    /// until it has stopped (the object is held where it is in the world meanwhile).
    Coasting(usize),
    /// The grasp strain measured from EE feedback passed `[control.strain] freeze_m`: the
    /// pair of arms whose distance changed most, and by how much (metres).
    Strain(usize, usize, f64),
    /// A grasping arm's gripper does not hold (it opened, its report disagrees with the
    /// command, or its link is down): what it is doing.
    Gripper(usize, GripperState),
}

/// How strained the held object is, measured from EE feedback.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StrainLevel {
    /// Below `[control.strain] warn_m`.
    #[default]
    Ok,
    /// Above `warn_m`.
    Warn,
    /// Above `freeze_m` (or not yet back below `warn_m` since): cooperative motion is frozen.
    Freeze,
}

/// A follower's formation error on one tick: where it is against where it should be.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FormationError {
    /// Position error, metres.
    pub position: f64,
    /// Heading error, radians (signed, desired minus measured).
    pub heading: f64,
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
    /// Largest change of a pairwise EE distance since establishment, metres (measured from EE
    /// feedback and the bases' poses).
    pub strain: f64,
    /// How that compares with the guard's thresholds.
    pub strain_level: StrainLevel,
    /// The grasp set (bit i = arm i).
    pub grasp: ArmSet,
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
    /// Per base: the pose used this tick (calibrated, filtered, predicted to now); `None` when
    /// it had no fresh one (the snapshot keeps the last known pose for display).
    pub world_from_base: Vec<Option<Iso>>,
    /// Per base: its estimated body velocity (from the pose filter; the dynamics model's when
    /// the filter is off).
    pub base_velocities: Vec<Option<BaseVelocity>>,
    /// Per base: desired pose of a follower in groups 5 and 6.
    pub formation_targets: Vec<Option<Planar>>,
    /// Per base: a follower's formation error now.
    pub formation_errors: Vec<Option<FormationError>>,
    /// Per arm: in cooperative modes, the smallest reach margin its target would keep if every
    /// base braked after this tick, less the prediction's uncertainty, metres.
    pub stop_margins: Vec<Option<f64>>,
    /// Motion is being commanded (some base command or target changed because of the operator).
    pub moving: bool,
    /// The mode changed while the sticks were deflected: centre them to move in the new mode.
    pub recentre: bool,
    /// An [`Event::AnchorOdometry`] was accepted on this tick: the loop re-anchors the
    /// odometry-localised bases before the next.
    pub anchor_odometry: bool,
    /// Per arm: its gripper (what was commanded, what it reports); `None` without one.
    pub grippers: Vec<Option<GripperStatus>>,
}

/// The control core's state. See the module documentation for the tick.
#[derive(Clone, Debug)]
pub struct Controller {
    system: Arc<System>,
    config: ControlConfig,
    filter: FilterConfig,
    modes: ModeSelector,
    safety: Safety,
    object: Option<HeldObject>,
    targets: Vec<Option<Iso>>,
    commands: Vec<BaseVelocity>,
    /// Per base: the commands sent, for its dynamics model.
    logs: Vec<CommandLog>,
    /// Per base: the pose filter.
    filters: Vec<PoseFilter>,
    /// Followers of the current base-set mode, captured at its entry.
    formation: Option<Vec<Follower>>,
    /// `leader_from_object` while a group 3/5 mode carries the object with its leader.
    carry: Option<Iso>,
    /// The measured strain passed the freeze threshold and has not come back below the warning.
    strain_frozen: bool,
    /// The fraction of the cooperative request applied on the last tick that asked for motion.
    last_alpha: f64,
    /// The mode was entered while some base it involves was still moving: it waits until they
    /// have all stopped.
    coast_guard: bool,
    /// A cooperative mode left while its bases were still coasting: it keeps holding the object
    /// (carried or fixed, as it did) until they have stopped, then the new mode takes over.
    previous: Option<Mode>,
    translation_axes: AxesFrame,
    rotation_axes: AxesFrame,
    last_time: Option<f64>,
    tick: u64,
    /// The mode of the previous tick: a change resets formation and carry anchors.
    last_mode: Mode,
    /// After a mode change the command counts as zero until every axis is back near centre,
    /// so a stick held through a mode switch never becomes motion in the new mode.
    recentre: bool,
    /// Per arm: its gripper, `None` without one.
    grippers: Vec<Option<GripperStatus>>,
}

/// Largest axis deflection that counts as "centred" after a mode change.
pub const CENTRED: f64 = 0.05;

/// Per-tick measurements derived from the feedback.
struct Measured {
    /// Per base: its pose filter has settled (always, with the filter off).
    settled: Vec<bool>,
    base_link_ok: Vec<bool>,
    arm_link_ok: Vec<bool>,
    world_from_base: Vec<Option<Iso>>,
    base_velocities: Vec<Option<BaseVelocity>>,
    world_from_mount: Vec<Option<Iso>>,
    mount_from_ee: Vec<Option<Iso>>,
}

impl Controller {
    /// A controller for `system`, starting in group 1 on the first arm with the e-stop clear,
    /// filtering localisation with the default pose filter.
    pub fn new(system: Arc<System>, config: ControlConfig) -> Self {
        let (n, m) = (system.n(), system.m());
        Controller {
            modes: ModeSelector::new(n, m),
            safety: Safety::default(),
            object: None,
            targets: vec![None; n],
            commands: vec![BaseVelocity::ZERO; m],
            logs: vec![CommandLog::default(); m],
            filters: vec![PoseFilter::default(); m],
            formation: None,
            carry: None,
            strain_frozen: false,
            last_alpha: 1.0,
            coast_guard: false,
            previous: None,
            translation_axes: config.object_translation_axes,
            rotation_axes: config.object_rotation_axes,
            last_time: None,
            tick: 0,
            last_mode: ModeSelector::new(n, m).mode(),
            recentre: false,
            grippers: system
                .arms
                .iter()
                .map(|a| {
                    a.gripper.then_some(GripperStatus {
                        commanded: None,
                        feedback: GripperFeedback::default(),
                    })
                })
                .collect(),
            filter: FilterConfig::default(),
            system,
            config,
        }
    }

    /// The same controller with the pose filter set up as `filter` says (`[localisation.filter]`).
    pub fn with_filter(mut self, filter: FilterConfig) -> Self {
        self.filter = filter;
        self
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
    pub fn grasp(&self) -> ArmSet {
        self.modes.grasp()
    }

    /// The held object, if any.
    pub fn object(&self) -> Option<&HeldObject> {
        self.object.as_ref()
    }

    /// Per base: the identified ratio of achieved to commanded speed (forward, lateral, yaw).
    pub fn speed_gains(&self) -> Vec<[f64; 3]> {
        self.logs.iter().map(|l| l.gain()).collect()
    }

    /// Per base: how many times its pose filter has (re)started.
    pub fn filter_resets(&self) -> Vec<u64> {
        self.filters.iter().map(|f| f.resets).collect()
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
        for (i, g) in self.grippers.iter_mut().enumerate() {
            if let Some(g) = g {
                g.feedback = input
                    .arms
                    .get(i)
                    .and_then(|a| a.gripper)
                    .unwrap_or_default();
            }
        }

        let mut anchor_odometry = false;
        let event_results = input
            .events
            .iter()
            .map(|e| {
                let result = self.apply_event(e, input);
                anchor_odometry |= *e == Event::AnchorOdometry && result.is_ok();
                result
            })
            .collect();
        let mode = self.modes.mode();
        if mode != self.last_mode {
            // Bases still coasting from a cooperative mode are finished off by that mode: the
            // stop it predicted is the stop they make. Only a mode that commanded the motion
            // owns it: one left while it still waited for earlier bases to stop (its coasting
            // guard up) predicted nothing, and the new mode's own guard waits for them — an
            // object carried with a base whose coasting no mode planned would drag its arms
            // out of reach.
            let left = self.last_mode;
            let owns_coasting = self.previous.is_some() || !self.coast_guard;
            if left.group.cooperative()
                && self.object.is_some()
                && owns_coasting
                && self.any_base_moving(input.time)
            {
                self.previous.get_or_insert(left);
            } else {
                self.previous = None;
                self.formation = None;
                self.carry = None;
            }
            self.last_mode = mode;
            self.recentre = true;
            self.coast_guard = true;
        }

        let measured = self.measure(input, dt);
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

        let (n, m) = (self.system.n(), self.system.m());
        let mut out = TickOutput {
            tick: self.tick,
            time: input.time,
            base_commands: vec![BaseVelocity::ZERO; m],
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
            base_velocities: measured.base_velocities.clone(),
            formation_targets: vec![None; m],
            formation_errors: vec![None; m],
            stop_margins: vec![None; n],
            moving: false,
            recentre: self.recentre,
            anchor_odometry,
            grippers: Vec::new(),
        };
        if safety.estop {
            // Nothing moves: bases stop, every arm target stays where it is in its mount frame.
            self.carry = None;
        } else if let Some(previous) = self.previous {
            self.finish_previous(&measured, previous, input.time, dt, &mut out);
        } else if mode.group == Group::Individual {
            self.individual(&measured, mode, safety.active, axes, dt, &mut out);
        } else {
            let grasp = self.modes.grasp();
            self.cooperative(
                &measured,
                mode,
                grasp,
                safety.active,
                axes,
                input.time,
                dt,
                &mut out,
            );
        }
        self.commands.clone_from(&out.base_commands);
        for (j, log) in self.logs.iter_mut().enumerate() {
            log.record(
                &self.system.bases[j].dynamics,
                input.time,
                out.base_commands[j],
            );
        }
        out.arm_targets.clone_from(&self.targets);
        out.grippers.clone_from(&self.grippers);
        out.object = self.object_status(&measured);
        out.limits.sort_by(|a, b| {
            a.margin
                .partial_cmp(&b.margin)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        out.limits
            .dedup_by(|a, b| a.part == b.part && a.kind == b.kind);
        out
    }

    /// Whether any base still moves (its model velocity, now or when its last command arrives,
    /// or that command itself is not zero).
    fn any_base_moving(&self, now: f64) -> bool {
        self.system.bases.iter().zip(&self.logs).any(|(b, log)| {
            let d = &b.dynamics;
            !log.last().is_zero()
                || log
                    .velocity_at(d, now)
                    .to_array()
                    .iter()
                    .chain(log.velocity_at(d, now + d.delay).to_array().iter())
                    .any(|v| v.abs() > 1e-3)
        })
    }

    /// The previous cooperative mode holds the object while its bases come to rest (no motion
    /// is commanded); then the new mode starts.
    fn finish_previous(
        &mut self,
        m: &Measured,
        previous: Mode,
        now: f64,
        dt: f64,
        out: &mut TickOutput,
    ) {
        // The coasting is this mode's own: its guard against other modes' coasting is off.
        let guard = std::mem::replace(&mut self.coast_guard, false);
        let grasp = self.object.as_ref().map_or(self.modes.grasp(), |o| o.grasp);
        self.cooperative(m, previous, grasp, false, [0.0; 6], now, dt, out);
        self.coast_guard = guard;
        out.base_commands = vec![BaseVelocity::ZERO; self.system.m()];
        let moving: Vec<usize> = (0..self.system.m())
            .filter(|j| {
                let d = &self.system.bases[*j].dynamics;
                self.logs[*j]
                    .velocity_at(d, now)
                    .to_array()
                    .iter()
                    .any(|v| v.abs() > 1e-3)
                    || !self.logs[*j].last().is_zero()
            })
            .collect();
        // A mode that cannot hold the object (no pose, no link, no feedback) has nothing to
        // finish: the new mode starts at once.
        let cannot_hold = out.freeze.iter().any(|f| {
            matches!(
                f,
                Freeze::StaleLocalisation(_) | Freeze::LinkDown(_) | Freeze::NoFeedback(_)
            )
        });
        out.freeze
            .extend(moving.iter().copied().map(Freeze::Coasting));
        out.freeze.dedup();
        if moving.is_empty() || cannot_hold {
            self.previous = None;
            self.formation = None;
            self.carry = None;
        }
    }

    fn apply_event(&mut self, event: &Event, input: &TickInput) -> Result<(), EventError> {
        match event {
            Event::AnchorOdometry => {
                let deadman = input.operator.command.is_some_and(|c| c.deadman);
                if deadman || self.any_base_moving(input.time) {
                    return Err(EventError::AnchorWhileMoving);
                }
                // The poses jump: nothing captured from the old ones may steer the bases.
                self.previous = None;
                self.formation = None;
                self.carry = None;
                self.recentre = true;
            }
            Event::CycleGroup => {
                let mut next = self.modes.clone();
                next.cycle_group();
                self.enter(next)?;
            }
            Event::CycleTarget => {
                let mut next = self.modes.clone();
                next.cycle_target();
                self.enter(next)?;
            }
            Event::Select { group, targets } => {
                let mut next = self.modes.clone();
                next.select(&self.system, *group, targets)?;
                self.enter(next)?;
            }
            Event::Gripper { arm, close } => {
                let i = match self.system.part(arm) {
                    Some(Part::Arm(i)) if self.grippers[i].is_some() => i,
                    _ => return Err(GripperError::NoGripper(arm.clone()).into()),
                };
                self.check_gripper(i, *close)?;
                self.command_gripper(i, *close);
            }
            Event::GripperToggle => {
                let arms = self.targeted_grippers();
                if arms.is_empty() {
                    let mode = crate::modes::describe(&self.system, &self.modes.mode());
                    return Err(GripperError::NoGripper(mode.targets.join(", ")).into());
                }
                // Closed: commanded to close, or closed without a command yet (as the UI's).
                let close = !arms.iter().all(|i| {
                    self.grippers[*i].is_some_and(|g| {
                        g.commanded == Some(true)
                            || (g.commanded.is_none() && g.feedback.state == GripperState::Closed)
                    })
                });
                for i in &arms {
                    self.check_gripper(*i, close)?;
                }
                for i in arms {
                    self.command_gripper(i, close);
                }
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

    /// Makes `next` the mode selection, unless its mode is cooperative and a gripper of its
    /// grasp set does not hold (DESIGN §4's rule needs the object grasped).
    fn enter(&mut self, next: ModeSelector) -> Result<(), EventError> {
        let mode = next.mode();
        if mode.group.cooperative() {
            for a in next.grasp().iter() {
                if let Some(g) = self.grippers[a].filter(|g| !g.holds()) {
                    return Err(EventError::GripperOpen {
                        group: mode.group.number(),
                        arm: self.system.arms[a].id.clone(),
                        state: gripper_words(&g),
                    });
                }
            }
        }
        self.modes = next;
        Ok(())
    }

    /// The arms with a gripper that the current mode targets: a targeted arm, or the arm of a
    /// targeted base's unit.
    fn targeted_grippers(&self) -> Vec<usize> {
        let mut arms: Vec<usize> = Vec::new();
        for part in self.modes.mode().parts() {
            match part {
                Part::Arm(i) => arms.push(i),
                Part::Base(j) => arms.extend(self.system.bases[j].arms.iter().copied()),
            }
        }
        arms.retain(|i| self.grippers[*i].is_some());
        arms.dedup();
        arms
    }

    /// Whether arm `i`'s gripper may be closed (`close`) or opened now.
    fn check_gripper(&self, i: usize, close: bool) -> Result<(), GripperError> {
        let id = || self.system.arms[i].id.clone();
        let Some(g) = self.grippers[i] else {
            return Err(GripperError::NoGripper(id()));
        };
        if self.safety.latched() {
            return Err(GripperError::Estop(id()));
        }
        if !g.feedback.link_ok {
            return Err(GripperError::LinkDown(id()));
        }
        let cooperative = self.modes.mode().group.cooperative() || self.previous.is_some();
        let holding = self.object.as_ref().is_some_and(|o| o.grasp.contains(i));
        if !close && cooperative && holding {
            return Err(GripperError::HoldsObject(id()));
        }
        Ok(())
    }

    /// Commands arm `i`'s gripper. Opening a gripper of the held object's grasp (in group 1)
    /// releases the object: it is established again on the next cooperative mode.
    fn command_gripper(&mut self, i: usize, close: bool) {
        if let Some(g) = self.grippers[i].as_mut() {
            g.commanded = Some(close);
        }
        if !close && self.object.as_ref().is_some_and(|o| o.grasp.contains(i)) {
            self.object = None;
        }
    }

    /// Calibrates, filters and predicts every base's pose to now; takes in the EE feedback.
    fn measure(&mut self, input: &TickInput, dt: f64) -> Measured {
        let sys = Arc::clone(&self.system);
        let now = input.time;
        let timeout = self.config.localisation_timeout_s;
        let mut world_from_base = Vec::with_capacity(sys.m());
        let mut base_velocities = Vec::with_capacity(sys.m());
        for (j, base) in sys.bases.iter().enumerate() {
            let dynamics = &base.dynamics;
            let log = &self.logs[j];
            let model = |t: f64| log.model_velocity(dynamics, t);
            let sample = input
                .bases
                .get(j)
                .and_then(|fb| fb.world_from_body)
                .filter(|s| s.stamp.is_finite() && crate::geometry::pose_is_finite(&s.pose));
            let fresh = sample.filter(|s| {
                let age = now - s.stamp;
                age <= timeout && age > -1.0
            });
            let Some(s) = fresh else {
                world_from_base.push(None);
                base_velocities.push(None);
                continue;
            };
            let calibrated = s.pose * base.base_from_body.inverse();
            let stamp = s.stamp.min(now);
            if self.filter.enabled {
                let base_model = filter::BaseModel {
                    gait_hz: if dynamics.sway > 0.0 {
                        dynamics.gait_hz
                    } else {
                        0.0
                    },
                    sway_amplitude: dynamics.sway_at(model(now)),
                    speed_tolerance: log.gain_uncertainty(dynamics.speed_tolerance),
                };
                self.filters[j].update(&self.filter, base_model, &calibrated, stamp, &model);
                if let Some((velocity, stamp)) =
                    self.filters[j].smooth_velocity(&self.filter, base_model, &model)
                    && self.filters[j].settled(self.filter.settle_s)
                {
                    self.logs[j].learn(dynamics, stamp, velocity, dt);
                }
                let log = &self.logs[j];
                let model = |t: f64| log.model_velocity(dynamics, t);
                match self.filters[j].estimate(&self.filter, base_model, now, &model) {
                    Some((pose, linear, yaw_rate)) => {
                        let body = Rotation2::new(-crate::geometry::heading(&pose.rotation))
                            * Vector2::new(linear.x, linear.y);
                        world_from_base.push(Some(pose));
                        base_velocities.push(Some(BaseVelocity {
                            forward: body.x,
                            lateral: body.y,
                            yaw_rate,
                        }));
                    }
                    None => {
                        world_from_base.push(Some(calibrated));
                        base_velocities.push(Some(model(now)));
                    }
                }
            } else {
                let age = now - stamp;
                let pose = if self.config.extrapolate_localisation && age > 0.0 {
                    // Dead-reckon over the latency with the model's velocity (midpoint rule).
                    let v = model(stamp + 0.5 * age);
                    move_base(&calibrated, v.displacement(age))
                } else {
                    calibrated
                };
                world_from_base.push(Some(pose));
                base_velocities.push(Some(model(now)));
            }
        }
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
        let settled = (0..sys.m())
            .map(|j| !self.filter.enabled || self.filters[j].settled(self.filter.settle_s))
            .collect();
        Measured {
            settled,
            base_link_ok: (0..sys.m())
                .map(|j| input.bases.get(j).is_some_and(|b| b.link_ok))
                .collect(),
            arm_link_ok: (0..sys.n())
                .map(|i| input.arms.get(i).is_some_and(|a| a.link_ok))
                .collect(),
            world_from_base,
            base_velocities,
            world_from_mount,
            mount_from_ee,
        }
    }

    /// The operator's velocity request for base `j` (paper Eq. 3), capped to its velocity
    /// limits (uniformly: the direction and turning radius are kept).
    fn base_request(&self, j: usize, axes: [f64; 6], limits: &mut Vec<Limit>) -> BaseVelocity {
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
        let (v, m) = cap_velocity(request, base.max_velocity);
        if let Some(margin) = m {
            limits.push(Limit {
                part: Part::Base(j),
                kind: LimitKind::BaseVelocity,
                margin,
            });
        }
        v
    }

    /// [`Self::base_request`], then acceleration-limited from the last command (group 1).
    fn limited_request(
        &self,
        j: usize,
        axes: [f64; 6],
        dt: f64,
        limits: &mut Vec<Limit>,
    ) -> BaseVelocity {
        let v = self.base_request(j, axes, limits);
        let base = &self.system.bases[j];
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

    /// Releases the held object if `part` is one of the arms holding it, or carries one. The
    /// arms that hold it are the object's own grasp: a group-4 selection changes the grasp set
    /// at once, but the object is re-established with it only by a cooperative tick, and until
    /// then the earlier grasp still holds it (e.g. while its bases coast to a stop).
    fn release_if_grasping(&mut self, part: Part) {
        let Some(grasp) = self.object.as_ref().map(|o| o.grasp) else {
            return;
        };
        let touches = match part {
            Part::Arm(i) => grasp.contains(i),
            Part::Base(j) => self.system.bases[j].arms.iter().any(|a| grasp.contains(*a)),
        };
        if touches {
            self.object = None;
        }
    }

    /// Group 1: one arm's target or one base's velocity; nothing else moves. While the object
    /// is still held (no grasping part has moved), the grasping arms keep holding it where it
    /// is in the world, also while their bases coast to a stop.
    fn individual(
        &mut self,
        m: &Measured,
        mode: Mode,
        active: bool,
        axes: [f64; 6],
        dt: f64,
        out: &mut TickOutput,
    ) {
        self.carry = None;
        if let Some(part) = mode.parts().first().copied() {
            // A part whose link is down cannot take commands: nothing moves, nothing is shown
            // moving (a ROS topic of the wrong type, a lost bridge).
            let link_ok = match part {
                Part::Arm(i) => m.arm_link_ok[i],
                Part::Base(j) => m.base_link_ok[j],
            };
            let active = active && link_ok;
            match part {
                Part::Arm(i) => self.move_arm(i, active, axes, dt, out),
                Part::Base(j) => {
                    if active {
                        let v = self.limited_request(j, axes, dt, &mut out.limits);
                        if !v.is_zero() {
                            self.release_if_grasping(part);
                            out.moving = true;
                        }
                        out.base_commands[j] = v;
                    }
                }
            }
        }
        if let Some(object) = self.object.clone() {
            self.hold_object(m, &object, &object.world_from_object);
        }
    }

    /// Group 1 on an arm: its target moves at the commanded twist in its mount frame.
    fn move_arm(&mut self, i: usize, active: bool, axes: [f64; 6], dt: f64, out: &mut TickOutput) {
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
        // The target slides along the boundary, as far inside it as cooperative modes keep
        // every grasping target.
        let floor = self.config.limits.reach_floor_m;
        if margin < floor && margin < arm.reach.margin(&target.translation.vector) {
            next.translation.vector = arm.reach.clamp_inside(&p, floor);
            out.limits.push(Limit {
                part: Part::Arm(i),
                kind: LimitKind::Reach,
                margin,
            });
        }
        self.release_if_grasping(Part::Arm(i));
        out.moving = true;
        self.targets[i] = Some(next);
    }

    /// The one rule (DESIGN §4): every grasping arm's target from its base's measured pose and
    /// the object at `world_from_object`.
    fn hold_object(&mut self, m: &Measured, object: &HeldObject, world_from_object: &Iso) {
        for (a, g) in &object.object_from_ee {
            if let Some(wm) = m.world_from_mount[*a] {
                self.targets[*a] = Some(wm.inverse() * world_from_object * g);
            }
        }
    }

    fn object_status(&self, m: &Measured) -> Option<ObjectStatus> {
        let grasp = self.modes.grasp();
        let ees: Vec<(usize, Iso)> = grasp
            .iter()
            .filter_map(|a| Some((a, m.world_from_mount[a]? * m.mount_from_ee[a]?)))
            .collect();
        let complete = ees.len() == grasp.len();
        match &self.object {
            Some(o) => {
                let strain = if complete && o.grasp == grasp {
                    cooperative::measured_strain(o, &ees).0
                } else {
                    0.0
                };
                let s = &self.config.strain;
                Some(ObjectStatus {
                    held: true,
                    world_from_object: o.world_from_object,
                    diameter: o.diameter,
                    strain,
                    strain_level: if self.strain_frozen {
                        StrainLevel::Freeze
                    } else if strain > s.warn_m {
                        StrainLevel::Warn
                    } else {
                        StrainLevel::Ok
                    },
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
                    strain_level: StrainLevel::Ok,
                    grasp,
                })
            }
            None => None,
        }
    }
}

/// What a gripper that does not hold is doing, in words ("open", "closing", "not commanded
/// closed", "not connected").
pub(crate) fn gripper_words(g: &GripperStatus) -> &'static str {
    if !g.feedback.link_ok {
        "not connected"
    } else if g.commanded != Some(true) && g.shown_state() == GripperState::Unknown {
        "not commanded closed"
    } else {
        g.shown_state().word()
    }
}

/// A planar pose's position as a 2-vector (for the formation error).
fn planar_gap(a: Planar, b: Planar) -> FormationError {
    FormationError {
        position: (a.xy() - b.xy()).norm(),
        heading: crate::geometry::wrap_angle(a.yaw - b.yaw),
    }
}
