//! What the live Foxglove feed makes of a client's frames (`coop_teleop::fuzzing`, feature
//! `fuzzing`): the input is split at 0xFF bytes into frames, a frame starting with 0xFE is
//! binary (the rest of it), any other is text, and they are applied in turn to one client.
//!
//! Beyond "no panic": every reply is a JSON `status` of level 1 or 2 with a message; no two
//! channels share a subscription id; a frame that is not a well-formed `subscribe` or
//! `unsubscribe` (any binary frame, any other op) changes no subscription and is answered with
//! an error, so the read-only feed never takes anything else.

#![no_main]

use coop_teleop::fuzzing::foxglove_client;
use libfuzzer_sys::fuzz_target;
use serde_json::Value;

fuzz_target!(|data: &[u8]| {
    let frames: Vec<(bool, &[u8])> = data
        .split(|b| *b == 0xFF)
        .take(64)
        .map(|f| match f.split_first() {
            Some((0xFE, rest)) => (true, rest),
            _ => (false, f),
        })
        .collect();
    let results = foxglove_client(&frames);
    let mut before = vec![None; 4];
    for ((binary, bytes), (replies, after)) in frames.iter().zip(&results) {
        for r in replies {
            let v: Value = serde_json::from_str(r).expect("a reply is JSON");
            assert_eq!(v["op"], "status", "{r}");
            assert!(matches!(v["level"].as_u64(), Some(1 | 2)), "{r}");
            assert!(v["message"].as_str().is_some_and(|m| !m.is_empty()), "{r}");
        }
        let ids: Vec<u32> = after.iter().flatten().copied().collect();
        let mut distinct = ids.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(
            distinct.len(),
            ids.len(),
            "a subscription id on two channels: {after:?}"
        );
        let op = (!binary)
            .then(|| serde_json::from_str::<Value>(&String::from_utf8_lossy(bytes)).ok())
            .flatten()
            .and_then(|v| v.get("op").and_then(Value::as_str).map(str::to_string));
        let may_change = matches!(op.as_deref(), Some("subscribe" | "unsubscribe"));
        if !may_change {
            assert_eq!(
                &before, after,
                "a frame that is no (un)subscription changed them"
            );
            assert!(!replies.is_empty(), "a refused frame gets an error");
        }
        before.clone_from(after);
    }
});
