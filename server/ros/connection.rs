//! One robot's rosbridge connection: a background task that keeps one WebSocket to the robot's
//! bridge open, and the shared state through which the control loop talks to it.
//!
//! The task connects (TCP_NODELAY set), advertises the command topics, subscribes to the
//! feedback topics, then publishes the latest command at the publish rate and records the
//! feedback it receives, stamped with the shared [`Clock`] at receipt. On any failure it waits
//! (exponential backoff) and does it all again. Commands reach it through [`watch`] slots that
//! hold only the latest value: nothing is queued, so nothing stale is sent after a reconnect —
//! a command set before the current session started is never published, and a command older
//! than the stale limit (the loop stopped calling) is replaced by one stop (zero Twist for a
//! base; nothing for an arm, which holds its last target). On shutdown it sends a zero Twist if
//! connected, unadvertises, unsubscribes and closes.
//!
//! A ROS 1 bridge reports no errors on the wire, so the link's health is judged from what
//! arrives: see [`State::link`].

use super::protocol::{self, Incoming, MsgType, RosTime};
use super::{RobotParts, RosVersion, RosbridgeConfig};
use crate::backend::{Clock, Link, Odometry};
use crate::control::Stamped;
use crate::geometry::{BaseVelocity, Iso};
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::sync::watch;
use tokio::time::{MissedTickBehavior, timeout};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};
use tracing::{debug, info, warn};

/// The [`Link::kind`] of every rosbridge link.
pub const KIND: &str = "rosbridge";
/// Longest wait for the TCP connection and WebSocket handshake.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
/// Longest wait for one frame to be written; longer means a congested or dead link, and a
/// command that late would be stale: the connection is dropped and re-opened.
const SEND_TIMEOUT: Duration = Duration::from_secs(1);
/// Period of WebSocket pings, which detect a peer that vanished without closing.
const KEEPALIVE: Duration = Duration::from_secs(1);
/// With no frame at all (messages or pongs) from the bridge for this long, seconds, the
/// connection is dropped and re-opened.
const SILENCE_LIMIT_S: f64 = 5.0;
/// A session that lasted this long, seconds, resets the reconnection backoff.
const STABLE_SESSION_S: f64 = 1.0;
/// Commands older than this, seconds (or 3 publish periods if longer), are stale.
const STALE_MIN_S: f64 = 0.25;
/// Frames larger than this end the connection (the parser rejects anything over
/// [`protocol::MAX_INCOMING_BYTES`] without ending it).
const MAX_FRAME_BYTES: usize = 4 << 20;
/// Subscriptions keep only the latest message at the bridge.
const QUEUE_LENGTH: u32 = 1;

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// What one connection serves, resolved once from the unit's config.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Unit id.
    pub unit: String,
    /// Bridge URL.
    pub url: String,
    /// ROS version of the bridge.
    pub version: RosVersion,
    /// Base command topic (geometry_msgs/Twist), when the unit has a base.
    pub cmd_vel_topic: Option<String>,
    /// EE target topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_target_topic: Option<String>,
    /// EE feedback topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_pose_topic: Option<String>,
    /// Odometry topic (nav_msgs/Odometry), optional.
    pub odom_topic: Option<String>,
    /// World-frame localisation topic (geometry_msgs/PoseStamped), optional.
    pub pose_topic: Option<String>,
    /// `frame_id` of EE targets and expected of EE feedback.
    pub mount_frame: String,
    /// Feedback older than this marks the link down, seconds.
    pub feedback_timeout_s: f64,
    /// Subscription throttle, milliseconds.
    pub throttle_ms: u32,
    /// Period of command publishing.
    pub publish_period: Duration,
    /// Age at which a command is stale, seconds.
    pub stale_s: f64,
    /// First reconnection wait, seconds.
    pub reconnect_min_s: f64,
    /// Longest reconnection wait, seconds.
    pub reconnect_max_s: f64,
}

