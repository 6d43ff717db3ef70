//! Recording and the event log (issue 12), against the real binary: `serve --record DIR` writes
//! every control tick to an MCAP file with the Foxglove channels, finished on SIGTERM and still
//! readable up to its last chunk after a SIGKILL; the event log is streamed, kept and recorded.
//! A scripted session is read back with the project's reader and with Python's `mcap` package
//! (`tests/python/read_mcap.py`, in a virtual environment this test makes under `target/`):
//! every message validates against its channel's schema, the transforms chain to the streamed
//! poses, ticks and times match the run. A recorder stuck on its disk never delays a tick: the
//! loop drops and counts what the recorder cannot take.

mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coop-rec-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The paper's simulation recording into `dir` from the start, and an observer of it.
async fn record_into(dir: &Path) -> (Server, Client) {
    let server = Server::start_recording(dir);
    let watcher = connect(&server.ws_url("role=observer")).await;
    (server, watcher)
}

fn the_file(dir: &Path) -> Vec<u8> {
    std::fs::read(the_recording(dir)).expect("read the recording")
}

/// Messages per topic, read as far as the file goes.
fn topics(bytes: &[u8], lenient: bool) -> BTreeMap<String, Vec<Vec<u8>>> {
    let mut by_topic: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    let stream = mcap::MessageStream::new(bytes).expect("an MCAP file");
    for m in stream {
        match m {
            Ok(m) => by_topic
                .entry(m.channel.topic.clone())
                .or_default()
                .push(m.data.to_vec()),
            Err(e) if lenient => {
                eprintln!("stream ends: {e}");
                break;
            }
            Err(e) => panic!("a finished recording reads to the end: {e}"),
        }
    }
    by_topic
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_is_recorded_to_mcap_and_its_events_are_logged() {
    let dir = temp_dir("term");
    let (server, mut watcher) = record_into(&dir).await;
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    let mut streamed = stream_for(&mut watcher, Duration::from_millis(1500)).await;
    op.set([0.0; 6], false);
    // Then an arm of the other robot, in group 1.
    op.select(1, &["husky.arm"]).await;
    op.arm_and_drive([0.0, 0.4, 0.2, 0.0, 0.0, 0.0]).await;
    streamed.extend(stream_for(&mut watcher, Duration::from_millis(1000)).await);
    op.set([0.0; 6], false);
    let s = watcher
        .state_where(5.0, "recording", |s| s["record"]["active"] == true)
        .await;
    assert!(
        s["record"]["file"]
            .as_str()
            .is_some_and(|f| f.ends_with(".mcap")),
        "{s}"
    );
    // Streamed…
    let deadman = watcher
        .frame_where(5.0, "a deadman event", |v| {
            v["type"] == "event" && v["kind"] == "deadman"
        })
        .await;
    assert_eq!(deadman["message"], "deadman pressed", "{deadman}");
    // …and kept.
    let kinds = event_kinds(&server).await;
    for k in ["recording", "operator", "mode", "deadman"] {
        assert!(kinds.iter().any(|x| x == k), "no `{k}` event in {kinds:?}");
    }
    let status = server.terminate();
    assert!(status.success(), "{status}");

    let bytes = the_file(&dir);
    let topics = topics(&bytes, false);
    let states = &topics["/coop/state"];
    assert!(
        states.len() > 250,
        "{} states for more than 1 s at 250 Hz",
        states.len()
    );
    let first: Value = serde_json::from_slice(&states[0]).expect("state JSON");
    let last: Value = serde_json::from_slice(&states[states.len() - 1]).expect("state JSON");
    let ticks = last["tick"].as_u64().unwrap_or(0) - first["tick"].as_u64().unwrap_or(0);
    assert_eq!(ticks + 1, states.len() as u64, "every tick, none dropped");
    assert_eq!(topics["/tf"].len(), states.len());
    let tf: Value = serde_json::from_slice(topics["/tf"].last().expect("tf")).expect("tf JSON");
    let children: Vec<&str> = tf["transforms"]
        .as_array()
        .expect("transforms")
        .iter()
        .filter_map(|t| t["child_frame_id"].as_str())
        .collect();
    for c in [
        "husky.base",
        "dingo.base",
        "husky.arm.mount",
        "dingo.arm",
        "object",
    ] {
        assert!(children.contains(&c), "no frame {c} in {children:?}");
    }
    assert!(
        topics["/scene"].len() * 5 < states.len(),
        "the scene is decimated"
    );
    let logs: Vec<Value> = topics["/events"]
        .iter()
        .filter_map(|d| serde_json::from_slice(d).ok())
        .collect();
    assert!(
        logs.iter().any(|l| l["message"] == "deadman pressed"),
        "the event log is recorded: {logs:?}"
    );
    let attachments = mcap::read::LinearReader::new(&bytes)
        .expect("records")
        .filter_map(Result::ok)
        .filter_map(|r| match r {
            mcap::records::Record::Attachment { header, data, .. } => {
                Some((header.name, data.len()))
            }
            _ => None,
        })
        .collect::<Vec<_>>();
    assert!(
        attachments
            .iter()
            .any(|(n, len)| n == "config.toml" && *len > 100),
        "{attachments:?}"
    );
    python_reads_it_back(&the_recording(&dir), &streamed);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The states an observer gets for `window`.
async fn stream_for(watcher: &mut Client, window: Duration) -> Vec<Value> {
    let end = tokio::time::Instant::now() + window;
    let mut states = Vec::new();
    while let Ok(s) = tokio::time::timeout_at(end, watcher.state()).await {
        states.push(s);
    }
    states
}

/// The Python reader's report on the recording at `path`, checked against the states an
/// observer was streamed during the run.
fn python_reads_it_back(path: &Path, streamed: &[Value]) {
    let output = Command::new(python())
        .arg(root().join("tests/python/read_mcap.py"))
        .arg(path)
        .output()
        .expect("run tests/python/read_mcap.py");
    assert!(
        output.status.success(),
        "read_mcap.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: Value = serde_json::from_slice(&output.stdout).expect("a JSON report");
    // Every channel, with its schema, and every message valid against it.
    for (topic, schema) in [
        ("/coop/state", "coop.State"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/events", "foxglove.Log"),
    ] {
        let t = &report["topics"][topic];
        assert_eq!(t["schema"], schema, "{topic}: {t}");
        assert_eq!(t["schema_encoding"], "jsonschema", "{topic}: {t}");
        assert_eq!(t["message_encoding"], "json", "{topic}: {t}");
        assert!(t["count"].as_u64().is_some_and(|n| n > 0), "{topic}: {t}");
        assert_eq!(t["invalid"], 0, "{topic}: {}", t["first_error"]);
    }
    assert_eq!(report["attachments"], serde_json::json!(["config.toml"]));
    // Ticks: every one from the first to the last, in order, at its own time.
    let states: Vec<(u64, f64, u64)> = report["states"]
        .as_array()
        .expect("states")
        .iter()
        .map(|s| {
            (
                s[0].as_u64().expect("tick"),
                s[1].as_f64().expect("time"),
                s[2].as_u64().expect("log time"),
            )
        })
        .collect();
    let (first, last) = (states[0].0, states[states.len() - 1].0);
    assert_eq!(
        last - first + 1,
        states.len() as u64,
        "every tick from {first} to {last}"
    );
    assert!(
        states
            .windows(2)
            .all(|w| w[1].0 == w[0].0 + 1 && w[1].1 > w[0].1)
    );
    for (tick, time, log_time) in &states {
        assert!(
            (*log_time as f64 - time * 1e9).abs() < 2.0,
            "tick {tick}: log time {log_time} ns is the state's time {time} s"
        );
    }
    assert_eq!(report["topics"]["/tf"]["count"], states.len() as u64);
    // The run: every state the observer was streamed is in the file, same tick, same time.
    let by_tick: BTreeMap<u64, f64> = states.iter().map(|(k, t, _)| (*k, *t)).collect();
    assert!(streamed.len() > 30, "{} states streamed", streamed.len());
    for s in streamed {
        let tick = s["tick"].as_u64().expect("tick");
        if tick == 0 {
            // What a client sees before the loop's first tick: not a tick, not recorded.
            continue;
        }
        assert_eq!(
            by_tick.get(&tick).copied(),
            s["time"].as_f64(),
            "the streamed tick {tick} is recorded at its time"
        );
    }
    // The transforms chain world → base → mount → EE to the poses of the state at their time…
    let chain = &report["chain"];
    // (Every base and EE pose a state has, from the first tick on which the simulator has
    // reported one: a state without it has nothing to compare.)
    assert_eq!(
        chain["unmatched"], 0,
        "a pose without its chain of transforms"
    );
    let checked = chain["checked"].as_u64().unwrap_or(0);
    assert!(
        checked > 3 * states.len() as u64,
        "{checked} poses chained in {} states of 2 bases and 2 arms",
        states.len()
    );
    assert!(
        chain["max_position_error_m"]
            .as_f64()
            .is_some_and(|e| e < 1e-9),
        "{}",
        chain["max_position_error_m"]
    );
    assert!(
        chain["max_angle_error_rad"]
            .as_f64()
            .is_some_and(|e| e < 1e-6),
        "{}",
        chain["max_angle_error_rad"]
    );
    let paths: Vec<&str> = chain["paths"]
        .as_array()
        .expect("paths")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for p in [
        "dingo.arm <- dingo.arm.mount <- dingo.base <- world",
        "husky.arm <- husky.arm.mount <- husky.base <- world",
    ] {
        assert!(paths.contains(&p), "{p} not in {paths:?}");
    }
    // …and to the EE poses the observer was streamed, which moved.
    let mut moved = 0.0f64;
    let mut first_ee: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    for s in streamed {
        let tick = s["tick"].as_u64().expect("tick").to_string();
        for robot in s["robots"].as_array().expect("robots") {
            let Some(ee) = robot["arm"]["ee"]["p"].as_array() else {
                continue;
            };
            let ee = [0, 1, 2].map(|k| ee[k].as_f64().expect("ee"));
            let frame = format!("{}.arm", robot["id"].as_str().expect("id"));
            let chained = chain["ee_by_tick"][&tick][&frame]
                .as_array()
                .unwrap_or_else(|| panic!("no chained {frame} at tick {tick}"));
            let chained = [0, 1, 2].map(|k| chained[k].as_f64().expect("p"));
            assert!(
                dist(ee, chained) < 1e-9,
                "tick {tick} {frame}: {ee:?} vs {chained:?}"
            );
            let start = *first_ee.entry(frame).or_insert(ee);
            moved = moved.max(dist(start, ee));
        }
    }
    assert!(moved > 0.01, "the scripted session moved an EE ({moved} m)");
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python of a virtual environment under `target/py-mcap` with the packages of
/// `tests/python/requirements.txt`, made (with `python3 -m venv` and pip, from PyPI or pip's
/// cache) when it is missing or older than that file. Needs Python 3 with venv; a missing one
/// fails the test with what to install, never a skip.
fn python() -> PathBuf {
    static READY: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);
    let mut ready = READY.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = ready.as_ref() {
        return p.clone();
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"));
    let venv = target.join("py-mcap");
    let python = venv.join("bin/python");
    let requirements = root().join("tests/python/requirements.txt");
    let marker = venv.join("installed-requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).expect("tests/python/requirements.txt");
    if std::fs::read_to_string(&marker).ok().as_deref() != Some(wanted.as_str()) {
        let made = Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(&venv)
            .status();
        assert!(
            made.is_ok_and(|s| s.success()),
            "cannot make a Python virtual environment: the recording test reads MCAP back \
             with Python's `mcap` package and needs Python 3 with venv (Debian/Ubuntu: \
             `sudo apt-get install python3 python3-venv`)"
        );
        let installed = Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "-r",
            ])
            .arg(&requirements)
            .status();
        assert!(
            installed.is_ok_and(|s| s.success()),
            "pip could not install tests/python/requirements.txt into {}",
            venv.display()
        );
        std::fs::write(&marker, wanted).expect("write the marker");
    }
    *ready = Some(python.clone());
    python
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_a_sigkill_the_recording_reads_up_to_its_last_chunk() {
    let dir = temp_dir("kill");
    let (server, mut watcher) = record_into(&dir).await;
    watcher
        .state_where(5.0, "a second recorded", |s| {
            s["record"]["messages"].as_u64().is_some_and(|n| n > 600)
        })
        .await;
    server.signal_and_wait("KILL");
    let bytes = the_file(&dir);
    let topics = topics(&bytes, true);
    let states = topics.get("/coop/state").map_or(0, Vec::len);
    assert!(states > 50, "only {states} states survived the SIGKILL");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The thread of process `pid` called `name`.
fn thread_of(pid: u32, name: &str) -> i32 {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .expect("the server's threads")
        .filter_map(Result::ok)
        .find(|t| std::fs::read_to_string(t.path().join("comm")).is_ok_and(|c| c.trim() == name))
        .and_then(|t| t.file_name().to_str().and_then(|n| n.parse().ok()))
        .unwrap_or_else(|| panic!("no `{name}` thread in process {pid}"))
}

/// Stops thread `tid` of process `pid` for `hold`, as a write to a hung disk would leave it:
/// blocked in a system call (a stop that lands while it runs in user space, where it could
/// hold a lock a real blocked write never holds, is let go and tried again). Uses ptrace on
/// that one thread only (root, or CAP_SYS_PTRACE); the other threads run on.
fn stop_thread_for(pid: u32, tid: i32, hold: Duration) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let null = std::ptr::null_mut::<libc::c_void>();
        for _ in 0..200 {
            // SAFETY: ptrace and waitpid on a thread id, with no memory passed but `status`.
            unsafe {
                if libc::ptrace(libc::PTRACE_SEIZE, tid, null, null) != 0 {
                    panic!(
                        "cannot ptrace the journal thread (the test needs root or \
                         CAP_SYS_PTRACE): {}",
                        std::io::Error::last_os_error()
                    );
                }
                assert_eq!(libc::ptrace(libc::PTRACE_INTERRUPT, tid, null, null), 0);
                let mut status = 0;
                assert_eq!(libc::waitpid(tid, &mut status, libc::__WALL), tid);
            }
            let syscall = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/syscall"))
                .unwrap_or_default();
            let in_syscall = syscall
                .split_whitespace()
                .next()
                .and_then(|n| n.parse::<i64>().ok())
                .is_some_and(|n| n >= 0);
            if in_syscall {
                std::thread::sleep(hold);
            }
            // SAFETY: as above; the thread is in a ptrace stop.
            unsafe {
                assert_eq!(libc::ptrace(libc::PTRACE_DETACH, tid, null, null), 0);
            }
            if in_syscall {
                return;
            }
            std::thread::sleep(Duration::from_millis(3));
        }
        panic!("the journal thread was never caught in a system call");
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorder_stuck_on_its_disk_never_delays_a_tick() {
    let dir = temp_dir("stuck");
    let (server, mut watcher) = record_into(&dir).await;
    let before = watcher
        .state_where(5.0, "recording under way", |s| {
            s["record"]["messages"].as_u64().is_some_and(|n| n > 500)
        })
        .await;
    assert_eq!(before["record"]["dropped"], 0, "{}", before["record"]);
    // The journal's queue holds two seconds of ticks: stop its thread for four.
    let journal = thread_of(server.pid(), "journal");
    let stopped = stop_thread_for(server.pid(), journal, Duration::from_secs(4));
    let during = stream_for(&mut watcher, Duration::from_millis(4500)).await;
    stopped
        .join()
        .expect("the journal thread was stopped and let go");
    let resumed = before["time"].as_f64().unwrap_or(0.0) + 5.0;
    let after = watcher
        .state_where(5.0, "a state after the stop", |s| {
            s["time"].as_f64().is_some_and(|t| t > resumed)
        })
        .await;
    // The loop kept its rate throughout: the state's own figures (the console clock), not the
    // test's wall clock. A loop that waited for the recorder would stand still for two seconds:
    // 500 overruns and a lateness of 2000 ms.
    let stats = |s: &Value, k: &str| s["loop"][k].as_f64().unwrap_or(f64::NAN);
    let ticks = stats(&after, "ticks") - stats(&before, "ticks");
    let overruns = stats(&after, "overruns") - stats(&before, "overruns");
    let span = after["time"].as_f64().unwrap_or(0.0) - before["time"].as_f64().unwrap_or(0.0);
    assert!(span > 4.0, "{span} s between the two states");
    assert!(
        ticks + overruns >= 0.95 * span * 250.0,
        "{ticks} ticks and {overruns} overruns in {span} s at 250 Hz"
    );
    assert!(
        overruns <= 0.02 * ticks,
        "{overruns} overruns in {ticks} ticks while the recorder was stuck"
    );
    let worst = during
        .iter()
        .chain([&after])
        .map(|s| stats(s, "late_max_ms"))
        .fold(0.0, f64::max);
    assert!(
        worst < 200.0,
        "a tick woke {worst} ms late while the recorder was stuck"
    );
    let ticks_seen: Vec<u64> = during.iter().filter_map(|s| s["tick"].as_u64()).collect();
    assert!(
        ticks_seen.windows(2).all(|w| w[1] > w[0]) && ticks_seen.len() > 60,
        "the state stream went on: {} states",
        ticks_seen.len()
    );
    // The ticks the recorder could not take are counted, and are exactly the ones missing.
    let dropped = after["record"]["dropped"].as_u64().unwrap_or(0);
    assert!(
        dropped > 100,
        "{dropped} ticks dropped over two seconds the queue could not hold"
    );
    let status = server.terminate();
    assert!(status.success(), "{status}");
    let bytes = the_file(&dir);
    let ticks: Vec<u64> = topics(&bytes, false)["/coop/state"]
        .iter()
        .map(|d| {
            serde_json::from_slice::<Value>(d).expect("state JSON")["tick"]
                .as_u64()
                .expect("tick")
        })
        .collect();
    let span = ticks[ticks.len() - 1] - ticks[0] + 1;
    assert_eq!(
        span - ticks.len() as u64,
        dropped,
        "the ticks missing from the file are the ones counted as dropped"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
