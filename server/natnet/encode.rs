//! Building NatNet packets: the client's requests (CONNECT, REQUEST_MODELDEF, KEEPALIVE,
//! REQUEST, DISCONNECT) and, for tests and fake Motive servers, SERVERINFO, MODELDEF and
//! FRAMEOFDATA in the 3.0, 3.1, 4.0, 4.1 and 4.2+ layouts.
//!
//! Every builder returns a whole datagram (4-byte header + payload) that [`super::wire`] decodes
//! back to the same values. The data types are the decoder's ([`Frame`], [`ModelDefs`],
//! [`ServerInfo`]). Data that the chosen layout cannot carry (assets or a precision timestamp
//! before 4.1, marker names before 4.0, rotation offsets before 4.2, pre-3.0 per-body markers)
//! is refused with [`EncodeError::NotInLayout`] rather than silently dropped; `None` in an
//! optional field the layout does have is written as its neutral value (params: tracking
//! valid for bodies, 0 for frames and markers; stamps and residuals: 0).

use super::wire::{
    AnalogData, BodyMarkerDesc, DataDescription, Frame, HEADER_LEN, LabeledMarker, MAX_PAYLOAD,
    ModelDefs, NAME_FIELD_LEN, NAT_CONNECT, NAT_DISCONNECT, NAT_FRAMEOFDATA, NAT_KEEPALIVE,
    NAT_MODELDEF, NAT_REQUEST, NAT_REQUEST_MODELDEF, NAT_SERVERINFO, RB_TRACKING_VALID,
    RigidBodyData, RigidBodyDesc, Sender, ServerInfo, Version,
};

/// Why a packet could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// The payload exceeds the 16-bit length field.
    #[error("a {len}-byte payload does not fit a NatNet packet (at most {MAX_PAYLOAD})")]
    TooLarge {
        /// Payload length.
        len: usize,
    },
    /// The encoder does not write this version.
    #[error("cannot encode bitstream {version}: {reason}")]
    Version {
        /// The version asked for.
        version: Version,
        /// Why not.
        reason: &'static str,
    },
    /// The data has something the layout cannot carry.
    #[error("bitstream {version} cannot carry {what}")]
    NotInLayout {
        /// The version asked for.
        version: Version,
        /// What it cannot carry.
        what: &'static str,
    },
    /// A string with an interior NUL, or too long for its fixed field.
    #[error("string {what} cannot be encoded: {reason}")]
    BadString {
        /// Which string.
        what: &'static str,
        /// Why.
        reason: &'static str,
    },
    /// More items than an i32 count (or size) holds.
    #[error("{what}: too many items or bytes for an i32 field")]
    TooMany {
        /// What was counted.
        what: &'static str,
    },
}

/// A whole packet: header (id, payload length) then `payload`.
pub fn packet(id: u16, payload: &[u8]) -> Result<Vec<u8>, EncodeError> {
    let len =
        u16::try_from(payload.len()).map_err(|_| EncodeError::TooLarge { len: payload.len() })?;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(payload);
    Ok(out)
}

/// A packet with an empty payload.
fn empty(id: u16) -> Vec<u8> {
    let mut out = id.to_le_bytes().to_vec();
    out.extend_from_slice(&0u16.to_le_bytes());
    out
}

/// REQUEST_MODELDEF (4 bytes).
pub fn request_model_defs() -> Vec<u8> {
    empty(NAT_REQUEST_MODELDEF)
}

/// KEEPALIVE (4 bytes): unicast clients send it periodically.
pub fn keepalive() -> Vec<u8> {
    empty(NAT_KEEPALIVE)
}

/// DISCONNECT (4 bytes).
pub fn disconnect() -> Vec<u8> {
    empty(NAT_DISCONNECT)
}

/// REQUEST with a command string (e.g. "FrameRate", "Bitstream").
pub fn request(command: &str) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::default();
    w.cstr(command, "request command")?;
    packet(NAT_REQUEST, &w.buf)
}

/// CONNECT from `sender` (264 bytes of `sSender`, plus 5 of options when given).
pub fn connect(sender: &Sender) -> Result<Vec<u8>, EncodeError> {
    sender_packet(NAT_CONNECT, sender)
}

