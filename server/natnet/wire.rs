//! The NatNet wire format: a pure parser (no I/O) of the packets OptiTrack Motive sends and
//! receives, for bitstreams 2.0 to 2.11 (legacy), 3.0, 3.1, 4.0, 4.1 and 4.2+.
//!
//! The layouts follow `/work/shared/reference/natnet-format.md` (the project's research notes on
//! the NaturalPoint SDK samples) and were checked against real Motive captures
//! (`tests/fixtures/natnet/`). Everything is little-endian and packed.
//!
//! Robustness: every read is bounded and returns a [`WireError`] naming what was being read and
//! at which byte offset; offsets count from the first byte of the datagram, header included,
//! also when a function is given only the payload. Counts read from the wire are checked
//! against the bytes that remain before anything is allocated, so a bogus count can neither
//! panic nor allocate much more than the datagram's own size. No input makes this module panic.
//!
//! Versions: the layout of a frame or of model definitions depends on the stream's bitstream
//! version, which SERVERINFO announces (bytes 260..263). A frame must end exactly with its
//! end-of-data tag (0) at the end of the payload; a parse that ends elsewhere means the version
//! is wrong, which [`infer_frame`] and [`infer_model_defs`] use to find the layout when no
//! SERVERINFO was seen.

use std::fmt;
use std::net::Ipv4Addr;
use std::str::FromStr;

/// Client → server: connect (payload: a [`Sender`]).
pub const NAT_CONNECT: u16 = 0;
/// Server → client: who the server is and what it streams ([`ServerInfo`]).
pub const NAT_SERVERINFO: u16 = 1;
/// Client → server: a command string.
pub const NAT_REQUEST: u16 = 2;
/// Server → client: the answer to a command.
pub const NAT_RESPONSE: u16 = 3;
/// Client → server: send the model definitions (empty payload).
pub const NAT_REQUEST_MODELDEF: u16 = 4;
/// Server → client: the model definitions ([`ModelDefs`]).
pub const NAT_MODELDEF: u16 = 5;
/// Client → server: send one frame (empty payload).
pub const NAT_REQUEST_FRAMEOFDATA: u16 = 6;
/// Server → data channel: one frame of motion capture data ([`Frame`]).
pub const NAT_FRAMEOFDATA: u16 = 7;
/// Server → client: a text message.
pub const NAT_MESSAGESTRING: u16 = 8;
/// Client → server: disconnect.
pub const NAT_DISCONNECT: u16 = 9;
/// Client → server: keep a unicast subscription alive (empty payload).
pub const NAT_KEEPALIVE: u16 = 10;
/// Server → client: the server dropped the client for silence.
pub const NAT_DISCONNECTBYTIMEOUT: u16 = 11;
/// Client → server: clock probe (u64 client time).
pub const NAT_ECHOREQUEST: u16 = 12;
/// Server → client: echoed client time and server ticks.
pub const NAT_ECHORESPONSE: u16 = 13;
/// Client → broadcast: find servers (payload like CONNECT).
pub const NAT_DISCOVERY: u16 = 14;
/// Server → client: the request was not understood.
pub const NAT_UNRECOGNIZED_REQUEST: u16 = 100;

/// Bytes of the packet header (message id, payload length).
pub const HEADER_LEN: usize = 4;
/// Largest payload a header can announce.
pub const MAX_PAYLOAD: usize = u16::MAX as usize;
/// Length of the fixed, NUL-padded name field of CONNECT and SERVERINFO.
pub const NAME_FIELD_LEN: usize = 256;
/// Payload length of a pre-3.0 SERVERINFO (name and versions only).
pub const SERVERINFO_LEGACY_LEN: usize = 264;
/// Payload length of a 3.0+ SERVERINFO (with clock, port and multicast fields).
pub const SERVERINFO_LEN: usize = 279;

/// Rigid-body params bit 0: the body was tracked in this frame.
pub const RB_TRACKING_VALID: u16 = 0x01;
/// Frame params bit 0: Motive is recording.
pub const FRAME_RECORDING: u16 = 0x01;
/// Frame params bit 1: the list of tracked models changed; request the model definitions again.
pub const FRAME_MODELS_CHANGED: u16 = 0x02;

/// The name of a message id, for logs ("FRAMEOFDATA"), or "unknown".
pub fn message_name(id: u16) -> &'static str {
    match id {
        NAT_CONNECT => "CONNECT",
        NAT_SERVERINFO => "SERVERINFO",
        NAT_REQUEST => "REQUEST",
        NAT_RESPONSE => "RESPONSE",
        NAT_REQUEST_MODELDEF => "REQUEST_MODELDEF",
        NAT_MODELDEF => "MODELDEF",
        NAT_REQUEST_FRAMEOFDATA => "REQUEST_FRAMEOFDATA",
        NAT_FRAMEOFDATA => "FRAMEOFDATA",
        NAT_MESSAGESTRING => "MESSAGESTRING",
        NAT_DISCONNECT => "DISCONNECT",
        NAT_KEEPALIVE => "KEEPALIVE",
        NAT_DISCONNECTBYTIMEOUT => "DISCONNECTBYTIMEOUT",
        NAT_ECHOREQUEST => "ECHOREQUEST",
        NAT_ECHORESPONSE => "ECHORESPONSE",
        NAT_DISCOVERY => "DISCOVERY",
        NAT_UNRECOGNIZED_REQUEST => "UNRECOGNIZED_REQUEST",
        _ => "unknown",
    }
}

/// Why bytes did not decode. Offsets count from the start of the datagram (header included).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the field needs.
    #[error("truncated: {what} at byte {offset} needs {needed} bytes, only {available} left")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Where.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes that remain.
        available: usize,
    },
    /// A count that is negative or cannot fit in the bytes that remain.
    #[error(
        "impossible count: {what} at byte {offset} is {count}, but {remaining} bytes left hold at most {max}"
    )]
    BadCount {
        /// What was counted.
        what: &'static str,
        /// Where the count is.
        offset: usize,
        /// The count read.
        count: i64,
        /// Bytes left after the count.
        remaining: usize,
        /// Largest count those bytes could hold.
        max: usize,
    },
    /// A 4.1+ section or description size that is negative or runs past the end.
    #[error("bad size: {what} at byte {offset} is {size}, but only {remaining} bytes follow")]
    BadSize {
        /// What the size is of.
        what: &'static str,
        /// Where the size is.
        offset: usize,
        /// The size read.
        size: i64,
        /// Bytes left after it.
        remaining: usize,
    },
    /// A 4.1+ section or description whose contents do not fill its announced size.
    #[error(
        "size mismatch: {what} at byte {offset} announces {size} bytes but its contents take {used}: wrong bitstream version?"
    )]
    SizeMismatch {
        /// What the size is of.
        what: &'static str,
        /// Where its contents start.
        offset: usize,
        /// The announced size.
        size: usize,
        /// Bytes the contents took.
        used: usize,
    },
    /// A NUL-terminated string with no NUL before the end.
    #[error("unterminated string: {what} at byte {offset} has no NUL before the end")]
    Unterminated {
        /// Which string.
        what: &'static str,
        /// Where it starts.
        offset: usize,
    },
    /// The header's length does not match the datagram.
    #[error(
        "length mismatch: the header announces a {declared}-byte payload, the datagram carries {actual}"
    )]
    LengthMismatch {
        /// Payload length in the header.
        declared: usize,
        /// Bytes after the header.
        actual: usize,
    },
    /// A message of another kind than the function decodes.
    #[error("expected message {expected} ({expected_name}), got {got} ({got_name})")]
    WrongMessage {
        /// The id wanted.
        expected: u16,
        /// Its name.
        expected_name: &'static str,
        /// The id found.
        got: u16,
        /// Its name.
        got_name: &'static str,
    },
    /// The end-of-data tag of a frame is not 0.
    #[error("end-of-data tag at byte {offset} is {value}, not 0: wrong bitstream version?")]
    BadEndTag {
        /// Where the tag is.
        offset: usize,
        /// Its value.
        value: i32,
    },
    /// Bytes left after the last field.
    #[error(
        "{what} ends at byte {offset} but the payload goes on to byte {end}: wrong bitstream version?"
    )]
    TrailingBytes {
        /// What ended.
        what: &'static str,
        /// Where it ended.
        offset: usize,
        /// Where the payload ends.
        end: usize,
    },
    /// A bitstream version whose layout is not known.
    #[error("bitstream {version} is not supported: {reason}")]
    UnsupportedVersion {
        /// The version.
        version: Version,
        /// Why.
        reason: &'static str,
    },
    /// A data description type that cannot be decoded (or skipped) in this version.
    #[error("data description at byte {offset} has type {kind}, {reason}")]
    UnknownDescription {
        /// The type read.
        kind: i32,
        /// Where it is.
        offset: usize,
        /// Why it cannot be decoded.
        reason: &'static str,
    },
    /// Version inference found no layout that decodes the payload exactly.
    #[error("no known bitstream layout decodes this {what} exactly: {attempts}")]
    NoLayoutFits {
        /// Frame or model definitions.
        what: &'static str,
        /// What each candidate layout said, newest first.
        attempts: String,
    },
}

