//! Fuzz-style property tests of the NatNet parser (`coop_teleop::natnet::wire`): every prefix
//! of every real capture and synthetic packet, random byte flips, random garbage and huge
//! counts. The parser must return `Ok` or `Err` and never panic, and no single allocation may
//! be far larger than the input (a bogus count must not reserve gigabytes). What does decode
//! must survive an encode/decode round trip unchanged.
//!
//! Allocation sizes are watched by a global allocator that records, per thread, the largest
//! single request while a parse runs.

use coop_teleop::natnet::encode;
use coop_teleop::natnet::wire::{self, Version};
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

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
fn exercise(bytes: &[u8]) {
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

fn fixtures() -> Vec<Vec<u8>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/natnet");
    let mut files = Vec::new();
    for dir in [
        "python_natnet/natnet3",
        "python_natnet/natnet2",
        "natnet-decode/natnet2",
    ] {
        let dir = root.join(dir);
        let entries = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("fixture folder {} missing: {e}", dir.display()));
        for entry in entries {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "bin") {
                files.push(std::fs::read(&path).expect("readable"));
            }
        }
    }
    assert!(
        files.len() >= 25,
        "expected the 25 fixture packets, found {}",
        files.len()
    );
    files
}

fn synthetic() -> Vec<Vec<u8>> {
    let mut packets = Vec::new();
    for v in [
        Version::new(3, 0),
        Version::new(4, 0),
        Version::new(4, 1),
        Version::new(4, 2),
    ] {
        packets.push(encode::frame(&encode::sample_frame(3, v), v).expect("frame"));
        packets.push(encode::model_defs(&encode::sample_model_defs(v), v).expect("defs"));
    }
    packets
}

fn all_packets() -> Vec<Vec<u8>> {
    let mut p = fixtures();
    p.extend(synthetic());
    p
}

/// Every prefix of every packet, as a datagram and as a payload.
#[test]
fn every_prefix_of_every_packet() {
    for packet in all_packets() {
        for cut in 0..=packet.len() {
            exercise(&packet[..cut]);
            if cut >= 4 {
                exercise(&packet[4..cut]);
            }
        }
    }
}

/// Every position of every payload overwritten with a huge, negative or off-by-one count.
#[test]
fn huge_counts_everywhere() {
    for packet in all_packets() {
        let payload = &packet[4..];
        let values = [
            i32::MAX,
            i32::MIN,
            -1,
            1 << 30,
            0xFFFF,
            payload.len() as i32,
            payload.len() as i32 + 1,
        ];
        for at in 0..payload.len().saturating_sub(3) {
            for v in values {
                let mut p = payload.to_vec();
                p[at..at + 4].copy_from_slice(&v.to_le_bytes());
                exercise(&p);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Random bytes flipped in real and synthetic packets.
    #[test]
    fn byte_flips(
        which in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 1..8),
    ) {
        let packets = all_packets();
        let mut packet = which.get(&packets).clone();
        for (at, mask) in flips {
            let i = at.index(packet.len());
            packet[i] ^= mask;
        }
        exercise(&packet);
        exercise(&packet[4.min(packet.len())..]);
    }

    /// Random garbage of every length, with a plausible header or none.
    #[test]
    fn garbage(bytes in prop::collection::vec(any::<u8>(), 0..2048), id in 0u16..16) {
        exercise(&bytes);
        let mut packet = id.to_le_bytes().to_vec();
        packet.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
        packet.extend_from_slice(&bytes);
        exercise(&packet);
    }

    /// Garbage built from plausible pieces: small counts, zeros, NUL-terminated names.
    #[test]
    fn structured_garbage(
        pieces in prop::collection::vec(
            prop_oneof![
                (0i32..4).prop_map(|n| n.to_le_bytes().to_vec()),
                Just(vec![0u8; 4]),
                Just(b"name\0".to_vec()),
                any::<[u8; 4]>().prop_map(|b| b.to_vec()),
                any::<f32>().prop_map(|f| f.to_le_bytes().to_vec()),
            ],
            0..120,
        ),
    ) {
        let bytes: Vec<u8> = pieces.concat();
        exercise(&bytes);
    }
}
