//! The WebSocket protocol (DESIGN §9): client messages, their validation, and error codes.
//!
//! Text frames of JSON, one message each, distinguished by `"type"`. Server messages are built
//! in [`crate::runtime::snapshot`] (state) and [`crate::web`] (hello, error, pong, role); this
//! module parses and validates what clients send. Every refusal has a stable `code` and a
//! message naming what was wrong; a refused message changes nothing. The full protocol with every
//! field and unit is documented in the README.

use crate::geometry::AxesFrame;
use serde::{Deserialize, Serialize};

/// Protocol version sent in `hello`.
pub const PROTOCOL_VERSION: u32 = 1;

/// Which input device drives the operator's commands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InputSource {
    /// The operator's browser (Gamepad API, on-screen controls, keyboard). The default.
    #[default]
    Browser,
    /// A gamepad plugged into the server machine (gilrs).
    ServerGamepad,
}

/// A message from a client.
#[derive(Clone, Debug, PartialEq)]
pub enum ClientMessage {
    /// The operator's high-level command.
    Command {
        /// Client sequence number.
        seq: u64,
        /// `[x, y, z, roll, pitch, yaw]` in [-1, 1].
        axes: [f64; 6],
        /// Deadman held.
        deadman: bool,
        /// When the client sent it, seconds on the client's own monotonic clock (optional).
        t: Option<f64>,
    },
    /// Next mode group.
    CycleGroup,
    /// Next target in the group.
    CycleTarget,
    /// Direct mode selection.
    Select {
        /// Group number.
        group: u64,
        /// Part ids (empty: the group's default target).
        targets: Vec<String>,
    },
    /// Latch the e-stop.
    Estop,
    /// Clear the e-stop.
    Reset,
    /// Round-trip probe; `t` is echoed.
    Ping {
        /// Any JSON value.
        t: serde_json::Value,
    },
    /// Ask for the operator role on this connection.
    Claim {
        /// The operator token.
        token: String,
        /// Take the role from the current operator.
        takeover: bool,
    },
    /// Give up the operator role (become an observer).
    Release,
    /// Group-4 object motion axes.
    Options {
        /// Translation axes.
        translation_axes: Option<AxesFrame>,
        /// Rotation axes.
        rotation_axes: Option<AxesFrame>,
    },
    /// Choose which input device drives.
    InputSource {
        /// The device.
        source: InputSource,
    },
}

impl ClientMessage {
    /// True for a message that stops motion: an e-stop, or a command with the deadman released.
    /// Stops bypass every rate limit and queue.
    pub fn is_stop(&self) -> bool {
        matches!(
            self,
            ClientMessage::Estop | ClientMessage::Command { deadman: false, .. }
        )
    }

    /// True for messages only the operator may send.
    pub fn needs_operator(&self) -> bool {
        !matches!(
            self,
            ClientMessage::Ping { .. } | ClientMessage::Claim { .. }
        )
    }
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
        error_json(self.code, &self.message)
    }
}

/// An `error` frame.
pub fn error_json(code: &str, message: &str) -> String {
    serde_json::json!({"type": "error", "code": code, "message": message}).to_string()
}

/// Names of the six command axes, for messages.
pub const AXIS_NAMES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum Wire {
    Command {
        seq: u64,
        axes: Vec<f64>,
        deadman: bool,
        #[serde(default)]
        t: Option<f64>,
    },
    CycleGroup {},
    CycleTarget {},
    Select {
        group: u64,
        #[serde(default)]
        targets: Vec<String>,
    },
    Estop {},
    Reset {},
    Ping {
        #[serde(default)]
        t: serde_json::Value,
    },
    Claim {
        token: String,
        #[serde(default)]
        takeover: bool,
    },
    Release {},
    Options {
        #[serde(default)]
        translation_axes: Option<AxesFrame>,
        #[serde(default)]
        rotation_axes: Option<AxesFrame>,
    },
    InputSource {
        source: InputSource,
    },
}

const TYPES: [&str; 11] = [
    "command",
    "cycle_group",
    "cycle_target",
    "select",
    "estop",
    "reset",
    "ping",
    "claim",
    "release",
    "options",
    "input_source",
];

/// Most targets a `select` may list (a system has at most 64 arms and 64 bases).
pub const MAX_SELECT_TARGETS: usize = 128;