/// A NatNet bitstream version (major.minor; build and revision do not change layouts).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    /// Major number.
    pub major: u8,
    /// Minor number.
    pub minor: u8,
}

impl Version {
    /// `major.minor`.
    pub const fn new(major: u8, minor: u8) -> Self {
        Version { major, minor }
    }

    /// From the four version bytes of CONNECT or SERVERINFO (major, minor, build, revision).
    pub const fn from_bytes(bytes: [u8; 4]) -> Self {
        Version::new(bytes[0], bytes[1])
    }

    /// True when this version is `major.minor` or later.
    pub fn at_least(self, major: u8, minor: u8) -> bool {
        self >= Version::new(major, minor)
    }

    /// Refuses versions whose layouts are not known: below 2.0, 2.12 to 2.255, 3.2 to 3.255, and
    /// 5.0 and later. 4.4+ is decoded with the 4.2/4.3 layout (unverified: no source described
    /// it; a change would show as an end-tag or size mismatch).
    pub fn check_supported(self) -> Result<(), WireError> {
        let reason = match (self.major, self.minor) {
            (0 | 1, _) => {
                "NatNet 1.x and unnamed versions are not decoded (layouts before 2.0 are not documented here)"
            }
            (2, m) if m > 11 => {
                "NatNet 2.x ends at 2.11 (Motive 1.10); this version does not exist"
            }
            (3, m) if m > 1 => "NatNet 3.x has only 3.0 and 3.1; this version does not exist",
            (m, _) if m > 4 => "bitstreams after 4.x are not known",
            _ => return Ok(()),
        };
        Err(WireError::UnsupportedVersion {
            version: self,
            reason,
        })
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

impl FromStr for Version {
    type Err = String;

    /// Parses "M.m" or "M.m.b.r" (build and revision are ignored).
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.trim().split('.').collect();
        if !(2..=4).contains(&parts.len()) {
            return Err(format!(
                "`{s}` is not a version: write major.minor, e.g. 3.0 or 4.1"
            ));
        }
        let mut numbers = parts.iter().map(|p| p.parse::<u8>());
        match (numbers.next(), numbers.next()) {
            (Some(Ok(major)), Some(Ok(minor))) if numbers.all(|n| n.is_ok()) => {
                Ok(Version::new(major, minor))
            }
            _ => Err(format!(
                "`{s}` is not a version: write major.minor with numbers 0-255, e.g. 3.0 or 4.1"
            )),
        }
    }
}

/// Four version bytes as "a.b.c.d".
pub fn version_string(bytes: [u8; 4]) -> String {
    let [a, b, c, d] = bytes;
    format!("{a}.{b}.{c}.{d}")
}

/// The distinct frame layouts; each covers a range of bitstream versions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameLayout {
    /// 2.0: per-body marker arrays, mean error; no skeletons.
    V2_0,
    /// 2.1-2.2: skeletons.
    V2_1,
    /// 2.3-2.5: labeled markers (no params, no timestamp).
    V2_3,
    /// 2.6: params (bodies, labeled markers, frame) and an f32 timestamp.
    V2_6,
    /// 2.7-2.8: f64 timestamp.
    V2_7,
    /// 2.9-2.10: force plates.
    V2_9,
    /// 2.11: devices.
    V2_11,
    /// 3.0-4.0: no per-body markers, residuals, camera tick stamps.
    V3_0,
    /// 4.1 and later: section sizes, assets, precision timestamp.
    V4_1,
}

impl FrameLayout {
    /// The order [`infer_frame`] tries layouts in: newest first, because a modern Motive is the
    /// likely sender and its size fields make a false fit of an older stream very unlikely.
    pub const INFERENCE_ORDER: [FrameLayout; 9] = [
        FrameLayout::V4_1,
        FrameLayout::V3_0,
        FrameLayout::V2_11,
        FrameLayout::V2_9,
        FrameLayout::V2_7,
        FrameLayout::V2_6,
        FrameLayout::V2_3,
        FrameLayout::V2_1,
        FrameLayout::V2_0,
    ];

    /// The layout of a version's frames.
    pub fn of(version: Version) -> Result<FrameLayout, WireError> {
        version.check_supported()?;
        let v = |major, minor| version.at_least(major, minor);
        Ok(if v(4, 1) {
            FrameLayout::V4_1
        } else if v(3, 0) {
            FrameLayout::V3_0
        } else if v(2, 11) {
            FrameLayout::V2_11
        } else if v(2, 9) {
            FrameLayout::V2_9
        } else if v(2, 7) {
            FrameLayout::V2_7
        } else if v(2, 6) {
            FrameLayout::V2_6
        } else if v(2, 3) {
            FrameLayout::V2_3
        } else if v(2, 1) {
            FrameLayout::V2_1
        } else {
            FrameLayout::V2_0
        })
    }

    /// The oldest version with this layout (used to decode with it).
    pub fn version(self) -> Version {
        match self {
            FrameLayout::V2_0 => Version::new(2, 0),
            FrameLayout::V2_1 => Version::new(2, 1),
            FrameLayout::V2_3 => Version::new(2, 3),
            FrameLayout::V2_6 => Version::new(2, 6),
            FrameLayout::V2_7 => Version::new(2, 7),
            FrameLayout::V2_9 => Version::new(2, 9),
            FrameLayout::V2_11 => Version::new(2, 11),
            FrameLayout::V3_0 => Version::new(3, 0),
            FrameLayout::V4_1 => Version::new(4, 1),
        }
    }

    /// The versions sharing this layout, for messages ("3.0-4.0").
    pub fn versions(self) -> &'static str {
        match self {
            FrameLayout::V2_0 => "2.0",
            FrameLayout::V2_1 => "2.1-2.2",
            FrameLayout::V2_3 => "2.3-2.5",
            FrameLayout::V2_6 => "2.6",
            FrameLayout::V2_7 => "2.7-2.8",
            FrameLayout::V2_9 => "2.9-2.10",
            FrameLayout::V2_11 => "2.11",
            FrameLayout::V3_0 => "3.0-4.0",
            FrameLayout::V4_1 => "4.1+",
        }
    }
}

impl fmt::Display for FrameLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.versions())
    }
}

