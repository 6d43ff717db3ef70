//! `hello`, the first message on every connection, and the modes list (`GET /api/modes`,
//! `coop-teleop modes --json`): the system, its modes, and the rules the console follows, so a
//! client never copies them — what each group moves and takes as targets, the watchdog and the
//! command rate, the unit of each limit, the strain guard's thresholds.

use super::state::Pose;
use super::{PROTOCOL_VERSION, RoleName};
use crate::config::{BackendPlan, FollowerLaw, LocalisationPlan, Plan, SpeedConfig};
use crate::control::limits::LimitKind;
use crate::modes::{self, Group, GroupCount, GroupTraits, ModeError, describe, iter_modes};
use crate::system::{BaseKind, Mount, Part, Reach, System};
use schemars::JsonSchema;
use serde::Serialize;

/// Most modes the modes list spells out (beyond, only the counts).
pub const MAX_LISTED_MODES: u128 = 4096;

/// What `hello` says about the console, built once per console.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ConsoleInfo {
    /// The system.
    pub system: SystemInfo,
    /// Its modes (counts; the list too for systems of at most [`MAX_LISTED_MODES`]).
    pub modes: Option<ModesJson>,
    /// All six groups, with their rules (`count` 0: absent in this system).
    pub groups: Vec<GroupInfo>,
    /// The controller's settings a client needs.
    pub control: ControlInfo,
    /// The server's.
    pub server: ServerInfo,
    /// The recording served, when this console is a replay (`coop-teleop replay FILE`).
    pub replay: Option<ReplayInfo>,
}

/// What a replay serves: the recording (`hello.replay`). Everyone is an observer; nothing
/// moves; each connection has its own playback cursor (`play`, `pause`, `seek`, `speed`).
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ReplayInfo {
    /// The recording's file name.
    pub file: String,
    /// Controller time of its first state, seconds.
    pub start: f64,
    /// Controller time of its last state, seconds.
    pub end: f64,
    /// `end - start`, seconds.
    pub duration: f64,
    /// States recorded (one per control tick).
    pub ticks: u64,
    /// Events recorded (`GET /api/events` lists them).
    pub events: usize,
    /// The file ended before its summary (the recorder was killed): it is replayed up to its
    /// last whole chunk.
    pub truncated: bool,
    /// Slowest playback speed a `speed` message may ask.
    pub min_speed: f64,
    /// Fastest.
    pub max_speed: f64,
    /// The config the session ran (TOML text, as recorded).
    pub config: String,
}

/// `hello`: [`ConsoleInfo`] and this connection's role.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Hello<'a> {
    /// Protocol version.
    pub protocol: u32,
    /// The role granted.
    pub role: RoleName,
    /// This connection's session id.
    pub session: u64,
    /// The system.
    pub system: &'a SystemInfo,
    /// Its modes.
    pub modes: &'a Option<ModesJson>,
    /// The six groups and their rules.
    pub groups: &'a [GroupInfo],
    /// Controller settings.
    pub control: &'a ControlInfo,
    /// Server settings.
    pub server: &'a ServerInfo,
    /// Present only in a replay: the recording served.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<&'a ReplayInfo>,
}

impl ConsoleInfo {
    /// What `hello` says about the console `plan` describes.
    pub fn new(plan: &Plan) -> ConsoleInfo {
        let system = &plan.system;
        let (n, m) = (system.n(), system.m());
        let c = &plan.control;
        ConsoleInfo {
            system: SystemInfo::of(system, &plan.backends),
            modes: modes_json(system, true).ok(),
            groups: Group::ALL
                .iter()
                .map(|g| GroupInfo {
                    group: g.number(),
                    name: g.name(),
                    count: g.count(n as u32, m as u32),
                    traits: g.traits(n, m),
                })
                .collect(),
            control: ControlInfo {
                rate_hz: c.rate_hz,
                watchdog_s: c.watchdog_s,
                localisation_timeout_s: c.localisation_timeout_s,
                speeds: c.speeds.clone(),
                follower: c.follower.law,
                strain: StrainInfo {
                    warn_m: c.strain.warn_m,
                    freeze_m: c.strain.freeze_m,
                },
                limits: LimitKind::ALL
                    .iter()
                    .map(|k| LimitInfo {
                        kind: *k,
                        unit: k.unit(),
                    })
                    .collect(),
            },
            server: ServerInfo {
                broadcast_hz: plan.server.broadcast_hz,
                command_rate_hz: plan.server.command_rate_hz,
                max_message_bytes: plan.server.max_message_bytes,
                max_messages_per_s: plan.server.max_messages_per_s,
                observer_estop: plan.server.observer_estop,
            },
            replay: None,
        }
    }

