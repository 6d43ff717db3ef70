//! The replay's HTTP and WebSocket server (`coop-teleop replay FILE`): the same web console and
//! routes as a live console, over a recording instead of a control loop — none runs, no back
//! end is started, nothing can move anything.
//!
//! Every connection is an observer with its own playback cursor ([`crate::replay::cursor`]):
//! `play`, `pause`, `seek` and `speed` move it; the session streams, at [`STREAM_HZ`] of
//! playback time, the recorded `state` nearest each playback instant (in order while playing;
//! the current one twice a second while paused, so the page knows the link is alive), the
//! recorded events as `event` frames as the cursor passes them, and a `playback` message every
//! frame ([`FRAME_HZ`] of real time) while playing and on each change. A claim, an operator token and every command are refused with `replay`.
//!
//! `GET /api/state` is the recording's first state, `GET /api/events` every recorded event,
//! `GET /healthz` says `"control_loop": "replay"`.

use super::session::Bucket;
use super::{assets, guard, json_response as json, listener};
use crate::config::Plan;
use crate::protocol::client::{MAX_PLAYBACK_SPEED, MIN_PLAYBACK_SPEED, Ping, PlaybackSpeed, Seek};
use crate::protocol::hello::ReplayInfo;
use crate::protocol::state::LoopStats;
use crate::protocol::{
    ClientMessage, ConnectionsInfo, ConsoleInfo, Health, Pong, ProtocolError, RoleName,
    ServerMessage,
};
use crate::replay::cursor::Cursor;
use crate::replay::recording::Recording;
use axum::Router;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// States streamed per second of playback time (the live broadcast's rate).
pub(crate) const STREAM_HZ: f64 = 30.0;
/// The session advances its cursor this often, real time.
const FRAME_HZ: f64 = 30.0;
/// Most states one frame sends (10x speed needs 10; a stalled stream skips ahead).
const MAX_STATES_PER_FRAME: usize = 30;
/// While paused, the current state is sent again this often.
const KEEPALIVE: Duration = Duration::from_millis(500);
/// A connection is pinged this often…
const PING_EVERY: Duration = Duration::from_secs(2);
/// …and dropped when a ping stays unanswered this long.
const PONG_TIMEOUT: Duration = Duration::from_secs(10);
/// A frame the client does not take within this long drops the connection.
const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// What the replay's handlers share.
pub(crate) struct ReplayApp {
    rec: Arc<Recording>,
    info: ConsoleInfo,
    config: crate::config::ServerConfig,
    speed: f64,
    modes: String,
    schema: String,
    first_state: String,
    events: String,
    sessions: AtomicU64,
    observers: AtomicUsize,
    connections: Arc<listener::Registry>,
    max_connections: usize,
    allowed: guard::Allowed,
    csp: HeaderValue,
}

/// A running replay server.
pub(crate) struct Running {
    /// Where it listens.
    pub(crate) addr: SocketAddr,
    stop: oneshot::Sender<()>,
    server: tokio::task::JoinHandle<()>,
}

impl Running {
    /// Stops accepting and waits briefly for the server task.
    pub(crate) async fn shutdown(self) {
        let _ = self.stop.send(());
        let _ = tokio::time::timeout(Duration::from_secs(2), self.server).await;
    }
}