/// DISCOVERY from `sender`: the same body as CONNECT, broadcast to the command port; every
/// Motive on the network answers with SERVERINFO.
pub fn discovery(sender: &Sender) -> Result<Vec<u8>, EncodeError> {
    sender_packet(super::wire::NAT_DISCOVERY, sender)
}

fn sender_packet(id: u16, sender: &Sender) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::default();
    w.fixed_str(&sender.app_name, NAME_FIELD_LEN, "sender name")?;
    w.bytes(&sender.app_version);
    w.bytes(&sender.natnet_version);
    if let Some(o) = sender.options {
        w.bytes(&[u8::from(o.subscribed_data_only)]);
        w.bytes(&o.bitstream);
    }
    packet(id, &w.buf)
}

/// SERVERINFO (279-byte payload, or the 264-byte pre-3.0 form without `connection`).
pub fn server_info(info: &ServerInfo) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::default();
    w.fixed_str(&info.app_name, NAME_FIELD_LEN, "server name")?;
    w.bytes(&info.app_version);
    w.bytes(&info.natnet_version);
    if let Some(c) = info.connection {
        w.bytes(&c.clock_hz.to_le_bytes());
        w.bytes(&c.data_port.to_le_bytes());
        w.bytes(&[u8::from(c.multicast)]);
        w.bytes(&c.multicast_group.octets());
    }
    packet(NAT_SERVERINFO, &w.buf)
}

fn check_version(version: Version) -> Result<(), EncodeError> {
    if matches!((version.major, version.minor), (3, 0 | 1) | (4, _)) {
        Ok(())
    } else {
        Err(EncodeError::Version {
            version,
            reason: "the encoder writes 3.0, 3.1 and 4.x layouts only",
        })
    }
}

/// MODELDEF in `version`'s layout (3.0 to 4.x).
pub fn model_defs(defs: &ModelDefs, version: Version) -> Result<Vec<u8>, EncodeError> {
    check_version(version)?;
    let mut w = Writer::default();
    w.count(defs.descriptions.len(), "dataset count")?;
    for d in &defs.descriptions {
        w.i32(d.kind());
        if version.at_least(4, 1) {
            w.sized("data description size", |w| description(w, d, version))?;
        } else {
            description(&mut w, d, version)?;
        }
    }
    packet(NAT_MODELDEF, &w.buf)
}

fn not_in(version: Version, what: &'static str) -> EncodeError {
    EncodeError::NotInLayout { version, what }
}

fn description(w: &mut Writer, d: &DataDescription, v: Version) -> Result<(), EncodeError> {
    match d {
        DataDescription::MarkerSet(m) => {
            w.cstr(&m.name, "marker set name")?;
            w.count(m.markers.len(), "marker set name count")?;
            for name in &m.markers {
                w.cstr(name, "marker name")?;
            }
        }
        DataDescription::RigidBody(rb) => rigid_body_desc(w, rb, v)?,
        DataDescription::Skeleton(s) => {
            w.cstr(&s.name, "skeleton name")?;
            w.i32(s.id);
            w.count(s.bones.len(), "skeleton bone count")?;
            for bone in &s.bones {
                rigid_body_desc(w, bone, v)?;
            }
        }
        DataDescription::ForcePlate(p) => {
            w.i32(p.id);
            w.cstr(&p.serial, "force plate serial")?;
            w.f32s(&[p.width, p.length]);
            w.f32s(&p.origin);
            if p.calibration.len() != 144 {
                return Err(EncodeError::TooMany {
                    what: "force plate calibration (must be 144 values)",
                });
            }
            w.f32s(&p.calibration);
            for corner in &p.corners {
                w.f32s(corner);
            }
            w.i32(p.plate_type);
            w.i32(p.channel_data_type);
            w.count(p.channels.len(), "force plate channel count")?;
            for c in &p.channels {
                w.cstr(c, "force plate channel name")?;
            }
        }
        DataDescription::Device(dev) => {
            w.i32(dev.id);
            w.cstr(&dev.name, "device name")?;
            w.cstr(&dev.serial, "device serial")?;
            w.i32(dev.device_type);
            w.i32(dev.channel_data_type);
            w.count(dev.channels.len(), "device channel count")?;
            for c in &dev.channels {
                w.cstr(c, "device channel name")?;
            }
        }
        DataDescription::Camera(c) => {
            w.cstr(&c.name, "camera name")?;
            w.f32s(&c.position);
            w.f32s(&c.orientation);
        }
        DataDescription::Asset(a) => {
            if !v.at_least(4, 1) {
                return Err(not_in(v, "asset descriptions (4.1+)"));
            }
            w.cstr(&a.name, "asset name")?;
            w.i32(a.asset_type);
            w.i32(a.id);
            w.count(a.rigid_bodies.len(), "asset rigid body count")?;
            for rb in &a.rigid_bodies {
                rigid_body_desc(w, rb, v)?;
            }
            w.count(a.markers.len(), "asset marker count")?;
            for m in &a.markers {
                w.cstr(&m.name, "asset marker name")?;
                w.i32(m.id);
                w.f32s(&m.position);
                w.f32s(&[m.size]);
                w.bytes(&m.params.to_le_bytes());
            }
        }
        DataDescription::Unknown { body, .. } => {
            if !v.at_least(4, 1) {
                return Err(not_in(v, "unknown description types (sized from 4.1)"));
            }
            w.bytes(body);
        }
    }
    Ok(())
}

