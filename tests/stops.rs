//! Stops that are never lost (issue 11): an e-stop or a deadman release after a flood of other
//! messages, every signal whose default would end the process, a file-size limit, and commands that arrive after a stall. Each test drives
//! the real binary over real sockets.

mod common;

use common::rosbridge::{Flavour, Peer};
use common::*;
use serde_json::{Value, json};
use std::time::Duration;
use tokio::runtime::Runtime;

/// A burst far beyond the per-connection rate limit (400 messages per second by default).
const BURST: usize = 450;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_estop_after_a_burst_of_pings_latches_and_is_acknowledged() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.silence();
    let burst = (0..BURST).map(|_| json!({"type": "ping", "t": 0}));
    op.client
        .send_burst(burst.chain([json!({"type": "estop"})]))
        .await;
    let ack = op
        .client
        .frame_where(3.0, "the e-stop acknowledged", |v| {
            v["type"] == "ack" && v["request"] == "estop"
        })
        .await;
    assert!(ack["tick"].as_u64().is_some_and(|t| t > 0), "{ack}");
    // The flood was rate limited (and said so), the stop was not.
    op.client.error("rate_limited").await;
    // `/api/state` is the latest broadcast state: it shows the latch within a broadcast period.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
    loop {
        let (status, body) = http_get(&server, "/api/state").await;
        assert_eq!(status, 200);
        let state: Value = serde_json::from_str(&body).expect("state JSON");
        if state["safety"]["estop"] == true {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "not latched: {}",
            state["safety"]
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observer_estop_after_a_flood_of_pings_latches() {
    let server = Server::start("config/sim-paper.toml");
    let mut o = connect(&server.ws_url("role=observer")).await;
    // An observer's messages are rate limited before they are parsed: the stop must not be.
    let burst = (0..BURST).map(|_| json!({"type": "ping", "t": 0}));
    o.send_burst(burst.chain([json!({"type": "estop"})])).await;
    o.frame_where(3.0, "the observer's e-stop acknowledged", |v| {
        v["type"] == "ack" && v["request"] == "estop"
    })
    .await;
    o.error("rate_limited").await;
    let s = o
        .state_where(3.0, "the e-stop latched", |s| s["safety"]["estop"] == true)
        .await;
    assert_eq!(s["safety"]["estop_by"]["role"], "observer");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deadman_release_after_a_burst_is_applied() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.silence();
    // The harness's own stream has stopped; the burst, then the release, come from here.
    let mut seq = op.seq.load(std::sync::atomic::Ordering::SeqCst) + 1000;
    seq += 1;
    let release =
        json!({"type": "command", "seq": seq, "axes": [0, 0, 0, 0, 0, 0], "deadman": false});
    let burst = (0..BURST).map(|_| json!({"type": "ping", "t": 0}));
    op.client.send_burst(burst.chain([release])).await;
    let s = op
        .client
        .state_where(3.0, "the release applied", |s| {
            s["operator"]["command_seq"].as_u64() == Some(seq)
        })
        .await;
    assert_eq!(s["safety"]["deadman"], false);
    op.client
        .state_where(3.0, "the dingo stopped", bases_still)
        .await;
    op.close().await;
}

/// A console with one rosbridge base (a Dingo behind the test peer) and one simulated fixed arm.
fn ros_base_config(peer: &Peer, dir: &std::path::Path) -> std::path::PathBuf {
    let text = format!(
        r#"
name = "one ROS base"
[localisation]
source = "ros"

[[unit]]
id = "dingo"
[unit.base]
kind = "holonomic"
[unit.arm]
base_from_mount = {{ p = [0.15, 0, 0.2] }}
reach = {{ max_radius = 0.75 }}
[unit.rosbridge]
url = "{url}"
ros_version = 2
cmd_vel_topic = "/dingo/cmd_vel"
ee_target_topic = "/dingo/ee_target"
ee_pose_topic = "/dingo/ee_pose"
pose_topic = "/dingo/pose"

[[unit]]
id = "table"
[unit.arm]
world_from_mount = {{ p = [0, -1, 0.5] }}
reach = {{ max_radius = 0.9 }}
"#,
        url = peer.url()
    );
    std::fs::create_dir_all(dir).expect("tmp dir");
    let file = dir.join("ros-base.toml");
    std::fs::write(&file, text).expect("config");
    file
}

/// Drives the ROS base while recording, sends `signal` (a name `kill` knows) to the console, and
/// checks that the last velocity the robot received is zero, that the recording was finished
/// (its summary written) and that the console exited cleanly when `asked`, with an error naming
/// the signal otherwise.
fn signal_stops_the_robot(signal: &str, asked: bool) {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros2);
    let dir =
        std::env::temp_dir().join(format!("coop-teleop-stops-{signal}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let file = ros_base_config(&peer, &dir);
    let record = dir.join("rec");
    let server = Server::start_with(&[
        "serve",
        "--config",
        file.to_str().expect("path"),
        "--record",
        record.to_str().expect("path"),
    ]);
    rt.block_on(async {
        let mut op = Operator::connect(&server).await;
        op.select(1, &["dingo.base"]).await;
        op.client
            .state_where(10.0, "the ROS base linked", |s| {
                s["robots"][0]["base"]["link"]["up"] == true
            })
            .await;
        op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
        let moving = || {
            peer.log()
                .iter()
                .filter(|r| r.op["op"] == "publish" && r.op["topic"] == "/dingo/cmd_vel")
                .any(|r| {
                    r.op["msg"]["linear"]["x"]
                        .as_f64()
                        .is_some_and(|x| x > 0.05)
                })
        };
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while !moving() {
            assert!(
                std::time::Instant::now() < deadline,
                "the robot got a motion command"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        // Keep the deadman held: the signal, not the operator, must stop the robot.
        let status = server.signal_and_wait(signal);
        if asked {
            assert!(status.success(), "SIG{signal}: a clean exit ({status})");
        } else {
            // Stopped the console's way (an exit code), not killed by the signal.
            assert_eq!(status.code(), Some(1), "SIG{signal}: {status}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        let twists: Vec<Value> = peer
            .log()
            .iter()
            .filter(|r| r.op["op"] == "publish" && r.op["topic"] == "/dingo/cmd_vel")
            .map(|r| r.op["msg"].clone())
            .collect();
        let last = twists.last().expect("twists");
        for axis in ["x", "y", "z"] {
            assert_eq!(
                last["linear"][axis].as_f64(),
                Some(0.0),
                "SIG{signal}: {last}"
            );
            assert_eq!(
                last["angular"][axis].as_f64(),
                Some(0.0),
                "SIG{signal}: {last}"
            );
        }
        drop(op);
    });
    let bytes = std::fs::read(the_recording(&record)).expect("read the recording");
    let summary = mcap::Summary::read(&bytes).expect("a readable recording");
    assert!(
        summary.is_some_and(|s| !s.chunk_indexes.is_empty()),
        "SIG{signal}: the recording was finished with its summary and indexes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sighup_sends_zero_to_a_rosbridge_robot() {
    signal_stops_the_robot("HUP", true);
}

#[test]
fn sigquit_sends_zero_to_a_rosbridge_robot() {
    signal_stops_the_robot("QUIT", true);
}

#[test]
fn sigint_and_sigterm_send_zero_to_a_rosbridge_robot() {
    signal_stops_the_robot("INT", true);
    signal_stops_the_robot("TERM", true);
}

/// Every other signal whose default action ends the process and that a process can catch: the
/// robot is stopped and the recording finished before the console exits with an error.
#[test]
fn every_other_fatal_signal_stops_the_robot_and_finishes_the_recording() {
    let signals = [
        "USR1", "USR2", "ALRM", "XCPU", "VTALRM", "PROF", "PWR", "POLL", "STKFLT", "SYS", "TRAP",
        "ABRT", "RTMIN", "RTMIN+7", "64",
    ];
    // (64: SIGRTMAX, by number.) Three at a time: each run is a console, a ROS peer and a drive.
    for batch in signals.chunks(3) {
        std::thread::scope(|scope| {
            for signal in batch {
                scope.spawn(move || signal_stops_the_robot(signal, false));
            }
        });
    }
}

/// A file-size limit (`ulimit -f`, systemd's `LimitFSIZE=`) reached by the recording stops the
/// recording with a warning, not the console: the operator keeps driving.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_size_limit_stops_the_recording_not_the_console() {
    let dir = std::env::temp_dir().join(format!("coop-teleop-fsize-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let dir_arg = dir.display().to_string();
    // 256 KiB: a few seconds of the paper's simulation.
    let server = Server::start_limited(
        &[
            "serve",
            "--config",
            "config/sim-paper.toml",
            "--record",
            &dir_arg,
        ],
        &[(libc::RLIMIT_FSIZE, 256 * 1024)],
    );
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.4, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.client
        .state_where(3.0, "recording", |s| s["record"]["active"] == true)
        .await;
    let stopped = op
        .client
        .state_where(30.0, "the recording stopped at the limit", |s| {
            s["record"]["active"] == false
        })
        .await;
    // The console goes on: the robot still drives under the operator.
    let tick = stopped["tick"].as_u64().expect("tick");
    let later = op
        .client
        .state_where(3.0, "later states", |s| {
            s["tick"].as_u64().is_some_and(|t| t > tick + 100)
        })
        .await;
    assert!(
        !bases_still(&later),
        "still driving: {}",
        later["robots"][1]["base"]
    );
    let (_, body) = http_get(&server, "/api/events").await;
    let events: Value = serde_json::from_str(&body).expect("events JSON");
    let stop = events["events"]
        .as_array()
        .expect("events")
        .iter()
        .rfind(|e| e["kind"] == "recording")
        .expect("a recording event")
        .clone();
    assert_eq!(stop["level"], "warning", "{stop}");
    assert!(
        stop["message"]
            .as_str()
            .is_some_and(|m| m.contains("write failed")),
        "{stop}"
    );
    let len = std::fs::metadata(the_recording(&dir))
        .expect("the file")
        .len();
    assert!(len <= 256 * 1024, "the file stays within the limit: {len}");
    op.close().await;
    let status = server.terminate();
    assert!(status.success(), "a clean exit after the limit ({status})");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The operator drives the Dingo, the console is stopped (SIGSTOP) for a second while the
/// operator's last commands wait in the socket; when it resumes, nothing moves.
async fn stall(keep_sending: bool) {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    let before = obs
        .state_where(3.0, "the dingo driving", |s| !bases_still(s))
        .await;
    server.signal("STOP");
    tokio::time::sleep(Duration::from_millis(200)).await;
    if !keep_sending {
        op.silence();
    }
    tokio::time::sleep(Duration::from_millis(800)).await;
    server.signal("CONT");
    let stalled_at = before["tick"].as_u64().expect("tick");
    // Every state produced after the stall: no base command, no motion allowed.
    let deadline = tokio::time::Instant::now() + Duration::from_millis(800);
    let mut after = 0;
    while tokio::time::Instant::now() < deadline {
        let s = obs.state().await;
        if s["tick"].as_u64().expect("tick") <= stalled_at + 1 {
            continue;
        }
        let resumed = s["loop"]["ticks"].as_u64().unwrap_or(0);
        if s["time"].as_f64().unwrap_or(0.0) < before["time"].as_f64().unwrap_or(0.0) + 0.9 {
            continue; // produced before the stop, delivered after it
        }
        after += 1;
        assert!(
            bases_still(&s) && s["safety"]["active"] == false,
            "no motion after the stall (keep_sending = {keep_sending}, tick {resumed}): {}",
            s["robots"][1]["base"]["cmd"]
        );
    }
    assert!(after > 5, "states after the stall: {after}");
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_sent_before_a_stall_move_nothing_after_it() {
    stall(false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watchdog_trip_during_a_stall_needs_a_rearm() {
    stall(true).await;
}
