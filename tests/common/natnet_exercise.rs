//! Decoding one input every way the NatNet parser (`coop_teleop::natnet::wire`) offers, with
//! what must hold: no panic, no single allocation far larger than the input (a bogus count must
//! not reserve gigabytes), and what decodes as a 3.x or 4.x frame or model definitions survives
//! an encode/decode round trip unchanged. Shared by `tests/natnet_fuzz.rs` and the
//! `natnet_packet` fuzz target (`fuzz/`), which include this file as a module.
//!
//! Allocation sizes are watched by a global allocator that records, per thread, the largest
//! single request while a parse runs; including this file installs it.

use coop_teleop::natnet::encode;
use coop_teleop::natnet::wire::{self, Version};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, recording the largest request of the current thread.
struct Watched;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
}

// SAFETY: every call is forwarded unchanged to `System`; `note` only touches a const-initialised
// thread-local `Cell<usize>` (no allocation, no destructor).
unsafe impl GlobalAlloc for Watched {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: same contract as ours.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Watched = Watched;

/// Versions to decode with: one of each frame and model-definition layout, the newest known,
/// and unsupported ones (refused up front).
const VERSIONS: [Version; 14] = [
    Version::new(2, 0),
    Version::new(2, 1),
    Version::new(2, 3),
    Version::new(2, 5),
    Version::new(2, 6),
    Version::new(2, 7),
    Version::new(2, 9),
    Version::new(2, 11),
    Version::new(3, 0),
    Version::new(4, 0),
    Version::new(4, 1),
    Version::new(4, 2),
    Version::new(4, 3),
    Version::new(5, 0),
];

/// Largest single allocation allowed while decoding `len` bytes: in proportion to the input,
/// plus room for error messages (version inference names the failure of each of 9 layouts).
fn allowance(len: usize) -> usize {
    32 * len + 16 * 1024
}

/// Decodes `bytes` every way there is; checks allocation sizes and round trips.
pub fn exercise(bytes: &[u8]) {
    let before = LARGEST.with(|l| l.replace(0));
    let _ = wire::parse_message(bytes, None);
    let _ = wire::parse_sender(bytes);
    let _ = wire::parse_server_info(bytes);
    let _ = wire::infer_frame(bytes, None);
    let _ = wire::infer_model_defs(bytes);
    let mut decoded = Vec::new();
    for v in VERSIONS {
        let _ = wire::parse_message(bytes, Some(v));
        if let Ok(f) = wire::parse_frame(bytes, v) {
            decoded.push((v, Some(f), None));
        }
        if let Ok(d) = wire::parse_model_defs(bytes, v) {
            decoded.push((v, None, Some(d)));
        }
    }
    let largest = LARGEST.with(|l| l.replace(before));
    assert!(
        largest <= allowance(bytes.len()),
        "decoding {} bytes allocated {largest} bytes at once",
        bytes.len()
    );
    for (v, frame, defs) in decoded {
        if !(v.at_least(3, 0) && v.major == 4 || v.major == 3) {
            continue;
        }
        // (Debug form so NaNs compare equal.)
        if let Some(f) = frame {
            let packet = encode::frame(&f, v).expect("a decoded frame re-encodes");
            let back = wire::parse_frame(&packet[4..], v).expect("and decodes again");
            assert_eq!(
                format!("{back:?}"),
                format!("{f:?}"),
                "frame round trip as {v}"
            );
        }
        if let Some(d) = defs {
            // Names may hold U+FFFD from invalid UTF-8; still encodable (no NUL).
            let packet = encode::model_defs(&d, v).expect("decoded definitions re-encode");
            let back = wire::parse_model_defs(&packet[4..], v).expect("and decode again");
            assert_eq!(
                format!("{back:?}"),
                format!("{d:?}"),
                "definitions round trip as {v}"
            );
        }
    }
}
