//! Ways in for the fuzz targets in `fuzz/` (cargo feature `fuzzing`, off by default; only
//! `fuzz/Cargo.toml` enables it) to the decoders of untrusted input that are crate-private:
//! the rosbridge frame and message parsers of [`crate::ros`], and what the Foxglove feed makes
//! of a client's frames ([`crate::foxglove`]). Each is the function the adapter
//! calls, unchanged, with its error as the text the adapter logs. Not an API: hidden from the
//! docs, and it changes with the code it wraps.

use crate::geometry::{BaseVelocity, Iso};
use crate::ros::protocol;
use serde_json::Value;

/// Largest rosbridge frame [`rosbridge_incoming`] parses, bytes.
pub const ROSBRIDGE_MAX_INCOMING_BYTES: usize = protocol::MAX_INCOMING_BYTES;

/// One text frame from a rosbridge server: `Some((topic, msg))` for a `publish` op (`msg` still
/// untyped), `None` for a `status`, a service response or any other op.
pub fn rosbridge_incoming(text: &str) -> Result<Option<(String, Value)>, String> {
    match protocol::parse_incoming(text) {
        Ok(protocol::Incoming::Publish { topic, msg }) => Ok(Some((topic, msg))),
        Ok(
            protocol::Incoming::Status { .. }
            | protocol::Incoming::ServiceResponse { .. }
            | protocol::Incoming::Other { .. },
        ) => Ok(None),
        Err(e) => Err(e.to_string()),
    }
}

/// A geometry_msgs/PoseStamped: its `header.frame_id` and its pose.
pub fn rosbridge_pose_stamped(msg: &Value) -> Result<(String, Iso), String> {
    protocol::parse_pose_stamped(msg)
        .map(|m| (m.frame_id, m.pose))
        .map_err(|e| e.to_string())
}

/// A nav_msgs/Odometry: its pose and its planar body velocity.
pub fn rosbridge_odometry(msg: &Value) -> Result<(Iso, BaseVelocity), String> {
    protocol::parse_odometry(msg)
        .map(|m| (m.pose, m.velocity))
        .map_err(|e| e.to_string())
}

/// Frames a Foxglove feed client sends (`(binary, bytes)`; text frames are read as UTF-8 with
/// invalid sequences replaced, as no WebSocket text frame can hold them), applied in turn to
/// one fresh client as the feed applies them: the status frames it answers with (JSON text)
/// and, after each frame, the client's subscriptions per channel.
pub fn foxglove_client(frames: &[(bool, &[u8])]) -> Vec<(Vec<String>, Vec<Option<u32>>)> {
    use crate::foxglove::{hub::Hub, session, wire};
    let hub = Hub::default();
    let (client, _queue) = hub.join();
    frames
        .iter()
        .map(|(binary, bytes)| {
            let op = if *binary {
                Ok(wire::decode_binary(bytes))
            } else {
                wire::decode_text(&String::from_utf8_lossy(bytes))
            };
            let replies = session::apply(&client, op)
                .into_iter()
                .map(|(level, message)| wire::status(level, message))
                .collect();
            (replies, client.subscriptions().to_vec())
        })
        .collect()
}
