//! A rosbridge v2 test peer that behaves like the real server: a WebSocket server on 127.0.0.1
//! (or behind TLS) that takes advertise/subscribe/publish ops, publishes feedback on subscribed
//! topics, sends no status frames (like the ROS 1 bridge), silently drops what a bridge of its
//! ROS version would drop (unknown type names, publish before advertise, an advertisement or a
//! subscription of a type other than the one the ROS graph has for the topic), answers rosapi's
//! `/rosapi/topic_type` from its graph, and records everything it received. It can be killed
//! and restarted on the same port, refuse a topic's next subscriptions, and stand in for a
//! base's driver (integrate the velocity commands it gets into odometry).

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::{HashMap, HashSet};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::Message;

pub const TICK: Duration = Duration::from_millis(10);

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Flavour {
    Ros1,
    Ros2,
}

impl Flavour {
    pub fn version(self) -> u8 {
        match self {
            Flavour::Ros1 => 1,
            Flavour::Ros2 => 2,
        }
    }

    /// The type names this bridge resolves; anything else is dropped silently.
    pub fn knows(self, ty: &str) -> bool {
        let known: &[&str] = match self {
            Flavour::Ros1 => &[
                "geometry_msgs/Twist",
                "geometry_msgs/TwistStamped",
                "geometry_msgs/PoseStamped",
                "nav_msgs/Odometry",
                "std_msgs/Float64",
                "std_msgs/Bool",
                "control_msgs/GripperCommand",
            ],
            Flavour::Ros2 => &[
                "geometry_msgs/msg/Twist",
                "geometry_msgs/msg/TwistStamped",
                "geometry_msgs/msg/PoseStamped",
                "nav_msgs/msg/Odometry",
                "std_msgs/msg/Float64",
                "std_msgs/msg/Bool",
                "control_msgs/msg/GripperCommand",
            ],
        };
        known.contains(&ty)
    }

    fn odometry_type(self) -> &'static str {
        match self {
            Flavour::Ros1 => "nav_msgs/Odometry",
            Flavour::Ros2 => "nav_msgs/msg/Odometry",
        }
    }
}

/// A simulated base behind the peer: the velocity commands on `cmd` move it, and its
/// odometry (from the origin of its odometry frame) is published on `odom`.
#[derive(Clone, Debug)]
struct OdomBase {
    cmd: String,
    odom: String,
    /// x, y, yaw in the odometry frame.
    pose: [f64; 3],
    /// The latest command (forward, lateral, yaw rate) and when it came.
    command: ([f64; 3], Option<Instant>),
    integrated: Option<Instant>,
}

/// One op the peer received.
#[derive(Clone, Debug)]
pub struct Rec {
    pub session: usize,
    pub op: Value,
    /// When the peer read it.
    pub at: Instant,
    /// A real bridge of this flavour would have acted on it.
    pub delivered: bool,
}

#[derive(Default)]
pub struct PeerState {
    log: Vec<Rec>,
    sessions: usize,
    /// Raw JSON text of the message published to subscribers of each topic.
    feedback: HashMap<String, String>,
    /// Client topic -> topic on which what the client publishes is echoed (an ideal arm).
    echo: HashMap<String, String>,
    /// The type the ROS graph has for each topic (drivers' publishers and subscribers, and
    /// what the client announced).
    graph: HashMap<String, String>,
    /// Topic -> how many more of its subscriptions are dropped.
    refuse: HashMap<String, usize>,
    /// rosapi answers type queries.
    rosapi: bool,
    /// Simulated bases.
    bases: Vec<OdomBase>,
}

pub struct Peer {
    pub addr: SocketAddr,
    pub flavour: Flavour,
    state: Arc<Mutex<PeerState>>,
    publishing: Arc<AtomicBool>,
    tasks: Arc<Mutex<Vec<JoinHandle<()>>>>,
    tls: Option<tokio_rustls::TlsAcceptor>,
}

