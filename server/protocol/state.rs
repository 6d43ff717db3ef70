//! `state`: the console's state as every client sees it, at the broadcast rate. Built from the
//! loop's latest snapshot by [`crate::runtime::snapshot`]; serialised once per broadcast and
//! shared by every connection. All poses are world-frame, metres, quaternions `[x, y, z, w]`.

use super::client::InputSource;
use crate::backend::Link;
use crate::control::StrainLevel;
use crate::control::gripper::GripperState;
use crate::control::limits::LimitKind;
use crate::geometry::{AxesFrame, Iso, position_of, quaternion_xyzw};
use schemars::JsonSchema;
use serde::Serialize;

/// A pose: position `p` (metres) and orientation `q` `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Pose {
    /// Position, metres.
    pub p: [f64; 3],
    /// Orientation, quaternion `[x, y, z, w]`.
    pub q: [f64; 4],
}

impl Pose {
    /// The pose of a transform.
    pub fn of(iso: &Iso) -> Pose {
        Pose {
            p: position_of(iso),
            q: quaternion_xyzw(iso),
        }
    }
}

/// `state`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct State<'a> {
    /// Broadcast sequence number.
    pub seq: u64,
    /// Controller time, seconds.
    pub time: f64,
    /// Control tick.
    pub tick: u64,
    /// The mode.
    pub mode: ModeState,
    /// Every unit, in config order.
    pub robots: Vec<Robot<'a>>,
    /// The object the grasp set holds (or would define: `held` false).
    pub object: Option<ObjectState>,
    /// The safety layer.
    pub safety: Safety,
    /// The operator.
    pub operator: &'a OperatorInfo,
    /// Who is connected.
    pub clients: Clients,
    /// Whether anything moves.
    pub motion: &'a MotionInfo,
    /// The localisation source's link.
    pub localisation: &'a Link,
    /// Group-4 object motion axes.
    pub options: ObjectAxes,
    /// Loop timing.
    #[serde(rename = "loop")]
    pub stats: &'a LoopStats,
    /// The recording.
    pub record: RecordState,
}

/// The mode.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ModeState {
    /// Group number.
    pub group: u8,
    /// Group name.
    pub name: &'static str,
    /// Target part ids (leader first for base sets).
    pub targets: Vec<String>,
    /// Equation (1): modes of the system.
    pub count: u128,
    /// This mode's position (0-based) in the fixed order of all modes.
    pub index: u128,
    /// Its position inside its group.
    pub group_index: u128,
    /// Modes of its group.
    pub group_count: u128,
    /// The base that takes the operator's velocity (groups 2, 3, 5, 6).
    pub leader: Option<String>,
    /// The arms that hold the object.
    pub grasp: Vec<String>,
}

/// One unit.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Robot<'a> {
    /// Unit id.
    pub id: &'a str,
    /// Its base.
    pub base: Option<BaseState<'a>>,
    /// Its arm.
    pub arm: Option<ArmState<'a>>,
}

/// A base.
#[derive(Debug, Serialize, JsonSchema)]
pub struct BaseState<'a> {
    /// Last known pose (the current one while `tracked`).
    pub pose: Option<Pose>,
    /// Localised on this tick.
    pub tracked: bool,
    /// Commanded body velocity [forward, lateral, yaw rate].
    pub cmd: [f64; 3],
    /// Reported body velocity (odometry), if the driver reports it.
    pub velocity: Option<[f64; 3]>,
    /// Estimated body velocity [forward, lateral, yaw rate] (pose filter), while localised.
    pub velocity_estimate: Option<[f64; 3]>,
    /// A follower's formation pose now.
    pub formation_target: Option<Pose>,
    /// A follower's formation error now.
    pub formation_error: Option<FormationError>,
    /// Its robot's link.
    pub link: &'a Link,
}

/// A follower's formation error.
#[derive(Clone, Copy, Debug, Serialize, JsonSchema)]
pub struct FormationError {
    /// Position error, metres.
    pub position: f64,
    /// Heading error, radians.
    pub heading: f64,
}

/// An arm.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ArmState<'a> {
    /// Measured end effector.
    pub ee: Option<Pose>,
    /// Its target.
    pub target: Option<Pose>,
    /// Distance of the target to the reach boundary, metres (negative: outside).
    pub reach_margin: Option<f64>,
    /// In cooperative modes: the smallest margin the target would keep if every base braked
    /// now, less the prediction's uncertainty, metres.
    pub stop_margin: Option<f64>,
    /// Its robot's link.
    pub link: &'a Link,
    /// Its gripper (`null`: it has none).
    pub gripper: Option<GripperView<'a>>,
}

