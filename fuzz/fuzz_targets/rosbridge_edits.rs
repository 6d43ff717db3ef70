//! The rosbridge decoders on valid frames with a few edits the input chooses: a PoseStamped
//! (ROS 1 or ROS 2 header) or an Odometry in a `publish` op, with values replaced by edge
//! numbers (subnormals, 1e154 whose square overflows, 1e308, integer limits), any `f64`,
//! other types or other values of the frame, or keys removed (`coop_teleop_fuzz::edit_json`).
//! Raw text fuzzing (`rosbridge_incoming`) rarely turns a number of a valid message into such
//! a value; this target does it on every input. Properties: `check_rosbridge`.

#![no_main]

use arbitrary::{Result, Unstructured};
use coop_teleop_fuzz::{check_rosbridge, edit_json};
use libfuzzer_sys::fuzz_target;
use serde_json::{Value, json};

fn frame(u: &mut Unstructured<'_>) -> Result<Value> {
    let stamp = match u.arbitrary()? {
        true => json!({"secs": 1_700_000_000u32, "nsecs": 250_000_000u32}),
        false => json!({"sec": 1_700_000_000u32, "nanosec": 250_000_000u32}),
    };
    let header = json!({"seq": 4, "stamp": stamp, "frame_id": "world"});
    let pose = json!({
        "position": {"x": 1.0, "y": -0.5, "z": 0.25},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.38268343236, "w": 0.92387953251},
    });
    let msg = match u.arbitrary()? {
        true => json!({"header": header, "pose": pose}),
        false => json!({
            "header": header,
            "child_frame_id": "base_link",
            "pose": {"pose": pose, "covariance": vec![0.0; 36]},
            "twist": {"twist": {"linear": {"x": 0.5, "y": 0.1, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": -0.3}},
                      "covariance": vec![0.0; 36]},
        }),
    };
    let mut frame = json!({"op": "publish", "topic": "/dingo/pose", "msg": msg});
    for _ in 0..u.int_in_range(1..=4)? {
        edit_json(&mut frame, u)?;
    }
    Ok(frame)
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    if let Ok(frame) = frame(&mut u) {
        check_rosbridge(&frame.to_string());
    }
});
