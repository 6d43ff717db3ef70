//! What the control loop publishes every tick ([`Snapshot`]), and the `state` message built from
//! it ([`Snapshot::state`]).
//!
//! The loop only copies data into a [`Snapshot`] (cheap, no serialisation on the loop's path);
//! the broadcaster turns the latest snapshot into JSON at the broadcast rate. All poses in the
//! message are world-frame, metres, quaternions `[x, y, z, w]`.

use crate::backend::{Link, ObjectTruth, Odometry};
use crate::control::{Freeze, TickOutput};
use crate::geometry::{AxesFrame, Iso, position_of, quaternion_xyzw};
use crate::modes::describe;
use crate::protocol::state::{
    ArmState, BaseState, Clients, EstopBy, FormationError, FreezeCode, FreezeState, GripperCommand,
    GripperView, LimitState, ModeState, ObjectAxes, ObjectState, Pose, RecordState, Robot, Safety,
    State, StrainSource,
};
pub(crate) use crate::protocol::state::{LoopStats, MotionInfo, OperatorInfo};
use crate::sets::ArmSet;
use crate::system::System;
use std::sync::Arc;

/// Re-anchorings of odometry-localised bases so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Anchored {
    /// How many there were.
    pub count: u64,
    /// The bases the latest one re-anchored.
    pub bases: Vec<usize>,
}

/// Everything one tick produced, for the stream.
#[derive(Clone, Debug)]
pub(crate) struct Snapshot {
    /// The controller's output.
    pub output: TickOutput,
    /// Per base: the last known pose (this tick's when fresh, else the latest before), for
    /// display. Not [`TickOutput::world_from_base`], which is `None` when this tick had none.
    pub last_world_from_base: Vec<Option<Iso>>,
    /// Per arm: measured EE in the mount frame.
    pub mount_from_ee: Vec<Option<Iso>>,
    /// Per base: robot link.
    pub base_links: Vec<Link>,
    /// Per arm: robot link.
    pub arm_links: Vec<Link>,
    /// Per arm: its gripper's link, if it has a gripper.
    pub gripper_links: Vec<Option<Link>>,
    /// Per base: odometry, if the back end reports it.
    pub odometry: Vec<Option<Odometry>>,
    /// The localisation source's link.
    pub localisation: Link,
    /// Simulator's ground truth of the object, when simulated.
    pub truth: Option<ObjectTruth>,
    /// The operator.
    pub operator: OperatorInfo,
    /// Motion summary.
    pub motion: MotionInfo,
    /// Loop timing.
    pub stats: LoopStats,
    /// Group-4 object motion axes.
    pub object_axes: (AxesFrame, AxesFrame),
    /// E-stop requests latched so far (see [`Desk::request_stop`](super::desk::Desk::request_stop)).
    pub stops_applied: u64,
    /// Who latched the e-stop, while it is latched.
    pub estop_by: Option<EstopBy>,
    /// The latest re-anchoring of odometry (a count, so that a snapshot the journal misses
    /// does not lose it).
    pub anchored: Arc<Anchored>,
}

/// A freeze as the state (and the event log) tells it.
pub(crate) fn freeze_state(system: &System, f: &Freeze) -> FreezeState {
    match *f {
        Freeze::StaleLocalisation(b) => FreezeState {
            code: FreezeCode::StaleLocalisation,
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "no fresh pose of {}: cooperative motion is frozen",
                system.bases[b].id
            ),
        },
        Freeze::LinkDown(p) => FreezeState {
            code: FreezeCode::LinkDown,
            parts: vec![system.part_id(p).to_string()],
            message: format!(
                "{} is not connected: cooperative motion is frozen",
                system.part_id(p)
            ),
        },
        Freeze::NoFeedback(a) => FreezeState {
            code: FreezeCode::NoFeedback,
            parts: vec![system.arms[a].id.clone()],
            message: format!(
                "{} has reported no end-effector pose yet",
                system.arms[a].id
            ),
        },
        Freeze::Settling(b) => FreezeState {
            code: FreezeCode::LocalisationSettling,
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "the pose filter of {} is settling: the object is established in a moment",
                system.bases[b].id
            ),
        },
        Freeze::Coasting(b) => FreezeState {
            code: FreezeCode::Coasting,
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "{} is still moving from the last mode: this mode starts once it has stopped",
                system.bases[b].id
            ),
        },
        Freeze::Strain(a, b, strain) => FreezeState {
            code: FreezeCode::Strain,
            parts: vec![system.arms[a].id.clone(), system.arms[b].id.clone()],
            message: format!(
                "the grasp is strained: the distance between {} and {} changed by {:.1} mm \
                 (measured): cooperative motion is frozen until it is back below the warning level",
                system.arms[a].id,
                system.arms[b].id,
                strain * 1e3
            ),
        },
        Freeze::Gripper(a, state) => FreezeState {
            code: FreezeCode::Gripper,
            parts: vec![system.arms[a].id.clone()],
            message: format!(
                "the gripper of {} is {}, not closed on the object: cooperative motion is frozen",
                system.arms[a].id,
                state.word()
            ),
        },
        Freeze::DegenerateGrasp(a, b) => FreezeState {
            code: FreezeCode::DegenerateGrasp,
            parts: vec![system.arms[a].id.clone(), system.arms[b].id.clone()],
            message: "the grasping end effectors are closer than 1 mm: no object can be defined"
                .into(),
        },
    }
}

