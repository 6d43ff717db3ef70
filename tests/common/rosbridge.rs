//! A rosbridge v2 test peer that behaves like the real server: a WebSocket server on 127.0.0.1
//! that takes advertise/subscribe/publish ops, publishes feedback on subscribed topics, sends no
//! status frames (like the ROS 1 bridge), silently drops what a bridge of its ROS version would
//! drop (unknown type names, publish before advertise), and records everything it received. It
//! can be killed and restarted on the same port.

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
                "geometry_msgs/PoseStamped",
                "nav_msgs/Odometry",
            ],
            Flavour::Ros2 => &[
                "geometry_msgs/msg/Twist",
                "geometry_msgs/msg/PoseStamped",
                "nav_msgs/msg/Odometry",
            ],
        };
        known.contains(&ty)
    }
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
}

pub struct Peer {
    pub addr: SocketAddr,
    pub flavour: Flavour,
    state: Arc<Mutex<PeerState>>,
    publishing: Arc<AtomicBool>,
    tasks: Arc<Mutex<Vec<JoinHandle<()>>>>,
}

impl Peer {
    pub fn start(rt: &Runtime, flavour: Flavour) -> Peer {
        let peer = Peer {
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
            flavour,
            state: Arc::default(),
            publishing: Arc::new(AtomicBool::new(true)),
            tasks: Arc::default(),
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
        let (flavour, state, publishing, tasks) = (
            self.flavour,
            Arc::clone(&self.state),
            Arc::clone(&self.publishing),
            Arc::clone(&self.tasks),
        );
        let accept = rt.spawn(async move {
            while let Ok((tcp, _)) = listener.accept().await {
                let session = {
                    let mut s = state.lock().expect("peer state");
                    s.sessions += 1;
                    s.sessions
                };
                let conn = tokio::spawn(serve(
                    tcp,
                    session,
                    flavour,
                    Arc::clone(&state),
                    Arc::clone(&publishing),
                ));
                tasks.lock().expect("tasks").push(conn);
            }
        });
        self.tasks.lock().expect("tasks").push(accept);
        self
    }

    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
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

    /// Messages published by the client on `topic` in `session` (delivered or not).
    pub fn published(&self, session: usize, topic: &str) -> Vec<Rec> {
        self.log()
            .into_iter()
            .filter(|r| r.session == session && r.op["op"] == "publish" && r.op["topic"] == topic)
            .collect()
    }
}

async fn serve(
    tcp: tokio::net::TcpStream,
    session: usize,
    flavour: Flavour,
    state: Arc<Mutex<PeerState>>,
    publishing: Arc<AtomicBool>,
) {
    let Ok(ws) = tokio_tungstenite::accept_async(tcp).await else {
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
                let op: Value = serde_json::from_str(text.as_str()).unwrap_or(Value::Null);
                let topic = op["topic"].as_str().unwrap_or_default().to_string();
                let ty = op["type"].as_str().unwrap_or_default();
                let delivered = match op["op"].as_str() {
                    Some("advertise") if flavour.knows(ty) => {
                        advertised.insert(topic.clone());
                        true
                    }
                    Some("subscribe") if flavour.knows(ty) => {
                        subscribed.insert(topic.clone());
                        true
                    }
                    Some("unadvertise") => advertised.remove(&topic),
                    Some("unsubscribe") => subscribed.remove(&topic),
                    Some("publish") => advertised.contains(&topic) && op["msg"].is_object(),
                    _ => false,
                };
                let mut s = state.lock().expect("peer state");
                if delivered
                    && op["op"] == "publish"
                    && let Some(to) = s.echo.get(&topic).cloned()
                {
                    s.feedback.insert(to, op["msg"].to_string());
                }
                s.log.push(Rec { session, op, at: Instant::now(), delivered });
            }
            _ = tick.tick() => {
                if !publishing.load(Ordering::SeqCst) {
                    continue;
                }
                let frames: Vec<String> = {
                    let s = state.lock().expect("peer state");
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