impl Spec {
    /// Resolves a validated config section; topics for parts the unit lacks are dropped.
    pub fn new(
        unit_id: &str,
        parts: RobotParts,
        config: &RosbridgeConfig,
        publish_rate_hz: f64,
    ) -> Self {
        let period = 1.0 / publish_rate_hz;
        Spec {
            unit: unit_id.to_string(),
            url: config.url.clone(),
            version: config.ros_version,
            cmd_vel_topic: config.cmd_vel_topic.clone().filter(|_| parts.base),
            ee_target_topic: config.ee_target_topic.clone().filter(|_| parts.arm),
            ee_pose_topic: config.ee_pose_topic.clone().filter(|_| parts.arm),
            odom_topic: config.odom_topic.clone(),
            pose_topic: config.pose_topic.clone(),
            mount_frame: config.mount_frame_for(unit_id),
            feedback_timeout_s: config.feedback_timeout_s,
            throttle_ms: config.throttle_ms,
            publish_period: Duration::from_secs_f64(period),
            stale_s: STALE_MIN_S.max(3.0 * period),
            reconnect_min_s: config.reconnect_min_s,
            reconnect_max_s: config.reconnect_max_s,
        }
    }

    fn topic(&self, feed: Feed) -> Option<&str> {
        match feed {
            Feed::EePose => self.ee_pose_topic.as_deref(),
            Feed::Odometry => self.odom_topic.as_deref(),
            Feed::Pose => self.pose_topic.as_deref(),
        }
    }

    fn id(&self, op: &str, topic: &str) -> String {
        format!("{op}:{}:{topic}", self.unit)
    }

    /// The advertise and subscribe ops that open a session, in order.
    pub fn announce_ops(&self) -> Vec<Value> {
        let v = self.version;
        let mut ops = Vec::new();
        let advertised = [
            (&self.cmd_vel_topic, MsgType::Twist),
            (&self.ee_target_topic, MsgType::PoseStamped),
        ];
        for (topic, ty) in advertised {
            if let Some(t) = topic {
                ops.push(protocol::advertise(&self.id("advertise", t), t, ty.name(v)));
            }
        }
        for feed in [Feed::EePose, Feed::Odometry, Feed::Pose] {
            if let Some(t) = self.topic(feed) {
                ops.push(protocol::subscribe(
                    &self.id("subscribe", t),
                    t,
                    feed.msg_type().name(v),
                    self.throttle_ms,
                    QUEUE_LENGTH,
                ));
            }
        }
        ops
    }

    /// The unsubscribe and unadvertise ops that close a session.
    fn farewell_ops(&self) -> Vec<Value> {
        let mut ops = Vec::new();
        for feed in [Feed::EePose, Feed::Odometry, Feed::Pose] {
            if let Some(t) = self.topic(feed) {
                ops.push(protocol::unsubscribe(&self.id("subscribe", t), t));
            }
        }
        for t in [&self.cmd_vel_topic, &self.ee_target_topic]
            .into_iter()
            .flatten()
        {
            ops.push(protocol::unadvertise(&self.id("advertise", t), t));
        }
        ops
    }

    fn twist_op(&self, v: BaseVelocity) -> Option<Value> {
        let t = self.cmd_vel_topic.as_deref()?;
        Some(protocol::publish(
            &self.id("publish", t),
            t,
            protocol::twist(v),
        ))
    }

    fn target_op(&self, mount_from_ee: &Iso) -> Option<Value> {
        let t = self.ee_target_topic.as_deref()?;
        let msg = protocol::pose_stamped(
            self.version,
            &self.mount_frame,
            RosTime::now(),
            mount_from_ee,
        );
        Some(protocol::publish(&self.id("publish", t), t, msg))
    }
}

/// A feedback stream the link can depend on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feed {
    /// The arm's EE pose.
    EePose,
    /// The base's odometry.
    Odometry,
    /// The base's world-frame localisation.
    Pose,
}

