//! Unit tests of the NatNet parser against the real Motive captures in
//! `tests/fixtures/natnet/` (expected values from its PROVENANCE.md and the format reference).

use super::model_defs::implausibility;
use super::*;
use std::net::Ipv4Addr;
use std::path::PathBuf;

/// Reads a fixture; a missing file fails the test (the copies live in the repository).
fn fixture(rel: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/natnet")
        .join(rel);
    std::fs::read(&path).unwrap_or_else(|e| panic!("fixture {} missing: {e}", path.display()))
}

fn v3(name: &str) -> Vec<u8> {
    fixture(&format!("python_natnet/natnet3/{name}"))
}

fn v2(name: &str) -> Vec<u8> {
    fixture(&format!("python_natnet/natnet2/{name}"))
}

fn nd(name: &str) -> Vec<u8> {
    fixture(&format!("natnet-decode/natnet2/{name}"))
}

fn payload(bytes: &[u8]) -> &[u8] {
    split_packet(bytes).expect("header").payload
}

fn frame_as(bytes: &[u8], version: Version) -> Frame {
    match parse_message(bytes, Some(version)) {
        Ok(Message::Frame { frame, .. }) => *frame,
        other => panic!("not a frame: {other:?}"),
    }
}

fn defs_as(bytes: &[u8], version: Version) -> ModelDefs {
    match parse_message(bytes, Some(version)) {
        Ok(Message::ModelDef { defs, .. }) => defs,
        other => panic!("not model definitions: {other:?}"),
    }
}

/// Marker set descriptions as (name, number of markers).
fn set_sizes(d: &ModelDefs) -> Vec<(&str, usize)> {
    d.descriptions
        .iter()
        .filter_map(|d| match d {
            DataDescription::MarkerSet(m) => Some((m.name.as_str(), m.markers.len())),
            _ => None,
        })
        .collect()
}

/// A frame's marker sets as (name, number of markers).
fn frame_set_sizes(f: &Frame) -> Vec<(&str, usize)> {
    f.marker_sets
        .iter()
        .map(|s| (s.name.as_str(), s.markers.len()))
        .collect()
}

fn close(a: f32, b: f64, tol: f64) -> bool {
    (f64::from(a) - b).abs() <= tol
}

const V3: Version = Version::new(3, 0);

#[test]
fn serverinfo_v3() {
    let bytes = v3("serverinfo_packet_v3.bin");
    assert_eq!(payload(&bytes).len(), SERVERINFO_LEN);
    let Ok(Message::ServerInfo(info)) = parse_message(&bytes, None) else {
        panic!("not server info");
    };
    assert_eq!(info.app_name, "Motive");
    assert_eq!(info.app_version, [2, 1, 0, 0]);
    assert_eq!(info.natnet_version, [3, 0, 0, 0]);
    assert_eq!(info.bitstream(), V3);
    let c = info.connection.expect("3.0 form");
    assert_eq!(c.clock_hz, 3_312_787);
    assert_eq!(c.data_port, 1511);
    assert!(c.multicast);
    assert_eq!(c.multicast_group, Ipv4Addr::new(239, 255, 42, 99));
    assert_eq!(info.clock_hz(), Some(3_312_787));
}

#[test]
fn serverinfo_v2_legacy_form() {
    let bytes = v2("serverinfo_packet_v2.bin");
    assert_eq!(payload(&bytes).len(), SERVERINFO_LEGACY_LEN);
    let info = parse_server_info(payload(&bytes)).expect("decodes");
    assert_eq!(info.app_name, "Motive");
    assert_eq!(info.app_version, [1, 10, 0, 0]);
    assert_eq!(info.natnet_version, [2, 10, 0, 0]);
    assert_eq!(info.connection, None);
    assert_eq!(info.clock_hz(), None);
    // natnet-decode's "000" files are SERVERINFO too, named NatNetLib.
    for (file, version) in [
        ("frame-motive-1.5.0-000.bin", [2, 5, 0, 0]),
        ("frame-motive-1.7.2-000.bin", [2, 7, 0, 0]),
        ("frame-motive-1.9.0-000.bin", [2, 9, 0, 0]),
    ] {
        let Ok(Message::ServerInfo(info)) = parse_message(&nd(file), None) else {
            panic!("{file}: not server info");
        };
        assert_eq!(info.app_name, "NatNetLib", "{file}");
        assert_eq!((info.app_version, info.natnet_version), (version, version));
    }
}