/// An arm's gripper.
#[derive(Debug, Serialize, JsonSchema)]
pub struct GripperView<'a> {
    /// The last command (`null`: none yet; nothing is sent before the operator's first).
    pub commanded: Option<GripperCommand>,
    /// What it is doing: what it reports, or for a gripper without a state topic
    /// (`reported` false) what it was told.
    pub state: GripperState,
    /// It reports its state (the simulator, a rosbridge `state_topic`).
    pub reported: bool,
    /// It holds its share of the object: reported closed (or, not reporting, commanded
    /// closed), not commanded open, link up. Every grasping
    /// gripper must hold to enter a cooperative group.
    pub holds: bool,
    /// Its link (a rosbridge gripper's topics; "simulated").
    pub link: Option<&'a Link>,
}

/// A gripper command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GripperCommand {
    /// Open.
    Open,
    /// Close.
    Close,
}

/// Where a strain figure comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StrainSource {
    /// The simulator's ground truth.
    Simulator,
    /// EE feedback and the bases' poses.
    Measured,
}

/// The object.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ObjectState {
    /// Held (false: a preview of the object the grasp set would define).
    pub held: bool,
    /// Centre, metres.
    pub center: [f64; 3],
    /// Orientation `[x, y, z, w]`.
    pub q: [f64; 4],
    /// Diameter, metres.
    pub diameter: f64,
    /// The largest change of a pairwise EE distance since the grasp began, metres (the
    /// simulator's when simulated, else measured).
    pub grasp_strain: f64,
    /// Where `grasp_strain` comes from.
    pub strain_source: StrainSource,
    /// The strain measured from EE feedback (what the guard acts on), metres.
    pub strain_measured: f64,
    /// The simulator's ground-truth strain, metres, when the grasp is simulated.
    pub strain_simulated: Option<f64>,
    /// When the grasp is simulated: every simulated gripper of the grasp is closed on the
    /// object (an open one drops it).
    pub held_simulated: Option<bool>,
    /// The guard's verdict on the measured strain (thresholds in `hello.control.strain`).
    pub strain_level: StrainLevel,
    /// The grasping arms.
    pub grasp: Vec<String>,
}

/// The safety layer.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Safety {
    /// The deadman is held now.
    pub deadman: bool,
    /// The e-stop is latched.
    pub estop: bool,
    /// The watchdog has tripped (no fresh command).
    pub watchdog: bool,
    /// Every base the mode needs is localised.
    pub tracking_ok: bool,
    /// Release the deadman once before anything moves.
    pub rearm: bool,
    /// Motion is allowed.
    pub active: bool,
    /// The mode changed with the sticks deflected: they count as zero until centred.
    pub recentre: bool,
    /// Limits acting on this tick.
    pub limits: Vec<LimitState>,
    /// Why cooperative motion is frozen, if it is.
    pub freeze: Vec<FreezeState>,
    /// The fraction of the commanded step applied.
    pub step_scale: f64,
    /// Who latched the e-stop, while it is latched (`null` otherwise).
    pub estop_by: Option<EstopBy>,
}

/// Who latched the e-stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
pub struct EstopBy {
    /// The operator, an observer (`[server] observer_estop`) or the server machine's gamepad.
    pub role: StopRole,
    /// The connection's session id (`null` for the server's gamepad).
    pub session: Option<u64>,
}

/// Who may send a stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StopRole {
    /// The operator's connection.
    Operator,
    /// An observer's connection.
    Observer,
    /// The gamepad plugged into the server machine.
    ServerGamepad,
}

impl EstopBy {
    /// A connection's stop.
    pub fn session(session: u64, operator: bool) -> EstopBy {
        EstopBy {
            role: if operator {
                StopRole::Operator
            } else {
                StopRole::Observer
            },
            session: Some(session),
        }
    }

    /// The server gamepad's stop.
    pub fn server_gamepad() -> EstopBy {
        EstopBy {
            role: StopRole::ServerGamepad,
            session: None,
        }
    }
}

