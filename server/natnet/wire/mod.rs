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
//!
//! The parts: this root holds the message ids and constants, [`Message`], and the entry points
//! [`split_packet`] and [`parse_message`]; `error` ([`WireError`]), `version` ([`Version`],
//! [`FrameLayout`]), `command_channel` (CONNECT/DISCOVERY senders, SERVERINFO, RESPONSE),
//! `frame_data` and `frame` (what a frame holds, and decoding it), `descriptions` and
//! `model_defs` (what MODELDEF holds, and decoding and inferring it), and `reader` (the bounded
//! byte `Reader` all of them read with). Everything public is re-exported
//! here: use it as `wire::X`.

mod command_channel;
mod descriptions;
mod error;
mod frame;
mod frame_data;
mod model_defs;
mod reader;
mod version;

pub use command_channel::{
    ConnectOptions, ConnectionInfo, Response, Sender, ServerInfo, parse_sender, parse_server_info,
};
pub use descriptions::{
    AssetDesc, AssetMarkerDesc, BodyMarkerDesc, CameraDesc, DataDescription, DeviceDesc,
    ForcePlateDesc, MarkerSetDesc, ModelDefs, RigidBodyDesc, SkeletonDesc,
};
pub use error::WireError;
pub use frame::{infer_frame, parse_frame};
pub use frame_data::{
    AnalogData, AssetData, BodyMarker, CameraTicks, Frame, LabeledMarker, MarkerSetData,
    PrecisionTime, RigidBodyData, SkeletonData,
};
pub use model_defs::{
    MODELDEF_INFERENCE_ORDER, infer_model_defs, model_defs_layout, parse_model_defs,
};
pub use version::{FrameLayout, Version, version_string};

use command_channel::{parse_response, text};
use reader::Reader;

/// Client → server: connect (payload: a [`Sender`]).
pub const NAT_CONNECT: u16 = 0;
/// Server → client: who the server is and what it streams ([`ServerInfo`]).
pub const NAT_SERVERINFO: u16 = 1;
/// Client → server: a command string.
pub const NAT_REQUEST: u16 = 2;
/// Server → client: the answer to a command.
pub(crate) const NAT_RESPONSE: u16 = 3;
/// Client → server: send the model definitions (empty payload).
pub const NAT_REQUEST_MODELDEF: u16 = 4;
/// Server → client: the model definitions ([`ModelDefs`]).
pub const NAT_MODELDEF: u16 = 5;
/// Client → server: send one frame (empty payload).
pub(crate) const NAT_REQUEST_FRAMEOFDATA: u16 = 6;
/// Server → data channel: one frame of motion capture data ([`Frame`]).
pub const NAT_FRAMEOFDATA: u16 = 7;
/// Server → client: a text message.
pub(crate) const NAT_MESSAGESTRING: u16 = 8;
/// Client → server: disconnect.
pub const NAT_DISCONNECT: u16 = 9;
/// Client → server: keep a unicast subscription alive (empty payload).
pub const NAT_KEEPALIVE: u16 = 10;
/// Server → client: the server dropped the client for silence.
pub(crate) const NAT_DISCONNECTBYTIMEOUT: u16 = 11;
/// Client → server: clock probe (u64 client time).
pub(crate) const NAT_ECHOREQUEST: u16 = 12;
/// Server → client: echoed client time and server ticks.
pub(crate) const NAT_ECHORESPONSE: u16 = 13;
/// Client → broadcast: find servers (payload like CONNECT).
pub const NAT_DISCOVERY: u16 = 14;
/// Server → client: the request was not understood.
pub(crate) const NAT_UNRECOGNIZED_REQUEST: u16 = 100;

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

#[cfg(test)]
mod tests;
