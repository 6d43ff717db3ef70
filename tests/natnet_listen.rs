//! `coop-teleop natnet listen` and `natnet decode`, run as the real binary against the real
//! Motive captures in `tests/fixtures/natnet/` sent over UDP loopback. Expected values come
//! from the fixtures' PROVENANCE.md.

use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_coop-teleop");

fn fixture_path(rel: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/natnet")
        .join(rel);
    assert!(path.is_file(), "fixture {} missing", path.display());
    path
}

fn fixture(rel: &str) -> Vec<u8> {
    std::fs::read(fixture_path(rel)).expect("readable fixture")
}

fn v3(name: &str) -> String {
    format!("python_natnet/natnet3/{name}")
}

fn nd(name: &str) -> String {
    format!("natnet-decode/natnet2/{name}")
}

/// Starts the binary with its output piped.
fn spawn(args: &[&str]) -> Child {
    Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// Runs the binary with a deadline; returns its output.
fn run(args: &[&str]) -> Output {
    wait(spawn(args), Duration::from_secs(30))
}

fn wait(mut child: Child, limit: Duration) -> Output {
    let deadline = Instant::now() + limit;
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "the binary did not finish in {limit:?}\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn json_lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn close(v: &Value, want: f64, tol: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - want).abs() <= tol)
}

fn assert_vec(v: &Value, want: &[f64]) {
    let got = v.as_array().expect("array");
    assert_eq!(got.len(), want.len(), "{v}");
    for (g, w) in got.iter().zip(want) {
        assert!(close(g, *w, 5e-6), "{v} vs {want:?}");
    }
}

/// Frame 162734 of `mocapframe_packet_v3.bin`, as PROVENANCE.md describes it.
fn assert_capture_v3(line: &Value, name: Option<&str>) {
    assert_eq!(line["frame"], 162_734, "{line}");
    assert!(close(&line["timestamp"], 1356.1167, 1e-4), "{line}");
    let bodies = line["bodies"].as_array().expect("bodies");
    assert_eq!(bodies.len(), 1, "{line}");
    let b = &bodies[0];
    assert_eq!(b["id"], 2);
    match name {
        Some(n) => assert_eq!(b["name"], n),
        None => assert!(b["name"].is_null(), "{b}"),
    }
    assert_vec(&b["p"], &[0.17445, 1.44713, -0.73430]);
    assert_vec(&b["q"], &[-0.05459, 0.50995, 0.04370, -0.85736]);
    assert_eq!(b["valid"], true);
    let keys: Vec<&str> = line
        .as_object()
        .expect("object")
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(keys, ["frame", "timestamp", "bodies"]);
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port()
}

/// A silent "Motive" command port; returns the socket and its port.
fn command_socket() -> (UdpSocket, u16) {
    let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let port = s.local_addr().expect("addr").port();
    (s, port)
}

/// Motive over unicast, faked: answers CONNECT with the real SERVERINFO and REQUEST_MODELDEF
/// with the real model definitions, checks keep-alives, then sends real frames to the client.
#[test]
fn listen_unicast_to_a_fake_motive() {
    let (motive, port) = command_socket();
    let port = port.to_string();
    let child = spawn(&[
        "natnet",
        "listen",
        "--server",
        "127.0.0.1",
        "--command-port",
        &port,
        "--local",
        "127.0.0.1",
        "--unicast",
        "--json",
        "--count",
        "3",
        "--timeout",
        "20",
    ]);
    let mut buf = [0u8; 4096];
    let (mut client, mut info_sent, mut defs_sent, mut keepalives) = (None, false, false, 0);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !(info_sent && defs_sent && keepalives >= 2) && Instant::now() < deadline {
        let Ok((n, from)) = motive.recv_from(&mut buf) else {
            break;
        };
        client = Some(from);
        let id = u16::from_le_bytes([buf[0], buf[1]]);
        match id {
            0 => {
                assert!(n >= 4 + 264, "CONNECT carries sSender");
                motive
                    .send_to(&fixture(&v3("serverinfo_packet_v3.bin")), from)
                    .expect("send");
                info_sent = true;
            }
            4 => {
                assert_eq!(n, 4, "REQUEST_MODELDEF has no payload");
                motive
                    .send_to(&fixture(&v3("modeldef_packet_v3.bin")), from)
                    .expect("send");
                defs_sent = true;
            }
            10 => keepalives += 1,
            other => panic!("unexpected message id {other} from the client"),
        }
    }
    assert!(
        info_sent && defs_sent && keepalives >= 2,
        "CONNECT, REQUEST_MODELDEF and periodic KEEPALIVE expected"
    );
    let client = client.expect("client address");
    for name in [
        "mocapframe_packet_v3.bin",
        "mocapframe_packet_occluded_v3.bin",
        "mocapframe_packet_v3.bin",
    ] {
        motive.send_to(&fixture(&v3(name)), client).expect("send");
        std::thread::sleep(Duration::from_millis(30));
    }
    let out = wait(child, Duration::from_secs(20));
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 3, "--count 3: {lines:?}");
    assert_capture_v3(&lines[0], Some("RaceQuad"));
    // The occluded capture (another session): body 7, not in these model definitions.
    assert_eq!(lines[1]["frame"], 269_007);
    assert_eq!(lines[1]["bodies"][0]["id"], 7);
    assert!(lines[1]["bodies"][0]["name"].is_null());
    assert_eq!(lines[1]["bodies"][0]["valid"], true);
    assert!(close(&lines[1]["timestamp"], 8966.9, 0.05));
    assert_capture_v3(&lines[2], Some("RaceQuad"));
}

