//! A measurement, not a test (ignored by default; machines here are noisy): operator command →
//! velocity message at a ROS subscriber, through the whole console. The real binary drives a
//! base through rosbridge test peers; an operator client presses and releases the deadman at
//! full stick at random phases, and the peer notes when the first message that reflects each
//! change arrives. Prints p50/p99 of both edges for three configs: a one-base config of its own,
//! and the two shipped ROS configs with each bridge's address pointed at a test peer
//! (`config/legged-optitrack.toml`: ROS 1, Twist, motion capture that sends nothing here;
//! `config/ros-odometry.toml`: ROS 2, TwistStamped, odometry localisation, one bridge behind
//! TLS, dialled with a test CA):
//!
//!     cargo test --release --test ros_latency -- --ignored --nocapture --test-threads 1

mod common;

use common::rosbridge::{Flavour, Peer, ideal_arm_on, localhost_certificate, pose_json};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;

const SAMPLES: usize = 200;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A scratch directory for one measurement's config (and CA file).
fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("coop-teleop-latency-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    dir
}

/// The forward speed a velocity message commands (Twist, or TwistStamped's `twist`).
fn forward(msg: &Value) -> f64 {
    let twist = if msg["twist"].is_object() {
        &msg["twist"]
    } else {
        msg
    };
    twist["linear"]["x"].as_f64().unwrap_or(0.0)
}

/// Runs the console on `config`, drives `base` in group 1 and measures, on `peer`'s `topic`, how
/// long each deadman press (full stick forward) and release takes to arrive. Prints both.
fn measure(rt: &Runtime, what: &str, config: &Path, base: &str, peer: &Peer, topic: &str) {
    let server = common::Server::start(config.to_str().expect("path"));
    let (mut press, mut release) = (Vec::new(), Vec::new());
    rt.block_on(async {
        let mut op = common::Operator::connect(&server).await;
        op.select(1, &[&format!("{base}.base")]).await;
        op.arm_and_drive([0.0; 6]).await;
        op.close().await;
        let client = common::connect(
            &server.ws_url(&format!("role=operator&token={}&takeover=1", common::TOKEN)),
        )
        .await;
        let epoch = Instant::now();
        let mut seq = 1_000_000u64;
        let mut send = async |deadman: bool, forward: f64| {
            seq += 1;
            let t = epoch.elapsed().as_secs_f64();
            client
                .send(
                    json!({"type": "command", "seq": seq, "axes": [forward, 0, 0, 0, 0, 0],
                             "deadman": deadman, "t": t}),
                )
                .await;
        };
        let first_after = |since: Instant, moving: bool| {
            peer.first_published(topic, since, |msg| (forward(msg) != 0.0) == moving)
        };
        // A release first, so every sample starts from rest.
        send(false, 0.0).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut phase = 0.0137f64;
        let mut missed = 0;
        while press.len() < SAMPLES {
            for (moving, out) in [(true, &mut press), (false, &mut release)] {
                // A phase that wanders over the publish and control periods.
                phase = (phase * 7.3 + 0.0031) % 0.02;
                tokio::time::sleep(Duration::from_secs_f64(0.05 + phase)).await;
                let sent = Instant::now();
                send(moving, if moving { 1.0 } else { 0.0 }).await;
                // Keep the command fresh (as a browser does at 50 Hz) until the edge arrives.
                let mut got = None;
                for _ in 0..50 {
                    tokio::time::sleep(Duration::from_millis(2)).await;
                    if let Some(at) = first_after(sent, moving) {
                        got = Some(at);
                        break;
                    }
                    if sent.elapsed() > Duration::from_millis(18) {
                        send(moving, if moving { 1.0 } else { 0.0 }).await;
                    }
                }
                match got {
                    Some(at) => out.push((at - sent).as_secs_f64() * 1e3),
                    None => missed += 1,
                }
            }
            assert!(
                missed < 20,
                "{what}: {missed} edges never reached {topic}: the base does not drive"
            );
        }
    });
    for (name, mut v) in [
        ("press (first non-zero)", press),
        ("release (zero)", release),
    ] {
        v.sort_by(f64::total_cmp);
        println!(
            "{what}: operator command -> {topic} at the peer, {name}: n = {}, p50 = {:.1} ms, p99 = {:.1} ms, max = {:.1} ms",
            v.len(),
            percentile(&v, 0.5),
            percentile(&v, 0.99),
            v.last().copied().unwrap_or(f64::NAN)
        );
    }
}