/// The sending application of CONNECT and DISCOVERY (`sSender`, plus connection options).
#[derive(Clone, Debug, PartialEq)]
pub struct Sender {
    /// Application name (NUL-padded 256-byte field on the wire).
    pub app_name: String,
    /// Application version bytes.
    pub app_version: [u8; 4],
    /// NatNet version bytes of the sender.
    pub natnet_version: [u8; 4],
    /// Connection options (SDK 4.x clients send them; 3.0 clients do not).
    pub options: Option<ConnectOptions>,
}

/// Options of a CONNECT (`sConnectionOptions`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConnectOptions {
    /// Only subscribed data (unicast).
    pub subscribed_data_only: bool,
    /// Requested bitstream; 0.0.0.0 asks for the server's newest.
    pub bitstream: [u8; 4],
}

/// SERVERINFO: the server's name and versions, and (3.0+) its clock and data channel.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerInfo {
    /// Server application ("Motive").
    pub app_name: String,
    /// Server application version bytes (e.g. 2.1.0.0).
    pub app_version: [u8; 4],
    /// The bitstream version the server streams (bytes 260..263): choose the decoder from it.
    pub natnet_version: [u8; 4],
    /// Clock and data channel; absent in the 264-byte pre-3.0 form.
    pub connection: Option<ConnectionInfo>,
}

impl ServerInfo {
    /// The stream's bitstream version.
    pub fn bitstream(&self) -> Version {
        Version::from_bytes(self.natnet_version)
    }

    /// Ticks per second of the frame tick stamps, when announced and non-zero.
    pub fn clock_hz(&self) -> Option<u64> {
        self.connection.map(|c| c.clock_hz).filter(|hz| *hz > 0)
    }
}

/// The 3.0+ tail of SERVERINFO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConnectionInfo {
    /// HighResClockFrequency: ticks per second of the frame tick stamps.
    pub clock_hz: u64,
    /// Data port.
    pub data_port: u16,
    /// True when frames go to the multicast group.
    pub multicast: bool,
    /// The multicast group.
    pub multicast_group: Ipv4Addr,
}

/// The answer to a REQUEST.
#[derive(Clone, Debug, PartialEq)]
pub enum Response {
    /// A 4-byte value (an i32 status, or e.g. an f32 frame rate: see [`Response::as_f32`]).
    Value([u8; 4]),
    /// A text answer (e.g. "Bitstream,4.1").
    Text(String),
}

impl Response {
    /// The value as an i32.
    pub fn as_i32(&self) -> Option<i32> {
        match self {
            Response::Value(b) => Some(i32::from_le_bytes(*b)),
            Response::Text(_) => None,
        }
    }

    /// The value as an f32.
    pub fn as_f32(&self) -> Option<f32> {
        match self {
            Response::Value(b) => Some(f32::from_le_bytes(*b)),
            Response::Text(_) => None,
        }
    }

    /// The bitstream version of a "Bitstream,M.m…" answer (the server confirming a change).
    pub fn bitstream(&self) -> Option<Version> {
        match self {
            Response::Text(t) => t.strip_prefix("Bitstream,")?.trim().parse().ok(),
            Response::Value(_) => None,
        }
    }
}

/// One marker of a pre-3.0 rigid body (the per-body marker arrays removed in 3.0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMarker {
    /// Position, metres.
    pub position: [f32; 3],
    /// Marker id.
    pub id: i32,
    /// Marker size, metres.
    pub size: f32,
}

/// One rigid body (or skeleton bone, or asset body) in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyData {
    /// Streaming id (for bones `skeleton_id << 16 | bone_id`).
    pub id: i32,
    /// Position, metres, in Motive's frame.
    pub position: [f32; 3],
    /// Orientation quaternion as x, y, z, w, in Motive's frame.
    pub orientation: [f32; 4],
    /// Pre-3.0 only: the body's markers (empty from 3.0).
    pub markers: Vec<BodyMarker>,
    /// Mean marker error, metres.
    pub mean_error: f32,
    /// Params (2.6+): bit 0 = tracking valid. `None` before 2.6.
    pub params: Option<u16>,
}

impl RigidBodyData {
    /// True when Motive tracked the body in this frame (params bit 0).
    ///
    /// Streams before 2.6 carry no params and so no flag: their bodies are treated as valid,
    /// because nothing on the wire says otherwise (an untracked body then shows its last or a
    /// zero pose; check the mean error if that matters).
    pub fn tracking_valid(&self) -> bool {
        self.params.is_none_or(|p| p & RB_TRACKING_VALID != 0)
    }
}

/// A named marker set's markers in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSetData {
    /// Marker set name.
    pub name: String,
    /// Marker positions, metres.
    pub markers: Vec<[f32; 3]>,
}

/// A skeleton in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonData {
    /// Skeleton id.
    pub id: i32,
    /// Bones.
    pub bones: Vec<RigidBodyData>,
}

/// A labeled marker in a frame (also the marker entries of assets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabeledMarker {
    /// `model_id << 16 | marker_id` (model 0 = unlabeled).
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Diameter, metres.
    pub size: f32,
    /// Params (2.6+): 0x01 occluded, 0x02 point-cloud solved, 0x04 model solved, …
    pub params: Option<u16>,
    /// Residual, metres per ray (3.0+).
    pub residual: Option<f32>,
}

/// A trained markerset asset in a frame (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetData {
    /// Asset id.
    pub id: i32,
    /// Its rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Its markers.
    pub markers: Vec<LabeledMarker>,
}

/// A force plate's or device's channels in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalogData {
    /// Plate or device id.
    pub id: i32,
    /// Per channel, the samples of this frame.
    pub channels: Vec<Vec<f32>>,
}

/// The server's high-resolution clock ticks of a 3.0+ frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CameraTicks {
    /// Camera mid-exposure.
    pub mid_exposure: u64,
    /// Camera data received by Motive.
    pub data_received: u64,
    /// Frame transmitted.
    pub transmit: u64,
}

/// The 4.1+ precision timestamp (e.g. PTP).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrecisionTime {
    /// Seconds.
    pub seconds: u32,
    /// Fractional seconds.
    pub fraction: u32,
}

/// One FRAMEOFDATA, every section decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame number.
    pub frame_number: i32,
    /// Named marker sets.
    pub marker_sets: Vec<MarkerSetData>,
    /// Legacy "other" (unlabeled) markers.
    pub other_markers: Vec<[f32; 3]>,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Skeletons (2.1+).
    pub skeletons: Vec<SkeletonData>,
    /// Assets (4.1+).
    pub assets: Vec<AssetData>,
    /// Labeled markers (2.3+).
    pub labeled_markers: Vec<LabeledMarker>,
    /// Force plates (2.9+).
    pub force_plates: Vec<AnalogData>,
    /// Devices (2.11+).
    pub devices: Vec<AnalogData>,
    /// Pre-3.0 only: the raw `fLatency` field. Its meaning varied (Motive 1.7 and 1.9 put the
    /// frame timestamp there), so it is reported but never used as a latency.
    pub legacy_latency: Option<f32>,
    /// SMPTE timecode (hh<<24 | mm<<16 | ss<<8 | frame).
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// Seconds since Motive started (2.6+; f32 on the wire in 2.6).
    pub timestamp: Option<f64>,
    /// Tick stamps (3.0+).
    pub ticks: Option<CameraTicks>,
    /// Precision timestamp (4.1+).
    pub precision_time: Option<PrecisionTime>,
    /// Frame params (2.6+): [`FRAME_RECORDING`], [`FRAME_MODELS_CHANGED`], others informational.
    pub params: Option<u16>,
}

