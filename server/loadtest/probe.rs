//! The operator probe: one operator connection for the whole run, on its own thread and
//! runtime so that the attacks' tasks never delay its clock. It sends deadman-released
//! commands at the server's `command_rate_hz` and a `ping` every 50 ms, and records, per
//! measurement window, the pongs' round trips, the states it receives (from their `seq`), the
//! loop figures they carry (`state.loop`, whatever fields it has), and what it is told (roles,
//! errors). It reconnects (with takeover) when the server drops it, and says so.

use super::net::{self, Target, close_words, released_command};
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use tokio_tungstenite::tungstenite::Message;

/// How often the probe pings.
const PING_EVERY: Duration = Duration::from_millis(50);
/// A send that takes longer than this ends the connection (then the probe reconnects).
const SEND_TIMEOUT: Duration = Duration::from_secs(5);
/// No frame at all for this long (states come many times a second) ends the connection.
const SILENCE: Duration = Duration::from_secs(10);

/// What the server says about itself in `hello`.
#[derive(Clone, Debug, Serialize)]
pub(super) struct ServerInfo {
    pub(super) protocol: Option<u64>,
    pub(super) command_rate_hz: f64,
    pub(super) broadcast_hz: Option<f64>,
    pub(super) loop_rate_hz: Option<f64>,
    pub(super) max_messages_per_s: Option<f64>,
}

/// The probe's view now.
#[derive(Clone, Debug, Default)]
pub(super) struct Live {
    /// The probe holds the operator role.
    pub(super) operating: bool,
    /// Why the console refused the probe for good (a wrong token).
    pub(super) refused: Option<String>,
    pub(super) server: Option<ServerInfo>,
    /// The operator's session in the latest state (`None`: nobody operates).
    pub(super) operator_session: Option<u64>,
    /// `clients.observers` in the latest state.
    pub(super) observers: Option<u64>,
    /// The probe's own session.
    pub(super) session: Option<u64>,
    last_seq: Option<u64>,
    last_loop: Option<Map<String, Value>>,
}

/// What the probe saw during one measurement window.
#[derive(Debug, Default)]
pub(super) struct Window {
    pub(super) rtt_ms: Vec<f64>,
    pub(super) pings: u64,
    pub(super) commands: u64,
    pub(super) states: u64,
    /// States skipped (gaps in `seq`).
    pub(super) missed: u64,
    /// States with `safety.watchdog` true.
    pub(super) watchdog_states: u64,
    /// States with `motion.active` true.
    pub(super) motion_states: u64,
    /// The largest value of every numeric `state.loop` field during the window.
    pub(super) loop_max: BTreeMap<String, f64>,
    /// `state.loop` of the last state before the window, and of the last one in it.
    pub(super) loop_start: Option<Map<String, Value>>,
    pub(super) loop_end: Option<Map<String, Value>>,
    /// `error` frames the probe got, by code.
    pub(super) errors: BTreeMap<String, u64>,
    /// What happened to the probe: role changes, lost connections (with the time into the
    /// window).
    pub(super) events: Vec<String>,
    started: Option<Instant>,
}

impl Window {
    fn event(&mut self, what: impl std::fmt::Display) {
        if self.events.len() < 50 {
            self.events.push(match self.started {
                Some(s) => format!("{what} at {:.2} s", s.elapsed().as_secs_f64()),
                None => what.to_string(),
            });
        }
    }
}

#[derive(Default)]
struct Shared {
    live: Live,
    window: Window,
}

