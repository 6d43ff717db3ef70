//! One WebSocket connection: admission, role negotiation, the read loop with its limits, the
//! write loop, and liveness.
//!
//! `GET /ws?role=observer`, or `?role=operator&token=TOKEN[&takeover=1]`. Admission: the
//! page's `Origin` must be the console's own (or configured), and at most
//! `[server] max_observers` observers are let in (the operator always is). The first frame is
//! always `hello` with the role granted. A refused operator request gets an `error` frame
//! (`unauthorized`, `operator_busy`) and the connection stays open as an observer, which can
//! `claim` the role later; an address that sends [`super::guard::MAX_FAILURES`] wrong tokens within a
//! minute is refused for a while, and each failure is logged (never the token).
//!
//! Reads are size- and rate-limited; every refused message gets an `error` frame and changes
//! nothing; a client that keeps sending at more than twice the rate is disconnected (close
//! code 1008), a frame over [`TRANSPORT_LIMIT`] closes with 1009. Stops are never limited:
//! the operator's e-stop and deadman release, and (with `[server] observer_estop`, the
//! default) an observer's e-stop, the only thing an observer may do. Writes come from the shared
//! state stream (a bounded queue per client that drops the oldest state) and a small queue of
//! direct replies; the socket's own write buffer is bounded too, so a client that does not read
//! (even one flooding WebSocket pings) costs a bounded amount of memory. An observer's writes
//! run on the observers' lane ([`super::lane`]), the operator's on the main runtime, so that
//! many observers never delay the operator.
//!
//! Liveness: the server pings every connection. The operator is pinged every
//! [`OPERATOR_PING_EVERY`] and loses the role (motion stops at once) when a ping has gone
//! unanswered for [`OPERATOR_TIMEOUT`] or a write has been stuck that long (both measured
//! from the ping or write, so a new operator is not judged by its observer cadence); any
//! connection that leaves a ping unanswered for [`PONG_TIMEOUT`], or that does not take a
//! write within [`WRITE_TIMEOUT`], is dropped.

use super::App;
use crate::protocol::client::{Claim, Ping};
use crate::protocol::state::EstopBy;
use crate::protocol::{
    Ack, AckedRequest, ClientMessage, Pong, ProtocolError, Role, RoleName, RoleReason,
    ServerMessage,
};
use crate::runtime::desk::ClaimError;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade, close_code};
use axum::extract::{ConnectInfo, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc, watch};

/// A client that cannot take a frame for this long is dropped.
pub(crate) const WRITE_TIMEOUT: Duration = Duration::from_secs(5);
/// Transport limit: a frame larger than this closes the connection with 1009 (the protocol
/// limit, `server.max_message_bytes`, is enforced with an error frame below it).
pub(crate) const TRANSPORT_LIMIT: usize = 1 << 20;
/// Most bytes of frames waiting in a connection's own write buffer (states, replies, pongs).
pub(crate) const WRITE_BUFFER_LIMIT: usize = 4 << 20;
/// Slots of a connection's reply queue that pongs may not take.
const RESERVED_REPLIES: usize = 16;
/// Observers are pinged this often.
pub(crate) const PING_EVERY: Duration = Duration::from_secs(2);
/// The operator is pinged this often.
pub(crate) const OPERATOR_PING_EVERY: Duration = Duration::from_millis(200);
/// A connection that leaves a ping unanswered this long is dropped.
pub(crate) const PONG_TIMEOUT: Duration = Duration::from_secs(10);
/// The operator loses the role when a ping goes unanswered, or a write stays stuck, this long.
pub(crate) const OPERATOR_TIMEOUT: Duration = Duration::from_secs(1);
/// Rate-limit violations are counted over windows this long.
const FLOOD_WINDOW: Duration = Duration::from_secs(5);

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
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    State(app): State<Arc<App>>,
) -> Response {
    let text = |h| headers.get(h).and_then(|v| v.to_str().ok());
    let origin = text(header::ORIGIN);
    let host = text(header::HOST).unwrap_or("");
    if !app.allowed.origin(origin, host, app.serving.tls) {
        let origin = origin.unwrap_or("").chars().take(64).collect::<String>();
        tracing::warn!(
            "refused a WebSocket from {peer}: page origin `{origin}` is not this console's"
        );
        return (
            StatusCode::FORBIDDEN,
            "pages of another origin may not connect: add it to [server] allowed_origins\n",
        )
            .into_response();
    }
    let wants_operator = q.role.as_deref() == Some("operator");
    if !wants_operator && app.desk.observers() >= app.config.max_observers {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the console already has {} observers ([server] max_observers)\n",
                app.config.max_observers
            ),
        )
            .into_response();
    }
    ws.max_message_size(TRANSPORT_LIMIT)
        .max_frame_size(TRANSPORT_LIMIT)
        .max_write_buffer_size(WRITE_BUFFER_LIMIT)
        .on_upgrade(move |socket| run(socket, q, peer.ip(), app))
}

