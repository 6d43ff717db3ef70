//! [`NatNetPoses`]: OptiTrack Motive as a [`PoseSource`] of base localisation.
//!
//! Construction (by the runtime, once, inside or outside the runtime's threads):
//!
//! ```ignore
//! let plan = coop_teleop::config::load(path)?;
//! let LocalisationPlan::NatNet(natnet) = &plan.backends.localisation else { return };
//! let clock = Clock::start();
//! let poses = NatNetPoses::start(runtime.handle(), natnet, clock)?;
//! // hand `poses` (a `Box<dyn PoseSource>`) to the control loop
//! ```
//!
//! `start` opens the sockets at once (so a bad address or a busy port is an error here), then
//! spawns the client task on `handle`. The task decodes every frame, maps bodies to bases
//! ([`Tracker`]) and stores the latest pose of each base in shared state; `poses()` only copies
//! that state under a `std::sync::Mutex` held for the copy, so the control thread never waits on
//! the network. Each pose is stamped in controller time ([`Clock`]) as the receive time minus
//! the frame's reported latency (camera mid-exposure to transmit) when known. Dropping the
//! `NatNetPoses` stops the task (a unicast subscription gets a DISCONNECT).

use super::NatNetSettings;
use super::client::{NatNetClient, NatNetError, Received};
use super::tracker::{BodySelector, Tracker};
use super::wire::Version;
use crate::backend::{Clock, Detail, Link, PoseSource};
use crate::config::NatNetPlan;
use crate::control::Stamped;
use std::sync::{Arc, Mutex, PoisonError};
use tokio::sync::oneshot;

/// The link is down when the last frame is older than this, seconds.
pub(crate) const LINK_TIMEOUT_S: f64 = 0.5;

/// Base localisation from Motive over NatNet.
pub struct NatNetPoses {
    shared: Arc<Mutex<Shared>>,
    /// Dropping it ends the client task.
    _stop: oneshot::Sender<()>,
}

/// What the client task publishes.
#[derive(Clone, Debug, Default)]
struct Shared {
    poses: Vec<Option<Stamped>>,
    /// The link's detail before the first frame: "no frames yet (where; no SERVERINFO)…".
    waiting: Arc<str>,
    /// What the sender is, and "NatNet 3.1 from Motive 2.1.0.0, frame " said of it (rebuilt
    /// only when it changes, not per frame).
    sender: Option<(Sender, Arc<str>)>,
    /// Controller time of the last frame, and its number.
    last_frame: Option<(f64, i32)>,
    /// Bases whose body was not in the last frame (or not valid), by index, whether the
    /// model definitions (names) are known, and "; not tracked: …" said of them (empty when
    /// every body is tracked).
    missing: (Vec<usize>, bool, Arc<str>),
}

/// What identifies the sender in the link's detail.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sender {
    version: Version,
    inferred: bool,
    server_known: bool,
}

impl NatNetPoses {
    /// Starts localisation of the bases the plan lists (`bodies[j]` tracks base `j`) with the
    /// plan's client settings. See [`NatNetPoses::start_with`].
    pub fn start(
        handle: &tokio::runtime::Handle,
        plan: &NatNetPlan,
        clock: Clock,
    ) -> Result<Self, NatNetError> {
        NatNetPoses::start_with(handle, &plan.settings, plan.bodies.clone(), clock)
    }

    /// Starts localisation of one base per selector (index = base index): opens the sockets
    /// now and spawns the client task on `handle`.
    pub fn start_with(
        handle: &tokio::runtime::Handle,
        natnet: &NatNetSettings,
        bodies: Vec<BodySelector>,
        clock: Clock,
    ) -> Result<Self, NatNetError> {
        let client = {
            let _guard = handle.enter();
            NatNetClient::bind(natnet)?
        };
        let listening = match client.frame_addr() {
            Some(addr) if natnet.transport == super::Transport::Multicast => format!(
                "multicast {} on {addr} via {}",
                natnet.multicast_group, natnet.local
            ),
            Some(addr) => format!("unicast on {addr} from {}", client.server()),
            None => "no socket".into(),
        };
        let join = client
            .join_error()
            .map(|e| format!("; {e}"))
            .unwrap_or_default();
        let shared = Arc::new(Mutex::new(Shared {
            poses: vec![None; bodies.len()],
            waiting: Arc::from(format!("no frames yet ({listening}; no SERVERINFO){join}")),
            ..Shared::default()
        }));
        let (stop, stopped) = oneshot::channel();
        let tracker = Tracker::new(bodies, natnet.up_axis);
        handle.spawn(run(client, tracker, clock, Arc::clone(&shared), stopped));
        Ok(NatNetPoses {
            shared,
            _stop: stop,
        })
    }