fn rigid_body_desc(w: &mut Writer, rb: &RigidBodyDesc, v: Version) -> Result<(), EncodeError> {
    w.cstr(&rb.name, "rigid body name")?;
    w.i32(rb.id);
    w.i32(rb.parent_id);
    w.f32s(&rb.offset);
    match (rb.rotation_offset, v.at_least(4, 2)) {
        (Some(q), true) => w.f32s(&q),
        (None, true) => w.f32s(&[0.0, 0.0, 0.0, 1.0]),
        (Some(_), false) => return Err(not_in(v, "rigid body rotation offsets (4.2+)")),
        (None, false) => {}
    }
    w.count(rb.markers.len(), "rigid body marker count")?;
    for m in &rb.markers {
        w.f32s(&m.position);
    }
    for m in &rb.markers {
        w.i32(m.required_label);
    }
    let names = v.at_least(4, 0);
    if !names && rb.markers.iter().any(|m| m.name.is_some()) {
        return Err(not_in(v, "rigid body marker names (4.0+)"));
    }
    if names {
        for BodyMarkerDesc { name, .. } in &rb.markers {
            w.cstr(
                name.as_deref().unwrap_or_default(),
                "rigid body marker name",
            )?;
        }
    }
    Ok(())
}

/// FRAMEOFDATA in `version`'s layout (3.0 to 4.x).
pub fn frame(frame: &Frame, version: Version) -> Result<Vec<u8>, EncodeError> {
    check_version(version)?;
    let v = version;
    let sized = v.at_least(4, 1);
    if !sized && !frame.assets.is_empty() {
        return Err(not_in(v, "assets (4.1+)"));
    }
    if !sized && frame.precision_time.is_some() {
        return Err(not_in(v, "a precision timestamp (4.1+)"));
    }
    if frame.legacy_latency.is_some() {
        return Err(not_in(v, "the pre-3.0 latency field"));
    }
    let all_bodies = frame
        .rigid_bodies
        .iter()
        .chain(frame.skeletons.iter().flat_map(|s| &s.bones))
        .chain(frame.assets.iter().flat_map(|a| &a.rigid_bodies));
    for rb in all_bodies {
        if !rb.markers.is_empty() {
            return Err(not_in(v, "per-body marker arrays (before 3.0 only)"));
        }
    }
    let mut w = Writer::default();
    w.i32(frame.frame_number);
    w.section(sized, frame.marker_sets.len(), "marker sets", |w| {
        for set in &frame.marker_sets {
            w.cstr(&set.name, "marker set name")?;
            w.count(set.markers.len(), "marker set marker count")?;
            for m in &set.markers {
                w.f32s(m);
            }
        }
        Ok(())
    })?;
    w.section(sized, frame.other_markers.len(), "other markers", |w| {
        for m in &frame.other_markers {
            w.f32s(m);
        }
        Ok(())
    })?;
    w.section(sized, frame.rigid_bodies.len(), "rigid bodies", |w| {
        frame.rigid_bodies.iter().for_each(|rb| rigid_body(w, rb));
        Ok(())
    })?;
    w.section(sized, frame.skeletons.len(), "skeletons", |w| {
        for s in &frame.skeletons {
            w.i32(s.id);
            w.count(s.bones.len(), "skeleton bone count")?;
            s.bones.iter().for_each(|rb| rigid_body(w, rb));
        }
        Ok(())
    })?;
    if sized {
        w.section(sized, frame.assets.len(), "assets", |w| {
            for a in &frame.assets {
                w.i32(a.id);
                w.count(a.rigid_bodies.len(), "asset rigid body count")?;
                a.rigid_bodies.iter().for_each(|rb| rigid_body(w, rb));
                w.count(a.markers.len(), "asset marker count")?;
                a.markers.iter().for_each(|m| labeled_marker(w, m));
            }
            Ok(())
        })?;
    }
    w.section(sized, frame.labeled_markers.len(), "labeled markers", |w| {
        frame
            .labeled_markers
            .iter()
            .for_each(|m| labeled_marker(w, m));
        Ok(())
    })?;
    for (list, what) in [
        (&frame.force_plates, "force plates"),
        (&frame.devices, "devices"),
    ] {
        w.section(sized, list.len(), what, |w| {
            list.iter().try_for_each(|a| analog(w, a))
        })?;
    }
    w.bytes(&frame.timecode.to_le_bytes());
    w.bytes(&frame.timecode_subframe.to_le_bytes());
    w.bytes(&frame.timestamp.unwrap_or(0.0).to_le_bytes());
    let ticks = frame.ticks.unwrap_or(super::wire::CameraTicks {
        mid_exposure: 0,
        data_received: 0,
        transmit: 0,
    });
    for t in [ticks.mid_exposure, ticks.data_received, ticks.transmit] {
        w.bytes(&t.to_le_bytes());
    }
    if sized {
        let p = frame.precision_time.unwrap_or(super::wire::PrecisionTime {
            seconds: 0,
            fraction: 0,
        });
        w.bytes(&p.seconds.to_le_bytes());
        w.bytes(&p.fraction.to_le_bytes());
    }
    w.bytes(&frame.params.unwrap_or(0).to_le_bytes());
    w.i32(0); // end-of-data tag
    packet(NAT_FRAMEOFDATA, &w.buf)
}

