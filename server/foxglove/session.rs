//! One feed client: the handshake (the console's `Host` check, the `Origin` check against
//! `[foxglove] allowed_origins`, the subprotocol), `serverInfo` and `advertise`, then a read
//! loop that takes `subscribe` and `unsubscribe` and answers everything else with a status
//! error, and a write loop that drains the client's bounded queue.
//!
//! Limits, as for the console's observers: frames over [`MAX_CLIENT_FRAME`] close the
//! connection; more than [`MAX_CLIENT_MESSAGES_PER_S`] frames a second close it with 1008; a
//! client that does not take a write within [`WRITE_TIMEOUT`] or leaves a ping unanswered for
//! [`PONG_TIMEOUT`] is dropped; its socket's write buffer is bounded.

use super::hub::{Hub, Outgoing, Subscriber};
use super::wire::{self, ClientOp, Level};
use crate::web::guard::Allowed;
pub(crate) use crate::web::session::{PING_EVERY, PONG_TIMEOUT, WRITE_TIMEOUT};
use futures_util::{SinkExt, StreamExt};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode, header};
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

/// The largest frame a client may send (subscriptions are small).
pub(crate) const MAX_CLIENT_FRAME: usize = 64 * 1024;
/// Client frames a second before the connection is closed.
pub(crate) const MAX_CLIENT_MESSAGES_PER_S: u32 = 100;
/// The handshake must be done within this.
const HANDSHAKE_TIMEOUT: Duration = crate::web::listener::HEADER_TIMEOUT;
/// Bytes of frames waiting in the socket's own write buffer at most.
const WRITE_BUFFER_LIMIT: usize = 4 << 20;

/// What every session shares.
pub(crate) struct Shared {
    /// The clients.
    pub(crate) hub: Arc<Hub>,
    /// The `Host` and `Origin` rules.
    pub(crate) allowed: Allowed,
    /// `serverInfo` and `advertise`, serialised once.
    pub(crate) greeting: [String; 2],
    /// Fires when the feed stops.
    pub(crate) closing: watch::Receiver<bool>,
}

/// The handshake's verdict on a request: the subprotocol to answer, or the refusal.
fn admit(allowed: &Allowed, req: &Request) -> Result<&'static str, (StatusCode, String)> {
    let text = |h| req.headers().get(h).and_then(|v| v.to_str().ok());
    let host = text(header::HOST).unwrap_or("");
    if !allowed.host(host) {
        return Err((
            StatusCode::MISDIRECTED_REQUEST,
            "this feed does not answer to that host name: add it to [server] allowed_hosts\n"
                .into(),
        ));
    }
    let origin = text(header::ORIGIN);
    if !allowed.origin(origin, host, false) {
        return Err((
            StatusCode::FORBIDDEN,
            format!(
                "pages of origin `{}` may not connect: add it to [foxglove] allowed_origins\n",
                origin.unwrap_or("").chars().take(64).collect::<String>()
            ),
        ));
    }
    let offered = req
        .headers()
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok());
    wire::choose_subprotocol(offered).ok_or_else(|| {
        (
            StatusCode::BAD_REQUEST,
            format!(
                "this is a Foxglove WebSocket feed: the client must offer the subprotocol `{}`\n",
                wire::SUBPROTOCOL
            ),
        )
    })
}

fn refusal(status: StatusCode, body: String) -> ErrorResponse {
    let mut r = ErrorResponse::new(Some(body));
    *r.status_mut() = status;
    r
}

