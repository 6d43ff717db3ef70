//! Every rule a config must satisfy, in one place: value ranges of each section, the shape of
//! each unit, each robot's rosbridge section, and the coherence of the whole (which back end
//! drives and localises which part). [`validate`] lists every problem it finds, so one run of
//! `check-config` shows them all; [`super::plan`] builds only from a config with none.

use super::error::{ConfigIssue, FieldPath};
use super::file::Config;
use super::localisation::{LocalisationSource, NatNetConfig, Transport};
use super::unit::{
    ArmConfig, BaseConfig, CmdVelType, GripperConfig, GripperMsgType, GripperStateType,
    LocaliseFrom, RosbridgeConfig, UnitConfig,
};
use crate::system::MAX_PARTS;
use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};

/// Every problem of `config`, in file order as far as possible; empty when it is valid. Files
/// the config names (a rosbridge `ca_file`) are read relative to `dir`, the config file's folder.
pub(crate) fn validate(config: &Config, dir: &Path) -> Vec<ConfigIssue> {
    let mut c = Checks {
        dir: dir.to_path_buf(),
        ..Checks::default()
    };
    control(config, &mut c);
    server(config, &mut c);
    foxglove(config, &mut c);
    localisation(config, &mut c);
    c.numbers(&[(
        &["gamepad", "deadzone"],
        config.gamepad.deadzone,
        Rule::UpTo(0.9),
        "",
    )]);
    units(config, &mut c);
    c.issues
}

/// The problems of one robot's `[unit.rosbridge]` section for a unit with `parts`, with paths
/// relative to the unit (`rosbridge.cmd_vel_topic`); a relative `ca_file` is read from the
/// current folder.
pub(crate) fn rosbridge(
    unit_id: &str,
    parts: RobotParts,
    section: &RosbridgeConfig,
) -> Vec<ConfigIssue> {
    let mut c = Checks::default();
    let mut u = c.unit(None, unit_id);
    rosbridge_section(&mut u, parts, section);
    c.issues
}

/// Where a config's file names point: `name` as it is if absolute, else inside `dir`.
pub(crate) fn resolve(dir: &Path, name: &Path) -> PathBuf {
    if name.is_absolute() || dir.as_os_str().is_empty() {
        name.to_path_buf()
    } else {
        dir.join(name)
    }
}

/// Which parts the unit of a rosbridge section has: decides the topics it needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RobotParts {
    /// The unit has a mobile base (needs `cmd_vel_topic`).
    pub base: bool,
    /// The unit has an arm (needs `ee_target_topic` and `ee_pose_topic`).
    pub arm: bool,
}

impl RobotParts {
    /// The parts of a configured unit.
    pub fn of(unit: &UnitConfig) -> Self {
        RobotParts {
            base: unit.base.is_some(),
            arm: unit.arm.is_some(),
        }
    }
}

/// The problems of a `[localisation.natnet]` section (paths `localisation.natnet.<field>`).
pub(crate) fn natnet(natnet: &NatNetConfig) -> Vec<ConfigIssue> {
    let mut c = Checks::default();
    natnet_section(natnet, &mut c);
    c.issues
}

/// Collects issues.
#[derive(Default)]
struct Checks {
    issues: Vec<ConfigIssue>,
    /// The folder relative file names are read from.
    dir: PathBuf,
}

impl Checks {
    /// An issue at a top-level path when `ok` is false.
    fn check(&mut self, keys: &[&str], ok: bool, message: &str) {
        if !ok {
            self.issue(keys, message.to_string());
        }
    }

    /// An issue at a top-level path.
    fn issue(&mut self, keys: &[&str], message: String) {
        self.issues.push(ConfigIssue {
            path: FieldPath::keys(keys),
            unit: None,
            message,
        });
    }

    /// Issues of the `index`-th unit (`None`: a section checked on its own, paths relative to
    /// the unit).
    fn unit<'a>(&'a mut self, index: Option<usize>, name: &str) -> UnitChecks<'a> {
        UnitChecks {
            checks: self,
            index,
            name: name.to_string(),
        }
    }
}

/// Issues of one unit.
struct UnitChecks<'a> {
    checks: &'a mut Checks,
    index: Option<usize>,
    name: String,
}

impl UnitChecks<'_> {
    fn issue(&mut self, keys: &[&str], message: String) {
        let path = match self.index {
            Some(i) => FieldPath::unit(i, keys),
            None => FieldPath::keys(keys),
        };
        self.checks.issues.push(ConfigIssue {
            path,
            unit: Some(self.name.clone()),
            message,
        });
    }

    fn check(&mut self, keys: &[&str], ok: bool, message: impl FnOnce() -> String) {
        if !ok {
            self.issue(keys, message());
        }
    }
}

