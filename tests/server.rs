//! The console end to end: the real binary on a free port, real WebSockets and HTTP, the
//! embedded simulator behind it (issue 3's acceptance tests).

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn observers_see_the_same_stream_and_cannot_command() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    let mut observers = Vec::new();
    for _ in 0..3 {
        observers.push(connect(&server.ws_url("role=observer")).await);
    }
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    // Same seq, same state, for everybody.
    let mut by_seq: Vec<std::collections::BTreeMap<u64, String>> = Vec::new();
    for o in observers.iter_mut() {
        let mut m = std::collections::BTreeMap::new();
        for _ in 0..20 {
            let s = o.state().await;
            m.insert(s["seq"].as_u64().expect("seq"), s.to_string());
        }
        by_seq.push(m);
    }
    let mut compared = 0;
    for (seq, text) in &by_seq[0] {
        for other in &by_seq[1..] {
            if let Some(t) = other.get(seq) {
                assert_eq!(t, text, "observers differ at seq {seq}");
                compared += 1;
            }
        }
    }
    assert!(
        compared >= 20,
        "the observers' streams overlap ({compared} comparisons)"
    );
    let s = observers[0].state().await;
    assert_eq!(s["clients"]["observers"], 3);
    assert_eq!(s["clients"]["operator"], true);

    // Every command from an observer is refused and changes nothing.
    let o = &mut observers[1];
    let mode = o.state().await["mode"].clone();
    for msg in [
        json!({"type": "command", "seq": 1, "axes": [1, 0, 0, 0, 0, 0], "deadman": true}),
        json!({"type": "select", "group": 4, "targets": []}),
        json!({"type": "cycle_group"}),
        json!({"type": "reset"}),
    ] {
        o.send(msg.clone()).await;
        let e = o.error("read_only").await;
        assert!(
            e["message"]
                .as_str()
                .is_some_and(|m| m.contains("observer")),
            "{e}"
        );
    }
    let s = o.state().await;
    assert_eq!(s["mode"], mode, "observer messages changed nothing");
    assert_eq!(s["safety"]["estop"], false);
    op.close().await;
}

