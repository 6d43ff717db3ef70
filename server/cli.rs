//! Text and JSON reports of the command-line tools (`modes`, `check-config`), kept apart from
//! argument parsing so they can be tested.

use crate::config::{Drive, LocalisationPlan, Plan, Transport};
use crate::modes::{self, describe, iter_modes};
use crate::protocol::hello::{MAX_LISTED_MODES, ModesJson, mode_list};
use crate::system::System;
use std::fmt::Write;

/// The `modes` report: counts per group and total; with `list`, every mode (refused politely
/// beyond [`MAX_LISTED_MODES`]). Parts of a `--arms/--bases` system are named by
/// [`synthetic_system`].
pub fn modes_report(system: &System, json: bool, list: bool) -> Result<String, String> {
    let counts = modes::counts(system.n() as u64, system.m() as u64).map_err(|e| e.to_string())?;
    if list && counts.total > MAX_LISTED_MODES {
        return Err(format!(
            "this system has {} modes; --list prints at most {MAX_LISTED_MODES}. Use the counts (without --list), \
             or select target sets directly in the console",
            counts.total
        ));
    }
    if json {
        let report = ModesJson {
            arms: counts.arms,
            bases: counts.bases,
            total: counts.total,
            groups: counts.groups,
            modes: list.then(|| mode_list(system)),
        };
        return serde_json::to_string(&report).map_err(|e| e.to_string());
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "system: {} arm(s) (n), {} base(s) (m)",
        counts.arms, counts.bases
    );
    for g in &counts.groups {
        let _ = writeln!(out, "  group {}  {:<44} {:>8}", g.group, g.name, g.count);
    }
    let _ = writeln!(
        out,
        "  total (Equation 1)                                    {:>10}",
        counts.total
    );
    if list {
        let _ = writeln!(out);
        for (i, mode) in iter_modes(system.n(), system.m()).enumerate() {
            let d = describe(system, &mode);
            let _ = writeln!(
                out,
                "  {:>4}  group {}  {}",
                i + 1,
                d.group,
                d.targets.join(" + ")
            );
        }
    }
    Ok(out)
}

/// A system of `n` arms and `m` bases for the `modes` command: units `r1`, `r2`, …; the first
/// `min(n, m)` are mobile manipulators, then fixed arms, then bases without arms.
pub fn synthetic_system(n: u64, m: u64) -> Result<System, String> {
    modes::counts(n, m).map_err(|e| e.to_string())?;
    let (n, m) = (n as usize, m as usize);
    let mut text = String::new();
    for k in 0..n.max(m) {
        let _ = writeln!(text, "[[unit]]\nid = \"r{}\"", k + 1);
        if k < m {
            let _ = writeln!(text, "[unit.base]\nkind = \"holonomic\"");
        }
        if k < n {
            if k < m {
                let _ = writeln!(
                    text,
                    "[unit.arm]\nbase_from_mount = {{}}\nreach = {{ max_radius = 1.0 }}"
                );
            } else {
                let _ = writeln!(
                    text,
                    "[unit.arm]\nworld_from_mount = {{ p = [{k}, 0, 0] }}\nreach = {{ max_radius = 1.0 }}"
                );
            }
        }
    }
    crate::config::from_text(&text, std::path::Path::new("synthetic.toml"))
        .map(|p| p.system)
        .map_err(|e| e.to_string())
}

/// The `check-config` summary of a valid system.
pub fn system_summary(system: &System) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "system `{}`: {} arm(s), {} base(s)",
        system.name,
        system.n(),
        system.m()
    );
    for u in &system.units {
        let mut parts = Vec::new();
        if let Some(b) = u.base {
            let base = &system.bases[b];
            parts.push(format!(
                "base {:?} {:.2}x{:.2} m",
                base.kind, base.size[0], base.size[1]
            ));
        }
        if let Some(a) = u.arm {
            let arm = &system.arms[a];
            let mount = match arm.base() {
                Some(_) => "on its base",
                None => "fixed",
            };
            parts.push(format!(
                "arm `{}` {mount}, reach {:.2}-{:.2} m, max {:.2} m/s",
                arm.label, arm.reach.min_radius, arm.reach.max_radius, arm.max_speed
            ));
        }
        let _ = writeln!(out, "  {:<10} {}  ({})", u.id, parts.join("; "), u.label);
    }
    if let Ok(c) = modes::counts(system.n() as u64, system.m() as u64) {
        let per: Vec<String> = c
            .groups
            .iter()
            .map(|g| format!("g{}:{}", g.group, g.count))
            .collect();
        let _ = writeln!(out, "  modes: {} ({})", c.total, per.join(" "));
    }
    out
}