#[test]
fn connect_discovery_and_small_messages() {
    for (bytes, discovery) in [
        (v3("connect_packet_v3.bin"), false),
        (v3("discovery_packet_v3.bin"), true),
    ] {
        assert_eq!(payload(&bytes).len(), 264);
        let sender = match parse_message(&bytes, None).expect("decodes") {
            Message::Connect(s) if !discovery => s,
            Message::Discovery(s) if discovery => s,
            other => panic!("wrong message {other:?}"),
        };
        assert_eq!(sender.app_name, "NatNetLib");
        assert_eq!(sender.app_version, [3, 0, 0, 0]);
        assert_eq!(sender.natnet_version, [3, 0, 0, 0]);
        assert_eq!(sender.options, None);
    }
    let Ok(Message::Connect(s)) = parse_message(&v2("connect_packet_v2.bin"), None) else {
        panic!("connect v2");
    };
    assert_eq!(
        (s.app_name.as_str(), s.app_version, s.natnet_version),
        ("NatNetLib", [2, 10, 0, 0], [2, 10, 0, 0])
    );
    assert_eq!(
        parse_message(&v3("echorequest_packet_v3.bin"), None),
        Ok(Message::EchoRequest(278_554_190))
    );
    assert_eq!(
        parse_message(&v3("echoresponse_packet_v3.bin"), None),
        Ok(Message::EchoResponse {
            client: 278_554_190,
            server_ticks: 1_416_498_545_924
        })
    );
    for bytes in [
        v3("requestmodeldef_packet_v3.bin"),
        v2("requestmodeldef_packet_v2.bin"),
    ] {
        assert_eq!(bytes.len(), 4);
        assert_eq!(parse_message(&bytes, None), Ok(Message::RequestModelDef));
    }
}

#[test]
fn mocap_frame_v3() {
    let bytes = v3("mocapframe_packet_v3.bin");
    assert_eq!(bytes.len(), 336);
    assert_eq!(payload(&bytes).len(), 332);
    let f = frame_as(&bytes, V3);
    assert_eq!(f.frame_number, 162_734);
    assert!(f.marker_sets.is_empty());
    assert_eq!(f.other_markers.len(), 5);
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = &f.rigid_bodies[0];
    assert_eq!(rb.id, 2);
    for (got, want) in rb.position.iter().zip([0.17445, 1.44713, -0.73430]) {
        assert!(close(*got, want, 5e-6), "{:?}", rb.position);
    }
    for (got, want) in rb
        .orientation
        .iter()
        .zip([-0.05459, 0.50995, 0.04370, -0.85736])
    {
        assert!(close(*got, want, 5e-6), "{:?}", rb.orientation);
    }
    assert!(close(rb.mean_error, 0.000515, 5e-7), "{}", rb.mean_error);
    assert_eq!(rb.params, Some(0x0001));
    assert!(rb.tracking_valid());
    assert!(rb.markers.is_empty());
    assert!(f.skeletons.is_empty() && f.assets.is_empty());
    assert_eq!(f.labeled_markers.len(), 6);
    for (i, m) in f.labeled_markers.iter().take(5).enumerate() {
        assert_eq!((m.id >> 16, m.id & 0xffff), (2, i as i32 + 1));
        assert_eq!(m.params, Some(0x0A));
        assert!(m.residual.is_some());
    }
    let last = f.labeled_markers[5];
    assert_eq!(
        (last.id >> 16, last.id & 0xffff, last.params),
        (0, 50007, Some(0x12))
    );
    assert!(f.force_plates.is_empty() && f.devices.is_empty());
    assert_eq!((f.timecode, f.timecode_subframe), (0, 0));
    assert!((f.timestamp.expect("timestamp") - 1356.1167).abs() < 1e-4);
    assert_eq!(
        f.ticks,
        Some(CameraTicks {
            mid_exposure: 1_416_497_730_518,
            data_received: 1_416_497_745_808,
            transmit: 1_416_497_748_722,
        })
    );
    assert_eq!(f.params, Some(0));
    assert!(!f.models_changed());
    assert_eq!(f.legacy_latency, None);
    let latency = f.latency_s(Some(3_312_787)).expect("latency");
    assert!((latency * 1000.0 - 5.495).abs() < 5e-4, "{latency}");
    let software = f
        .software_latency_s(Some(3_312_787))
        .expect("software latency");
    assert!((software * 1000.0 - 0.88).abs() < 5e-3, "{software}");
    assert_eq!(f.latency_s(None), None, "no clock, no latency");
    // 3.1 and 4.0 share the layout.
    assert_eq!(frame_as(&bytes, Version::new(3, 1)), f);
    assert_eq!(frame_as(&bytes, Version::new(4, 0)), f);
}

