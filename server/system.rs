//! The system model: units, their arms and bases, and the part ids that address them (DESIGN §1).
//!
//! Built once from a [`Config`] and validated; after that it is immutable and shared by every
//! module. Arms and bases are numbered in config order; those numbers are the bits of the target
//! sets in [`crate::modes`]. A part id is `<unit>.arm` or `<unit>.base`.

use crate::config::{
    ArmConfig, BaseConfig, BaseKind, Config, ConfigError, ConfigIssue, FieldPath, UnitConfig,
};
use crate::control::dynamics::BaseDynamics;
use crate::geometry::{BaseVelocity, Iso};
use nalgebra::Vector3;
use serde::Serialize;
use std::path::Path;

/// Largest number of arms, and of bases, a system may have (target sets are 64-bit masks).
pub const MAX_PARTS: usize = 64;

/// A validated system.
#[derive(Clone, Debug)]
pub struct System {
    /// Display name.
    pub name: String,
    /// Units in config order.
    pub units: Vec<Unit>,
    /// Arms, numbered in config order.
    pub arms: Vec<Arm>,
    /// Bases, numbered in config order.
    pub bases: Vec<Base>,
}

/// One unit of the system.
#[derive(Clone, Debug, Serialize)]
pub struct Unit {
    /// Stable id from the config.
    pub id: String,
    /// Human-readable description.
    pub label: String,
    /// Index of its arm, if any.
    pub arm: Option<usize>,
    /// Index of its base, if any.
    pub base: Option<usize>,
}

/// Where an arm is mounted.
#[derive(Clone, Debug)]
pub enum Mount {
    /// On a mobile base, at a fixed pose in the base frame.
    OnBase {
        /// Index of the base.
        base: usize,
        /// The mount frame in the base frame.
        base_from_mount: Iso,
    },
    /// Fixed in the world.
    Fixed {
        /// The mount frame in the world frame.
        world_from_mount: Iso,
    },
}

/// Reach model in the mount frame: a spherical shell about the shoulder cut by a height range.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Reach {
    /// Shoulder point, mount frame.
    pub shoulder: [f64; 3],
    /// Smallest shoulder-to-EE distance, metres.
    pub min_radius: f64,
    /// Largest shoulder-to-EE distance, metres.
    pub max_radius: f64,
    /// Lowest EE height, mount frame, metres.
    pub z_min: f64,
    /// Highest EE height, mount frame, metres.
    pub z_max: f64,
}

impl Reach {
    /// Signed distance of a mount-frame point to the reach boundary: positive inside, metres.
    pub fn margin(&self, p_mount: &Vector3<f64>) -> f64 {
        let s = Vector3::from(self.shoulder);
        let r = (p_mount - s).norm();
        (r - self.min_radius)
            .min(self.max_radius - r)
            .min(p_mount.z - self.z_min)
            .min(self.z_max - p_mount.z)
    }

    /// The nearest point inside the reach (alternating projections onto the shell and the slab;
    /// exact when only one constraint is active, within a micrometre otherwise).
    pub fn clamp(&self, p_mount: &Vector3<f64>) -> Vector3<f64> {
        self.clamp_inside(p_mount, 0.0)
    }

    /// The nearest point at least `inset` metres inside the reach (see [`Reach::clamp`]).
    pub fn clamp_inside(&self, p_mount: &Vector3<f64>, inset: f64) -> Vector3<f64> {
        // Aim a nanometre further in, so the clamped point is never outside by rounding.
        let inside = inset.max(0.0) + 1e-9;
        let s = Vector3::from(self.shoulder);
        let mut p = *p_mount;
        // A reach too small for the inset shrinks it to what fits.
        let inside = inside
            .min(0.5 * (self.max_radius - self.min_radius))
            .min(0.5 * (self.z_max - self.z_min))
            .max(0.0);
        for _ in 0..32 {
            if self.margin(&p) >= inside - 1e-9 {
                break;
            }
            p.z = p.z.clamp(self.z_min + inside, self.z_max - inside);
            let d = p - s;
            let r = d.norm();
            if r > self.max_radius - inside {
                p = s + d * ((self.max_radius - inside) / r);
            } else if r < self.min_radius + inside {
                let dir = if r > 1e-12 { d / r } else { Vector3::x() };
                p = s + dir * (self.min_radius + inside);
            }
        }
        p
    }
}

