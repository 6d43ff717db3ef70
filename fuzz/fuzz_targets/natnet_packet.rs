//! The NatNet parser on any datagram: `wire::parse_message` with every known bitstream version
//! (and none: inferred), the frame and model-definition parsers with every version, the
//! CONNECT and SERVERINFO parsers — on the input as a datagram and, after its 4-byte header,
//! as a payload. Seeds: the real Motive captures of `tests/fixtures/natnet/` and synthetic 4.x
//! packets (`fuzz/corpus/natnet_packet/`).
//!
//! What must hold is `tests/common/natnet_exercise.rs`, shared with `tests/natnet_fuzz.rs`: no
//! panic, no single allocation far larger than the input, and an encode/decode round trip of
//! every 3.x/4.x frame and model definitions that decode.

#![no_main]

#[path = "../../tests/common/natnet_exercise.rs"]
mod natnet_exercise;

use libfuzzer_sys::fuzz_target;
use natnet_exercise::exercise;

fuzz_target!(|data: &[u8]| {
    exercise(data);
    if let Some(payload) = data.get(4..) {
        exercise(payload);
    }
});
