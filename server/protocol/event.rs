//! `event`: one entry of the console's event log — mode and target changes, deadman, e-stop and
//! reset, the watchdog, freezes and their reasons, limits starting and stopping to act, links
//! going up and down, operator changes, strain warnings, recordings, gripper commands and
//! changes. Streamed to every client
//! as it happens, kept for `GET /api/events`, and recorded.

use schemars::JsonSchema;
use serde::Serialize;

/// One event.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Event {
    /// The control tick it happened on.
    pub tick: u64,
    /// Controller time, seconds.
    pub time: f64,
    /// What happened.
    pub kind: EventKind,
    /// How much it matters.
    pub level: EventLevel,
    /// The parts concerned (arm and base ids), if any.
    pub parts: Vec<String>,
    /// A sentence for people.
    pub message: String,
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The mode (group or targets) changed.
    Mode,
    /// The deadman was pressed or released.
    Deadman,
    /// The e-stop latched.
    Estop,
    /// The e-stop was cleared.
    Reset,
    /// The watchdog tripped or recovered.
    Watchdog,
    /// Cooperative motion froze (the message says why).
    Freeze,
    /// A freeze ended.
    Unfreeze,
    /// A limit started to act.
    Limit,
    /// A limit stopped acting.
    LimitEnd,
    /// A robot or localisation link came up.
    LinkUp,
    /// A robot or localisation link went down.
    LinkDown,
    /// The operator connected, left or changed.
    Operator,
    /// The measured grasp strain changed level.
    Strain,
    /// A recording started or stopped.
    Recording,
    /// Bases localised by odometry were re-anchored at their start poses.
    Anchor,
    /// A gripper was commanded, changed state, or its link went up or down.
    Gripper,
}

impl EventKind {
    /// Every kind.
    pub const ALL: [EventKind; 14] = [
        EventKind::Mode,
        EventKind::Deadman,
        EventKind::Estop,
        EventKind::Reset,
        EventKind::Watchdog,
        EventKind::Freeze,
        EventKind::Unfreeze,
        EventKind::Limit,
        EventKind::LimitEnd,
        EventKind::LinkUp,
        EventKind::LinkDown,
        EventKind::Operator,
        EventKind::Strain,
        EventKind::Recording,
    ];

    /// The kind whose Rust name (`LinkUp`) is `name`: how a recording's `/events` log names it.
    pub fn from_rust_name(name: &str) -> Option<EventKind> {
        EventKind::ALL
            .into_iter()
            .find(|k| format!("{k:?}") == name)
    }
}

/// How much an event matters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventLevel {
    /// For the record.
    Info,
    /// Worth a look.
    Warning,
    /// Motion stopped or cannot happen.
    Error,
}

/// `GET /api/events`: the most recent events, oldest first (in a replay: the recording's).
#[derive(Debug, Serialize, JsonSchema)]
pub struct Events {
    /// At most the last 500 (in a replay: every recorded event, at most 10 000).
    pub events: Vec<Event>,
}
