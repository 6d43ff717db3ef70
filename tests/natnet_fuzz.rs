//! Fuzz-style property tests of the NatNet parser (`coop_teleop::natnet::wire`): every prefix
//! of every real capture and synthetic packet, random byte flips, random garbage and huge
//! counts. The parser must return `Ok` or `Err` and never panic, and no single allocation may
//! be far larger than the input (a bogus count must not reserve gigabytes). What does decode
//! must survive an encode/decode round trip unchanged.
//!
//! What is checked of each input, allocation sizes included, is `common/natnet_exercise.rs`,
//! which the `natnet_packet` fuzz target (`fuzz/`) shares.

#[path = "common/natnet_exercise.rs"]
mod natnet_exercise;

use coop_teleop::natnet::encode;
use coop_teleop::natnet::wire::Version;
use natnet_exercise::exercise;
use proptest::prelude::*;
use std::path::PathBuf;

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
