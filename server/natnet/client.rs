//! The NatNet UDP client (tokio): receives Motive's frames and keeps what it needs to decode
//! them (the bitstream version, the server's clock, the rigid-body names).
//!
//! Sockets:
//! - a **command socket** bound to `local`, ephemeral port: CONNECT, REQUEST_MODELDEF and
//!   KEEPALIVE go from it to `server:command_port`; SERVERINFO, MODELDEF and responses come back
//!   to it, and in unicast so do the frames;
//! - in multicast, a **data socket** bound to `0.0.0.0:data_port` with SO_REUSEADDR (so other
//!   NatNet clients on the machine can listen too) that joins `multicast_group` on the
//!   interface `local`. It also takes frames sent straight to that port (captured packets
//!   replayed, Motive's "multicast as broadcast"), so a failed join is a warning, not an error.
//!
//! Protocol: CONNECT at start and, until SERVERINFO answers, again with a backoff up to 10 s;
//! frames are decoded with SERVERINFO's bitstream version and, before one arrived (or when a
//! frame does not fit it), with the layout [`wire::infer_frame`] finds. Model definitions are
//! requested at start, with every CONNECT retry until they arrive, when a frame sets the
//! model-list-changed bit, and when a frame carries a body id they do not name (at most once a
//! second). Unicast clients send KEEPALIVE every `keepalive_s` and CONNECT again when frames stop
//! for 3 s. Everything works with no Motive answering (frames alone). Repeated warnings are
//! rate-limited (one line per kind per 10 s, with the count of those left out).

use super::wire::{self, Frame, FrameLayout, Message, ServerInfo, Version, WireError};
use super::{NatNetSettings, Transport};
use socket2::{Domain, Protocol, Socket, Type};
use std::collections::HashMap;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, ToSocketAddrs};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;

/// Why the client could not start.
#[derive(Debug, thiserror::Error)]
pub enum NatNetError {
    /// A setting of `[localisation.natnet]` is not usable.
    #[error("localisation.natnet.{field} = {value:?}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// A socket could not be opened or bound.
    #[error(
        "cannot open the NatNet {what} socket on {addr} (is `localisation.natnet.local` an address of this machine, and the port free?)"
    )]
    Socket {
        /// Which socket.
        what: &'static str,
        /// The address it was bound to.
        addr: SocketAddr,
        /// The system's error.
        #[source]
        source: io::Error,
    },
}

/// A decoded frame and what the client knew when it arrived.
#[derive(Clone, Debug)]
pub(crate) struct Received {
    /// The frame.
    pub frame: Frame,
    /// When the datagram was received.
    pub received: Instant,
    /// The bitstream version it was decoded with.
    pub version: Version,
    /// True when that version was inferred from the frame (no SERVERINFO, or it did not fit).
    pub inferred: bool,
    /// Capture-to-transmit latency from the frame's tick stamps and SERVERINFO's clock, seconds,
    /// when both are known and the value is plausible (0 to 1 s).
    pub latency_s: Option<f64>,
}

/// Largest latency believed; beyond it the tick stamps or the clock are wrong (or a replay).
const MAX_LATENCY_S: f64 = 1.0;
/// Longest wait between CONNECT retries.
const MAX_CONNECT_BACKOFF: Duration = Duration::from_secs(10);
/// Unicast: frames silent this long means the subscription is lost: CONNECT again.
const UNICAST_RECONNECT_AFTER: Duration = Duration::from_secs(3);
/// Fewest seconds between two model-definition requests triggered by frames.
const MODELDEF_MIN_INTERVAL: Duration = Duration::from_secs(1);
/// Frames silent this long are worth a (rate-limited) warning.
const SILENCE_WARNING_AFTER: Duration = Duration::from_secs(5);
/// Period of rate-limited warnings.
const WARNING_PERIOD: Duration = Duration::from_secs(10);

