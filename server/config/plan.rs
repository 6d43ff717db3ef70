//! The [`Plan`]: what a valid config asks for, built once — the system model, the control
//! settings, the server's, and the back ends to start with their settings.
//!
//! Built only from a config [`super::validate`] found no problem with, so nothing here can fail:
//! every value is checked, every default applied, every cross-reference resolved (which back end
//! drives each base and arm, which localises them). The adapters take their piece of the plan and
//! never read the file format; `check-config` and `serve` build the same plan with the same code.

use super::Issues;
use super::file::{
    Config, ControlConfig, FoxgloveConfig, GamepadConfig, RecordConfig, ServerConfig,
};
use super::localisation::{
    FilterConfig, LocalisationSource, NatNetConfig, SimMocapConfig, Transport, UpAxis,
};
use super::unit::{
    ArmConfig, BaseConfig, GripperConfig, GripperMsgType, GripperStateType, LocaliseFrom,
    PoseConfig, ReachConfig, RosbridgeConfig, SimBaseConfig,
};
use super::validate::RobotParts;
use crate::control::dynamics::BaseDynamics;
use crate::geometry::{BaseVelocity, Iso};
use crate::system::{Arm, Base, BaseKind, Mount, Reach, System, Unit};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::fmt;
use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Everything a valid config asks for.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The system model.
    pub system: System,
    /// The controller's settings (`[control]`).
    pub control: ControlConfig,
    /// The pose filter's settings (`[localisation.filter]`).
    pub filter: FilterConfig,
    /// The web server's settings (`[server]`).
    pub server: ServerConfig,
    /// The server machine's gamepad (`[gamepad]`).
    pub gamepad: GamepadConfig,
    /// Recording (`[record]`).
    pub record: RecordConfig,
    /// The live Foxglove feed (`[foxglove]`).
    pub foxglove: FoxgloveConfig,
    /// Which back ends to start, with their settings.
    pub backends: BackendPlan,
}

/// The back ends of a plan.
#[derive(Clone, Debug)]
pub struct BackendPlan {
    /// The embedded simulator, when a unit is simulated or the simulator localises.
    pub simulator: Option<SimPlan>,
    /// One rosbridge robot per unit with a `[unit.rosbridge]` section, in unit order.
    pub robots: Vec<RobotPlan>,
    /// Per base (system order): what drives it.
    pub bases: Vec<Drive>,
    /// Per arm (system order): what drives it.
    pub arms: Vec<Drive>,
    /// What localises the bases.
    pub localisation: LocalisationPlan,
}

/// What drives a base or an arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drive {
    /// The embedded simulator.
    Simulator,
    /// A rosbridge robot (index into [`BackendPlan::robots`]).
    Robot(usize),
}

/// What localises the bases.
#[derive(Clone, Debug, PartialEq)]
pub enum LocalisationPlan {
    /// The simulator's motion-capture model (settings in [`SimPlan::mocap`]).
    Simulator,
    /// OptiTrack Motive over NatNet.
    NatNet(NatNetPlan),
    /// Each base's unit's `pose_topic`, or its odometry anchored to the world (the robot's
    /// [`RobotPlan::odometry_anchor`]): per base (system order), the robot that publishes it
    /// (index into [`BackendPlan::robots`]).
    Ros(Vec<usize>),
}

/// Localisation from Motive.
#[derive(Clone, Debug, PartialEq)]
pub struct NatNetPlan {
    /// The client's settings.
    pub settings: NatNetSettings,
    /// Per base (system order): the rigid body that tracks it.
    pub bodies: Vec<BodySelector>,
}

/// `[localisation.natnet]` checked and parsed: what the NatNet client runs with.
#[derive(Clone, Debug, PartialEq)]
pub struct NatNetSettings {
    /// The Motive machine (name or address; resolved when the client starts).
    pub server: String,
    /// Local interface address.
    pub local: Ipv4Addr,
    /// Multicast or unicast.
    pub transport: Transport,
    /// Multicast group (multicast transport).
    pub multicast_group: Ipv4Addr,
    /// Motive's command port.
    pub command_port: u16,
    /// Motive's data port (multicast transport).
    pub data_port: u16,
    /// Motive's up axis.
    pub up_axis: UpAxis,
    /// Unicast keep-alive period.
    pub keepalive: Duration,
}