/// A limit acting on this tick.
#[derive(Debug, Serialize, JsonSchema)]
pub struct LimitState {
    /// The limited part.
    pub part: String,
    /// Which limit.
    pub kind: LimitKind,
    /// Room left (negative: the request exceeded it), in `unit`.
    pub margin: f64,
    /// The margin's unit (as in `hello.control.limits`).
    pub unit: &'static str,
}

/// Why cooperative motion is frozen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FreezeCode {
    /// No fresh pose of a base the mode needs.
    StaleLocalisation,
    /// A needed robot's connection is down.
    LinkDown,
    /// A grasping arm has reported no EE pose.
    NoFeedback,
    /// The grasping EEs are too close to define an object.
    DegenerateGrasp,
    /// A pose filter settles before an object is established.
    LocalisationSettling,
    /// Bases still moving from the last mode.
    Coasting,
    /// The measured strain guard.
    Strain,
    /// A grasping gripper does not hold.
    Gripper,
}

/// A freeze.
#[derive(Debug, Serialize, JsonSchema)]
pub struct FreezeState {
    /// Why.
    pub code: FreezeCode,
    /// The parts concerned.
    pub parts: Vec<String>,
    /// A sentence for the operator.
    pub message: String,
}

/// Who is connected.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Clients {
    /// Connections that do not operate.
    pub observers: usize,
    /// An operator is connected.
    pub operator: bool,
}

/// Group-4 object motion axes.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ObjectAxes {
    /// Translation axes.
    pub translation_axes: AxesFrame,
    /// Rotation axes.
    pub rotation_axes: AxesFrame,
}

/// What the stream says about the operator.
#[derive(Clone, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct OperatorInfo {
    /// An operator is connected.
    pub connected: bool,
    /// Their session id.
    pub session: Option<u64>,
    /// Sequence number of the latest command of the active source.
    pub command_seq: Option<u64>,
    /// Control tick at which that command arrived.
    pub command_tick: Option<u64>,
    /// Control tick at which the operator last connected, left or changed.
    pub changed_tick: u64,
    /// The active input source.
    pub source: InputSource,
    /// A gamepad is plugged into the server machine.
    pub server_gamepad: bool,
    /// That gamepad's speed scale (0.1 to 1, changed with its D-pad), when it is plugged in.
    pub server_gamepad_scale: Option<f64>,
}

/// Whether anything is commanded to move, and since which tick.
#[derive(Clone, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct MotionInfo {
    /// Some base command is non-zero or some target moved on the operator's command.
    pub active: bool,
    /// Tick at which `active` last changed.
    pub changed_tick: u64,
}

/// The session's recording (`serve --record DIR`, `[record]`, or the `record` message).
#[derive(Clone, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct RecordState {
    /// Recording now.
    pub active: bool,
    /// The file being written (or last written), if any.
    pub file: Option<String>,
    /// Messages written to it.
    pub messages: u64,
    /// Ticks that could not be recorded because the writer fell behind (the loop never waits
    /// for it).
    pub dropped: u64,
}

/// Control-loop timing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct LoopStats {
    /// Configured rate, Hz.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Scheduled ticks missed: a tick that wakes more than a period late skips the slots that
    /// have passed (never running them back to back), and each skipped slot counts.
    pub overruns: u64,
    /// Of the ticks run, those run at once, ahead of the schedule, for a change that starts or
    /// stops motion (an e-stop, the deadman, the sticks leaving or returning to zero, the
    /// operator lost); at most one per period.
    pub early_ticks: u64,
    /// Longest tick computation so far, milliseconds.
    pub max_tick_ms: f64,
    /// Last tick's computation, milliseconds.
    pub last_tick_ms: f64,
    /// How late ticks woke against their schedule over the last 5 s: median, milliseconds.
    pub late_p50_ms: f64,
    /// The 99th percentile of that, milliseconds.
    pub late_p99_ms: f64,
    /// The latest of that, milliseconds.
    pub late_max_ms: f64,
    /// The scheduling the loop thread got.
    pub priority: LoopPriority,
}

/// The scheduling priority of the control-loop thread.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct LoopPriority {
    /// Real-time scheduling (SCHED_FIFO) was granted.
    pub real_time: bool,
    /// What was granted ("SCHED_FIFO 20"), or why not.
    pub detail: &'static str,
}

impl Default for LoopPriority {
    fn default() -> Self {
        LoopPriority {
            real_time: false,
            detail: "starting",
        }
    }
}