/// An arm.
#[derive(Clone, Debug)]
pub struct Arm {
    /// Index of its unit.
    pub unit: usize,
    /// Part id, `<unit>.arm`.
    pub id: String,
    /// Human-readable arm model.
    pub label: String,
    /// Where it is mounted.
    pub mount: Mount,
    /// Its reach in the mount frame.
    pub reach: Reach,
    /// Largest EE speed, m/s.
    pub max_speed: f64,
    /// Largest EE angular speed, rad/s.
    pub max_angular_speed: f64,
    /// Degrees of freedom (display only).
    pub dof: u32,
}

impl Arm {
    /// Its mount frame in the world: the config's pose for a fixed arm, else its base's pose
    /// (as `world_from_base` gives it, `None` when unknown) composed with `base_from_mount`.
    pub fn world_from_mount(
        &self,
        world_from_base: impl FnOnce(usize) -> Option<Iso>,
    ) -> Option<Iso> {
        match &self.mount {
            Mount::Fixed { world_from_mount } => Some(*world_from_mount),
            Mount::OnBase {
                base,
                base_from_mount,
            } => world_from_base(*base).map(|w| w * base_from_mount),
        }
    }

    /// The base it rides on, if any.
    pub fn base(&self) -> Option<usize> {
        match self.mount {
            Mount::OnBase { base, .. } => Some(base),
            Mount::Fixed { .. } => None,
        }
    }
}

/// A mobile base.
#[derive(Clone, Debug)]
pub struct Base {
    /// Index of its unit.
    pub unit: usize,
    /// Part id, `<unit>.base`.
    pub id: String,
    /// Kind (what it can do).
    pub kind: BaseKind,
    /// Box size for display, metres.
    pub size: [f64; 3],
    /// Largest velocity per axis (forward, lateral, yaw).
    pub max_velocity: BaseVelocity,
    /// Largest acceleration per axis.
    pub max_accel: BaseVelocity,
    /// Where the tracked rigid body sits on the base.
    pub base_from_body: Iso,
    /// How it responds to velocity commands.
    pub dynamics: BaseDynamics,
    /// Arms mounted on it.
    pub arms: Vec<usize>,
}

/// A part of a unit, the thing a mode targets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    /// Arm by index.
    Arm(usize),
    /// Base by index.
    Base(usize),
}

impl System {
    /// Reads, parses and validates a config file.
    pub fn load(file: &Path) -> Result<(Config, System), ConfigError> {
        let (config, text) = crate::config::read(file)?;
        let system = System::from_config(&config, file)
            .map_err(|issues| crate::config::invalid(file, &text, issues))?;
        Ok((config, system))
    }

    /// Parses and validates config text (`file` names it in errors).
    pub fn from_text(text: &str, file: &Path) -> Result<(Config, System), ConfigError> {
        let config = crate::config::parse(text, file)?;
        let system = System::from_config(&config, file)
            .map_err(|issues| crate::config::invalid(file, text, issues))?;
        Ok((config, system))
    }

