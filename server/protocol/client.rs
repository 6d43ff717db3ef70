//! Client → server: [`ClientMessage`], decoded straight from a text frame into what the desk and
//! the loop consume, and checked.
//!
//! Decoding is strict: unknown fields, duplicate keys and wrong types are refused
//! (`bad_message`), an unknown `type` is `unknown_type`, and a value out of range (an axis
//! outside [−1, 1], not six axes, a non-finite send time, too many targets) is `bad_value` or
//! `bad_targets`. A refused message changes nothing.

use super::ProtocolError;
use crate::control::Event;
use crate::geometry::AxesFrame;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Names of the six command axes, for messages.
pub const AXIS_NAMES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// Most targets a `select` may list (a system has at most 64 arms and 64 bases).
pub const MAX_SELECT_TARGETS: usize = 128;

/// A message from a client.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// The operator's high-level command; send it at `server.command_rate_hz` (in `hello`).
    Command(Command),
    /// Next mode group (the paper's first button).
    CycleGroup {},
    /// Next target inside the group (the paper's second button).
    CycleTarget {},
    /// Direct selection of a group and a target set.
    Select(Select),
    /// Latch the e-stop (from the operator; never rate limited).
    Estop {},
    /// Clear the e-stop.
    Reset {},
    /// Round trip: answered by a `pong` echoing `t`.
    Ping(Ping),
    /// Ask for the operator role on this connection.
    Claim(Claim),
    /// Re-anchor the bases localised by odometry at their configured start poses (drive them
    /// onto their marks first); refused while anything moves or the deadman is held.
    AnchorOdometry {},
    /// Give up the operator role (become an observer).
    Release {},
    /// The axes of group-4 object motion.
    Options(Options),
    /// Which device drives.
    InputSource(InputSourceChoice),
    /// Start or stop recording the session (to `[record] dir`).
    Record(RecordChoice),
    /// Close or open an arm's gripper (no deadman needed; refused while the e-stop is
    /// latched, and opening one that holds the object in a cooperative group).
    Gripper(GripperChoice),
    /// Replay only: play this connection's cursor (from the start again when at the end).
    Play {},
    /// Replay only: pause this connection's cursor.
    Pause {},
    /// Replay only: move this connection's cursor to a time.
    Seek(Seek),
    /// Replay only: this connection's playback speed.
    Speed(PlaybackSpeed),
}

/// `gripper`: close (`close: true`) or open the gripper of `arm`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GripperChoice {
    /// The arm's part id, e.g. `aliengo.arm` (`hello.system.units[].arm.gripper` says which
    /// arms have one).
    pub arm: String,
    /// Close it (true) or open it (false).
    pub close: bool,
}

/// Slowest replay speed, times real time.
pub const MIN_PLAYBACK_SPEED: f64 = 0.1;
/// Fastest replay speed, times real time.
pub const MAX_PLAYBACK_SPEED: f64 = 10.0;

/// `seek`: where to put the replay cursor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Seek {
    /// Controller time of the recording, seconds (clamped to `hello.replay.start`..`end`).
    pub time: f64,
}

/// `speed`: the replay's playback speed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlaybackSpeed {
    /// Times real time, `hello.replay.min_speed` (0.1) to `max_speed` (10).
    pub speed: f64,
}

/// `record`: start (`on: true`) or stop recording.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RecordChoice {
    /// Record from now on, or stop.
    pub on: bool,
}

/// `command`: the operator's high-level command.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Command {
    /// Sequence number; must increase on a connection (an older one is refused, `stale_seq`).
    pub seq: u64,
    /// `[x, y, z, roll, pitch, yaw]`, each in [−1, 1]; what they move depends on the group
    /// (`hello.groups[].stick`).
    pub axes: [f64; 6],
    /// The deadman is held: nothing moves without it.
    pub deadman: bool,
    /// When the client sent it, seconds on the client's own monotonic clock (optional,
    /// recommended): a command that arrives later than it should counts as old.
    #[serde(default)]
    pub t: Option<f64>,
}

/// `select`: a group and its targets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Select {
    /// Group number, 1 to 6.
    pub group: u64,
    /// Part ids (`husky.arm`, `dingo.base`); empty: the group's default target. For groups 5
    /// and 6 the first base leads.
    #[serde(default)]
    pub targets: Vec<String>,
}

/// `ping`: a round-trip probe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Ping {
    /// The client's mark, echoed in the `pong`: a number (e.g. the send time) or a
    /// string of at most [`MAX_PING_MARK`] bytes; absent, the pong's `t` is `null`.
    #[serde(default)]
    pub t: Option<PingMark>,
}

/// Longest string a `ping`'s `t` may be, bytes.
pub const MAX_PING_MARK: usize = 64;