/// Serves `rec` (whose recorded config planned `plan`) on `bind`, each cursor starting at
/// `speed`.
pub(crate) async fn start(
    rec: Arc<Recording>,
    plan: &Plan,
    bind: &str,
    speed: f64,
) -> anyhow::Result<Running> {
    let mut info = ConsoleInfo::new(plan);
    info.replay = Some(ReplayInfo {
        file: rec.name.clone(),
        start: rec.start(),
        end: rec.end(),
        duration: rec.end() - rec.start(),
        ticks: rec.states.len() as u64,
        events: rec.events.len(),
        truncated: rec.truncated.is_some(),
        min_speed: MIN_PLAYBACK_SPEED,
        max_speed: MAX_PLAYBACK_SPEED,
        config: rec.config.clone(),
    });
    let first_state = rec
        .chunk_states(0)?
        .into_iter()
        .next()
        .unwrap_or_else(|| "{}".into());
    let events = serde_json::to_string(&crate::protocol::event::Events {
        events: rec.events.clone(),
    })?;
    let (listener, addr, limits) =
        crate::runtime::listen(bind, plan.server.max_connections).await?;
    let connections = Arc::new(listener::Registry::default());
    let app = Arc::new(ReplayApp {
        rec,
        modes: serde_json::to_string(&info.modes).unwrap_or_else(|_| "null".into()),
        info,
        config: plan.server.clone(),
        speed,
        schema: crate::protocol::schema().to_string(),
        first_state,
        events,
        sessions: AtomicU64::new(0),
        observers: AtomicUsize::new(0),
        connections: Arc::clone(&connections),
        max_connections: limits.max_connections,
        allowed: guard::Allowed::new(&plan.server.allowed_hosts, &plan.server.allowed_origins),
        csp: HeaderValue::from_str(&guard::content_security_policy(
            &assets::inline_script_hashes(),
        ))
        .unwrap_or_else(|_| HeaderValue::from_static("default-src 'self'")),
    });
    let router = Router::new()
        .route("/healthz", get(healthz))
        .route("/api/state", get(api_state))
        .route("/api/modes", get(api_modes))
        .route("/api/schema", get(api_schema))
        .route("/api/events", get(api_events))
        .route("/ws", get(upgrade))
        .route("/", get(assets::index))
        .route("/{*path}", get(assets::file))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&app),
            guard_request,
        ))
        .with_state(app);
    let (stop, stop_rx) = oneshot::channel();
    let server = tokio::spawn(listener::serve(
        listener,
        router,
        limits,
        connections,
        None,
        stop_rx,
    ));
    Ok(Running { addr, stop, server })
}

async fn guard_request(
    State(app): State<Arc<ReplayApp>>,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    super::guarded(&app.allowed, &app.csp, request, next).await
}

async fn healthz(State(app): State<Arc<ReplayApp>>) -> Response {
    let stats = LoopStats::default();
    let body = Health {
        ok: true,
        control_loop: "replay",
        last_tick_age_s: 0.0,
        stats: &stats,
        observers: app.observers.load(Ordering::Relaxed),
        operator: false,
        connections: ConnectionsInfo {
            open: app.connections.open(),
            max: app.max_connections,
            refused: app.connections.refused(),
        },
    };
    json(
        StatusCode::OK,
        serde_json::to_string(&body).unwrap_or_else(|_| "{}".into()),
    )
}

async fn api_state(State(app): State<Arc<ReplayApp>>) -> Response {
    json(StatusCode::OK, app.first_state.clone())
}

async fn api_modes(State(app): State<Arc<ReplayApp>>) -> Response {
    json(StatusCode::OK, app.modes.clone())
}

async fn api_schema(State(app): State<Arc<ReplayApp>>) -> Response {
    json(StatusCode::OK, app.schema.clone())
}

async fn api_events(State(app): State<Arc<ReplayApp>>) -> Response {
    json(StatusCode::OK, app.events.clone())
}

/// Query parameters of `/ws` (the live console's; a token is refused here).
#[derive(Debug, Deserialize)]
pub(crate) struct WsQuery {
    role: Option<String>,
    token: Option<String>,
}

async fn upgrade(
    ws: WebSocketUpgrade,
    Query(q): Query<WsQuery>,
    headers: HeaderMap,
    State(app): State<Arc<ReplayApp>>,
) -> Response {
    let text = |h| headers.get(h).and_then(|v| v.to_str().ok());
    let host = text(header::HOST).unwrap_or("");
    if !app.allowed.origin(text(header::ORIGIN), host, false) {
        return (
            StatusCode::FORBIDDEN,
            "pages of another origin may not connect: add it to [server] allowed_origins\n",
        )
            .into_response();
    }
    if app.observers.load(Ordering::Relaxed) >= app.config.max_observers {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the replay already has {} observers ([server] max_observers)\n",
                app.config.max_observers
            ),
        )
            .into_response();
    }
    ws.max_message_size(super::session::TRANSPORT_LIMIT)
        .max_frame_size(super::session::TRANSPORT_LIMIT)
        .max_write_buffer_size(super::session::WRITE_BUFFER_LIMIT)
        .on_upgrade(move |socket| session(socket, q, app))
}

/// Counts an observer while it lives.
struct Counted(Arc<ReplayApp>);

impl Drop for Counted {
    fn drop(&mut self) {
        self.0.observers.fetch_sub(1, Ordering::Relaxed);
    }
}