/// The `check-config` summary of a plan: the system, and what drives and localises it.
pub fn plan_summary(plan: &Plan) -> String {
    let system = &plan.system;
    let b = &plan.backends;
    let mut out = system_summary(system);
    let drive = |d: Drive| match d {
        Drive::Simulator => "simulator".to_string(),
        Drive::Robot(r) => b.robots.get(r).map_or_else(String::new, |r| {
            format!(
                "rosbridge {} (ROS {})",
                r.rosbridge.url,
                u8::from(r.rosbridge.ros_version)
            )
        }),
    };
    for u in &system.units {
        let by: Vec<String> = u
            .base
            .map(|j| format!("base: {}", drive(b.bases[j])))
            .into_iter()
            .chain(u.arm.map(|i| format!("arm: {}", drive(b.arms[i]))))
            .collect();
        let _ = writeln!(out, "  {:<10} driven by {}", u.id, by.join(", "));
    }
    let localisation = match &b.localisation {
        LocalisationPlan::Simulator => "the simulator's motion capture".to_string(),
        LocalisationPlan::NatNet(n) => {
            let s = &n.settings;
            let how = match s.transport {
                Transport::Multicast => format!("multicast {} via {}", s.multicast_group, s.local),
                Transport::Unicast => format!("unicast via {}", s.local),
            };
            let bodies: Vec<String> = system
                .bases
                .iter()
                .zip(&n.bodies)
                .map(|(base, body)| format!("{} = {body}", base.id))
                .collect();
            format!("Motive at {} ({how}); {}", s.server, bodies.join(", "))
        }
        LocalisationPlan::Ros(robots) => {
            let topics: Vec<String> = robots
                .iter()
                .filter_map(|r| b.robots.get(*r))
                .map(|r| match (&r.odometry_anchor, &r.rosbridge.odom_topic) {
                    (Some(_), Some(odom)) => {
                        format!("{}: odometry {odom} (drifting)", r.unit_id)
                    }
                    _ => format!(
                        "{}: {}",
                        r.unit_id,
                        r.rosbridge.pose_topic.as_deref().unwrap_or("?")
                    ),
                })
                .collect();
            format!("ROS ({})", topics.join(", "))
        }
    };
    let _ = writeln!(out, "  localisation: {localisation}");
    let _ = writeln!(
        out,
        "  control: {} Hz, watchdog {} s; web: {} ({} Hz state, {} Hz commands); server gamepad: {}",
        plan.control.rate_hz,
        plan.control.watchdog_s,
        plan.server.bind,
        plan.server.broadcast_hz,
        plan.server.command_rate_hz,
        if plan.gamepad.enabled { "on" } else { "off" }
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_report_is_one_object_with_exact_integers() {
        let s = synthetic_system(2, 2).expect("valid");
        let out = modes_report(&s, true, false).expect("report");
        let v: serde_json::Value = serde_json::from_str(&out).expect("json");
        assert_eq!(v["total"], 11);
        assert_eq!(v["groups"].as_array().map(|g| g.len()), Some(6));
        let big = synthetic_system(64, 3).expect("valid");
        let out = modes_report(&big, true, false).expect("report");
        let expect = (1u128 << 64) + (1u128 << 4) + 3 - 3;
        assert!(out.contains(&format!("\"total\":{expect}")), "{out}");
    }

    #[test]
    fn list_refuses_large_systems() {
        let s = synthetic_system(2, 1).expect("valid");
        let out = modes_report(&s, false, true).expect("small");
        let listed = out
            .lines()
            .filter(|l| l.trim_start().starts_with(char::is_numeric))
            .count();
        assert_eq!(listed, 6, "{out}");
        let big = synthetic_system(20, 0).expect("valid");
        let err = modes_report(&big, false, true).expect_err("too many");
        assert!(err.contains("at most"), "{err}");
    }
}
