//! One WebSocket connection: role negotiation, the read loop with its limits, the write loop.
//!
//! `GET /ws?role=observer`, or `?role=operator&token=TOKEN[&takeover=1]`. The first frame is
//! always `hello` with the role granted. A refused operator request gets an `error` frame
//! (`unauthorized`, `operator_busy`) and the connection stays open as an observer, which can
//! `claim` the role later. Reads are size- and rate-limited; every refused message gets an
//! `error` frame and changes nothing. Writes come from the shared state stream (a bounded
//! queue per client that drops the oldest state) and a small queue of direct replies; a client
//! that does not take a write within [`WRITE_TIMEOUT`] is disconnected.

use super::App;
use crate::protocol::client::{Claim, Ping};
use crate::protocol::{
    Ack, AckedRequest, ClientMessage, Pong, ProtocolError, Role, RoleName, RoleReason,
    ServerMessage,
};
use crate::runtime::desk::ClaimError;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc};

/// A client that cannot take a frame for this long is dropped.
pub(crate) const WRITE_TIMEOUT: Duration = Duration::from_secs(5);
/// Transport limit: a frame larger than this closes the connection (the protocol limit,
/// `server.max_message_bytes`, is enforced with an error frame below it).
pub(crate) const TRANSPORT_LIMIT: usize = 1 << 20;
/// Slots of a connection's reply queue that pongs may not take.
const RESERVED_REPLIES: usize = 16;
/// Server pings keep idle connections alive and detect dead ones.
const PING_EVERY: Duration = Duration::from_secs(5);

/// Query parameters of `/ws`.
#[derive(Debug, Deserialize)]
pub(crate) struct WsQuery {
    role: Option<String>,
    token: Option<String>,
    takeover: Option<String>,
}

/// `GET /ws`.
pub(crate) async fn upgrade(
    ws: WebSocketUpgrade,
    Query(q): Query<WsQuery>,
    State(app): State<Arc<App>>,
) -> Response {
    ws.max_message_size(TRANSPORT_LIMIT)
        .max_frame_size(TRANSPORT_LIMIT)
        .on_upgrade(move |socket| run(socket, q, app))
}

fn role_json(role: RoleName, reason: RoleReason) -> String {
    ServerMessage::Role(Role {
        role,
        reason,
        message: None,
    })
    .to_json()
}

fn claim_error(e: ClaimError) -> ProtocolError {
    match e {
        ClaimError::Unauthorized => {
            ProtocolError::new("unauthorized", "wrong operator token: you are an observer")
        }
        ClaimError::Busy => ProtocolError::new(
            "operator_busy",
            "someone else operates: you are an observer (ask with takeover to take the role)",
        ),
    }
}

/// A token bucket: `rate` messages per second, bursts up to `rate`.
struct Bucket {
    rate: f64,
    tokens: f64,
    at: Instant,
    warned: Option<Instant>,
}

