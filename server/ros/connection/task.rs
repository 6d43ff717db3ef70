//! The background task of one connection: dial, announce the topics, serve the session
//! (publish the due commands, ping, read what arrives), and on failure wait (exponential
//! backoff) and do it all again; on shutdown, stop the base, withdraw the topics and close.

use super::command::{Cmd, Outlet, due};
use super::state::lock;
use super::websocket::{SEND_TIMEOUT, Ws, describe, dial, send, send_op};
use super::{Phase, Spec, State};
use crate::backend::Clock;
use crate::geometry::{BaseVelocity, Iso};
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::{MissedTickBehavior, timeout};
use tokio_tungstenite::tungstenite::Message;
use tracing::{debug, info, warn};

/// Period of WebSocket pings, which detect a peer that vanished without closing.
const KEEPALIVE: Duration = Duration::from_secs(1);
/// With no frame at all (messages or pongs) from the bridge for this long, seconds, the
/// connection is dropped and re-opened.
const SILENCE_LIMIT_S: f64 = 5.0;
/// A session that lasted this long, seconds, resets the reconnection backoff.
const STABLE_SESSION_S: f64 = 1.0;

/// How a session ended.
enum End {
    Shutdown,
    Lost(String),
}

/// The background task of one connection.
pub(super) struct Task {
    pub(super) spec: Arc<Spec>,
    pub(super) clock: Clock,
    pub(super) state: Arc<Mutex<State>>,
    pub(super) base_rx: watch::Receiver<Option<Cmd<BaseVelocity>>>,
    pub(super) arm_rx: watch::Receiver<Option<Cmd<Iso>>>,
    pub(super) shutdown_rx: watch::Receiver<bool>,
    /// Dropped when the task ends, which
    /// [`Connection::close`](super::Connection::close) waits for.
    pub(super) _done: mpsc::Sender<()>,
}

/// Resolves when shutdown is requested or the control end is gone.
async fn shutdown_requested(rx: &mut watch::Receiver<bool>) {
    // An error means the sender is gone, which is a shutdown too.
    let _ = rx.wait_for(|stop| *stop).await;
}

impl Task {
    fn set_phase(&self, phase: Phase) {
        lock(&self.state).phase = phase;
    }

