//! The Foxglove WebSocket protocol's frames (subprotocol `foxglove.websocket.v1`, also offered
//! under its newer name `foxglove.sdk.v1`): what the feed sends (`serverInfo`, `advertise`,
//! `status`, binary message data) and what it makes of a client's frames. Pure: no I/O.
//!
//! The feed is read-only, so of the client's operations only `subscribe` and `unsubscribe` are
//! taken; everything else a client may send (`advertise`, binary message data, parameters,
//! service calls, the connection graph, assets) is [`ClientOp::Refused`] with the name of what
//! was asked, and the session answers it with a status error.

use serde::Serialize;
use std::collections::BTreeMap;

/// The subprotocol of the specification.
pub(crate) const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The same protocol under the name current Foxglove software offers (preferred when offered).
pub(crate) const SUBPROTOCOL_SDK: &str = "foxglove.sdk.v1";

/// The subprotocol to answer a handshake that offers `offered` (the values of every
/// `Sec-WebSocket-Protocol` header), or `None` when it offers neither.
pub(crate) fn choose_subprotocol<'a>(
    offered: impl IntoIterator<Item = &'a str>,
) -> Option<&'static str> {
    let names: Vec<&str> = offered
        .into_iter()
        .flat_map(|h| h.split(','))
        .map(str::trim)
        .collect();
    [SUBPROTOCOL_SDK, SUBPROTOCOL]
        .into_iter()
        .find(|p| names.contains(p))
}

/// Status levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Level {
    /// Something the client may want to know.
    Warning = 1,
    /// A refused request.
    Error = 2,
}

/// A channel as `advertise` announces it.
#[derive(Clone, Debug, Serialize)]
#[serde(rename_all = "camelCase")]
pub(crate) struct Advertised {
    /// The channel id (1-based).
    pub(crate) id: u32,
    /// Its topic.
    pub(crate) topic: String,
    /// The messages' encoding.
    pub(crate) encoding: String,
    /// The schema's name.
    pub(crate) schema_name: String,
    /// The schema's text.
    pub(crate) schema: String,
    /// How the schema is written.
    pub(crate) schema_encoding: String,
}

/// A JSON frame the feed sends.
#[derive(Debug, Serialize)]
#[serde(tag = "op", rename_all = "camelCase", rename_all_fields = "camelCase")]
pub(crate) enum ServerOp<'a> {
    /// The first frame: who we are and what we can (nothing optional: read-only).
    ServerInfo {
        name: &'a str,
        capabilities: [&'static str; 0],
        supported_encodings: [&'static str; 0],
        metadata: BTreeMap<&'static str, String>,
        session_id: &'a str,
    },
    /// The channels.
    Advertise { channels: &'a [Advertised] },
    /// A status message.
    Status { level: u8, message: String },
}

impl ServerOp<'_> {
    /// The frame's text.
    pub(crate) fn to_json(&self) -> String {
        // Serialising these types cannot fail (string keys, no floats).
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// A status frame.
pub(crate) fn status(level: Level, message: String) -> String {
    ServerOp::Status {
        level: level as u8,
        message,
    }
    .to_json()
}

/// A binary message-data frame: opcode 1, the subscription id, the log time in nanoseconds
/// (both little-endian), the payload.
pub(crate) fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(1);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_time_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// A console time (seconds) as a log time (nanoseconds), as the recording writes it.
pub(crate) fn log_time_ns(time: f64) -> u64 {
    (time.max(0.0) * 1e9) as u64
}

/// What a client's frame asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum ClientOp {
    /// Start streaming: (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    /// Stop streaming these subscriptions.
    Unsubscribe(Vec<u32>),
    /// Something a read-only feed does not do: what it was.
    Refused(String),
}

/// Why a client's frame means nothing.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum WireError {
    /// Not JSON, or not an object with a string `op`.
    #[error("not a JSON object with an `op`: {0}")]
    NotAnOp(String),
    /// An `op` nobody knows.
    #[error("unknown op `{0}`")]
    UnknownOp(String),
    /// A known op with a field missing or of the wrong type.
    #[error("`{op}`: {what}")]
    Field {
        /// The op.
        op: &'static str,
        /// What is wrong.
        what: String,
    },
}

/// Client ops a read-only feed refuses, by the capability they would need.
const REFUSED_OPS: [(&str, &str); 11] = [
    ("advertise", "clientPublish"),
    ("unadvertise", "clientPublish"),
    ("getParameters", "parameters"),
    ("setParameters", "parameters"),
    ("subscribeParameterUpdates", "parametersSubscribe"),
    ("unsubscribeParameterUpdates", "parametersSubscribe"),
    ("subscribeConnectionGraph", "connectionGraph"),
    ("unsubscribeConnectionGraph", "connectionGraph"),
    ("fetchAsset", "assets"),
    ("callService", "services"),
    ("playbackControl", "playbackControl"),
];

/// A client's text frame.
pub(crate) fn decode_text(text: &str) -> Result<ClientOp, WireError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| WireError::NotAnOp(e.to_string()))?;
    let op = value
        .get("op")
        .and_then(|o| o.as_str())
        .ok_or_else(|| WireError::NotAnOp("no string `op`".into()))?;
    match op {
        "subscribe" => {
            let list = array(&value, "subscribe", "subscriptions")?;
            let mut pairs = Vec::with_capacity(list.len());
            for s in list {
                pairs.push((
                    number(s, "subscribe", "subscriptions[].id")?,
                    number(s, "subscribe", "subscriptions[].channelId")?,
                ));
            }
            Ok(ClientOp::Subscribe(pairs))
        }
        "unsubscribe" => {
            let list = array(&value, "unsubscribe", "subscriptionIds")?;
            list.iter()
                .map(|v| u32_of(v, "unsubscribe", "subscriptionIds[]"))
                .collect::<Result<_, _>>()
                .map(ClientOp::Unsubscribe)
        }
        other => match REFUSED_OPS.iter().find(|(name, _)| *name == other) {
            Some((name, capability)) => Ok(ClientOp::Refused(format!(
                "`{name}` (it needs the `{capability}` capability, which this feed does not announce)"
            ))),
            None => Err(WireError::UnknownOp(other.chars().take(40).collect())),
        },
    }
}

