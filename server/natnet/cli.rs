//! `coop-teleop natnet …`: lab commands to see what Motive streams.
//!
//! - `natnet listen` receives frames as the console would and prints their rigid bodies;
//! - `natnet decode FILE…` decodes raw packet files (one NatNet message per file, header
//!   included, as in `tests/fixtures/natnet/`).
//!
//! Both print rigid bodies in Motive's own frame (no axis conversion, no calibration): human-
//! readable lines, or with `--json` one JSON object per frame per line,
//! `{"frame":N,"timestamp":S,"bodies":[{"id":I,"name":"…"|null,"p":[x,y,z],"q":[x,y,z,w],"valid":bool}]}`.

use super::client::NatNetClient;
use super::wire::{self, DataDescription, Frame, Message, ModelDefs, ServerInfo, Version};
use super::{NatNetConfig, NatNetSettings, Transport};
use anyhow::Context;
use clap::{Args, Subcommand};
use serde::Serialize;
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

/// The `natnet` subcommands.
#[derive(Debug, Subcommand)]
pub enum NatnetCommand {
    /// Print the rigid bodies received from Motive, in Motive's own frame (no axis conversion).
    Listen(ListenArgs),
    /// Decode raw NatNet packet files (one message per file, header included).
    Decode(DecodeArgs),
    /// Measure a base's marker offset (`base_from_body`) with the robot at a known pose.
    Calibrate(CalibrateArgs),
    /// Find the Motive servers on the network (NAT_DISCOVERY broadcast to the command port).
    Discover(DiscoverArgs),
}

/// Options of `natnet discover`.
#[derive(Debug, Args)]
pub struct DiscoverArgs {
    /// Local interface address to send from (the mocap network's). Default 0.0.0.0.
    #[arg(long, default_value = "0.0.0.0")]
    local: std::net::Ipv4Addr,
    /// Where to send the discovery: the broadcast address (or a server's address) and the
    /// command port.
    #[arg(long, default_value = "255.255.255.255:1510")]
    to: std::net::SocketAddrV4,
    /// How long to wait for answers, seconds.
    #[arg(long, default_value_t = 2.0)]
    wait: f64,
    /// Print one JSON object per server.
    #[arg(long)]
    json: bool,
}

/// Options of `natnet calibrate`.
#[derive(Debug, Args)]
#[command(
    after_help = "Place the robot so its base frame (the footprint centre on the floor, x forward) is at a known world pose, e.g. on a floor mark facing a taped line, keep it still, and run this. It samples the unit's rigid body through the console's own NatNet path (same up-axis conversion, same body mapping) and prints the `base_from_body` line for that unit's [unit.base] section."
)]
pub struct CalibrateArgs {
    /// The console config (its `[localisation.natnet]` and the unit's rigid-body mapping are used).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The unit whose base to calibrate.
    #[arg(long)]
    unit: String,
    /// Where the base frame is, in the world (motion-capture) frame: x,y in metres and yaw in
    /// degrees, base on the floor and level.
    #[arg(long, value_name = "X,Y,YAW_DEG", allow_hyphen_values = true)]
    at: String,
    /// How long to sample, seconds.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
}

/// Options of `natnet listen`. Unset options come from `--config`'s `[localisation.natnet]`, or
/// the defaults listed.
#[derive(Debug, Args)]
#[command(
    after_help = "Positions (metres) and quaternions (x, y, z, w) are printed in Motive's own frame: \
no up-axis conversion and no calibration, unlike the console. In multicast (the default) frames \
sent straight to the data port, such as captured packets replayed, are taken too, and nothing \
needs to answer on the command port."
)]
pub struct ListenArgs {
    /// Motive's address. Default 127.0.0.1.
    #[arg(long)]
    server: Option<String>,
    /// Motive's command port. Default 1510.
    #[arg(long)]
    command_port: Option<u16>,
    /// Multicast group to join (implies multicast). Default 239.255.42.99.
    #[arg(long, value_name = "GROUP", conflicts_with = "unicast")]
    multicast: Option<String>,
    /// Data port frames arrive on in multicast. Default 1511.
    #[arg(long)]
    port: Option<u16>,
    /// Local interface address to receive on (and join the group on). Default 0.0.0.0.
    #[arg(long)]
    local: Option<String>,
    /// Unicast: frames come to the command socket; keep-alives are sent.
    #[arg(long)]
    unicast: bool,
    /// Take the defaults from this console config's `[localisation.natnet]`.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print exactly one JSON object per frame per line.
    #[arg(long)]
    json: bool,
    /// Exit after this many frames.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// Exit with an error when no frame arrives for this many seconds.
    #[arg(long, value_name = "S", value_parser = parse_seconds)]
    timeout: Option<Duration>,
}