impl NatNetSettings {
    /// Checks and parses a `[localisation.natnet]` section (also what `coop-teleop natnet`
    /// builds from its command line).
    pub fn from_config(c: &NatNetConfig) -> Result<NatNetSettings, Issues> {
        let issues = super::validate::natnet(c);
        if !issues.is_empty() {
            return Err(Issues(issues));
        }
        Ok(natnet_settings(c))
    }

    /// Unicast from this machine to a (fake) Motive listening on `127.0.0.1:command_port`.
    pub fn loopback_unicast(command_port: u16) -> Self {
        NatNetSettings {
            server: "127.0.0.1".into(),
            local: Ipv4Addr::LOCALHOST,
            transport: Transport::Unicast,
            command_port,
            ..natnet_settings(&NatNetConfig::default())
        }
    }
}

/// Parses a checked section (values that fail to parse cannot reach here; they fall back to the
/// defaults' values rather than panic).
fn natnet_settings(c: &NatNetConfig) -> NatNetSettings {
    NatNetSettings {
        server: c.server.trim().to_string(),
        local: c.local.trim().parse().unwrap_or(Ipv4Addr::UNSPECIFIED),
        transport: c.transport,
        multicast_group: c
            .multicast_group
            .trim()
            .parse()
            .unwrap_or(Ipv4Addr::new(239, 255, 42, 99)),
        command_port: c.command_port,
        data_port: c.data_port,
        up_axis: c.up_axis,
        keepalive: Duration::from_secs_f64(c.keepalive_s.clamp(0.05, 60.0)),
    }
}

/// How a base's rigid body is found in Motive's stream.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BodySelector {
    /// By streaming id.
    Id(i32),
    /// By name (needs the model definitions).
    Name(String),
}

impl fmt::Display for BodySelector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BodySelector::Id(id) => write!(f, "rigid body id {id}"),
            BodySelector::Name(name) => write!(f, "rigid body \"{name}\""),
        }
    }
}

impl BodySelector {
    /// The selector of a base: its `rigid_body_id`, else its `rigid_body` name, else its unit id.
    pub fn for_base(id: Option<i32>, name: Option<&str>, unit_id: &str) -> Self {
        match (id, name) {
            (Some(id), _) => BodySelector::Id(id),
            (None, Some(name)) => BodySelector::Name(name.to_string()),
            (None, None) => BodySelector::Name(unit_id.to_string()),
        }
    }

    /// True when the body with streaming id `id` is this one (`names`: id → Motive name).
    pub fn matches(&self, id: i32, names: &HashMap<i32, String>) -> bool {
        match self {
            BodySelector::Id(want) => *want == id,
            BodySelector::Name(want) => names.get(&id).is_some_and(|n| n == want),
        }
    }
}

/// One rosbridge robot: a unit with a `[unit.rosbridge]` section.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotPlan {
    /// The unit's id.
    pub unit_id: String,
    /// Which parts it has.
    pub parts: RobotParts,
    /// Its checked section.
    pub rosbridge: RosbridgeConfig,
    /// The rate its latest command is republished at, Hz.
    pub publish_rate_hz: f64,
    /// The `frame_id` of its EE targets and feedback.
    pub mount_frame: String,
    /// The CA file to trust for a `wss://` bridge, resolved against the config's folder.
    pub ca_file: Option<PathBuf>,
    /// With odometry localisation (`localise_from = "odometry"`): how its odometry is anchored.
    pub odometry_anchor: Option<OdometryAnchor>,
    /// Its arm's gripper, when it has one (`[unit.arm.gripper]`).
    pub gripper: Option<GripperPlan>,
}

