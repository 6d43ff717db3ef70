//! What the control loop publishes every tick, and the `state` message built from it.
//!
//! The loop only copies data into a [`Snapshot`] (cheap, no serialisation on the loop's path);
//! the broadcaster turns the latest snapshot into JSON at the broadcast rate. All poses in the
//! message are world-frame, metres, quaternions `[x, y, z, w]`.

use super::desk::OperatorInfo;
use crate::backend::{Link, Odometry};
use crate::control::limits::LimitKind;
use crate::control::{Freeze, StrainLevel, TickOutput};
use crate::geometry::{AxesFrame, Iso, position_of, quaternion_xyzw};
use crate::modes::{bits, describe};
use crate::sim::ObjectTruth;
use crate::system::{Mount, Part, System};
use serde::Serialize;

/// Control-loop timing.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LoopStats {
    /// Configured rate, Hz.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that started more than one period late (then skipped, never bunched).
    pub overruns: u64,
    /// Longest tick computation so far, milliseconds.
    pub max_tick_ms: f64,
    /// Last tick's computation, milliseconds.
    pub last_tick_ms: f64,
}

/// Whether anything is commanded to move, and since which tick.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MotionInfo {
    /// Some base command is non-zero or some target moved on the operator's command.
    pub active: bool,
    /// Tick at which `active` last changed.
    pub changed_tick: u64,
}

/// Everything one tick produced, for the stream.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// The controller's output.
    pub output: TickOutput,
    /// Per base: last known pose (the current one when fresh), for display.
    pub world_from_base: Vec<Option<Iso>>,
    /// Per arm: measured EE in the mount frame.
    pub mount_from_ee: Vec<Option<Iso>>,
    /// Per base: robot link.
    pub base_links: Vec<Link>,
    /// Per arm: robot link.
    pub arm_links: Vec<Link>,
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
}

#[derive(Serialize)]
struct PoseJson {
    p: [f64; 3],
    q: [f64; 4],
}

fn pose(p: &Iso) -> PoseJson {
    PoseJson {
        p: position_of(p),
        q: quaternion_xyzw(p),
    }
}

#[derive(Serialize)]
struct StateJson<'a> {
    #[serde(rename = "type")]
    ty: &'static str,
    seq: u64,
    time: f64,
    tick: u64,
    mode: ModeJson,
    robots: Vec<RobotJson<'a>>,
    object: Option<ObjectJson>,
    safety: SafetyJson,
    operator: &'a OperatorInfo,
    clients: ClientsJson,
    motion: &'a MotionInfo,
    localisation: &'a Link,
    options: OptionsJson,
    #[serde(rename = "loop")]
    stats: &'a LoopStats,
}

#[derive(Serialize)]
struct ModeJson {
    group: u8,
    name: &'static str,
    targets: Vec<String>,
    count: u128,
    index: u128,
    group_index: u128,
    group_count: u128,
    leader: Option<String>,
    grasp: Vec<String>,
}

#[derive(Serialize)]
struct RobotJson<'a> {
    id: &'a str,
    base: Option<BaseJson<'a>>,
    arm: Option<ArmJson<'a>>,
}

#[derive(Serialize)]
struct BaseJson<'a> {
    pose: Option<PoseJson>,
    tracked: bool,
    /// Commanded body velocity [forward, lateral, yaw rate].
    cmd: [f64; 3],
    /// Reported body velocity (odometry), if any.
    velocity: Option<[f64; 3]>,
    /// Estimated body velocity [forward, lateral, yaw rate] (pose filter), while localised.
    velocity_estimate: Option<[f64; 3]>,
    formation_target: Option<PoseJson>,
    /// A follower's formation error now: position (m) and heading (rad).
    formation_error: Option<FormationErrorJson>,
    link: &'a Link,
}

#[derive(Serialize)]
struct FormationErrorJson {
    position: f64,
    heading: f64,
}

#[derive(Serialize)]
struct ArmJson<'a> {
    ee: Option<PoseJson>,
    target: Option<PoseJson>,
    /// Distance of the target to the reach boundary, metres (negative: outside).
    reach_margin: Option<f64>,
    /// In cooperative modes: the smallest margin the target would keep if every base braked
    /// now, less the prediction's uncertainty, metres.
    stop_margin: Option<f64>,
    link: &'a Link,
}