/// Captured frames replayed to the data port, nothing answering on the command port: the
/// layout is inferred per frame (2.9 captures, then a 3.0 one).
#[test]
fn listen_to_replayed_frames_without_motive() {
    let (silent, command_port) = command_socket();
    let data_port = free_udp_port();
    let (command_port, data_port_s) = (command_port.to_string(), data_port.to_string());
    let mut child = spawn(&[
        "natnet",
        "listen",
        "--server",
        "127.0.0.1",
        "--command-port",
        &command_port,
        "--port",
        &data_port_s,
        "--local",
        "127.0.0.1",
        "--json",
        "--count",
        "3",
        "--timeout",
        "20",
    ]);
    // Its CONNECT shows the sockets are bound; nothing answers it.
    let mut buf = [0u8; 2048];
    let (n, _) = silent.recv_from(&mut buf).expect("a CONNECT");
    assert!(n >= 4 && buf[0] == 0, "CONNECT first");
    // Lines are read as they come, so the replay can wait for each.
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let sender = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let target = format!("127.0.0.1:{data_port}");
    let mut lines = Vec::new();
    for name in [
        nd("frame-motive-1.9.0-001.bin"),
        nd("frame-motive-1.9.0-002.bin"),
        v3("mocapframe_packet_v3.bin"),
    ] {
        let packet = fixture(&name);
        let mut got = None;
        for _ in 0..50 {
            sender.send_to(&packet, &target).expect("send");
            if let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) {
                got = Some(line);
                break;
            }
        }
        let line = got.unwrap_or_else(|| panic!("no output for {name}"));
        lines.push(serde_json::from_str::<Value>(&line).expect("JSON"));
    }
    let out = wait(child, Duration::from_secs(20));
    let mut stderr = String::new();
    out.stderr.as_slice().read_to_string(&mut stderr).ok();
    assert!(out.status.success(), "stderr: {stderr}");
    assert_eq!(lines[0]["frame"], 11_823_217);
    assert_eq!(lines[1]["frame"], 11_823_218);
    for l in &lines[..2] {
        assert_eq!(l["bodies"][0]["id"], 2, "{l}");
        assert_eq!(l["bodies"][0]["valid"], true);
        assert!(l["bodies"][0]["name"].is_null());
    }
    assert!(close(&lines[0]["timestamp"], 98526.808, 1e-3));
    assert_capture_v3(&lines[2], None);
    assert!(
        stderr.contains("2.9-2.10") && stderr.contains("3.0-4.0"),
        "the inferred layouts are logged: {stderr}"
    );
}