    /// The `hello` of a connection granted `role`.
    pub fn hello(&self, role: RoleName, session: u64) -> Hello<'_> {
        Hello {
            protocol: PROTOCOL_VERSION,
            role,
            session,
            system: &self.system,
            modes: &self.modes,
            groups: &self.groups,
            control: &self.control,
            server: &self.server,
            replay: self.replay.as_ref(),
        }
    }
}

/// One group: its count and its rules.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct GroupInfo {
    /// The paper's number.
    pub group: u8,
    /// The paper's name.
    pub name: &'static str,
    /// Modes of this group in the system (Equation (1)'s term); 0: absent.
    pub count: u128,
    /// What the group does.
    #[serde(flatten)]
    pub traits: GroupTraits,
}

/// The controller's settings a client needs.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ControlInfo {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// A command older than this counts as zero, seconds: send faster (`server.command_rate_hz`).
    pub watchdog_s: f64,
    /// A base pose older than this freezes cooperative motion, seconds.
    pub localisation_timeout_s: f64,
    /// Speeds at full stick.
    pub speeds: SpeedConfig,
    /// The follower law of groups 5 and 6.
    pub follower: FollowerLaw,
    /// The measured strain guard's thresholds.
    pub strain: StrainInfo,
    /// Every limit kind a state's `safety.limits` may name, with the unit of its margin.
    pub limits: Vec<LimitInfo>,
}

/// The strain guard's thresholds, metres.
#[derive(Clone, Copy, Debug, Serialize, JsonSchema)]
pub struct StrainInfo {
    /// Above this the state warns (`strain_level` "warn").
    pub warn_m: f64,
    /// Above this cooperative motion freezes (`strain_level` "freeze").
    pub freeze_m: f64,
}

/// A limit kind and the unit of its margin.
#[derive(Clone, Copy, Debug, Serialize, JsonSchema)]
pub struct LimitInfo {
    /// The kind.
    pub kind: LimitKind,
    /// "m", "m/s", "rad/s" or "fraction".
    pub unit: &'static str,
}

/// The server's settings a client needs.
#[derive(Clone, Copy, Debug, Serialize, JsonSchema)]
pub struct ServerInfo {
    /// State messages per second.
    pub broadcast_hz: f64,
    /// How often the operator's client should send its command, Hz.
    pub command_rate_hz: f64,
    /// Largest accepted message, bytes.
    pub max_message_bytes: usize,
    /// Most messages per second before `rate_limited` (stops are never limited).
    pub max_messages_per_s: u32,
    /// Observers may latch the e-stop (never reset it): `[server] observer_estop`.
    pub observer_estop: bool,
}

/// The system, for the 3D view.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct SystemInfo {
    /// Display name.
    pub name: String,
    /// Units in config order.
    pub units: Vec<UnitInfo>,
    /// Every part id: arms in order, then bases in order.
    pub parts: Vec<String>,
}

/// One unit.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct UnitInfo {
    /// Its id.
    pub id: String,
    /// Its description.
    pub label: String,
    /// Its base.
    pub base: Option<BaseInfo>,
    /// Its arm.
    pub arm: Option<ArmInfo>,
}

/// A base.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct BaseInfo {
    /// Part id.
    pub id: String,
    /// What it can do.
    pub kind: BaseKind,
    /// Length, width, height, metres.
    pub size: [f64; 3],
    /// Largest forward, lateral (m/s) and yaw (rad/s) speeds.
    pub max_velocity: [f64; 3],
    /// What localises it.
    pub localised_by: LocalisedBy,
}

/// What localises a base.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LocalisedBy {
    /// The simulator's motion-capture model.
    Simulator,
    /// OptiTrack Motive over NatNet.
    Natnet,
    /// A world-frame pose topic through rosbridge.
    PoseTopic,
    /// Its odometry through rosbridge, anchored at its start pose: relative, drifting;
    /// `anchor_odometry` re-anchors it.
    Odometry,
}