/// A rosbridge arm's gripper, defaults applied.
#[derive(Clone, Debug, PartialEq)]
pub struct GripperPlan {
    /// The command topic.
    pub topic: String,
    /// Its message type.
    pub msg_type: GripperMsgType,
    /// The opening that means open, metres.
    pub open_m: f64,
    /// The opening that means closed, metres.
    pub closed_m: f64,
    /// `max_effort` of a control_msgs/GripperCommand, newtons.
    pub max_effort: f64,
    /// The state topic, if any.
    pub state_topic: Option<String>,
    /// Its message type.
    pub state_type: GripperStateType,
    /// A reported opening at or below this is closed, metres.
    pub closed_below_m: f64,
    /// A reported opening at or above this is open, metres.
    pub open_above_m: f64,
}

impl GripperPlan {
    /// The plan of a rosbridge arm's checked gripper section (`topic` empty if it was missing,
    /// which validation refuses).
    pub fn of(g: &GripperConfig) -> GripperPlan {
        let msg_type = g.msg_type.unwrap_or_default();
        let open_m = g.open_m.unwrap_or(0.08);
        let closed_m = g.closed_m.unwrap_or(0.0);
        let range = open_m - closed_m;
        GripperPlan {
            topic: g.topic.clone().unwrap_or_default(),
            msg_type,
            open_m,
            closed_m,
            max_effort: g.max_effort.unwrap_or(20.0),
            state_topic: g.state_topic.clone(),
            state_type: g.state_type.unwrap_or(match msg_type {
                GripperMsgType::Bool => GripperStateType::Bool,
                _ => GripperStateType::Float64,
            }),
            closed_below_m: g.closed_below_m.unwrap_or(closed_m + 0.1 * range),
            open_above_m: g.open_above_m.unwrap_or(open_m - 0.1 * range),
        }
    }
}

/// How a base's odometry becomes a world pose: its first message is taken to be the base at
/// `world_from_start`; after that the base moves as its odometry says (and drifts with it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryAnchor {
    /// Where the base stands when its first odometry message arrives (`odom_start`).
    pub world_from_start: Iso,
    /// The base's `base_from_body`: localisation reports the tracked body, the controller
    /// removes this calibration again, so an odometry pose (of the base itself) is composed
    /// with it.
    pub base_from_body: Iso,
}

impl RobotPlan {
    /// Checks one robot's section on its own (a unit `unit_id` with `parts`; relative file names
    /// from the current folder) — what the config loader does for each rosbridge unit, for
    /// tools and tests that start one robot. A base localised from odometry gets an identity
    /// `base_from_body`.
    pub fn new(
        unit_id: &str,
        parts: RobotParts,
        rosbridge: &RosbridgeConfig,
    ) -> Result<RobotPlan, Issues> {
        let issues = super::validate::rosbridge(unit_id, parts, rosbridge);
        if !issues.is_empty() {
            return Err(Issues(issues));
        }
        Ok(robot_plan(
            unit_id,
            parts,
            rosbridge,
            Path::new(""),
            Iso::identity(),
            None,
        ))
    }
}

fn robot_plan(
    unit_id: &str,
    parts: RobotParts,
    rosbridge: &RosbridgeConfig,
    dir: &Path,
    base_from_body: Iso,
    gripper: Option<&GripperConfig>,
) -> RobotPlan {
    let odometry = rosbridge.localise_from == LocaliseFrom::Odometry;
    RobotPlan {
        unit_id: unit_id.to_string(),
        parts,
        rosbridge: rosbridge.clone(),
        publish_rate_hz: rosbridge.publish_rate_hz,
        mount_frame: rosbridge.mount_frame_for(unit_id),
        ca_file: rosbridge
            .ca_file
            .as_deref()
            .map(|f| super::validate::resolve(dir, f)),
        odometry_anchor: odometry.then(|| OdometryAnchor {
            world_from_start: rosbridge
                .odom_start
                .as_ref()
                .map_or_else(Iso::identity, iso),
            base_from_body,
        }),
        gripper: gripper.filter(|_| parts.arm).map(GripperPlan::of),
    }
}