/// The NatNet client: sockets, protocol state and the latest knowledge about the server.
pub(crate) struct NatNetClient {
    command: UdpSocket,
    data: Option<UdpSocket>,
    server: SocketAddr,
    transport: Transport,
    keepalive: Duration,
    join_error: Option<String>,
    /// The multicast group joined (multicast transport only).
    group: Option<Ipv4Addr>,
    command_buf: Vec<u8>,
    data_buf: Vec<u8>,
    server_info: Option<ServerInfo>,
    /// A bitstream confirmed by a "Bitstream,M.m" response (overrides SERVERINFO's).
    confirmed: Option<Version>,
    inferred: Option<FrameLayout>,
    names: HashMap<i32, String>,
    model_defs_received: bool,
    started: Instant,
    last_frame: Option<Instant>,
    /// When CONNECT / REQUEST_MODELDEF are retried next, and the backoff after that.
    next_connect: Instant,
    connect_backoff: Duration,
    connects_sent: u32,
    next_keepalive: Instant,
    last_modeldef_request: Option<Instant>,
    warned_group: bool,
    warn_decode: RateLimit,
    warn_net: RateLimit,
    warn_silence: RateLimit,
    warn_latency: RateLimit,
    warn_other: RateLimit,
}

impl NatNetClient {
    /// Opens the sockets for `config`. Must run inside a tokio runtime (it registers the sockets
    /// with the runtime's reactor); nothing is sent until [`NatNetClient::next_frame`] runs.
    pub(crate) fn bind(config: &NatNetSettings) -> Result<Self, NatNetError> {
        let local = config.local;
        let server = resolve_server(&config.server, config.command_port)?;
        let keepalive = config.keepalive;
        let command_addr = SocketAddr::V4(SocketAddrV4::new(local, 0));
        let command = udp_socket("command", command_addr, false)?;
        let mut join_error = None;
        let mut joined_group = None;
        let data = match config.transport {
            Transport::Unicast => None,
            Transport::Multicast => {
                let group = config.multicast_group;
                let addr =
                    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, config.data_port));
                let socket = udp_socket_raw("data", addr, true)?;
                joined_group = Some(group);
                if let Err(e) = socket.join_multicast_v4(&group, &local) {
                    tracing::warn!(
                        "could not join multicast group {group} on interface {local}: {e}; only frames sent straight to port {} will arrive",
                        config.data_port
                    );
                    join_error = Some(format!("join {group} on {local} failed: {e}"));
                }
                Some(into_tokio("data", addr, socket)?)
            }
        };
        let now = Instant::now();
        Ok(NatNetClient {
            command,
            data,
            server,
            transport: config.transport,
            keepalive,
            join_error,
            group: joined_group,
            command_buf: vec![0; 65536],
            data_buf: vec![0; 65536],
            server_info: None,
            confirmed: None,
            inferred: None,
            names: HashMap::new(),
            model_defs_received: false,
            started: now,
            last_frame: None,
            next_connect: now,
            connect_backoff: Duration::from_secs(1),
            connects_sent: 0,
            next_keepalive: now,
            last_modeldef_request: None,
            warned_group: false,
            warn_decode: RateLimit::default(),
            warn_net: RateLimit::default(),
            warn_silence: RateLimit::default(),
            warn_latency: RateLimit::default(),
            warn_other: RateLimit::default(),
        })
    }

    /// Where frames are received: the data socket (multicast) or the command socket (unicast).
    pub(crate) fn frame_addr(&self) -> Option<SocketAddr> {
        self.data
            .as_ref()
            .unwrap_or(&self.command)
            .local_addr()
            .ok()
    }

    /// Motive's command address.
    pub(crate) fn server(&self) -> SocketAddr {
        self.server
    }

    /// The failed multicast join, if it failed.
    pub(crate) fn join_error(&self) -> Option<&str> {
        self.join_error.as_deref()
    }

    /// The latest SERVERINFO.
    pub(crate) fn server_info(&self) -> Option<&ServerInfo> {
        self.server_info.as_ref()
    }

    /// The bitstream version announced by the server (a confirmed "Bitstream," response, else
    /// SERVERINFO), if any.
    pub(crate) fn version(&self) -> Option<Version> {
        self.confirmed
            .or_else(|| self.server_info.as_ref().map(ServerInfo::bitstream))
    }

    /// The Motive name of a rigid body, once model definitions arrived.
    #[cfg(test)]
    pub(crate) fn name_of(&self, id: i32) -> Option<&str> {
        self.names.get(&id).map(String::as_str)
    }

    /// All known rigid-body names by streaming id.
    pub(crate) fn names(&self) -> &HashMap<i32, String> {
        &self.names
    }

    /// True once model definitions arrived.
    pub(crate) fn has_model_defs(&self) -> bool {
        self.model_defs_received
    }

    /// Sends DISCONNECT (best effort; Motive stops a unicast stream at once).
    pub(crate) async fn disconnect(&mut self) {
        if self.server_info.is_some() {
            self.send(&super::encode::disconnect(), "DISCONNECT").await;
        }
    }

    /// Runs the protocol until the next frame decodes, and returns it. Handles every other
    /// message on the way; network and decode errors are logged (rate-limited) and never end
    /// the loop. Cancel-safe: dropping the future loses at most the datagram being received.
    pub(crate) async fn next_frame(&mut self) -> Received {
        loop {
            let now = Instant::now();
            self.send_due(now).await;
            self.check_silence(now);
            let wake = tokio::time::Instant::from_std(self.next_wake(now));
            let event = tokio::select! {
                r = self.command.recv_from(&mut self.command_buf) => Event::Recv(Port::Command, r),
                r = recv_opt(self.data.as_ref(), &mut self.data_buf) => Event::Recv(Port::Data, r),
                _ = tokio::time::sleep_until(wake) => Event::Timer,
            };
            let (port, len, from) = match event {
                Event::Timer => continue,
                Event::Recv(port, Ok((len, from))) => (port, len, from),
                Event::Recv(port, Err(e)) => {
                    self.on_recv_error(port, &e).await;
                    continue;
                }
            };
            let buf = match port {
                Port::Command => std::mem::take(&mut self.command_buf),
                Port::Data => std::mem::take(&mut self.data_buf),
            };
            let received =
                self.on_datagram(buf.get(..len).unwrap_or_default(), from, Instant::now());
            match port {
                Port::Command => self.command_buf = buf,
                Port::Data => self.data_buf = buf,
            }
            if let Some(received) = received {
                self.after_frame(&received).await;
                return received;
            }
        }
    }

    fn next_wake(&self, now: Instant) -> Instant {
        let mut wake = now + Duration::from_secs(1);
        if self.retry_wanted(now) {
            wake = wake.min(self.next_connect);
        }
        if self.transport == Transport::Unicast {
            wake = wake.min(self.next_keepalive);
        }
        wake.max(now + Duration::from_millis(1))
    }

    /// CONNECT is due: no SERVERINFO yet, or (unicast) the frames stopped.
    fn connect_needed(&self, now: Instant) -> bool {
        self.server_info.is_none()
            || self.transport == Transport::Unicast && self.frames_silent(now)
    }

    /// Something to retry with backoff: CONNECT, or the model definitions.
    fn retry_wanted(&self, now: Instant) -> bool {
        self.connect_needed(now) || !self.model_defs_received
    }

    async fn send_due(&mut self, now: Instant) {
        if self.retry_wanted(now) {
            if now >= self.next_connect {
                if self.connect_needed(now) {
                    self.send(&connect_packet(), "CONNECT").await;
                    self.connects_sent = self.connects_sent.saturating_add(1);
                }
                if !self.model_defs_received {
                    self.request_model_defs(now).await;
                }
                self.next_connect = now + self.connect_backoff;
                self.connect_backoff = (self.connect_backoff * 2).min(MAX_CONNECT_BACKOFF);
            }
        } else {
            self.connect_backoff = Duration::from_secs(1);
            self.next_connect = now;
        }
        if self.transport == Transport::Unicast && now >= self.next_keepalive {
            self.send(&super::encode::keepalive(), "KEEPALIVE").await;
            self.next_keepalive = now + self.keepalive;
        }
    }

    fn frames_silent(&self, now: Instant) -> bool {
        self.last_frame
            .is_none_or(|t| now.duration_since(t) > UNICAST_RECONNECT_AFTER)
    }

    fn check_silence(&mut self, now: Instant) {
        let since = self.last_frame.unwrap_or(self.started);
        if now.duration_since(since) < SILENCE_WARNING_AFTER {
            return;
        }
        if let Some(skipped) = self.warn_silence.allow(now) {
            let answer = if self.server_info.is_some() {
                "Motive answers commands".to_string()
            } else {
                format!(
                    "no answer from Motive at {} ({} CONNECT sent)",
                    self.server, self.connects_sent
                )
            };
            let wherefrom = match self.frame_addr() {
                Some(a) => format!("on {a}"),
                None => String::new(),
            };
            match self.last_frame {
                None => tracing::warn!(
                    "no NatNet frames yet {wherefrom}; {answer}; check Motive's streaming settings (transport, multicast group, interface){skipped}"
                ),
                Some(t) => tracing::warn!(
                    "NatNet frames stopped {:.1} s ago {wherefrom}; {answer}{skipped}",
                    now.duration_since(t).as_secs_f64()
                ),
            }
        }
    }

    async fn request_model_defs(&mut self, now: Instant) {
        self.send(&super::encode::request_model_defs(), "REQUEST_MODELDEF")
            .await;
        self.last_modeldef_request = Some(now);
    }

    async fn send(&mut self, packet: &[u8], what: &str) {
        if let Err(e) = self.command.send_to(packet, self.server).await {
            if let Some(skipped) = self.warn_net.allow(Instant::now()) {
                tracing::warn!(
                    "cannot send {what} to Motive at {}: {e}{skipped}",
                    self.server
                );
            }
        } else {
            tracing::trace!("sent {what} to {}", self.server);
        }
    }

    async fn on_recv_error(&mut self, port: Port, e: &io::Error) {
        // Unconnected UDP sockets report earlier ICMP errors (port unreachable while no Motive
        // runs) on some systems: they say nothing about the next datagram.
        let quiet = matches!(
            e.kind(),
            io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
        );
        if let Some(skipped) = self.warn_net.allow(Instant::now()) {
            if quiet {
                tracing::debug!("NatNet {port:?} socket: {e} (no Motive answering?){skipped}");
            } else {
                tracing::warn!("NatNet {port:?} socket receive error: {e}{skipped}");
            }
        }
        if !quiet {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Handles one datagram; returns the decoded frame if it was one.
    fn on_datagram(&mut self, bytes: &[u8], from: SocketAddr, now: Instant) -> Option<Received> {
        let packet = match wire::split_packet(bytes) {
            Ok(p) => p,
            Err(e) => {
                if let Some(skipped) = self.warn_decode.allow(now) {
                    tracing::warn!("ignoring a datagram from {from}: {e}{skipped}");
                }
                return None;
            }
        };
        if packet.id == wire::NAT_FRAMEOFDATA {
            return self.on_frame(packet.payload, from, now);
        }
        if packet.id == wire::NAT_MODELDEF {
            self.on_model_defs(packet.payload, from, now);
            return None;
        }
        // (Frames and model definitions were handled above: no version needed.)
        match wire::parse_message(bytes, None) {
            Ok(Message::ServerInfo(info)) => self.on_server_info(info, from),
            Ok(Message::Response(r)) => match r.bitstream() {
                Some(v) => {
                    tracing::info!("Motive confirms bitstream {v}");
                    self.confirmed = Some(v);
                }
                None => tracing::debug!("response from {from}: {r:?}"),
            },
            Ok(Message::MessageString(s)) => {
                if let Some(skipped) = self.warn_other.allow(now) {
                    tracing::info!("message from Motive: {s}{skipped}");
                }
            }
            Ok(Message::DisconnectByTimeout) => {
                tracing::warn!("Motive dropped this client for silence; connecting again");
                self.server_info = None;
                self.next_connect = now;
            }
            Ok(m) => tracing::debug!("ignoring {m:?} from {from}"),
            Err(e) => {
                if let Some(skipped) = self.warn_decode.allow(now) {
                    tracing::warn!(
                        "ignoring {} from {from}: {e}{skipped}",
                        wire::message_name(packet.id)
                    );
                }
            }
        }
        None
    }

    fn on_server_info(&mut self, info: ServerInfo, from: SocketAddr) {
        let changed = self.server_info.as_ref() != Some(&info);
        if changed {
            tracing::info!(
                "{} {} at {from} streams NatNet {}{}",
                info.app_name,
                wire::version_string(info.app_version),
                wire::version_string(info.natnet_version),
                info.clock_hz()
                    .map(|hz| format!(", clock {hz} Hz"))
                    .unwrap_or_default()
            );
        }
        if let (Some(c), Some(ours)) = (info.connection, self.data.as_ref()) {
            let port_differs = ours.local_addr().is_ok_and(|a| a.port() != c.data_port);
            let group_differs = self.group.is_some_and(|g| g != c.multicast_group);
            if !self.warned_group && (port_differs || group_differs || !c.multicast) {
                self.warned_group = true;
                tracing::warn!(
                    "Motive streams {} to {}:{} but this client listens for group {} on {}: check localisation.natnet",
                    if c.multicast { "multicast" } else { "unicast" },
                    c.multicast_group,
                    c.data_port,
                    self.group.map(|g| g.to_string()).unwrap_or_default(),
                    ours.local_addr().map(|a| a.to_string()).unwrap_or_default()
                );
            }
        }
        if let Err(e) = info.bitstream().check_supported() {
            tracing::warn!("{e}; frames will be decoded with an inferred layout");
        }
        self.server_info = Some(info);
        self.confirmed = None;
    }

    fn on_model_defs(&mut self, payload: &[u8], from: SocketAddr, now: Instant) {
        let decoded = match self.version().filter(|v| v.check_supported().is_ok()) {
            Some(v) => wire::parse_model_defs(payload, v)
                .map(|d| (v, d))
                .or_else(|e| wire::infer_model_defs(payload).map_err(|_| e)),
            None => wire::infer_model_defs(payload),
        };
        match decoded {
            Ok((version, defs)) => {
                self.names = defs.rigid_body_names().into_iter().collect();
                self.model_defs_received = true;
                let mut names: Vec<_> = self.names.iter().collect();
                names.sort();
                tracing::info!(
                    "model definitions ({version}) from {from}: rigid bodies {}",
                    names
                        .iter()
                        .map(|(id, n)| format!("{id} \"{n}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            Err(e) => {
                if let Some(skipped) = self.warn_decode.allow(now) {
                    tracing::warn!("ignoring model definitions from {from}: {e}{skipped}");
                }
            }
        }
    }

    fn on_frame(&mut self, payload: &[u8], from: SocketAddr, now: Instant) -> Option<Received> {
        let (frame, version, inferred) = match self.decode_frame(payload, now) {
            Ok(d) => d,
            Err(e) => {
                if let Some(skipped) = self.warn_decode.allow(now) {
                    tracing::warn!("ignoring a frame from {from}: {e}{skipped}");
                }
                return None;
            }
        };
        let clock_hz = self.server_info.as_ref().and_then(ServerInfo::clock_hz);
        let latency_s = frame.latency_s(clock_hz).filter(|l| {
            let ok = (0.0..=MAX_LATENCY_S).contains(l);
            if !ok && let Some(skipped) = self.warn_latency.allow(now) {
                tracing::warn!(
                    "frame {} reports a latency of {l:.3} s: not believed (replayed frames, or another server's clock?){skipped}",
                    frame.frame_number
                );
            }
            ok
        });
        self.last_frame = Some(now);
        Some(Received {
            frame,
            received: now,
            version,
            inferred,
            latency_s,
        })
    }

    fn decode_frame(
        &mut self,
        payload: &[u8],
        now: Instant,
    ) -> Result<(Frame, Version, bool), WireError> {
        if let Some(v) = self.version().filter(|v| v.check_supported().is_ok()) {
            let err = match wire::parse_frame(payload, v) {
                Ok(frame) => return Ok((frame, v, false)),
                Err(e) => e,
            };
            let (layout, frame) =
                wire::infer_frame(payload, self.inferred).map_err(|_| err.clone())?;
            if let Some(skipped) = self.warn_decode.allow(now) {
                tracing::warn!(
                    "a frame does not decode as the server's bitstream {v} ({err}); it fits the {layout} layout, used instead{skipped}"
                );
            }
            self.inferred = Some(layout);
            return Ok((frame, layout.version(), true));
        }
        let (layout, frame) = wire::infer_frame(payload, self.inferred)?;
        if self.inferred != Some(layout) {
            tracing::info!("no SERVERINFO yet: frames fit the NatNet {layout} layout");
        }
        self.inferred = Some(layout);
        Ok((frame, layout.version(), true))
    }

    async fn after_frame(&mut self, received: &Received) {
        let now = received.received;
        let recently = self
            .last_modeldef_request
            .is_some_and(|t| now.duration_since(t) < MODELDEF_MIN_INTERVAL);
        if recently {
            return;
        }
        let unknown_body = self.model_defs_received
            && received
                .frame
                .rigid_bodies
                .iter()
                .any(|rb| !self.names.contains_key(&rb.id));
        if received.frame.models_changed() || unknown_body {
            tracing::debug!(
                "requesting model definitions (models changed: {}, unnamed body: {unknown_body})",
                received.frame.models_changed()
            );
            self.request_model_defs(now).await;
        }
    }
}

/// Who this client says it is in CONNECT and DISCOVERY: "coop-teleop", NatNet 4.3 (the newest
/// layout it decodes), connection options asking for the server's newest bitstream and all data.
pub(crate) fn client_sender() -> wire::Sender {
    wire::Sender {
        app_name: "coop-teleop".into(),
        app_version: [0, 1, 0, 0],
        natnet_version: [4, 3, 0, 0],
        options: Some(wire::ConnectOptions {
            subscribed_data_only: false,
            bitstream: [0; 4],
        }),
    }
}

/// The CONNECT this client sends.
fn connect_packet() -> Vec<u8> {
    // The name fits its field and has no NUL: this cannot fail; an empty CONNECT is the fallback
    // the SDK's PacketClient itself sends.
    super::encode::connect(&client_sender()).unwrap_or_else(|_| vec![0, 0, 0, 0])
}

#[derive(Clone, Copy, Debug)]
enum Port {
    Command,
    Data,
}

enum Event {
    Recv(Port, io::Result<(usize, SocketAddr)>),
    Timer,
}

async fn recv_opt(socket: Option<&UdpSocket>, buf: &mut [u8]) -> io::Result<(usize, SocketAddr)> {
    match socket {
        Some(s) => s.recv_from(buf).await,
        None => std::future::pending().await,
    }
}

fn resolve_server(server: &str, port: u16) -> Result<SocketAddr, NatNetError> {
    let bad = |reason: String| NatNetError::Config {
        field: "server",
        value: server.to_string(),
        reason,
    };
    let addrs = (server.trim(), port)
        .to_socket_addrs()
        .map_err(|e| bad(format!("cannot resolve it: {e}")))?;
    addrs
        .into_iter()
        .find(SocketAddr::is_ipv4)
        .ok_or_else(|| bad("has no IPv4 address (NatNet is IPv4 only)".into()))
}

fn udp_socket_raw(
    what: &'static str,
    addr: SocketAddr,
    reuse: bool,
) -> Result<Socket, NatNetError> {
    let err = |source| NatNetError::Socket { what, addr, source };
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP)).map_err(err)?;
    if reuse {
        socket.set_reuse_address(true).map_err(err)?;
    }
    // Motive's frames can be large and come at up to 1000 Hz; the SDK asks for 1 MiB too.
    if let Err(e) = socket.set_recv_buffer_size(1 << 20) {
        tracing::debug!("could not enlarge the NatNet {what} socket's receive buffer: {e}");
    }
    socket.bind(&addr.into()).map_err(err)?;
    Ok(socket)
}

fn into_tokio(
    what: &'static str,
    addr: SocketAddr,
    socket: Socket,
) -> Result<UdpSocket, NatNetError> {
    let err = |source| NatNetError::Socket { what, addr, source };
    socket.set_nonblocking(true).map_err(err)?;
    UdpSocket::from_std(socket.into()).map_err(err)
}

fn udp_socket(what: &'static str, addr: SocketAddr, reuse: bool) -> Result<UdpSocket, NatNetError> {
    into_tokio(what, addr, udp_socket_raw(what, addr, reuse)?)
}

/// One warning per period; counts those it holds back.
#[derive(Debug)]
pub(crate) struct RateLimit {
    period: Duration,
    last: Option<Instant>,
    suppressed: u64,
}

impl Default for RateLimit {
    fn default() -> Self {
        RateLimit {
            period: WARNING_PERIOD,
            last: None,
            suppressed: 0,
        }
    }
}

impl RateLimit {
    /// When a warning may be logged now: `Some` of a suffix for it that tells how many were
    /// held back since the last one ("" when none were).
    pub(crate) fn allow(&mut self, now: Instant) -> Option<String> {
        match self.last {
            Some(t) if now.duration_since(t) < self.period => {
                self.suppressed = self.suppressed.saturating_add(1);
                None
            }
            _ => {
                self.last = Some(now);
                Some(match std::mem::take(&mut self.suppressed) {
                    0 => String::new(),
                    n => format!(" ({n} more like it held back)"),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_holds_back_and_counts() {
        let mut r = RateLimit::default();
        let t0 = Instant::now();
        assert_eq!(r.allow(t0).as_deref(), Some(""));
        assert_eq!(r.allow(t0 + Duration::from_secs(1)), None);
        assert_eq!(r.allow(t0 + Duration::from_secs(2)), None);
        assert_eq!(
            r.allow(t0 + WARNING_PERIOD + Duration::from_secs(1))
                .as_deref(),
            Some(" (2 more like it held back)")
        );
    }

    #[test]
    fn connect_packet_decodes() {
        match wire::parse_message(&connect_packet(), None) {
            Ok(Message::Connect(s)) => {
                assert_eq!(s.app_name, "coop-teleop");
                assert_eq!(s.natnet_version, [4, 3, 0, 0]);
                assert_eq!(
                    s.options.map(|o| o.bitstream),
                    Some([0; 4]),
                    "asks for the server's newest bitstream"
                );
            }
            other => panic!("not a CONNECT: {other:?}"),
        }
    }

    /// A fake Motive 3.1 streaming bitstream 4.1 over unicast, from synthetic packets: the
    /// client decodes with SERVERINFO's version, names bodies from the 4.1 model definitions,
    /// computes latency with the announced clock, falls back to inference for a frame that
    /// does not fit, and asks for the model definitions again when a frame says they changed.
    #[test]
    fn follows_a_4_1_server() {
        use crate::natnet::encode;
        use std::net::UdpSocket as StdUdp;
        let v41 = Version::new(4, 1);
        let motive = StdUdp::bind("127.0.0.1:0").expect("bind");
        motive
            .set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        let config = NatNetSettings {
            keepalive: Duration::from_millis(500),
            ..NatNetSettings::loopback_unicast(motive.local_addr().expect("addr").port())
        };
        let info = ServerInfo {
            app_name: "Motive".into(),
            app_version: [3, 1, 0, 0],
            natnet_version: [4, 1, 0, 0],
            connection: Some(wire::ConnectionInfo {
                clock_hz: 1_000_000,
                data_port: 1511,
                multicast: false,
                multicast_group: Ipv4Addr::new(239, 255, 42, 99),
            }),
        };
        let fake = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            let (mut requests_after_frames, mut frames_sent) = (0, false);
            let deadline = Instant::now() + Duration::from_secs(8);
            while Instant::now() < deadline && requests_after_frames == 0 {
                let Ok((n, from)) = motive.recv_from(&mut buf) else {
                    continue;
                };
                match wire::parse_message(&buf[..n], None) {
                    Ok(Message::Connect(_)) => {
                        let p = encode::server_info(&info).expect("server info");
                        motive.send_to(&p, from).expect("send");
                    }
                    Ok(Message::RequestModelDef) if frames_sent => requests_after_frames += 1,
                    Ok(Message::RequestModelDef) => {
                        let d = encode::model_defs(&encode::sample_model_defs(v41), v41);
                        motive.send_to(&d.expect("defs"), from).expect("send");
                        // Past the client's 1 s floor between model-definition requests.
                        std::thread::sleep(Duration::from_millis(1100));
                        let f = encode::frame(&encode::sample_frame(10, v41), v41);
                        motive.send_to(&f.expect("frame"), from).expect("send");
                        let v30 = Version::new(3, 0);
                        let f = encode::frame(&encode::sample_frame(11, v30), v30);
                        motive.send_to(&f.expect("frame"), from).expect("send");
                        frames_sent = true;
                    }
                    _ => {}
                }
            }
            requests_after_frames
        });
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        rt.block_on(async {
            let mut client = NatNetClient::bind(&config).expect("bind");
            let limit = Duration::from_secs(8);
            let first = tokio::time::timeout(limit, client.next_frame())
                .await
                .expect("a frame");
            assert_eq!(first.frame.frame_number, 10);
            assert_eq!((first.version, first.inferred), (v41, false));
            assert_eq!(first.frame.assets.len(), 1, "4.1 assets decoded");
            let latency = first.latency_s.expect("latency");
            assert!((latency - 0.012).abs() < 1e-9, "{latency}");
            assert_eq!(client.name_of(1), Some("husky"));
            assert_eq!(client.name_of(2), Some("dingo"));
            assert_eq!(client.version(), Some(v41));
            let second = tokio::time::timeout(limit, client.next_frame())
                .await
                .expect("a frame");
            assert_eq!(second.frame.frame_number, 11);
            assert_eq!(
                (second.version, second.inferred),
                (Version::new(3, 0), true),
                "a 3.0 frame from a 4.1 server is decoded by inference"
            );
            // Keep the client running while the fake waits for the re-request.
            let _ = tokio::time::timeout(Duration::from_millis(300), client.next_frame()).await;
        });
        assert!(
            fake.join().expect("fake Motive") >= 1,
            "the model-list-changed bit makes the client ask for the model definitions again"
        );
    }
}