    /// Validates a parsed config into a system, or lists every problem found.
    pub fn from_config(config: &Config, file: &Path) -> Result<System, Vec<ConfigIssue>> {
        let mut issues = Vec::new();
        validate_control(config, &mut issues);
        let mut units = Vec::new();
        let mut arms = Vec::new();
        let mut bases: Vec<Base> = Vec::new();
        for (ui, uc) in config.units.iter().enumerate() {
            let uname = unit_name(uc, ui);
            let mut issue = |keys: &[&str], message: String| {
                issues.push(ConfigIssue {
                    path: FieldPath::unit(ui, keys),
                    unit: Some(uname.clone()),
                    message,
                })
            };
            if !valid_id(&uc.id) {
                issue(
                    &["id"],
                    format!(
                        "id `{}` must be 1 to 32 letters, digits, `_` or `-`, starting with a letter",
                        uc.id
                    ),
                );
            }
            if units.iter().any(|u: &Unit| u.id == uc.id) {
                issue(&["id"], format!("duplicate unit id `{}`", uc.id));
            }
            if uc.base.is_none() && uc.arm.is_none() {
                issue(&[], "a unit needs an `arm`, a `base`, or both".into());
            }
            let base_index = uc.base.as_ref().map(|bc| {
                validate_base(bc, &mut issue);
                let b = build_base(ui, &uc.id, bc, uc.rosbridge.is_none());
                bases.push(b);
                bases.len() - 1
            });
            let arm_index = uc.arm.as_ref().and_then(|ac| {
                let arm = build_arm(ui, &uc.id, ac, base_index, &mut issue)?;
                arms.push(arm);
                Some(arms.len() - 1)
            });
            if let Some(rb) = &uc.rosbridge
                && let Err(e) = rb.validate(&uc.id, crate::ros::RobotParts::of(uc))
            {
                for i in e.issues {
                    let keys: &[&str] = if i.field == "rosbridge" {
                        &["rosbridge"]
                    } else {
                        &["rosbridge", i.field]
                    };
                    issue(keys, i.message);
                }
            }
            if let (Some(b), Some(a)) = (base_index, arm_index) {
                bases[b].arms.push(a);
            }
            units.push(Unit {
                id: uc.id.clone(),
                label: uc.label.clone().unwrap_or_else(|| uc.id.clone()),
                arm: arm_index,
                base: base_index,
            });
        }
        let n_arms = config.units.iter().filter(|u| u.arm.is_some()).count();
        if n_arms < 2 {
            issues.push(ConfigIssue {
                path: FieldPath::default(),
                unit: None,
                message: format!(
                    "the system has {n_arms} arm(s); cooperative manipulation needs at least 2 (add `[unit.arm]` sections)"
                ),
            });
        }
        if n_arms > MAX_PARTS || bases.len() > MAX_PARTS {
            issues.push(ConfigIssue {
                path: FieldPath::default(),
                unit: None,
                message: format!(
                    "the system has {n_arms} arms and {} bases; at most {MAX_PARTS} of each are supported",
                    bases.len()
                ),
            });
        }
        if issues.is_empty() {
            Ok(System {
                name: config
                    .name
                    .clone()
                    .unwrap_or_else(|| crate::config::default_name(file)),
                units,
                arms,
                bases,
            })
        } else {
            Err(issues)
        }
    }

    /// Number of arms (`n`).
    pub fn n(&self) -> usize {
        self.arms.len()
    }

    /// Number of bases (`m`).
    pub fn m(&self) -> usize {
        self.bases.len()
    }

    /// The id of a part.
    pub fn part_id(&self, part: Part) -> &str {
        match part {
            Part::Arm(i) => &self.arms[i].id,
            Part::Base(i) => &self.bases[i].id,
        }
    }

    /// Looks a part up by id (`husky.arm`).
    pub fn part(&self, id: &str) -> Option<Part> {
        let (unit, kind) = id.rsplit_once('.')?;
        let u = self.units.iter().find(|u| u.id == unit)?;
        match kind {
            "arm" => u.arm.map(Part::Arm),
            "base" => u.base.map(Part::Base),
            _ => None,
        }
    }

    /// The unit id of a base.
    pub fn base_unit_id(&self, base: usize) -> &str {
        &self.units[self.bases[base].unit].id
    }
}

fn unit_name(uc: &UnitConfig, index: usize) -> String {
    if uc.id.is_empty() {
        format!("#{index}")
    } else {
        uc.id.clone()
    }
}