/// The embedded simulator's setup.
#[derive(Clone, Debug, PartialEq)]
pub struct SimPlan {
    /// Seed of every random process.
    pub seed: u64,
    /// Per base (system order; bases driven by ROS are simulated too but unused).
    pub bases: Vec<SimBaseSetup>,
    /// Per arm (system order).
    pub arms: Vec<SimArmSetup>,
    /// The simulated motion capture.
    pub mocap: SimMocapConfig,
}

/// One simulated base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBaseSetup {
    /// Where it starts.
    pub world_from_base: Iso,
    /// How it responds to commands.
    pub model: SimBaseModel,
}

/// The simulator's model of one base, defaults applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBaseModel {
    /// Velocity lag, seconds.
    pub time_constant_s: f64,
    /// Command delay, seconds.
    pub delay_s: f64,
    /// Systematic speed error (fraction).
    pub speed_error: f64,
    /// Gait frequency, Hz.
    pub gait_hz: f64,
    /// Sway amplitude at full speed, metres (0 unless legged).
    pub gait_sway_m: f64,
}

/// One simulated arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimArmSetup {
    /// Where its end effector starts, in the mount frame.
    pub mount_from_ee: Iso,
    /// Time constant of the EE's convergence on its target, seconds.
    pub time_constant_s: f64,
    /// Its gripper, if it has one.
    pub gripper: Option<SimGripperSetup>,
}

/// One simulated gripper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimGripperSetup {
    /// Seconds from open to closed (and back).
    pub close_time_s: f64,
    /// It starts closed.
    pub start_closed: bool,
}

/// Builds the plan of a config that [`super::validate::validate`] accepted; `file` names the
/// system when the config has no `name`.
pub(super) fn build(config: &Config, file: &Path) -> Plan {
    let system = build_system(config, file);
    let dir = file.parent().unwrap_or(Path::new(""));
    let robot_units: Vec<usize> = config
        .units
        .iter()
        .enumerate()
        .filter_map(|(i, u)| u.rosbridge.is_some().then_some(i))
        .collect();
    let robots: Vec<RobotPlan> = robot_units
        .iter()
        .filter_map(|&i| {
            let u = &config.units[i];
            let rb = u.rosbridge.as_ref()?;
            let base_from_body = u
                .base
                .as_ref()
                .map_or_else(Iso::identity, |b| iso(&b.base_from_body));
            Some(robot_plan(
                &u.id,
                RobotParts::of(u),
                rb,
                dir,
                base_from_body,
                u.arm.as_ref().and_then(|a| a.gripper.as_ref()),
            ))
        })
        .collect();
    let drive = |unit: usize| match robot_units.iter().position(|&u| u == unit) {
        Some(r) => Drive::Robot(r),
        None => Drive::Simulator,
    };
    let bases: Vec<Drive> = system.bases.iter().map(|b| drive(b.unit)).collect();
    let arms: Vec<Drive> = system.arms.iter().map(|a| drive(a.unit)).collect();
    let localisation = match config.localisation.source {
        LocalisationSource::Simulator => LocalisationPlan::Simulator,
        LocalisationSource::Ros => LocalisationPlan::Ros(
            bases
                .iter()
                .map(|d| match d {
                    Drive::Robot(r) => *r,
                    // Refused by validation: a ROS-localised base has a rosbridge section.
                    Drive::Simulator => 0,
                })
                .collect(),
        ),
        LocalisationSource::Natnet => LocalisationPlan::NatNet(NatNetPlan {
            settings: natnet_settings(&config.localisation.natnet),
            bodies: system
                .bases
                .iter()
                .map(|b| {
                    let uc = &config.units[b.unit];
                    let bc = uc.base.as_ref();
                    BodySelector::for_base(
                        bc.and_then(|c| c.rigid_body_id),
                        bc.and_then(|c| c.rigid_body.as_deref()),
                        &uc.id,
                    )
                })
                .collect(),
        }),
    };
    let simulated = bases.iter().chain(&arms).any(|d| *d == Drive::Simulator)
        || localisation == LocalisationPlan::Simulator;
    let simulator = simulated.then(|| sim_plan(config, &system));
    Plan {
        control: config.control.clone(),
        filter: config.localisation.filter.clone(),
        server: config.server.clone(),
        gamepad: config.gamepad.clone(),
        record: config.record.clone(),
        foxglove: config.foxglove.clone(),
        backends: BackendPlan {
            simulator,
            robots,
            bases,
            arms,
            localisation,
        },
        system,
    }
}

