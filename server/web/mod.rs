//! The HTTP and WebSocket server: the web UI's static assets, the JSON API, and the state stream.
//!
//! Routes: `GET /` (the console), static assets (embedded in the binary: `web/static/` and the
//! three.js and uPlot files vendored in `web/vendor/three` and `web/vendor/uplot`), `GET /healthz`, `GET /api/state`, `GET /api/modes`,
//! `GET /api/schema` (the protocol's JSON Schema), `GET /ws` (see [`session`]). A broadcaster
//! task turns the control loop's latest snapshot into one serialised `state` message at the
//! broadcast rate and hands its shared bytes to every client through a `tokio::sync::broadcast`
//! channel whose bounded per-receiver queue drops the oldest message for a slow client:
//! serialisation happens once per broadcast, no client copies it, and no client can hold up the
//! loop or the other clients.

mod assets;
pub(crate) mod guard;
pub(crate) mod lane;
pub(crate) mod listener;
pub(crate) mod replay;
pub(crate) mod session;
pub(crate) mod tls;

use crate::backend::Clock;
use crate::config::Plan;
use crate::protocol::{ConsoleInfo, Health, ServerMessage};
use crate::runtime::desk::Desk;
use crate::runtime::journal::Journal;
use crate::runtime::snapshot::Snapshot;
use crate::system::System;
use axum::Router;
use axum::extract::State;
use axum::extract::ws::Utf8Bytes;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, watch};

/// Everything the handlers share.
pub(crate) struct App {
    /// The system served.
    pub system: Arc<System>,
    /// The operator's desk.
    pub desk: Arc<Desk>,
    /// The console clock.
    pub clock: Clock,
    /// Server settings.
    pub config: crate::config::ServerConfig,
    /// What `hello` says about the console (built once).
    pub info: ConsoleInfo,
    /// `GET /api/modes` body (built once).
    pub modes: String,
    /// `GET /api/schema` body (built once).
    pub schema: String,
    /// The latest `state` message, serialised.
    pub latest: watch::Receiver<Utf8Bytes>,
    /// The state stream: each state serialised once, its bytes shared by every client.
    pub states: broadcast::Sender<Utf8Bytes>,
    /// The loop's snapshots (for health).
    pub snapshots: watch::Receiver<Arc<Snapshot>>,
    /// How the console is served (TLS, the open connections).
    pub serving: Serving,
    /// The event log and the recording.
    pub journal: Arc<Journal>,
    /// The hosts and origins it answers to.
    allowed: guard::Allowed,
    /// Wrong operator tokens per address.
    failures: guard::Failures,
    /// The Content-Security-Policy header.
    csp: HeaderValue,
}

/// How the console is served.
#[derive(Clone, Debug)]
pub(crate) struct Serving {
    /// Over TLS (https, wss).
    pub tls: bool,
    /// The open connections.
    pub connections: Arc<listener::Registry>,
    /// The most it holds.
    pub max_connections: usize,
    /// Where observers' writers run ([`lane`]).
    pub observer_lane: tokio::runtime::Handle,
}

/// Builds the shared state and starts the broadcaster on the current runtime.
pub(crate) fn app(
    plan: &Plan,
    system: Arc<System>,
    desk: Arc<Desk>,
    clock: Clock,
    snapshots: watch::Receiver<Arc<Snapshot>>,
    journal: Arc<Journal>,
    serving: Serving,
) -> Arc<App> {
    let info = ConsoleInfo::new(plan);
    let modes = serde_json::to_string(&info.modes).unwrap_or_else(|_| "null".into());
    let schema = crate::protocol::schema().to_string();
    let (states, _) = broadcast::channel(plan.server.client_queue);
    let first = state_text(&snapshots.borrow(), &system, 0, desk.observers(), &journal);
    let (latest_tx, latest) = watch::channel(first);
    let app = Arc::new(App {
        system,
        desk,
        clock,
        config: plan.server.clone(),
        info,
        modes,
        schema,
        latest,
        states,
        snapshots,
        serving,
        journal,
        allowed: guard::Allowed::new(&plan.server.allowed_hosts, &plan.server.allowed_origins),
        failures: guard::Failures::default(),
        csp: HeaderValue::from_str(&guard::content_security_policy(
            &assets::inline_script_hashes(),
        ))
        .unwrap_or_else(|_| HeaderValue::from_static("default-src 'self'")),
    });
    tokio::spawn(broadcast_states(Arc::clone(&app), latest_tx));
    app
}