    fn shared(&self) -> std::sync::MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

async fn run(
    mut client: NatNetClient,
    tracker: Tracker,
    clock: Clock,
    shared: Arc<Mutex<Shared>>,
    mut stopped: oneshot::Receiver<()>,
) {
    let mut poses = Vec::new();
    loop {
        let received = tokio::select! {
            _ = &mut stopped => break,
            r = client.next_frame() => r,
        };
        publish(&client, &tracker, &clock, &received, &mut poses, &shared);
    }
    client.disconnect().await;
}

fn publish(
    client: &NatNetClient,
    tracker: &Tracker,
    clock: &Clock,
    received: &Received,
    poses: &mut Vec<Option<Stamped>>,
    shared: &Mutex<Shared>,
) {
    let received_at = clock.at(received.received);
    let stamp = capture_stamp(clock, received.received, received.latency_s);
    poses.resize(tracker.selectors().len(), None);
    tracker.update(&received.frame, client.names(), stamp, poses);
    let missing: Vec<usize> = (0..poses.len()).filter(|&i| poses[i].is_none()).collect();
    let sender = Sender {
        version: received.version,
        inferred: received.inferred,
        server_known: client.server_info().is_some(),
    };
    let mut s = shared.lock().unwrap_or_else(PoisonError::into_inner);
    s.poses.clone_from(poses);
    if s.sender.as_ref().is_none_or(|(known, _)| *known != sender) {
        s.sender = Some((sender, sender_text(client, sender)));
    }
    s.last_frame = Some((received_at, received.frame.frame_number));
    let names_known = client.has_model_defs();
    if s.missing.0 != missing || s.missing.1 != names_known {
        let text = missing_text(tracker, &missing, names_known);
        s.missing = (missing, names_known, text);
    }
}

/// "NatNet 3.1 from Motive 2.1.0.0, frame ".
fn sender_text(client: &NatNetClient, sender: Sender) -> Arc<str> {
    let version = if sender.inferred {
        format!("NatNet {} (layout inferred)", sender.version)
    } else {
        format!("NatNet {}", sender.version)
    };
    let server = client.server_info().map_or_else(
        || "no SERVERINFO".to_string(),
        |s| {
            format!(
                "{} {}",
                s.app_name,
                super::wire::version_string(s.app_version)
            )
        },
    );
    Arc::from(format!("{version} from {server}, frame "))
}

/// "; not tracked: rigid body id 2 (no model definitions yet: names unknown)", or "".
fn missing_text(tracker: &Tracker, missing: &[usize], names_known: bool) -> Arc<str> {
    if missing.is_empty() {
        return Arc::from("");
    }
    let selectors = tracker.selectors();
    let names: Vec<String> = missing
        .iter()
        .filter_map(|&i| selectors.get(i).map(ToString::to_string))
        .collect();
    let unknown = if names_known {
        ""
    } else {
        " (no model definitions yet: names unknown)"
    };
    Arc::from(format!("; not tracked: {}{unknown}", names.join(", ")))
}

/// Controller time of a frame's capture: its receive time minus its reported latency (camera
/// mid-exposure to transmit; the network's share is not known and not subtracted).
pub(crate) fn capture_stamp(
    clock: &Clock,
    received: std::time::Instant,
    latency_s: Option<f64>,
) -> f64 {
    clock.at(received) - latency_s.unwrap_or(0.0)
}

impl PoseSource for NatNetPoses {
    fn poses(&mut self, _now: f64, out: &mut [Option<Stamped>]) {
        let s = self.shared();
        for (i, slot) in out.iter_mut().enumerate() {
            *slot = s.poses.get(i).copied().flatten();
        }
    }