/// Options of `natnet decode`.
#[derive(Debug, Args)]
#[command(
    after_help = "Frames and model definitions are decoded with --version if given, else with the \
bitstream of the last SERVERINFO file before them (falling back to inference when they do not fit \
it), else with the layout inferred from their bytes. Rigid-body names come from the last model \
definitions file before a frame. Poses are in Motive's own frame."
)]
pub struct DecodeArgs {
    /// Packet files.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Print one JSON object per file per line (frames in the `listen --json` form).
    #[arg(long)]
    json: bool,
    /// Decode as this bitstream version, major.minor (e.g. 3.0, 4.1).
    #[arg(long, value_name = "M.m", value_parser = parse_version)]
    version: Option<Version>,
}

fn parse_version(s: &str) -> Result<Version, String> {
    let v: Version = s.parse()?;
    v.check_supported().map_err(|e| e.to_string())?;
    Ok(v)
}

fn parse_seconds(s: &str) -> Result<Duration, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number of seconds"))?;
    if v.is_finite() && v > 0.0 && v < 1e9 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!("`{s}`: give a positive number of seconds"))
    }
}

/// Runs a `natnet` subcommand.
pub fn run(cmd: NatnetCommand) -> anyhow::Result<()> {
    init_logging();
    match cmd {
        NatnetCommand::Listen(args) => listen(args),
        NatnetCommand::Decode(args) => decode(args),
        NatnetCommand::Calibrate(args) => calibrate(args),
        NatnetCommand::Discover(args) => discover(args),
    }
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Already set (e.g. by an embedding program): keep that one.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

impl ListenArgs {
    /// The settings: the config file's `[localisation.natnet]` (or the defaults), the command
    /// line's overrides, checked as the console checks them.
    fn natnet_settings(&self) -> anyhow::Result<NatNetSettings> {
        let mut c = match &self.config {
            Some(file) => crate::config::read(file)?.0.localisation.natnet,
            None => NatNetConfig::default(),
        };
        if let Some(v) = &self.server {
            c.server.clone_from(v);
        }
        if let Some(v) = self.command_port {
            c.command_port = v;
        }
        if let Some(v) = &self.multicast {
            c.multicast_group.clone_from(v);
            c.transport = Transport::Multicast;
        }
        if let Some(v) = self.port {
            c.data_port = v;
        }
        if let Some(v) = &self.local {
            c.local.clone_from(v);
        }
        if self.unicast {
            c.transport = Transport::Unicast;
        }
        Ok(NatNetSettings::from_config(&c)?)
    }
}

fn listen(args: ListenArgs) -> anyhow::Result<()> {
    let config = args.natnet_settings()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(listen_loop(&args, &config))
}

async fn listen_loop(args: &ListenArgs, config: &NatNetSettings) -> anyhow::Result<()> {
    let mut client = NatNetClient::bind(config)?;
    let at = client
        .frame_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    let mode = match config.transport {
        Transport::Multicast => format!(
            "multicast {} on {at} via {}",
            config.multicast_group, config.local
        ),
        Transport::Unicast => format!("unicast on {at}"),
    };
    tracing::info!(
        "listening for NatNet frames ({mode}); Motive at {}",
        client.server()
    );
    let mut out = std::io::stdout();
    let mut printed = 0u64;
    let result = loop {
        if args.count.is_some_and(|n| printed >= n) {
            break Ok(());
        }
        let next = async {
            match args.timeout {
                Some(t) => tokio::time::timeout(t, client.next_frame()).await.ok(),
                None => Some(client.next_frame().await),
            }
        };
        let received = tokio::select! {
            r = next => r,
            _ = tokio::signal::ctrl_c() => break Ok(()),
        };
        let Some(received) = received else {
            let answered = match client.server_info() {
                Some(s) => format!("{} answered on the command port", s.app_name),
                None => format!("nothing answered at {}", client.server()),
            };
            break Err(anyhow::anyhow!(
                "no NatNet frame arrived within {:.1} s ({mode}; {answered}); is Motive streaming, to this transport, group and interface?",
                args.timeout.map(|t| t.as_secs_f64()).unwrap_or_default()
            ));
        };
        let line = if args.json {
            frame_json(&received.frame, client.names())
        } else {
            frame_text(
                &received.frame,
                client.names(),
                received.latency_s,
                &frame_origin(received.version, received.inferred),
            )
        };
        match writeln!(out, "{line}").and_then(|()| out.flush()) {
            Ok(()) => {}
            // The reader went away (`| head`): done.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break Ok(()),
            Err(e) => break Err(anyhow::Error::new(e).context("cannot write to stdout")),
        }
        printed += 1;
    };
    client.disconnect().await;
    result
}

/// One line of `--json` output.
#[derive(Serialize)]
struct FrameLine<'a> {
    frame: i32,
    timestamp: Option<f64>,
    bodies: Vec<BodyLine<'a>>,
}