impl Frame {
    /// An empty frame (no data, zero stamps) in the shape of `version`'s layout: the start of a
    /// synthetic frame.
    pub fn empty(frame_number: i32, version: Version) -> Frame {
        Frame {
            frame_number,
            marker_sets: Vec::new(),
            other_markers: Vec::new(),
            rigid_bodies: Vec::new(),
            skeletons: Vec::new(),
            assets: Vec::new(),
            labeled_markers: Vec::new(),
            force_plates: Vec::new(),
            devices: Vec::new(),
            legacy_latency: (!version.at_least(3, 0)).then_some(0.0),
            timecode: 0,
            timecode_subframe: 0,
            timestamp: version.at_least(2, 6).then_some(0.0),
            ticks: version.at_least(3, 0).then_some(CameraTicks {
                mid_exposure: 0,
                data_received: 0,
                transmit: 0,
            }),
            precision_time: version.at_least(4, 1).then_some(PrecisionTime {
                seconds: 0,
                fraction: 0,
            }),
            params: version.at_least(2, 6).then_some(0),
        }
    }

    /// The model-list-changed bit: request the model definitions again.
    pub fn models_changed(&self) -> bool {
        self.params.is_some_and(|p| p & FRAME_MODELS_CHANGED != 0)
    }

    /// System latency, camera mid-exposure to transmit, seconds, given the server's clock
    /// (SERVERINFO); `None` before 3.0, without a clock, or when the stamps run backwards.
    pub fn latency_s(&self, clock_hz: Option<u64>) -> Option<f64> {
        let t = self.ticks?;
        ticks_to_s(t.transmit.checked_sub(t.mid_exposure)?, clock_hz?)
    }

    /// Software latency, data received to transmit, seconds (as [`Frame::latency_s`]).
    pub fn software_latency_s(&self, clock_hz: Option<u64>) -> Option<f64> {
        let t = self.ticks?;
        ticks_to_s(t.transmit.checked_sub(t.data_received)?, clock_hz?)
    }
}

fn ticks_to_s(ticks: u64, clock_hz: u64) -> Option<f64> {
    (clock_hz > 0).then(|| ticks as f64 / clock_hz as f64)
}

/// A marker set description.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSetDesc {
    /// Name.
    pub name: String,
    /// Marker names.
    pub markers: Vec<String>,
}

/// One marker of a rigid-body description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct BodyMarkerDesc {
    /// Position in the body frame, metres.
    pub position: [f32; 3],
    /// Required active label (0 = none).
    pub required_label: i32,
    /// Marker name (4.0+).
    pub name: Option<String>,
}

/// A rigid-body description (also skeleton bones and asset bodies).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyDesc {
    /// Name.
    pub name: String,
    /// Streaming id.
    pub id: i32,
    /// Parent id (-1 = none).
    pub parent_id: i32,
    /// Offset from the parent, metres.
    pub offset: [f32; 3],
    /// Rotation offset from the parent, x, y, z, w (4.2+).
    pub rotation_offset: Option<[f32; 4]>,
    /// Markers (3.0+; empty before).
    pub markers: Vec<BodyMarkerDesc>,
}

/// A skeleton description.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonDesc {
    /// Name.
    pub name: String,
    /// Id.
    pub id: i32,
    /// Bone descriptions (parent ids give the hierarchy).
    pub bones: Vec<RigidBodyDesc>,
}

/// A force plate description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct ForcePlateDesc {
    /// Id.
    pub id: i32,
    /// Serial number.
    pub serial: String,
    /// Width.
    pub width: f32,
    /// Length.
    pub length: f32,
    /// Electrical centre offset.
    pub origin: [f32; 3],
    /// 12×12 calibration matrix, row-major.
    pub calibration: Vec<f32>,
    /// Four corners.
    pub corners: [[f32; 3]; 4],
    /// Plate type.
    pub plate_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channels: Vec<String>,
}

/// A device description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceDesc {
    /// Id.
    pub id: i32,
    /// Name.
    pub name: String,
    /// Serial number.
    pub serial: String,
    /// Device type.
    pub device_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channels: Vec<String>,
}

/// A camera description.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraDesc {
    /// Name ("Prime 13 #28108").
    pub name: String,
    /// Position, metres.
    pub position: [f32; 3],
    /// Orientation x, y, z, w.
    pub orientation: [f32; 4],
}

/// One marker of an asset description (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetMarkerDesc {
    /// Name.
    pub name: String,
    /// Id.
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Size, metres.
    pub size: f32,
    /// Params (bit 0 = active).
    pub params: u16,
}

/// An asset (trained markerset) description (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetDesc {
    /// Name.
    pub name: String,
    /// Asset type (1 = trained markerset).
    pub asset_type: i32,
    /// Id.
    pub id: i32,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyDesc>,
    /// Markers.
    pub markers: Vec<AssetMarkerDesc>,
}

/// One data description of MODELDEF.
#[derive(Clone, Debug, PartialEq)]
pub enum DataDescription {
    /// Type 0.
    MarkerSet(MarkerSetDesc),
    /// Type 1.
    RigidBody(RigidBodyDesc),
    /// Type 2.
    Skeleton(SkeletonDesc),
    /// Type 3.
    ForcePlate(ForcePlateDesc),
    /// Type 4.
    Device(DeviceDesc),
    /// Type 5.
    Camera(CameraDesc),
    /// Type 6 (4.1+).
    Asset(AssetDesc),
    /// A type this parser does not know, skipped thanks to its 4.1+ size field.
    Unknown {
        /// The type.
        kind: i32,
        /// Its raw body.
        body: Vec<u8>,
    },
}

impl DataDescription {
    /// The wire type number.
    pub fn kind(&self) -> i32 {
        match self {
            DataDescription::MarkerSet(_) => 0,
            DataDescription::RigidBody(_) => 1,
            DataDescription::Skeleton(_) => 2,
            DataDescription::ForcePlate(_) => 3,
            DataDescription::Device(_) => 4,
            DataDescription::Camera(_) => 5,
            DataDescription::Asset(_) => 6,
            DataDescription::Unknown { kind, .. } => *kind,
        }
    }
}

/// MODELDEF: the data descriptions, in wire order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelDefs {
    /// The descriptions.
    pub descriptions: Vec<DataDescription>,
}

impl ModelDefs {
    /// The rigid-body descriptions.
    pub fn rigid_bodies(&self) -> impl Iterator<Item = &RigidBodyDesc> {
        self.descriptions.iter().filter_map(|d| match d {
            DataDescription::RigidBody(rb) => Some(rb),
            _ => None,
        })
    }

    /// The rigid-body streaming ids with their names.
    pub fn rigid_body_names(&self) -> Vec<(i32, String)> {
        self.rigid_bodies()
            .map(|rb| (rb.id, rb.name.clone()))
            .collect()
    }
}

/// Any decoded message.
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    /// CONNECT.
    Connect(Sender),
    /// SERVERINFO.
    ServerInfo(ServerInfo),
    /// REQUEST with its command.
    Request(String),
    /// RESPONSE.
    Response(Response),
    /// REQUEST_MODELDEF.
    RequestModelDef,
    /// MODELDEF, decoded with `version`.
    ModelDef {
        /// The descriptions.
        defs: ModelDefs,
        /// The version used (the given one, or the inferred layout's).
        version: Version,
        /// True when the version was inferred.
        inferred: bool,
    },
    /// REQUEST_FRAMEOFDATA.
    RequestFrame,
    /// FRAMEOFDATA, decoded with `version`.
    Frame {
        /// The frame.
        frame: Box<Frame>,
        /// The version used (the given one, or the inferred layout's).
        version: Version,
        /// True when the version was inferred.
        inferred: bool,
    },
    /// MESSAGESTRING.
    MessageString(String),
    /// DISCONNECT.
    Disconnect,
    /// KEEPALIVE.
    KeepAlive,
    /// DISCONNECTBYTIMEOUT.
    DisconnectByTimeout,
    /// ECHOREQUEST with the client's stamp.
    EchoRequest(u64),
    /// ECHORESPONSE.
    EchoResponse {
        /// The echoed client stamp.
        client: u64,
        /// Server high-resolution ticks.
        server_ticks: u64,
    },
    /// DISCOVERY.
    Discovery(Sender),
    /// UNRECOGNIZED_REQUEST.
    UnrecognizedRequest,
    /// A message id this parser does not know.
    Unknown {
        /// The id.
        id: u16,
        /// Its payload length.
        len: usize,
    },
}