    /// Runs on the control loop every tick: the detail is assembled from the texts the client
    /// task prepared and two numbers, never formatted here.
    fn link(&self, now: f64) -> Link {
        let s = self.shared();
        let (Some((at, number)), Some((_, sender))) = (s.last_frame, &s.sender) else {
            return Link::down("natnet", &s.waiting);
        };
        let age = now - at;
        let detail = Detail::new()
            .shared(sender)
            .number(f64::from(number), 0)
            .text(" ")
            .number(age * 1000.0, 0)
            .text(" ms ago")
            .shared(&s.missing.2);
        if age <= LINK_TIMEOUT_S {
            Link::up("natnet", detail)
        } else {
            Link::down(
                "natnet",
                Detail::new().text("frames stopped: ").append(&detail),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::natnet::UpAxis;
    use crate::natnet::wire::{self, Message};
    use std::net::UdpSocket;
    use std::path::PathBuf;
    use std::time::{Duration, Instant};

    fn fixture(name: &str) -> Vec<u8> {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/natnet/python_natnet/natnet3")
            .join(name);
        std::fs::read(&path).unwrap_or_else(|e| panic!("fixture {} missing: {e}", path.display()))
    }

    #[test]
    fn stamps_are_receive_time_minus_latency() {
        let clock = Clock::start();
        let received = Instant::now() + Duration::from_millis(250);
        let at = clock.at(received);
        assert!(
            (capture_stamp(&clock, received, Some(0.005_495)) - (at - 0.005_495)).abs() < 1e-12
        );
        assert_eq!(capture_stamp(&clock, received, None), at);
    }

    /// A fake Motive on loopback: answers CONNECT with the real SERVERINFO and REQUEST_MODELDEF
    /// with the real model definitions, then streams the real frame to the client (unicast).
    #[test]
    fn streams_a_real_frame_into_poses() {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .expect("runtime");
        let motive = UdpSocket::bind("127.0.0.1:0").expect("bind");
        motive
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        let config = NatNetSettings {
            up_axis: UpAxis::Y,
            keepalive: Duration::from_millis(200),
            ..NatNetSettings::loopback_unicast(motive.local_addr().expect("addr").port())
        };
        let clock = Clock::start();
        let mut poses = NatNetPoses::start_with(
            rt.handle(),
            &config,
            vec![BodySelector::Name("RaceQuad".into()), BodySelector::Id(99)],
            clock,
        )
        .expect("start");
        assert!(!poses.link(clock.now()).up);
        let mut out = [None, None];
        poses.poses(clock.now(), &mut out);
        assert_eq!(out, [None, None]);

        // CONNECT, REQUEST_MODELDEF, KEEPALIVEs: answer until a keep-alive proves unicast mode.
        let mut buf = [0u8; 2048];
        let mut client = None;
        let mut seen_keepalive = false;
        let deadline = Instant::now() + Duration::from_secs(5);
        while !seen_keepalive && Instant::now() < deadline {
            let (n, from) = motive
                .recv_from(&mut buf)
                .expect("a request from the client");
            client = Some(from);
            match wire::parse_message(&buf[..n], None).expect("decodes") {
                Message::Connect(_) => {
                    motive
                        .send_to(&fixture("serverinfo_packet_v3.bin"), from)
                        .expect("send");
                }
                Message::RequestModelDef => {
                    motive
                        .send_to(&fixture("modeldef_packet_v3.bin"), from)
                        .expect("send");
                }
                Message::KeepAlive => seen_keepalive = true,
                other => panic!("unexpected {other:?}"),
            }
        }
        assert!(seen_keepalive, "unicast clients send KEEPALIVE");
        let client = client.expect("client address");
        let frame = fixture("mocapframe_packet_v3.bin");
        let mut got = None;
        for _ in 0..100 {
            motive.send_to(&frame, client).expect("send frame");
            std::thread::sleep(Duration::from_millis(20));
            poses.poses(clock.now(), &mut out);
            if out[0].is_some() {
                got = out[0];
                break;
            }
        }
        let got = got.expect("RaceQuad localised");
        assert_eq!(out[1], None, "id 99 is not in the frame");
        // PROVENANCE.md: body 2 at Motive (0.17445, 1.44713, -0.73430), y-up -> (x, -z, y).
        let p = got.pose.translation.vector;
        assert!((p.x - 0.17445).abs() < 1e-5, "{p}");
        assert!((p.y - 0.73430).abs() < 1e-5, "{p}");
        assert!((p.z - 1.44713).abs() < 1e-5, "{p}");
        // quat (-0.05459, 0.50995, 0.04370, -0.85736) conjugated: (qx, -qz, qy, qw).
        let q = got.pose.rotation.coords;
        let expected = [-0.05459, -0.04370, 0.50995, -0.85736];
        let sign = if q.w * expected[3] < 0.0 { -1.0 } else { 1.0 };
        for (a, b) in [q.x, q.y, q.z, q.w].iter().zip(expected) {
            assert!((sign * a - b).abs() < 1e-4, "{q:?}");
        }
        // Stamped 5.495 ms (the frame's latency) before it was received.
        let now = clock.now();
        assert!(got.stamp < now && got.stamp > now - 1.0, "{}", got.stamp);
        let link = poses.link(clock.now());
        assert!(link.up, "{link:?}");
        let detail = link.detail.to_string();
        assert!(detail.contains("NatNet 3.0"), "{detail}");
        assert!(detail.contains("Motive 2.1.0.0"), "{detail}");
        assert!(detail.contains("rigid body id 99"), "{detail}");
        drop(poses);
        // After the drop the task says goodbye.
        let mut saw_disconnect = false;
        while let Ok((n, _)) = motive.recv_from(&mut buf) {
            if matches!(
                wire::parse_message(&buf[..n], None),
                Ok(Message::Disconnect)
            ) {
                saw_disconnect = true;
                break;
            }
        }
        assert!(saw_disconnect, "DISCONNECT on drop");
    }
}