fn valid_id(id: &str) -> bool {
    let mut chars = id.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && id.len() <= 32
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

fn validate_control(config: &Config, issues: &mut Vec<ConfigIssue>) {
    let c = &config.control;
    let mut check = |keys: &[&str], ok: bool, message: &str| {
        if !ok {
            issues.push(ConfigIssue {
                path: FieldPath::keys(keys),
                unit: None,
                message: message.into(),
            });
        }
    };
    let pos = |v: f64| v.is_finite() && v > 0.0;
    let nonneg = |v: f64| v.is_finite() && v >= 0.0;
    check(
        &["control", "rate_hz"],
        c.rate_hz.is_finite() && (1.0..=1000.0).contains(&c.rate_hz),
        "must be between 1 and 1000 Hz",
    );
    check(
        &["control", "watchdog_s"],
        pos(c.watchdog_s) && c.watchdog_s <= 5.0,
        "must be > 0 and <= 5 seconds",
    );
    check(
        &["control", "localisation_timeout_s"],
        pos(c.localisation_timeout_s) && c.localisation_timeout_s <= 5.0,
        "must be > 0 and <= 5 seconds",
    );
    check(
        &["control", "reach_lookahead_s"],
        nonneg(c.reach_lookahead_s) && c.reach_lookahead_s <= 5.0,
        "must be >= 0 and <= 5 seconds",
    );
    let s = &c.speeds;
    for (k, v) in [
        ("arm_linear", s.arm_linear),
        ("arm_angular", s.arm_angular),
        ("object_linear", s.object_linear),
        ("object_angular", s.object_angular),
        ("base_linear", s.base_linear),
        ("base_angular", s.base_angular),
    ] {
        check(
            &["control", "speeds", k],
            nonneg(v) && v <= 10.0,
            "must be >= 0 and <= 10 (m/s or rad/s)",
        );
    }
    let f = &c.follower;
    for (k, v) in [
        ("kp", f.kp),
        ("ki", f.ki),
        ("kp_yaw", f.kp_yaw),
        ("ki_yaw", f.ki_yaw),
        ("integral_limit", f.integral_limit),
        ("unicycle_ky", f.unicycle_ky),
        ("unicycle_ktheta", f.unicycle_ktheta),
    ] {
        check(
            &["control", "follower", k],
            nonneg(v) && v <= 100.0,
            "must be >= 0 and <= 100",
        );
    }
    let sv = &config.server;
    check(
        &["server", "broadcast_hz"],
        sv.broadcast_hz.is_finite() && (1.0..=200.0).contains(&sv.broadcast_hz),
        "must be between 1 and 200 Hz",
    );
    check(
        &["server", "client_queue"],
        (1..=1024).contains(&sv.client_queue),
        "must be 1 to 1024 messages",
    );
    check(
        &["server", "max_message_bytes"],
        (256..=1 << 20).contains(&sv.max_message_bytes),
        "must be 256 to 1048576 bytes",
    );
    check(
        &["server", "max_messages_per_s"],
        sv.max_messages_per_s >= 10,
        "must be at least 10",
    );
    check(
        &["server", "bind"],
        sv.bind.parse::<std::net::SocketAddr>().is_ok(),
        "must be an address with a port, e.g. \"127.0.0.1:8080\" or \"0.0.0.0:8080\"",
    );
    let m = &config.localisation.simulator;
    check(
        &["localisation", "simulator", "rate_hz"],
        m.rate_hz.is_finite() && (1.0..=1000.0).contains(&m.rate_hz),
        "must be between 1 and 1000 Hz",
    );
    check(
        &["localisation", "simulator", "noise_position_m"],
        nonneg(m.noise_position_m) && m.noise_position_m < 0.5,
        "must be >= 0 and < 0.5 m",
    );
    check(
        &["localisation", "simulator", "noise_angle_rad"],
        nonneg(m.noise_angle_rad) && m.noise_angle_rad < 0.5,
        "must be >= 0 and < 0.5 rad",
    );
    check(
        &["localisation", "simulator", "latency_s"],
        nonneg(m.latency_s) && m.latency_s <= 1.0,
        "must be >= 0 and <= 1 s",
    );
    check(
        &["localisation", "simulator", "dropout_probability"],
        nonneg(m.dropout_probability) && m.dropout_probability <= 1.0,
        "must be a probability, 0 to 1",
    );
    check(
        &["gamepad", "deadzone"],
        nonneg(config.gamepad.deadzone) && config.gamepad.deadzone <= 0.9,
        "must be 0 to 0.9",
    );
}

fn validate_base(bc: &BaseConfig, issue: &mut impl FnMut(&[&str], String)) {
    for (k, arr) in [
        ("size", bc.size),
        ("max_velocity", bc.max_velocity),
        ("max_accel", bc.max_accel),
    ] {
        if !arr
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0 && *v <= 100.0)
        {
            issue(
                &["base", k],
                format!("all three values must be finite, >= 0 and <= 100 (got {arr:?})"),
            );
        }
    }
    if bc.size.iter().any(|v| *v <= 0.0) {
        issue(
            &["base", "size"],
            "length, width and height must be > 0".into(),
        );
    }
    if bc.max_velocity[0] <= 0.0 || bc.max_velocity[2] <= 0.0 {
        issue(
            &["base", "max_velocity"],
            "forward and yaw limits must be > 0".into(),
        );
    }
    if bc.max_accel[0] <= 0.0 || bc.max_accel[2] <= 0.0 {
        issue(
            &["base", "max_accel"],
            "forward and yaw limits must be > 0".into(),
        );
    }
    if bc.kind.holonomic() && (bc.max_velocity[1] <= 0.0 || bc.max_accel[1] <= 0.0) {
        issue(
            &["base", "max_velocity"],
            format!(
                "a {:?} base moves sideways: its lateral speed and acceleration limits must be > 0",
                bc.kind
            ),
        );
    }
    if let Err(e) = bc.base_from_body.to_iso() {
        issue(&["base", "base_from_body"], e);
    }
    if let Err(e) = bc.sim.initial.to_iso() {
        issue(&["base", "sim", "initial"], e);
    }
    let s = &bc.sim;
    for (k, v, max) in [
        ("time_constant_s", s.time_constant_s, 5.0),
        ("delay_s", s.delay_s, 2.0),
        ("gait_hz", s.gait_hz, 20.0),
        ("gait_sway_m", s.gait_sway_m, 0.5),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v >= 0.0 && v <= max)
        {
            issue(&["base", "sim", k], format!("must be >= 0 and <= {max}"));
        }
    }
    if let Some(e) = s.speed_error
        && !(e.is_finite() && e.abs() < 0.5)
    {
        issue(
            &["base", "sim", "speed_error"],
            "must be between -0.5 and 0.5".into(),
        );
    }
    let d = &bc.dynamics;
    if let Some(a) = d.max_decel
        && !a.iter().all(|v| v.is_finite() && *v > 0.0 && *v <= 100.0)
    {
        issue(
            &["base", "dynamics", "max_decel"],
            format!("all three values must be > 0 and <= 100 (got {a:?})"),
        );
    }
    for (k, v, max) in [
        ("delay_s", d.delay_s, 2.0),
        ("time_constant_s", d.time_constant_s, 5.0),
        ("speed_tolerance", d.speed_tolerance, 0.5),
        ("gait_sway_m", d.gait_sway_m, 0.5),
        ("gait_hz", d.gait_hz, 20.0),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v >= 0.0 && v <= max)
        {
            issue(
                &["base", "dynamics", k],
                format!("must be >= 0 and <= {max}"),
            );
        }
    }
}