impl Feed {
    fn label(self) -> &'static str {
        match self {
            Feed::EePose => "EE pose",
            Feed::Odometry => "odometry",
            Feed::Pose => "pose",
        }
    }

    fn msg_type(self) -> MsgType {
        match self {
            Feed::Odometry => MsgType::Odometry,
            Feed::EePose | Feed::Pose => MsgType::PoseStamped,
        }
    }
}

/// A command handed to the task: the latest value, when it was set (controller time), and
/// whether its sender is gone (`closing`: a base then gets one last zero Twist).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cmd<T> {
    /// The command.
    pub value: T,
    /// Controller time it was set.
    pub stamp: f64,
    /// The driver half was dropped: stop and publish no more.
    pub closing: bool,
}

/// Per-session publishing state of one command topic.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outlet {
    /// The stop for a stale command has been sent.
    stopped: bool,
    /// The sender is gone and its stop has been sent.
    closed: bool,
}

/// What to publish on this tick for one command slot: the fresh command; or, once, `stop` when
/// the command went stale or its sender closed; nothing for a command older than the session.
pub fn due<T: Copy>(
    slot: Option<Cmd<T>>,
    session_start: f64,
    now: f64,
    stale_s: f64,
    stop: Option<T>,
    outlet: &mut Outlet,
) -> Option<T> {
    let cmd = slot?;
    if outlet.closed {
        return None;
    }
    if cmd.closing {
        outlet.closed = true;
        return stop;
    }
    if cmd.stamp < session_start {
        return None;
    }
    if now - cmd.stamp <= stale_s {
        outlet.stopped = false;
        return Some(cmd.value);
    }
    if outlet.stopped {
        None
    } else {
        outlet.stopped = true;
        stop
    }
}

/// Where the connection is.
#[derive(Clone, Debug, PartialEq)]
pub enum Phase {
    /// Dialling the bridge.
    Connecting,
    /// Connected, topics announced, since this controller time.
    Connected {
        /// Controller time the session started.
        since: f64,
    },
    /// Waiting to dial again.
    Retrying {
        /// Controller time of the next attempt.
        at: f64,
        /// Why the last attempt or session failed.
        error: String,
    },
    /// Shut down.
    Closed,
}

/// The latest value of one feedback stream and how it has been going.
#[derive(Clone, Debug, PartialEq)]
pub struct FeedState<T> {
    /// Latest valid value.
    pub latest: Option<T>,
    /// Controller time the latest valid value arrived.
    pub received: Option<f64>,
    /// Messages rejected so far.
    pub rejected: u64,
    /// Controller time and reason of the latest rejection.
    pub last_rejection: Option<(f64, String)>,
}

impl<T> Default for FeedState<T> {
    fn default() -> Self {
        FeedState {
            latest: None,
            received: None,
            rejected: 0,
            last_rejection: None,
        }
    }
}

impl<T> FeedState<T> {
    fn accept(&mut self, value: T, now: f64) {
        self.latest = Some(value);
        self.received = Some(now);
    }

    /// Records a rejection; true when its reason differs from the previous one (worth a log).
    fn reject(&mut self, reason: String, now: f64) -> bool {
        self.rejected += 1;
        let new = self
            .last_rejection
            .as_ref()
            .is_none_or(|(_, r)| *r != reason);
        self.last_rejection = Some((now, reason));
        new
    }

    /// Accepts a parsed message (converted by `make`) or records why it was rejected; returns
    /// the reason when it is worth a log.
    fn update<M>(
        &mut self,
        parsed: Result<M, String>,
        now: f64,
        make: impl FnOnce(M) -> T,
    ) -> Option<String> {
        match parsed {
            Ok(m) => {
                self.accept(make(m), now);
                None
            }
            Err(reason) => self.reject(reason.clone(), now).then_some(reason),
        }
    }
}