#[test]
fn mocap_frame_occluded_v3() {
    let f = frame_as(&v3("mocapframe_packet_occluded_v3.bin"), V3);
    assert_eq!(f.frame_number, 269_007);
    let sets = frame_set_sizes(&f);
    assert_eq!(sets, [("FakeTree", 5), ("all", 5)]);
    assert!(f.other_markers.is_empty());
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = &f.rigid_bodies[0];
    assert_eq!(rb.id, 7);
    assert!(rb.tracking_valid());
    assert!(close(rb.mean_error, 6.2e-9, 1e-9), "{}", rb.mean_error);
    assert!(f.skeletons.is_empty());
    let labels: Vec<(i32, i32, Option<u16>)> = f
        .labeled_markers
        .iter()
        .map(|m| (m.id >> 16, m.id & 0xffff, m.params))
        .collect();
    assert_eq!(
        labels,
        [
            (7, 2, Some(0x0B)),
            (7, 3, Some(0x0A)),
            (7, 4, Some(0x0A)),
            (7, 5, Some(0x0A))
        ]
    );
    assert!((f.timestamp.expect("timestamp") - 8966.9).abs() < 0.05);
}

#[test]
fn model_defs_v3() {
    let d = defs_as(&v3("modeldef_packet_v3.bin"), V3);
    assert_eq!(d.descriptions.len(), 3);
    let DataDescription::RigidBody(rb) = &d.descriptions[0] else {
        panic!("{:?}", d.descriptions[0]);
    };
    assert_eq!((rb.name.as_str(), rb.id, rb.parent_id), ("RaceQuad", 2, -1));
    assert_eq!(rb.offset, [0.0; 3]);
    assert_eq!(rb.markers.len(), 5);
    assert!(
        rb.markers
            .iter()
            .all(|m| m.required_label == 0 && m.name.is_none())
    );
    assert_eq!(rb.rotation_offset, None);
    let sets: Vec<(&str, Vec<&str>)> = d
        .descriptions
        .iter()
        .filter_map(|d| match d {
            DataDescription::MarkerSet(m) => Some((
                m.name.as_str(),
                m.markers.iter().map(String::as_str).collect(),
            )),
            _ => None,
        })
        .collect();
    assert_eq!(
        sets,
        [
            (
                "RaceQuad",
                vec!["Marker1", "Marker2", "Marker3", "Marker4", "Marker5"]
            ),
            (
                "all",
                vec![
                    "RaceQuad_1",
                    "RaceQuad_2",
                    "RaceQuad_3",
                    "RaceQuad_4",
                    "RaceQuad_5"
                ]
            ),
        ]
    );
    assert_eq!(d.rigid_body_names(), [(2, "RaceQuad".to_string())]);
}