/// A base's dynamics: the config's values, else for a simulated base the simulator's, else
/// conservative values for its kind (documented on [`crate::config::DynamicsConfig`]).
fn base_dynamics(
    bc: &BaseConfig,
    simulated: bool,
    max_velocity: BaseVelocity,
    max_accel: BaseVelocity,
) -> BaseDynamics {
    let d = &bc.dynamics;
    let legged = bc.kind == BaseKind::Legged;
    let sim = simulated.then(|| bc.sim.model(bc.kind));
    let pick =
        |given: Option<f64>, from_sim: Option<f64>, real: f64| given.or(from_sim).unwrap_or(real);
    BaseDynamics {
        delay: pick(
            d.delay_s,
            sim.map(|m| m.delay_s),
            if legged { 0.1 } else { 0.03 },
        ),
        time_constant: pick(
            d.time_constant_s,
            sim.map(|m| m.time_constant_s),
            if legged { 0.3 } else { 0.1 },
        ),
        speed_tolerance: d.speed_tolerance.unwrap_or(if legged { 0.1 } else { 0.05 }),
        sway: pick(
            d.gait_sway_m,
            sim.map(|m| m.gait_sway_m),
            if legged { 0.02 } else { 0.0 },
        ),
        gait_hz: pick(d.gait_hz, sim.map(|m| m.gait_hz), 3.0),
        max_decel: match (d.max_decel, simulated) {
            (Some(a), _) => Some(BaseVelocity::from_array(a)),
            (None, true) => None,
            (None, false) => Some(max_accel),
        },
        max_accel,
        max_velocity,
    }
}