#[derive(Serialize)]
struct BodyLine<'a> {
    id: i32,
    name: Option<&'a str>,
    p: [f32; 3],
    q: [f32; 4],
    valid: bool,
}

/// The `--json` line of a frame (Motive's frame; f32 values printed at their own precision).
pub fn frame_json(frame: &Frame, names: &HashMap<i32, String>) -> String {
    let line = FrameLine {
        frame: frame.frame_number,
        timestamp: frame.timestamp,
        bodies: frame
            .rigid_bodies
            .iter()
            .map(|rb| BodyLine {
                id: rb.id,
                name: names.get(&rb.id).map(String::as_str),
                p: rb.position,
                q: rb.orientation,
                valid: rb.tracking_valid(),
            })
            .collect(),
    };
    serde_json::to_string(&line).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// How a frame was decoded: "NatNet 3.0", or "NatNet 3.0-4.0 layout, inferred".
fn frame_origin(version: Version, inferred: bool) -> String {
    match wire::FrameLayout::of(version) {
        Ok(layout) if inferred => format!("NatNet {layout} layout, inferred"),
        _ => format!("NatNet {version}"),
    }
}

/// The human-readable lines of a frame.
fn frame_text(
    frame: &Frame,
    names: &HashMap<i32, String>,
    latency_s: Option<f64>,
    origin: &str,
) -> String {
    let mut s = format!("frame {}", frame.frame_number);
    if let Some(t) = frame.timestamp {
        s.push_str(&format!("  t {t:.4} s"));
    }
    if let Some(l) = latency_s {
        s.push_str(&format!("  latency {:.3} ms", l * 1000.0));
    }
    s.push_str(&format!(
        "  ({origin}; rigid bodies: {})",
        frame.rigid_bodies.len()
    ));
    for rb in &frame.rigid_bodies {
        let name = names
            .get(&rb.id)
            .map(|n| format!(" \"{n}\""))
            .unwrap_or_default();
        let [x, y, z] = rb.position;
        let [qx, qy, qz, qw] = rb.orientation;
        let state = match rb.params {
            Some(_) if rb.tracking_valid() => "valid",
            Some(_) => "NOT TRACKED",
            None => "valid (no flag before 2.6)",
        };
        s.push_str(&format!(
            "\n  body {}{name}  p ({x:.5}, {y:.5}, {z:.5})  q ({qx:.5}, {qy:.5}, {qz:.5}, {qw:.5})  {state}, error {:.3} mm",
            rb.id,
            rb.mean_error * 1000.0
        ));
    }
    s
}

fn decode(args: DecodeArgs) -> anyhow::Result<()> {
    let mut server_version: Option<Version> = None;
    let mut names: HashMap<i32, String> = HashMap::new();
    let mut failures = Vec::new();
    let mut out = std::io::stdout();
    for file in &args.files {
        let decoded = std::fs::read(file)
            .with_context(|| format!("{}: cannot read it", file.display()))
            .and_then(|bytes| {
                decode_one(&bytes, args.version, server_version)
                    .with_context(|| format!("{}: does not decode", file.display()))
            });
        let (message, fell_back) = match decoded {
            Ok(d) => d,
            Err(e) => {
                eprintln!("error: {e:#}");
                failures.push(file.display().to_string());
                continue;
            }
        };
        if let Some(v) = fell_back {
            eprintln!(
                "note: {}: does not fit the bitstream {v} of the SERVERINFO before it; decoded with the inferred layout",
                file.display()
            );
        }
        match &message {
            Message::ServerInfo(info) => server_version = Some(info.bitstream()),
            Message::ModelDef { defs, .. } => names = defs.rigid_body_names().into_iter().collect(),
            _ => {}
        }
        let line = if args.json {
            message_json(&message, &names)
        } else {
            format!("{}: {}", file.display(), message_text(&message, &names))
        };
        writeln!(out, "{line}").context("cannot write to stdout")?;
    }
    out.flush().context("cannot write to stdout")?;
    if failures.is_empty() {
        Ok(())
    } else {
        anyhow::bail!(
            "{} of {} files did not decode: {}",
            failures.len(),
            args.files.len(),
            failures.join(", ")
        )
    }
}

/// Decodes one file's message; the version it fell back from, if the SERVERINFO's did not fit.
fn decode_one(
    bytes: &[u8],
    forced: Option<Version>,
    server: Option<Version>,
) -> anyhow::Result<(Message, Option<Version>)> {
    if let Some(v) = forced {
        return Ok((wire::parse_message(bytes, Some(v))?, None));
    }
    let Some(v) = server.filter(|v| v.check_supported().is_ok()) else {
        return Ok((wire::parse_message(bytes, None)?, None));
    };
    match wire::parse_message(bytes, Some(v)) {
        Ok(m) => Ok((m, None)),
        Err(e) => {
            let versioned = wire::split_packet(bytes)
                .is_ok_and(|p| p.id == wire::NAT_FRAMEOFDATA || p.id == wire::NAT_MODELDEF);
            if !versioned {
                return Err(e.into());
            }
            match wire::parse_message(bytes, None) {
                Ok(m) => Ok((m, Some(v))),
                Err(_) => Err(anyhow::Error::new(e).context(format!("as bitstream {v}"))),
            }
        }
    }
}

fn message_json(message: &Message, names: &HashMap<i32, String>) -> String {
    use serde_json::json;
    let value = match message {
        Message::Frame { frame, .. } => return frame_json(frame, names),
        Message::ServerInfo(info) => server_info_json(info),
        Message::ModelDef {
            defs,
            version,
            inferred,
        } => model_defs_json(defs, *version, *inferred),
        Message::Connect(s) | Message::Discovery(s) => json!({
            "message": if matches!(message, Message::Connect(_)) { "connect" } else { "discovery" },
            "app": s.app_name,
            "app_version": wire::version_string(s.app_version),
            "natnet_version": wire::version_string(s.natnet_version),
            "requested_bitstream": s.options.map(|o| wire::version_string(o.bitstream)),
        }),
        Message::Request(c) => json!({"message": "request", "command": c}),
        Message::Response(r) => match r {
            wire::Response::Value(_) => json!({
                "message": "response",
                "i32": r.as_i32(),
                "f32": r.as_f32(),
            }),
            wire::Response::Text(t) => json!({"message": "response", "text": t}),
        },
        Message::MessageString(t) => json!({"message": "message_string", "text": t}),
        Message::EchoRequest(c) => json!({"message": "echo_request", "client": c}),
        Message::EchoResponse {
            client,
            server_ticks,
        } => json!({"message": "echo_response", "client": client, "server_ticks": server_ticks}),
        Message::Unknown { id, len } => json!({"message": "unknown", "id": id, "len": len}),
        other => json!({"message": simple_name(other)}),
    };
    value.to_string()
}

fn simple_name(message: &Message) -> &'static str {
    match message {
        Message::RequestModelDef => "request_modeldef",
        Message::RequestFrame => "request_frame",
        Message::Disconnect => "disconnect",
        Message::KeepAlive => "keepalive",
        Message::DisconnectByTimeout => "disconnect_by_timeout",
        Message::UnrecognizedRequest => "unrecognized_request",
        _ => "other",
    }
}