/// Everything the task shares with the control loop.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Connection phase.
    pub phase: Phase,
    /// EE pose feedback (`mount_from_ee`).
    pub ee: FeedState<Stamped>,
    /// Odometry.
    pub odom: FeedState<Odometry>,
    /// Localisation (`world_from_body`).
    pub pose: FeedState<Stamped>,
    /// Controller time and text of the latest error or warning from the bridge in this session
    /// (a status op, an undecodable frame).
    pub bridge_status: Option<(f64, String)>,
}

impl Default for State {
    fn default() -> Self {
        State {
            phase: Phase::Connecting,
            ee: FeedState::default(),
            odom: FeedState::default(),
            pose: FeedState::default(),
            bridge_status: None,
        }
    }
}

impl State {
    fn feed_times(&self, feed: Feed) -> (Option<f64>, Option<&(f64, String)>) {
        match feed {
            Feed::EePose => (self.ee.received, self.ee.last_rejection.as_ref()),
            Feed::Odometry => (self.odom.received, self.odom.last_rejection.as_ref()),
            Feed::Pose => (self.pose.received, self.pose.last_rejection.as_ref()),
        }
    }

    /// The link as seen at `now`: up only when connected and, if `need` names a feed, that
    /// feed delivered a valid message in this session within the feedback timeout.
    pub fn link(&self, spec: &Spec, need: Option<Feed>, now: f64) -> Link {
        let since = match &self.phase {
            Phase::Connecting => return Link::down(KIND, format!("connecting to {}", spec.url)),
            Phase::Retrying { at, error } => {
                return Link::down(
                    KIND,
                    format!("reconnecting in {:.1} s: {error}", (at - now).max(0.0)),
                );
            }
            Phase::Closed => return Link::down(KIND, "closed"),
            Phase::Connected { since } => *since,
        };
        let connected = format!("connected to {}", spec.url);
        let Some((feed, topic)) = need.and_then(|f| Some((f, spec.topic(f)?))) else {
            return Link::up(KIND, connected);
        };
        let (received, rejection) = self.feed_times(feed);
        let received = received.filter(|t| *t >= since);
        let age = now - received.unwrap_or(since);
        if received.is_some() && age <= spec.feedback_timeout_s {
            return Link::up(KIND, connected);
        }
        let mut detail = if received.is_none() && age <= spec.feedback_timeout_s {
            format!("{connected}, waiting for {} on {topic}", feed.label())
        } else {
            format!("no {} on {topic} for {:.1} s", feed.label(), age.max(0.0))
        };
        if let Some((t, reason)) = rejection
            && received.is_none_or(|r| *t > r)
        {
            detail.push_str(&format!(" (last message rejected: {reason})"));
        }
        if let Some((t, s)) = &self.bridge_status
            && received.is_none_or(|r| *t > r)
        {
            detail.push_str(&format!(" (bridge: {s})"));
        }
        Link::down(KIND, detail)
    }
}

/// Locks the shared state, surviving a poisoned lock (the state stays consistent per field).
pub fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The control loop's end of a connection. Dropping it shuts the task down.
#[derive(Debug)]
pub struct Connection {
    /// What it serves.
    pub spec: Arc<Spec>,
    /// The shared clock.
    pub clock: Clock,
    state: Arc<Mutex<State>>,
    base_tx: watch::Sender<Option<Cmd<BaseVelocity>>>,
    arm_tx: watch::Sender<Option<Cmd<Iso>>>,
    shutdown_tx: watch::Sender<bool>,
    done_rx: Mutex<mpsc::Receiver<()>>,
}

impl Connection {
    /// Spawns the connection task on `handle` and returns its control end.
    pub fn start(handle: &tokio::runtime::Handle, clock: Clock, spec: Spec) -> Connection {
        let spec = Arc::new(spec);
        let state = Arc::new(Mutex::new(State::default()));
        let (base_tx, base_rx) = watch::channel(None);
        let (arm_tx, arm_rx) = watch::channel(None);
        let (shutdown_tx, shutdown_rx) = watch::channel(false);
        let (done_tx, done_rx) = mpsc::channel();
        let task = Task {
            spec: Arc::clone(&spec),
            clock,
            state: Arc::clone(&state),
            base_rx,
            arm_rx,
            shutdown_rx,
            _done: done_tx,
        };
        handle.spawn(task.run());
        Connection {
            spec,
            clock,
            state,
            base_tx,
            arm_tx,
            shutdown_tx,
            done_rx: Mutex::new(done_rx),
        }
    }