/// A datagram split into its header and payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Packet<'a> {
    /// Message id.
    pub id: u16,
    /// Payload (exactly the header's length).
    pub payload: &'a [u8],
}

/// Splits a datagram into message id and payload; the header's length must match exactly.
pub fn split_packet(datagram: &[u8]) -> Result<Packet<'_>, WireError> {
    let mut r = Reader::new(datagram, 0);
    let id = r.u16("message id")?;
    let declared = usize::from(r.u16("payload length")?);
    let payload = r.rest();
    if payload.len() != declared {
        return Err(WireError::LengthMismatch {
            declared,
            actual: payload.len(),
        });
    }
    Ok(Packet { id, payload })
}

/// Decodes any message. Frames and model definitions use `version` (the stream's bitstream
/// from SERVERINFO) or, when `None`, the layout inferred by [`infer_frame`] /
/// [`infer_model_defs`].
pub fn parse_message(datagram: &[u8], version: Option<Version>) -> Result<Message, WireError> {
    let packet = split_packet(datagram)?;
    let p = packet.payload;
    Ok(match packet.id {
        NAT_CONNECT => Message::Connect(parse_sender(p)?),
        NAT_DISCOVERY => Message::Discovery(parse_sender(p)?),
        NAT_SERVERINFO => Message::ServerInfo(parse_server_info(p)?),
        NAT_REQUEST => Message::Request(text(p)),
        NAT_RESPONSE => Message::Response(parse_response(p)),
        NAT_MESSAGESTRING => Message::MessageString(text(p)),
        NAT_REQUEST_MODELDEF => Message::RequestModelDef,
        NAT_REQUEST_FRAMEOFDATA => Message::RequestFrame,
        NAT_DISCONNECT => Message::Disconnect,
        NAT_KEEPALIVE => Message::KeepAlive,
        NAT_DISCONNECTBYTIMEOUT => Message::DisconnectByTimeout,
        NAT_UNRECOGNIZED_REQUEST => Message::UnrecognizedRequest,
        NAT_ECHOREQUEST => {
            let mut r = Reader::payload(p);
            Message::EchoRequest(r.u64("echo client stamp")?)
        }
        NAT_ECHORESPONSE => {
            let mut r = Reader::payload(p);
            Message::EchoResponse {
                client: r.u64("echo client stamp")?,
                server_ticks: r.u64("echo server ticks")?,
            }
        }
        NAT_MODELDEF => match version {
            Some(v) => Message::ModelDef {
                defs: parse_model_defs(p, v)?,
                version: v,
                inferred: false,
            },
            None => {
                let (version, defs) = infer_model_defs(p)?;
                Message::ModelDef {
                    defs,
                    version,
                    inferred: true,
                }
            }
        },
        NAT_FRAMEOFDATA => match version {
            Some(v) => Message::Frame {
                frame: Box::new(parse_frame(p, v)?),
                version: v,
                inferred: false,
            },
            None => {
                let (layout, frame) = infer_frame(p, None)?;
                Message::Frame {
                    frame: Box::new(frame),
                    version: layout.version(),
                    inferred: true,
                }
            }
        },
        id => Message::Unknown { id, len: p.len() },
    })
}

/// The text of a REQUEST, RESPONSE or MESSAGESTRING payload: up to the first NUL (or all of it).
fn text(payload: &[u8]) -> String {
    let end = payload
        .iter()
        .position(|b| *b == 0)
        .unwrap_or(payload.len());
    String::from_utf8_lossy(payload.get(..end).unwrap_or_default()).into_owned()
}

fn parse_response(payload: &[u8]) -> Response {
    match <[u8; 4]>::try_from(payload) {
        Ok(value) => Response::Value(value),
        Err(_) => Response::Text(text(payload)),
    }
}

/// Decodes a CONNECT or DISCOVERY payload. Bytes after the options are ignored (the SDK's
/// Python sample sends a trailing NUL).
pub fn parse_sender(payload: &[u8]) -> Result<Sender, WireError> {
    let mut r = Reader::payload(payload);
    let app_name = r.fixed_str(NAME_FIELD_LEN, "sender name")?;
    let app_version = r.array("sender app version")?;
    let natnet_version = r.array("sender NatNet version")?;
    let options = if r.remaining() >= 5 {
        Some(ConnectOptions {
            subscribed_data_only: r.u8("subscribed-data-only option")? != 0,
            bitstream: r.array("requested bitstream")?,
        })
    } else {
        None
    };
    Ok(Sender {
        app_name,
        app_version,
        natnet_version,
        options,
    })
}

/// Decodes a SERVERINFO payload: the 279-byte 3.0+ form or the 264-byte pre-3.0 form.
/// Bytes after the 3.0+ fields are ignored (room for future fields).
pub fn parse_server_info(payload: &[u8]) -> Result<ServerInfo, WireError> {
    let mut r = Reader::payload(payload);
    let app_name = r.fixed_str(NAME_FIELD_LEN, "server name")?;
    let app_version = r.array("server app version")?;
    let natnet_version = r.array("server NatNet version")?;
    let connection = if r.remaining() == 0 {
        None
    } else {
        Some(ConnectionInfo {
            clock_hz: r.u64("high-resolution clock frequency")?,
            data_port: r.u16("data port")?,
            multicast: r.u8("multicast flag")? != 0,
            multicast_group: Ipv4Addr::from(r.array::<4>("multicast group")?),
        })
    };
    Ok(ServerInfo {
        app_name,
        app_version,
        natnet_version,
        connection,
    })
}

/// Decodes a FRAMEOFDATA payload with `version`'s layout; it must end exactly with a zero
/// end-of-data tag.
pub fn parse_frame(payload: &[u8], version: Version) -> Result<Frame, WireError> {
    version.check_supported()?;
    let mut r = Reader::payload(payload);
    let frame = frame_body(&mut r, version)?;
    r.finish("frame")?;
    Ok(frame)
}

/// Decodes a FRAMEOFDATA payload of unknown version: tries `preferred` (e.g. the layout the
/// last frame had), then [`FrameLayout::INFERENCE_ORDER`] (newest first), and accepts the first
/// layout that decodes the payload exactly to a zero end-of-data tag.
///
/// Layouts differ enough (4.1+ section sizes, 3.0+ tick stamps, 2.x per-body marker arrays)
/// that a real frame fits only its own; when several fit (only contrived frames do) the order
/// decides.
pub fn infer_frame(
    payload: &[u8],
    preferred: Option<FrameLayout>,
) -> Result<(FrameLayout, Frame), WireError> {
    let mut attempts = Vec::new();
    for layout in preferred.into_iter().chain(FrameLayout::INFERENCE_ORDER) {
        if attempts.iter().any(|(l, _)| *l == layout) {
            continue;
        }
        match parse_frame(payload, layout.version()) {
            Ok(frame) => return Ok((layout, frame)),
            Err(e) => attempts.push((layout, e)),
        }
    }
    Err(WireError::NoLayoutFits {
        what: "frame",
        attempts: attempts
            .iter()
            .map(|(l, e)| format!("as {l}: {e}"))
            .collect::<Vec<_>>()
            .join("; "),
    })
}