fn role_json(role: RoleName, reason: RoleReason, message: Option<String>) -> String {
    ServerMessage::Role(Role {
        role,
        reason,
        message,
    })
    .to_json()
}

/// Claims the operator role for `id` with `token`, throttling wrong tokens per address.
fn claim(
    app: &App,
    id: u64,
    ip: IpAddr,
    token: &str,
    takeover: bool,
    notify: mpsc::Sender<String>,
) -> Result<(), ProtocolError> {
    if let Err(wait) = app.failures.check(ip) {
        return Err(ProtocolError::new(
            "unauthorized",
            format!("too many wrong tokens from your address: try again in {wait} s"),
        ));
    }
    match app.desk.claim(id, token, takeover, notify) {
        Ok(()) => {
            app.failures.succeed(ip);
            Ok(())
        }
        Err(ClaimError::Unauthorized) => {
            let failures = app.failures.fail(ip);
            tracing::warn!(session = id, %ip, failures, "wrong operator token");
            Err(ProtocolError::new(
                "unauthorized",
                "wrong operator token: you are an observer",
            ))
        }
        Err(ClaimError::Busy) => Err(ProtocolError::new(
            "operator_busy",
            "someone else operates: you are an observer (ask with takeover to take the role)",
        )),
    }
}

/// A token bucket: `rate` messages per second, bursts up to `rate`; refusals counted per
/// [`FLOOD_WINDOW`].
pub(super) struct Bucket {
    rate: f64,
    tokens: f64,
    at: Instant,
    warned: Option<Instant>,
    window: Instant,
    refused: u64,
}

impl Bucket {
    pub(super) fn new(rate: u32) -> Bucket {
        let now = Instant::now();
        Bucket {
            rate: f64::from(rate),
            tokens: f64::from(rate),
            at: now,
            warned: None,
            window: now,
            refused: 0,
        }
    }

    pub(super) fn take(&mut self) -> bool {
        let now = Instant::now();
        self.tokens =
            (self.tokens + now.duration_since(self.at).as_secs_f64() * self.rate).min(self.rate);
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            if now.duration_since(self.window) > FLOOD_WINDOW {
                self.window = now;
                self.refused = 0;
            }
            self.refused += 1;
            false
        }
    }

    /// More messages refused in the current window than the limit lets through in it: the
    /// client sends at more than twice the rate.
    pub(super) fn flooding(&self) -> bool {
        self.refused as f64 > self.rate * FLOOD_WINDOW.as_secs_f64()
    }
}

/// What the read side and the write side of a connection know of each other.
struct Liveness {
    start: Instant,
    /// Milliseconds since `start` at which the oldest unanswered ping was sent, 0 when every
    /// ping has been answered.
    unanswered_since_ms: AtomicU64,
    /// Milliseconds since `start` at which the write in progress began, 0 when none is.
    writing_since_ms: AtomicU64,
}

impl Liveness {
    fn new() -> Liveness {
        Liveness {
            start: Instant::now(),
            unanswered_since_ms: AtomicU64::new(0),
            writing_since_ms: AtomicU64::new(0),
        }
    }