impl Peer {
    pub fn start(rt: &Runtime, flavour: Flavour) -> Peer {
        Peer::start_with(rt, flavour, None)
    }

    /// A peer behind TLS with `acceptor` (a `wss://` bridge).
    pub fn start_with(
        rt: &Runtime,
        flavour: Flavour,
        tls: Option<tokio_rustls::TlsAcceptor>,
    ) -> Peer {
        let state = PeerState {
            rosapi: true,
            ..PeerState::default()
        };
        let peer = Peer {
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
            flavour,
            state: Arc::new(Mutex::new(state)),
            publishing: Arc::new(AtomicBool::new(true)),
            tasks: Arc::default(),
            tls,
        };
        peer.listen(rt)
    }

    pub fn listen(mut self, rt: &Runtime) -> Peer {
        let listener = rt
            .block_on(async {
                let socket = tokio::net::TcpSocket::new_v4()?;
                socket.set_reuseaddr(true)?;
                socket.bind(self.addr)?;
                socket.listen(16)
            })
            .expect("peer listens");
        self.addr = listener.local_addr().expect("address");
        let (flavour, state, publishing, tasks, tls) = (
            self.flavour,
            Arc::clone(&self.state),
            Arc::clone(&self.publishing),
            Arc::clone(&self.tasks),
            self.tls.clone(),
        );
        let accept = rt.spawn(async move {
            while let Ok((tcp, _)) = listener.accept().await {
                let session = {
                    let mut s = state.lock().expect("peer state");
                    s.sessions += 1;
                    s.sessions
                };
                let (state, publishing, tls) =
                    (Arc::clone(&state), Arc::clone(&publishing), tls.clone());
                let conn = tokio::spawn(async move {
                    match tls {
                        None => serve(tcp, session, flavour, state, publishing).await,
                        Some(tls) => {
                            if let Ok(stream) = tls.accept(tcp).await {
                                serve(stream, session, flavour, state, publishing).await;
                            }
                        }
                    }
                });
                tasks.lock().expect("tasks").push(conn);
            }
        });
        self.tasks.lock().expect("tasks").push(accept);
        self
    }

    pub fn url(&self) -> String {
        match self.tls {
            None => format!("ws://{}", self.addr),
            Some(_) => format!("wss://localhost:{}", self.addr.port()),
        }
    }

    /// The ROS graph has `topic` as `ty` (a driver publishes or subscribes it so).
    pub fn set_graph_type(&self, topic: &str, ty: &str) {
        let mut s = self.state.lock().expect("peer state");
        s.graph.insert(topic.to_string(), ty.to_string());
    }

    /// Drops the next `n` subscriptions to `topic` silently (as a bridge that failed them).
    pub fn refuse_subscriptions(&self, topic: &str, n: usize) {
        let mut s = self.state.lock().expect("peer state");
        s.refuse.insert(topic.to_string(), n);
    }

    /// Whether rosapi answers type queries (a bridge launched without rosapi does not).
    pub fn set_rosapi(&self, on: bool) {
        self.state.lock().expect("peer state").rosapi = on;
    }

    /// A base driver behind the bridge: commands on `cmd` (Twist or TwistStamped, held for
    /// 0.5 s) move it; its odometry goes out on `odom`, from the origin of its odometry frame.
    pub fn simulate_base(&self, cmd: &str, odom: &str) {
        let mut s = self.state.lock().expect("peer state");
        s.bases.push(OdomBase {
            cmd: cmd.to_string(),
            odom: odom.to_string(),
            pose: [0.0; 3],
            command: ([0.0; 3], None),
            integrated: None,
        });
    }

    /// The simulated bases' poses in their odometry frames (x, y, yaw).
    pub fn base_poses(&self) -> Vec<[f64; 3]> {
        let s = self.state.lock().expect("peer state");
        s.bases.iter().map(|b| b.pose).collect()
    }

    /// Drops the listener and every connection, as when the bridge process dies.
    pub fn kill(&self) {
        for t in self.tasks.lock().expect("tasks").drain(..) {
            t.abort();
        }
    }