fn server_info_json(info: &ServerInfo) -> serde_json::Value {
    let c = info.connection;
    serde_json::json!({
        "message": "server_info",
        "app": info.app_name,
        "app_version": wire::version_string(info.app_version),
        "natnet_version": wire::version_string(info.natnet_version),
        "clock_hz": c.map(|c| c.clock_hz),
        "data_port": c.map(|c| c.data_port),
        "multicast": c.map(|c| c.multicast),
        "multicast_group": c.map(|c| c.multicast_group.to_string()),
    })
}

fn model_defs_json(defs: &ModelDefs, version: Version, inferred: bool) -> serde_json::Value {
    use serde_json::json;
    let mut rigid_bodies = Vec::new();
    let mut marker_sets = Vec::new();
    let mut skeletons = Vec::new();
    let mut cameras = Vec::new();
    let mut others = Vec::new();
    for d in &defs.descriptions {
        match d {
            DataDescription::RigidBody(rb) => rigid_bodies.push(json!({
                "id": rb.id, "name": rb.name, "parent": rb.parent_id, "markers": rb.markers.len(),
            })),
            DataDescription::MarkerSet(m) => {
                marker_sets.push(json!({"name": m.name, "markers": m.markers.len()}))
            }
            DataDescription::Skeleton(s) => {
                skeletons.push(json!({"id": s.id, "name": s.name, "bones": s.bones.len()}))
            }
            DataDescription::Camera(c) => {
                cameras.push(json!({"name": c.name, "p": c.position, "q": c.orientation}))
            }
            DataDescription::ForcePlate(p) => {
                others.push(json!({"type": "force_plate", "id": p.id, "serial": p.serial}))
            }
            DataDescription::Device(dev) => {
                others.push(json!({"type": "device", "id": dev.id, "name": dev.name}))
            }
            DataDescription::Asset(a) => others.push(json!({
                "type": "asset", "id": a.id, "name": a.name, "rigid_bodies": a.rigid_bodies.len(),
            })),
            DataDescription::Unknown { kind, body } => {
                others.push(json!({"type": kind, "bytes": body.len()}))
            }
        }
    }
    json!({
        "message": "model_def",
        "version": if inferred { wire::model_defs_layout(version).to_string() } else { version.to_string() },
        "inferred": inferred,
        "datasets": defs.descriptions.len(),
        "rigid_bodies": rigid_bodies,
        "marker_sets": marker_sets,
        "skeletons": skeletons,
        "cameras": cameras,
        "others": others,
    })
}

