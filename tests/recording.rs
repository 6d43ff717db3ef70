//! Recording and the event log (issue 12), against the real binary: `serve --record DIR` writes
//! every control tick to an MCAP file with the Foxglove channels, finished on SIGTERM and still
//! readable up to its last chunk after a SIGKILL; the event log is streamed, kept and recorded.

mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coop-rec-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The paper's simulation recording into `dir` from the start, and an observer of it.
async fn record_into(dir: &Path) -> (Server, Client) {
    let dir_arg = dir.display().to_string();
    let server = Server::start_with(&[
        "serve",
        "--config",
        "config/sim-paper.toml",
        "--record",
        &dir_arg,
    ]);
    let watcher = connect(&server.ws_url("role=observer")).await;
    (server, watcher)
}

fn the_file(dir: &Path) -> Vec<u8> {
    let entries: Vec<_> = std::fs::read_dir(dir)
        .expect("the recording directory exists")
        .filter_map(Result::ok)
        .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(entries.len(), 1, "one recording in {}", dir.display());
    std::fs::read(entries[0].path()).expect("read the recording")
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
    tokio::time::sleep(Duration::from_millis(1500)).await;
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
    let (_, body) = http_get(&server, "/api/events").await;
    let events: Value = serde_json::from_str(&body).expect("events JSON");
    let kinds: Vec<&str> = events["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter_map(|e| e["kind"].as_str())
        .collect();
    for k in ["recording", "operator", "mode", "deadman"] {
        assert!(kinds.contains(&k), "no `{k}` event in {kinds:?}");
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
    let _ = std::fs::remove_dir_all(&dir);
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