impl Bucket {
    fn take(&mut self) -> bool {
        let now = Instant::now();
        self.tokens =
            (self.tokens + now.duration_since(self.at).as_secs_f64() * self.rate).min(self.rate);
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

async fn run(socket: WebSocket, q: WsQuery, app: Arc<App>) {
    let desk = Arc::clone(&app.desk);
    let id = desk.new_session();
    desk.session_open(true);
    let (direct_tx, direct_rx) = mpsc::channel::<String>(64);
    let mut first = Vec::new();
    let mut role = RoleName::Observer;
    match q.role.as_deref() {
        None | Some("observer") => {}
        Some("operator") => {
            let takeover = matches!(q.takeover.as_deref(), Some("1" | "true" | "yes"));
            match desk.claim(
                id,
                q.token.as_deref().unwrap_or(""),
                takeover,
                direct_tx.clone(),
            ) {
                Ok(()) => role = RoleName::Operator,
                Err(e) => first.push(claim_error(e).to_json()),
            }
        }
        Some(other) => first.push(
            ProtocolError::new(
                "bad_message",
                format!(
                    "unknown role `{}`: use role=observer or role=operator&token=…",
                    other.chars().take(32).collect::<String>()
                ),
            )
            .to_json(),
        ),
    }
    let mut messages: Vec<Utf8Bytes> = vec![
        ServerMessage::Hello(app.info.hello(role, id))
            .to_json()
            .into(),
    ];
    messages.extend(first.into_iter().map(Utf8Bytes::from));
    messages.push(app.latest.borrow().clone());
    tracing::info!(session = id, ?role, "client connected");

    let (sink, stream) = socket.split();
    let states = app.states.subscribe();
    let writer = tokio::spawn(write_loop(sink, messages, states, direct_rx));
    read_loop(stream, id, &app, direct_tx).await;
    writer.abort();
    desk.release(id);
    desk.session_open(false);
    tracing::info!(session = id, "client disconnected");
}

async fn write_loop(
    mut sink: futures_util::stream::SplitSink<WebSocket, Message>,
    first: Vec<Utf8Bytes>,
    mut states: broadcast::Receiver<Utf8Bytes>,
    mut direct: mpsc::Receiver<String>,
) {
    async fn send(
        sink: &mut futures_util::stream::SplitSink<WebSocket, Message>,
        m: Message,
    ) -> bool {
        matches!(
            tokio::time::timeout(WRITE_TIMEOUT, sink.send(m)).await,
            Ok(Ok(()))
        )
    }
    for m in first {
        if !send(&mut sink, Message::Text(m)).await {
            return;
        }
    }
    let mut ping = tokio::time::interval(PING_EVERY);
    ping.tick().await;
    loop {
        let msg = tokio::select! {
            biased;
            d = direct.recv() => match d {
                Some(text) => Message::Text(text.into()),
                None => return,
            },
            s = states.recv() => match s {
                // The bytes are shared by every client: no copy per connection.
                Ok(text) => Message::Text(text),
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => return,
            },
            _ = ping.tick() => Message::Ping(Vec::new().into()),
        };
        if !send(&mut sink, msg).await {
            let _ = sink.close().await;
            return;
        }
    }
}

async fn read_loop(
    mut stream: futures_util::stream::SplitStream<WebSocket>,
    id: u64,
    app: &Arc<App>,
    direct: mpsc::Sender<String>,
) {
    let limit = app.config.max_message_bytes;
    let mut bucket = Bucket {
        rate: f64::from(app.config.max_messages_per_s),
        tokens: f64::from(app.config.max_messages_per_s),
        at: Instant::now(),
        warned: None,
    };
    let reply = |text: String| {
        // A client that does not read its replies loses them, not the server its time.
        let _ = direct.try_send(text);
    };
    while let Some(frame) = stream.next().await {
        let text = match frame {
            Ok(Message::Text(t)) => t,
            Ok(Message::Binary(_)) => {
                if bucket.take() {
                    reply(
                        ProtocolError::new(
                            "bad_message",
                            "binary frames are not part of the protocol: send JSON text",
                        )
                        .to_json(),
                    );
                }
                continue;
            }
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(Message::Ping(_) | Message::Pong(_)) => continue,
        };
        if text.len() > limit {
            if bucket.take() {
                reply(
                    ProtocolError::new(
                        "too_large",
                        format!("message of {} bytes; the limit is {limit}", text.len()),
                    )
                    .to_json(),
                );
            }
            continue;
        }
        let msg = match ClientMessage::decode(text.as_str()) {
            Ok(m) => m,
            Err(e) => {
                if bucket.take() {
                    reply(e.to_json());
                }
                continue;
            }
        };
        // Stops (an e-stop, a released deadman) are never rate limited: a burst of other
        // messages must not be able to push a stop out.
        if !msg.is_stop() && !bucket.take() {
            let now = Instant::now();
            if bucket
                .warned
                .is_none_or(|w| now.duration_since(w) > Duration::from_secs(1))
            {
                bucket.warned = Some(now);
                reply(
                    ProtocolError::new(
                        "rate_limited",
                        format!(
                            "more than {} messages per second: messages are being dropped",
                            bucket.rate
                        ),
                    )
                    .to_json(),
                );
            }
            continue;
        }
        if let Err(e) = handle(msg, id, app, &direct) {
            reply(e.to_json());
        }
    }
}

fn handle(
    msg: ClientMessage,
    id: u64,
    app: &Arc<App>,
    direct: &mpsc::Sender<String>,
) -> Result<(), ProtocolError> {
    let desk = &app.desk;
    if msg.needs_operator() && !desk.is_operator(id) {
        return Err(ProtocolError::new(
            "read_only",
            "you are an observer: commands are refused (claim the operator role with the token)",
        ));
    }
    match &msg {
        ClientMessage::Command(command) => {
            return desk.browser_command(id, command, app.clock.now());
        }
        ClientMessage::Estop {} => {
            acknowledge_stop(app, desk.request_stop(), direct.clone());
            return Ok(());
        }
        ClientMessage::Ping(Ping { t }) => {
            // Pongs never take the last slots of the reply queue: errors and acknowledgements
            // (of an e-stop above all) still get through to a client that floods pings.
            if direct.capacity() > RESERVED_REPLIES {
                let pong = ServerMessage::Pong(Pong {
                    t: t.clone(),
                    server_time: app.clock.now(),
                });
                let _ = direct.try_send(pong.to_json());
            }
            return Ok(());
        }
        ClientMessage::Claim(Claim { token, takeover }) => {
            desk.claim(id, token, *takeover, direct.clone())
                .map_err(claim_error)?;
            let _ = direct.try_send(role_json(RoleName::Operator, RoleReason::Claimed));
            return Ok(());
        }
        ClientMessage::Release {} => {
            desk.release(id);
            let _ = direct.try_send(role_json(RoleName::Observer, RoleReason::Released));
            return Ok(());
        }
        ClientMessage::InputSource(choice) => return desk.set_source(id, choice.source),
        _ => {}
    }
    let Some(event) = msg.request() else {
        return Ok(());
    };
    let result = desk.request(id, event)?;
    let direct = direct.clone();
    tokio::spawn(async move {
        let text = match tokio::time::timeout(Duration::from_secs(2), result).await {
            Ok(Ok(Ok(()))) => return,
            Ok(Ok(Err(e))) => ProtocolError::new(e.code(), e.to_string()),
            Ok(Err(_)) => ProtocolError::new(
                "read_only",
                "you no longer operate: the request was dropped",
            ),
            Err(_) => ProtocolError::new("busy", "the control loop did not answer in time"),
        }
        .to_json();
        let _ = direct.try_send(text);
    });
    Ok(())
}

/// Sends `{"type":"ack","request":"estop","tick":N}` once the loop has latched e-stop request
/// `n` (at tick N). The state stream shows the latched e-stop too, so a client whose reply
/// queue is full loses only the acknowledgement, never the stop.
fn acknowledge_stop(app: &Arc<App>, n: u64, direct: mpsc::Sender<String>) {
    let mut snapshots = app.snapshots.clone();
    tokio::spawn(async move {
        let applied = tokio::time::timeout(
            Duration::from_secs(2),
            snapshots.wait_for(|s| s.stops_applied >= n),
        )
        .await;
        let text = match applied {
            Ok(Ok(s)) => ServerMessage::Ack(Ack {
                request: AckedRequest::Estop,
                tick: s.output.tick,
            })
            .to_json(),
            _ => ProtocolError::new("busy", "the control loop did not latch the e-stop in time")
                .to_json(),
        };
        let _ = direct.try_send(text);
    });
}