fn message_text(message: &Message, names: &HashMap<i32, String>) -> String {
    match message {
        Message::Frame {
            frame,
            version,
            inferred,
        } => frame_text(frame, names, None, &frame_origin(*version, *inferred)),
        Message::ServerInfo(info) => {
            let mut s = format!(
                "server info: {} {}, NatNet {}",
                info.app_name,
                wire::version_string(info.app_version),
                wire::version_string(info.natnet_version)
            );
            match info.connection {
                Some(c) => s.push_str(&format!(
                    ", clock {} Hz, data port {}, {} {}",
                    c.clock_hz,
                    c.data_port,
                    if c.multicast { "multicast" } else { "unicast" },
                    c.multicast_group
                )),
                None => s.push_str(" (pre-3.0 form: no clock, port or multicast fields)"),
            }
            s
        }
        Message::ModelDef {
            defs,
            version,
            inferred,
        } => {
            let parts: Vec<String> = defs
                .descriptions
                .iter()
                .map(|d| match d {
                    DataDescription::RigidBody(rb) => format!(
                        "rigid body {} \"{}\" ({} markers)",
                        rb.id,
                        rb.name,
                        rb.markers.len()
                    ),
                    DataDescription::MarkerSet(m) => {
                        format!("marker set \"{}\" ({} markers)", m.name, m.markers.len())
                    }
                    DataDescription::Skeleton(sk) => {
                        format!(
                            "skeleton {} \"{}\" ({} bones)",
                            sk.id,
                            sk.name,
                            sk.bones.len()
                        )
                    }
                    DataDescription::Camera(c) => format!("camera \"{}\"", c.name),
                    DataDescription::ForcePlate(p) => format!("force plate {}", p.id),
                    DataDescription::Device(dev) => format!("device {} \"{}\"", dev.id, dev.name),
                    DataDescription::Asset(a) => format!("asset {} \"{}\"", a.id, a.name),
                    DataDescription::Unknown { kind, body } => {
                        format!("unknown type {kind} ({} bytes)", body.len())
                    }
                })
                .collect();
            format!(
                "model definitions ({}), {} datasets: {}",
                if *inferred {
                    format!(
                        "NatNet {} layout, inferred",
                        wire::model_defs_layout(*version)
                    )
                } else {
                    format!("NatNet {version}")
                },
                defs.descriptions.len(),
                parts.join("; ")
            )
        }
        Message::Connect(s) | Message::Discovery(s) => format!(
            "{}: {} {}, NatNet {}",
            if matches!(message, Message::Connect(_)) {
                "connect"
            } else {
                "discovery"
            },
            s.app_name,
            wire::version_string(s.app_version),
            wire::version_string(s.natnet_version)
        ),
        other => message_json(other, names),
    }
}