/// Decodes a MODELDEF payload with `version`'s layout; it must be consumed exactly.
pub fn parse_model_defs(payload: &[u8], version: Version) -> Result<ModelDefs, WireError> {
    version.check_supported()?;
    let mut r = Reader::payload(payload);
    let sized = version.at_least(4, 1);
    // Each description takes at least its type and, in 4.1+, its size (an unknown type's
    // body may be empty), or else 5 bytes of body (an empty marker set).
    let n = r.count("dataset count", if sized { 8 } else { 9 })?;
    // Descriptions are large in memory: grow with what actually decodes.
    let mut descriptions = Vec::new();
    for _ in 0..n {
        let at = r.offset();
        let kind = r.i32("data description type")?;
        let description = if sized {
            let mut body = r.sized("data description size")?;
            let d = description(&mut body, kind, at, version, true)?;
            body.finish_section("data description")?;
            d
        } else {
            description(&mut r, kind, at, version, false)?
        };
        descriptions.push(description);
    }
    r.finish("model definitions")?;
    Ok(ModelDefs { descriptions })
}

/// The model-definition versions [`infer_model_defs`] tries, newest first: each stands for a
/// distinct layout (4.2 rotation offsets, 4.1 sizes, 4.0 marker names, 3.0 marker lists, and
/// 2.0 for all of 2.x, which has none of these).
pub const MODELDEF_INFERENCE_ORDER: [Version; 5] = [
    Version::new(4, 2),
    Version::new(4, 1),
    Version::new(4, 0),
    Version::new(3, 0),
    Version::new(2, 0),
];

/// The model-definition layout a version uses, for messages: "2.x", "3.0-3.1", "4.0", "4.1",
/// "4.2+".
pub fn model_defs_layout(version: Version) -> &'static str {
    if version.at_least(4, 2) {
        "4.2+"
    } else if version.at_least(4, 1) {
        "4.1"
    } else if version.at_least(4, 0) {
        "4.0"
    } else if version.at_least(3, 0) {
        "3.0-3.1"
    } else {
        "2.x"
    }
}

/// Decodes a MODELDEF payload of unknown version with each of [`MODELDEF_INFERENCE_ORDER`] and
/// keeps, among those that consume it exactly, the most plausible one (fewest empty or
/// garbled names, non-finite numbers and non-unit camera quaternions; ties go to the newer).
///
/// Plausibility matters here, unlike for frames: a 3.0 description read as 4.0 can end exactly
/// by coincidence, taking the next description's type bytes (zeros) for empty marker names.
pub fn infer_model_defs(payload: &[u8]) -> Result<(Version, ModelDefs), WireError> {
    let mut attempts = Vec::new();
    let mut best: Option<(usize, Version, ModelDefs)> = None;
    for version in MODELDEF_INFERENCE_ORDER {
        match parse_model_defs(payload, version) {
            Ok(defs) => {
                let score = implausibility(&defs);
                if best.as_ref().is_none_or(|(s, _, _)| score < *s) {
                    best = Some((score, version, defs));
                }
            }
            Err(e) => attempts.push(format!("as {version}: {e}")),
        }
    }
    match best {
        Some((_, version, defs)) => Ok((version, defs)),
        None => Err(WireError::NoLayoutFits {
            what: "model definition",
            attempts: attempts.join("; "),
        }),
    }
}

/// How many things in `defs` look like a misread: empty or garbled names, non-finite numbers,
/// camera orientations that are not unit quaternions.
fn implausibility(defs: &ModelDefs) -> usize {
    fn name(n: &str) -> usize {
        usize::from(n.is_empty() || n.chars().any(|c| c.is_control() || c == '\u{fffd}'))
    }
    fn floats(v: &[f32]) -> usize {
        v.iter().filter(|x| !x.is_finite()).count()
    }
    fn body(rb: &RigidBodyDesc) -> usize {
        name(&rb.name)
            + floats(&rb.offset)
            + rb.rotation_offset.map_or(0, |q| floats(&q))
            + rb.markers
                .iter()
                .map(|m| floats(&m.position) + m.name.as_deref().map_or(0, name))
                .sum::<usize>()
    }
    defs.descriptions
        .iter()
        .map(|d| match d {
            DataDescription::MarkerSet(m) => {
                name(&m.name) + m.markers.iter().map(|n| name(n)).sum::<usize>()
            }
            DataDescription::RigidBody(rb) => body(rb),
            DataDescription::Skeleton(s) => name(&s.name) + s.bones.iter().map(body).sum::<usize>(),
            DataDescription::Camera(c) => {
                let norm: f32 = c.orientation.iter().map(|q| q * q).sum();
                name(&c.name)
                    + floats(&c.position)
                    + floats(&c.orientation)
                    + usize::from((norm - 1.0).abs() > 1e-3)
            }
            DataDescription::Asset(a) => {
                name(&a.name)
                    + a.rigid_bodies.iter().map(body).sum::<usize>()
                    + a.markers
                        .iter()
                        .map(|m| name(&m.name) + floats(&m.position))
                        .sum::<usize>()
            }
            DataDescription::ForcePlate(_)
            | DataDescription::Device(_)
            | DataDescription::Unknown { .. } => 0,
        })
        .sum()
}

// ---------------------------------------------------------------------------------------------
// Frames

const VEC3: usize = 12;
const QUAT: usize = 16;

fn frame_body(r: &mut Reader<'_>, v: Version) -> Result<Frame, WireError> {
    let frame_number = r.i32("frame number")?;
    let marker_sets = section(r, v, "marker set", 5, |r| {
        let name = r.cstr("marker set name")?;
        let n = r.count("marker set marker count", VEC3)?;
        let markers = repeat(n, || r.vec3("marker set marker"))?;
        Ok(MarkerSetData { name, markers })
    })?;
    let other_markers = section(r, v, "other marker", VEC3, |r| r.vec3("other marker"))?;
    let rigid_bodies = section(r, v, "rigid body", rigid_body_size(v), |r| rigid_body(r, v))?;
    let skeletons = if v.at_least(2, 1) {
        section(r, v, "skeleton", 8, |r| {
            let id = r.i32("skeleton id")?;
            let n = r.count("skeleton bone count", rigid_body_size(v))?;
            let bones = repeat(n, || rigid_body(r, v))?;
            Ok(SkeletonData { id, bones })
        })?
    } else {
        Vec::new()
    };
    let assets = if v.at_least(4, 1) {
        section(r, v, "asset", 12, |r| {
            let id = r.i32("asset id")?;
            let n = r.count("asset rigid body count", rigid_body_size(v))?;
            let rigid_bodies = repeat(n, || rigid_body(r, v))?;
            let n = r.count("asset marker count", labeled_marker_size(v))?;
            let markers = repeat(n, || labeled_marker(r, v))?;
            Ok(AssetData {
                id,
                rigid_bodies,
                markers,
            })
        })?
    } else {
        Vec::new()
    };
    let labeled_markers = if v.at_least(2, 3) {
        section(r, v, "labeled marker", labeled_marker_size(v), |r| {
            labeled_marker(r, v)
        })?
    } else {
        Vec::new()
    };
    let force_plates = if v.at_least(2, 9) {
        section(r, v, "force plate", 8, |r| analog(r, "force plate"))?
    } else {
        Vec::new()
    };
    let devices = if v.at_least(2, 11) {
        section(r, v, "device", 8, |r| analog(r, "device"))?
    } else {
        Vec::new()
    };
    let legacy_latency = if v.at_least(3, 0) {
        None
    } else {
        Some(r.f32("legacy latency")?)
    };
    let timecode = r.u32("timecode")?;
    let timecode_subframe = r.u32("timecode subframe")?;
    let timestamp = if v.at_least(2, 7) {
        Some(r.f64("timestamp")?)
    } else if v.at_least(2, 6) {
        Some(f64::from(r.f32("timestamp")?))
    } else {
        None
    };
    let ticks = if v.at_least(3, 0) {
        Some(CameraTicks {
            mid_exposure: r.u64("mid-exposure ticks")?,
            data_received: r.u64("data-received ticks")?,
            transmit: r.u64("transmit ticks")?,
        })
    } else {
        None
    };
    let precision_time = if v.at_least(4, 1) {
        Some(PrecisionTime {
            seconds: r.u32("precision timestamp seconds")?,
            fraction: r.u32("precision timestamp fraction")?,
        })
    } else {
        None
    };
    let params = if v.at_least(2, 6) {
        Some(r.u16("frame params")?)
    } else {
        None
    };
    let tag_at = r.offset();
    let tag = r.i32("end-of-data tag")?;
    if tag != 0 {
        return Err(WireError::BadEndTag {
            offset: tag_at,
            value: tag,
        });
    }
    Ok(Frame {
        frame_number,
        marker_sets,
        other_markers,
        rigid_bodies,
        skeletons,
        assets,
        labeled_markers,
        force_plates,
        devices,
        legacy_latency,
        timecode,
        timecode_subframe,
        timestamp,
        ticks,
        precision_time,
        params,
    })
}

