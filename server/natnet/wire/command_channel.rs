//! The command channel's messages other than requests: who a client or server is (CONNECT and
//! DISCOVERY's [`Sender`], [`ServerInfo`]) and the answers to commands ([`Response`]), with
//! their parsers.

use super::{NAME_FIELD_LEN, Reader, Version, WireError};
use std::net::Ipv4Addr;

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

/// The text of a REQUEST, RESPONSE or MESSAGESTRING payload: up to the first NUL (or all of it).
pub(super) fn text(payload: &[u8]) -> String {
    let end = payload
        .iter()
        .position(|b| *b == 0)
        .unwrap_or(payload.len());
    String::from_utf8_lossy(payload.get(..end).unwrap_or_default()).into_owned()
}

pub(super) fn parse_response(payload: &[u8]) -> Response {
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