/// The name a config's system gets in the UI when it has no `name`.
pub fn default_name(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "system".into())
}

fn build_system(config: &Config, file: &Path) -> System {
    let mut units = Vec::new();
    let mut arms = Vec::new();
    let mut bases: Vec<Base> = Vec::new();
    for (ui, uc) in config.units.iter().enumerate() {
        let base_index = uc.base.as_ref().map(|bc| {
            bases.push(build_base(ui, &uc.id, bc, uc.rosbridge.is_none()));
            bases.len() - 1
        });
        let arm_index = uc.arm.as_ref().map(|ac| {
            arms.push(build_arm(ui, &uc.id, ac, base_index));
            arms.len() - 1
        });
        if let (Some(b), Some(a)) = (base_index, arm_index) {
            bases[b].arms.push(a);
        }
        units.push(Unit {
            id: uc.id.clone(),
            label: uc.label.clone().unwrap_or_else(|| uc.id.clone()),
            arm: arm_index,
            base: base_index,
        });
    }
    System {
        name: config.name.clone().unwrap_or_else(|| default_name(file)),
        units,
        arms,
        bases,
    }
}

/// A checked pose (identity if it were not valid; validation refuses those).
fn iso(p: &PoseConfig) -> Iso {
    p.to_iso().unwrap_or_else(|_| Iso::identity())
}

/// The reach of an arm section, defaults applied.
pub(super) fn reach(r: &ReachConfig) -> Reach {
    Reach {
        shoulder: r.shoulder,
        min_radius: r.min_radius,
        max_radius: r.max_radius,
        z_min: r.z_min.unwrap_or(r.shoulder[2] - r.max_radius),
        z_max: r.z_max.unwrap_or(r.shoulder[2] + r.max_radius),
    }
}

fn build_arm(unit: usize, unit_id: &str, ac: &ArmConfig, base: Option<usize>) -> Arm {
    let mount = match (base, &ac.base_from_mount, &ac.world_from_mount) {
        (Some(base), Some(p), _) => Mount::OnBase {
            base,
            base_from_mount: iso(p),
        },
        (Some(base), None, _) => Mount::OnBase {
            base,
            base_from_mount: Iso::identity(),
        },
        (None, _, p) => Mount::Fixed {
            world_from_mount: p.as_ref().map_or_else(Iso::identity, iso),
        },
    };
    Arm {
        unit,
        id: format!("{unit_id}.arm"),
        label: ac.label.clone().unwrap_or_else(|| "arm".into()),
        mount,
        reach: reach(&ac.reach),
        max_speed: ac.max_speed,
        max_angular_speed: ac.max_angular_speed,
        dof: ac.dof.unwrap_or(6),
        gripper: ac.gripper.is_some(),
    }
}

fn build_base(unit: usize, unit_id: &str, bc: &BaseConfig, simulated: bool) -> Base {
    let mut max_velocity = BaseVelocity::from_array(bc.max_velocity);
    let mut max_accel = BaseVelocity::from_array(bc.max_accel);
    if !bc.kind.holonomic() {
        max_velocity.lateral = 0.0;
        max_accel.lateral = 0.0;
    }
    Base {
        unit,
        id: format!("{unit_id}.base"),
        kind: bc.kind,
        size: bc.size,
        max_velocity,
        max_accel,
        base_from_body: iso(&bc.base_from_body),
        dynamics: base_dynamics(bc, simulated, max_velocity, max_accel),
        arms: Vec::new(),
    }
}