/// Parses and validates one text frame.
pub fn parse(text: &str) -> Result<ClientMessage, ProtocolError> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| ProtocolError::new("bad_message", format!("not valid JSON: {e}")))?;
    let ty = match value.get("type") {
        Some(serde_json::Value::String(t)) => t.clone(),
        Some(_) => return Err(ProtocolError::new("bad_message", "`type` must be a string")),
        None if value.is_object() => {
            return Err(ProtocolError::new("bad_message", "missing `type`"));
        }
        None => {
            return Err(ProtocolError::new(
                "bad_message",
                "a message must be a JSON object",
            ));
        }
    };
    if !TYPES.contains(&ty.as_str()) {
        return Err(ProtocolError::new(
            "unknown_type",
            format!(
                "unknown message type `{}`; expected one of {}",
                truncate(&ty, 40),
                TYPES.join(", ")
            ),
        ));
    }
    let wire: Wire = serde_json::from_value(value)
        .map_err(|e| ProtocolError::new("bad_message", format!("bad `{ty}` message: {e}")))?;
    Ok(match wire {
        Wire::Command {
            seq,
            axes,
            deadman,
            t,
        } => {
            if t.is_some_and(|t| !t.is_finite()) {
                return Err(ProtocolError::new(
                    "bad_value",
                    "`t` (the send time) must be a finite number of seconds",
                ));
            }
            if axes.len() != 6 {
                return Err(ProtocolError::new(
                    "bad_value",
                    format!(
                        "`axes` must hold 6 numbers [x, y, z, roll, pitch, yaw]; got {}",
                        axes.len()
                    ),
                ));
            }
            let mut a = [0.0; 6];
            for (i, v) in axes.iter().enumerate() {
                if !v.is_finite() || v.abs() > 1.0 {
                    return Err(ProtocolError::new(
                        "bad_value",
                        format!("axes[{i}] ({}) = {v} is outside [-1, 1]", AXIS_NAMES[i]),
                    ));
                }
                a[i] = *v;
            }
            ClientMessage::Command {
                seq,
                axes: a,
                deadman,
                t,
            }
        }
        Wire::CycleGroup {} => ClientMessage::CycleGroup,
        Wire::CycleTarget {} => ClientMessage::CycleTarget,
        Wire::Select { group, targets } => {
            if targets.len() > MAX_SELECT_TARGETS {
                return Err(ProtocolError::new(
                    "bad_targets",
                    format!(
                        "at most {MAX_SELECT_TARGETS} targets; got {}",
                        targets.len()
                    ),
                ));
            }
            ClientMessage::Select { group, targets }
        }
        Wire::Estop {} => ClientMessage::Estop,
        Wire::Reset {} => ClientMessage::Reset,
        Wire::Ping { t } => ClientMessage::Ping { t },
        Wire::Claim { token, takeover } => ClientMessage::Claim { token, takeover },
        Wire::Release {} => ClientMessage::Release,
        Wire::Options {
            translation_axes,
            rotation_axes,
        } => ClientMessage::Options {
            translation_axes,
            rotation_axes,
        },
        Wire::InputSource { source } => ClientMessage::InputSource { source },
    })
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn code(text: &str) -> &'static str {
        parse(text).expect_err("refused").code
    }

    #[test]
    fn parses_every_message() {
        assert_eq!(
            parse(r#"{"type":"command","seq":3,"axes":[0,0.5,-1,0,0,1],"deadman":true}"#),
            Ok(ClientMessage::Command {
                seq: 3,
                axes: [0.0, 0.5, -1.0, 0.0, 0.0, 1.0],
                deadman: true,
                t: None,
            })
        );
        assert!(matches!(
            parse(r#"{"type":"command","seq":3,"axes":[0,0,0,0,0,0],"deadman":false,"t":12.25}"#),
            Ok(ClientMessage::Command {
                t: Some(12.25),
                deadman: false,
                ..
            })
        ));
        assert_eq!(
            parse(r#"{"type":"cycle_group"}"#),
            Ok(ClientMessage::CycleGroup)
        );
        assert_eq!(
            parse(r#"{"type":"select","group":4,"targets":["a.arm","b.arm"]}"#),
            Ok(ClientMessage::Select {
                group: 4,
                targets: vec!["a.arm".into(), "b.arm".into()]
            })
        );
        assert_eq!(
            parse(r#"{"type":"ping","t":12.5}"#),
            Ok(ClientMessage::Ping {
                t: serde_json::json!(12.5)
            })
        );
        assert!(matches!(
            parse(r#"{"type":"options","rotation_axes":"world"}"#),
            Ok(ClientMessage::Options { .. })
        ));
    }

    #[test]
    fn refuses_bad_input_with_a_code() {
        assert_eq!(code("not json"), "bad_message");
        assert_eq!(code("[1,2]"), "bad_message");
        assert_eq!(code(r#"{"type":"fly"}"#), "unknown_type");
        assert_eq!(code(r#"{"type":3}"#), "bad_message");
        assert_eq!(
            code(r#"{"type":"command","seq":1,"axes":[0,0,0],"deadman":true}"#),
            "bad_value"
        );
        assert_eq!(
            code(r#"{"type":"command","seq":1,"axes":[0,0,0,1.5,0,0],"deadman":true}"#),
            "bad_value"
        );
        assert_eq!(
            code(r#"{"type":"command","seq":1,"axes":[0,0,0,1e999,0,0],"deadman":true}"#),
            "bad_message"
        );
        assert_eq!(
            code(r#"{"type":"command","seq":-1,"axes":[0,0,0,0,0,0],"deadman":true}"#),
            "bad_message"
        );
        assert_eq!(
            code(r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,0],"deadman":"yes"}"#),
            "bad_message"
        );
        assert_eq!(code(r#"{"type":"cycle_group","extra":1}"#), "bad_message");
        let msg = parse(r#"{"type":"command","seq":1,"axes":[0,0,0,0,-2,0],"deadman":true}"#)
            .expect_err("range")
            .message;
        assert!(msg.contains("pitch"), "{msg}");
    }
}