/// Releases the deadman (sticks held) and returns the first state that applied the release.
async fn release(op: &Operator, obs: &mut Client) -> Value {
    op.set([0.6, 0.0, 0.0, 0.0, 0.0, 0.0], false);
    let release_seq = op.seq.load(std::sync::atomic::Ordering::SeqCst) + 1;
    obs.state_where(3.0, "the release applied", |s| {
        s["operator"]["command_seq"]
            .as_u64()
            .is_some_and(|q| q >= release_seq)
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn releasing_the_deadman_and_disconnecting_stop_motion_within_two_ticks() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    obs.state_where(3.0, "the dingo driving", |s| {
        s["robots"][1]["base"]["cmd"][0].as_f64().unwrap_or(0.0) > 0.0
    })
    .await;

    // Release: the first state that applied the release shows everything stopped.
    let s = release(&op, &mut obs).await;
    assert_eq!(s["safety"]["deadman"], false);
    assert!(bases_still(&s), "bases stopped: {}", s["robots"]);
    assert_eq!(s["motion"]["active"], false);
    let stopped = s["motion"]["changed_tick"].as_u64().expect("tick");
    // The release arrived at command_tick at the latest (later commands repeat it).
    let arrived = s["operator"]["command_tick"].as_u64().expect("tick");
    assert!(
        stopped <= arrived + 2,
        "stopped at tick {stopped}, release arrived by tick {arrived}"
    );

    // Drive again, then drop the connection.
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    obs.state_where(3.0, "driving again", |s| s["motion"]["active"] == true)
        .await;
    op.close().await;
    let s = obs
        .state_where(3.0, "the operator gone", |s| {
            s["operator"]["connected"] == false
        })
        .await;
    assert!(
        bases_still(&s),
        "bases stopped after disconnect: {}",
        s["robots"]
    );
    let gone = s["operator"]["changed_tick"].as_u64().expect("tick");
    let stopped = s["motion"]["changed_tick"].as_u64().expect("tick");
    assert!(
        stopped <= gone + 2,
        "stopped at tick {stopped}, disconnect at tick {gone}"
    );
    // And the simulated base actually comes to rest.
    let s = obs
        .state_where(3.0, "the dingo at rest", |s| {
            s["robots"][1]["base"]["velocity"][0]
                .as_f64()
                .is_some_and(|v| v.abs() < 1e-3)
        })
        .await;
    assert!(bases_still(&s));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn edges_run_ticks_at_once_and_no_flood_speeds_the_loop_up() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    let early = |s: &Value| s["loop"]["early_ticks"].as_u64().expect("loop.early_ticks");
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    obs.state_where(3.0, "the dingo driving", |s| s["motion"]["active"] == true)
        .await;

    // The release is applied by the tick right after the one it arrived in (an early one, or a
    // scheduled one that was due anyway on a loaded machine: which is not asserted).
    let s = release(&op, &mut obs).await;
    assert!(bases_still(&s), "bases stopped: {}", s["robots"]);
    let arrived = s["operator"]["command_tick"].as_u64().expect("tick");
    let stopped = s["motion"]["changed_tick"].as_u64().expect("tick");
    assert!(
        stopped <= arrived + 1,
        "stopped at tick {stopped}, release arrived in tick {arrived}"
    );

    // A flood of edges cannot make the loop run faster than twice its rate: at most one early
    // tick per period. The sticks leave and return to zero, deadman released: a stop is never
    // rate limited, so nothing but the loop's own budget bounds these.
    op.silence();
    let rate = s["loop"]["rate_hz"].as_f64().expect("rate");
    let mut seq = op.seq.load(std::sync::atomic::Ordering::SeqCst) + 10;
    // A state from after the silence (the observer's queue holds older ones).
    tokio::time::sleep(Duration::from_millis(100)).await;
    let quiet = op.seq.load(std::sync::atomic::Ordering::SeqCst);
    let first = obs
        .state_where(3.0, "the last command before the flood", |s| {
            s["operator"]["command_seq"] == quiet
        })
        .await;
    for k in 0..1000 {
        seq += 1;
        let x = if k % 2 == 0 { 0.6 } else { 0.0 };
        op.client
            .send(
                json!({"type": "command", "seq": seq, "axes": [x, 0, 0, 0, 0, 0],
                         "deadman": false}),
            )
            .await;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let last = obs
        .state_where(3.0, "the flood's last command", |s| {
            s["operator"]["command_seq"] == seq
        })
        .await;
    let span = last["time"].as_f64().expect("time") - first["time"].as_f64().expect("time");
    let ticks = last["tick"].as_u64().expect("tick") - first["tick"].as_u64().expect("tick");
    let early_ticks = early(&last) - early(&first);
    assert!(early_ticks > 0, "the flood's edges ran early ticks");
    assert!(
        (ticks as f64) <= 2.0 * rate * span + 2.0,
        "{ticks} ticks in {span:.3} s at {rate} Hz"
    );
    assert!(
        (early_ticks as f64) <= rate * span + 1.0,
        "{early_ticks} early ticks in {span:.3} s at {rate} Hz"
    );
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_command_stream_that_stops_is_zeroed_by_the_watchdog() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.client
        .state_where(3.0, "driving", |s| s["motion"]["active"] == true)
        .await;
    op.silence();
    let s = op
        .client
        .state_where(3.0, "the watchdog", |s| s["safety"]["watchdog"] == true)
        .await;
    assert!(bases_still(&s));
    assert_eq!(s["safety"]["active"], false);
    assert_eq!(
        s["operator"]["connected"], true,
        "still connected, just silent"
    );
    // Fresh commands alone do not resume motion: a watchdog trip needs a re-arm (release the
    // deadman, press it again), as an e-stop reset does.
    op.set([0.6, 0.0, 0.0, 0.0, 0.0, 0.0], true);
    let s = op
        .client
        .state_where(3.0, "commands again", |s| s["safety"]["watchdog"] == false)
        .await;
    assert_eq!(s["safety"]["rearm"], true, "{}", s["safety"]);
    for _ in 0..10 {
        let s = op.client.state().await;
        assert!(bases_still(&s) && s["safety"]["active"] == false);
    }
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.client
        .state_where(3.0, "resumed after the re-arm", |s| !bases_still(s))
        .await;
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_latches_until_reset() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.client.send(json!({"type": "estop"})).await;
    let s = op
        .client
        .state_where(3.0, "e-stop", |s| s["safety"]["estop"] == true)
        .await;
    assert!(bases_still(&s));
    // Deadman held and stick pushed for a second: nothing moves, the latch holds.
    for _ in 0..30 {
        let s = op.client.state().await;
        assert_eq!(s["safety"]["estop"], true);
        assert!(bases_still(&s));
    }
    op.client.send(json!({"type": "reset"})).await;
    let s = op
        .client
        .state_where(3.0, "reset", |s| s["safety"]["estop"] == false)
        .await;
    assert_eq!(
        s["safety"]["rearm"], true,
        "after a reset the deadman must be released first"
    );
    assert!(bases_still(&s));
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    op.client
        .state_where(3.0, "moving again", |s| !bases_still(s))
        .await;
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observer_latches_the_estop_and_cannot_reset_it() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    let mut o = connect(&server.ws_url("role=observer")).await;
    let session = o.hello["session"].as_u64().expect("session");
    o.send(json!({"type": "estop"})).await;
    o.frame_where(3.0, "the observer's e-stop acknowledged", |v| {
        v["type"] == "ack" && v["request"] == "estop"
    })
    .await;
    let s = op
        .client
        .state_where(3.0, "the e-stop latched", |s| s["safety"]["estop"] == true)
        .await;
    assert_eq!(
        s["safety"]["estop_by"],
        json!({"role": "observer", "session": session}),
        "the state says who stopped"
    );
    let event = op
        .client
        .frame_where(3.0, "the e-stop event", |v| {
            v["type"] == "event" && v["kind"] == "estop"
        })
        .await;
    let message = event["message"].as_str().unwrap_or_default();
    assert!(
        message.contains(&format!("by an observer (session {session})")),
        "the event log says who stopped: {message}"
    );
    op.client
        .state_where(3.0, "the bases stopped", bases_still)
        .await;
    // Its reset is refused and changes nothing; the operator's stop does not take the credit.
    o.send(json!({"type": "reset"})).await;
    o.error("read_only").await;
    op.client.send(json!({"type": "estop"})).await;
    for _ in 0..10 {
        let s = op.client.state().await;
        assert_eq!(s["safety"]["estop"], true, "an observer cannot reset");
        assert_eq!(s["safety"]["estop_by"]["role"], "observer");
    }
    op.client.send(json!({"type": "reset"})).await;
    let s = op
        .client
        .state_where(3.0, "the operator's reset", |s| {
            s["safety"]["estop"] == false
        })
        .await;
    assert_eq!(s["safety"]["estop_by"], Value::Null);
    op.client.send(json!({"type": "estop"})).await;
    let s = op
        .client
        .state_where(3.0, "the operator's e-stop", |s| {
            s["safety"]["estop"] == true
        })
        .await;
    assert_eq!(s["safety"]["estop_by"]["role"], "operator");
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_observer_estop_off_observers_stay_read_only() {
    let shipped = std::fs::read_to_string("config/sim-paper.toml").expect("read the config");
    let config = shipped.replacen("[server]\n", "[server]\nobserver_estop = false\n", 1);
    assert_ne!(config, shipped, "sim-paper.toml has a [server] table");
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("no-observer-estop.toml");
    std::fs::write(&path, config).expect("write the config");
    let server = Server::start(path.to_str().expect("a UTF-8 temp path"));
    let mut o = connect(&server.ws_url("role=observer")).await;
    o.send(json!({"type": "estop"})).await;
    o.error("read_only").await;
    for _ in 0..10 {
        assert_eq!(o.state().await["safety"]["estop"], false);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_operator_at_a_time_with_takeover_and_token() {
    let server = Server::start("config/sim-paper.toml");
    let mut first = Operator::connect(&server).await;
    // A second operator without takeover: refused, kept as an observer.
    let mut second = connect(&server.ws_url(&format!("role=operator&token={TOKEN}"))).await;
    assert_eq!(second.hello["role"], "observer");
    second.error("operator_busy").await;
    // A wrong token: refused, observer.
    let mut wrong = connect(&server.ws_url("role=operator&token=nope")).await;
    assert_eq!(wrong.hello["role"], "observer");
    wrong.error("unauthorized").await;
    wrong
        .send(json!({"type": "claim", "token": "still-wrong"}))
        .await;
    wrong.error("unauthorized").await;
    // Takeover: the old operator is told and becomes an observer.
    let mut third =
        connect(&server.ws_url(&format!("role=operator&token={TOKEN}&takeover=1"))).await;
    assert_eq!(third.hello["role"], "operator");
    let told = first.client.frame("role").await;
    assert_eq!(told["role"], "observer");
    assert_eq!(told["reason"], "taken_over");
    first.client.error("read_only").await; // its 50 Hz commands are now refused
    let session = third.hello["session"].clone();
    let s = third
        .state_where(3.0, "the new operator", |s| {
            s["operator"]["session"] == session
        })
        .await;
    assert_eq!(s["operator"]["connected"], true);
    // An observer can claim the role on its own connection once it is free.
    third.send(json!({"type": "release"})).await;
    assert_eq!(third.frame("role").await["role"], "observer");
    second.send(json!({"type": "claim", "token": TOKEN})).await;
    assert_eq!(second.frame("role").await["role"], "operator");
    first.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_a_clear_error_and_changes_nothing() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    let before = op.client.state().await;
    let cases: Vec<(Message, &str)> = vec![
        (Message::Text("{not json".into()), "bad_message"),
        (
            Message::Text(r#"{"type":"anchor_odometry"}"#.into()),
            "no_odometry",
        ),
        (Message::Text("[]".into()), "bad_message"),
        (Message::Text(r#"{"type":"warp"}"#.into()), "unknown_type"),
        (
            Message::Text(
                r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,2],"deadman":true}"#.into(),
            ),
            "bad_value",
        ),
        (
            Message::Text(
                r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,1e999],"deadman":true}"#.into(),
            ),
            "bad_message",
        ),
        (
            Message::Text(r#"{"type":"command","seq":1,"axes":[0,0,0],"deadman":true}"#.into()),
            "bad_value",
        ),
        (
            Message::Text(r#"{"type":"select","group":7}"#.into()),
            "no_such_group",
        ),
        (
            Message::Text(r#"{"type":"select","group":4,"targets":["husky.arm"]}"#.into()),
            "bad_targets",
        ),
        (
            Message::Text(
                r#"{"type":"select","group":5,"targets":["rover.base","husky.base"]}"#.into(),
            ),
            "unknown_part",
        ),
        (
            Message::Text(format!(r#"{{"type":"ping","t":"{}"}}"#, "x".repeat(20_000)).into()),
            "too_large",
        ),
        (Message::Binary(vec![0u8, 1, 2].into()), "bad_message"),
    ];
    for (msg, code) in cases {
        op.client.send_raw(msg).await;
        let e = op.client.error(code).await;
        assert!(!e["message"].as_str().unwrap_or("").is_empty(), "{e}");
    }
    let after = op.client.state().await;
    assert_eq!(after["mode"], before["mode"]);
    assert!(bases_still(&after));
    // Still alive and answering.
    op.client.send(json!({"type": "ping", "t": 42})).await;
    assert_eq!(op.client.frame("pong").await["t"], 42);
    let (status, _) = http_get(&server, "/healthz").await;
    assert_eq!(status, 200);
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_api_serves_state_modes_health_and_the_ui() {
    let server = Server::start("config/sim-paper.toml");
    let (status, body) = http_get(&server, "/healthz").await;
    assert_eq!(status, 200, "{body}");
    let health: Value = serde_json::from_str(&body).expect("json");
    assert_eq!(health["ok"], true);
    let (status, body) = http_get(&server, "/api/state").await;
    assert_eq!(status, 200);
    let state: Value = serde_json::from_str(&body).expect("json");
    assert_eq!(state["type"], "state");
    assert_eq!(state["mode"]["count"], 11);
    assert!(state["robots"].as_array().is_some_and(|r| r.len() == 2));
    let (status, body) = http_get(&server, "/api/modes").await;
    assert_eq!(status, 200);
    let modes: Value = serde_json::from_str(&body).expect("json");
    let cli = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args([
            "modes",
            "--config",
            "config/sim-paper.toml",
            "--json",
            "--list",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run modes");
    let cli: Value = serde_json::from_slice(&cli.stdout).expect("modes --json prints JSON");
    assert_eq!(
        modes, cli,
        "/api/modes is the JSON of `modes --json --list`"
    );
    assert_eq!(modes["modes"].as_array().map(|m| m.len()), Some(11));
    let (status, body) = http_get(&server, "/").await;
    assert_eq!(status, 200);
    assert!(body.contains("<html"), "the UI is served at /");
    let (status, body) = http_get(&server, "/vendor/three/build/three.module.js").await;
    assert_eq!(status, 200);
    assert!(body.contains("REVISION"), "three.js is embedded");
    let (status, _) = http_get(&server, "/no/such/file.js").await;
    assert_eq!(status, 404);
    // A clean shutdown on SIGTERM.
    assert!(server.terminate().success());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_config_loads_runs_and_streams() {
    let expected = [
        ("config/sim-paper.toml", 11, 2),
        ("config/two-fixed-arms.toml", 3, 2),
        ("config/fixed-and-mobile.toml", 6, 2),
        ("config/legged-sim.toml", 11, 2),
        ("config/large.toml", 97, 6),
    ];
    let dir =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/config")).expect("config dir");
    let mut files: Vec<String> = dir
        .filter_map(|e| e.ok())
        .map(|e| format!("config/{}", e.file_name().to_string_lossy()))
        .filter(|f| f.ends_with(".toml"))
        .collect();
    files.sort();
    for f in &files {
        let Some((_, total, robots)) = expected.iter().find(|(name, _, _)| name == f) else {
            // Configs for real hardware are checked, not run here.
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
                .args(["check-config", f])
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .output()
                .expect("check-config");
            assert!(
                out.status.success(),
                "{f}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            continue;
        };
        let server = Server::start(f);
        let mut obs = connect(&server.ws_url("role=observer")).await;
        assert_eq!(obs.hello["modes"]["total"], *total, "{f}");
        let first = obs.state().await;
        let start = std::time::Instant::now();
        let mut last = first.clone();
        while start.elapsed() < Duration::from_secs(2) {
            last = obs.state().await;
        }
        assert!(
            last["seq"].as_u64() > first["seq"].as_u64(),
            "{f}: the stream advances"
        );
        assert!(
            last["tick"].as_u64().unwrap_or(0) > first["tick"].as_u64().unwrap_or(0) + 300,
            "{f}: the loop runs at its rate"
        );
        assert_eq!(
            last["robots"].as_array().map(|r| r.len()),
            Some(*robots),
            "{f}"
        );
        assert_eq!(last["mode"]["count"], *total, "{f}");
        assert!(
            last["safety"]["freeze"]
                .as_array()
                .is_some_and(|f| f.is_empty()),
            "{f}: {}",
            last["safety"]
        );
        for r in last["robots"].as_array().expect("robots") {
            if !r["base"].is_null() {
                assert_eq!(r["base"]["tracked"], true, "{f}: {} localised", r["id"]);
            }
            if !r["arm"].is_null() {
                assert!(
                    r["arm"]["reach_margin"].as_f64().is_some_and(|m| m > 0.0),
                    "{f}: {} starts inside its reach",
                    r["id"]
                );
            }
        }
    }
    assert!(files.len() >= 5, "{files:?}");
}

#[test]
fn modes_and_check_config_commands() {
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("run")
    };
    for (n, m, t) in [(2, 0, 3u64), (2, 1, 6), (2, 2, 11), (6, 4, 97)] {
        let out = run(&[
            "modes",
            "--arms",
            &n.to_string(),
            "--bases",
            &m.to_string(),
            "--json",
        ]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            text.trim().lines().count(),
            1,
            "exactly one JSON object: {text}"
        );
        let v: Value = serde_json::from_str(text.trim()).expect("json");
        assert_eq!(v["total"], t);
        assert_eq!(v["arms"], n);
        let sum: u64 = v["groups"]
            .as_array()
            .expect("groups")
            .iter()
            .map(|g| g["count"].as_u64().expect("count"))
            .sum();
        assert_eq!(sum, t);
    }
    let out = run(&["modes", "--arms", "20", "--list"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at most"));
    let out = run(&["modes", "--arms", "70"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at most 64"));

    // A bad config: the error names the file, the line and the field.
    let dir = std::env::temp_dir().join(format!("coop-teleop-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/sim-paper.toml"
    ))
    .expect("read")
    .replace("max_radius = 0.75", "max_radius = -0.75");
    std::fs::write(&bad, &text).expect("write");
    let line = text
        .lines()
        .position(|l| l.contains("max_radius = -0.75"))
        .expect("line")
        + 1;
    let out = run(&["check-config", bad.to_str().expect("path")]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("bad.toml:{line}")), "{err}");
    assert!(
        err.contains("unit `dingo`") && err.contains("arm.reach.max_radius"),
        "{err}"
    );
    let typo = dir.join("typo.toml");
    std::fs::write(
        &typo,
        text.replace("max_radius = -0.75", "max_radius = 0.75")
            .replace(
                "time_constant_s = 0.05",
                "time_constant_s = 0.05\ntime_constnt_s = 1",
            ),
    )
    .expect("write");
    let out = run(&["check-config", typo.to_str().expect("path")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("time_constnt_s") && err.contains("typo.toml:"),
        "{err}"
    );
    let out = run(&["serve", "--config", typo.to_str().expect("path")]);
    assert!(!out.status.success(), "serve refuses a bad config");
    let _ = std::fs::remove_dir_all(&dir);
    let out = run(&["check-config", "config/sim-paper.toml"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("modes: 11"));
}