fn rigid_body(w: &mut Writer, rb: &RigidBodyData) {
    w.i32(rb.id);
    w.f32s(&rb.position);
    w.f32s(&rb.orientation);
    w.f32s(&[rb.mean_error]);
    w.bytes(&rb.params.unwrap_or(RB_TRACKING_VALID).to_le_bytes());
}

fn labeled_marker(w: &mut Writer, m: &LabeledMarker) {
    w.i32(m.id);
    w.f32s(&m.position);
    w.f32s(&[m.size]);
    w.bytes(&m.params.unwrap_or(0).to_le_bytes());
    w.f32s(&[m.residual.unwrap_or(0.0)]);
}

fn analog(w: &mut Writer, a: &AnalogData) -> Result<(), EncodeError> {
    w.i32(a.id);
    w.count(a.channels.len(), "channel count")?;
    for c in &a.channels {
        w.count(c.len(), "channel sample count")?;
        w.f32s(c);
    }
    Ok(())
}

/// A little-endian byte writer.
#[derive(Default)]
struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }

    fn f32s(&mut self, values: &[f32]) {
        for v in values {
            self.bytes(&v.to_le_bytes());
        }
    }

    fn count(&mut self, n: usize, what: &'static str) -> Result<(), EncodeError> {
        let n = i32::try_from(n).map_err(|_| EncodeError::TooMany { what })?;
        self.i32(n);
        Ok(())
    }

    fn cstr(&mut self, s: &str, what: &'static str) -> Result<(), EncodeError> {
        if s.as_bytes().contains(&0) {
            return Err(EncodeError::BadString {
                what,
                reason: "it contains a NUL byte",
            });
        }
        self.bytes(s.as_bytes());
        self.bytes(&[0]);
        Ok(())
    }

    fn fixed_str(&mut self, s: &str, len: usize, what: &'static str) -> Result<(), EncodeError> {
        let b = s.as_bytes();
        if b.contains(&0) {
            return Err(EncodeError::BadString {
                what,
                reason: "it contains a NUL byte",
            });
        }
        if b.len() >= len {
            return Err(EncodeError::BadString {
                what,
                reason: "it does not fit its fixed field with a terminating NUL",
            });
        }
        self.bytes(b);
        self.buf.resize(self.buf.len() + (len - b.len()), 0);
        Ok(())
    }

    /// An i32 byte size of what `body` writes, patched in after it.
    fn sized(
        &mut self,
        what: &'static str,
        body: impl FnOnce(&mut Writer) -> Result<(), EncodeError>,
    ) -> Result<(), EncodeError> {
        let at = self.buf.len();
        self.i32(0);
        body(self)?;
        let size = self.buf.len() - at - 4;
        let size = i32::try_from(size).map_err(|_| EncodeError::TooMany { what })?;
        if let Some(slot) = self.buf.get_mut(at..at + 4) {
            slot.copy_from_slice(&size.to_le_bytes());
        }
        Ok(())
    }

    /// A frame section: count, (4.1+) byte size, items.
    fn section(
        &mut self,
        sized: bool,
        count: usize,
        what: &'static str,
        body: impl FnOnce(&mut Writer) -> Result<(), EncodeError>,
    ) -> Result<(), EncodeError> {
        self.count(count, what)?;
        if sized {
            self.sized(what, body)
        } else {
            body(self)
        }
    }
}