/// Serves one accepted connection to its end.
pub(crate) async fn run(tcp: TcpStream, peer: SocketAddr, shared: Arc<Shared>, slot: super::Slot) {
    // Held for the whole session; a refused handshake gives it back before its answer goes
    // out, so that a client that has read the refusal finds the slot free.
    let slot = std::sync::Mutex::new(Some(slot));
    let give_back = || {
        drop(
            slot.lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .take(),
        );
    };
    if let Err(e) = tcp.set_nodelay(true) {
        tracing::debug!("foxglove feed: cannot set TCP_NODELAY: {e}");
    }
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_CLIENT_FRAME))
        .max_frame_size(Some(MAX_CLIENT_FRAME))
        .max_write_buffer_size(WRITE_BUFFER_LIMIT);
    let allowed = shared.allowed.clone();
    let callback = move |req: &Request, mut resp: Response| match admit(&allowed, req) {
        Ok(protocol) => {
            resp.headers_mut().insert(
                header::SEC_WEBSOCKET_PROTOCOL,
                HeaderValue::from_static(protocol),
            );
            Ok(resp)
        }
        Err((status, body)) => {
            tracing::warn!("foxglove feed: refused {peer}: {}", body.trim_end());
            give_back();
            Err(refusal(status, body))
        }
    };
    let handshake = tokio_tungstenite::accept_hdr_async_with_config(tcp, callback, Some(config));
    let ws = match tokio::time::timeout(HANDSHAKE_TIMEOUT, handshake).await {
        Ok(Ok(ws)) => ws,
        Ok(Err(e)) => {
            tracing::debug!("foxglove feed: handshake with {peer} failed: {e}");
            return;
        }
        Err(_) => {
            tracing::debug!("foxglove feed: handshake with {peer} timed out");
            return;
        }
    };
    tracing::info!("foxglove feed: {peer} connected");
    let (subscriber, queue) = shared.hub.join();
    let (sink, stream) = ws.split();
    let last_heard = watch::channel(Instant::now());
    let why = tokio::select! {
        why = write_loop(sink, queue, &shared, &last_heard.1) => why,
        why = read_loop(stream, &subscriber, &last_heard.0) => why,
    };
    shared.hub.leave(&subscriber);
    tracing::info!(
        "foxglove feed: {peer} left ({why}); {} message(s) dropped for it",
        subscriber.dropped.load(Ordering::Relaxed)
    );
}

type Sink = futures_util::stream::SplitSink<tokio_tungstenite::WebSocketStream<TcpStream>, Message>;
type Stream = futures_util::stream::SplitStream<tokio_tungstenite::WebSocketStream<TcpStream>>;

async fn send(sink: &mut Sink, m: Message) -> Result<(), &'static str> {
    match tokio::time::timeout(WRITE_TIMEOUT, sink.send(m)).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(_)) => Err("the connection broke"),
        Err(_) => Err("too slow: a write did not complete in time"),
    }
}

async fn write_loop(
    mut sink: Sink,
    mut queue: mpsc::Receiver<Outgoing>,
    shared: &Shared,
    last_heard: &watch::Receiver<Instant>,
) -> &'static str {
    for text in &shared.greeting {
        if let Err(why) = send(&mut sink, Message::Text(text.clone().into())).await {
            return why;
        }
    }
    let mut closing = shared.closing.clone();
    let mut ping = tokio::time::interval(PING_EVERY);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let m = tokio::select! {
            biased;
            _ = closing.changed() => {
                let frame = CloseFrame { code: CloseCode::Away, reason: "the console stops".into() };
                let _ = send(&mut sink, Message::Close(Some(frame))).await;
                return "the console stops";
            }
            _ = ping.tick() => {
                if last_heard.borrow().elapsed() > PONG_TIMEOUT {
                    return "no answer to pings";
                }
                Message::Ping(Vec::new().into())
            }
            o = queue.recv() => match o {
                Some(Outgoing::Text(t)) => Message::Text(t.into()),
                Some(Outgoing::Data { subscription, time_ns, payload }) => {
                    Message::Binary(wire::message_data(subscription, time_ns, &payload).into())
                }
                None => return "the feed stopped",
            },
        };
        if let Err(why) = send(&mut sink, m).await {
            return why;
        }
    }
}

