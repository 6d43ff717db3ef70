//! NatNet end to end: real Motive frames (a NatNet 3.0 capture) sent over UDP loopback to a
//! running console, whose streamed base pose must then match the capture, converted from
//! Motive's y-up frame to the console's z-up world; a frame that says "not tracked", and
//! frames that stop, mark the base untracked.

mod common;

use common::*;
use coop_teleop::natnet::{encode, wire};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const CAPTURE: &str = "tests/fixtures/natnet/python_natnet/natnet3/mocapframe_packet_v3.bin";

fn free_udp_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("addr").port()
}

/// A two-unit system: `quad`'s base is Motive rigid body 2 (the capture's "RaceQuad"), `rover`'s
/// is body 99, which never appears.
fn config(data_port: u16, command_port: u16) -> String {
    format!(
        r#"
name = "NatNet end to end"
[control]
localisation_timeout_s = 0.2
[localisation]
source = "natnet"
[localisation.natnet]
server = "127.0.0.1"
local = "127.0.0.1"
command_port = {command_port}
data_port = {data_port}
up_axis = "y"

[[unit]]
id = "quad"
[unit.base]
kind = "holonomic"
rigid_body_id = 2
[unit.arm]
base_from_mount = {{ p = [0.1, 0, 0.2] }}
reach = {{ max_radius = 0.8 }}

[[unit]]
id = "rover"
[unit.base]
kind = "holonomic"
rigid_body_id = 99
[unit.arm]
base_from_mount = {{ p = [0.1, 0, 0.2] }}
reach = {{ max_radius = 0.8 }}
"#
    )
}

/// Sends `packet` to `port` every 10 ms until `stop`.
fn replay(packet: Vec<u8>, port: u16, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
        while !stop.load(Ordering::Relaxed) {
            let _ = s.send_to(&packet, ("127.0.0.1", port));
            std::thread::sleep(Duration::from_millis(10));
        }
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn captured_frames_localise_a_base_in_the_running_console() {
    let root = env!("CARGO_MANIFEST_DIR");
    let capture = std::fs::read(format!("{root}/{CAPTURE}"))
        .expect("the NatNet 3.0 capture (see tests/fixtures/natnet/PROVENANCE.md)");
    let (data_port, command_port) = (free_udp_port(), free_udp_port());
    let dir = std::env::temp_dir().join(format!("coop-teleop-natnet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("natnet.toml");
    std::fs::write(&file, config(data_port, command_port)).expect("write config");
    let server = Server::start(file.to_str().expect("path"));
    let mut obs = connect(&server.ws_url("role=observer")).await;

    let stop = Arc::new(AtomicBool::new(false));
    let sender = replay(capture.clone(), data_port, Arc::clone(&stop));
    let s = obs
        .state_where(10.0, "quad tracked", |s| {
            s["robots"][0]["base"]["tracked"] == true
        })
        .await;

    // PROVENANCE.md: rigid body 2 at (0.17445, 1.44713, -0.73430), q (-0.05459, 0.50995,
    // 0.04370, -0.85736), tracking valid. Motive is y-up: the console's world is Motive rotated
    // by +90 degrees about x, so (x, y, z) -> (x, -z, y).
    let p = base_p(&s, 0);
    let want = [0.17445, 0.73430, 1.44713];
    assert!(
        dist(p, want) < 1e-4,
        "streamed base position {p:?}, captured {want:?}"
    );
    let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let q_motive =
        UnitQuaternion::from_quaternion(Quaternion::new(-0.85736, -0.05459, 0.50995, 0.04370));
    let q_want = r * q_motive * r.inverse();
    let q = &s["robots"][0]["base"]["pose"]["q"];
    let q_got = UnitQuaternion::from_quaternion(Quaternion::new(
        q[3].as_f64().expect("w"),
        q[0].as_f64().expect("x"),
        q[1].as_f64().expect("y"),
        q[2].as_f64().expect("z"),
    ));
    assert!(
        q_got.angle_to(&q_want) < 1e-3,
        "orientation {q} vs {q_want:?}"
    );
    assert_eq!(
        s["robots"][1]["base"]["tracked"], false,
        "body 99 never appears"
    );
    assert_eq!(s["localisation"]["kind"], "natnet");

    // The same frame with the tracking-valid flag cleared: the base becomes untracked.
    stop.store(true, Ordering::Relaxed);
    sender.join().expect("sender");
    let version = wire::Version { major: 3, minor: 0 };
    let mut frame = wire::parse_frame(&capture[4..], version).expect("the capture parses as 3.0");
    for b in &mut frame.rigid_bodies {
        b.params = Some(0);
    }
    let invalid = encode::frame(&frame, version).expect("encode");
    let stop = Arc::new(AtomicBool::new(false));
    let sender = replay(invalid, data_port, Arc::clone(&stop));
    obs.state_where(5.0, "quad untracked (tracking invalid)", |s| {
        s["robots"][0]["base"]["tracked"] == false
    })
    .await;
    stop.store(true, Ordering::Relaxed);
    sender.join().expect("sender");

    // Valid again, then silence: stale after the localisation timeout.
    let stop = Arc::new(AtomicBool::new(false));
    let sender = replay(capture, data_port, Arc::clone(&stop));
    obs.state_where(5.0, "quad tracked again", |s| {
        s["robots"][0]["base"]["tracked"] == true
    })
    .await;
    stop.store(true, Ordering::Relaxed);
    sender.join().expect("sender");
    obs.state_where(5.0, "quad stale", |s| {
        s["robots"][0]["base"]["tracked"] == false
    })
    .await;
    let s = obs
        .state_where(5.0, "the NatNet link down", |s| {
            s["localisation"]["up"] == false
        })
        .await;
    assert!(
        s["localisation"]["detail"]
            .as_str()
            .is_some_and(|d| d.contains("ago")),
        "{}",
        s["localisation"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn natnet_calibrate_prints_the_marker_offset() {
    let root = env!("CARGO_MANIFEST_DIR");
    let capture = std::fs::read(format!("{root}/{CAPTURE}")).expect("capture");
    let (data_port, command_port) = (free_udp_port(), free_udp_port());
    let dir = std::env::temp_dir().join(format!("coop-teleop-calib-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("natnet.toml");
    std::fs::write(&file, config(data_port, command_port)).expect("write config");
    let stop = Arc::new(AtomicBool::new(false));
    let sender = replay(capture, data_port, Arc::clone(&stop));
    // The base frame is said to be 1 m ahead of the origin along x, turned 90 degrees.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args([
            "natnet",
            "calibrate",
            "--config",
            file.to_str().expect("path"),
            "--unit",
            "quad",
            "--at",
            "1,0,90",
            "--seconds",
            "0.6",
        ])
        .output()
        .expect("run calibrate");
    stop.store(true, Ordering::Relaxed);
    sender.join().expect("sender");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // world_from_body p = (0.17445, 0.73430, 1.44713); base at (1, 0) facing +y:
    // base_from_body p = R(-90 deg) * (p - (1, 0, 0)) = (0.73430, 0.82555, 1.44713).
    let line = stdout.trim();
    assert!(
        line.starts_with("base_from_body = { p = [0.7343, 0.8256, 1.4471]"),
        "{line}"
    );
    let missing = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args([
            "natnet",
            "calibrate",
            "--config",
            file.to_str().expect("path"),
            "--unit",
            "nobody",
            "--at",
            "0,0,0",
        ])
        .output()
        .expect("run");
    assert!(
        !missing.status.success()
            && String::from_utf8_lossy(&missing.stderr).contains("no unit `nobody`")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