/// A synthetic frame using every section `version`'s layout has (two rigid bodies, id 1
/// tracked and id 2 not, a skeleton, an asset from 4.1, labeled markers, a force plate, a
/// device, tick stamps, a precision timestamp from 4.1, the model-list-changed bit): for
/// round-trip tests and fake servers. Encodable with [`frame`] for 3.0 and later.
pub fn sample_frame(frame_number: i32, version: Version) -> Frame {
    use super::wire::{
        AssetData, CameraTicks, FRAME_MODELS_CHANGED, MarkerSetData, PrecisionTime, SkeletonData,
    };
    let body = |id: i32, x: f32, params: u16| RigidBodyData {
        id,
        position: [x, 1.25, -0.5],
        orientation: [0.0, 0.382_683_43, 0.0, 0.923_879_5],
        markers: Vec::new(),
        mean_error: 0.000_25,
        params: Some(params),
    };
    let marker = |id: i32, x: f32| LabeledMarker {
        id,
        position: [x, 0.5, 0.25],
        size: 0.014,
        params: Some(0x0A),
        residual: Some(0.000_1),
    };
    let mut f = Frame::empty(frame_number, version);
    f.marker_sets = vec![
        MarkerSetData {
            name: "husky".into(),
            markers: vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
        },
        MarkerSetData {
            name: "all".into(),
            markers: vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]],
        },
    ];
    f.other_markers = vec![[1.5, 0.0, -1.5]];
    f.rigid_bodies = vec![body(1, 0.75, RB_TRACKING_VALID), body(2, -0.75, 0)];
    f.skeletons = vec![SkeletonData {
        id: 3,
        bones: vec![
            body((3 << 16) | 1, 0.0, RB_TRACKING_VALID),
            body((3 << 16) | 2, 0.1, RB_TRACKING_VALID),
        ],
    }];
    if version.at_least(4, 1) {
        f.assets = vec![AssetData {
            id: 9,
            rigid_bodies: vec![body(90, 2.0, RB_TRACKING_VALID)],
            markers: vec![marker((9 << 16) | 1, 2.0), marker((9 << 16) | 2, 2.1)],
        }];
        f.precision_time = Some(PrecisionTime {
            seconds: 1_700_000_000,
            fraction: 123_456_789,
        });
    }
    f.labeled_markers = vec![marker((1 << 16) | 1, 0.1), marker((1 << 16) | 2, 0.4)];
    f.force_plates = vec![AnalogData {
        id: 1,
        channels: vec![vec![1.0, 2.0, 3.0], vec![4.0]],
    }];
    f.devices = vec![AnalogData {
        id: 2,
        channels: vec![vec![5.0]],
    }];
    f.timecode = (1 << 24) | (2 << 16) | (3 << 8) | 4;
    f.timecode_subframe = 1;
    f.timestamp = Some(123.456);
    f.ticks = Some(CameraTicks {
        mid_exposure: 1_000_000,
        data_received: 1_010_000,
        transmit: 1_012_000,
    });
    f.params = Some(FRAME_MODELS_CHANGED);
    f
}