    /// Starts again on the same port.
    pub fn restart(self, rt: &Runtime) -> Peer {
        self.listen(rt)
    }

    pub fn set_feedback(&self, topic: &str, msg: impl Into<String>) {
        let mut s = self.state.lock().expect("peer state");
        s.feedback.insert(topic.to_string(), msg.into());
    }

    pub fn echo(&self, from: &str, to: &str) {
        let mut s = self.state.lock().expect("peer state");
        s.echo.insert(from.to_string(), to.to_string());
    }

    pub fn set_publishing(&self, on: bool) {
        self.publishing.store(on, Ordering::SeqCst);
    }

    pub fn log(&self) -> Vec<Rec> {
        self.state.lock().expect("peer state").log.clone()
    }

    pub fn sessions(&self) -> usize {
        self.state.lock().expect("peer state").sessions
    }

    /// When the first message the client published on `topic` at or after `since` for which
    /// `pred` holds arrived (without copying the log: cheap enough to poll).
    pub fn first_published(
        &self,
        topic: &str,
        since: Instant,
        pred: impl Fn(&Value) -> bool,
    ) -> Option<Instant> {
        let s = self.state.lock().expect("peer state");
        s.log
            .iter()
            .rev()
            .take_while(|r| r.at >= since)
            .filter(|r| r.op["op"] == "publish" && r.op["topic"] == topic && pred(&r.op["msg"]))
            .last()
            .map(|r| r.at)
    }

    /// Messages published by the client on `topic` in `session` (delivered or not).
    pub fn published(&self, session: usize, topic: &str) -> Vec<Rec> {
        self.log()
            .into_iter()
            .filter(|r| r.session == session && r.op["op"] == "publish" && r.op["topic"] == topic)
            .collect()
    }
}

/// A base's odometry message.
fn odometry_json(flavour: Flavour, pose: [f64; 3], v: [f64; 3]) -> String {
    let stamp = match flavour {
        Flavour::Ros1 => json!({"secs": 1, "nsecs": 0}),
        Flavour::Ros2 => json!({"sec": 1, "nanosec": 0}),
    };
    let (s, c) = (pose[2] / 2.0).sin_cos();
    json!({
        "header": {"stamp": stamp, "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": pose[0], "y": pose[1], "z": 0.0},
                          "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c}},
                 "covariance": vec![0.0; 36]},
        "twist": {"twist": {"linear": {"x": v[0], "y": v[1], "z": 0.0},
                            "angular": {"x": 0.0, "y": 0.0, "z": v[2]}},
                  "covariance": vec![0.0; 36]},
    })
    .to_string()
}

/// Moves every simulated base to now and writes its odometry into the feedback.
fn integrate(flavour: Flavour, s: &mut PeerState) {
    let now = Instant::now();
    let mut out = Vec::new();
    for b in &mut s.bases {
        let fresh = b
            .command
            .1
            .is_some_and(|at| now - at < Duration::from_millis(500));
        let v = if fresh { b.command.0 } else { [0.0; 3] };
        if let Some(last) = b.integrated {
            let dt = (now - last).as_secs_f64();
            let (sin, cos) = b.pose[2].sin_cos();
            b.pose[0] += (v[0] * cos - v[1] * sin) * dt;
            b.pose[1] += (v[0] * sin + v[1] * cos) * dt;
            b.pose[2] += v[2] * dt;
        }
        b.integrated = Some(now);
        out.push((b.odom.clone(), odometry_json(flavour, b.pose, v)));
    }
    s.feedback.extend(out);
}