/// A client's binary frame: always refused (client message data or a service call).
pub(crate) fn decode_binary(frame: &[u8]) -> ClientOp {
    ClientOp::Refused(match frame.first() {
        Some(1) => "client message data (publishing needs the `clientPublish` capability, \
                    which this feed does not announce)"
            .into(),
        Some(2) => "a service call (this feed offers no services)".into(),
        Some(op) => format!("binary opcode {op}"),
        None => "an empty binary frame".into(),
    })
}

fn array<'a>(
    v: &'a serde_json::Value,
    op: &'static str,
    field: &str,
) -> Result<&'a Vec<serde_json::Value>, WireError> {
    v.get(field)
        .and_then(|a| a.as_array())
        .ok_or_else(|| WireError::Field {
            op,
            what: format!("`{field}` must be an array"),
        })
}

fn number(v: &serde_json::Value, op: &'static str, path: &str) -> Result<u32, WireError> {
    let key = path.rsplit('.').next().unwrap_or(path);
    u32_of(v.get(key).unwrap_or(&serde_json::Value::Null), op, path)
}

fn u32_of(v: &serde_json::Value, op: &'static str, path: &str) -> Result<u32, WireError> {
    v.as_u64()
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| WireError::Field {
            op,
            what: format!("`{path}` must be an integer from 0 to 4294967295"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newer_name_is_preferred_and_nothing_else_is_taken() {
        assert_eq!(
            choose_subprotocol(["foxglove.websocket.v1, foxglove.sdk.v1"]),
            Some(SUBPROTOCOL_SDK)
        );
        assert_eq!(
            choose_subprotocol(["x", " foxglove.websocket.v1"]),
            Some(SUBPROTOCOL)
        );
        assert_eq!(choose_subprotocol(["foxglove.websocket.v2"]), None);
        assert_eq!(choose_subprotocol([]), None);
    }

    #[test]
    fn message_data_is_opcode_subscription_time_payload() {
        let f = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        assert_eq!(f[0], 1);
        assert_eq!(u32::from_le_bytes(f[1..5].try_into().unwrap()), 0x0102_0304);
        assert_eq!(
            u64::from_le_bytes(f[5..13].try_into().unwrap()),
            0x1122_3344_5566_7788
        );
        assert_eq!(&f[13..], b"{}");
        assert_eq!(log_time_ns(1.5), 1_500_000_000);
        assert_eq!(log_time_ns(-1.0), 0);
    }

    #[test]
    fn subscribe_and_unsubscribe_decode() {
        let s = decode_text(
            r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":7,"channelId":1}]}"#,
        );
        assert_eq!(s, Ok(ClientOp::Subscribe(vec![(0, 3), (7, 1)])));
        let u = decode_text(r#"{"op":"unsubscribe","subscriptionIds":[0,7]}"#);
        assert_eq!(u, Ok(ClientOp::Unsubscribe(vec![0, 7])));
    }

    #[test]
    fn malformed_frames_say_what_is_wrong() {
        for (text, says) in [
            ("nope", "not a JSON object"),
            (r#"{"op":3}"#, "no string `op`"),
            (r#"{"op":"jump"}"#, "unknown op `jump`"),
            (r#"{"op":"subscribe"}"#, "`subscriptions` must be an array"),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#,
                "`subscriptions[].id` must be an integer",
            ),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":1}]}"#,
                "`subscriptions[].channelId` must be an integer",
            ),
            (
                r#"{"op":"unsubscribe","subscriptionIds":[4294967296]}"#,
                "`subscriptionIds[]` must be an integer",
            ),
        ] {
            let e = decode_text(text).expect_err(text).to_string();
            assert!(e.contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn publishing_parameters_and_services_are_refused_by_name() {
        let a = decode_text(r#"{"op":"advertise","channels":[]}"#);
        assert!(
            matches!(&a, Ok(ClientOp::Refused(w)) if w.contains("advertise") && w.contains("clientPublish")),
            "{a:?}"
        );
        let p = decode_text(r#"{"op":"setParameters","parameters":[]}"#);
        assert!(matches!(&p, Ok(ClientOp::Refused(w)) if w.contains("parameters")));
        assert!(
            matches!(decode_binary(&[1, 0, 0, 0, 0, 9]), ClientOp::Refused(w) if w.contains("clientPublish"))
        );
        assert!(matches!(decode_binary(&[2]), ClientOp::Refused(w) if w.contains("service")));
        assert!(matches!(decode_binary(&[]), ClientOp::Refused(_)));
    }

    #[test]
    fn server_info_announces_no_capability() {
        let info = ServerOp::ServerInfo {
            name: "n",
            capabilities: [],
            supported_encodings: [],
            metadata: BTreeMap::new(),
            session_id: "1",
        }
        .to_json();
        let v: serde_json::Value = serde_json::from_str(&info).unwrap();
        assert_eq!(v["op"], "serverInfo");
        assert_eq!(v["capabilities"], serde_json::json!([]));
        assert_eq!(v["sessionId"], "1");
        let s: serde_json::Value =
            serde_json::from_str(&status(Level::Error, "no".into())).unwrap();
        assert_eq!(
            (s["op"].as_str(), s["level"].as_u64()),
            (Some("status"), Some(2))
        );
    }
}