    fn now_ms(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_millis())
            .unwrap_or(u64::MAX)
            .max(1)
    }

    /// A ping goes out; the clock starts unless an older ping is still unanswered.
    fn pinged(&self) {
        let _ = self.unanswered_since_ms.compare_exchange(
            0,
            self.now_ms(),
            Ordering::Relaxed,
            Ordering::Relaxed,
        );
    }

    fn pong(&self) {
        self.unanswered_since_ms.store(0, Ordering::Relaxed);
    }

    /// How long the oldest unanswered ping has waited. Measured from the ping, not from the
    /// last pong: an observer pinged every 2 s that becomes the operator is not "late" for
    /// the time it was not asked.
    fn unanswered_for(&self) -> Duration {
        match self.unanswered_since_ms.load(Ordering::Relaxed) {
            0 => Duration::ZERO,
            since => Duration::from_millis(self.now_ms().saturating_sub(since)),
        }
    }

    fn write_stuck_for(&self) -> Duration {
        match self.writing_since_ms.load(Ordering::Relaxed) {
            0 => Duration::ZERO,
            since => Duration::from_millis(self.now_ms().saturating_sub(since)),
        }
    }
}

/// Why the server ends a connection, sent as its close frame.
type Closing = Option<(u16, &'static str)>;

async fn run(socket: WebSocket, q: WsQuery, ip: IpAddr, app: Arc<App>) {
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
            let token = q.token.as_deref().unwrap_or("");
            match claim(&app, id, ip, token, takeover, direct_tx.clone()) {
                Ok(()) => role = RoleName::Operator,
                Err(e) => first.push(e.to_json()),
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
    tracing::info!(session = id, ?role, %ip, "client connected");

    let (sink, stream) = socket.split();
    let states = app.states.subscribe();
    let liveness = Arc::new(Liveness::new());
    let (closing_tx, closing_rx) = watch::channel::<Closing>(None);
    let writer = tokio::spawn(write_on_its_lane(Writer {
        sink,
        first: messages,
        states,
        events: app.journal.shared.live.subscribe(),
        direct: direct_rx,
        closing: closing_rx,
        liveness: Arc::clone(&liveness),
        app: Arc::clone(&app),
        id,
        last_ping: Instant::now(),
        operator_lane: false,
    }));
    let why = read_loop(stream, id, ip, &app, direct_tx, &liveness).await;
    // Whatever ended the connection, it no longer operates: motion stops at once.
    desk.release(id);
    if let Some(close) = why.close {
        closing_tx.send_replace(Some(close));
        // Let the writer send the close frame, briefly.
        let _ = tokio::time::timeout(Duration::from_secs(1), writer).await;
    } else {
        writer.abort();
    }
    desk.session_open(false);
    tracing::info!(session = id, reason = why.reason, "client disconnected");
}

struct Writer {
    sink: futures_util::stream::SplitSink<WebSocket, Message>,
    first: Vec<Utf8Bytes>,
    states: broadcast::Receiver<Utf8Bytes>,
    events: broadcast::Receiver<Arc<crate::protocol::event::Event>>,
    direct: mpsc::Receiver<String>,
    closing: watch::Receiver<Closing>,
    liveness: Arc<Liveness>,
    app: Arc<App>,
    id: u64,
    /// When the last liveness ping went out.
    last_ping: Instant,
    /// Runs on the main runtime (the operator's), not the observers' lane.
    operator_lane: bool,
}

impl Writer {
    /// Sends one frame within [`WRITE_TIMEOUT`], telling the read side while it is stuck.
    async fn send(&mut self, m: Message) -> bool {
        self.liveness
            .writing_since_ms
            .store(self.liveness.now_ms(), Ordering::Relaxed);
        let sent = matches!(
            tokio::time::timeout(WRITE_TIMEOUT, self.sink.send(m)).await,
            Ok(Ok(()))
        );
        self.liveness.writing_since_ms.store(0, Ordering::Relaxed);
        sent
    }
}

/// Runs the connection's writer on the lane of its role: the operator's on the main runtime
/// (this task's), an observer's on the observers' lane ([`super::lane`]); it moves when the
/// role changes (noticed within [`OPERATOR_PING_EVERY`]). Dropping this task ends the writer.
async fn write_on_its_lane(mut w: Writer) {
    let main = tokio::runtime::Handle::current();
    loop {
        w.operator_lane = w.app.desk.is_operator(w.id);
        let lane = if w.operator_lane {
            main.clone()
        } else {
            w.app.serving.observer_lane.clone()
        };
        let task = lane.spawn(write_loop(w));
        let guard = AbortOnDrop(task.abort_handle());
        match task.await {
            Ok(Some(moving)) => w = moving,
            // Ended (the connection, or the lane at shutdown).
            Ok(None) | Err(_) => return,
        }
        drop(guard);
    }
}

/// Aborts a task when dropped.
struct AbortOnDrop(tokio::task::AbortHandle);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Writes until the connection ends (`None`) or its role no longer matches its lane (`Some`:
/// the caller moves it).
async fn write_loop(mut w: Writer) -> Option<Writer> {
    for m in std::mem::take(&mut w.first) {
        if !w.send(Message::Text(m)).await {
            return None;
        }
    }
    let mut ping = tokio::time::interval(OPERATOR_PING_EVERY);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let msg = tokio::select! {
            biased;
            _ = w.closing.changed() => {
                let close = *w.closing.borrow();
                if let Some((code, reason)) = close {
                    let frame = CloseFrame { code, reason: reason.into() };
                    let _ = w.send(Message::Close(Some(frame))).await;
                }
                return None;
            }
            // Before the streams: a busy state stream must not starve the liveness pings.
            _ = ping.tick() => {
                let operator = w.app.desk.is_operator(w.id);
                if operator != w.operator_lane {
                    return Some(w);
                }
                let every = if operator {
                    OPERATOR_PING_EVERY
                } else {
                    PING_EVERY
                };
                if w.last_ping.elapsed() + Duration::from_millis(5) < every {
                    continue;
                }
                w.last_ping = Instant::now();
                w.liveness.pinged();
                Message::Ping(Vec::new().into())
            }
            d = w.direct.recv() => match d {
                Some(text) => Message::Text(text.into()),
                None => return None,
            },
            e = w.events.recv() => match e {
                Ok(event) => Message::Text(ServerMessage::Event((*event).clone()).to_json().into()),
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => return None,
            },
            s = w.states.recv() => match s {
                // The bytes are shared by every client: no copy per connection.
                Ok(text) => Message::Text(text),
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => return None,
            },
        };
        if !w.send(msg).await {
            let _ = w.sink.close().await;
            return None;
        }
    }
}

/// Why the read loop ended.
struct Ended {
    reason: &'static str,
    close: Closing,
}

impl Ended {
    fn quietly(reason: &'static str) -> Ended {
        Ended {
            reason,
            close: None,
        }
    }

    fn closing(code: u16, reason: &'static str) -> Ended {
        Ended {
            reason,
            close: Some((code, reason)),
        }
    }
}

async fn read_loop(
    mut stream: futures_util::stream::SplitStream<WebSocket>,
    id: u64,
    ip: IpAddr,
    app: &Arc<App>,
    direct: mpsc::Sender<String>,
    liveness: &Liveness,
) -> Ended {
    let limit = app.config.max_message_bytes;
    let mut bucket = Bucket::new(app.config.max_messages_per_s);
    let reply = |text: String| {
        // A client that does not read its replies loses them, not the server its time.
        let _ = direct.try_send(text);
    };
    let mut check = tokio::time::interval(OPERATOR_PING_EVERY);
    loop {
        let frame = tokio::select! {
            f = stream.next() => f,
            _ = check.tick() => {
                if let Some(ended) = check_liveness(app, id, liveness, &direct) {
                    return ended;
                }
                continue;
            }
        };
        let text = match frame {
            Some(Ok(Message::Text(t))) => t,
            Some(Ok(Message::Binary(_))) => {
                if bucket.take() {
                    reply(
                        ProtocolError::new(
                            "bad_message",
                            "binary frames are not part of the protocol: send JSON text",
                        )
                        .to_json(),
                    );
                } else if bucket.flooding() {
                    return flooded(id, &bucket);
                }
                continue;
            }
            Some(Ok(Message::Pong(_))) => {
                liveness.pong();
                continue;
            }
            // Pings are answered by the transport, but count against the rate like any
            // message: a ping flood is a flood.
            Some(Ok(Message::Ping(_))) => {
                if !bucket.take() && bucket.flooding() {
                    return flooded(id, &bucket);
                }
                continue;
            }
            Some(Ok(Message::Close(_))) | None => return Ended::quietly("closed by the client"),
            Some(Err(e)) => return read_error(e),
        };
        let operator = app.desk.is_operator(id);
        // An observer's only message that must get through is an e-stop (with
        // `[server] observer_estop`): one is told apart cheaply — a short frame, decoded — and
        // carried out before any rate limit. It still counts against the rate, so a flood of
        // them is closed, but only after the stop.
        if !operator && app.config.observer_estop && is_estop(&text) {
            let allowed = bucket.take();
            if let Err(e) = handle(ClientMessage::Estop {}, id, ip, app, &direct) {
                reply(e.to_json());
            }
            if !allowed && bucket.flooding() {
                return flooded(id, &bucket);
            }
            continue;
        }
        // Observers send nothing else that must get through: the rate limit comes before
        // decoding, so a flooding observer costs no parsing.
        if !operator && !bucket.take() {
            if bucket.flooding() {
                return flooded(id, &bucket);
            }
            rate_limited(&mut bucket, &reply);
            continue;
        }
        if text.len() > limit {
            if !operator || bucket.take() {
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
                if !operator || bucket.take() {
                    reply(e.to_json());
                }
                continue;
            }
        };
        // Stops (an e-stop, a released deadman) are never rate limited: a burst of other
        // messages must not be able to push a stop out.
        if operator && !msg.is_stop() && !bucket.take() {
            if bucket.flooding() {
                return flooded(id, &bucket);
            }
            rate_limited(&mut bucket, &reply);
            continue;
        }
        if let Err(e) = handle(msg, id, ip, app, &direct) {
            reply(e.to_json());
        }
    }
}

/// The longest text an `estop` is looked for in: `{"type":"estop"}` with room for spaces.
const ESTOP_TEXT_MAX: usize = 64;

/// Whether `text` is an `estop` message: a short frame that decodes to one (bounded work, so
/// it may come before the rate limit).
fn is_estop(text: &str) -> bool {
    text.len() <= ESTOP_TEXT_MAX
        && text.contains("estop")
        && matches!(ClientMessage::decode(text), Ok(ClientMessage::Estop {}))
}

fn rate_limited(bucket: &mut Bucket, reply: &impl Fn(String)) {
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
                    "more than {} messages per second: messages are being dropped (at twice that \
                     for {} s the connection is closed)",
                    bucket.rate,
                    FLOOD_WINDOW.as_secs()
                ),
            )
            .to_json(),
        );
    }
}