async fn serve<S>(
    stream: S,
    session: usize,
    flavour: Flavour,
    state: Arc<Mutex<PeerState>>,
    publishing: Arc<AtomicBool>,
) where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    let Ok(ws) = tokio_tungstenite::accept_async(stream).await else {
        return;
    };
    let (mut tx, mut rx) = ws.split();
    let mut advertised: HashSet<String> = HashSet::new();
    let mut subscribed: HashSet<String> = HashSet::new();
    let mut tick = tokio::time::interval(TICK);
    loop {
        tokio::select! {
            frame = rx.next() => {
                let text = match frame {
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(_)) => continue,
                    _ => return,
                };
                let at = Instant::now();
                let op: Value = serde_json::from_str(text.as_str()).unwrap_or(Value::Null);
                let topic = op["topic"].as_str().unwrap_or_default().to_string();
                let ty = op["type"].as_str().unwrap_or_default();
                let reply = {
                let mut reply = None;
                let mut s = state.lock().expect("peer state");
                // The graph takes a type it has no other for, and refuses one that differs.
                let fits = |s: &mut PeerState| match s.graph.get(&topic) {
                    Some(have) => have == ty,
                    None => {
                        s.graph.insert(topic.clone(), ty.to_string());
                        true
                    }
                };
                let delivered = match op["op"].as_str() {
                    Some("advertise") if flavour.knows(ty) && fits(&mut s) => {
                        advertised.insert(topic.clone());
                        true
                    }
                    Some("subscribe") if flavour.knows(ty) => {
                        let refused = s.refuse.get_mut(&topic).filter(|n| **n > 0);
                        if let Some(n) = refused {
                            *n -= 1;
                            false
                        } else if fits(&mut s) {
                            subscribed.insert(topic.clone());
                            true
                        } else {
                            false
                        }
                    }
                    Some("unadvertise") => advertised.remove(&topic),
                    Some("unsubscribe") => subscribed.remove(&topic),
                    Some("publish") => advertised.contains(&topic) && op["msg"].is_object(),
                    Some("call_service")
                        if op["service"] == "/rosapi/topic_type" && s.rosapi =>
                    {
                        let asked = op["args"]["topic"].as_str().unwrap_or_default();
                        let have = s.graph.get(asked).cloned().unwrap_or_default();
                        reply = Some(json!({"op": "service_response", "id": op["id"],
                            "service": "/rosapi/topic_type", "values": {"type": have},
                            "result": true}).to_string());
                        true
                    }
                    _ => false,
                };
                if delivered && op["op"] == "publish" {
                    if let Some(to) = s.echo.get(&topic).cloned() {
                        s.feedback.insert(to, op["msg"].to_string());
                    }
                    let msg = &op["msg"];
                    let twist = if msg["twist"].is_object() { &msg["twist"] } else { msg };
                    let num = |v: &Value| v.as_f64().unwrap_or(0.0);
                    let v = [
                        num(&twist["linear"]["x"]),
                        num(&twist["linear"]["y"]),
                        num(&twist["angular"]["z"]),
                    ];
                    for b in s.bases.iter_mut().filter(|b| b.cmd == topic) {
                        b.command = (v, Some(Instant::now()));
                    }
                }
                s.log.push(Rec { session, op, at, delivered });
                reply
                };
                if let Some(r) = reply
                    && tx.send(Message::text(r)).await.is_err()
                {
                    return;
                }
            }
            _ = tick.tick() => {
                if !publishing.load(Ordering::SeqCst) {
                    continue;
                }
                let frames: Vec<String> = {
                    let mut s = state.lock().expect("peer state");
                    integrate(flavour, &mut s);
                    for b in s.bases.clone() {
                        s.graph.entry(b.odom).or_insert_with(|| flavour.odometry_type().into());
                    }
                    subscribed
                        .iter()
                        .filter_map(|t| {
                            let msg = s.feedback.get(t)?;
                            Some(format!(r#"{{"op":"publish","topic":{},"msg":{msg}}}"#, json!(t)))
                        })
                        .collect()
                };
                for f in frames {
                    if tx.send(Message::text(f)).await.is_err() {
                        return;
                    }
                }
            }
        }
    }
}

