//! The interfaces robot and localisation back ends implement, one trait per capability.
//!
//! The control loop talks only to these traits, so the embedded simulator, ROS robots over
//! rosbridge, OptiTrack NatNet and future back ends plug in alike. Every method is called from
//! the control-loop thread once per tick and must return at once: a back end that does network
//! I/O does it on its own task and exchanges the latest values through shared state (never a
//! queue of stale commands).
//!
//! Lifecycle of a back end: built from its config section by the runtime, it may connect in the
//! background; every tick the loop calls `advance` (things with dynamics), reads feedback,
//! then sends commands; on shutdown it is dropped, which must stop its robots (a zero velocity
//! to every base) as far as its transport allows.

use crate::control::gripper::{GripperFeedback, GripperState};
use crate::control::safety::OperatorInput;
use crate::control::{
    ArmFeedback, BaseFeedback, Controller, Event, Stamped, TickInput, TickOutput,
};
use crate::geometry::{BaseVelocity, Iso};
use crate::sets::ArmSet;
use serde::Serialize;
use std::time::Instant;

mod link;
pub use link::{Detail, Link};

/// The console's monotonic clock: seconds since the runtime started. Shared by the control loop
/// and every back end so stamps are comparable.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    epoch: Instant,
}

impl Clock {
    /// A clock starting now.
    pub fn start() -> Self {
        Clock {
            epoch: Instant::now(),
        }
    }

    /// Seconds since the start.
    pub fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Controller time of an instant (negative before the start).
    pub fn at(&self, instant: Instant) -> f64 {
        match instant.checked_duration_since(self.epoch) {
            Some(d) => d.as_secs_f64(),
            None => -(self.epoch.duration_since(instant).as_secs_f64()),
        }
    }
}

/// Planar odometry of a base, as its driver reports it (display only).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Odometry {
    /// Body-frame velocity.
    pub velocity: BaseVelocity,
    /// When it was measured (controller time).
    pub stamp: f64,
}

/// A mobile base that takes body-frame velocity commands.
pub trait MobileBase: Send {
    /// Sends this tick's velocity (zero means stop). Called every tick.
    fn set_velocity(&mut self, now: f64, velocity: BaseVelocity);
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
    /// Latest odometry, if the back end has any.
    fn odometry(&self) -> Option<Odometry> {
        None
    }
}

/// An arm that takes end-effector targets in its mount frame and reports its EE pose.
pub trait Manipulator: Send {
    /// Sends this tick's EE target (`mount_from_ee`). Called every tick once a target exists.
    fn set_target(&mut self, now: f64, mount_from_ee: &Iso);
    /// Latest EE pose (`mount_from_ee`) with its capture time, if any has arrived.
    fn ee_pose(&self) -> Option<Stamped>;
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
}

/// An arm's gripper, opened and closed on the operator's command.
pub trait Gripper: Send {
    /// Sends the gripper's command (true = close). Called every tick once the operator has
    /// commanded it (never before: nothing opens or closes at start-up).
    fn command(&mut self, now: f64, close: bool);
    /// What it reports now ([`GripperState::Unknown`] when nothing is known).
    fn state(&self, now: f64) -> GripperState;
    /// Whether it reports its state at all (a gripper without feedback is taken to do what it
    /// was told).
    fn reports(&self) -> bool;
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
}

/// A source of base localisation (motion capture, ROS pose topics, the simulator).
pub trait PoseSource: Send {
    /// Writes the latest pose of each base's tracked body (`world_from_body`, controller time
    /// stamp of the capture) into `out`, indexed by base; `None` where nothing valid arrived.
    /// Invalid tracking (e.g. NatNet's tracking-valid flag clear) must yield `None`.
    fn poses(&mut self, now: f64, out: &mut [Option<Stamped>]);
    /// Connection state now.
    fn link(&self, now: f64) -> Link;
    /// Re-anchors every base localised by relative odometry at its configured start pose, so
    /// that its pose from the next call of [`PoseSource::poses`] on is that start pose moved by
    /// the odometry from now. Returns those bases' indices (none for an absolute source, the
    /// default).
    fn anchor_odometry(&mut self) -> Vec<usize> {
        Vec::new()
    }
}

/// The ground truth of the held object that a simulated back end knows.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectTruth {
    /// The arms holding it.
    pub grasp: ArmSet,
    /// True object frame (from the true EEs).
    pub world_from_object: Iso,
    /// Largest change of a pairwise true EE distance since the grasp began, metres.
    pub strain: f64,
    /// Largest strain seen since the grasp began, metres.
    pub max_strain: f64,
    /// Every gripper of the grasp holds it (closed); with one open the object is dropped.
    pub held: bool,
}