fn flooded(id: u64, bucket: &Bucket) -> Ended {
    tracing::warn!(
        session = id,
        refused = bucket.refused,
        "closing a connection that floods: more than twice {} messages per second",
        bucket.rate
    );
    Ended::closing(
        close_code::POLICY,
        "flooding: more than twice the message rate limit",
    )
}

fn read_error(e: axum::Error) -> Ended {
    use tokio_tungstenite::tungstenite::Error as WsError;
    let inner = e.into_inner();
    match inner.downcast_ref::<WsError>() {
        Some(WsError::Capacity(_)) => {
            Ended::closing(close_code::SIZE, "frame over the 1 MiB transport limit")
        }
        Some(WsError::Protocol(_)) => {
            Ended::closing(close_code::PROTOCOL, "WebSocket protocol violation")
        }
        _ => Ended::quietly("connection error"),
    }
}

/// The liveness rules, checked a few times a second.
fn check_liveness(
    app: &App,
    id: u64,
    liveness: &Liveness,
    direct: &mpsc::Sender<String>,
) -> Option<Ended> {
    let pong_age = liveness.unanswered_for();
    let stuck = liveness.write_stuck_for();
    if app.desk.is_operator(id) && (pong_age > OPERATOR_TIMEOUT || stuck > OPERATOR_TIMEOUT) {
        app.desk.release(id);
        tracing::warn!(
            session = id,
            pong_ms = pong_age.as_millis() as u64,
            write_stuck_ms = stuck.as_millis() as u64,
            "the operator's connection stopped answering: operator role taken away, motion stopped"
        );
        let _ = direct.try_send(role_json(
            RoleName::Observer,
            RoleReason::Unresponsive,
            Some(format!(
                "your connection did not answer for more than {} s: you are an observer now \
                 and motion stopped (claim the role again)",
                OPERATOR_TIMEOUT.as_secs_f64()
            )),
        ));
    }
    (pong_age > PONG_TIMEOUT).then(|| {
        Ended::closing(
            close_code::POLICY,
            "a ping unanswered for 10 s: the connection is not alive",
        )
    })
}