    /// Hands the latest base velocity to the task (never blocks on the network).
    pub fn set_velocity(&self, velocity: BaseVelocity) {
        self.base_tx.send_replace(Some(Cmd {
            value: velocity,
            stamp: self.clock.now(),
            closing: false,
        }));
    }

    /// Hands the latest EE target to the task.
    pub fn set_target(&self, mount_from_ee: Iso) {
        self.arm_tx.send_replace(Some(Cmd {
            value: mount_from_ee,
            stamp: self.clock.now(),
            closing: false,
        }));
    }

    /// The base half is gone: send one zero Twist and publish no more base commands.
    pub fn release_base(&self) {
        self.base_tx.send_replace(Some(Cmd {
            value: BaseVelocity::ZERO,
            stamp: self.clock.now(),
            closing: true,
        }));
    }

    /// The arm half is gone: publish no more EE targets (the arm holds its last one).
    pub fn release_arm(&self) {
        self.arm_tx.send_modify(|slot| {
            if let Some(cmd) = slot {
                cmd.closing = true;
            }
        });
    }

    /// A copy of the shared state.
    pub fn state(&self) -> State {
        lock(&self.state).clone()
    }

    /// The link at `now`, depending on `need` (see [`State::link`]).
    pub fn link(&self, need: Option<Feed>, now: f64) -> Link {
        lock(&self.state).link(&self.spec, need, now)
    }

    /// Latest EE pose.
    pub fn ee_pose(&self) -> Option<Stamped> {
        lock(&self.state).ee.latest
    }

    /// Latest odometry.
    pub fn odometry(&self) -> Option<Odometry> {
        lock(&self.state).odom.latest
    }

    /// Latest localisation pose.
    pub fn pose(&self) -> Option<Stamped> {
        lock(&self.state).pose.latest
    }

    /// Asks the task to stop (zero Twist, unadvertise, close) without waiting.
    pub fn shutdown(&self) {
        self.shutdown_tx.send_replace(true);
    }

    /// Asks the task to stop and waits up to `limit` for it to finish; true when it did.
    /// Blocks the calling thread: call it from the control thread, not from async code.
    pub fn close(&self, limit: Duration) -> bool {
        self.shutdown();
        let rx = self.done_rx.lock().unwrap_or_else(PoisonError::into_inner);
        matches!(
            rx.recv_timeout(limit),
            Err(mpsc::RecvTimeoutError::Disconnected)
        )
    }
}

impl Drop for Connection {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// How a session ended.
enum End {
    Shutdown,
    Lost(String),
}

/// The background task of one connection.
struct Task {
    spec: Arc<Spec>,
    clock: Clock,
    state: Arc<Mutex<State>>,
    base_rx: watch::Receiver<Option<Cmd<BaseVelocity>>>,
    arm_rx: watch::Receiver<Option<Cmd<Iso>>>,
    shutdown_rx: watch::Receiver<bool>,
    /// Dropped when the task ends, which [`Connection::close`] waits for.
    _done: mpsc::Sender<()>,
}

/// Resolves when shutdown is requested or the control end is gone.
async fn shutdown_requested(rx: &mut watch::Receiver<bool>) {
    // An error means the sender is gone, which is a shutdown too.
    let _ = rx.wait_for(|stop| *stop).await;
}

/// A short description of a WebSocket error for the link detail.
fn describe(e: &tungstenite::Error) -> String {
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

async fn dial(url: &str) -> Result<Ws, String> {
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_FRAME_BYTES))
        .max_frame_size(Some(MAX_FRAME_BYTES));
    // `true`: TCP_NODELAY, so small command frames are not held back by Nagle's algorithm.
    let connect = tokio_tungstenite::connect_async_with_config(url, Some(config), true);
    match timeout(CONNECT_TIMEOUT, connect).await {
        Err(_) => Err(format!(
            "no answer within {} s",
            CONNECT_TIMEOUT.as_secs_f64()
        )),
        Ok(Err(e)) => Err(describe(&e)),
        Ok(Ok((ws, _response))) => Ok(ws),
    }
}