#[derive(Serialize)]
struct ObjectJson {
    held: bool,
    center: [f64; 3],
    q: [f64; 4],
    diameter: f64,
    grasp_strain: f64,
    /// Where the strain comes from: "simulator" (ground truth) or "measured" (EE feedback).
    strain_source: &'static str,
    /// The strain measured from EE feedback (what the guard acts on), metres.
    strain_measured: f64,
    /// The simulator's ground-truth strain, metres, when the grasp is simulated.
    strain_simulated: Option<f64>,
    /// The guard's verdict on the measured strain: "ok", "warn" or "freeze".
    strain_level: &'static str,
    grasp: Vec<String>,
}

#[derive(Serialize)]
struct SafetyJson {
    deadman: bool,
    estop: bool,
    watchdog: bool,
    tracking_ok: bool,
    rearm: bool,
    active: bool,
    recentre: bool,
    limits: Vec<LimitJson>,
    freeze: Vec<FreezeJson>,
    step_scale: f64,
}

#[derive(Serialize)]
struct LimitJson {
    part: String,
    kind: LimitKind,
    margin: f64,
    unit: &'static str,
}

#[derive(Serialize)]
struct FreezeJson {
    code: &'static str,
    parts: Vec<String>,
    message: String,
}

#[derive(Serialize)]
struct ClientsJson {
    observers: usize,
    operator: bool,
}

#[derive(Serialize)]
struct OptionsJson {
    translation_axes: AxesFrame,
    rotation_axes: AxesFrame,
}

fn freeze_json(system: &System, f: &Freeze) -> FreezeJson {
    match *f {
        Freeze::StaleLocalisation(b) => FreezeJson {
            code: "stale_localisation",
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "no fresh pose of {}: cooperative motion is frozen",
                system.bases[b].id
            ),
        },
        Freeze::LinkDown(p) => FreezeJson {
            code: "link_down",
            parts: vec![system.part_id(p).to_string()],
            message: format!(
                "{} is not connected: cooperative motion is frozen",
                system.part_id(p)
            ),
        },
        Freeze::NoFeedback(a) => FreezeJson {
            code: "no_feedback",
            parts: vec![system.arms[a].id.clone()],
            message: format!(
                "{} has reported no end-effector pose yet",
                system.arms[a].id
            ),
        },
        Freeze::Settling(b) => FreezeJson {
            code: "localisation_settling",
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "the pose filter of {} is settling: the object is established in a moment",
                system.bases[b].id
            ),
        },
        Freeze::Coasting(b) => FreezeJson {
            code: "coasting",
            parts: vec![system.bases[b].id.clone()],
            message: format!(
                "{} is still moving from the last mode: this mode starts once it has stopped",
                system.bases[b].id
            ),
        },
        Freeze::Strain(a, b, strain) => FreezeJson {
            code: "strain",
            parts: vec![system.arms[a].id.clone(), system.arms[b].id.clone()],
            message: format!(
                "the grasp is strained: the distance between {} and {} changed by {:.1} mm \
                 (measured): cooperative motion is frozen until it is back below the warning level",
                system.arms[a].id,
                system.arms[b].id,
                strain * 1e3
            ),
        },
        Freeze::DegenerateGrasp(a, b) => FreezeJson {
            code: "degenerate_grasp",
            parts: vec![system.arms[a].id.clone(), system.arms[b].id.clone()],
            message: "the grasping end effectors are closer than 1 mm: no object can be defined"
                .into(),
        },
    }
}

