//! `ClientMessage::decode`, the decoder of every text frame a browser sends, on any text (the
//! bytes read as UTF-8, invalid sequences replaced: a WebSocket text frame is UTF-8).
//!
//! Beyond "no panic": a decoded message satisfies every check the desk and the loop rely on
//! (a command has six finite axes in [−1, 1] and a finite send time; a select lists at most
//! `MAX_SELECT_TARGETS`), it encodes to JSON of its own `type` that decodes again to the same
//! message, and a refusal has one of the protocol's codes, a non-empty message of bounded
//! length whatever the input's, and an `error` frame that is valid JSON.

#![no_main]

use coop_teleop::protocol::client::MAX_SELECT_TARGETS;
use coop_teleop::protocol::{ClientMessage, ProtocolError};
use coop_teleop_fuzz::json_close;
use libfuzzer_sys::fuzz_target;
use serde_json::Value;

/// The codes `decode` may refuse with.
const CODES: [&str; 4] = ["bad_message", "unknown_type", "bad_value", "bad_targets"];

/// Longest refusal message: serde's text is cut at 300 characters, plus a fixed prefix.
const MAX_MESSAGE_CHARS: usize = 400;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match ClientMessage::decode(&text) {
        Ok(message) => accepted(&message),
        Err(e) => refused(&e),
    }
});

fn accepted(message: &ClientMessage) {
    checked(message);
    // Exercised for panics only: what the desk asks of every message.
    let _ = (
        message.is_stop(),
        message.needs_operator(),
        message.request(),
    );
    let json = serde_json::to_string(message).expect("a decoded message encodes");
    let tag = format!("\"type\":\"{}\"", message.kind());
    assert!(json.contains(&tag), "{json} lacks {tag}");
    let again = ClientMessage::decode(&json)
        .unwrap_or_else(|e| panic!("own encoding {json} refused: {} {}", e.code, e.message));
    // serde_json's default float parsing is not exact to the last bit: compare through JSON
    // values with a tolerance of a few ulps.
    let (a, b) = (
        serde_json::to_value(message).expect("value"),
        serde_json::to_value(&again).expect("value"),
    );
    assert!(json_close(&a, &b), "round trip changed {a} into {b}");
}

/// The value checks every accepted message satisfies.
fn checked(message: &ClientMessage) {
    match message {
        ClientMessage::Command(c) => {
            assert!(
                c.axes.iter().all(|v| v.is_finite() && v.abs() <= 1.0),
                "accepted axes {:?}",
                c.axes
            );
            assert!(c.t.is_none_or(f64::is_finite), "accepted t {:?}", c.t);
        }
        ClientMessage::Select(s) => assert!(
            s.targets.len() <= MAX_SELECT_TARGETS,
            "accepted {} targets",
            s.targets.len()
        ),
        _ => {}
    }
}

fn refused(e: &ProtocolError) {
    assert!(CODES.contains(&e.code), "unknown code {}", e.code);
    assert!(!e.message.trim().is_empty(), "empty message for {}", e.code);
    let chars = e.message.chars().count();
    assert!(
        chars <= MAX_MESSAGE_CHARS,
        "a {chars}-character refusal: {}",
        e.message
    );
    let frame: Value = serde_json::from_str(&e.to_json()).expect("the error frame is JSON");
    assert_eq!(frame["type"], "error");
    assert_eq!(frame["code"], e.code);
}