async fn send(sink: &mut SplitSink<Ws, Message>, message: Message) -> Result<(), String> {
    match timeout(SEND_TIMEOUT, sink.send(message)).await {
        Err(_) => Err(format!(
            "sending blocked for {} s",
            SEND_TIMEOUT.as_secs_f64()
        )),
        Ok(Err(e)) => Err(describe(&e)),
        Ok(Ok(())) => Ok(()),
    }
}

async fn send_op(sink: &mut SplitSink<Ws, Message>, op: &Value) -> Result<(), String> {
    send(sink, Message::text(op.to_string())).await
}

impl Task {
    fn set_phase(&self, phase: Phase) {
        lock(&self.state).phase = phase;
    }

    async fn run(mut self) {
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
                error,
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

    fn on_text(&self, text: &str, now: f64) {
        let unit = &self.spec.unit;
        match protocol::parse_incoming(text) {
            Ok(Incoming::Publish { topic, msg }) => self.on_publish(&topic, &msg, now),
            Ok(Incoming::Status { level, id, msg }) => {
                if level == "error" || level == "warning" {
                    let id = id.map(|i| format!(" (op {i})")).unwrap_or_default();
                    self.note_bridge(format!("{level}: {msg}{id}"), now);
                } else {
                    debug!(unit = %unit, id = ?id, "rosbridge {level}: {msg}");
                }
            }
            Ok(Incoming::Other { op }) => debug!(unit = %unit, "ignoring a `{op}` op"),
            Err(e) => self.note_bridge(format!("undecodable frame: {e}"), now),
        }
    }

    /// Records a problem the bridge reported or caused; logs it when it differs from the last.
    fn note_bridge(&self, text: String, now: f64) {
        let mut state = lock(&self.state);
        if state.bridge_status.as_ref().is_none_or(|(_, s)| *s != text) {
            warn!(unit = %self.spec.unit, "rosbridge at {}: {text}", self.spec.url);
        }
        state.bridge_status = Some((now, text));
    }

    fn on_publish(&self, topic: &str, msg: &Value, now: f64) {
        let spec = &self.spec;
        let feed = [Feed::EePose, Feed::Odometry, Feed::Pose]
            .into_iter()
            .find(|f| spec.topic(*f) == Some(topic));
        let Some(feed) = feed else {
            debug!(unit = %spec.unit, "ignoring a message on unsubscribed topic {topic}");
            return;
        };
        let mut state = lock(&self.state);
        let stamped = |pose| Stamped { pose, stamp: now };
        let logged = match feed {
            Feed::EePose => state.ee.update(self.parse_ee(msg), now, stamped),
            Feed::Pose => {
                let parsed = protocol::parse_pose_stamped(msg).map_err(|e| e.to_string());
                state.pose.update(parsed, now, |m| stamped(m.pose))
            }
            Feed::Odometry => {
                let parsed = protocol::parse_odometry(msg).map_err(|e| e.to_string());
                state.odom.update(parsed, now, |m| Odometry {
                    velocity: m.velocity,
                    stamp: now,
                })
            }
        };
        if let Some(reason) = logged {
            warn!(unit = %spec.unit, "rejected a {} message on {topic}: {reason}", feed.label());
        }
    }

    /// An EE pose must be in the mount frame (an empty frame_id is taken as the mount frame).
    fn parse_ee(&self, msg: &Value) -> Result<Iso, String> {
        let m = protocol::parse_pose_stamped(msg).map_err(|e| e.to_string())?;
        let frame = m.frame_id.trim_start_matches('/');
        if !frame.is_empty() && frame != self.spec.mount_frame.trim_start_matches('/') {
            return Err(format!(
                "frame_id `{}`, expected `{}`",
                m.frame_id, self.spec.mount_frame
            ));
        }
        Ok(m.pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Spec {
        let config: RosbridgeConfig = toml::from_str(
            r#"
url = "ws://10.0.0.5:9090"
ros_version = 2
cmd_vel_topic = "/cmd_vel"
ee_target_topic = "/ee_target"
ee_pose_topic = "/ee_pose"
odom_topic = "/odom"
throttle_ms = 20
feedback_timeout_s = 0.5
"#,
        )
        .expect("valid section");
        Spec::new(
            "husky",
            RobotParts {
                base: true,
                arm: true,
            },
            &config,
            100.0,
        )
    }

    fn cmd(value: f64, stamp: f64) -> Option<Cmd<f64>> {
        Some(Cmd {
            value,
            stamp,
            closing: false,
        })
    }

    #[test]
    fn fresh_commands_only_and_one_stop_when_stale() {
        let mut o = Outlet::default();
        let stop = Some(0.0);
        // Nothing set yet, or set before this session: nothing is sent.
        assert_eq!(due(None, 10.0, 10.5, 0.25, stop, &mut o), None);
        assert_eq!(due(cmd(1.0, 9.9), 10.0, 10.05, 0.25, stop, &mut o), None);
        // Fresh: sent as it is, every tick.
        assert_eq!(
            due(cmd(1.0, 10.1), 10.0, 10.2, 0.25, stop, &mut o),
            Some(1.0)
        );
        assert_eq!(
            due(cmd(1.0, 10.1), 10.0, 10.3, 0.25, stop, &mut o),
            Some(1.0)
        );
        // Stale: one stop, then silence.
        assert_eq!(
            due(cmd(1.0, 10.1), 10.0, 10.5, 0.25, stop, &mut o),
            Some(0.0)
        );
        assert_eq!(due(cmd(1.0, 10.1), 10.0, 10.6, 0.25, stop, &mut o), None);
        // An arm has no stop: silence.
        let mut a = Outlet::default();
        assert_eq!(due(cmd(1.0, 10.1), 10.0, 10.6, 0.25, None, &mut a), None);
        // Fresh again: sent again.
        assert_eq!(
            due(cmd(2.0, 10.7), 10.0, 10.7, 0.25, stop, &mut o),
            Some(2.0)
        );
        // Closing: one stop, even from before the session, then nothing ever.
        let closing = Some(Cmd {
            value: 3.0,
            stamp: 1.0,
            closing: true,
        });
        let mut c = Outlet::default();
        assert_eq!(due(closing, 10.0, 10.8, 0.25, stop, &mut c), Some(0.0));
        assert_eq!(due(closing, 10.0, 10.9, 0.25, stop, &mut c), None);
        assert_eq!(due(cmd(4.0, 11.0), 10.0, 11.0, 0.25, stop, &mut c), None);
    }

    #[test]
    fn announce_advertises_then_subscribes() {
        let s = spec();
        let ops = s.announce_ops();
        let summary: Vec<(String, String, String)> = ops
            .iter()
            .map(|o| {
                (
                    o["op"].as_str().unwrap_or_default().to_string(),
                    o["topic"].as_str().unwrap_or_default().to_string(),
                    o["type"].as_str().unwrap_or_default().to_string(),
                )
            })
            .collect();
        let expect = [
            ("advertise", "/cmd_vel", "geometry_msgs/msg/Twist"),
            ("advertise", "/ee_target", "geometry_msgs/msg/PoseStamped"),
            ("subscribe", "/ee_pose", "geometry_msgs/msg/PoseStamped"),
            ("subscribe", "/odom", "nav_msgs/msg/Odometry"),
        ];
        assert_eq!(summary.len(), expect.len());
        for (got, want) in summary.iter().zip(expect) {
            assert_eq!((got.0.as_str(), got.1.as_str(), got.2.as_str()), want);
        }
        assert!(
            ops.iter()
                .all(|o| o["id"].as_str().is_some_and(|i| i.contains("husky")))
        );
        assert_eq!(ops[2]["throttle_rate"], 20);
        assert_eq!(ops[2]["queue_length"], 1);
        let target = s.target_op(&Iso::identity()).expect("arm");
        assert_eq!(target["msg"]["header"]["frame_id"], "husky_arm_mount");
        assert!(target["msg"]["header"]["stamp"]["nanosec"].is_u64());
    }

    #[test]
    fn link_details() {
        let s = spec();
        let mut st = State::default();
        let ee = Some(Feed::EePose);
        assert_eq!(
            st.link(&s, ee, 0.0).detail,
            "connecting to ws://10.0.0.5:9090"
        );
        st.phase = Phase::Retrying {
            at: 3.0,
            error: "connection refused".into(),
        };
        let l = st.link(&s, ee, 1.0);
        assert!(!l.up);
        assert_eq!(l.detail, "reconnecting in 2.0 s: connection refused");
        st.phase = Phase::Connected { since: 10.0 };
        // Connected, no feedback yet: down, waiting; the connection alone is up.
        let l = st.link(&s, ee, 10.2);
        assert!(
            !l.up && l.detail.contains("waiting for EE pose on /ee_pose"),
            "{l:?}"
        );
        assert!(st.link(&s, None, 10.2).up);
        let l = st.link(&s, ee, 10.8);
        assert_eq!(l.detail, "no EE pose on /ee_pose for 0.8 s");
        // Feedback from before the session does not count.
        st.ee.accept(
            Stamped {
                pose: Iso::identity(),
                stamp: 9.0,
            },
            9.0,
        );
        assert!(!st.link(&s, ee, 10.1).up);
        st.ee.accept(
            Stamped {
                pose: Iso::identity(),
                stamp: 10.9,
            },
            10.9,
        );
        let l = st.link(&s, ee, 11.0);
        assert_eq!(
            (l.up, l.detail.as_str()),
            (true, "connected to ws://10.0.0.5:9090")
        );
        assert_eq!(l.kind, "rosbridge");
        let l = st.link(&s, ee, 11.7);
        assert_eq!(
            (l.up, l.detail.as_str()),
            (false, "no EE pose on /ee_pose for 0.8 s")
        );
        assert!(st.ee.reject("zero quaternion".into(), 11.2));
        assert!(
            !st.ee.reject("zero quaternion".into(), 11.3),
            "same reason logs once"
        );
        let l = st.link(&s, ee, 11.7);
        assert!(
            l.detail
                .ends_with("(last message rejected: zero quaternion)"),
            "{l:?}"
        );
        st.bridge_status = Some((11.5, "error: unknown topic".into()));
        let l = st.link(&s, ee, 11.7);
        assert!(
            l.detail.ends_with("(bridge: error: unknown topic)"),
            "{l:?}"
        );
        // A base with odometry depends on it.
        assert!(!st.link(&s, Some(Feed::Odometry), 11.0).up);
        st.phase = Phase::Closed;
        assert_eq!(st.link(&s, None, 12.0).detail, "closed");
    }

    #[test]
    fn stale_limit_follows_publish_rate() {
        let config: RosbridgeConfig =
            toml::from_str("url = \"ws://h:1\"\nros_version = 1\ncmd_vel_topic = \"/c\"")
                .expect("valid");
        let parts = RobotParts {
            base: true,
            arm: false,
        };
        assert_eq!(Spec::new("u", parts, &config, 250.0).stale_s, STALE_MIN_S);
        assert!((Spec::new("u", parts, &config, 2.0).stale_s - 1.5).abs() < 1e-12);
    }
}