#[test]
fn model_defs_v3_with_cameras() {
    let d = defs_as(&v3("modeldef_packet_v3_2.bin"), V3);
    assert_eq!(d.descriptions.len(), 7);
    assert_eq!(d.rigid_body_names(), [(54, "crossbow".to_string())]);
    assert_eq!(d.rigid_bodies().next().map(|rb| rb.markers.len()), Some(7));
    let sets = set_sizes(&d);
    assert_eq!(sets, [("crossbow", 7), ("all", 7)]);
    let cameras: Vec<&str> = d
        .descriptions
        .iter()
        .filter_map(|d| match d {
            DataDescription::Camera(c) => Some(c.name.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        cameras,
        [
            "Prime 13 #28108",
            "Prime 13 #28107",
            "Prime 13 #28105",
            "Prime 13 #28106"
        ]
    );
    for d in &d.descriptions {
        if let DataDescription::Camera(c) = d {
            let n: f32 = c.orientation.iter().map(|q| q * q).sum();
            assert!((n - 1.0).abs() < 1e-4, "camera quaternion is a unit one");
        }
    }
}

#[test]
fn model_defs_skeleton_v3() {
    let d = defs_as(&v3("modeldef_packet_skeleton_v3.bin"), V3);
    assert_eq!(d.descriptions.len(), 3);
    let DataDescription::Skeleton(s) = &d.descriptions[0] else {
        panic!("{:?}", d.descriptions[0]);
    };
    assert_eq!(
        (s.name.as_str(), s.id, s.bones.len()),
        ("Skeleton 002", 3, 21)
    );
    assert!(s.bones[0].name.ends_with("Hip"), "{}", s.bones[0].name);
    assert!(s.bones[20].name.ends_with("RToe"), "{}", s.bones[20].name);
    assert_eq!(set_sizes(&d), [("Skeleton 002", 37), ("all", 37)]);
}

#[test]
fn model_defs_v2() {
    let d = defs_as(&v2("modeldef_packet_v2.bin"), Version::new(2, 10));
    assert_eq!(d.descriptions.len(), 5);
    let DataDescription::RigidBody(rb) = &d.descriptions[0] else {
        panic!("{:?}", d.descriptions[0]);
    };
    assert_eq!((rb.name.as_str(), rb.id), ("RigidBody 1", 1));
    assert!(
        rb.markers.is_empty(),
        "2.x descriptions have no marker list"
    );
    let DataDescription::Skeleton(s) = &d.descriptions[2] else {
        panic!("{:?}", d.descriptions[2]);
    };
    assert_eq!((s.name.as_str(), s.id, s.bones.len()), ("Karlie", 4, 21));
    let sets = set_sizes(&d);
    assert_eq!(sets, [("RigidBody 1", 3), ("Karlie", 37), ("all", 40)]);
    // A 3.0 decoder does not consume it exactly.
    assert!(parse_model_defs(payload(&v2("modeldef_packet_v2.bin")), V3).is_err());
}

#[test]
fn mocap_frame_v2_10() {
    let f = frame_as(&v2("mocapframe_packet_v2.bin"), Version::new(2, 10));
    assert_eq!(f.frame_number, 109_238);
    let sets = frame_set_sizes(&f);
    assert_eq!(sets, [("RigidBody 1", 3), ("Karlie", 37), ("all", 40)]);
    assert_eq!(f.other_markers.len(), 4);
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = &f.rigid_bodies[0];
    assert_eq!(rb.id, 1);
    assert_eq!(rb.markers.len(), 3);
    assert_eq!(rb.params, Some(0));
    assert!(!rb.tracking_valid(), "PROVENANCE: tracking valid = false");
    assert_eq!(f.skeletons.len(), 1);
    let s = &f.skeletons[0];
    assert_eq!((s.id, s.bones.len()), (4, 21));
    assert_eq!(s.bones[0].id, (4 << 16) | 1);
    assert!(s.bones.iter().all(|b| b.id >> 16 == 4));
    assert_eq!(f.labeled_markers.len(), 44);
    assert!(f.labeled_markers.iter().all(|m| m.residual.is_none()));
    assert!(f.force_plates.is_empty());
    assert!(close(f.legacy_latency.expect("latency field"), 1.249, 1e-3));
    assert!((f.timestamp.expect("timestamp") - 910.317).abs() < 1e-3);
    assert_eq!(f.ticks, None);
    assert_eq!(f.latency_s(Some(1_000_000)), None);
}

#[test]
fn natnet_decode_legacy_frames() {
    struct Case {
        file: &'static str,
        version: Version,
        frame: i32,
        body: i32,
        labeled: usize,
        timestamp: Option<f64>,
    }
    let cases = [
        Case {
            file: "frame-motive-1.5.0-001.bin",
            version: Version::new(2, 5),
            frame: 92_881,
            body: 1,
            labeled: 3,
            timestamp: None,
        },
        Case {
            file: "frame-motive-1.5.0-002.bin",
            version: Version::new(2, 5),
            frame: 92_882,
            body: 1,
            labeled: 3,
            timestamp: None,
        },
        Case {
            file: "frame-motive-1.7.2-001.bin",
            version: Version::new(2, 7),
            frame: 411_213,
            body: 1,
            labeled: 3,
            timestamp: Some(3426.775),
        },
        Case {
            file: "frame-motive-1.7.2-002.bin",
            version: Version::new(2, 7),
            frame: 411_214,
            body: 1,
            labeled: 3,
            timestamp: None,
        },
        Case {
            file: "frame-motive-1.9.0-001.bin",
            version: Version::new(2, 9),
            frame: 11_823_217,
            body: 2,
            labeled: 3,
            timestamp: Some(98526.808),
        },
        Case {
            file: "frame-motive-1.9.0-002.bin",
            version: Version::new(2, 9),
            frame: 11_823_218,
            body: 2,
            labeled: 3,
            timestamp: None,
        },
    ];
    for c in cases {
        let f = frame_as(&nd(c.file), c.version);
        assert_eq!(f.frame_number, c.frame, "{}", c.file);
        assert_eq!(f.rigid_bodies.len(), 1, "{}", c.file);
        let rb = &f.rigid_bodies[0];
        assert_eq!(rb.id, c.body, "{}", c.file);
        assert!(rb.tracking_valid(), "{}", c.file);
        assert_eq!(rb.markers.len(), 3, "{}: embedded markers", c.file);
        assert_eq!(f.labeled_markers.len(), c.labeled, "{}", c.file);
        if c.version < Version::new(2, 6) {
            assert_eq!(rb.params, None, "no flag before 2.6: valid by default");
            assert_eq!(f.timestamp, None);
            assert_eq!(f.params, None);
        } else {
            assert_eq!(rb.params.map(|p| p & 1), Some(1), "{}", c.file);
        }
        if let Some(t) = c.timestamp {
            assert!(
                (f.timestamp.expect("timestamp") - t).abs() < 1e-3,
                "{}",
                c.file
            );
        }
        let names: Vec<&str> = f.marker_sets.iter().map(|s| s.name.as_str()).collect();
        let expected = if c.version == Version::new(2, 9) {
            ["Triangle", "all"]
        } else {
            ["Rigid Body 1", "all"]
        };
        assert_eq!(names, expected, "{}", c.file);
    }
}

#[test]
fn wrong_version_is_detected() {
    let bytes = v3("mocapframe_packet_v3.bin");
    let p = payload(&bytes);
    for v in [
        Version::new(4, 1),
        Version::new(2, 11),
        Version::new(2, 9),
        Version::new(2, 5),
    ] {
        assert!(
            parse_frame(p, v).is_err(),
            "a 3.0 frame must not decode as {v}"
        );
    }
    let legacy = nd("frame-motive-1.9.0-001.bin");
    let e = parse_frame(payload(&legacy), V3).expect_err("2.9 frame as 3.0");
    assert!(!e.to_string().is_empty());
}

#[test]
fn versions_are_inferred_from_frames() {
    let cases = [
        (v3("mocapframe_packet_v3.bin"), FrameLayout::V3_0),
        (v3("mocapframe_packet_occluded_v3.bin"), FrameLayout::V3_0),
        (v2("mocapframe_packet_v2.bin"), FrameLayout::V2_9),
        (nd("frame-motive-1.5.0-001.bin"), FrameLayout::V2_3),
        (nd("frame-motive-1.7.2-001.bin"), FrameLayout::V2_7),
        (nd("frame-motive-1.9.0-002.bin"), FrameLayout::V2_9),
    ];
    for (bytes, layout) in cases {
        let (got, frame) = infer_frame(payload(&bytes), None).expect("inferred");
        assert_eq!(got, layout);
        // (Debug form: the 2.10 capture has a NaN bone error, and NaN != NaN.)
        let direct = parse_frame(payload(&bytes), layout.version()).expect("same");
        assert_eq!(format!("{frame:?}"), format!("{direct:?}"));
        // A wrong preference does not stick.
        let (again, _) = infer_frame(payload(&bytes), Some(FrameLayout::V4_1)).expect("inferred");
        assert_eq!(again, layout);
    }
    // Through parse_message with no version.
    match parse_message(&v3("mocapframe_packet_v3.bin"), None) {
        Ok(Message::Frame {
            version, inferred, ..
        }) => assert_eq!((version, inferred), (V3, true)),
        other => panic!("{other:?}"),
    }
    // Something that is no frame at all names every layout tried.
    let e = infer_frame(&[0u8; 10], None).expect_err("garbage");
    let msg = e.to_string();
    assert!(msg.contains("as 4.1+") && msg.contains("as 2.0"), "{msg}");
}

#[test]
fn versions_are_inferred_from_model_defs() {
    for (bytes, version) in [
        (v3("modeldef_packet_v3.bin"), V3),
        (v3("modeldef_packet_v3_2.bin"), V3),
        (v2("modeldef_packet_v2.bin"), Version::new(2, 0)),
    ] {
        let (got, defs) = infer_model_defs(payload(&bytes)).expect("inferred");
        assert_eq!(got, version);
        assert_eq!(
            defs,
            parse_model_defs(payload(&bytes), version).expect("same")
        );
    }
    // Bones without markers read alike in 3.0 and 4.0 (no marker names to tell them apart):
    // either answer gives the same descriptions.
    let bytes = v3("modeldef_packet_skeleton_v3.bin");
    let (got, defs) = infer_model_defs(payload(&bytes)).expect("inferred");
    assert!(got == V3 || got == Version::new(4, 0), "{got}");
    assert_eq!(defs, parse_model_defs(payload(&bytes), V3).expect("3.0"));
    // A 3.0 rigid body read as 4.0 would take the next type's zero bytes for empty marker
    // names; plausibility keeps 3.0 when both happen to end exactly.
    let rb = |markers: Vec<BodyMarkerDesc>| {
        DataDescription::RigidBody(RigidBodyDesc {
            name: "husky".into(),
            id: 1,
            parent_id: -1,
            offset: [0.0; 3],
            rotation_offset: None,
            markers,
        })
    };
    let marker = |name: Option<&str>| BodyMarkerDesc {
        position: [0.1, 0.2, 0.3],
        required_label: 0,
        name: name.map(str::to_string),
    };
    let plain = ModelDefs {
        descriptions: vec![rb(vec![marker(None); 2])],
    };
    let named = ModelDefs {
        descriptions: vec![rb(vec![marker(Some("a")), marker(Some(""))])],
    };
    assert!(implausibility(&plain) < implausibility(&named));
}

#[test]
fn header_and_version_errors_are_clear() {
    let bytes = v3("mocapframe_packet_v3.bin");
    let e = split_packet(&bytes[..100]).expect_err("short");
    assert_eq!(
        e,
        WireError::LengthMismatch {
            declared: 332,
            actual: 96
        }
    );
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        split_packet(&longer),
        Err(WireError::LengthMismatch { .. })
    ));
    assert!(matches!(
        split_packet(&[7]),
        Err(WireError::Truncated { offset: 0, .. })
    ));
    for v in ["1.4", "2.12", "3.2", "5.0", "0.0"] {
        let v: Version = v.parse().expect("parses");
        assert!(
            matches!(
                parse_frame(payload(&bytes), v),
                Err(WireError::UnsupportedVersion { .. })
            ),
            "{v}"
        );
    }
    assert_eq!("4.1".parse(), Ok(Version::new(4, 1)));
    assert_eq!("3.0.0.0".parse(), Ok(Version::new(3, 0)));
    assert!("4".parse::<Version>().is_err());
    assert!("4.x".parse::<Version>().is_err());
    assert!("300.1".parse::<Version>().is_err());
}