/// Something with its own dynamics that the control loop drives around every tick (the
/// embedded simulator). Lifecycle per tick: `advance` before feedback is read, `after_tick`
/// once the tick's commands have been sent.
pub trait Steppable: Send {
    /// Advances the dynamics to `now`.
    fn advance(&mut self, now: f64);
    /// Hears what the controller decided on this tick. The simulator takes the held grasp
    /// (`grasp`, `None` when nothing is held) from it to measure the object's true strain.
    fn after_tick(&mut self, _grasp: Option<ArmSet>) {}
    /// The ground truth of the held object, if this back end knows it.
    fn object_truth(&self) -> Option<ObjectTruth> {
        None
    }
}

/// The robot and localisation back ends the loop drives.
pub struct Backends {
    /// One per base, in system order.
    pub bases: Vec<Box<dyn MobileBase>>,
    /// One per arm, in system order.
    pub arms: Vec<Box<dyn Manipulator>>,
    /// Per arm, in system order: its gripper, if it has one.
    pub grippers: Vec<Option<Box<dyn Gripper>>>,
    /// Base localisation.
    pub poses: Box<dyn PoseSource>,
    /// Things with dynamics to advance each tick.
    pub steppers: Vec<Box<dyn Steppable>>,
}

/// What one tick read from the back ends and decided.
#[derive(Clone, Debug)]
pub struct TickRecord {
    /// The controller's output.
    pub output: TickOutput,
    /// Per arm: the EE feedback the tick used.
    pub mount_from_ee: Vec<Option<Stamped>>,
    /// Per base: its link.
    pub base_links: Vec<Link>,
    /// Per arm: its link.
    pub arm_links: Vec<Link>,
    /// Per arm: its gripper's link, if it has a gripper.
    pub gripper_links: Vec<Option<Link>>,
    /// The held object's ground truth, when a simulator knows it.
    pub truth: Option<ObjectTruth>,
}

impl Backends {
    /// The first half of a tick: advances whatever has dynamics to `now` and reads
    /// localisation, links and feedback into the controller's input.
    pub fn read(
        &mut self,
        system: &crate::system::System,
        now: f64,
        operator: OperatorInput,
        events: Vec<Event>,
        poses: &mut Vec<Option<Stamped>>,
    ) -> (TickInput, Vec<Link>, Vec<Link>, Vec<Option<Link>>) {
        let (n, m) = (system.n(), system.m());
        poses.resize(m, None);
        for s in &mut self.steppers {
            s.advance(now);
        }
        self.poses.poses(now, poses);
        let base_links: Vec<Link> = self.bases.iter().map(|b| b.link(now)).collect();
        let arm_links: Vec<Link> = self.arms.iter().map(|a| a.link(now)).collect();
        let gripper_links: Vec<Option<Link>> = (0..n)
            .map(|i| Some(self.grippers.get(i)?.as_ref()?.link(now)))
            .collect();
        let input = TickInput {
            time: now,
            operator,
            events,
            bases: (0..m)
                .map(|j| BaseFeedback {
                    world_from_body: poses[j],
                    link_ok: base_links[j].up,
                })
                .collect(),
            arms: (0..n)
                .map(|i| ArmFeedback {
                    mount_from_ee: self.arms[i].ee_pose(),
                    link_ok: arm_links[i].up,
                    gripper: self.grippers.get(i).and_then(Option::as_ref).map(|g| {
                        GripperFeedback {
                            state: g.state(now),
                            reports: g.reports(),
                            link_ok: gripper_links[i].as_ref().is_some_and(|l| l.up),
                        }
                    }),
                })
                .collect(),
        };
        (input, base_links, arm_links, gripper_links)
    }

    /// One control tick at `now`: advances whatever has dynamics, reads localisation and
    /// feedback, runs the controller, sends every command, and tells the back ends what was
    /// decided. `poses` is scratch space (one slot per base). The same code path serves the
    /// real-time loop and `coop-teleop bench`.
    pub fn tick(
        &mut self,
        controller: &mut Controller,
        now: f64,
        operator: OperatorInput,
        events: Vec<Event>,
        poses: &mut Vec<Option<Stamped>>,
    ) -> TickRecord {
        let (input, base_links, arm_links, gripper_links) =
            self.read(controller.system(), now, operator, events, poses);
        let mount_from_ee = input.arms.iter().map(|a| a.mount_from_ee).collect();
        let output = controller.step(&input);
        for (b, v) in self.bases.iter_mut().zip(&output.base_commands) {
            b.set_velocity(now, *v);
        }
        for (a, t) in self.arms.iter_mut().zip(&output.arm_targets) {
            if let Some(t) = t {
                a.set_target(now, t);
            }
        }
        for (g, status) in self.grippers.iter_mut().zip(&output.grippers) {
            if let (Some(g), Some(close)) = (g, status.and_then(|s| s.commanded)) {
                g.command(now, close);
            }
        }
        let grasp = output.object.as_ref().filter(|o| o.held).map(|o| o.grasp);
        let mut truth = None;
        for s in &mut self.steppers {
            s.after_tick(grasp);
            truth = truth.or_else(|| s.object_truth());
        }
        TickRecord {
            output,
            mount_from_ee,
            base_links,
            arm_links,
            gripper_links,
            truth,
        }
    }
}