fn refused_in_replay(app: &ReplayApp, what: &str) -> ProtocolError {
    ProtocolError::new(
        "replay",
        format!(
            "this is a replay of {}: nothing can be commanded or moved ({what} refused); \
             play, pause, seek and speed move your playback cursor",
            app.rec.name
        ),
    )
}

/// One connection's playback.
struct Playback {
    app: Arc<ReplayApp>,
    cursor: Cursor,
    /// The decompressed chunk last used: its number and its states.
    cache: Option<(usize, Vec<Utf8Bytes>)>,
    /// The state sent last.
    sent: Option<usize>,
    /// The first event not yet passed.
    next_event: usize,
    sink: futures_util::stream::SplitSink<WebSocket, Message>,
}

impl Playback {
    async fn send(&mut self, text: Utf8Bytes) -> bool {
        matches!(
            tokio::time::timeout(WRITE_TIMEOUT, self.sink.send(Message::Text(text))).await,
            Ok(Ok(()))
        )
    }

    async fn send_json(&mut self, m: &ServerMessage<'_>) -> bool {
        self.send(m.to_json().into()).await
    }

    async fn status(&mut self) -> bool {
        let status = ServerMessage::Playback(self.cursor.status());
        self.send_json(&status).await
    }

    /// The recorded state `i`, from the cache or its chunk.
    fn state(&mut self, i: usize) -> Option<Utf8Bytes> {
        let (chunk, slot) = self.app.rec.locate(i)?;
        if self.cache.as_ref().is_none_or(|(c, _)| *c != chunk) {
            match self.app.rec.chunk_states(chunk) {
                Ok(states) => {
                    self.cache = Some((chunk, states.into_iter().map(Utf8Bytes::from).collect()));
                }
                Err(e) => {
                    tracing::warn!("{}: {e}", self.app.rec.name);
                    return None;
                }
            }
        }
        self.cache.as_ref().and_then(|(_, s)| s.get(slot).cloned())
    }

    /// Sends the state nearest the cursor when it is another than the last one sent (or
    /// `always`), then the cursor.
    async fn show(&mut self, always: bool) -> bool {
        let i = self.app.rec.nearest(self.cursor.time());
        if always || self.sent != Some(i) {
            self.sent = Some(i);
            if let Some(text) = self.state(i)
                && !self.send(text).await
            {
                return false;
            }
        }
        self.status().await
    }

    /// The cursor jumped: events are passed from here on.
    fn rewind_events(&mut self) {
        let t = self.cursor.time();
        self.next_event = self.app.rec.events.partition_point(|e| e.time < t);
    }

    /// Sends the events up to `t` not sent yet.
    async fn events_until(&mut self, t: f64) -> bool {
        while let Some(e) = self.app.rec.events.get(self.next_event)
            && e.time <= t
        {
            let m = ServerMessage::Event(e.clone());
            self.next_event += 1;
            if !self.send_json(&m).await {
                return false;
            }
        }
        true
    }

    /// One real-time frame: advance; for each playback instant passed ([`STREAM_HZ`] of
    /// playback time), the events up to it and the state nearest it; then the cursor.
    async fn frame(&mut self, real_dt: f64, keepalive: bool) -> bool {
        let Some(passed) = self.cursor.advance(real_dt) else {
            return !keepalive || self.show(true).await;
        };
        let start = self.app.rec.start();
        for t in passed.instants(start, STREAM_HZ, MAX_STATES_PER_FRAME) {
            if !self.events_until(t).await {
                return false;
            }
            let i = self.app.rec.nearest(t);
            if self.sent != Some(i) {
                self.sent = Some(i);
                if let Some(text) = self.state(i)
                    && !self.send(text).await
                {
                    return false;
                }
            }
        }
        self.events_until(passed.to).await && self.status().await
    }

    /// A client message; `Err` is the refusal to send back.
    async fn handle(&mut self, msg: ClientMessage) -> Result<bool, ProtocolError> {
        Ok(match msg {
            ClientMessage::Ping(Ping { t }) => {
                let pong = ServerMessage::Pong(Pong {
                    t,
                    server_time: self.cursor.time(),
                });
                self.send_json(&pong).await
            }
            ClientMessage::Play {} => {
                let before = self.cursor.time();
                self.cursor.play();
                if self.cursor.time() != before {
                    self.rewind_events();
                    return Ok(self.show(false).await);
                }
                self.status().await
            }
            ClientMessage::Pause {} => {
                self.cursor.pause();
                self.status().await
            }
            ClientMessage::Seek(Seek { time }) => {
                self.cursor.seek(time);
                self.rewind_events();
                self.show(false).await
            }
            ClientMessage::Speed(PlaybackSpeed { speed }) => {
                self.cursor.set_speed(speed);
                self.status().await
            }
            other => return Err(refused_in_replay(&self.app, &format!("`{}`", other.kind()))),
        })
    }
}