/// What a `ping` carries to be echoed: a number or a short string, nothing nested (so that no
/// part of it escapes the strict decoding, duplicate keys included).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum PingMark {
    /// A number, e.g. the client's send time (kept as written: an integer stays one).
    Number(serde_json::Number),
    /// A short string.
    Text(String),
}

/// `claim`: ask for the operator role.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// The operator token (printed by `serve`).
    pub token: String,
    /// Take the role from whoever holds it (they are told and become an observer).
    #[serde(default)]
    pub takeover: bool,
}

/// `options`: group-4 object motion axes; an absent field keeps its setting.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Options {
    /// Axes of the object's translation: "world" or "local" (the object's).
    #[serde(default)]
    pub translation_axes: Option<AxesFrame>,
    /// Axes of the object's rotation: "local" or "world".
    #[serde(default)]
    pub rotation_axes: Option<AxesFrame>,
}

/// `input_source`: which device drives.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InputSourceChoice {
    /// The device.
    pub source: InputSource,
}

/// Which input device drives the operator's commands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum InputSource {
    /// The operator's browser (Gamepad API, on-screen controls, keyboard). The default.
    #[default]
    Browser,
    /// A gamepad plugged into the server machine (gilrs).
    ServerGamepad,
}

impl ClientMessage {
    /// Decodes and checks one text frame.
    pub fn decode(text: &str) -> Result<ClientMessage, ProtocolError> {
        if !text.trim_start().starts_with('{') {
            return Err(ProtocolError::new(
                "bad_message",
                "a message must be a JSON object with a `type`",
            ));
        }
        let message: ClientMessage = serde_json::from_str(text).map_err(|e| refusal(&e))?;
        message.check()?;
        Ok(message)
    }

    /// The `type` of the message, as on the wire.
    pub fn kind(&self) -> &'static str {
        match self {
            ClientMessage::Command(_) => "command",
            ClientMessage::CycleGroup {} => "cycle_group",
            ClientMessage::CycleTarget {} => "cycle_target",
            ClientMessage::Select(_) => "select",
            ClientMessage::Estop {} => "estop",
            ClientMessage::Reset {} => "reset",
            ClientMessage::Ping(_) => "ping",
            ClientMessage::Claim(_) => "claim",
            ClientMessage::AnchorOdometry {} => "anchor_odometry",
            ClientMessage::Release {} => "release",
            ClientMessage::Options(_) => "options",
            ClientMessage::InputSource(_) => "input_source",
            ClientMessage::Record(_) => "record",
            ClientMessage::Gripper(_) => "gripper",
            ClientMessage::Play {} => "play",
            ClientMessage::Pause {} => "pause",
            ClientMessage::Seek(_) => "seek",
            ClientMessage::Speed(_) => "speed",
        }
    }

    /// True for a message that stops motion: an e-stop, or a command with the deadman released.
    /// Stops bypass every rate limit and queue.
    pub fn is_stop(&self) -> bool {
        matches!(
            self,
            ClientMessage::Estop {} | ClientMessage::Command(Command { deadman: false, .. })
        )
    }

    /// True for messages only the operator may send.
    pub fn needs_operator(&self) -> bool {
        !matches!(self, ClientMessage::Ping(_) | ClientMessage::Claim(_)) && !self.is_playback()
    }

    /// True for a replay's playback controls (`play`, `pause`, `seek`, `speed`): any observer
    /// of a replay may send them; a live console refuses them (`not_replay`).
    pub fn is_playback(&self) -> bool {
        matches!(
            self,
            ClientMessage::Play {}
                | ClientMessage::Pause {}
                | ClientMessage::Seek(_)
                | ClientMessage::Speed(_)
        )
    }

    /// The control loop's request this message is (mode changes, reset, options), if it is one.
    pub fn request(&self) -> Option<Event> {
        match self {
            ClientMessage::CycleGroup {} => Some(Event::CycleGroup),
            ClientMessage::CycleTarget {} => Some(Event::CycleTarget),
            ClientMessage::Select(s) => Some(Event::Select {
                group: s.group,
                targets: s.targets.clone(),
            }),
            ClientMessage::Reset {} => Some(Event::Reset),
            ClientMessage::Options(o) => Some(Event::Frames {
                translation: o.translation_axes,
                rotation: o.rotation_axes,
            }),
            ClientMessage::Estop {} => Some(Event::Estop),
            ClientMessage::AnchorOdometry {} => Some(Event::AnchorOdometry),
            ClientMessage::Gripper(g) => Some(Event::Gripper {
                arm: g.arm.clone(),
                close: g.close,
            }),
            ClientMessage::Command(_)
            | ClientMessage::Ping(_)
            | ClientMessage::Claim(_)
            | ClientMessage::Release {}
            | ClientMessage::InputSource(_)
            | ClientMessage::Record(_)
            | ClientMessage::Play {}
            | ClientMessage::Pause {}
            | ClientMessage::Seek(_)
            | ClientMessage::Speed(_) => None,
        }
    }

    /// The value checks serde cannot make.
    fn check(&self) -> Result<(), ProtocolError> {
        match self {
            ClientMessage::Command(c) => {
                if c.t.is_some_and(|t| !t.is_finite()) {
                    return Err(ProtocolError::new(
                        "bad_value",
                        "`t` (the send time) must be a finite number of seconds",
                    ));
                }
                match c
                    .axes
                    .iter()
                    .enumerate()
                    .find(|(_, v)| !(v.is_finite() && v.abs() <= 1.0))
                {
                    Some((i, v)) => Err(ProtocolError::new(
                        "bad_value",
                        format!("axes[{i}] ({}) = {v} is outside [-1, 1]", AXIS_NAMES[i]),
                    )),
                    None => Ok(()),
                }
            }
            ClientMessage::Ping(Ping {
                t: Some(PingMark::Text(t)),
            }) if t.len() > MAX_PING_MARK => Err(ProtocolError::new(
                "bad_value",
                format!(
                    "a ping's `t` may be at most {MAX_PING_MARK} bytes of text; got {}",
                    t.len()
                ),
            )),
            ClientMessage::Gripper(g) if g.arm.len() > 100 => Err(ProtocolError::new(
                "bad_value",
                format!(
                    "`arm` is {} bytes long; a part id is at most 100",
                    g.arm.len()
                ),
            )),
            ClientMessage::Seek(Seek { time }) if !time.is_finite() => Err(ProtocolError::new(
                "bad_value",
                "`time` (where to seek) must be a finite number of seconds",
            )),
            ClientMessage::Speed(PlaybackSpeed { speed })
                if !(speed.is_finite()
                    && (MIN_PLAYBACK_SPEED..=MAX_PLAYBACK_SPEED).contains(speed)) =>
            {
                Err(ProtocolError::new(
                    "bad_value",
                    format!(
                        "`speed` = {speed} is outside [{MIN_PLAYBACK_SPEED}, {MAX_PLAYBACK_SPEED}] \
                         (times real time)"
                    ),
                ))
            }
            ClientMessage::Select(s) if s.targets.len() > MAX_SELECT_TARGETS => {
                Err(ProtocolError::new(
                    "bad_targets",
                    format!(
                        "at most {MAX_SELECT_TARGETS} targets; got {}",
                        s.targets.len()
                    ),
                ))
            }
            _ => Ok(()),
        }
    }
}