impl LocalisedBy {
    /// What localises base `j` under `backends`.
    fn of(backends: &BackendPlan, j: usize) -> LocalisedBy {
        match &backends.localisation {
            LocalisationPlan::Simulator => LocalisedBy::Simulator,
            LocalisationPlan::NatNet(_) => LocalisedBy::Natnet,
            LocalisationPlan::Ros(robots) => {
                let odometry = robots
                    .get(j)
                    .and_then(|&r| backends.robots.get(r))
                    .is_some_and(|r| r.odometry_anchor.is_some());
                if odometry {
                    LocalisedBy::Odometry
                } else {
                    LocalisedBy::PoseTopic
                }
            }
        }
    }
}

/// An arm.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ArmInfo {
    /// Part id.
    pub id: String,
    /// Model.
    pub label: String,
    /// Joints drawn.
    pub dof: u32,
    /// Where it is mounted.
    pub mount: MountInfo,
    /// Its reach, mount frame.
    pub reach: Reach,
    /// Largest EE speed, m/s.
    pub max_speed: f64,
    /// It has a gripper (the `gripper` message opens and closes it).
    pub gripper: bool,
}

/// Where an arm is mounted: `{"base_from_mount": pose}` or `{"world_from_mount": pose}`.
#[derive(Clone, Debug, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MountInfo {
    /// On its unit's base.
    BaseFromMount(Pose),
    /// Fixed in the world.
    WorldFromMount(Pose),
}

impl SystemInfo {
    /// True when some base is localised by odometry.
    pub fn odometry(&self) -> bool {
        self.units
            .iter()
            .filter_map(|u| u.base.as_ref())
            .any(|b| b.localised_by == LocalisedBy::Odometry)
    }

    /// The description of `system`, localised as `backends` say.
    pub fn of(system: &System, backends: &BackendPlan) -> SystemInfo {
        let units = system
            .units
            .iter()
            .map(|u| UnitInfo {
                id: u.id.clone(),
                label: u.label.clone(),
                base: u.base.map(|j| {
                    let b = &system.bases[j];
                    BaseInfo {
                        id: b.id.clone(),
                        kind: b.kind,
                        size: b.size,
                        max_velocity: b.max_velocity.to_array(),
                        localised_by: LocalisedBy::of(backends, j),
                    }
                }),
                arm: u.arm.map(|i| {
                    let a = &system.arms[i];
                    ArmInfo {
                        id: a.id.clone(),
                        label: a.label.clone(),
                        dof: a.dof,
                        mount: match &a.mount {
                            Mount::OnBase {
                                base_from_mount, ..
                            } => MountInfo::BaseFromMount(Pose::of(base_from_mount)),
                            Mount::Fixed { world_from_mount } => {
                                MountInfo::WorldFromMount(Pose::of(world_from_mount))
                            }
                        },
                        reach: a.reach,
                        max_speed: a.max_speed,
                        gripper: a.gripper,
                    }
                }),
            })
            .collect();
        let parts = (0..system.n())
            .map(|i| system.part_id(Part::Arm(i)).to_string())
            .chain((0..system.m()).map(|j| system.part_id(Part::Base(j)).to_string()))
            .collect();
        SystemInfo {
            name: system.name.clone(),
            units,
            parts,
        }
    }
}

/// The modes list: counts per group and in total (exact integers, keys in this order), and
/// every mode when asked and the system is small.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ModesJson {
    /// `n`.
    pub arms: u32,
    /// `m`.
    pub bases: u32,
    /// Equation (1).
    pub total: u128,
    /// Each existing group.
    pub groups: Vec<GroupCount>,
    /// Every mode, in the fixed order, for small systems when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modes: Option<Vec<ModeEntry>>,
}

/// One mode in a list.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ModeEntry {
    /// Group number.
    pub group: u8,
    /// Group name.
    pub name: &'static str,
    /// Target part ids.
    pub targets: Vec<String>,
}

/// The modes list of a system, with every mode when `list` is asked and it has at most
/// [`MAX_LISTED_MODES`].
pub fn modes_json(system: &System, list: bool) -> Result<ModesJson, ModeError> {
    let counts = modes::counts(system.n() as u64, system.m() as u64)?;
    let small = counts.total <= MAX_LISTED_MODES;
    Ok(ModesJson {
        arms: counts.arms,
        bases: counts.bases,
        total: counts.total,
        groups: counts.groups,
        modes: (list && small).then(|| mode_list(system)),
    })
}

/// Every mode of a (small) system: group, name and targets, in the fixed order.
pub fn mode_list(system: &System) -> Vec<ModeEntry> {
    iter_modes(system.n(), system.m())
        .map(|mode| {
            let d = describe(system, &mode);
            ModeEntry {
                group: d.group,
                name: d.name,
                targets: d.targets,
            }
        })
        .collect()
}