/// A fixed arm unit `id` at y = `y` driven through `peer` (ROS 2): EE targets on
/// `/<id>/ee_target`, EE poses from `/<id>/ee_pose`; `arm_extra` is appended to its
/// `[unit.arm]` section (e.g. a `[unit.arm.gripper]` table).
#[allow(dead_code)]
pub fn arm_unit(id: &str, y: f64, peer: &Peer, arm_extra: &str) -> String {
    format!(
        r#"
[[unit]]
id = "{id}"
[unit.arm]
world_from_mount = {{ p = [0, {y}, 0] }}
reach = {{ max_radius = 0.9 }}
{arm_extra}
[unit.rosbridge]
url = "{}"
ros_version = 2
ee_target_topic = "/{id}/ee_target"
ee_pose_topic = "/{id}/ee_pose"
feedback_timeout_s = 0.5
"#,
        peer.url()
    )
}

/// A `geometry_msgs/PoseStamped` as `flavour`'s bridge sends it (its stamp fields), in `frame`.
#[allow(dead_code)]
pub fn pose_json(flavour: Flavour, frame: &str, p: [f64; 3], q: [f64; 4]) -> String {
    let stamp = match flavour {
        Flavour::Ros1 => json!({"secs": 1, "nsecs": 0}),
        Flavour::Ros2 => json!({"sec": 1, "nanosec": 0}),
    };
    json!({
        "header": {"stamp": stamp, "frame_id": frame},
        "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                 "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
    })
    .to_string()
}

/// Makes `peer` an ideal arm for unit `id` on its default topics (`/<id>/ee_target`,
/// `/<id>/ee_pose`) and mount frame (`<id>_arm_mount`): see [`ideal_arm_on`].
#[allow(dead_code)]
pub fn ideal_arm(peer: &Peer, id: &str, p: [f64; 3]) {
    ideal_arm_on(
        peer,
        &format!("/{id}/ee_target"),
        &format!("/{id}/ee_pose"),
        &format!("{id}_arm_mount"),
        p,
    );
}

/// Makes `peer` an ideal arm: its EE on `pose_topic` starts at `p` in `frame` and then reports
/// the last target it received on `target_topic`.
#[allow(dead_code)]
pub fn ideal_arm_on(peer: &Peer, target_topic: &str, pose_topic: &str, frame: &str, p: [f64; 3]) {
    let identity = [0.0, 0.0, 0.0, 1.0];
    peer.set_feedback(pose_topic, pose_json(peer.flavour, frame, p, identity));
    peer.echo(target_topic, pose_topic);
}

/// A holonomic mobile manipulator `id` on its own ROS 1 bridge `peer`, localised by its
/// odometry (`/<id>/odom`) from the start pose (0, `start_y`, 0).
#[allow(dead_code)]
pub fn odometry_unit(id: &str, start_y: f64, peer: &Peer) -> String {
    format!(
        r#"
[[unit]]
id = "{id}"
[unit.base]
kind = "holonomic"
[unit.arm]
base_from_mount = {{ p = [0.2, 0, 0.3] }}
reach = {{ max_radius = 0.9 }}
[unit.rosbridge]
url = "{}"
ros_version = 1
cmd_vel_topic = "/{id}/cmd_vel"
ee_target_topic = "/{id}/ee_target"
ee_pose_topic = "/{id}/ee_pose"
odom_topic = "/{id}/odom"
localise_from = "odometry"
odom_start = {{ p = [0, {start_y}, 0] }}
"#,
        peer.url()
    )
}

/// A self-signed certificate for `localhost` and its PEM.
#[allow(dead_code)]
pub fn localhost_certificate() -> (tokio_rustls::TlsAcceptor, String) {
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".into()]).expect("certificate");
    let pem = cert.cert.pem();
    let key = rustls::pki_types::PrivateKeyDer::Pkcs8(cert.signing_key.serialize_der().into());
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("protocols")
        .with_no_client_auth()
        .with_single_cert(vec![cert.cert.der().clone()], key)
        .expect("server config");
    (tokio_rustls::TlsAcceptor::from(Arc::new(config)), pem)
}