fn build_base(unit: usize, unit_id: &str, bc: &BaseConfig, simulated: bool) -> Base {
    let mut max_velocity = BaseVelocity::from_array(bc.max_velocity);
    let mut max_accel = BaseVelocity::from_array(bc.max_accel);
    if !bc.kind.holonomic() {
        max_velocity.lateral = 0.0;
        max_accel.lateral = 0.0;
    }
    let dynamics = base_dynamics(bc, simulated, max_velocity, max_accel);
    Base {
        unit,
        id: format!("{unit_id}.base"),
        kind: bc.kind,
        size: bc.size,
        max_velocity,
        max_accel,
        base_from_body: bc
            .base_from_body
            .to_iso()
            .unwrap_or_else(|_| Iso::identity()),
        dynamics,
        arms: Vec::new(),
    }
}

fn build_arm(
    unit: usize,
    unit_id: &str,
    ac: &ArmConfig,
    base: Option<usize>,
    issue: &mut impl FnMut(&[&str], String),
) -> Option<Arm> {
    let mount = match (base, &ac.base_from_mount, &ac.world_from_mount) {
        (Some(b), Some(p), None) => match p.to_iso() {
            Ok(base_from_mount) => Some(Mount::OnBase {
                base: b,
                base_from_mount,
            }),
            Err(e) => {
                issue(&["arm", "base_from_mount"], e);
                None
            }
        },
        (None, None, Some(p)) => match p.to_iso() {
            Ok(world_from_mount) => Some(Mount::Fixed { world_from_mount }),
            Err(e) => {
                issue(&["arm", "world_from_mount"], e);
                None
            }
        },
        (Some(_), _, _) => {
            issue(
                &["arm"],
                "an arm on a base needs `base_from_mount` (and no `world_from_mount`)".into(),
            );
            None
        }
        (None, _, _) => {
            issue(
                &["arm"],
                "a fixed arm (unit without a base) needs `world_from_mount` (and no `base_from_mount`)".into(),
            );
            None
        }
    };
    let r = &ac.reach;
    let reach = Reach {
        shoulder: r.shoulder,
        min_radius: r.min_radius,
        max_radius: r.max_radius,
        z_min: r.z_min.unwrap_or(r.shoulder[2] - r.max_radius),
        z_max: r.z_max.unwrap_or(r.shoulder[2] + r.max_radius),
    };
    let mut ok = mount.is_some();
    let mut fail = |keys: &[&str], m: String| {
        ok = false;
        issue(keys, m);
    };
    if !r.shoulder.iter().all(|v| v.is_finite()) {
        fail(&["arm", "reach", "shoulder"], "must be finite".into());
    }
    if !(reach.max_radius.is_finite() && reach.max_radius > 0.0 && reach.max_radius <= 10.0) {
        fail(
            &["arm", "reach", "max_radius"],
            format!("must be > 0 and <= 10 m (got {})", reach.max_radius),
        );
    }
    if !(reach.min_radius.is_finite()
        && reach.min_radius >= 0.0
        && reach.min_radius < reach.max_radius)
    {
        fail(
            &["arm", "reach", "min_radius"],
            format!(
                "must be >= 0 and less than max_radius {} (got {})",
                reach.max_radius, reach.min_radius
            ),
        );
    }
    if !(reach.z_min.is_finite() && reach.z_max.is_finite() && reach.z_min < reach.z_max) {
        fail(
            &["arm", "reach", "z_min"],
            format!(
                "z_min ({}) must be finite and below z_max ({})",
                reach.z_min, reach.z_max
            ),
        );
    }
    if !(ac.max_speed.is_finite() && ac.max_speed > 0.0 && ac.max_speed <= 10.0) {
        fail(
            &["arm", "max_speed"],
            format!("must be > 0 and <= 10 m/s (got {})", ac.max_speed),
        );
    }
    if !(ac.max_angular_speed.is_finite()
        && ac.max_angular_speed > 0.0
        && ac.max_angular_speed <= 20.0)
    {
        fail(
            &["arm", "max_angular_speed"],
            format!("must be > 0 and <= 20 rad/s (got {})", ac.max_angular_speed),
        );
    }
    if !(ac.sim.time_constant_s.is_finite()
        && ac.sim.time_constant_s > 0.0
        && ac.sim.time_constant_s <= 5.0)
    {
        fail(
            &["arm", "sim", "time_constant_s"],
            "must be > 0 and <= 5 s".into(),
        );
    }
    if let Some(ee) = &ac.sim.initial_ee {
        match ee.to_iso() {
            Err(e) => fail(&["arm", "sim", "initial_ee"], e),
            Ok(mount_from_ee) => {
                let m = reach.margin(&mount_from_ee.translation.vector);
                if m < 0.0 {
                    fail(
                        &["arm", "sim", "initial_ee"],
                        format!(
                            "the initial end effector is {:.3} m outside the arm's reach",
                            -m
                        ),
                    );
                }
            }
        }
    }
    if !ok {
        return None;
    }
    Some(Arm {
        unit,
        id: format!("{unit_id}.arm"),
        label: ac.label.clone().unwrap_or_else(|| "arm".into()),
        mount: mount?,
        reach,
        max_speed: ac.max_speed,
        max_angular_speed: ac.max_angular_speed,
        dof: ac.dof.unwrap_or(6),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_FIXED: &str = r#"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = { p = [0, 0.5, 0] }
reach = { max_radius = 0.8 }

[[unit]]
id = "right"
[unit.arm]
world_from_mount = { p = [0, -0.5, 0] }
reach = { max_radius = 0.8 }
"#;

    #[test]
    fn loads_two_fixed_arms() {
        let (_, s) = System::from_text(TWO_FIXED, Path::new("t.toml")).expect("valid");
        assert_eq!((s.n(), s.m()), (2, 0));
        assert_eq!(s.part("left.arm"), Some(Part::Arm(0)));
        assert_eq!(s.part("right.base"), None);
        assert_eq!(s.part("nobody.arm"), None);
    }

    #[test]
    fn errors_name_unit_field_and_line() {
        let text = TWO_FIXED.replace(
            "reach = { max_radius = 0.8 }\n\n[[unit]]",
            "reach = { max_radius = -2 }\n\n[[unit]]",
        );
        let err = System::from_text(&text, Path::new("t.toml")).expect_err("invalid");
        let msg = err.to_string();
        assert!(msg.contains("t.toml:6:"), "{msg}");
        assert!(msg.contains("unit `left`"), "{msg}");
        assert!(msg.contains("arm.reach.max_radius"), "{msg}");
    }

    #[test]
    fn refuses_one_arm_and_duplicate_ids() {
        let one =
            "[[unit]]\nid = \"a\"\n[unit.arm]\nworld_from_mount = {}\nreach = { max_radius = 1 }\n";
        let msg = System::from_text(one, Path::new("o.toml"))
            .expect_err("one arm")
            .to_string();
        assert!(msg.contains("at least 2"), "{msg}");
        let dup = TWO_FIXED.replace("\"right\"", "\"left\"");
        let msg = System::from_text(&dup, Path::new("d.toml"))
            .expect_err("dup")
            .to_string();
        assert!(
            msg.contains("duplicate unit id `left`") && msg.contains("d.toml:9"),
            "{msg}"
        );
    }

    #[test]
    fn reach_clamp_lands_inside() {
        let r = Reach {
            shoulder: [0.0, 0.0, 0.2],
            min_radius: 0.1,
            max_radius: 0.8,
            z_min: -0.1,
            z_max: 0.7,
        };
        for p in [
            Vector3::new(2.0, 0.0, 0.2),
            Vector3::new(0.0, 0.0, 0.2),
            Vector3::new(0.5, 0.5, 5.0),
            Vector3::new(0.3, -0.1, -3.0),
        ] {
            let c = r.clamp(&p);
            assert!(
                r.margin(&c) >= -1e-6,
                "{p:?} -> {c:?} margin {}",
                r.margin(&c)
            );
        }
        let inside = Vector3::new(0.4, 0.1, 0.3);
        assert_eq!(r.clamp(&inside), inside);
    }
}