fn calibrate(args: CalibrateArgs) -> anyhow::Result<()> {
    use crate::backend::{Clock, PoseSource};
    let world_from_base = super::calibrate::parse_at(&args.at)
        .map_err(anyhow::Error::msg)
        .context("--at")?;
    let plan = crate::config::load(&args.config)?;
    let system = &plan.system;
    let crate::config::LocalisationPlan::NatNet(natnet) = &plan.backends.localisation else {
        anyhow::bail!(
            "{}: [localisation] source is not \"natnet\": calibration samples the bases through Motive",
            args.config.display()
        );
    };
    let unit = system
        .units
        .iter()
        .find(|u| u.id == args.unit)
        .with_context(|| format!("no unit `{}` in {}", args.unit, args.config.display()))?;
    let base = unit
        .base
        .with_context(|| format!("unit `{}` has no base to calibrate", args.unit))?;
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        anyhow::bail!("--seconds must be between 0 and 600");
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let clock = Clock::start();
    let mut poses = super::NatNetPoses::start(rt.handle(), natnet, clock)?;
    let mut out = vec![None; system.m()];
    let mut samples = Vec::new();
    let mut last_stamp = f64::NEG_INFINITY;
    eprintln!(
        "sampling {} for {} s; keep the robot still",
        system.bases[base].id, args.seconds
    );
    while clock.now() < args.seconds {
        std::thread::sleep(Duration::from_millis(5));
        poses.poses(clock.now(), &mut out);
        if let Some(s) = out[base]
            && s.stamp > last_stamp
        {
            last_stamp = s.stamp;
            samples.push(s.pose);
        }
    }
    let c = super::calibrate::calibrate(&world_from_base, &samples).with_context(|| {
        format!(
            "no valid pose of {}'s rigid body arrived ({}): check `coop-teleop natnet listen --config {}`",
            args.unit,
            poses.link(clock.now()).detail,
            args.config.display()
        )
    })?;
    eprintln!(
        "{} samples, position spread {:.2} mm, orientation spread {:.2} deg",
        c.samples,
        c.position_spread * 1e3,
        c.angle_spread.to_degrees()
    );
    if c.position_spread > 0.005 {
        eprintln!(
            "warning: the body moved during sampling (spread over 5 mm); repeat with the robot still"
        );
    }
    println!("{}", super::calibrate::config_line(&c));
    Ok(())
}

fn discover(args: DiscoverArgs) -> anyhow::Result<()> {
    if !(args.wait.is_finite() && args.wait > 0.0 && args.wait <= 60.0) {
        anyhow::bail!("--wait must be between 0 and 60 seconds");
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let found = rt.block_on(super::discover::discover(
        args.local,
        args.to,
        Duration::from_secs_f64(args.wait),
    ))?;
    if found.is_empty() {
        anyhow::bail!(
            "no Motive answered a discovery sent to {} within {} s: check that streaming is on in Motive, \
             that this machine is on the mocap network (--local), and that UDP port 1510 is not firewalled",
            args.to,
            args.wait
        );
    }
    for f in &found {
        let i = &f.info;
        if args.json {
            let mut v = server_info_json(i);
            v["address"] = serde_json::Value::from(f.addr.ip().to_string());
            println!("{v}");
        } else {
            let conn = i
                .connection
                .map(|c| {
                    format!(
                        ", data port {}, {} {}",
                        c.data_port,
                        if c.multicast { "multicast" } else { "unicast" },
                        c.multicast_group
                    )
                })
                .unwrap_or_default();
            println!(
                "{}  {} {} streaming NatNet {}{conn}",
                f.addr.ip(),
                i.app_name,
                wire::version_string(i.app_version),
                wire::version_string(i.natnet_version)
            );
        }
    }
    Ok(())
}