impl Snapshot {
    /// The `state` message, with broadcast sequence number `seq` and `observers` connected.
    pub fn state_json(&self, system: &System, seq: u64, observers: usize) -> String {
        let out = &self.output;
        let info = describe(system, &out.mode);
        let arms_of = |mask: u64| {
            bits(mask)
                .map(|a| system.arms[a].id.clone())
                .collect::<Vec<_>>()
        };
        let mode = ModeJson {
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
            grasp: arms_of(out.object.as_ref().map_or(0, |o| o.grasp)),
        };
        let robots = system
            .units
            .iter()
            .map(|u| RobotJson {
                id: &u.id,
                base: u.base.map(|j| BaseJson {
                    pose: self.world_from_base[j].as_ref().map(pose),
                    tracked: out.world_from_base[j].is_some(),
                    cmd: out.base_commands[j].to_array(),
                    velocity: self.odometry[j].map(|o| o.velocity.to_array()),
                    velocity_estimate: out.base_velocities[j].map(|v| v.to_array()),
                    formation_error: out.formation_errors[j].map(|e| FormationErrorJson {
                        position: e.position,
                        heading: e.heading,
                    }),
                    formation_target: out.formation_targets[j].map(|p| {
                        let z = self.world_from_base[j].map_or(0.0, |w| w.translation.z);
                        pose(&p.to_pose(z))
                    }),
                    link: &self.base_links[j],
                }),
                arm: u.arm.map(|i| {
                    let wm = system.arms[i].world_from_mount(|b| self.world_from_base[b]);
                    let target = out.arm_targets[i];
                    ArmJson {
                        ee: wm.zip(self.mount_from_ee[i]).map(|(m, e)| pose(&(m * e))),
                        target: wm.zip(target).map(|(m, t)| pose(&(m * t))),
                        reach_margin: target
                            .map(|t| system.arms[i].reach.margin(&t.translation.vector)),
                        stop_margin: out.stop_margins[i],
                        link: &self.arm_links[i],
                    }
                }),
            })
            .collect();
        let object = out.object.as_ref().map(|o| {
            let truth = self.truth.as_ref().filter(|t| o.held && t.grasp == o.grasp);
            ObjectJson {
                held: o.held,
                center: position_of(&o.world_from_object),
                q: quaternion_xyzw(&o.world_from_object),
                diameter: o.diameter,
                grasp_strain: truth.map_or(o.strain, |t| t.strain),
                strain_source: if truth.is_some() {
                    "simulator"
                } else {
                    "measured"
                },
                strain_measured: o.strain,
                strain_simulated: truth.map(|t| t.strain),
                strain_level: match o.strain_level {
                    StrainLevel::Ok => "ok",
                    StrainLevel::Warn => "warn",
                    StrainLevel::Freeze => "freeze",
                },
                grasp: arms_of(o.grasp),
            }
        });
        let safety = SafetyJson {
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
                .map(|l| LimitJson {
                    part: system.part_id(l.part).to_string(),
                    kind: l.kind,
                    margin: l.margin,
                    unit: l.kind.unit(),
                })
                .collect(),
            freeze: out.freeze.iter().map(|f| freeze_json(system, f)).collect(),
            step_scale: out.step_scale,
        };
        let state = StateJson {
            ty: "state",
            seq,
            time: out.time,
            tick: out.tick,
            mode,
            robots,
            object,
            safety,
            operator: &self.operator,
            clients: ClientsJson {
                observers,
                operator: self.operator.connected,
            },
            motion: &self.motion,
            localisation: &self.localisation,
            options: OptionsJson {
                translation_axes: self.object_axes.0,
                rotation_axes: self.object_axes.1,
            },
            stats: &self.stats,
        };
        serde_json::to_string(&state)
            .unwrap_or_else(|e| crate::protocol::error_json("internal", &e.to_string()))
    }
}

/// The `system` description sent in `hello`: units with their geometry, for the 3D view.
pub fn system_json(system: &System) -> serde_json::Value {
    let units: Vec<serde_json::Value> = system
        .units
        .iter()
        .map(|u| {
            let base = u.base.map(|j| {
                let b = &system.bases[j];
                serde_json::json!({
                    "id": b.id, "kind": b.kind, "size": b.size,
                    "max_velocity": b.max_velocity.to_array(),
                })
            });
            let arm = u.arm.map(|i| {
                let a = &system.arms[i];
                let mount = match &a.mount {
                    Mount::OnBase {
                        base_from_mount, ..
                    } => serde_json::json!({"base_from_mount": pose(base_from_mount)}),
                    Mount::Fixed { world_from_mount } => {
                        serde_json::json!({"world_from_mount": pose(world_from_mount)})
                    }
                };
                serde_json::json!({
                    "id": a.id, "label": a.label, "dof": a.dof, "mount": mount,
                    "reach": a.reach, "max_speed": a.max_speed,
                })
            });
            serde_json::json!({"id": u.id, "label": u.label, "base": base, "arm": arm})
        })
        .collect();
    let parts: Vec<String> = (0..system.n())
        .map(|i| system.part_id(Part::Arm(i)).to_string())
        .chain((0..system.m()).map(|j| system.part_id(Part::Base(j)).to_string()))
        .collect();
    serde_json::json!({"name": system.name, "units": units, "parts": parts})
}