#[test]
fn truncation_names_field_and_offset() {
    let bytes = v3("mocapframe_packet_v3.bin");
    let p = payload(&bytes);
    // Cut inside the transmit tick stamp (14 bytes before the end: u64 transmit, i16 params,
    // i32 tag), keeping 4 of its 8 bytes.
    let e = parse_frame(&p[..322], V3).expect_err("truncated");
    assert_eq!(
        e,
        WireError::Truncated {
            what: "transmit ticks",
            offset: 322,
            needed: 8,
            available: 4
        }
    );
    assert!(e.to_string().contains("byte 322"), "{e}");
    // Cut inside the rigid body: the count (at payload byte 72, datagram byte 76) no longer
    // fits the bytes left, which is refused before anything is read or allocated.
    assert_eq!(
        parse_frame(&p[..82], V3),
        Err(WireError::BadCount {
            what: "rigid body",
            offset: 76,
            count: 1,
            remaining: 6,
            max: 0
        })
    );
    // A count that cannot fit: 5 other markers claimed as 2^30.
    let mut huge = p.to_vec();
    huge[8..12].copy_from_slice(&(1i32 << 30).to_le_bytes());
    let e = parse_frame(&huge, V3).expect_err("bogus count");
    assert!(
        matches!(e, WireError::BadCount { what: "other marker", offset: 12, count, .. } if count == 1 << 30),
        "{e:?}"
    );
    huge[8..12].copy_from_slice(&(-1i32).to_le_bytes());
    assert!(matches!(
        parse_frame(&huge, V3),
        Err(WireError::BadCount { count: -1, .. })
    ));
    // End tag changed.
    let mut tag = p.to_vec();
    let n = tag.len();
    tag[n - 4] = 9;
    assert_eq!(
        parse_frame(&tag, V3),
        Err(WireError::BadEndTag {
            offset: n,
            value: 9
        })
    );
}

#[test]
fn responses_and_strings() {
    let rate = [3u8, 0, 4, 0, 0, 0, 0xf0, 0x42]; // RESPONSE, f32 120.0
    match parse_message(&rate, None) {
        Ok(Message::Response(r)) => assert_eq!(r.as_f32(), Some(120.0)),
        other => panic!("{other:?}"),
    }
    let mut text = vec![3u8, 0, 14, 0];
    text.extend_from_slice(b"Bitstream,4.1\0");
    match parse_message(&text, None) {
        Ok(Message::Response(r)) => assert_eq!(r.bitstream(), Some(Version::new(4, 1))),
        other => panic!("{other:?}"),
    }
    let unknown = [200u8, 0, 1, 0, 9];
    assert_eq!(
        parse_message(&unknown, None),
        Ok(Message::Unknown { id: 200, len: 1 })
    );
    assert_eq!(
        message_name(NAT_UNRECOGNIZED_REQUEST),
        "UNRECOGNIZED_REQUEST"
    );
}