/// A counted frame section: `count`, in 4.1+ an i32 byte size of the rest, then the items.
fn section<'a, T>(
    r: &mut Reader<'a>,
    v: Version,
    what: &'static str,
    min_item: usize,
    mut item: impl FnMut(&mut Reader<'a>) -> Result<T, WireError>,
) -> Result<Vec<T>, WireError> {
    let count_at = r.offset();
    let count = r.i32(what)?;
    if v.at_least(4, 1) {
        let mut body = r.sized(what)?;
        let n = body.check_count(what, count_at, count, min_item)?;
        let items = repeat(n, || item(&mut body))?;
        body.finish_section(what)?;
        Ok(items)
    } else {
        let n = r.check_count(what, count_at, count, min_item)?;
        repeat(n, || item(r))
    }
}

fn repeat<T>(
    n: usize,
    mut item: impl FnMut() -> Result<T, WireError>,
) -> Result<Vec<T>, WireError> {
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        items.push(item()?);
    }
    Ok(items)
}

/// Smallest wire size of a rigid body entry in `v` (for count checks).
fn rigid_body_size(v: Version) -> usize {
    let legacy_markers = if v.at_least(3, 0) { 0 } else { 4 };
    let params = if v.at_least(2, 6) { 2 } else { 0 };
    4 + VEC3 + QUAT + legacy_markers + 4 + params
}

fn labeled_marker_size(v: Version) -> usize {
    let params = if v.at_least(2, 6) { 2 } else { 0 };
    let residual = if v.at_least(3, 0) { 4 } else { 0 };
    4 + VEC3 + 4 + params + residual
}

fn rigid_body(r: &mut Reader<'_>, v: Version) -> Result<RigidBodyData, WireError> {
    let id = r.i32("rigid body id")?;
    let position = r.vec3("rigid body position")?;
    let orientation = r.quat("rigid body orientation")?;
    let markers = if v.at_least(3, 0) {
        Vec::new()
    } else {
        let n = r.count("rigid body marker count", VEC3 + 4 + 4)?;
        let positions = repeat(n, || r.vec3("rigid body marker position"))?;
        let ids = repeat(n, || r.i32("rigid body marker id"))?;
        let sizes = repeat(n, || r.f32("rigid body marker size"))?;
        positions
            .into_iter()
            .zip(ids)
            .zip(sizes)
            .map(|((position, id), size)| BodyMarker { position, id, size })
            .collect()
    };
    let mean_error = r.f32("rigid body mean error")?;
    let params = if v.at_least(2, 6) {
        Some(r.u16("rigid body params")?)
    } else {
        None
    };
    Ok(RigidBodyData {
        id,
        position,
        orientation,
        markers,
        mean_error,
        params,
    })
}

fn labeled_marker(r: &mut Reader<'_>, v: Version) -> Result<LabeledMarker, WireError> {
    Ok(LabeledMarker {
        id: r.i32("labeled marker id")?,
        position: r.vec3("labeled marker position")?,
        size: r.f32("labeled marker size")?,
        params: if v.at_least(2, 6) {
            Some(r.u16("labeled marker params")?)
        } else {
            None
        },
        residual: if v.at_least(3, 0) {
            Some(r.f32("labeled marker residual")?)
        } else {
            None
        },
    })
}

fn analog(r: &mut Reader<'_>, what: &'static str) -> Result<AnalogData, WireError> {
    let id = r.i32(what)?;
    let n = r.count("channel count", 4)?;
    let channels = repeat(n, || {
        let frames = r.count("channel sample count", 4)?;
        repeat(frames, || r.f32("channel sample"))
    })?;
    Ok(AnalogData { id, channels })
}

// ---------------------------------------------------------------------------------------------
// Model definitions

/// One description body; `kind_at` is where its type was read (for errors).
fn description(
    r: &mut Reader<'_>,
    kind: i32,
    kind_at: usize,
    v: Version,
    sized: bool,
) -> Result<DataDescription, WireError> {
    let at = kind_at;
    let unknown = |reason| WireError::UnknownDescription {
        kind,
        offset: at,
        reason,
    };
    Ok(match kind {
        0 => {
            let name = r.cstr("marker set name")?;
            let n = r.count("marker set name count", 1)?;
            let markers = repeat(n, || r.cstr("marker name"))?;
            DataDescription::MarkerSet(MarkerSetDesc { name, markers })
        }
        1 => DataDescription::RigidBody(rigid_body_desc(r, v)?),
        2 => {
            let name = r.cstr("skeleton name")?;
            let id = r.i32("skeleton id")?;
            let n = r.count("skeleton bone count", rigid_body_desc_size(v))?;
            let bones = repeat(n, || rigid_body_desc(r, v))?;
            DataDescription::Skeleton(SkeletonDesc { name, id, bones })
        }
        3 if v.at_least(3, 0) => {
            let id = r.i32("force plate id")?;
            let serial = r.cstr("force plate serial")?;
            let width = r.f32("force plate width")?;
            let length = r.f32("force plate length")?;
            let origin = r.vec3("force plate origin")?;
            let calibration = repeat(144, || r.f32("force plate calibration"))?;
            let corners = [
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
            ];
            let plate_type = r.i32("force plate type")?;
            let channel_data_type = r.i32("force plate channel data type")?;
            let n = r.count("force plate channel count", 1)?;
            let channels = repeat(n, || r.cstr("force plate channel name"))?;
            DataDescription::ForcePlate(ForcePlateDesc {
                id,
                serial,
                width,
                length,
                origin,
                calibration,
                corners,
                plate_type,
                channel_data_type,
                channels,
            })
        }
        4 if v.at_least(3, 0) => {
            let id = r.i32("device id")?;
            let name = r.cstr("device name")?;
            let serial = r.cstr("device serial")?;
            let device_type = r.i32("device type")?;
            let channel_data_type = r.i32("device channel data type")?;
            let n = r.count("device channel count", 1)?;
            let channels = repeat(n, || r.cstr("device channel name"))?;
            DataDescription::Device(DeviceDesc {
                id,
                name,
                serial,
                device_type,
                channel_data_type,
                channels,
            })
        }
        3 | 4 => {
            return Err(unknown(
                "a force plate or device description, whose layout before 3.0 is not known",
            ));
        }
        5 => DataDescription::Camera(CameraDesc {
            name: r.cstr("camera name")?,
            position: r.vec3("camera position")?,
            orientation: r.quat("camera orientation")?,
        }),
        6 if v.at_least(4, 1) => {
            let name = r.cstr("asset name")?;
            let asset_type = r.i32("asset type")?;
            let id = r.i32("asset id")?;
            let n = r.count("asset rigid body count", rigid_body_desc_size(v))?;
            let rigid_bodies = repeat(n, || rigid_body_desc(r, v))?;
            let n = r.count("asset marker count", 1 + 4 + VEC3 + 4 + 2)?;
            let markers = repeat(n, || {
                Ok(AssetMarkerDesc {
                    name: r.cstr("asset marker name")?,
                    id: r.i32("asset marker id")?,
                    position: r.vec3("asset marker position")?,
                    size: r.f32("asset marker size")?,
                    params: r.u16("asset marker params")?,
                })
            })?;
            DataDescription::Asset(AssetDesc {
                name,
                asset_type,
                id,
                rigid_bodies,
                markers,
            })
        }
        _ if sized => DataDescription::Unknown {
            kind,
            body: r.rest().to_vec(),
        },
        _ => {
            return Err(unknown(
                "unknown before 4.1, where descriptions have no size to skip them by",
            ));
        }
    })
}

