//! The WebSocket under a connection: dialling the bridge (TCP_NODELAY, bounded frames, a
//! deadline; TLS with rustls for `wss://`), sending with a deadline, and short descriptions of
//! WebSocket errors.

use futures_util::SinkExt;
use futures_util::stream::SplitSink;
use rustls::ClientConfig;
use serde_json::Value;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::time::timeout;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{Connector, MaybeTlsStream, WebSocketStream};

/// Longest wait for the TCP connection and WebSocket handshake.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

/// Longest wait for one frame to be written; longer means a congested or dead link, and a
/// command that late would be stale: the connection is dropped and re-opened.
pub(super) const SEND_TIMEOUT: Duration = Duration::from_secs(1);

/// Frames larger than this end the connection (the parser rejects anything over
/// [`protocol::MAX_INCOMING_BYTES`] without ending it).
///
/// [`protocol::MAX_INCOMING_BYTES`]: crate::ros::protocol::MAX_INCOMING_BYTES
const MAX_FRAME_BYTES: usize = 4 << 20;

/// The WebSocket of one session.
pub(super) type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// A short description of a WebSocket error for the link detail.
pub(super) fn describe(e: &tungstenite::Error) -> String {
    use std::io::ErrorKind;
    match e {
        tungstenite::Error::Io(io) => match io.kind() {
            ErrorKind::ConnectionRefused => "connection refused".into(),
            ErrorKind::ConnectionReset => "connection reset".into(),
            ErrorKind::ConnectionAborted => "connection aborted".into(),
            ErrorKind::TimedOut => "timed out".into(),
            ErrorKind::UnexpectedEof => "connection closed".into(),
            _ => io.to_string(),
        },
        tungstenite::Error::Http(response) => {
            format!("the server answered HTTP {}", response.status())
        }
        tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed => {
            "connection closed".into()
        }
        other => other.to_string(),
    }
}

/// The TLS settings of a `wss://` bridge: the built-in web roots, plus the certificates of
/// `ca_file` when given (read now: a file that went bad since `check-config` says so here).
pub(super) fn tls_config(ca_file: Option<&Path>) -> Result<Arc<ClientConfig>, String> {
    let mut roots = rustls::RootCertStore::empty();
    roots.extend(webpki_roots::TLS_SERVER_ROOTS.iter().cloned());
    if let Some(path) = ca_file {
        for cert in crate::config::tls::read_ca_file(path)? {
            roots
                .add(cert)
                .map_err(|e| format!("CA file {}: {e}", path.display()))?;
        }
    }
    // *ring*: a pure Rust-and-assembly build (aws-lc-rs, rustls' default, needs CMake and a C
    // toolchain). rustls deprecates it only for lacking post-quantum key exchange, which a
    // lab bridge's TLS does not need yet.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(Arc::new(config))
}

/// Opens the WebSocket to `url` within [`CONNECT_TIMEOUT`], over TLS with `tls` (a `wss://`
/// url).
pub(super) async fn dial(url: &str, tls: Option<Arc<ClientConfig>>) -> Result<Ws, String> {
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_FRAME_BYTES))
        .max_frame_size(Some(MAX_FRAME_BYTES));
    // `true`: TCP_NODELAY, so small command frames are not held back by Nagle's algorithm.
    let connect = tokio_tungstenite::connect_async_tls_with_config(
        url,
        Some(config),
        true,
        tls.map(Connector::Rustls),
    );
    match timeout(CONNECT_TIMEOUT, connect).await {
        Err(_) => Err(format!(
            "no answer within {} s",
            CONNECT_TIMEOUT.as_secs_f64()
        )),
        Ok(Err(e)) => Err(describe(&e)),
        Ok(Ok((ws, _response))) => Ok(ws),
    }
}

/// Sends one frame within [`SEND_TIMEOUT`].
pub(super) async fn send(
    sink: &mut SplitSink<Ws, Message>,
    message: Message,
) -> Result<(), String> {
    match timeout(SEND_TIMEOUT, sink.send(message)).await {
        Err(_) => Err(format!(
            "sending blocked for {} s",
            SEND_TIMEOUT.as_secs_f64()
        )),
        Ok(Err(e)) => Err(describe(&e)),
        Ok(Ok(())) => Ok(()),
    }
}

/// Sends one rosbridge op as a text frame.
pub(super) async fn send_op(sink: &mut SplitSink<Ws, Message>, op: &Value) -> Result<(), String> {
    send(sink, Message::text(op.to_string())).await
}