/// Synthetic model definitions with every description type `version` (3.0+) has: a marker
/// set, rigid bodies "husky" (id 1) and "dingo" (id 2) with markers (names from 4.0, rotation
/// offsets from 4.2), a skeleton, a force plate, a device, a camera, and from 4.1 an asset and
/// a description of unknown type 42: for round-trip tests and fake servers.
pub fn sample_model_defs(version: Version) -> ModelDefs {
    use super::wire::{
        AssetDesc, AssetMarkerDesc, CameraDesc, DeviceDesc, ForcePlateDesc, MarkerSetDesc,
        SkeletonDesc,
    };
    let body = |name: &str, id: i32, parent_id: i32, markers: usize| RigidBodyDesc {
        name: name.into(),
        id,
        parent_id,
        offset: [0.0, 0.1, 0.0],
        rotation_offset: version.at_least(4, 2).then_some([0.0, 0.0, 0.0, 1.0]),
        markers: (0..markers)
            .map(|i| BodyMarkerDesc {
                position: [0.05 * i as f32, 0.0, -0.05],
                required_label: i as i32,
                name: version.at_least(4, 0).then(|| format!("{name}_{}", i + 1)),
            })
            .collect(),
    };
    let mut descriptions = vec![
        DataDescription::MarkerSet(MarkerSetDesc {
            name: "husky".into(),
            markers: vec!["Marker1".into(), "Marker2".into(), "Marker3".into()],
        }),
        DataDescription::RigidBody(body("husky", 1, -1, 3)),
        DataDescription::RigidBody(body("dingo", 2, -1, 4)),
        DataDescription::Skeleton(SkeletonDesc {
            name: "Skeleton 1".into(),
            id: 3,
            bones: vec![
                body("Skeleton 1_Hip", 1, 0, 0),
                body("Skeleton 1_Ab", 2, 1, 0),
            ],
        }),
        DataDescription::ForcePlate(ForcePlateDesc {
            id: 1,
            serial: "FP-0001".into(),
            width: 0.6,
            length: 0.4,
            origin: [0.0, -0.04, 0.0],
            calibration: (0..144).map(|i| i as f32).collect(),
            corners: [
                [0.3, 0.0, 0.2],
                [-0.3, 0.0, 0.2],
                [-0.3, 0.0, -0.2],
                [0.3, 0.0, -0.2],
            ],
            plate_type: 1,
            channel_data_type: 0,
            channels: vec!["Fx".into(), "Fy".into(), "Fz".into()],
        }),
        DataDescription::Device(DeviceDesc {
            id: 2,
            name: "NI-DAQ".into(),
            serial: "D-7".into(),
            device_type: 2,
            channel_data_type: 0,
            channels: vec!["ai0".into()],
        }),
        DataDescription::Camera(CameraDesc {
            name: "Prime 13 #1".into(),
            position: [1.0, 2.5, -3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }),
    ];
    if version.at_least(4, 1) {
        descriptions.push(DataDescription::Asset(AssetDesc {
            name: "glove".into(),
            asset_type: 1,
            id: 9,
            rigid_bodies: vec![body("glove_palm", 90, -1, 2)],
            markers: vec![AssetMarkerDesc {
                name: "glove_1".into(),
                id: 1,
                position: [0.01, 0.02, 0.03],
                size: 0.01,
                params: 1,
            }],
        }));
        descriptions.push(DataDescription::Unknown {
            kind: 42,
            body: vec![1, 2, 3, 4, 5],
        });
    }
    ModelDefs { descriptions }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::natnet::wire::{
        self, ConnectOptions, FrameLayout, Message, WireError, parse_frame, parse_model_defs,
        split_packet,
    };
    use std::path::PathBuf;

    const VERSIONS: [Version; 6] = [
        Version::new(3, 0),
        Version::new(3, 1),
        Version::new(4, 0),
        Version::new(4, 1),
        Version::new(4, 2),
        Version::new(4, 3),
    ];

    fn fixture(rel: &str) -> Vec<u8> {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/natnet/python_natnet/natnet3")
            .join(rel);
        std::fs::read(&path).unwrap_or_else(|e| panic!("fixture {} missing: {e}", path.display()))
    }

    fn payload(bytes: &[u8]) -> &[u8] {
        split_packet(bytes).expect("header").payload
    }

    #[test]
    fn real_captures_re_encode_byte_for_byte() {
        let v3 = Version::new(3, 0);
        for name in [
            "mocapframe_packet_v3.bin",
            "mocapframe_packet_occluded_v3.bin",
        ] {
            let bytes = fixture(name);
            let f = parse_frame(payload(&bytes), v3).expect("decodes");
            assert_eq!(frame(&f, v3).expect("encodes"), bytes, "{name}");
        }
        for name in [
            "modeldef_packet_v3.bin",
            "modeldef_packet_v3_2.bin",
            "modeldef_packet_skeleton_v3.bin",
        ] {
            let bytes = fixture(name);
            let d = parse_model_defs(payload(&bytes), v3).expect("decodes");
            assert_eq!(model_defs(&d, v3).expect("encodes"), bytes, "{name}");
        }
        // Motive leaves stale bytes after the NUL of the fixed 256-byte name field; we pad with
        // zeros. Everything else is byte for byte.
        let same_but_name_padding = |ours: &[u8], theirs: &[u8], name: &str| {
            let name_end = 4 + name.len() + 1;
            assert_eq!(ours.len(), theirs.len());
            assert_eq!(ours[..name_end], theirs[..name_end]);
            assert_eq!(ours[4 + 256..], theirs[4 + 256..]);
        };
        let bytes = fixture("serverinfo_packet_v3.bin");
        let info = wire::parse_server_info(payload(&bytes)).expect("decodes");
        same_but_name_padding(&server_info(&info).expect("encodes"), &bytes, "Motive");
        let bytes = fixture("connect_packet_v3.bin");
        let Ok(Message::Connect(sender)) = wire::parse_message(&bytes, None) else {
            panic!("connect");
        };
        same_but_name_padding(&connect(&sender).expect("encodes"), &bytes, "NatNetLib");
        assert_eq!(
            request_model_defs(),
            fixture("requestmodeldef_packet_v3.bin")
        );
    }

    #[test]
    fn synthetic_frames_round_trip_in_every_layout() {
        for v in VERSIONS {
            let f = sample_frame(77, v);
            let bytes = frame(&f, v).expect("encodes");
            let back = parse_frame(payload(&bytes), v).expect("decodes");
            assert_eq!(back, f, "{v}");
            let (layout, inferred) = wire::infer_frame(payload(&bytes), None).expect("inferred");
            assert_eq!(layout, FrameLayout::of(v).expect("layout"), "{v}");
            assert_eq!(inferred, f);
        }
        // 4.1+ content really is there: assets, precision timestamp.
        let f = parse_frame(
            payload(
                &frame(&sample_frame(1, Version::new(4, 2)), Version::new(4, 2)).expect("encodes"),
            ),
            Version::new(4, 2),
        )
        .expect("decodes");
        assert_eq!(f.assets.len(), 1);
        assert_eq!(f.assets[0].rigid_bodies[0].id, 90);
        assert_eq!(f.assets[0].markers.len(), 2);
        assert_eq!(f.precision_time.map(|p| p.seconds), Some(1_700_000_000));
        assert!(f.models_changed());
    }

    #[test]
    fn empty_frame_sizes_match_the_reference() {
        // Header 4 + frame number 4 + 7 counts (3.x) + 46-byte suffix; 4.1: 8 (count, size)
        // pairs + 54-byte suffix.
        let v30 = Version::new(3, 0);
        let v41 = Version::new(4, 1);
        assert_eq!(
            frame(&Frame::empty(1, v30), v30).map(|b| b.len()),
            Ok(4 + 4 + 28 + 46)
        );
        assert_eq!(
            frame(&Frame::empty(1, v41), v41).map(|b| b.len()),
            Ok(4 + 4 + 64 + 54)
        );
    }

    #[test]
    fn a_4_1_frame_is_not_taken_for_3_0_nor_the_reverse() {
        let v30 = Version::new(3, 0);
        let v41 = Version::new(4, 1);
        for f in [Frame::empty(5, v41), sample_frame(5, v41)] {
            let bytes = frame(&f, v41).expect("encodes");
            let e = parse_frame(payload(&bytes), v30).expect_err("4.1 as 3.0");
            assert!(
                matches!(
                    e,
                    WireError::BadEndTag { .. }
                        | WireError::TrailingBytes { .. }
                        | WireError::BadCount { .. }
                        | WireError::Truncated { .. }
                ),
                "{e:?}"
            );
        }
        let bytes = frame(&sample_frame(5, v30), v30).expect("encodes");
        assert!(parse_frame(payload(&bytes), v41).is_err(), "3.0 as 4.1");
        // The empty 4.1 frame read as 3.0: the first size field (0) reads as a count, so the
        // sections shift and the parse ends off the end-of-data tag.
        let bytes = frame(&Frame::empty(5, v41), v41).expect("encodes");
        assert!(matches!(
            parse_frame(payload(&bytes), v30),
            Err(WireError::TrailingBytes { .. } | WireError::BadEndTag { .. })
        ));
    }

    #[test]
    fn synthetic_model_defs_round_trip_in_every_layout() {
        for v in VERSIONS {
            let d = sample_model_defs(v);
            let bytes = model_defs(&d, v).expect("encodes");
            assert_eq!(
                parse_model_defs(payload(&bytes), v).expect("decodes"),
                d,
                "{v}"
            );
            let (inferred, back) = wire::infer_model_defs(payload(&bytes)).expect("inferred");
            assert_eq!(back, d, "{v} inferred as {inferred}");
            assert_eq!(
                wire::model_defs_layout(inferred),
                wire::model_defs_layout(v),
                "{v}"
            );
            // Decoding with a neighbouring layout fails.
            for other in VERSIONS {
                if wire::model_defs_layout(other) != wire::model_defs_layout(v) {
                    assert!(
                        parse_model_defs(payload(&bytes), other).is_err(),
                        "{v} decoded as {other}"
                    );
                }
            }
        }
        let d = parse_model_defs(
            payload(
                &model_defs(&sample_model_defs(Version::new(4, 2)), Version::new(4, 2))
                    .expect("encodes"),
            ),
            Version::new(4, 2),
        )
        .expect("decodes");
        let husky = d.rigid_bodies().next().expect("a body");
        assert_eq!(husky.rotation_offset, Some([0.0, 0.0, 0.0, 1.0]));
        assert_eq!(husky.markers[2].name.as_deref(), Some("husky_3"));
        assert!(
            d.descriptions
                .iter()
                .any(|d| matches!(d, DataDescription::Asset(a) if a.name == "glove"))
        );
        assert!(
            d.descriptions.iter().any(
                |d| matches!(d, DataDescription::Unknown { kind: 42, body } if body.len() == 5)
            )
        );
    }

    #[test]
    fn what_a_layout_cannot_carry_is_refused() {
        let v30 = Version::new(3, 0);
        let v41 = Version::new(4, 1);
        let e = frame(&sample_frame(1, v41), v30).expect_err("assets in 3.0");
        assert!(matches!(e, EncodeError::NotInLayout { .. }), "{e}");
        let e = model_defs(&sample_model_defs(Version::new(4, 2)), v41).expect_err("rotation");
        assert!(e.to_string().contains("rotation offsets"), "{e}");
        let e = model_defs(&sample_model_defs(Version::new(4, 0)), v30).expect_err("names");
        assert!(e.to_string().contains("marker names"), "{e}");
        assert!(matches!(
            frame(&Frame::empty(1, Version::new(2, 9)), Version::new(2, 9)),
            Err(EncodeError::Version { .. })
        ));
        let mut too_big = Frame::empty(1, v30);
        too_big.other_markers = vec![[0.0; 3]; 6000];
        assert!(matches!(
            frame(&too_big, v30),
            Err(EncodeError::TooLarge { .. })
        ));
        assert!(request("a\0b").is_err());
        let long = Sender {
            app_name: "x".repeat(256),
            app_version: [0; 4],
            natnet_version: [0; 4],
            options: None,
        };
        assert!(connect(&long).is_err());
    }

    #[test]
    fn requests_decode() {
        assert_eq!(
            wire::parse_message(&keepalive(), None),
            Ok(Message::KeepAlive)
        );
        assert_eq!(
            wire::parse_message(&disconnect(), None),
            Ok(Message::Disconnect)
        );
        assert_eq!(
            wire::parse_message(&request("FrameRate").expect("encodes"), None),
            Ok(Message::Request("FrameRate".into()))
        );
        let sender = Sender {
            app_name: "coop-teleop".into(),
            app_version: [0, 1, 0, 0],
            natnet_version: [4, 3, 0, 0],
            options: Some(ConnectOptions {
                subscribed_data_only: true,
                bitstream: [4, 1, 0, 0],
            }),
        };
        let bytes = connect(&sender).expect("encodes");
        assert_eq!(bytes.len(), 4 + 264 + 5);
        assert_eq!(
            wire::parse_message(&bytes, None),
            Ok(Message::Connect(sender))
        );
    }
}
