//! A measurement, not a test (ignored by default; machines here are noisy): operator command →
//! Twist at a ROS subscriber, through the whole console. The real binary drives one base
//! through a rosbridge test peer; an operator client presses and releases the deadman at
//! random phases, and the peer notes when the first Twist that reflects each change arrives.
//! Prints p50/p99 of both edges:
//!
//!     cargo test --release --test ros_latency -- --ignored --nocapture

mod common;

use common::rosbridge::{Flavour, Peer};
use serde_json::json;
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;

const SAMPLES: usize = 200;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[test]
#[ignore = "a measurement: run with --ignored --nocapture"]
fn operator_command_to_twist_latency() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    peer.set_feedback(
        "/dingo/pose",
        json!({"header": {"stamp": {"secs": 1, "nsecs": 0}, "frame_id": "world"},
               "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}})
        .to_string(),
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
    let dir = std::env::temp_dir().join(format!("coop-teleop-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("latency.toml");
    std::fs::write(&file, text).expect("config");
    let server = common::Server::start(file.to_str().expect("path"));
    let (mut press, mut release) = (Vec::new(), Vec::new());
    rt.block_on(async {
        let mut op = common::Operator::connect(&server).await;
        op.select(1, &["dingo.base"]).await;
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
        let topic = "/dingo/cmd_vel";
        let first_after = |since: Instant, moving: bool| {
            peer.first_published(topic, since, |msg| {
                (msg["linear"]["x"].as_f64().unwrap_or(0.0) != 0.0) == moving
            })
        };
        // A release first, so every sample starts from rest.
        send(false, 0.0).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut phase = 0.0137f64;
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
                if let Some(at) = got {
                    out.push((at - sent).as_secs_f64() * 1e3);
                }
            }
        }
    });
    for (name, mut v) in [
        ("press (first non-zero)", press),
        ("release (zero)", release),
    ] {
        v.sort_by(f64::total_cmp);
        println!(
            "operator command -> Twist at the peer, {name}: n = {}, p50 = {:.1} ms, p99 = {:.1} ms, max = {:.1} ms",
            v.len(),
            percentile(&v, 0.5),
            percentile(&v, 0.99),
            v.last().copied().unwrap_or(f64::NAN)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