/// The `state` message of `snapshot`, serialised.
fn state_text(
    snapshot: &Snapshot,
    system: &System,
    seq: u64,
    observers: usize,
    journal: &Journal,
) -> Utf8Bytes {
    ServerMessage::State(snapshot.state(system, seq, observers, journal.shared.record_state()))
        .to_json()
        .into()
}

async fn broadcast_states(app: Arc<App>, latest: watch::Sender<Utf8Bytes>) {
    let mut interval =
        tokio::time::interval(Duration::from_secs_f64(1.0 / app.config.broadcast_hz));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut seq: u64 = 0;
    loop {
        interval.tick().await;
        seq += 1;
        let snapshot = Arc::clone(&app.snapshots.borrow());
        let text = state_text(
            &snapshot,
            &app.system,
            seq,
            app.desk.observers(),
            &app.journal,
        );
        // Cloning `Utf8Bytes` shares the buffer: serialised once, sent to every client.
        latest.send_replace(text.clone());
        // No receivers is fine: nobody is connected.
        let _ = app.states.send(text);
    }
}

/// The router.
pub(crate) fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/api/state", get(api_state))
        .route("/api/modes", get(api_modes))
        .route("/api/schema", get(api_schema))
        .route("/api/events", get(api_events))
        .route("/ws", get(session::upgrade))
        .route("/", get(assets::index))
        .route("/{*path}", get(assets::file))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&app),
            guard_request,
        ))
        .with_state(app)
}

/// Every request: its `Host` must name this console (DNS rebinding); every response: the
/// security headers.
async fn guard_request(
    State(app): State<Arc<App>>,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    guarded(&app.allowed, &app.csp, request, next).await
}

/// [`guard_request`]'s work, for any console (live or replay): answers only requests whose
/// `Host` is `allowed`, and adds the security headers with `csp` to every response.
pub(super) async fn guarded(
    allowed: &guard::Allowed,
    csp: &HeaderValue,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let host = request
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .or_else(|| request.uri().authority().map(|a| a.as_str()))
        .unwrap_or("");
    let mut response = if allowed.host(host) {
        next.run(request).await
    } else {
        tracing::warn!(
            "refused a request for host `{}`: not this console (add it to [server] allowed_hosts)",
            host.chars().take(64).collect::<String>()
        );
        (
            StatusCode::MISDIRECTED_REQUEST,
            "this console does not answer to that host name: add it to [server] allowed_hosts\n",
        )
            .into_response()
    };
    guard::add_security_headers(response.headers_mut(), csp);
    response
}

/// A JSON body that is never cached.
pub(super) fn json_response(status: StatusCode, body: String) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

async fn healthz(State(app): State<Arc<App>>) -> Response {
    let snap = Arc::clone(&app.snapshots.borrow());
    let age = app.clock.now() - snap.output.time;
    let ok = age < 0.5;
    let connections = &app.serving.connections;
    let body = Health {
        connections: crate::protocol::ConnectionsInfo {
            open: connections.open(),
            max: app.serving.max_connections,
            refused: connections.refused(),
        },
        ok,
        control_loop: if ok { "running" } else { "stalled" },
        last_tick_age_s: age,
        stats: &snap.stats,
        observers: app.desk.observers(),
        operator: snap.operator.connected,
    };
    let status = if ok {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    json_response(
        status,
        serde_json::to_string(&body).unwrap_or_else(|_| "{}".into()),
    )
}

async fn api_state(State(app): State<Arc<App>>) -> Response {
    let text = app.latest.borrow().as_str().to_owned();
    json_response(StatusCode::OK, text)
}

async fn api_modes(State(app): State<Arc<App>>) -> Response {
    json_response(StatusCode::OK, app.modes.clone())
}

async fn api_events(State(app): State<Arc<App>>) -> Response {
    let body = crate::protocol::event::Events {
        events: app.journal.shared.events(),
    };
    json_response(
        StatusCode::OK,
        serde_json::to_string(&body).unwrap_or_else(|_| "{}".into()),
    )
}

async fn api_schema(State(app): State<Arc<App>>) -> Response {
    json_response(StatusCode::OK, app.schema.clone())
}