#[test]
#[ignore = "a measurement: run with --ignored --nocapture"]
fn operator_command_to_twist_latency() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    peer.set_feedback(
        "/dingo/pose",
        pose_json(Flavour::Ros1, "world", [0.0; 3], [0.0, 0.0, 0.0, 1.0]),
    );
    let text = format!(
        r#"
name = "latency"
[localisation]
source = "ros"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = {{ p = [0, 0.5, 0] }}
reach = {{ max_radius = 0.9 }}
[[unit]]
id = "right"
[unit.arm]
world_from_mount = {{ p = [0, -0.5, 0] }}
reach = {{ max_radius = 0.9 }}
[[unit]]
id = "dingo"
[unit.base]
kind = "holonomic"
[unit.rosbridge]
url = "{}"
ros_version = 1
cmd_vel_topic = "/dingo/cmd_vel"
pose_topic = "/dingo/pose"
publish_rate_hz = 50
"#,
        peer.url()
    );
    let dir = scratch("one-base");
    let file = dir.join("latency.toml");
    std::fs::write(&file, text).expect("config");
    measure(
        &rt,
        "one-base config",
        &file,
        "dingo",
        &peer,
        "/dingo/cmd_vel",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A shipped config with every unit's bridge replaced by a test peer that stands in for its
/// drivers (and its motion capture, if any, on this machine): the base integrates its velocity
/// commands into odometry, the arm reports the last EE target in its `mount_frame`. A `wss://`
/// bridge gets a TLS peer and the test CA as its `ca_file`. Returns the written config and the
/// peers by unit id.
fn shipped_on_peers(rt: &Runtime, shipped: &str, dir: &Path) -> (PathBuf, Vec<(String, Peer)>) {
    let text = std::fs::read_to_string(shipped).expect("read the shipped config");
    let mut doc: toml_edit::DocumentMut = text.parse().expect("the shipped config is TOML");
    // Motion capture, if any, on this machine: nothing streams, so no base is tracked.
    if let Some(natnet) = doc
        .get_mut("localisation")
        .and_then(|l| l.get_mut("natnet"))
        .and_then(toml_edit::Item::as_table_mut)
    {
        natnet["server"] = toml_edit::value("127.0.0.1");
        natnet["local"] = toml_edit::value("127.0.0.1");
    }
    let mut peers = Vec::new();
    let units = doc["unit"]
        .as_array_of_tables_mut()
        .expect("[[unit]] tables");
    for unit in units.iter_mut() {
        let id = unit["id"].as_str().expect("unit id").to_string();
        let Some(ros) = unit
            .get_mut("rosbridge")
            .and_then(toml_edit::Item::as_table_mut)
        else {
            continue;
        };
        let flavour = match ros["ros_version"].as_integer() {
            Some(2) => Flavour::Ros2,
            _ => Flavour::Ros1,
        };
        let secure = ros["url"].as_str().is_some_and(|u| u.starts_with("wss://"));
        let peer = if secure {
            let (acceptor, pem) = localhost_certificate();
            let ca = dir.join(format!("{id}-ca.pem"));
            std::fs::write(&ca, pem).expect("write the CA");
            ros["ca_file"] = toml_edit::value(ca.display().to_string());
            Peer::start_with(rt, flavour, Some(acceptor))
        } else {
            Peer::start(rt, flavour)
        };
        ros["url"] = toml_edit::value(peer.url());
        let topic = |k: &str| ros.get(k).and_then(|v| v.as_str()).map(str::to_string);
        if let (Some(cmd), Some(odom)) = (topic("cmd_vel_topic"), topic("odom_topic")) {
            peer.simulate_base(&cmd, &odom);
        }
        if let (Some(target), Some(pose)) = (topic("ee_target_topic"), topic("ee_pose_topic")) {
            let frame = topic("mount_frame").unwrap_or_else(|| format!("{id}_arm_mount"));
            ideal_arm_on(&peer, &target, &pose, &frame, [0.35, 0.0, 0.2]);
        }
        peers.push((id, peer));
    }
    let file = dir.join(
        Path::new(shipped)
            .file_name()
            .expect("the config's file name"),
    );
    std::fs::write(&file, doc.to_string()).expect("write the config");
    (file, peers)
}

/// The shipped ROS configs, each with its first base driven.
#[test]
#[ignore = "a measurement: run with --ignored --nocapture"]
fn operator_command_to_twist_latency_on_the_shipped_ros_configs() {
    let rt = Runtime::new().expect("runtime");
    for (shipped, base, topic) in [
        ("config/legged-optitrack.toml", "a1", "/a1/cmd_vel"),
        ("config/ros-odometry.toml", "husky", "/husky/cmd_vel"),
    ] {
        let name = Path::new(shipped)
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("name");
        let dir = scratch(name);
        let (file, peers) = shipped_on_peers(&rt, shipped, &dir);
        let peer = &peers
            .iter()
            .find(|(id, _)| id == base)
            .expect("the driven unit's peer")
            .1;
        measure(&rt, shipped, &file, base, peer, topic);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
