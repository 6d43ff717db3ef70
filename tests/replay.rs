//! Replay and figures (issue 12), against the real binary: a scripted session is recorded
//! (`serve --record`, an operator driving through groups 1, 4 and 5, SIGTERM), then
//! `coop-teleop replay` serves it — a replay hello, the recorded states in order and equal to
//! the file's, pause, seek both ways, events as the cursor passes them, every command refused —
//! and a truncated copy still replays; `coop-teleop plot` draws every figure from it as
//! well-formed SVG and refuses an unknown one.

mod common;

use common::*;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

/// The recorded session, made once for every test of this file.
fn recording() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| {
        std::thread::spawn(|| {
            tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("runtime")
                .block_on(record_session())
        })
        .join()
        .expect("the scripted session ran")
    })
}

/// Drives `axes` for `secs` with the deadman, then releases it.
async fn drive(op: &mut Operator, axes: [f64; 6], secs: f64) {
    op.arm_and_drive(axes).await;
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    op.set([0.0; 6], false);
    tokio::time::sleep(Duration::from_millis(300)).await;
}

async fn record_session() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coop-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let server = Server::start_recording(&dir);
    let mut op = Operator::connect(&server).await;
    // A live console refuses the replay's controls.
    op.client.send(json!({"type": "seek", "time": 1.0})).await;
    let e = op.client.error("not_replay").await;
    assert!(
        e["message"].as_str().is_some_and(|m| m.contains("seek")),
        "{e}"
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    op.select(1, &["dingo.base"]).await;
    drive(&mut op, [0.6, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0).await;
    op.select(4, &["husky.arm", "dingo.arm"]).await;
    drive(&mut op, [0.0, 0.0, 0.0, 0.8, 0.0, 0.0], 1.0).await;
    drive(&mut op, [0.0, 0.0, 0.0, 0.0, 0.0, 0.8], 1.0).await;
    op.select(5, &["husky.base", "dingo.base"]).await;
    drive(&mut op, [0.5, 0.0, 0.0, 0.0, 0.0, 0.3], 1.5).await;
    let status = server.terminate();
    assert!(status.success(), "{status}");
    the_recording(&dir)
}

/// The recorded states, by tick.
fn recorded_states(file: &Path) -> BTreeMap<u64, Value> {
    let bytes = std::fs::read(file).expect("read");
    mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/coop/state")
        .map(|m| {
            let v: Value = serde_json::from_slice(&m.data).expect("state JSON");
            (v["tick"].as_u64().expect("tick"), v)
        })
        .collect()
}

/// The next `playback` frame (other frames are kept for later).
async fn playback(c: &mut Client) -> Value {
    c.frame("playback").await
}

/// States for `secs`, every other frame kept in `others`.
async fn states_for(c: &mut Client, secs: f64) -> Vec<Value> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    let mut out = Vec::new();
    while let Ok(s) = tokio::time::timeout_at(deadline, c.state()).await {
        out.push(s);
    }
    out
}