/// The refusal of a frame serde could not decode.
fn refusal(e: &serde_json::Error) -> ProtocolError {
    use serde_json::error::Category;
    let text = truncate(&e.to_string(), 300);
    match e.classify() {
        Category::Data if text.starts_with("unknown variant") => ProtocolError::new(
            "unknown_type",
            text.replacen("unknown variant", "unknown message type", 1),
        ),
        // The only fixed-length array of the protocol is a command's axes.
        Category::Data if text.starts_with("invalid length") => ProtocolError::new(
            "bad_value",
            format!("`axes` must hold 6 numbers [x, y, z, roll, pitch, yaw]: {text}"),
        ),
        Category::Data => ProtocolError::new("bad_message", text),
        Category::Syntax | Category::Eof | Category::Io => {
            ProtocolError::new("bad_message", format!("not valid JSON: {text}"))
        }
    }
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
        ClientMessage::decode(text).expect_err("refused").code
    }

    #[test]
    fn decodes_every_message() {
        let decode = ClientMessage::decode;
        assert_eq!(
            decode(r#"{"type":"command","seq":3,"axes":[0,0.5,-1,0,0,1],"deadman":true}"#),
            Ok(ClientMessage::Command(Command {
                seq: 3,
                axes: [0.0, 0.5, -1.0, 0.0, 0.0, 1.0],
                deadman: true,
                t: None,
            }))
        );
        assert!(matches!(
            decode(r#"{"type":"command","seq":3,"axes":[0,0,0,0,0,0],"deadman":false,"t":12.25}"#),
            Ok(ClientMessage::Command(Command {
                t: Some(12.25),
                deadman: false,
                ..
            }))
        ));
        assert_eq!(
            decode(r#"{"type":"cycle_group"}"#),
            Ok(ClientMessage::CycleGroup {})
        );
        assert_eq!(
            decode(r#"{"type":"select","group":4,"targets":["a.arm","b.arm"]}"#),
            Ok(ClientMessage::Select(Select {
                group: 4,
                targets: vec!["a.arm".into(), "b.arm".into()]
            }))
        );
        assert_eq!(
            decode(r#"{"type":"ping","t":12.5}"#),
            Ok(ClientMessage::Ping(Ping {
                t: Some(PingMark::Number(
                    serde_json::Number::from_f64(12.5).expect("finite")
                ))
            }))
        );
        assert!(matches!(
            decode(r#"{"type":"options","rotation_axes":"world"}"#),
            Ok(ClientMessage::Options(Options {
                translation_axes: None,
                rotation_axes: Some(AxesFrame::World)
            }))
        ));
        // What a client sends is what it decodes to, and back.
        for m in [
            ClientMessage::Estop {},
            ClientMessage::Claim(Claim {
                token: "x".into(),
                takeover: true,
            }),
            ClientMessage::InputSource(InputSourceChoice {
                source: InputSource::ServerGamepad,
            }),
        ] {
            let text = serde_json::to_string(&m).expect("json");
            assert!(
                text.contains(&format!("\"type\":\"{}\"", m.kind())),
                "{text}"
            );
            assert_eq!(decode(&text), Ok(m));
        }
    }

    #[test]
    fn refuses_bad_input_with_a_code() {
        assert_eq!(code("not json"), "bad_message");
        assert_eq!(code("[1,2]"), "bad_message");
        assert_eq!(code(r#"{"type":"fly"}"#), "unknown_type");
        assert_eq!(code(r#"{"type":3}"#), "bad_message");
        assert_eq!(code(r#"{"seq":3}"#), "bad_message");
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
        assert_eq!(code(r#"{"type":"estop","extra":1}"#), "bad_message");
        // Duplicate keys are refused, the type's above all: no message means two things.
        assert_eq!(
            code(r#"{"type":"command","seq":1,"seq":2,"axes":[0,0,0,0,0,0],"deadman":true}"#),
            "bad_message"
        );
        assert_eq!(code(r#"{"type":"estop","type":"reset"}"#), "bad_message");
        // A ping's mark is a number or a short string: nothing nested escapes the checks.
        assert_eq!(code(r#"{"type":"ping","t":{"a":1,"a":2}}"#), "bad_message");
        assert_eq!(code(r#"{"type":"ping","t":[1,2]}"#), "bad_message");
        assert_eq!(code(r#"{"type":"ping","t":1,"t":2}"#), "bad_message");
        assert_eq!(
            code(&format!(r#"{{"type":"ping","t":"{}"}}"#, "x".repeat(65))),
            "bad_value"
        );
        assert!(
            ClientMessage::decode(&format!(r#"{{"type":"ping","t":"{}"}}"#, "x".repeat(64)))
                .is_ok()
        );
        assert!(ClientMessage::decode(r#"{"type":"ping"}"#).is_ok());
        let msg = ClientMessage::decode(
            r#"{"type":"command","seq":1,"axes":[0,0,0,0,-2,0],"deadman":true}"#,
        )
        .expect_err("range")
        .message;
        assert!(msg.contains("pitch"), "{msg}");
        let unknown = ClientMessage::decode(r#"{"type":"fly"}"#).expect_err("unknown");
        assert!(
            unknown.message.contains("unknown message type `fly`")
                && unknown.message.contains("`command`"),
            "{}",
            unknown.message
        );
    }

    #[test]
    fn playback_controls_decode_and_are_checked() {
        assert_eq!(
            ClientMessage::decode(r#"{"type":"seek","time":12.5}"#),
            Ok(ClientMessage::Seek(Seek { time: 12.5 }))
        );
        assert_eq!(
            ClientMessage::decode(r#"{"type":"speed","speed":10}"#),
            Ok(ClientMessage::Speed(PlaybackSpeed { speed: 10.0 }))
        );
        assert_eq!(code(r#"{"type":"speed","speed":0.05}"#), "bad_value");
        assert_eq!(code(r#"{"type":"speed","speed":11}"#), "bad_value");
        assert_eq!(code(r#"{"type":"seek"}"#), "bad_message");
        assert_eq!(code(r#"{"type":"play","at":1}"#), "bad_message");
        for text in [r#"{"type":"play"}"#, r#"{"type":"pause"}"#] {
            let m = ClientMessage::decode(text).expect("valid");
            assert!(m.is_playback() && !m.needs_operator() && m.request().is_none());
        }
    }

    #[test]
    fn stops_are_recognised() {
        let stop = |t: &str| ClientMessage::decode(t).expect("valid").is_stop();
        assert!(stop(r#"{"type":"estop"}"#));
        assert!(stop(
            r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,0],"deadman":false}"#
        ));
        assert!(!stop(
            r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,0],"deadman":true}"#
        ));
        assert!(!stop(r#"{"type":"reset"}"#));
    }
}