impl Snapshot {
    /// The `state` message, with broadcast sequence number `seq` and `observers` connected.
    pub(crate) fn state<'a>(
        &'a self,
        system: &'a System,
        seq: u64,
        observers: usize,
        record: RecordState,
    ) -> State<'a> {
        let out = &self.output;
        let info = describe(system, &out.mode);
        let arms_of = |arms: ArmSet| {
            arms.iter()
                .map(|a| system.arms[a].id.clone())
                .collect::<Vec<_>>()
        };
        let mode = ModeState {
            group: info.group,
            name: info.name,
            targets: info.targets,
            count: info.count,
            index: info.index,
            group_index: info.group_index,
            group_count: info.group_count,
            leader: out
                .mode
                .group
                .cooperative()
                .then(|| out.mode.leader())
                .flatten()
                .map(|b| system.bases[b].id.clone()),
            grasp: arms_of(out.object.as_ref().map_or(ArmSet::EMPTY, |o| o.grasp)),
        };
        let robots = system
            .units
            .iter()
            .map(|u| Robot {
                id: &u.id,
                base: u.base.map(|j| BaseState {
                    pose: self.last_world_from_base[j].as_ref().map(Pose::of),
                    tracked: out.world_from_base[j].is_some(),
                    cmd: out.base_commands[j].to_array(),
                    velocity: self.odometry[j].map(|o| o.velocity.to_array()),
                    velocity_estimate: out.base_velocities[j].map(|v| v.to_array()),
                    formation_error: out.formation_errors[j].map(|e| FormationError {
                        position: e.position,
                        heading: e.heading,
                    }),
                    formation_target: out.formation_targets[j].map(|p| {
                        let z = self.last_world_from_base[j].map_or(0.0, |w| w.translation.z);
                        Pose::of(&p.to_pose(z))
                    }),
                    link: &self.base_links[j],
                }),
                arm: u.arm.map(|i| {
                    let wm = system.arms[i].world_from_mount(|b| self.last_world_from_base[b]);
                    let target = out.arm_targets[i];
                    ArmState {
                        ee: wm
                            .zip(self.mount_from_ee[i])
                            .map(|(m, e)| Pose::of(&(m * e))),
                        target: wm.zip(target).map(|(m, t)| Pose::of(&(m * t))),
                        reach_margin: target
                            .map(|t| system.arms[i].reach.margin(&t.translation.vector)),
                        stop_margin: out.stop_margins[i],
                        link: &self.arm_links[i],
                        gripper: out.grippers.get(i).copied().flatten().map(|g| GripperView {
                            commanded: g.commanded.map(|c| {
                                if c {
                                    GripperCommand::Close
                                } else {
                                    GripperCommand::Open
                                }
                            }),
                            state: g.shown_state(),
                            reported: g.feedback.reports,
                            holds: g.holds(),
                            link: self.gripper_links.get(i).and_then(Option::as_ref),
                        }),
                    }
                }),
            })
            .collect();
        let object = out.object.as_ref().map(|o| {
            let truth = self.truth.as_ref().filter(|t| o.held && t.grasp == o.grasp);
            ObjectState {
                held: o.held,
                center: position_of(&o.world_from_object),
                q: quaternion_xyzw(&o.world_from_object),
                diameter: o.diameter,
                grasp_strain: truth.map_or(o.strain, |t| t.strain),
                strain_source: if truth.is_some() {
                    StrainSource::Simulator
                } else {
                    StrainSource::Measured
                },
                strain_measured: o.strain,
                strain_simulated: truth.map(|t| t.strain),
                held_simulated: truth.map(|t| t.held),
                strain_level: o.strain_level,
                grasp: arms_of(o.grasp),
            }
        });
        let safety = Safety {
            deadman: out.safety.deadman,
            estop: out.safety.estop,
            watchdog: out.safety.watchdog,
            tracking_ok: out.tracking_ok,
            rearm: out.safety.rearm,
            active: out.safety.active,
            recentre: out.recentre,
            limits: out
                .limits
                .iter()
                .map(|l| LimitState {
                    part: system.part_id(l.part).to_string(),
                    kind: l.kind,
                    margin: l.margin,
                    unit: l.kind.unit(),
                })
                .collect(),
            freeze: out.freeze.iter().map(|f| freeze_state(system, f)).collect(),
            step_scale: out.step_scale,
            estop_by: self.estop_by.filter(|_| out.safety.estop),
        };
        State {
            seq,
            time: out.time,
            tick: out.tick,
            mode,
            robots,
            object,
            safety,
            operator: &self.operator,
            clients: Clients {
                observers,
                operator: self.operator.connected,
            },
            motion: &self.motion,
            localisation: &self.localisation,
            options: ObjectAxes {
                translation_axes: self.object_axes.0,
                rotation_axes: self.object_axes.1,
            },
            stats: &self.stats,
            record,
        }
    }
}