#[test]
fn listen_times_out_with_a_clear_message() {
    let (_silent, command_port) = command_socket();
    let out = run(&[
        "natnet",
        "listen",
        "--server",
        "127.0.0.1",
        "--command-port",
        &command_port.to_string(),
        "--port",
        &free_udp_port().to_string(),
        "--local",
        "127.0.0.1",
        "--timeout",
        "0.5",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no NatNet frame arrived within 0.5 s"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn decode_real_captures_as_json() {
    let files = [
        fixture_path(&v3("serverinfo_packet_v3.bin")),
        fixture_path(&v3("modeldef_packet_v3.bin")),
        fixture_path(&v3("mocapframe_packet_v3.bin")),
        fixture_path(&v3("modeldef_packet_v3_2.bin")),
    ];
    let mut args = vec!["natnet".to_string(), "decode".into(), "--json".into()];
    args.extend(files.iter().map(|f| f.display().to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = run(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4);
    let info = &lines[0];
    assert_eq!(info["message"], "server_info");
    assert_eq!(info["app"], "Motive");
    assert_eq!(info["app_version"], "2.1.0.0");
    assert_eq!(info["natnet_version"], "3.0.0.0");
    assert_eq!(info["clock_hz"], 3_312_787);
    assert_eq!(info["data_port"], 1511);
    assert_eq!(info["multicast"], true);
    assert_eq!(info["multicast_group"], "239.255.42.99");
    let defs = &lines[1];
    assert_eq!(defs["message"], "model_def");
    assert_eq!(defs["rigid_bodies"][0]["name"], "RaceQuad");
    assert_eq!(defs["rigid_bodies"][0]["id"], 2);
    assert_capture_v3(&lines[2], Some("RaceQuad"));
    let defs = &lines[3];
    assert_eq!(defs["rigid_bodies"][0]["name"], "crossbow");
    assert_eq!(defs["rigid_bodies"][0]["id"], 54);
    assert_eq!(defs["cameras"].as_array().map(Vec::len), Some(4));
}

#[test]
fn decode_real_captures_as_text() {
    let out = run(&[
        "natnet",
        "decode",
        &fixture_path(&v3("serverinfo_packet_v3.bin"))
            .display()
            .to_string(),
        &fixture_path(&v3("modeldef_packet_v3.bin"))
            .display()
            .to_string(),
        &fixture_path(&v3("mocapframe_packet_v3.bin"))
            .display()
            .to_string(),
        &fixture_path("python_natnet/natnet2/serverinfo_packet_v2.bin")
            .display()
            .to_string(),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "Motive 2.1.0.0, NatNet 3.0.0.0, clock 3312787 Hz, data port 1511, multicast 239.255.42.99",
        "rigid body 2 \"RaceQuad\"",
        "frame 162734",
        "body 2 \"RaceQuad\"",
        "p (0.17445, 1.44713, -0.73430)",
        "Motive 1.10.0.0, NatNet 2.10.0.0 (pre-3.0 form",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
    }
}

#[test]
fn decode_legacy_captures() {
    // The "000" file is a 2.5 SERVERINFO: the frames after it decode as 2.5.
    let out = run(&[
        "natnet",
        "decode",
        "--json",
        &fixture_path(&nd("frame-motive-1.5.0-000.bin"))
            .display()
            .to_string(),
        &fixture_path(&nd("frame-motive-1.5.0-001.bin"))
            .display()
            .to_string(),
        &fixture_path(&nd("frame-motive-1.5.0-002.bin"))
            .display()
            .to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    assert_eq!(lines[0]["natnet_version"], "2.5.0.0");
    assert_eq!(lines[1]["frame"], 92_881);
    assert_eq!(lines[2]["frame"], 92_882);
    for l in &lines[1..] {
        assert!(l["timestamp"].is_null(), "no timestamp before 2.6: {l}");
        assert_eq!(l["bodies"][0]["id"], 1);
        assert_eq!(l["bodies"][0]["valid"], true);
    }
    // Forced versions.
    let out = run(&[
        "natnet",
        "decode",
        "--json",
        "--version",
        "2.7",
        &fixture_path(&nd("frame-motive-1.7.2-001.bin"))
            .display()
            .to_string(),
    ]);
    let lines = json_lines(&out);
    assert_eq!(lines[0]["frame"], 411_213);
    assert!(close(&lines[0]["timestamp"], 3426.775, 1e-3));
    let out = run(&[
        "natnet",
        "decode",
        "--json",
        "--version",
        "2.10",
        &fixture_path("python_natnet/natnet2/mocapframe_packet_v2.bin")
            .display()
            .to_string(),
    ]);
    let lines = json_lines(&out);
    assert_eq!(lines[0]["frame"], 109_238);
    assert_eq!(
        lines[0]["bodies"][0]["valid"], false,
        "PROVENANCE: tracking valid = false"
    );
}

#[test]
fn decode_failures_name_the_file_and_fail_the_command() {
    let dir = std::env::temp_dir().join(format!("natnet-decode-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let garbage = dir.join("garbage.bin");
    std::fs::write(&garbage, [7u8, 0, 3, 0, 1, 2, 3]).expect("write");
    let missing = dir.join("missing.bin");
    let good = fixture_path(&v3("mocapframe_packet_v3.bin"));
    let out = run(&[
        "natnet",
        "decode",
        "--json",
        &garbage.display().to_string(),
        &good.display().to_string(),
        &missing.display().to_string(),
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("garbage.bin: does not decode"), "{stderr}");
    assert!(stderr.contains("missing.bin: cannot read it"), "{stderr}");
    assert!(stderr.contains("2 of 3 files did not decode"), "{stderr}");
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 1, "the good file still decodes");
    assert_capture_v3(&lines[0], None);
    // A forced version that does not fit.
    let out = run(&[
        "natnet",
        "decode",
        "--version",
        "3.0",
        &fixture_path(&nd("frame-motive-1.9.0-001.bin"))
            .display()
            .to_string(),
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("frame-motive-1.9.0-001.bin: does not decode"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