fn pos(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

fn within(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && (lo..=hi).contains(&v)
}

/// A numeric rule, and the message that says it.
#[derive(Clone, Copy, Debug)]
enum Rule {
    /// `lo <= v <= hi`.
    Between(f64, f64),
    /// `0 < v <= max`.
    Positive(f64),
    /// `0 <= v <= max`.
    UpTo(f64),
}

impl Rule {
    fn holds(self, v: f64) -> bool {
        match self {
            Rule::Between(lo, hi) => within(v, lo, hi),
            Rule::Positive(max) => pos(v) && v <= max,
            Rule::UpTo(max) => within(v, 0.0, max),
        }
    }

    fn message(self, unit: &str) -> String {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        match self {
            Rule::Between(lo, hi) => format!("must be between {lo} and {hi}{unit}"),
            Rule::Positive(max) => format!("must be > 0 and <= {max}{unit}"),
            Rule::UpTo(max) => format!("must be >= 0 and <= {max}{unit}"),
        }
    }
}

impl Checks {
    /// Checks each `(path, value, rule, unit)`.
    fn numbers(&mut self, rules: &[(&[&str], f64, Rule, &str)]) {
        for (keys, v, rule, unit) in rules {
            if !rule.holds(*v) {
                self.issue(keys, rule.message(unit));
            }
        }
    }
}

fn control(config: &Config, c: &mut Checks) {
    let k = &config.control;
    let (s, f, l) = (&k.speeds, &k.follower, &k.limits);
    let speed = Rule::UpTo(10.0);
    let gain = Rule::UpTo(100.0);
    let fraction = Rule::UpTo(0.9);
    c.numbers(&[
        (
            &["control", "rate_hz"],
            k.rate_hz,
            Rule::Between(1.0, 1000.0),
            "Hz",
        ),
        (
            &["control", "watchdog_s"],
            k.watchdog_s,
            Rule::Positive(5.0),
            "seconds",
        ),
        (
            &["control", "localisation_timeout_s"],
            k.localisation_timeout_s,
            Rule::Positive(5.0),
            "seconds",
        ),
        (
            &["control", "reach_lookahead_s"],
            k.reach_lookahead_s,
            Rule::UpTo(5.0),
            "seconds",
        ),
        (
            &["control", "speeds", "arm_linear"],
            s.arm_linear,
            speed,
            "m/s",
        ),
        (
            &["control", "speeds", "arm_angular"],
            s.arm_angular,
            speed,
            "rad/s",
        ),
        (
            &["control", "speeds", "object_linear"],
            s.object_linear,
            speed,
            "m/s",
        ),
        (
            &["control", "speeds", "object_angular"],
            s.object_angular,
            speed,
            "rad/s",
        ),
        (
            &["control", "speeds", "base_linear"],
            s.base_linear,
            speed,
            "m/s",
        ),
        (
            &["control", "speeds", "base_angular"],
            s.base_angular,
            speed,
            "rad/s",
        ),
        (&["control", "follower", "kp"], f.kp, gain, "1/s"),
        (&["control", "follower", "ki"], f.ki, gain, "1/s²"),
        (&["control", "follower", "kp_yaw"], f.kp_yaw, gain, "1/s"),
        (&["control", "follower", "ki_yaw"], f.ki_yaw, gain, "1/s²"),
        (
            &["control", "follower", "integral_limit"],
            f.integral_limit,
            gain,
            "m/s",
        ),
        (
            &["control", "follower", "unicycle_ky"],
            f.unicycle_ky,
            gain,
            "",
        ),
        (
            &["control", "follower", "unicycle_ktheta"],
            f.unicycle_ktheta,
            gain,
            "",
        ),
        (
            &["control", "follower", "deadband_m"],
            f.deadband_m,
            Rule::UpTo(0.1),
            "m",
        ),
        (
            &["control", "follower", "deadband_rad"],
            f.deadband_rad,
            Rule::UpTo(0.2),
            "rad",
        ),
        (
            &["control", "limits", "reach_floor_m"],
            l.reach_floor_m,
            Rule::UpTo(0.1),
            "m",
        ),
        (
            &["control", "limits", "reach_soft_m"],
            l.reach_soft_m,
            Rule::UpTo(0.5),
            "m",
        ),
        (
            &["control", "limits", "arm_speed_headroom"],
            l.arm_speed_headroom,
            fraction,
            "",
        ),
        (
            &["control", "limits", "follower_headroom"],
            l.follower_headroom,
            fraction,
            "",
        ),
        (
            &["control", "limits", "arm_lag_slow_m"],
            l.arm_lag_slow_m,
            Rule::Positive(0.5),
            "m",
        ),
        (
            &["control", "strain", "warn_m"],
            k.strain.warn_m,
            Rule::Positive(0.5),
            "m",
        ),
    ]);
    if !(l.arm_lag_stop_m.is_finite()
        && l.arm_lag_stop_m > l.arm_lag_slow_m
        && l.arm_lag_stop_m <= 1.0)
    {
        c.issue(
            &["control", "limits", "arm_lag_stop_m"],
            format!(
                "must be above arm_lag_slow_m ({}) and <= 1 m",
                l.arm_lag_slow_m
            ),
        );
    }
    let st = &k.strain;
    if !(st.freeze_m.is_finite() && st.freeze_m > st.warn_m && st.freeze_m <= 0.5) {
        c.issue(
            &["control", "strain", "freeze_m"],
            format!(
                "must be above warn_m ({}) and <= 0.5 m: the guard warns before it freezes",
                st.warn_m
            ),
        );
    }
}

fn server(config: &Config, c: &mut Checks) {
    let s = &config.server;
    c.numbers(&[
        (
            &["server", "broadcast_hz"],
            s.broadcast_hz,
            Rule::Between(1.0, 200.0),
            "Hz",
        ),
        (
            &["server", "command_rate_hz"],
            s.command_rate_hz,
            Rule::Between(10.0, 200.0),
            "Hz",
        ),
    ]);
    c.check(
        &["server", "client_queue"],
        (1..=1024).contains(&s.client_queue),
        "must be 1 to 1024 messages",
    );
    c.check(
        &["server", "max_message_bytes"],
        (256..=1 << 20).contains(&s.max_message_bytes),
        "must be 256 to 1048576 bytes",
    );
    c.check(
        &["server", "max_messages_per_s"],
        s.max_messages_per_s >= 10,
        "must be at least 10",
    );
    c.check(
        &["record", "dir"],
        !config.record.dir.trim().is_empty(),
        "must name a directory",
    );
    c.check(
        &["server", "max_connections"],
        (8..=65536).contains(&s.max_connections),
        "must be 8 to 65536 connections",
    );
    c.check(
        &["server", "max_observers"],
        s.max_observers >= 1 && s.max_observers + 8 <= s.max_connections.max(8),
        "must be at least 1 and at most max_connections - 8 (room for the operator and /healthz)",
    );
    for (i, h) in s.allowed_hosts.iter().enumerate() {
        let ok = !h.is_empty()
            && h.len() <= 253
            && h.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.');
        if !ok {
            c.issue(
                &["server", "allowed_hosts"],
                format!("entry {i} `{h}` must be a host name (letters, digits, '-', '.'), without port or scheme"),
            );
        }
    }
    origins(&s.allowed_origins, &["server", "allowed_origins"], c);
    c.check(
        &["server", "bind"],
        s.bind.parse::<std::net::SocketAddr>().is_ok(),
        "must be an address with a port, e.g. \"127.0.0.1:8080\" or \"0.0.0.0:8080\"",
    );
    if !within(s.command_rate_hz, 10.0, 200.0) {
        return;
    }
    if f64::from(s.max_messages_per_s) < 2.0 * s.command_rate_hz {
        c.issue(
            &["server", "max_messages_per_s"],
            format!(
                "must be at least twice command_rate_hz ({} Hz): a console's own commands would be rate limited",
                s.command_rate_hz
            ),
        );
    }
    let watchdog = config.control.watchdog_s;
    if pos(watchdog) && watchdog * s.command_rate_hz < 3.0 {
        c.issue(
            &["control", "watchdog_s"],
            format!(
                "{watchdog} s is under three command periods at server.command_rate_hz = {} Hz: one late command would trip it",
                s.command_rate_hz
            ),
        );
    }
}

/// Each entry must be an origin: `http[s]://host[:port]`, no path.
fn origins(list: &[String], keys: &[&str], c: &mut Checks) {
    for (i, o) in list.iter().enumerate() {
        let rest = o
            .strip_prefix("http://")
            .or_else(|| o.strip_prefix("https://"));
        let ok = rest.is_some_and(|r| !r.is_empty() && !r.contains('/'));
        if !ok {
            c.issue(
                keys,
                format!("entry {i} `{o}` must be an origin: http:// or https://, a host, an optional :port, no path"),
            );
        }
    }
}

/// `[foxglove]`.
fn foxglove(config: &Config, c: &mut Checks) {
    let f = &config.foxglove;
    if let Some(bind) = &f.bind {
        c.check(
            &["foxglove", "bind"],
            bind.parse::<std::net::SocketAddr>().is_ok(),
            "must be an address with a port, e.g. \"127.0.0.1:8765\"",
        );
    }
    c.numbers(&[(
        &["foxglove", "rate_hz"],
        f.rate_hz,
        Rule::Between(1.0, 250.0),
        "Hz",
    )]);
    c.check(
        &["foxglove", "max_clients"],
        (1..=64).contains(&f.max_clients),
        "must be 1 to 64 clients",
    );
    origins(&f.allowed_origins, &["foxglove", "allowed_origins"], c);
}

fn localisation(config: &Config, c: &mut Checks) {
    let m = &config.localisation.simulator;
    let f = &config.localisation.filter;
    let noise = Rule::Positive(100.0);
    c.numbers(&[
        (
            &["localisation", "simulator", "rate_hz"],
            m.rate_hz,
            Rule::Between(1.0, 1000.0),
            "Hz",
        ),
        (
            &["localisation", "simulator", "noise_position_m"],
            m.noise_position_m,
            Rule::UpTo(0.5),
            "m",
        ),
        (
            &["localisation", "simulator", "noise_angle_rad"],
            m.noise_angle_rad,
            Rule::UpTo(0.5),
            "rad",
        ),
        (
            &["localisation", "simulator", "latency_s"],
            m.latency_s,
            Rule::UpTo(1.0),
            "s",
        ),
        (
            &["localisation", "simulator", "dropout_probability"],
            m.dropout_probability,
            Rule::UpTo(1.0),
            "(a probability)",
        ),
        (
            &["localisation", "filter", "position_noise_m"],
            f.position_noise_m,
            Rule::Positive(0.5),
            "m",
        ),
        (
            &["localisation", "filter", "angle_noise_rad"],
            f.angle_noise_rad,
            Rule::Positive(0.5),
            "rad",
        ),
        (
            &["localisation", "filter", "acceleration_noise"],
            f.acceleration_noise,
            noise,
            "",
        ),
        (
            &["localisation", "filter", "yaw_acceleration_noise"],
            f.yaw_acceleration_noise,
            noise,
            "",
        ),
        (
            &["localisation", "filter", "tilt_acceleration_noise"],
            f.tilt_acceleration_noise,
            noise,
            "",
        ),
        (
            &["localisation", "filter", "initial_speed_sigma"],
            f.initial_speed_sigma,
            Rule::Positive(10.0),
            "m/s",
        ),
        (
            &["localisation", "filter", "reset_distance_m"],
            f.reset_distance_m,
            Rule::Positive(10.0),
            "m",
        ),
        (
            &["localisation", "filter", "reset_angle_rad"],
            f.reset_angle_rad,
            Rule::Positive(std::f64::consts::PI),
            "rad",
        ),
        (
            &["localisation", "filter", "reset_gap_s"],
            f.reset_gap_s,
            Rule::Positive(10.0),
            "s",
        ),
        (
            &["localisation", "filter", "sway_noise"],
            f.sway_noise,
            Rule::UpTo(100.0),
            "",
        ),
        (
            &["localisation", "filter", "settle_s"],
            f.settle_s,
            Rule::UpTo(10.0),
            "s",
        ),
    ]);
    if config.localisation.source == LocalisationSource::Natnet {
        natnet_section(&config.localisation.natnet, c);
    }
}

fn natnet_section(n: &NatNetConfig, c: &mut Checks) {
    let key = |k| ["localisation", "natnet", k];
    c.check(
        &key("server"),
        !n.server.trim().is_empty(),
        "must name the Motive machine, e.g. \"192.168.0.5\"",
    );
    c.check(
        &key("local"),
        n.local.trim().parse::<Ipv4Addr>().is_ok(),
        "must be an IPv4 address of this machine, e.g. \"0.0.0.0\" or \"192.168.0.10\"",
    );
    if n.transport == Transport::Multicast {
        c.check(
            &key("multicast_group"),
            n.multicast_group
                .trim()
                .parse::<Ipv4Addr>()
                .is_ok_and(|a| a.is_multicast()),
            "must be an IPv4 multicast address (224.0.0.0 to 239.255.255.255); Motive's default is \"239.255.42.99\"",
        );
        c.check(
            &key("data_port"),
            n.data_port != 0,
            "must be a port, 1 to 65535",
        );
    }
    c.check(
        &key("command_port"),
        n.command_port != 0,
        "must be a port, 1 to 65535",
    );
    c.check(
        &key("keepalive_s"),
        within(n.keepalive_s, 0.05, 60.0),
        "must be 0.05 to 60 seconds",
    );
}

fn units(config: &Config, c: &mut Checks) {
    let source = config.localisation.source;
    let mut bodies: Vec<(String, String)> = Vec::new();
    for (ui, uc) in config.units.iter().enumerate() {
        let name = if uc.id.is_empty() {
            format!("#{ui}")
        } else {
            uc.id.clone()
        };
        let duplicate = config.units[..ui].iter().any(|u| u.id == uc.id);
        let mut u = c.unit(Some(ui), &name);
        u.check(&["id"], valid_id(&uc.id), || {
            format!(
                "id `{}` must be 1 to 32 letters, digits, `_` or `-`, starting with a letter",
                uc.id
            )
        });
        u.check(&["id"], !duplicate, || {
            format!("duplicate unit id `{}`", uc.id)
        });
        u.check(&[], uc.base.is_some() || uc.arm.is_some(), || {
            "a unit needs an `arm`, a `base`, or both".into()
        });
        if let Some(bc) = &uc.base {
            base(bc, &mut u);
        }
        if let Some(ac) = &uc.arm {
            arm(ac, uc.base.is_some(), &mut u);
        }
        if let Some(rb) = &uc.rosbridge {
            rosbridge_section(&mut u, RobotParts::of(uc), rb);
        }
        if let Some(g) = uc.arm.as_ref().and_then(|a| a.gripper.as_ref()) {
            gripper(g, uc.rosbridge.as_ref(), &mut u);
        }
        // Who localises this unit's base.
        if let Some(bc) = &uc.base {
            match (source, &uc.rosbridge) {
                (LocalisationSource::Simulator, Some(_)) => u.issue(
                    &["rosbridge"],
                    format!(
                        "[localisation] source = \"simulator\" cannot localise {}.base, which is \
                         a real robot (it has this rosbridge section): use source = \"natnet\" or \
                         \"ros\"",
                        uc.id
                    ),
                ),
                (LocalisationSource::Ros, None) => u.issue(
                    &["base"],
                    "localisation source is \"ros\", but this base's unit has no [unit.rosbridge] \
                     section to read its pose topic from"
                        .into(),
                ),
                (LocalisationSource::Ros, Some(rb))
                    if rb.localise_from == LocaliseFrom::PoseTopic && rb.pose_topic.is_none() =>
                {
                    u.issue(
                        &["rosbridge", "pose_topic"],
                        "required with localisation source \"ros\": the world-frame PoseStamped \
                         topic of this base (e.g. from mocap4ros2 or vrpn_mocap); or localise it \
                         from its odometry (it drifts) with localise_from = \"odometry\", \
                         odom_topic and odom_start"
                            .into(),
                    )
                }
                (LocalisationSource::Natnet, Some(rb))
                    if rb.localise_from == LocaliseFrom::Odometry =>
                {
                    u.issue(
                        &["rosbridge", "localise_from"],
                        "odometry localises a base only with [localisation] source = \"ros\" \
                         (the source is \"natnet\"): set source = \"ros\" or remove this"
                            .into(),
                    )
                }
                (LocalisationSource::Natnet, _) => {
                    let body = match (bc.rigid_body_id, &bc.rigid_body) {
                        (Some(id), _) => format!("rigid body id {id}"),
                        (None, Some(n)) => format!("rigid body \"{n}\""),
                        (None, None) => format!("rigid body \"{}\"", uc.id),
                    };
                    if let Some((other, _)) = bodies.iter().find(|(_, b)| *b == body) {
                        u.issue(
                            &["base", "rigid_body"],
                            format!(
                                "{body} already tracks unit `{other}`'s base: each base needs its own rigid body"
                            ),
                        );
                    }
                    bodies.push((name.clone(), body));
                }
                _ => {}
            }
        }
    }
    let n_arms = config.units.iter().filter(|u| u.arm.is_some()).count();
    let n_bases = config.units.iter().filter(|u| u.base.is_some()).count();
    if n_arms < 2 {
        c.issue(
            &[],
            format!(
                "the system has {n_arms} arm(s); cooperative manipulation needs at least 2 (add `[unit.arm]` sections)"
            ),
        );
    }
    if n_arms > MAX_PARTS || n_bases > MAX_PARTS {
        c.issue(
            &[],
            format!(
                "the system has {n_arms} arms and {n_bases} bases; at most {MAX_PARTS} of each are supported"
            ),
        );
    }
}

fn valid_id(id: &str) -> bool {
    let mut chars = id.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && id.len() <= 32
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

fn base(bc: &BaseConfig, u: &mut UnitChecks<'_>) {
    for (k, arr) in [
        ("size", bc.size),
        ("max_velocity", bc.max_velocity),
        ("max_accel", bc.max_accel),
    ] {
        u.check(
            &["base", k],
            arr.iter().all(|v| within(*v, 0.0, 100.0)),
            || format!("all three values must be finite, >= 0 and <= 100 (got {arr:?})"),
        );
    }
    u.check(&["base", "size"], bc.size.iter().all(|v| *v > 0.0), || {
        "length, width and height must be > 0".into()
    });
    u.check(
        &["base", "max_velocity"],
        bc.max_velocity[0] > 0.0 && bc.max_velocity[2] > 0.0,
        || "forward and yaw limits must be > 0".into(),
    );
    u.check(
        &["base", "max_accel"],
        bc.max_accel[0] > 0.0 && bc.max_accel[2] > 0.0,
        || "forward and yaw limits must be > 0".into(),
    );
    u.check(
        &["base", "max_velocity"],
        !bc.kind.holonomic() || (bc.max_velocity[1] > 0.0 && bc.max_accel[1] > 0.0),
        || {
            format!(
                "a {:?} base moves sideways: its lateral speed and acceleration limits must be > 0",
                bc.kind
            )
        },
    );
    if let Err(e) = bc.base_from_body.to_iso() {
        u.issue(&["base", "base_from_body"], e);
    }
    if let Some(name) = &bc.rigid_body {
        u.check(&["base", "rigid_body"], !name.trim().is_empty(), || {
            "must be the Motive rigid body's name (not empty)".into()
        });
    }
    if let Err(e) = bc.sim.initial.to_iso() {
        u.issue(&["base", "sim", "initial"], e);
    }
    let s = &bc.sim;
    for (k, v, max) in [
        ("time_constant_s", s.time_constant_s, 5.0),
        ("delay_s", s.delay_s, 2.0),
        ("gait_hz", s.gait_hz, 20.0),
        ("gait_sway_m", s.gait_sway_m, 0.5),
    ] {
        if let Some(v) = v {
            u.check(&["base", "sim", k], within(v, 0.0, max), || {
                format!("must be >= 0 and <= {max}")
            });
        }
    }
    if let Some(e) = s.speed_error {
        u.check(
            &["base", "sim", "speed_error"],
            e.is_finite() && e.abs() < 0.5,
            || "must be between -0.5 and 0.5".into(),
        );
    }
    let d = &bc.dynamics;
    if let Some(a) = d.max_decel {
        u.check(
            &["base", "dynamics", "max_decel"],
            a.iter().all(|v| pos(*v) && *v <= 100.0),
            || format!("all three values must be > 0 and <= 100 (got {a:?})"),
        );
    }
    for (k, v, max) in [
        ("delay_s", d.delay_s, 2.0),
        ("time_constant_s", d.time_constant_s, 5.0),
        ("speed_tolerance", d.speed_tolerance, 0.5),
        ("gait_sway_m", d.gait_sway_m, 0.5),
        ("gait_hz", d.gait_hz, 20.0),
    ] {
        if let Some(v) = v {
            u.check(&["base", "dynamics", k], within(v, 0.0, max), || {
                format!("must be >= 0 and <= {max}")
            });
        }
    }
}

fn arm(ac: &ArmConfig, on_base: bool, u: &mut UnitChecks<'_>) {
    match (on_base, &ac.base_from_mount, &ac.world_from_mount) {
        (true, Some(p), None) => {
            if let Err(e) = p.to_iso() {
                u.issue(&["arm", "base_from_mount"], e);
            }
        }
        (false, None, Some(p)) => {
            if let Err(e) = p.to_iso() {
                u.issue(&["arm", "world_from_mount"], e);
            }
        }
        (true, _, _) => u.issue(
            &["arm"],
            "an arm on a base needs `base_from_mount` (and no `world_from_mount`)".into(),
        ),
        (false, _, _) => u.issue(
            &["arm"],
            "a fixed arm (unit without a base) needs `world_from_mount` (and no `base_from_mount`)"
                .into(),
        ),
    }
    let r = &ac.reach;
    let reach = super::plan::reach(r);
    u.check(
        &["arm", "reach", "shoulder"],
        r.shoulder.iter().all(|v| v.is_finite()),
        || "must be finite".into(),
    );
    u.check(
        &["arm", "reach", "max_radius"],
        pos(reach.max_radius) && reach.max_radius <= 10.0,
        || format!("must be > 0 and <= 10 m (got {})", reach.max_radius),
    );
    u.check(
        &["arm", "reach", "min_radius"],
        nonneg(reach.min_radius) && reach.min_radius < reach.max_radius,
        || {
            format!(
                "must be >= 0 and less than max_radius {} (got {})",
                reach.max_radius, reach.min_radius
            )
        },
    );
    u.check(
        &["arm", "reach", "z_min"],
        reach.z_min.is_finite() && reach.z_max.is_finite() && reach.z_min < reach.z_max,
        || {
            format!(
                "z_min ({}) must be finite and below z_max ({})",
                reach.z_min, reach.z_max
            )
        },
    );
    u.check(
        &["arm", "max_speed"],
        pos(ac.max_speed) && ac.max_speed <= 10.0,
        || format!("must be > 0 and <= 10 m/s (got {})", ac.max_speed),
    );
    u.check(
        &["arm", "max_angular_speed"],
        pos(ac.max_angular_speed) && ac.max_angular_speed <= 20.0,
        || format!("must be > 0 and <= 20 rad/s (got {})", ac.max_angular_speed),
    );
    if let Some(dof) = ac.dof {
        u.check(&["arm", "dof"], (1..=20).contains(&dof), || {
            format!("must be 1 to 20 joints (got {dof})")
        });
    }
    u.check(
        &["arm", "sim", "time_constant_s"],
        pos(ac.sim.time_constant_s) && ac.sim.time_constant_s <= 5.0,
        || "must be > 0 and <= 5 s".into(),
    );
    if let Some(ee) = &ac.sim.initial_ee {
        match ee.to_iso() {
            Err(e) => u.issue(&["arm", "sim", "initial_ee"], e),
            Ok(mount_from_ee) => {
                let m = reach.margin(&mount_from_ee.translation.vector);
                u.check(&["arm", "sim", "initial_ee"], m >= 0.0, || {
                    format!(
                        "the initial end effector is {:.3} m outside the arm's reach",
                        -m
                    )
                });
            }
        }
    }
}

/// An arm's `[unit.arm.gripper]`: the simulator's keys for a simulated arm, the topic keys for
/// a rosbridge arm (`rb`), each checked for range and coherence.
fn gripper(g: &GripperConfig, rb: Option<&RosbridgeConfig>, u: &mut UnitChecks<'_>) {
    let key = |k: &'static str| ["arm", "gripper", k];
    let Some(rb) = rb else {
        let ros_only = [
            ("topic", g.topic.is_some()),
            ("type", g.msg_type.is_some()),
            ("open_m", g.open_m.is_some()),
            ("closed_m", g.closed_m.is_some()),
            ("max_effort", g.max_effort.is_some()),
            ("state_topic", g.state_topic.is_some()),
            ("state_type", g.state_type.is_some()),
            ("closed_below_m", g.closed_below_m.is_some()),
            ("open_above_m", g.open_above_m.is_some()),
        ];
        for (field, given) in ros_only {
            u.check(&key(field), !given, || {
                "only for an arm driven through rosbridge (this unit has no [unit.rosbridge]: \
                 its gripper is simulated, set close_time_s instead)"
                    .into()
            });
        }
        if let Some(t) = g.close_time_s {
            u.check(&key("close_time_s"), pos(t) && t <= 10.0, || {
                format!("must be > 0 and <= 10 seconds (got {t})")
            });
        }
        return;
    };
    for (field, given) in [
        ("close_time_s", g.close_time_s.is_some()),
        ("start_closed", g.start_closed.is_some()),
    ] {
        u.check(&key(field), !given, || {
            "only for a simulated gripper (this arm is driven through rosbridge)".into()
        });
    }
    let plan = super::plan::GripperPlan::of(g);
    match &g.topic {
        None => u.issue(
            &key("topic"),
            "required for a rosbridge arm: the gripper's command topic, e.g. \"/gripper/command\""
                .into(),
        ),
        Some(t) => {
            if let Err(e) = check_name(t, true) {
                u.issue(&key("topic"), e);
            }
        }
    }
    if let Some(t) = &g.state_topic {
        if let Err(e) = check_name(t, true) {
            u.issue(&key("state_topic"), e);
        } else if g.topic.as_ref() == Some(t) {
            u.issue(
                &key("state_topic"),
                format!(
                    "`{t}` is also the command `topic`; each topic carries one kind of message"
                ),
            );
        }
    }
    let others = section_topics(rb);
    for (field, topic) in [("topic", &g.topic), ("state_topic", &g.state_topic)] {
        let Some(topic) = topic else { continue };
        if let Some((other, _)) = others
            .iter()
            .find(|(_, t)| t.as_deref() == Some(topic.as_str()))
        {
            u.issue(
                &key(field),
                format!(
                    "`{topic}` is also rosbridge `{other}`; each topic carries one kind of message"
                ),
            );
        }
    }
    let uses_openings = plan.msg_type != GripperMsgType::Bool
        || (g.state_topic.is_some() && plan.state_type == GripperStateType::Float64);
    if uses_openings {
        for (field, v) in [("open_m", plan.open_m), ("closed_m", plan.closed_m)] {
            u.check(&key(field), within(v, 0.0, 1.0), || {
                format!("must be between 0 and 1 m (got {v})")
            });
        }
        u.check(&key("open_m"), plan.open_m > plan.closed_m, || {
            format!(
                "must be greater than closed_m ({}): the opening of an open gripper (got {})",
                plan.closed_m, plan.open_m
            )
        });
    } else {
        for (field, given) in [("open_m", g.open_m), ("closed_m", g.closed_m)] {
            u.check(&key(field), given.is_none(), || {
                "not used: a std_msgs/Bool gripper has no opening (true = closed)".into()
            });
        }
    }
    if plan.msg_type == GripperMsgType::GripperCommand {
        let e = plan.max_effort;
        u.check(&key("max_effort"), within(e, 0.0, 10_000.0), || {
            format!("must be between 0 and 10000 N (got {e})")
        });
    } else {
        u.check(&key("max_effort"), g.max_effort.is_none(), || {
            "only sent with type = \"gripper_command\" (control_msgs/GripperCommand)".into()
        });
    }
    let float_state = g.state_topic.is_some() && plan.state_type == GripperStateType::Float64;
    if float_state {
        let (lo, hi) = (plan.closed_below_m, plan.open_above_m);
        u.check(
            &key("closed_below_m"),
            lo.is_finite() && lo >= plan.closed_m && lo < hi,
            || {
                format!(
                    "must be at least closed_m ({}) and below open_above_m ({hi}) (got {lo})",
                    plan.closed_m
                )
            },
        );
        u.check(
            &key("open_above_m"),
            hi.is_finite() && hi <= plan.open_m,
            || format!("must be at most open_m ({}) (got {hi})", plan.open_m),
        );
    } else {
        for (field, given) in [
            ("closed_below_m", g.closed_below_m),
            ("open_above_m", g.open_above_m),
        ] {
            u.check(&key(field), given.is_none(), || {
                "only used with a float64 state_topic".into()
            });
        }
    }
    if g.state_topic.is_none() {
        u.check(&key("state_type"), g.state_type.is_none(), || {
            "only used with a state_topic: set it or remove this".into()
        });
    }
}

/// The topics of a `[unit.rosbridge]` section, by field name.
fn section_topics(rb: &RosbridgeConfig) -> [(&'static str, &Option<String>); 5] {
    [
        ("cmd_vel_topic", &rb.cmd_vel_topic),
        ("ee_target_topic", &rb.ee_target_topic),
        ("ee_pose_topic", &rb.ee_pose_topic),
        ("odom_topic", &rb.odom_topic),
        ("pose_topic", &rb.pose_topic),
    ]
}

fn rosbridge_section(u: &mut UnitChecks<'_>, parts: RobotParts, rb: &RosbridgeConfig) {
    let key = |k: &'static str| ["rosbridge", k];
    if let Err(e) = check_url(&rb.url) {
        u.issue(&key("url"), e);
    }
    if let Some(ca) = &rb.ca_file {
        if !rb.url.starts_with("wss://") {
            u.issue(
                &key("ca_file"),
                "a CA file is only used with a wss:// (TLS) url; remove it or use wss://".into(),
            );
        } else {
            let path = resolve(&u.checks.dir, ca);
            if let Err(e) = crate::config::tls::read_ca_file(&path) {
                u.issue(&key("ca_file"), e);
            }
        }
    }
    // Topics of a part: (field, topic, the unit has the part, part, example if required).
    let per_part = [
        (
            "cmd_vel_topic",
            &rb.cmd_vel_topic,
            parts.base,
            "base",
            Some("/cmd_vel"),
        ),
        (
            "ee_target_topic",
            &rb.ee_target_topic,
            parts.arm,
            "arm",
            Some("/ee_target"),
        ),
        (
            "ee_pose_topic",
            &rb.ee_pose_topic,
            parts.arm,
            "arm",
            Some("/ee_pose"),
        ),
        ("odom_topic", &rb.odom_topic, parts.base, "base", None),
        ("pose_topic", &rb.pose_topic, parts.base, "base", None),
    ];
    for (field, topic, has_part, part, required) in per_part {
        match (topic, has_part, required) {
            (None, true, Some(example)) => {
                let article = if part == "arm" { "an" } else { "a" };
                u.issue(
                    &key(field),
                    format!(
                        "required: the unit has {article} {part}; give its topic, e.g. \"{example}\""
                    ),
                )
            }
            (Some(_), false, _) => u.issue(
                &key(field),
                format!("the unit has no {part}; remove this topic"),
            ),
            _ => {}
        }
    }
    let topics = section_topics(rb);
    for (i, (field, topic)) in topics.iter().enumerate() {
        let Some(topic) = topic else { continue };
        if let Err(e) = check_name(topic, true) {
            u.issue(&key(field), e);
        } else if let Some((other, _)) = topics[..i]
            .iter()
            .find(|(_, t)| t.as_deref() == Some(topic.as_str()))
        {
            u.issue(
                &key(field),
                format!("`{topic}` is also `{other}`; each topic carries one kind of message"),
            );
        }
    }
    if let Some(frame) = &rb.mount_frame
        && let Err(e) = check_name(frame, false)
    {
        u.issue(&key("mount_frame"), e);
    }
    match (rb.cmd_vel_type, &rb.cmd_vel_frame) {
        (CmdVelType::TwistStamped, None) if parts.base => u.issue(
            &key("cmd_vel_frame"),
            "required with cmd_vel_type = \"twist_stamped\": the header frame_id the driver \
             expects of its velocity commands, e.g. \"base_link\""
                .into(),
        ),
        (CmdVelType::Twist, Some(_)) => u.issue(
            &key("cmd_vel_frame"),
            "only used with cmd_vel_type = \"twist_stamped\" (a geometry_msgs/Twist has no \
             header): set the type or remove this"
                .into(),
        ),
        (_, Some(frame)) => {
            if let Err(e) = check_name(frame, false) {
                u.issue(&key("cmd_vel_frame"), e);
            }
        }
        _ => {}
    }
    if rb.localise_from == LocaliseFrom::Odometry || rb.odom_start.is_some() {
        if !parts.base {
            u.issue(
                &key("localise_from"),
                "the unit has no base to localise; remove localise_from and odom_start".into(),
            );
        } else if rb.localise_from != LocaliseFrom::Odometry {
            u.issue(
                &key("odom_start"),
                "only used with localise_from = \"odometry\": set it or remove this".into(),
            );
        } else {
            if rb.odom_topic.is_none() {
                u.issue(
                    &key("odom_topic"),
                    "required with localise_from = \"odometry\": the base's nav_msgs/Odometry \
                     topic, e.g. \"/odom\""
                        .into(),
                );
            }
            match &rb.odom_start {
                None => u.issue(
                    &key("odom_start"),
                    "required with localise_from = \"odometry\": where the base stands in the \
                     world when its first odometry message arrives, e.g. \
                     { p = [0, 0, 0], rpy_deg = [0, 0, 0] }"
                        .into(),
                ),
                Some(p) => {
                    if let Err(e) = p.to_iso() {
                        u.issue(&key("odom_start"), e);
                    }
                }
            }
        }
    }
    let t = rb.feedback_timeout_s;
    if !(pos(t) && t <= 10.0) {
        u.issue(
            &key("feedback_timeout_s"),
            format!("must be > 0 and <= 10 seconds (got {t})"),
        );
    } else if f64::from(rb.throttle_ms) / 1000.0 >= t {
        u.issue(
            &key("throttle_ms"),
            format!(
                "{} ms throttles feedback below the feedback timeout ({t} s): the link would never be up",
                rb.throttle_ms
            ),
        );
    }
    let r = rb.publish_rate_hz;
    u.check(&key("publish_rate_hz"), within(r, 1.0, 1000.0), || {
        format!("must be between 1 and 1000 Hz (got {r})")
    });
    let (lo, hi) = (rb.reconnect_min_s, rb.reconnect_max_s);
    u.check(&key("reconnect_min_s"), pos(lo) && lo <= 60.0, || {
        format!("must be > 0 and <= 60 seconds (got {lo})")
    });
    u.check(
        &key("reconnect_max_s"),
        hi.is_finite() && hi >= lo && hi <= 600.0,
        || format!("must be at least reconnect_min_s ({lo}) and <= 600 seconds (got {hi})"),
    );
}

/// A `ws://host:port` or `wss://host:port` URL the client can dial.
fn check_url(url: &str) -> Result<(), String> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    if !url.starts_with("ws://") && !url.starts_with("wss://") {
        return Err(format!(
            "`{url}` must be a WebSocket URL such as \"ws://192.168.0.20:9090\" (or \
             \"wss://…\" for a bridge behind TLS)"
        ));
    }
    url.into_client_request()
        .map(|_| ())
        .map_err(|e| format!("`{url}` is not a valid URL: {e}"))
}

/// A ROS graph name (`topic`) or a frame id: letters, digits, `_`, `/` (and `~` for topics).
fn check_name(name: &str, topic: bool) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '/' || (topic && c == '~');
    match name.chars().find(|c| !ok(*c)) {
        Some(c) => Err(format!(
            "`{name}` contains {c:?}; use letters, digits, `_` and `/`"
        )),
        None => Ok(()),
    }
}