fn handle(
    msg: ClientMessage,
    id: u64,
    ip: IpAddr,
    app: &Arc<App>,
    direct: &mpsc::Sender<String>,
) -> Result<(), ProtocolError> {
    let desk = &app.desk;
    let operator = desk.is_operator(id);
    if msg.is_playback() {
        return Err(ProtocolError::new(
            "not_replay",
            format!(
                "`{}` controls a replay (coop-teleop replay FILE); this console is live",
                msg.kind()
            ),
        ));
    }
    let observer_stop = app.config.observer_estop && matches!(msg, ClientMessage::Estop {});
    if msg.needs_operator() && !operator && !observer_stop {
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
            let n = desk.request_stop(EstopBy::session(id, operator));
            if !operator {
                tracing::warn!(session = id, %ip, "an observer latched the e-stop");
            }
            acknowledge_stop(app, n, direct.clone());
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
            claim(app, id, ip, token, *takeover, direct.clone())?;
            let _ = direct.try_send(role_json(RoleName::Operator, RoleReason::Claimed, None));
            return Ok(());
        }
        ClientMessage::Release {} => {
            desk.release(id);
            let _ = direct.try_send(role_json(RoleName::Observer, RoleReason::Released, None));
            return Ok(());
        }
        ClientMessage::InputSource(choice) => return desk.set_source(id, choice.source),
        ClientMessage::Record(choice) => {
            app.journal.record(choice.on, None);
            return Ok(());
        }
        ClientMessage::AnchorOdometry {} if !app.info.system.odometry() => {
            return Err(ProtocolError::new(
                "no_odometry",
                "no base is localised by odometry (`localise_from = \"odometry\"`): there is \
                 nothing to re-anchor",
            ));
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_at_more_than_twice_the_rate_is_flooding() {
        let mut b = Bucket::new(10);
        let taken = (0..10).filter(|_| b.take()).count();
        assert_eq!(taken, 10, "a burst of the rate goes through");
        for _ in 0..50 {
            assert!(!b.take());
        }
        assert!(
            !b.flooding(),
            "50 refused in the window is at most the rate's worth"
        );
        b.take();
        assert!(
            b.flooding(),
            "51 refused: more than the rate lets through in 5 s"
        );
    }

    #[test]
    fn an_estop_is_told_apart_cheaply() {
        assert!(is_estop(r#"{"type":"estop"}"#));
        assert!(is_estop(r#" { "type" : "estop" } "#));
        assert!(!is_estop(r#"{"type":"reset"}"#));
        assert!(
            !is_estop(r#"{"type":"estop","x":1}"#),
            "what the decoder refuses"
        );
        let long = format!(r#"{{"type":"estop"{}}}"#, " ".repeat(ESTOP_TEXT_MAX));
        assert!(!is_estop(&long), "longer than any estop needs");
    }

    #[test]
    fn liveness_tells_pong_age_and_stuck_writes() {
        let l = Liveness::new();
        assert_eq!(l.unanswered_for(), Duration::ZERO, "nothing asked yet");
        l.pinged();
        std::thread::sleep(Duration::from_millis(20));
        l.pinged();
        assert!(
            l.unanswered_for() >= Duration::from_millis(15),
            "a second ping does not restart the clock of the first"
        );
        l.pong();
        assert_eq!(l.unanswered_for(), Duration::ZERO);
        assert_eq!(l.write_stuck_for(), Duration::ZERO);
        l.writing_since_ms.store(1, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(20));
        assert!(l.write_stuck_for() >= Duration::from_millis(15));
    }
}
