//! `check-config` and `serve` load a config with the same code: a config one refuses, the other
//! refuses with the same message (file, line, field), and a config one accepts, the other starts.
//! Run against the real binary.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn binary() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_coop-teleop"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn shipped(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name),
    )
    .expect("shipped config")
}

/// A scratch directory for one test of this process.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coop-teleop-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    dir
}

/// Runs `serve` on `file` on a free port: `Ok(output)` once it has exited by itself, `Err`
/// (after stopping it) when it started listening instead.
fn serve(file: &Path) -> Result<Output, String> {
    let mut child = binary()
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(file)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn serve");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.starts_with("listening on") {
                let _ = tx.send(line);
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Ok(line) = rx.try_recv() {
            let _ = child.kill();
            let _ = child.wait();
            return Err(line);
        }
        if let Ok(Some(_)) = child.try_wait() {
            return Ok(child.wait_with_output().expect("output"));
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!(
                "serve {} neither started nor failed in 20 s",
                file.display()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn check(file: &Path) -> Output {
    binary()
        .arg("check-config")
        .arg(file)
        .output()
        .expect("check-config")
}

/// The config error in a failed command's stderr (`error: [context: ]<file>:<line>: ...`).
fn config_error(out: &Output, file: &Path) -> String {
    let err = String::from_utf8_lossy(&out.stderr);
    let at = err
        .find(&file.display().to_string())
        .unwrap_or_else(|| panic!("the error names the file: {err}"));
    err[at..].trim().to_string()
}

#[test]
fn check_config_refuses_exactly_what_serve_refuses() {
    let dir = scratch("refusals");
    let optitrack = shipped("legged-optitrack.toml");
    let paper = shipped("sim-paper.toml");
    assert!(optitrack.contains("source = \"natnet\""));
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "simulator-localises-a-real-robot",
            optitrack.replace("source = \"natnet\"", "source = \"simulator\""),
            "cannot localise a1.base",
        ),
        (
            "ros-localisation-without-pose-topic",
            optitrack.replace("source = \"natnet\"", "source = \"ros\""),
            "rosbridge.pose_topic: required",
        ),
        (
            "negative-reach",
            paper.replace("max_radius = 0.75", "max_radius = -0.75"),
            "arm.reach.max_radius",
        ),
        (
            "typo",
            paper.replace("[control]", "[control]\nrate_hzz = 100"),
            "rate_hzz",
        ),
        (
            "strain-freeze-below-warn",
            format!("{paper}\n[control.strain]\nwarn_m = 0.01\nfreeze_m = 0.005\n"),
            "control.strain.freeze_m",
        ),
        (
            "bad-motive-interface",
            optitrack.replace("local = \"192.168.0.50\"", "local = \"eth0\""),
            "localisation.natnet.local",
        ),
        (
            "odometry-localisation-without-odometry",
            optitrack.replace("source = \"natnet\"", "source = \"ros\"").replacen(
                "odom_topic = \"/a1/odom\"",
                "localise_from = \"odometry\"",
                1,
            ),
            "rosbridge.odom_topic: required with localise_from = \"odometry\"",
        ),
        (
            "odometry-localisation-without-start-pose",
            optitrack
                .replace("source = \"natnet\"", "source = \"ros\"")
                .replace(
                    "odom_topic = \"/a1/odom\"",
                    "odom_topic = \"/a1/odom\"\nlocalise_from = \"odometry\"",
                ),
            "rosbridge.odom_start: required with localise_from = \"odometry\"",
        ),
        (
            "odometry-localisation-with-natnet",
            optitrack.replace(
                "odom_topic = \"/a1/odom\"",
                "odom_topic = \"/a1/odom\"\nlocalise_from = \"odometry\"\nodom_start = { p = [0, 0, 0] }",
            ),
            "rosbridge.localise_from: odometry localises a base only with [localisation] source = \"ros\"",
        ),
        (
            "twist-stamped-without-frame",
            optitrack.replacen(
                "cmd_vel_topic = \"/a1/cmd_vel\"",
                "cmd_vel_topic = \"/a1/cmd_vel\"\ncmd_vel_type = \"twist_stamped\"",
                1,
            ),
            "rosbridge.cmd_vel_frame: required with cmd_vel_type = \"twist_stamped\"",
        ),
        (
            "ca-file-without-tls",
            optitrack.replacen(
                "ros_version = 1",
                "ros_version = 1\nca_file = \"lab-ca.pem\"",
                1,
            ),
            "rosbridge.ca_file: a CA file is only used with a wss://",
        ),
        (
            "missing-ca-file",
            optitrack
                .replacen("ws://192.168.0.21:9090", "wss://192.168.0.21:9090", 1)
                .replacen(
                    "ros_version = 1",
                    "ros_version = 1\nca_file = \"no-such-ca.pem\"",
                    1,
                ),
            "rosbridge.ca_file: cannot read CA file",
        ),
        (
            "rosbridge-without-topic",
            optitrack.replacen("cmd_vel_topic", "# cmd_vel_topic", 1),
            "rosbridge.cmd_vel_topic: required",
        ),
    ];
    for (name, text, expected) in cases {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, &text).expect("write");
        let checked = check(&file);
        assert!(!checked.status.success(), "check-config accepts {name}");
        let refusal = config_error(&checked, &file);
        assert!(
            refusal.contains(expected),
            "{name}: expected `{expected}` in: {refusal}"
        );
        assert!(
            refusal.starts_with(&format!("{}:", file.display())),
            "{name}: the error starts with file:line: {refusal}"
        );
        let served = serve(&file).unwrap_or_else(|l| panic!("serve started {name}: {l}"));
        assert!(!served.status.success(), "{name}");
        assert_eq!(
            config_error(&served, &file),
            refusal,
            "{name}: serve and check-config say the same"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_config_check_config_accepts_serve_starts() {
    let dir = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("config"))
        .expect("config dir");
    let mut files: Vec<PathBuf> = dir
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    for file in files {
        let checked = check(&file);
        assert!(
            checked.status.success(),
            "{}: {}",
            file.display(),
            String::from_utf8_lossy(&checked.stderr)
        );
        let summary = String::from_utf8_lossy(&checked.stdout);
        assert!(
            summary.contains("driven by") && summary.contains("localisation:"),
            "the summary says what drives and localises the system: {summary}"
        );
        // Real robots and Motive are absent here: serve still starts (and keeps connecting). A
        // lab's own interface address is not this machine's: that is the machine's business, not
        // the config's (serve names it), so it is replaced by "any interface".
        let text = std::fs::read_to_string(&file).expect("read");
        let here = scratch("accepted").join(file.file_name().expect("name"));
        std::fs::write(
            &here,
            text.replace("local = \"192.168.0.50\"", "local = \"0.0.0.0\""),
        )
        .expect("write");
        match serve(&here) {
            Err(listening) => assert!(listening.contains("127.0.0.1"), "{listening}"),
            Ok(out) => panic!(
                "{} passed check-config but serve refused it: {}",
                file.display(),
                String::from_utf8_lossy(&out.stderr)
            ),
        }
    }
    let _ = std::fs::remove_dir_all(scratch("accepted"));
}