fn rigid_body_desc_size(v: Version) -> usize {
    let rotation = if v.at_least(4, 2) { QUAT } else { 0 };
    let markers = if v.at_least(3, 0) { 4 } else { 0 };
    1 + 4 + 4 + VEC3 + rotation + markers
}

fn rigid_body_desc(r: &mut Reader<'_>, v: Version) -> Result<RigidBodyDesc, WireError> {
    let name = r.cstr("rigid body name")?;
    let id = r.i32("rigid body id")?;
    let parent_id = r.i32("rigid body parent id")?;
    let offset = r.vec3("rigid body offset")?;
    let rotation_offset = if v.at_least(4, 2) {
        Some(r.quat("rigid body rotation offset")?)
    } else {
        None
    };
    let markers = if v.at_least(3, 0) {
        let names = v.at_least(4, 0);
        let per_marker = VEC3 + 4 + usize::from(names);
        let n = r.count("rigid body marker count", per_marker)?;
        let positions = repeat(n, || r.vec3("rigid body marker position"))?;
        let labels = repeat(n, || r.i32("rigid body marker required label"))?;
        let marker_names = if names {
            repeat(n, || r.cstr("rigid body marker name").map(Some))?
        } else {
            vec![None; n]
        };
        positions
            .into_iter()
            .zip(labels)
            .zip(marker_names)
            .map(|((position, required_label), name)| BodyMarkerDesc {
                position,
                required_label,
                name,
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(RigidBodyDesc {
        name,
        id,
        parent_id,
        offset,
        rotation_offset,
        markers,
    })
}

// ---------------------------------------------------------------------------------------------
// Bounded reading

/// A cursor over a byte slice whose every read is bounds-checked.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Datagram offset of `data[0]`, for error messages.
    base: usize,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8], base: usize) -> Self {
        Reader { data, pos: 0, base }
    }

    /// A reader over a payload (offsets counted as in the datagram).
    fn payload(data: &'a [u8]) -> Self {
        Reader::new(data, HEADER_LEN)
    }

    fn offset(&self) -> usize {
        self.base.saturating_add(self.pos)
    }

    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn rest(&mut self) -> &'a [u8] {
        let rest = self.data.get(self.pos..).unwrap_or_default();
        self.pos = self.data.len();
        rest
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], WireError> {
        let slice = self
            .pos
            .checked_add(n)
            .and_then(|end| self.data.get(self.pos..end))
            .ok_or(WireError::Truncated {
                what,
                offset: self.offset(),
                needed: n,
                available: self.remaining(),
            })?;
        self.pos = self.pos.saturating_add(n);
        Ok(slice)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], WireError> {
        let at = self.offset();
        let available = self.remaining();
        self.take(N, what)?
            .try_into()
            .map_err(|_| WireError::Truncated {
                what,
                offset: at,
                needed: N,
                available,
            })
    }

    fn u8(&mut self, what: &'static str) -> Result<u8, WireError> {
        Ok(u8::from_le_bytes(self.array(what)?))
    }

    fn u16(&mut self, what: &'static str) -> Result<u16, WireError> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    fn i32(&mut self, what: &'static str) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    fn u64(&mut self, what: &'static str) -> Result<u64, WireError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    fn f32(&mut self, what: &'static str) -> Result<f32, WireError> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    fn f64(&mut self, what: &'static str) -> Result<f64, WireError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    fn vec3(&mut self, what: &'static str) -> Result<[f32; 3], WireError> {
        Ok([self.f32(what)?, self.f32(what)?, self.f32(what)?])
    }

    fn quat(&mut self, what: &'static str) -> Result<[f32; 4], WireError> {
        Ok([
            self.f32(what)?,
            self.f32(what)?,
            self.f32(what)?,
            self.f32(what)?,
        ])
    }

    /// A NUL-terminated string (invalid UTF-8 is replaced, not refused: names are for people).
    fn cstr(&mut self, what: &'static str) -> Result<String, WireError> {
        let at = self.offset();
        let rest = self.data.get(self.pos..).unwrap_or_default();
        let len = rest
            .iter()
            .position(|b| *b == 0)
            .ok_or(WireError::Unterminated { what, offset: at })?;
        let bytes = self.take(len.saturating_add(1), what)?;
        Ok(String::from_utf8_lossy(bytes.get(..len).unwrap_or_default()).into_owned())
    }

    /// A fixed-size, NUL-padded string field.
    fn fixed_str(&mut self, n: usize, what: &'static str) -> Result<String, WireError> {
        let bytes = self.take(n, what)?;
        let len = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
        Ok(String::from_utf8_lossy(bytes.get(..len).unwrap_or_default()).into_owned())
    }

    /// Reads an i32 count and checks it against the bytes left (`min_item` bytes each at least).
    fn count(&mut self, what: &'static str, min_item: usize) -> Result<usize, WireError> {
        let at = self.offset();
        let count = self.i32(what)?;
        self.check_count(what, at, count, min_item)
    }

    fn check_count(
        &self,
        what: &'static str,
        at: usize,
        count: i32,
        min_item: usize,
    ) -> Result<usize, WireError> {
        let remaining = self.remaining();
        let max = remaining.checked_div(min_item).unwrap_or(remaining);
        match usize::try_from(count) {
            Ok(n) if n <= max => Ok(n),
            _ => Err(WireError::BadCount {
                what,
                offset: at,
                count: i64::from(count),
                remaining,
                max,
            }),
        }
    }

    /// Reads an i32 byte size and splits off a reader over that many bytes.
    fn sized(&mut self, what: &'static str) -> Result<Reader<'a>, WireError> {
        let at = self.offset();
        let size = self.i32(what)?;
        let remaining = self.remaining();
        let bad = WireError::BadSize {
            what,
            offset: at,
            size: i64::from(size),
            remaining,
        };
        let n = usize::try_from(size).map_err(|_| bad.clone())?;
        let base = self.offset();
        let data = self.take(n, what).map_err(|_| bad)?;
        Ok(Reader::new(data, base))
    }

    /// The end of a sized section: its contents must fill it exactly.
    fn finish_section(&self, what: &'static str) -> Result<(), WireError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(WireError::SizeMismatch {
                what,
                offset: self.base,
                size: self.data.len(),
                used: self.pos,
            })
        }
    }

    /// The end of a message: nothing may be left.
    fn finish(&self, what: &'static str) -> Result<(), WireError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(WireError::TrailingBytes {
                what,
                offset: self.offset(),
                end: self.base.saturating_add(self.data.len()),
            })
        }
    }
}

#[cfg(test)]
#[path = "wire_tests.rs"]
mod tests;