/// The simulator's model of a base of `kind` with section `sim` (its defaults applied).
fn sim_model(sim: &SimBaseConfig, kind: BaseKind) -> SimBaseModel {
    let legged = kind == BaseKind::Legged;
    SimBaseModel {
        time_constant_s: sim
            .time_constant_s
            .unwrap_or(if legged { 0.25 } else { 0.05 }),
        delay_s: sim.delay_s.unwrap_or(if legged { 0.06 } else { 0.0 }),
        speed_error: sim.speed_error.unwrap_or(if legged { 0.06 } else { 0.0 }),
        gait_hz: sim.gait_hz.unwrap_or(2.5),
        gait_sway_m: if legged {
            sim.gait_sway_m.unwrap_or(0.02)
        } else {
            0.0
        },
    }
}

/// A base's dynamics: the config's values, else for a simulated base the simulator's, else
/// conservative values for its kind (documented on [`super::unit::DynamicsConfig`]).
fn base_dynamics(
    bc: &BaseConfig,
    simulated: bool,
    max_velocity: BaseVelocity,
    max_accel: BaseVelocity,
) -> BaseDynamics {
    let d = &bc.dynamics;
    let legged = bc.kind == BaseKind::Legged;
    let sim = simulated.then(|| sim_model(&bc.sim, bc.kind));
    let pick =
        |given: Option<f64>, from_sim: Option<f64>, real: f64| given.or(from_sim).unwrap_or(real);
    BaseDynamics {
        delay: pick(
            d.delay_s,
            sim.map(|m| m.delay_s),
            if legged { 0.1 } else { 0.03 },
        ),
        time_constant: pick(
            d.time_constant_s,
            sim.map(|m| m.time_constant_s),
            if legged { 0.3 } else { 0.1 },
        ),
        speed_tolerance: d.speed_tolerance.unwrap_or(if legged { 0.1 } else { 0.05 }),
        sway: pick(
            d.gait_sway_m,
            sim.map(|m| m.gait_sway_m),
            if legged { 0.02 } else { 0.0 },
        ),
        gait_hz: pick(d.gait_hz, sim.map(|m| m.gait_hz), 3.0),
        max_decel: match (d.max_decel, simulated) {
            (Some(a), _) => Some(BaseVelocity::from_array(a)),
            (None, true) => None,
            (None, false) => Some(max_accel),
        },
        max_accel,
        max_velocity,
    }
}

fn sim_plan(config: &Config, system: &System) -> SimPlan {
    let bases = system
        .bases
        .iter()
        .map(|b| {
            let default = SimBaseConfig::default();
            let sim = config.units[b.unit]
                .base
                .as_ref()
                .map_or(&default, |c| &c.sim);
            SimBaseSetup {
                world_from_base: iso(&sim.initial),
                model: sim_model(sim, b.kind),
            }
        })
        .collect();
    let arms = system
        .arms
        .iter()
        .map(|a| {
            let sim = config.units[a.unit].arm.as_ref().map(|c| &c.sim);
            SimArmSetup {
                mount_from_ee: sim
                    .and_then(|s| s.initial_ee.as_ref())
                    .map_or_else(|| default_ee(&a.reach), iso),
                time_constant_s: sim.map_or(0.04, |s| s.time_constant_s),
                gripper: config.units[a.unit]
                    .arm
                    .as_ref()
                    .and_then(|c| c.gripper.as_ref())
                    .map(|g| SimGripperSetup {
                        close_time_s: g.close_time_s.unwrap_or(0.5),
                        start_closed: g.start_closed.unwrap_or(false),
                    }),
            }
        })
        .collect();
    SimPlan {
        seed: config.simulator.seed,
        bases,
        arms,
        mocap: config.localisation.simulator.clone(),
    }
}

/// Where a simulated EE starts by default: ahead of the shoulder at shoulder height, 60 % of
/// the way out, tool pointing forward.
fn default_ee(r: &Reach) -> Iso {
    let s = Vector3::from(r.shoulder);
    let out = (0.6 * r.max_radius).max(r.min_radius + 0.01 * r.max_radius);
    let p = r.clamp(&(s + Vector3::new(out, 0.0, 0.0)));
    Iso::from_parts(Translation3::from(p), UnitQuaternion::identity())
}
