//! Connections to the console: its address, WebSocket clients (tungstenite, or a bare
//! upgrade for the attacks that write bytes no library would), and the one command the tool
//! ever sends: every axis zero, deadman released.

use anyhow::{Context, bail};
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;

/// How long a TCP connect, or a WebSocket handshake, may take.
pub(super) const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// A WebSocket client connection.
pub(super) type Ws = WebSocketStream<TcpStream>;

/// The console under test.
#[derive(Clone, Debug)]
pub(super) struct Target {
    pub(super) addr: SocketAddr,
    /// `HOST:PORT` as given (the Host header and the Origin).
    pub(super) authority: String,
    pub(super) token: String,
}

impl Target {
    /// `http://HOST:PORT` (or `ws://`; a path is ignored). TLS is not supported.
    pub(super) async fn resolve(url: &str, token: String) -> anyhow::Result<Target> {
        let rest = ["http://", "ws://"]
            .iter()
            .find_map(|s| url.strip_prefix(s))
            .ok_or_else(|| {
                anyhow::anyhow!("--url must be http://HOST:PORT (https and wss are not supported)")
            })?;
        let authority = rest.split(['/', '?']).next().unwrap_or_default();
        if authority.is_empty() || !authority.contains(':') {
            bail!("--url must name the port: http://HOST:PORT");
        }
        let addr = tokio::time::timeout(CONNECT_TIMEOUT, tokio::net::lookup_host(authority))
            .await
            .with_context(|| format!("resolving {authority} timed out"))?
            .with_context(|| format!("cannot resolve {authority}"))?
            .next()
            .ok_or_else(|| anyhow::anyhow!("{authority} resolves to no address"))?;
        Ok(Target {
            addr,
            authority: authority.to_string(),
            token,
        })
    }

    pub(super) fn ws_url(&self, query: &str) -> String {
        format!("ws://{}/ws?{query}", self.authority)
    }

    /// The query of an operator connection that takes the role from whoever holds it.
    pub(super) fn operator_query(&self) -> String {
        format!(
            "role=operator&token={}&takeover=1",
            percent_encode(&self.token)
        )
    }

    /// A `claim` of the operator role.
    pub(super) fn claim(&self, takeover: bool) -> String {
        serde_json::json!({"type": "claim", "token": self.token, "takeover": takeover}).to_string()
    }

    fn origin(&self) -> String {
        format!("http://{}", self.authority)
    }
}

/// The only command this tool sends, from every connection: all axes zero and the deadman
/// released, so that no robot can move whatever the console does with it.
pub(super) fn released_command(seq: u64, t: f64) -> String {
    format!(
        r#"{{"type":"command","seq":{seq},"axes":[0,0,0,0,0,0],"deadman":false,"t":{:.6}}}"#,
        t.max(0.0)
    )
}

/// A TCP connection, with the receive buffer set before connecting when `rcvbuf` is given
/// (the kernel doubles it and applies its minimum). Returns the effective receive buffer too.
pub(super) async fn tcp(
    target: &Target,
    rcvbuf: Option<u32>,
) -> anyhow::Result<(TcpStream, Option<u32>)> {
    let socket = if target.addr.is_ipv4() {
        TcpSocket::new_v4()
    } else {
        TcpSocket::new_v6()
    }
    .context("socket")?;
    if let Some(size) = rcvbuf {
        socket
            .set_recv_buffer_size(size)
            .context("set the receive buffer")?;
    }
    let effective = rcvbuf.and_then(|_| socket.recv_buffer_size().ok());
    let stream = tokio::time::timeout(CONNECT_TIMEOUT, socket.connect(target.addr))
        .await
        .context("connect timed out")?
        .context("connect")?;
    let _ = stream.set_nodelay(true);
    Ok((stream, effective))
}

/// A WebSocket client on `/ws?query` (with the console's own Origin, as a browser sends it).
/// Returns the effective receive buffer too.
pub(super) async fn ws(
    target: &Target,
    query: &str,
    rcvbuf: Option<u32>,
) -> anyhow::Result<(Ws, Option<u32>)> {
    let (stream, effective) = tcp(target, rcvbuf).await?;
    let mut request = target
        .ws_url(query)
        .into_client_request()
        .context("the WebSocket request")?;
    if let Ok(origin) = HeaderValue::from_str(&target.origin()) {
        request.headers_mut().insert("Origin", origin);
    }
    let (ws, _) = tokio::time::timeout(
        CONNECT_TIMEOUT,
        tokio_tungstenite::client_async(request, stream),
    )
    .await
    .context("the WebSocket handshake timed out")?
    .context("the WebSocket handshake")?;
    Ok((ws, effective))
}