async fn read_loop(
    mut stream: Stream,
    subscriber: &Subscriber,
    last_heard: &watch::Sender<Instant>,
) -> &'static str {
    let mut window = Instant::now();
    let mut count = 0u32;
    let reply = |level, message: String| {
        // A client that does not read its replies loses them, not the feed its time.
        subscriber.offer(Outgoing::Text(wire::status(level, message)));
    };
    while let Some(frame) = stream.next().await {
        let frame = match frame {
            Ok(f) => f,
            Err(_) => return "the connection broke or sent a frame too large",
        };
        last_heard.send_replace(Instant::now());
        if window.elapsed() >= Duration::from_secs(1) {
            window = Instant::now();
            count = 0;
        }
        count += 1;
        if count > MAX_CLIENT_MESSAGES_PER_S {
            return "too many messages";
        }
        let op = match frame {
            Message::Text(t) => wire::decode_text(t.as_str()),
            Message::Binary(b) => Ok(wire::decode_binary(&b)),
            Message::Close(_) => return "it closed the connection",
            Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => continue,
        };
        for (level, message) in apply(subscriber, op) {
            reply(level, message);
        }
    }
    "it went away"
}

/// Applies what a client asked for to its subscriptions: the status replies, if any.
pub(crate) fn apply(
    subscriber: &Subscriber,
    op: Result<ClientOp, wire::WireError>,
) -> Vec<(Level, String)> {
    let mut replies = Vec::new();
    match op {
        Err(e) => replies.push((Level::Error, format!("{e}; nothing was changed"))),
        Ok(ClientOp::Subscribe(pairs)) => {
            for (id, channel) in pairs {
                if let Err(e) = subscriber.subscribe(id, channel) {
                    replies.push((Level::Error, format!("cannot subscribe: {e}")));
                }
            }
        }
        Ok(ClientOp::Unsubscribe(ids)) => {
            for id in ids {
                if let Err(e) = subscriber.unsubscribe(id) {
                    replies.push((Level::Warning, format!("cannot unsubscribe: {e}")));
                }
            }
        }
        Ok(ClientOp::Refused(what)) => replies.push((
            Level::Error,
            format!(
                "this feed is read-only and never accepts commands: {what} is refused; \
                 nothing was changed"
            ),
        )),
    }
    replies
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(headers: &[(&str, &str)]) -> Request {
        let mut b = Request::builder().uri("/");
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        b.body(()).unwrap()
    }

    #[test]
    fn the_handshake_checks_host_origin_and_subprotocol() {
        let allowed = Allowed::new(&[], &["https://app.foxglove.dev".into()]);
        let proto = ("Sec-WebSocket-Protocol", "foxglove.websocket.v1");
        let ok = request(&[("Host", "127.0.0.1:8765"), proto]);
        assert_eq!(admit(&allowed, &ok), Ok(wire::SUBPROTOCOL));
        let app = request(&[
            ("Host", "localhost:8765"),
            ("Origin", "https://app.foxglove.dev"),
            proto,
        ]);
        assert_eq!(admit(&allowed, &app), Ok(wire::SUBPROTOCOL));
        let evil = request(&[("Host", "evil.example:8765"), proto]);
        assert_eq!(
            admit(&allowed, &evil).map_err(|e| e.0),
            Err(StatusCode::MISDIRECTED_REQUEST)
        );
        let page = request(&[
            ("Host", "127.0.0.1:8765"),
            ("Origin", "https://evil.example"),
            proto,
        ]);
        assert_eq!(
            admit(&allowed, &page).map_err(|e| e.0),
            Err(StatusCode::FORBIDDEN)
        );
        let plain = request(&[("Host", "127.0.0.1:8765")]);
        let refused = admit(&allowed, &plain).expect_err("no subprotocol");
        assert_eq!(refused.0, StatusCode::BAD_REQUEST);
        assert!(refused.1.contains("foxglove.websocket.v1"), "{}", refused.1);
    }
}