async fn session(socket: WebSocket, q: WsQuery, app: Arc<ReplayApp>) {
    app.observers.fetch_add(1, Ordering::Relaxed);
    let _counted = Counted(Arc::clone(&app));
    let id = app.sessions.fetch_add(1, Ordering::Relaxed) + 1;
    let (sink, mut stream) = socket.split();
    let rec = Arc::clone(&app.rec);
    let mut p = Playback {
        cursor: Cursor::new(rec.start(), rec.end(), app.speed),
        cache: None,
        sent: None,
        next_event: 0,
        sink,
        app: Arc::clone(&app),
    };
    let hello = ServerMessage::Hello(app.info.hello(RoleName::Observer, id)).to_json();
    if !p.send(hello.into()).await {
        return;
    }
    let refusal = match (q.role.as_deref(), q.token.as_deref()) {
        (Some("operator"), _) | (_, Some(_)) => Some(refused_in_replay(&app, "the operator role")),
        (None | Some("observer"), None) => None,
        (Some(other), None) => Some(ProtocolError::new(
            "bad_message",
            format!(
                "unknown role `{}`: a replay has observers only (role=observer)",
                other.chars().take(32).collect::<String>()
            ),
        )),
    };
    if let Some(e) = refusal
        && !p.send(e.to_json().into()).await
    {
        return;
    }
    if !p.show(true).await {
        return;
    }
    tracing::info!(session = id, "replay client connected");
    let mut frames = tokio::time::interval(Duration::from_secs_f64(1.0 / FRAME_HZ));
    frames.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut pings = tokio::time::interval(PING_EVERY);
    let mut bucket = Bucket::new(app.config.max_messages_per_s);
    let mut last_frame = Instant::now();
    let mut last_sent = Instant::now();
    let mut unanswered: Option<Instant> = None;
    let limit = app.config.max_message_bytes;
    loop {
        let alive = tokio::select! {
            _ = frames.tick() => {
                let now = Instant::now();
                let dt = now.duration_since(last_frame).as_secs_f64();
                last_frame = now;
                let keepalive = now.duration_since(last_sent) >= KEEPALIVE;
                let ok = p.frame(dt, keepalive).await;
                if keepalive || p.cursor.status().playing {
                    last_sent = now;
                }
                ok
            }
            _ = pings.tick() => {
                if unanswered.is_some_and(|t| t.elapsed() > PONG_TIMEOUT) {
                    false
                } else {
                    unanswered.get_or_insert_with(Instant::now);
                    matches!(
                        tokio::time::timeout(WRITE_TIMEOUT, p.sink.send(Message::Ping(Vec::new().into()))).await,
                        Ok(Ok(()))
                    )
                }
            }
            frame = stream.next() => match frame {
                Some(Ok(Message::Text(text))) => {
                    if !bucket.take() {
                        if bucket.flooding() {
                            break;
                        }
                        continue;
                    }
                    let reply = if text.len() > limit {
                        Err(ProtocolError::new(
                            "too_large",
                            format!("message of {} bytes; the limit is {limit}", text.len()),
                        ))
                    } else {
                        match ClientMessage::decode(text.as_str()) {
                            Ok(m) => p.handle(m).await,
                            Err(e) => Err(e),
                        }
                    };
                    match reply {
                        Ok(ok) => ok,
                        Err(e) => p.send(e.to_json().into()).await,
                    }
                }
                Some(Ok(Message::Binary(_))) => {
                    let e = ProtocolError::new(
                        "bad_message",
                        "binary frames are not part of the protocol: send JSON text",
                    );
                    p.send(e.to_json().into()).await
                }
                Some(Ok(Message::Pong(_))) => {
                    unanswered = None;
                    true
                }
                Some(Ok(Message::Ping(_))) => true,
                Some(Ok(Message::Close(_)) | Err(_)) | None => false,
            },
        };
        if !alive {
            break;
        }
    }
    tracing::info!(session = id, "replay client disconnected");
}