/// A bare WebSocket upgrade on `/ws?query`: the socket after the server's `101`, for writing
/// frames by hand. Returns the effective receive buffer too.
pub(super) async fn raw_ws(
    target: &Target,
    query: &str,
    rcvbuf: Option<u32>,
) -> anyhow::Result<(TcpStream, Option<u32>)> {
    let (mut stream, effective) = tcp(target, rcvbuf).await?;
    let request = format!(
        "GET /ws?{query} HTTP/1.1\r\nHost: {host}\r\nOrigin: {origin}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\n\r\n",
        host = target.authority,
        origin = target.origin(),
    );
    let head = tokio::time::timeout(CONNECT_TIMEOUT, async {
        stream.write_all(request.as_bytes()).await?;
        let mut head = Vec::new();
        let mut buf = [0u8; 1024];
        while !head.windows(4).any(|w| w == b"\r\n\r\n") && head.len() < 16 * 1024 {
            let n = stream.read(&mut buf).await?;
            if n == 0 {
                break;
            }
            head.extend_from_slice(&buf[..n]);
        }
        std::io::Result::Ok(head)
    })
    .await
    .context("the upgrade timed out")?
    .context("the upgrade")?;
    let text = String::from_utf8_lossy(&head);
    let status = text.lines().next().unwrap_or_default();
    if !status.starts_with("HTTP/1.1 101") {
        bail!("the upgrade was refused: {:?}", status);
    }
    Ok((stream, effective))
}

/// Appends a masked client frame (FIN set) to `out`.
pub(super) fn masked_frame(opcode: u8, payload: &[u8], out: &mut Vec<u8>) {
    frame_header(opcode, payload.len() as u64, out);
    out.extend(mask_payload(payload));
}

/// Appends a masked frame's header promising `len` payload bytes; the payload must follow
/// masked with [`mask_payload`].
pub(super) fn frame_header(opcode: u8, len: u64, out: &mut Vec<u8>) {
    out.push(0x80 | (opcode & 0x0f));
    match len {
        0..=125 => out.push(0x80 | len as u8),
        126..=0xffff => {
            out.push(0x80 | 126);
            out.extend((len as u16).to_be_bytes());
        }
        _ => {
            out.push(0x80 | 127);
            out.extend(len.to_be_bytes());
        }
    }
    out.extend(MASK);
}

/// The payload bytes of a frame from [`frame_header`], masked.
pub(super) fn mask_payload(payload: &[u8]) -> Vec<u8> {
    payload
        .iter()
        .enumerate()
        .map(|(i, b)| b ^ MASK[i % 4])
        .collect()
}

const MASK: [u8; 4] = [0x37, 0xfa, 0x21, 0x3d];

/// `seq` of a `state` frame, read from its opening bytes (the server writes `type` then
/// `seq`), or by parsing the whole frame when it is written otherwise; `None` for other frames.
pub(super) fn state_seq(text: &str) -> Option<u64> {
    if let Some(rest) = text.strip_prefix(r#"{"type":"state","seq":"#) {
        let digits = rest.split(|c: char| !c.is_ascii_digit()).next()?;
        return digits.parse().ok();
    }
    if text.starts_with(r#"{"type":""#) {
        return None;
    }
    #[derive(serde::Deserialize)]
    struct Head {
        #[serde(rename = "type")]
        ty: String,
        seq: Option<u64>,
    }
    serde_json::from_str::<Head>(text)
        .ok()
        .filter(|h| h.ty == "state")
        .and_then(|h| h.seq)
}

/// The `code` of an `error` frame, read without parsing the whole frame.
pub(super) fn error_code(text: &str) -> Option<&str> {
    if !text.starts_with(r#"{"type":"error""#) {
        return None;
    }
    let rest = &text[text.find(r#""code":""#)? + 8..];
    rest.split('"').next()
}

/// A close frame in words: `close 1008 (reason)`.
pub(super) fn close_words(frame: Option<&CloseFrame>) -> String {
    match frame {
        Some(f) if f.reason.is_empty() => format!("close {}", u16::from(f.code)),
        Some(f) => format!("close {} ({})", u16::from(f.code), f.reason),
        None => "close without a code".to_string(),
    }
}

/// Percent-encodes everything but RFC 3986's unreserved characters.
fn percent_encode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                char::from(b).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_never_hold_the_deadman() {
        let v: serde_json::Value = serde_json::from_str(&released_command(7, 1.25)).expect("JSON");
        assert_eq!(v["deadman"], false);
        assert_eq!(v["seq"], 7);
        assert_eq!(v["axes"], serde_json::json!([0, 0, 0, 0, 0, 0]));
    }

    #[test]
    fn reads_frames_cheaply() {
        assert_eq!(
            state_seq(r#"{"type":"state","seq":215,"time":1}"#),
            Some(215)
        );
        assert_eq!(state_seq(r#"{"seq":3,"type":"state"}"#), Some(3));
        assert_eq!(state_seq(r#"{"type":"pong","t":1}"#), None);
        assert_eq!(
            error_code(r#"{"type":"error","code":"rate_limited","message":"x"}"#),
            Some("rate_limited")
        );
        assert_eq!(error_code(r#"{"type":"state"}"#), None);
        assert_eq!(percent_encode("a b&c~"), "a%20b%26c~");
    }

    #[test]
    fn frames() {
        let mut out = Vec::new();
        masked_frame(0x9, b"ab", &mut out);
        assert_eq!(out[..2], [0x89, 0x82]);
        assert_eq!(out[6..], [b'a' ^ 0x37, b'b' ^ 0xfa]);
        let mut big = Vec::new();
        frame_header(0x1, 1 << 20, &mut big);
        assert_eq!(big[1], 0x80 | 127);
        assert_eq!(big[2..10], (1u64 << 20).to_be_bytes());
        assert_eq!(big.len(), 14);
    }
}
