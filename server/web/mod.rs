//! The HTTP and WebSocket server: the web UI's static assets, the JSON API, and the state stream.
//!
//! Routes: `GET /` (the console), static assets (embedded in the binary: `web/static/` and the
//! three.js files from `web/node_modules`), `GET /healthz`, `GET /api/state`, `GET /api/modes`,
//! `GET /ws` (see [`session`]). A broadcaster task turns the control loop's latest snapshot into
//! one JSON string at the broadcast rate and hands it to every client through a
//! `tokio::sync::broadcast` channel whose bounded per-receiver queue drops the oldest message
//! for a slow client: serialisation happens once per broadcast, and no client can hold up the
//! loop or the other clients.

mod assets;
pub mod session;

use crate::backend::Clock;
use crate::cli::ModesJson;
use crate::config::Plan;
use crate::runtime::desk::Desk;
use crate::runtime::snapshot::{Snapshot, system_json};
use crate::system::System;
use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, watch};

/// Everything the handlers share.
pub struct App {
    /// The system served.
    pub system: Arc<System>,
    /// The operator's desk.
    pub desk: Arc<Desk>,
    /// The console clock.
    pub clock: Clock,
    /// Server settings.
    pub config: crate::config::ServerConfig,
    /// The `hello` message minus role and session (built once).
    pub hello: serde_json::Value,
    /// `GET /api/modes` body (built once).
    pub modes: String,
    /// The latest `state` message.
    pub latest: watch::Receiver<Arc<str>>,
    /// The state stream.
    pub states: broadcast::Sender<Arc<str>>,
    /// The loop's snapshots (for health).
    pub snapshots: watch::Receiver<Arc<Snapshot>>,
}

/// Builds the shared state and starts the broadcaster on the current runtime.
pub fn app(
    config: &Plan,
    system: Arc<System>,
    desk: Arc<Desk>,
    clock: Clock,
    snapshots: watch::Receiver<Arc<Snapshot>>,
) -> Arc<App> {
    let modes = crate::cli::modes_json(&system, true).ok();
    let modes_text = modes
        .as_ref()
        .and_then(|m| serde_json::to_string(m).ok())
        .unwrap_or_else(|| "{}".into());
    let hello = hello_json(config, &system, modes.as_ref());
    let (states, _) = broadcast::channel(config.server.client_queue);
    let first = snapshots.borrow().state_json(&system, 0, desk.observers());
    let (latest_tx, latest) = watch::channel::<Arc<str>>(Arc::from(first));
    let app = Arc::new(App {
        system,
        desk,
        clock,
        config: config.server.clone(),
        hello,
        modes: modes_text,
        latest,
        states,
        snapshots,
    });
    tokio::spawn(broadcast_states(Arc::clone(&app), latest_tx));
    app
}

fn hello_json(config: &Plan, system: &System, modes: Option<&ModesJson>) -> serde_json::Value {
    let c = &config.control;
    serde_json::json!({
        "type": "hello",
        "protocol": crate::protocol::PROTOCOL_VERSION,
        "system": system_json(system),
        "modes": modes,
        "groups": crate::modes::Group::ALL.iter().map(|g| serde_json::json!({
            "group": g.number(), "name": g.name(),
            "count": g.count(system.n() as u32, system.m() as u32),
        })).collect::<Vec<_>>(),
        "control": {
            "rate_hz": c.rate_hz,
            "watchdog_s": c.watchdog_s,
            "localisation_timeout_s": c.localisation_timeout_s,
            "speeds": {
                "arm_linear": c.speeds.arm_linear, "arm_angular": c.speeds.arm_angular,
                "object_linear": c.speeds.object_linear, "object_angular": c.speeds.object_angular,
                "base_linear": c.speeds.base_linear, "base_angular": c.speeds.base_angular,
            },
            "follower": c.follower.law,
        },
        "server": {
            "broadcast_hz": config.server.broadcast_hz,
            "max_message_bytes": config.server.max_message_bytes,
            "command_rate_hz": 50,
        },
    })
}

async fn broadcast_states(app: Arc<App>, latest: watch::Sender<Arc<str>>) {
    let mut interval =
        tokio::time::interval(Duration::from_secs_f64(1.0 / app.config.broadcast_hz));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut seq: u64 = 0;
    loop {
        interval.tick().await;
        seq += 1;
        let snapshot = Arc::clone(&app.snapshots.borrow());
        let text: Arc<str> = Arc::from(snapshot.state_json(&app.system, seq, app.desk.observers()));
        latest.send_replace(Arc::clone(&text));
        // No receivers is fine: nobody is connected.
        let _ = app.states.send(text);
    }
}

/// The router.
pub fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/api/state", get(api_state))
        .route("/api/modes", get(api_modes))
        .route("/ws", get(session::upgrade))
        .route("/", get(assets::index))
        .route("/{*path}", get(assets::file))
        .with_state(app)
}

fn json_response(status: StatusCode, body: String) -> Response {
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
    let body = serde_json::json!({
        "ok": ok,
        "control_loop": if ok { "running" } else { "stalled" },
        "last_tick_age_s": age,
        "loop": snap.stats,
        "observers": app.desk.observers(),
        "operator": snap.operator.connected,
    });
    let status = if ok {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    json_response(status, body.to_string())
}

async fn api_state(State(app): State<Arc<App>>) -> Response {
    let text = app.latest.borrow().to_string();
    json_response(StatusCode::OK, text)
}

async fn api_modes(State(app): State<Arc<App>>) -> Response {
    json_response(StatusCode::OK, app.modes.clone())
}
