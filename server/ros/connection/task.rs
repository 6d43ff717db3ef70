//! The background task of one connection: dial, announce the topics, serve the session
//! (publish the due commands, ping, read what arrives), and on failure wait (exponential
//! backoff) and do it all again; on shutdown, stop the base, withdraw the topics and close.

use super::command::{Cmd, Outlet, due};
use super::spec::TopicId;
use super::state::{TopicState, TopicStatus, lock};
use super::websocket::{SEND_TIMEOUT, Ws, describe, dial, send, send_op, tls_config};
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
/// How long rosapi has to answer a type query, seconds; after that the type is taken on trust
/// (a bridge launched without rosapi) and the link says it is not verified.
pub(super) const VERIFY_TIMEOUT_S: f64 = 2.0;
/// Period of the topic upkeep: unanswered queries, retries of failed topics, silent feeds.
const UPKEEP: Duration = Duration::from_millis(50);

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
    pub(super) gripper_rx: watch::Receiver<Option<Cmd<bool>>>,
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
        let tls = if url.starts_with("wss://") {
            tls_config(self.spec.ca_file.as_deref()).map(Some)
        } else {
            Ok(None)
        };
        loop {
            self.set_phase(Phase::Connecting);
            let dialled = tokio::select! {
                r = async {
                    match &tls {
                        Ok(tls) => dial(&url, tls.clone()).await,
                        Err(e) => Err(e.clone()),
                    }
                } => r,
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
            state.types_unverified = None;
            for id in TopicId::ALL {
                state.topics[id.index()] = TopicState {
                    status: match self.spec.topic_name(id) {
                        Some(_) => TopicStatus::Checking {
                            deadline: since + VERIFY_TIMEOUT_S,
                        },
                        None => TopicStatus::Unknown,
                    },
                    backoff: self.spec.reconnect_min_s,
                    subscribed: since,
                    resubscribe_at: None,
                };
            }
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
        let mut upkeep = tokio::time::interval(UPKEEP);
        upkeep.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut heard = since;
        let mut base_outlet = Outlet::default();
        let mut arm_outlet = Outlet::default();
        let mut gripper_outlet = Outlet::default();
        // Commands set before this session are never sent: the first change counts from here.
        self.base_rx.mark_unchanged();
        self.gripper_rx.mark_unchanged();
        loop {
            tokio::select! {
                _ = shutdown_requested(&mut self.shutdown_rx) => return End::Shutdown,
                changed = self.base_rx.changed() => {
                    if changed.is_err() {
                        // The control end is gone: that is a shutdown.
                        return End::Shutdown;
                    }
                    // A base command changed to or from zero: out at once, not at the next
                    // period.
                    let base = *self.base_rx.borrow_and_update();
                    let now = self.clock.now();
                    if let Some(op) = self.base_due(base, since, now, &mut base_outlet)
                        && let Err(e) = send_op(sink, &op).await
                    {
                        return End::Lost(e);
                    }
                }
                changed = self.gripper_rx.changed() => {
                    if changed.is_err() {
                        return End::Shutdown;
                    }
                    // A new gripper command: out at once.
                    let gripper = *self.gripper_rx.borrow_and_update();
                    let now = self.clock.now();
                    if let Some(op) = self.gripper_due(gripper, since, now, &mut gripper_outlet)
                        && let Err(e) = send_op(sink, &op).await
                    {
                        return End::Lost(e);
                    }
                }
                _ = publish.tick() => {
                    let now = self.clock.now();
                    let stale = self.spec.stale_s;
                    let base = *self.base_rx.borrow();
                    let arm = *self.arm_rx.borrow();
                    let twist = self.base_due(base, since, now, &mut base_outlet);
                    let target = due(arm, since, now, stale, None, &mut arm_outlet)
                        .filter(|_| self.usable(TopicId::EeTarget))
                        .and_then(|p| self.spec.target_op(&p));
                    let gripper = *self.gripper_rx.borrow();
                    let gripper = self.gripper_due(gripper, since, now, &mut gripper_outlet);
                    for op in [twist, target, gripper].into_iter().flatten() {
                        if let Err(e) = send_op(sink, &op).await {
                            return End::Lost(e);
                        }
                    }
                }
                _ = upkeep.tick() => {
                    for op in self.upkeep(since, self.clock.now()) {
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

    /// The Twist (or TwistStamped) op due for the base's slot now, if any: nothing while its
    /// topic has failed (the bridge would drop it, or log an error for each).
    fn base_due(
        &self,
        slot: Option<Cmd<BaseVelocity>>,
        since: f64,
        now: f64,
        outlet: &mut Outlet,
    ) -> Option<Value> {
        let stop = Some(BaseVelocity::ZERO);
        due(slot, since, now, self.spec.stale_s, stop, outlet)
            .filter(|_| self.usable(TopicId::CmdVel))
            .and_then(|v| self.spec.twist_op(v))
    }

    /// The gripper command due now, if any (nothing while its topic has failed; a stale or
    /// released command is not repeated, and the gripper stays as it is).
    fn gripper_due(
        &self,
        slot: Option<Cmd<bool>>,
        since: f64,
        now: f64,
        outlet: &mut Outlet,
    ) -> Option<Value> {
        due(slot, since, now, self.spec.stale_s, None, outlet)
            .filter(|_| self.usable(TopicId::Gripper))
            .and_then(|close| self.spec.gripper_op(close))
    }

    /// Whether commands on topic `id` can arrive (it has not failed).
    fn usable(&self, id: TopicId) -> bool {
        !matches!(
            lock(&self.state).topic(id).status,
            TopicStatus::Failed { .. }
        )
    }

    /// The topic upkeep at `now`: a type query unanswered in time leaves the type unverified;
    /// a failed topic is announced again when its retry is due; a feed silent for longer than
    /// the feedback timeout is subscribed again, with backoff. Returns the ops to send.
    fn upkeep(&self, since: f64, now: f64) -> Vec<Value> {
        let spec = &self.spec;
        let mut ops = Vec::new();
        let mut state = lock(&self.state);
        for id in TopicId::ALL {
            let Some(name) = spec.topic_name(id) else {
                continue;
            };
            let received = match id {
                TopicId::Feed(f) => state.feed_received(f).filter(|t| *t >= since),
                _ => None,
            };
            let max_backoff = spec.reconnect_max_s;
            let mut unverified = false;
            let t = &mut state.topics[id.index()];
            let again = match t.status {
                TopicStatus::Checking { deadline } if now > deadline => {
                    t.status = TopicStatus::Unverified;
                    unverified = true;
                    false
                }
                TopicStatus::Failed { retry_at, .. } => now >= retry_at,
                _ => false,
            };
            let mut resubscribe = false;
            if let TopicId::Feed(_) = id
                && !matches!(t.status, TopicStatus::Failed { .. })
            {
                let last = received.unwrap_or(t.subscribed).max(t.subscribed);
                if now - last <= spec.feedback_timeout_s {
                    t.resubscribe_at = None;
                    if received.is_some() {
                        t.backoff = spec.reconnect_min_s;
                    }
                } else {
                    match t.resubscribe_at {
                        None => {
                            t.resubscribe_at = Some(now + t.backoff);
                            t.backoff = (t.backoff * 2.0).min(max_backoff);
                        }
                        Some(at) if now >= at => resubscribe = true,
                        Some(_) => {}
                    }
                }
            }
            if again || resubscribe {
                debug!(unit = %spec.unit, "announcing {name} again");
                ops.extend(spec.withdraw_op(id));
                ops.extend(spec.announce_op(id));
                ops.extend(spec.query_op(id));
                t.subscribed = now;
                t.resubscribe_at = None;
                if again {
                    t.status = TopicStatus::Checking {
                        deadline: now + VERIFY_TIMEOUT_S,
                    };
                }
            }
            if unverified && state.types_unverified.is_none() {
                let why = format!(
                    "topic types not verified: {} did not answer within {VERIFY_TIMEOUT_S} s \
                     (is rosapi running?)",
                    crate::ros::protocol::TOPIC_TYPE_SERVICE
                );
                warn!(unit = %spec.unit, "rosbridge at {}: {why}", spec.url);
                state.types_unverified = Some(Arc::from(why));
            }
        }
        ops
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
