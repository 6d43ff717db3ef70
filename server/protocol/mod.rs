//! The WebSocket protocol (DESIGN §9), both directions, as types: what a client may send
//! ([`client`]), and every message the server sends ([`ServerMessage`]: [`hello`], [`state`],
//! `role`, `pong`, `error`, `ack`, `event`, and a replay's `playback`) — plus the two HTTP bodies built from the same types (the
//! modes list, the health report).
//!
//! Text frames of JSON, one message each, tagged by `"type"`. Every refusal has a stable `code`
//! and a message naming what was wrong; a refused message changes nothing. The README's
//! protocol section shows one example of each message, and a test checks them against these
//! types (field for field, both ways); `GET /api/schema` serves their JSON Schema.

pub mod client;
pub mod event;
pub mod hello;
pub mod state;

pub use client::{ClientMessage, Command, InputSource};
pub use hello::{ConsoleInfo, Hello, ModesJson};
pub use state::State;

use schemars::JsonSchema;
use serde::Serialize;

/// Protocol version sent in `hello`.
pub const PROTOCOL_VERSION: u32 = 1;

/// Every message the server sends on the WebSocket.
///
/// Built on the stack and serialised at once (never stored or moved around), so the size of
/// the `state` variant costs nothing worth boxing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage<'a> {
    /// The first message on every connection: the system, its modes, and the rules the console
    /// follows (capabilities per group, rates, limits).
    Hello(Hello<'a>),
    /// The console's state, at `server.broadcast_hz`, the same to every client.
    State(State<'a>),
    /// The connection's role changed.
    Role(Role),
    /// The answer to a `ping`.
    Pong(Pong),
    /// A refused input.
    Error(ErrorMessage),
    /// A request was carried out (an `estop`: once the loop has latched it).
    Ack(Ack),
    /// Something happened (the event log).
    Event(event::Event),
    /// A replay's playback cursor (`coop-teleop replay` only): sent on every change and with
    /// every state streamed.
    Playback(Playback),
}

/// `playback`: where this connection's replay cursor is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Playback {
    /// Playback time: controller time of the recording, seconds (`hello.replay.start` to
    /// `hello.replay.end`).
    pub time: f64,
    /// Playing (false: paused, or at the end).
    pub playing: bool,
    /// Playback speed, times real time.
    pub speed: f64,
}

impl ServerMessage<'_> {
    /// The message as one JSON text frame.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| {
            format!(
                r#"{{"type":"error","code":"internal","message":{}}}"#,
                serde_json::Value::from(e.to_string())
            )
        })
    }
}

/// The role of a connection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RoleName {
    /// Sends commands (one connection at a time).
    Operator,
    /// Watches; every command is refused (`read_only`).
    Observer,
}

/// Why a role changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RoleReason {
    /// This connection claimed the operator role.
    Claimed,
    /// This connection gave the role up.
    Released,
    /// Another connection took the role over.
    TakenOver,
    /// This connection stopped taking frames or answering pings: the role was taken away
    /// (motion stopped at once).
    Unresponsive,
}

/// `role`: the connection's role changed.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Role {
    /// The role now.
    pub role: RoleName,
    /// Why.
    pub reason: RoleReason,
    /// A sentence for the operator, when there is more to say.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
}

/// `pong`: the answer to a `ping`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Pong {
    /// The ping's `t`, echoed (`null` when it had none).
    pub t: Option<client::PingMark>,
    /// Controller time when the ping was answered, seconds.
    pub server_time: f64,
}

/// `error`: a refused input.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct ErrorMessage {
    /// Stable error code (see the README).
    pub code: &'static str,
    /// What was wrong.
    pub message: String,
}

/// What an `ack` acknowledges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AckedRequest {
    /// An `estop`.
    Estop,
}

/// `ack`: a request was carried out.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Ack {
    /// The request.
    pub request: AckedRequest,
    /// The control tick at which it took effect.
    pub tick: u64,
}

/// A refused client message.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ProtocolError {
    /// Stable error code.
    pub code: &'static str,
    /// What was wrong.
    pub message: String,
}

impl ProtocolError {
    /// An error with a code and message.
    pub fn new(code: &'static str, message: impl Into<String>) -> Self {
        ProtocolError {
            code,
            message: message.into(),
        }
    }

    /// The `error` frame for this refusal.
    pub fn to_json(&self) -> String {
        ServerMessage::Error(ErrorMessage {
            code: self.code,
            message: self.message.clone(),
        })
        .to_json()
    }
}

/// `GET /healthz`: whether the control loop runs.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Health<'a> {
    /// The loop ticked within the last 0.5 s.
    pub ok: bool,
    /// "running" or "stalled".
    pub control_loop: &'static str,
    /// Seconds since the last tick.
    pub last_tick_age_s: f64,
    /// Loop timing.
    #[serde(rename = "loop")]
    pub stats: &'a state::LoopStats,
    /// Connections that do not operate.
    pub observers: usize,
    /// An operator is connected.
    pub operator: bool,
    /// Client connections (HTTP and WebSocket).
    pub connections: ConnectionsInfo,
}

/// The console's client connections, in `/healthz`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ConnectionsInfo {
    /// Open now.
    pub open: usize,
    /// The most it holds (`[server] max_connections`, or less under the open-file limit).
    pub max: usize,
    /// Refused since start because it was full and none was idle.
    pub refused: u64,
}

/// The JSON Schema of every message: `server` (what the server sends on the WebSocket),
/// `client` (what it accepts), and `http` (the bodies of `GET /healthz` and `GET /api/modes`;
/// `GET /api/state` is the `state` message). Served at `GET /api/schema`.
pub fn schema() -> serde_json::Value {
    serde_json::json!({
        "server": schemars::schema_for!(ServerMessage<'static>),
        "client": schemars::schema_for!(ClientMessage),
        "http": {
            "/healthz": schemars::schema_for!(Health<'static>),
            "/api/modes": schemars::schema_for!(ModesJson),
            "/api/events": schemars::schema_for!(event::Events),
        },
    })
}