    /// Dials, serves and re-dials (with backoff) until shutdown.
    pub(super) async fn run(mut self) {
        let unit = self.spec.unit.clone();
        let url = self.spec.url.clone();
        let mut backoff = self.spec.reconnect_min_s;
        // Log the first failure after a success at `warn`, repeats at `debug`.
        let mut failing = false;
        loop {
            self.set_phase(Phase::Connecting);
            let dialled = tokio::select! {
                r = dial(&url) => r,
                _ = shutdown_requested(&mut self.shutdown_rx) => break,
            };
            let error = match dialled {
                Ok(ws) => {
                    let started = self.clock.now();
                    match self.session(ws).await {
                        End::Shutdown => break,
                        End::Lost(e) => {
                            warn!(unit = %unit, "rosbridge connection to {url} lost: {e}");
                            failing = true;
                            if self.clock.now() - started >= STABLE_SESSION_S {
                                backoff = self.spec.reconnect_min_s;
                            }
                            e
                        }
                    }
                }
                Err(e) => {
                    if failing {
                        debug!(unit = %unit, "cannot connect to rosbridge at {url}: {e}");
                    } else {
                        warn!(unit = %unit, "cannot connect to rosbridge at {url}: {e} (retrying)");
                        failing = true;
                    }
                    e
                }
            };
            self.set_phase(Phase::Retrying {
                at: self.clock.now() + backoff,
                error: Arc::from(error),
            });
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_secs_f64(backoff)) => {}
                _ = shutdown_requested(&mut self.shutdown_rx) => break,
            }
            backoff = (backoff * 2.0).min(self.spec.reconnect_max_s);
        }
        self.set_phase(Phase::Closed);
        debug!(unit = %unit, "rosbridge connection to {url} closed");
    }

    /// One connected session, from announcing the topics to its end.
    async fn session(&mut self, ws: Ws) -> End {
        let (mut sink, mut stream) = ws.split();
        for op in self.spec.announce_ops() {
            if let Err(e) = send_op(&mut sink, &op).await {
                return End::Lost(e);
            }
        }
        let since = self.clock.now();
        {
            let mut state = lock(&self.state);
            state.phase = Phase::Connected { since };
            state.bridge_status = None;
        }
        info!(unit = %self.spec.unit, "connected to rosbridge at {}", self.spec.url);
        let end = self.serve(&mut sink, &mut stream, since).await;
        if let End::Shutdown = end {
            self.farewell(&mut sink).await;
        }
        end
    }

    async fn serve(
        &mut self,
        sink: &mut SplitSink<Ws, Message>,
        stream: &mut SplitStream<Ws>,
        since: f64,
    ) -> End {
        let mut publish = tokio::time::interval(self.spec.publish_period);
        publish.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut keepalive = tokio::time::interval(KEEPALIVE);
        keepalive.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut heard = since;
        let mut base_outlet = Outlet::default();
        let mut arm_outlet = Outlet::default();
        loop {
            tokio::select! {
                _ = shutdown_requested(&mut self.shutdown_rx) => return End::Shutdown,
                _ = publish.tick() => {
                    let now = self.clock.now();
                    let stale = self.spec.stale_s;
                    let base = *self.base_rx.borrow();
                    let arm = *self.arm_rx.borrow();
                    let twist = due(base, since, now, stale, Some(BaseVelocity::ZERO), &mut base_outlet)
                        .and_then(|v| self.spec.twist_op(v));
                    let target = due(arm, since, now, stale, None, &mut arm_outlet)
                        .and_then(|p| self.spec.target_op(&p));
                    for op in [twist, target].into_iter().flatten() {
                        if let Err(e) = send_op(sink, &op).await {
                            return End::Lost(e);
                        }
                    }
                }
                _ = keepalive.tick() => {
                    let silent = self.clock.now() - heard;
                    if silent > SILENCE_LIMIT_S {
                        return End::Lost(format!("no reply from the bridge for {silent:.1} s"));
                    }
                    if let Err(e) = send(sink, Message::Ping(Default::default())).await {
                        return End::Lost(e);
                    }
                }
                frame = stream.next() => {
                    heard = self.clock.now();
                    match frame {
                        None => return End::Lost("connection closed by the bridge".into()),
                        Some(Err(e)) => return End::Lost(describe(&e)),
                        Some(Ok(Message::Text(text))) => self.on_text(text.as_str(), heard),
                        Some(Ok(Message::Close(frame))) => {
                            let why = frame.map(|f| format!(": {}", f.reason)).unwrap_or_default();
                            return End::Lost(format!("closed by the bridge{why}"));
                        }
                        Some(Ok(Message::Binary(b))) => {
                            debug!(unit = %self.spec.unit, "ignoring a {} byte binary frame", b.len());
                        }
                        Some(Ok(_)) => {}
                    }
                }
            }
        }
    }

    /// Leaves cleanly: stops the base, withdraws the topics, closes. Errors only end it early.
    async fn farewell(&mut self, sink: &mut SplitSink<Ws, Message>) {
        let mut ops: Vec<Value> = self.spec.twist_op(BaseVelocity::ZERO).into_iter().collect();
        ops.extend(self.spec.farewell_ops());
        for op in &ops {
            if let Err(e) = send_op(sink, op).await {
                debug!(unit = %self.spec.unit, "while closing: {e}");
                return;
            }
        }
        match timeout(SEND_TIMEOUT, sink.close()).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => debug!(unit = %self.spec.unit, "while closing: {}", describe(&e)),
            Err(_) => debug!(unit = %self.spec.unit, "while closing: the close frame timed out"),
        }
    }
}