fn time(s: &Value) -> f64 {
    s["time"].as_f64().expect("time")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_streams_the_recorded_states_follows_its_cursor_and_moves_nothing() {
    let file = recording();
    let recorded = recorded_states(file);
    let first = *recorded.keys().next().expect("states");
    let (start, end) = (
        time(&recorded[&first]),
        time(recorded.values().last().expect("last")),
    );
    let server = Server::start_replay(file, &["--speed", "2"]);
    let mut c = connect(&server.ws_url("role=observer")).await;
    let replay = &c.hello["replay"];
    assert_eq!(c.hello["role"], "observer");
    assert_eq!(replay["ticks"], recorded.len() as u64, "{replay}");
    assert_eq!(replay["truncated"], false);
    assert!((replay["start"].as_f64().expect("start") - start).abs() < 1e-9);
    assert!((replay["duration"].as_f64().expect("duration") - (end - start)).abs() < 1e-9);
    assert!(
        replay["config"]
            .as_str()
            .is_some_and(|t| t.contains("[[unit]]"))
    );
    assert_eq!(c.hello["system"]["units"].as_array().map(Vec::len), Some(2));
    let name = file.file_name().and_then(|n| n.to_str()).expect("name");
    assert_eq!(replay["file"], name);

    // What the replay sends is what the protocol's schema describes.
    let schema = coop_teleop::protocol::schema();
    let check = jsonschema::validator_for(&schema["server"]).expect("schema");
    assert!(
        check.is_valid(&c.hello),
        "the replay hello matches the schema"
    );

    // Paused at the start: the first state, again and again, never another.
    let s0 = c.state().await;
    assert_eq!(s0, recorded[&first], "the first state is the recorded one");
    let p0 = playback(&mut c).await;
    assert!(check.is_valid(&p0), "{p0}");
    assert_eq!(
        (p0["playing"].clone(), p0["speed"].clone()),
        (json!(false), json!(2.0))
    );
    let still = states_for(&mut c, 1.2).await;
    assert!(!still.is_empty(), "a paused replay keeps the page alive");
    assert!(
        still.iter().all(|s| s["tick"] == first),
        "paused: nothing advances"
    );

    // Playing: in order, each equal to the recorded state of its tick, at about the speed.
    c.send(json!({"type": "play"})).await;
    let played = states_for(&mut c, 1.5).await;
    assert!(
        played.len() > 20,
        "{} states in 1.5 s at 30 Hz",
        played.len()
    );
    for w in played.windows(2) {
        assert!(time(&w[1]) >= time(&w[0]), "in time order");
    }
    // 30 Hz of playback time, whatever the speed: states 1/30 s of recording apart.
    let mut gaps: Vec<f64> = played
        .windows(2)
        .map(|w| time(&w[1]) - time(&w[0]))
        .collect();
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    let tick = 1.0 / c.hello["control"]["rate_hz"].as_f64().expect("rate");
    assert!(
        (median - 1.0 / 30.0).abs() <= tick,
        "the median gap between streamed states is {median} s"
    );
    for s in &played {
        let tick = s["tick"].as_u64().expect("tick");
        assert_eq!(s, &recorded[&tick], "state of tick {tick} as recorded");
    }
    let advanced = time(played.last().expect("played")) - start;
    assert!(
        (1.5..4.5).contains(&advanced),
        "2x for about 1.5 s of real time: {advanced} s of recording"
    );
    // Events arrive as the cursor passes them: the operator's arrival, the first mode change.
    let events: Vec<Value> = c
        .others
        .iter()
        .filter(|v| v["type"] == "event")
        .cloned()
        .collect();
    assert!(
        events.iter().any(|e| e["kind"] == "operator"),
        "the operator event was passed: {events:?}"
    );
    for e in &events {
        assert!(e["time"].as_f64().expect("event time") <= time(played.last().expect("p")) + 1e-9);
    }

    // Pause stops the states advancing.
    c.others.clear();
    c.send(json!({"type": "pause"})).await;
    let paused = c
        .frame_where(2.0, "paused", |v| {
            v["type"] == "playback" && v["playing"] == false
        })
        .await;
    let at = paused["time"].as_f64().expect("time");
    let after = states_for(&mut c, 1.0).await;
    assert!(!after.is_empty());
    assert!(
        after.iter().all(|s| (time(s) - at).abs() < 0.01),
        "paused at {at}: {:?}",
        after.iter().map(time).collect::<Vec<_>>()
    );

    // Seek forward, then back: the state nearest the target comes at once.
    let forward = start + (end - start) * 0.8;
    c.send(json!({"type": "seek", "time": forward})).await;
    let s = c.state_where(2.0, "the seek", |s| time(s) > at + 1.0).await;
    assert!(
        (time(&s) - forward).abs() < 0.01,
        "{} for {forward}",
        time(&s)
    );
    let back = start + 0.3;
    c.send(json!({"type": "seek", "time": back})).await;
    let s = c
        .state_where(2.0, "the seek back", |s| time(s) < forward - 1.0)
        .await;
    assert!((time(&s) - back).abs() < 0.01, "{} for {back}", time(&s));
    c.others.clear();
    let p = c
        .frame_where(2.0, "cursor", |v| v["type"] == "playback")
        .await;
    assert!(p["time"].as_f64().is_some_and(|t| t < forward));

    // Events after the cursor come when played through; a mode event is in this recording.
    c.others.clear();
    c.send(json!({"type": "speed", "speed": 10})).await;
    c.send(json!({"type": "play"})).await;
    let mode = c
        .frame_where(8.0, "a mode event", |v| {
            v["type"] == "event" && v["kind"] == "mode"
        })
        .await;
    assert!(
        mode["message"]
            .as_str()
            .is_some_and(|m| m.contains("group")),
        "{mode}"
    );

    // Nothing can be commanded: every command, a claim, an e-stop, a bad speed.
    for m in [
        json!({"type": "claim", "token": TOKEN}),
        json!({"type": "command", "seq": 1, "axes": [0.5, 0, 0, 0, 0, 0], "deadman": true}),
        json!({"type": "estop"}),
        json!({"type": "select", "group": 1, "targets": []}),
        json!({"type": "record", "on": true}),
    ] {
        c.send(m.clone()).await;
        let e = c.error("replay").await;
        assert!(
            e["message"].as_str().is_some_and(|t| t.contains(name)),
            "{m}: {e}"
        );
    }
    c.send(json!({"type": "speed", "speed": 20})).await;
    c.error("bad_value").await;
    let mut op = connect(&server.ws_url(&format!("role=operator&token={TOKEN}"))).await;
    assert_eq!(op.hello["role"], "observer", "a replay has no operator");
    op.error("replay").await;

    // The HTTP side answers too.
    let (status, body) = http_get(&server, "/healthz").await;
    assert_eq!(status, 200);
    let health: Value = serde_json::from_str(&body).expect("health");
    assert_eq!(health["control_loop"], "replay");
    let (_, body) = http_get(&server, "/api/state").await;
    let state: Value = serde_json::from_str(&body).expect("state");
    assert_eq!(state, recorded[&first]);
    let kinds = event_kinds(&server).await;
    for k in ["recording", "operator", "mode", "deadman"] {
        assert!(kinds.iter().any(|x| x == k), "no `{k}` event in {kinds:?}");
    }
    let (status, page) = http_get(&server, "/").await;
    assert_eq!(status, 200);
    assert!(page.contains("main.js"), "the same console page");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_truncated_recording_replays_up_to_its_last_whole_chunk() {
    let file = recording();
    let bytes = std::fs::read(file).expect("read");
    let recorded = recorded_states(file);
    let cut = std::env::temp_dir().join(format!("coop-replay-cut-{}.mcap", std::process::id()));
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write the cut copy");
    let server = Server::start_replay(&cut, &[]);
    let mut c = connect(&server.ws_url("role=observer")).await;
    let replay = c.hello["replay"].clone();
    assert_eq!(replay["truncated"], true, "{replay}");
    let ticks = replay["ticks"].as_u64().expect("ticks");
    assert!(
        ticks > 100 && ticks < recorded.len() as u64,
        "{ticks} of {} states survive the cut",
        recorded.len()
    );
    let s = c.state().await;
    assert_eq!(&s, recorded.values().next().expect("first"));
    c.send(json!({"type": "seek", "time": 1e9})).await;
    let last = c
        .state_where(2.0, "the end", |v| v["tick"] != s["tick"])
        .await;
    let tick = last["tick"].as_u64().expect("tick");
    assert_eq!(last, recorded[&tick], "the last surviving state is intact");
    let _ = std::fs::remove_file(&cut);
}

fn plot(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .arg("plot")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run plot")
}

/// Points of every polyline and path of an SVG.
fn drawn_points(doc: &roxmltree::Document) -> Vec<usize> {
    doc.descendants()
        .filter_map(|n| match n.tag_name().name() {
            "polyline" => n.attribute("points").map(|p| p.split_whitespace().count()),
            "path" => n
                .attribute("d")
                .map(|d| d.matches(|c: char| c.is_ascii_alphabetic()).count()),
            _ => None,
        })
        .collect()
}

#[test]
fn plot_draws_every_figure_of_the_recording_and_refuses_unknown_ones() {
    let file = recording();
    let f = file.to_str().expect("path");
    let list = plot(&[f, "--list"]);
    assert!(list.status.success());
    let listed = String::from_utf8_lossy(&list.stdout).to_string();
    let figures: Vec<String> = listed
        .lines()
        .filter_map(|l| {
            l.trim_start()
                .strip_prefix("yes")
                .map(|r| r.split_whitespace().next().unwrap_or("").to_string())
        })
        .collect();
    for want in [
        "roll",
        "yaw",
        "ee-xyz",
        "bases",
        "ee-position",
        "strain",
        "follower-error",
    ] {
        assert!(
            figures.iter().any(|f| f == want),
            "`{want}` can be made: {listed}"
        );
    }
    let dir = std::env::temp_dir().join(format!("coop-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let labels = BTreeMap::from([
        (
            "roll",
            vec![
                "y (m)",
                "z (m)",
                "husky.arm",
                "dingo.arm",
                "initial grasp circle",
            ],
        ),
        ("yaw", vec!["x (m)", "y (m)", "husky.arm"]),
        (
            "ee-xyz",
            vec![
                "time (s)",
                "X displacement (m)",
                "Z displacement (m)",
                "dingo.arm",
            ],
        ),
        (
            "bases",
            vec!["time (s)", "x (m)", "y (m)", "husky.base", "difference"],
        ),
        (
            "ee-position",
            vec!["time (s)", "husky.arm position (m)", "dingo.arm z"],
        ),
        (
            "strain",
            vec!["time (s)", "grasp strain (mm)", "measured", "simulated"],
        ),
        (
            "follower-error",
            vec!["time (s)", "formation heading error (deg)", "dingo.base"],
        ),
    ]);
    for figure in &figures {
        let out = dir.join(format!("{figure}.svg"));
        let run = plot(&[f, "--figure", figure, "-o", out.to_str().expect("path")]);
        assert!(
            run.status.success(),
            "{figure}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let text = std::fs::read_to_string(&out).expect("the SVG");
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{figure}: not well-formed XML: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        let most = drawn_points(&doc).into_iter().max().unwrap_or(0);
        assert!(most > 50, "{figure}: the longest line has {most} points");
        let texts: String = doc
            .descendants()
            .filter(|n| n.is_text())
            .filter_map(|n| n.text())
            .collect::<Vec<_>>()
            .join("|");
        assert!(
            texts.contains(file.file_name().and_then(|n| n.to_str()).expect("n")),
            "{figure}: the title names the file"
        );
        for label in &labels[figure.as_str()] {
            assert!(texts.contains(label), "{figure}: no `{label}` in {texts}");
        }
    }
    // Cropped to the first second (group 1 only): no bimanual figure, and it says which can be.
    let out = dir.join("cropped.svg");
    let run = plot(&[
        f,
        "--figure",
        "roll",
        "--to",
        "0.5",
        "-o",
        out.to_str().expect("p"),
    ]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("group 4") && err.contains("ee-xyz"), "{err}");
    let run = plot(&[f, "--figure", "figure-99", "-o", out.to_str().expect("p")]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("figure-99") && err.contains("follower-error"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