/// The running probe.
pub(super) struct Probe {
    shared: Arc<Mutex<Shared>>,
    send: mpsc::UnboundedSender<String>,
    shutdown: watch::Sender<bool>,
    done: std::sync::mpsc::Receiver<()>,
}

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Probe {
    /// Starts the probe on its own thread; `epoch` is the clock of the pings' `t`.
    pub(super) fn start(target: Target, epoch: Instant) -> anyhow::Result<Probe> {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let (send, send_rx) = mpsc::unbounded_channel();
        let (shutdown, shutdown_rx) = watch::channel(false);
        let (done_tx, done) = std::sync::mpsc::channel();
        let inner = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("loadtest-probe".into())
            .spawn(move || {
                match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt.block_on(supervise(target, &inner, epoch, send_rx, shutdown_rx)),
                    Err(e) => lock(&inner).live.refused = Some(format!("probe runtime: {e}")),
                }
                let _ = done_tx.send(());
            })?;
        Ok(Probe {
            shared,
            send,
            shutdown,
            done,
        })
    }

    /// Waits until the probe operates, and returns what the server said in `hello`.
    pub(super) async fn ready(&self, within: Duration) -> anyhow::Result<ServerInfo> {
        let deadline = Instant::now() + within;
        loop {
            {
                let s = lock(&self.shared);
                if let Some(why) = &s.live.refused {
                    anyhow::bail!("the console refused the operator probe: {why}");
                }
                if let (true, Some(server)) = (s.live.operating, &s.live.server) {
                    return Ok(server.clone());
                }
                if Instant::now() >= deadline {
                    let last = s.window.events.last().cloned().unwrap_or_default();
                    anyhow::bail!(
                        "the operator probe did not get the operator role within {} s ({last})",
                        within.as_secs()
                    );
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    pub(super) fn live(&self) -> Live {
        lock(&self.shared).live.clone()
    }

    /// Starts a measurement window.
    pub(super) fn begin(&self) {
        let mut s = lock(&self.shared);
        s.window = Window {
            loop_start: s.live.last_loop.clone(),
            started: Some(Instant::now()),
            ..Window::default()
        };
    }

    /// Ends the measurement window and returns what it saw.
    pub(super) fn end(&self) -> Window {
        let mut s = lock(&self.shared);
        let mut w = std::mem::take(&mut s.window);
        w.loop_end = s.live.last_loop.clone();
        w
    }

    /// Sends a text frame on the probe's connection (dropped when it is not connected).
    pub(super) fn send(&self, text: String) {
        let _ = self.send.send(text);
    }

    /// Stops the probe and waits (briefly) for its thread.
    pub(super) fn stop(self) {
        let _ = self.shutdown.send(true);
        let _ = self.done.recv_timeout(Duration::from_secs(3));
    }
}

async fn supervise(
    target: Target,
    shared: &Mutex<Shared>,
    epoch: Instant,
    mut outbox: mpsc::UnboundedReceiver<String>,
    mut shutdown: watch::Receiver<bool>,
) {
    let seq = AtomicU64::new(0);
    loop {
        let ended = tokio::select! {
            why = connection(&target, shared, epoch, &mut outbox, &seq) => why,
            _ = shutdown.changed() => return,
        };
        let refused = {
            let mut s = lock(shared);
            s.live.operating = false;
            s.live.session = None;
            s.window
                .event(format_args!("probe connection ended ({ended})"));
            s.live.refused.is_some()
        };
        tracing::debug!(%ended, "probe connection ended");
        if refused {
            let _ = shutdown.changed().await;
            return;
        }
        tokio::select! {
            () = tokio::time::sleep(Duration::from_millis(300)) => {}
            _ = shutdown.changed() => return,
        }
    }
}

/// One probe connection, until it ends; returns why it ended.
async fn connection(
    target: &Target,
    shared: &Mutex<Shared>,
    epoch: Instant,
    outbox: &mut mpsc::UnboundedReceiver<String>,
    seq: &AtomicU64,
) -> String {
    let ws = match net::ws(target, &target.operator_query(), None).await {
        Ok((ws, _)) => ws,
        Err(e) => return format!("connect failed: {e:#}"),
    };
    let (mut sink, mut stream) = ws.split();
    let hello = match tokio::time::timeout(net::CONNECT_TIMEOUT, stream.next()).await {
        Ok(Some(Ok(Message::Text(t)))) => serde_json::from_str::<Value>(&t).unwrap_or_default(),
        Ok(Some(Ok(other))) => return format!("the first frame was not hello: {other:?}"),
        Ok(Some(Err(e))) => return format!("read failed: {e}"),
        Ok(None) => return "the server ended the connection before hello".into(),
        Err(_) => return "no hello within 5 s".into(),
    };
    if hello["type"] != "hello" {
        return "the first frame was not hello".into();
    }
    let rate = hello["server"]["command_rate_hz"]
        .as_f64()
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(50.0)
        .min(1000.0);
    {
        let mut s = lock(shared);
        s.live.session = hello["session"].as_u64();
        s.live.operating = hello["role"] == "operator";
        s.live.server = Some(ServerInfo {
            protocol: hello["protocol"].as_u64(),
            command_rate_hz: rate,
            broadcast_hz: hello["server"]["broadcast_hz"].as_f64(),
            loop_rate_hz: hello["control"]["rate_hz"].as_f64(),
            max_messages_per_s: hello["server"]["max_messages_per_s"].as_f64(),
        });
        let role = hello["role"].as_str().unwrap_or("?").to_string();
        s.window.event(format_args!(
            "probe connected as {role} (session {})",
            hello["session"]
        ));
    }

    let writer = async {
        let mut commands = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
        commands.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut pings = tokio::time::interval(PING_EVERY);
        pings.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            let text = tokio::select! {
                _ = commands.tick() => {
                    let mut s = lock(shared);
                    if !s.live.operating {
                        continue;
                    }
                    s.window.commands += 1;
                    let n = seq.fetch_add(1, Ordering::Relaxed) + 1;
                    released_command(n, epoch.elapsed().as_secs_f64())
                }
                _ = pings.tick() => {
                    lock(shared).window.pings += 1;
                    format!(r#"{{"type":"ping","t":{:.6}}}"#, epoch.elapsed().as_secs_f64())
                }
                text = outbox.recv() => match text {
                    Some(text) => text,
                    None => return "the tool stopped".to_string(),
                },
            };
            match tokio::time::timeout(SEND_TIMEOUT, sink.send(Message::Text(text.into()))).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return format!("send failed: {e}"),
                Err(_) => return format!("a send blocked for {} s", SEND_TIMEOUT.as_secs()),
            }
        }
    };
    let reader = async {
        loop {
            match tokio::time::timeout(SILENCE, stream.next()).await {
                Ok(Some(Ok(Message::Text(t)))) => on_frame(&t, shared, epoch),
                Ok(Some(Ok(Message::Close(frame)))) => {
                    return format!("closed by the server: {}", close_words(frame.as_ref()));
                }
                Ok(Some(Ok(_))) => {}
                Ok(Some(Err(e))) => return format!("read failed: {e}"),
                Ok(None) => return "the server ended the connection".to_string(),
                Err(_) => return format!("no frame for {} s", SILENCE.as_secs()),
            }
        }
    };
    tokio::select! {
        why = writer => why,
        why = reader => why,
    }
}

fn on_frame(text: &str, shared: &Mutex<Shared>, epoch: Instant) {
    let now = epoch.elapsed().as_secs_f64();
    let Ok(v) = serde_json::from_str::<Value>(text) else {
        *lock(shared)
            .window
            .errors
            .entry("<not JSON>".into())
            .or_default() += 1;
        return;
    };
    let mut s = lock(shared);
    let s = &mut *s;
    match v["type"].as_str() {
        Some("pong") => {
            if let Some(t) = v["t"].as_f64() {
                s.window.rtt_ms.push((now - t) * 1000.0);
            }
        }
        Some("state") => {
            if let Some(seq) = v["seq"].as_u64() {
                match s.live.last_seq {
                    Some(last) if seq > last => s.window.missed += seq - last - 1,
                    Some(last) => s
                        .window
                        .event(format_args!("state seq went from {last} back to {seq}")),
                    None => {}
                }
                s.live.last_seq = Some(seq);
            }
            s.window.states += 1;
            if v["safety"]["watchdog"] == true {
                s.window.watchdog_states += 1;
            }
            if v["motion"]["active"] == true {
                s.window.motion_states += 1;
            }
            let op = &v["operator"];
            s.live.operator_session = if op["connected"] == true {
                op["session"].as_u64()
            } else {
                None
            };
            s.live.observers = v["clients"]["observers"].as_u64();
            if let Some(stats) = v["loop"].as_object() {
                for (name, value) in stats {
                    if let Some(x) = value.as_f64() {
                        let max = s.window.loop_max.entry(name.clone()).or_insert(x);
                        *max = max.max(x);
                    }
                }
                s.live.last_loop = Some(stats.clone());
            }
        }
        Some("role") => {
            s.live.operating = v["role"] == "operator";
            s.window.event(format_args!(
                "probe became {} ({})",
                v["role"].as_str().unwrap_or("?"),
                v["reason"].as_str().unwrap_or("?")
            ));
        }
        Some("error") => {
            let code = v["code"].as_str().unwrap_or("?").to_string();
            if code == "unauthorized" {
                s.live.refused = Some(v["message"].as_str().unwrap_or("unauthorized").into());
            }
            *s.window.errors.entry(code).or_default() += 1;
        }
        _ => {}
    }
}
