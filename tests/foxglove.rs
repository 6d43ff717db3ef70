//! The live Foxglove feed (issue 12, item 6), against the real binary: a client speaking the
//! Foxglove WebSocket subprotocol gets `serverInfo` and the recording's channels, subscribes
//! and receives messages that decode and validate against the advertised schemas, stops
//! getting them when it unsubscribes, and has every attempt to publish, set parameters or call
//! a service refused with a status error; without the config the port is closed; a wrong
//! subprotocol, a foreign page and one client too many are refused at the handshake.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Opens a feed connection offering `protocols` (and sending `origin`, if any).
async fn open(
    addr: &str,
    protocols: Option<&str>,
    origin: Option<&str>,
) -> Result<(Ws, Option<String>), String> {
    let mut req = format!("ws://{addr}/")
        .into_client_request()
        .expect("a request");
    if let Some(p) = protocols {
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", p.parse().expect("header"));
    }
    if let Some(o) = origin {
        req.headers_mut()
            .insert("Origin", o.parse().expect("header"));
    }
    let connected = tokio::time::timeout(
        Duration::from_secs(10),
        tokio_tungstenite::connect_async(req),
    )
    .await
    .map_err(|_| "handshake timed out".to_string())?;
    match connected {
        Ok((ws, resp)) => {
            let chosen = resp
                .headers()
                .get("Sec-WebSocket-Protocol")
                .and_then(|v| v.to_str().ok())
                .map(str::to_string);
            Ok((ws, chosen))
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(format!(
            "HTTP {}: {}",
            r.status().as_u16(),
            r.body()
                .as_ref()
                .map(|b| String::from_utf8_lossy(b).to_string())
                .unwrap_or_default()
        )),
        Err(e) => Err(e.to_string()),
    }
}

/// The next text frame, as JSON (binary frames in between are skipped).
async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("a frame in time")
            .expect("the connection is open")
            .expect("a frame");
        if let Message::Text(t) = m {
            return serde_json::from_str(t.as_str()).expect("JSON text frame");
        }
    }
}

/// A status frame, skipping data.
async fn next_status(ws: &mut Ws) -> Value {
    let v = next_json(ws).await;
    assert_eq!(v["op"], "status", "{v}");
    v
}

/// One message-data frame: subscription, log time, payload.
fn data(frame: &[u8]) -> (u32, u64, Value) {
    assert_eq!(frame[0], 1, "message data opcode");
    let sub = u32::from_le_bytes(frame[1..5].try_into().expect("4 bytes"));
    let time = u64::from_le_bytes(frame[5..13].try_into().expect("8 bytes"));
    let payload = serde_json::from_slice(&frame[13..]).expect("a JSON payload");
    (sub, time, payload)
}

/// Message-data frames for `window`, by subscription (status frames are kept too).
async fn collect(ws: &mut Ws, window: Duration) -> (BTreeMap<u32, Vec<(u64, Value)>>, Vec<Value>) {
    let mut by_sub: BTreeMap<u32, Vec<(u64, Value)>> = BTreeMap::new();
    let mut texts = Vec::new();
    let end = tokio::time::Instant::now() + window;
    while let Ok(m) = tokio::time::timeout_at(end, ws.next()).await {
        match m.expect("open").expect("a frame") {
            Message::Binary(b) => {
                let (sub, time, v) = data(&b);
                by_sub.entry(sub).or_default().push((time, v));
            }
            Message::Text(t) => texts.push(serde_json::from_str(t.as_str()).expect("JSON")),
            _ => {}
        }
    }
    (by_sub, texts)
}

fn feed_server() -> (Server, String) {
    let server = Server::start_with(&[
        "serve",
        "--config",
        "config/sim-paper.toml",
        "--foxglove",
        "127.0.0.1:0",
    ]);
    let addr = server
        .foxglove
        .clone()
        .expect("the server prints `foxglove feed: ws://ADDR`");
    (server, addr)
}

/// The channels of an `advertise` frame by topic: (id, schema).
fn channels(advertise: &Value) -> BTreeMap<String, (u64, Value)> {
    assert_eq!(advertise["op"], "advertise", "{advertise}");
    advertise["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| {
            assert_eq!(c["encoding"], "json", "{c}");
            assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
            let schema: Value =
                serde_json::from_str(c["schema"].as_str().expect("schema text")).expect("JSON");
            (
                c["topic"].as_str().expect("topic").to_string(),
                (c["id"].as_u64().expect("id"), schema),
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foxglove_client_lists_the_channels_and_gets_messages_that_decode() {
    let (server, addr) = feed_server();
    let (mut ws, chosen) = open(&addr, Some("foxglove.websocket.v1"), None)
        .await
        .expect("the subprotocol is accepted");
    assert_eq!(chosen.as_deref(), Some("foxglove.websocket.v1"));
    let info = next_json(&mut ws).await;
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(
        info["capabilities"],
        json!([]),
        "read-only: no clientPublish, parameters or services"
    );
    let advertised = channels(&next_json(&mut ws).await);
    let names: BTreeMap<&str, &str> = [
        ("/coop/state", "coop.State"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/events", "foxglove.Log"),
    ]
    .into();
    assert_eq!(
        advertised.keys().map(String::as_str).collect::<Vec<_>>(),
        names.keys().copied().collect::<Vec<_>>()
    );
    // Subscribe to every channel, subscription id = 100 + channel id.
    let subs: Vec<Value> = advertised
        .values()
        .map(|(id, _)| json!({"id": 100 + id, "channelId": id}))
        .collect();
    ws.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": subs})
            .to_string()
            .into(),
    ))
    .await
    .expect("send");
    // Events: an operator connects and presses the deadman.
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.3, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
    let (got, texts) = collect(&mut ws, Duration::from_millis(2000)).await;
    assert!(
        texts.is_empty(),
        "no status for a valid subscription: {texts:?}"
    );
    let validators: BTreeMap<u64, jsonschema::Validator> = advertised
        .values()
        .map(|(id, schema)| {
            (
                100 + id,
                jsonschema::validator_for(schema).expect("a valid JSON Schema"),
            )
        })
        .collect();
    for (topic, (id, _)) in &advertised {
        let msgs = got
            .get(&(100 + *id as u32))
            .unwrap_or_else(|| panic!("no message on {topic}"));
        let v = &validators[&(100 + id)];
        for (_, m) in msgs {
            if let Err(e) = v.validate(m) {
                panic!("a {topic} message does not match its advertised schema: {e}\n{m}");
            }
        }
        let times: Vec<u64> = msgs.iter().map(|(t, _)| *t).collect();
        assert!(
            times.windows(2).all(|w| w[0] <= w[1]),
            "{topic}: log times in order"
        );
    }
    let states = &got[&(100 + advertised["/coop/state"].0 as u32)];
    for (t, s) in states {
        let time = s["time"].as_f64().expect("state time");
        assert!(
            (*t as f64 / 1e9 - time).abs() < 1e-6,
            "the log time is the state's time: {t} vs {time}"
        );
    }
    let ticks: Vec<u64> = states
        .iter()
        .filter_map(|(_, s)| s["tick"].as_u64())
        .collect();
    let steps = ticks.last().unwrap_or(&0) - ticks.first().unwrap_or(&0);
    assert!(
        steps > 2 * (ticks.len() as u64 - 1),
        "the state is sampled, not sent every tick: {} states over {steps} ticks",
        ticks.len()
    );
    let tf = &got[&(100 + advertised["/tf"].0 as u32)]
        .last()
        .expect("tf")
        .1;
    let frames: Vec<(&str, &str)> = tf["transforms"]
        .as_array()
        .expect("transforms")
        .iter()
        .map(|t| {
            (
                t["parent_frame_id"].as_str().unwrap_or(""),
                t["child_frame_id"].as_str().unwrap_or(""),
            )
        })
        .collect();
    for pair in [
        ("world", "dingo.base"),
        ("dingo.base", "dingo.arm.mount"),
        ("dingo.arm.mount", "dingo.arm"),
    ] {
        assert!(frames.contains(&pair), "{pair:?} not in {frames:?}");
    }
    let scene = &got[&(100 + advertised["/scene"].0 as u32)]
        .last()
        .expect("scene")
        .1;
    let entities: Vec<&str> = scene["entities"]
        .as_array()
        .expect("entities")
        .iter()
        .filter_map(|e| e["id"].as_str())
        .collect();
    assert!(entities.contains(&"husky.base"), "{entities:?}");
    let logs = &got[&(100 + advertised["/events"].0 as u32)];
    assert!(
        logs.iter().any(|(_, l)| l["message"] == "deadman pressed"),
        "the deadman event is streamed: {logs:?}"
    );

    // Unsubscribing the state stops it; the others go on.
    let state_sub = 100 + advertised["/coop/state"].0;
    ws.send(Message::Text(
        json!({"op": "unsubscribe", "subscriptionIds": [state_sub]})
            .to_string()
            .into(),
    ))
    .await
    .expect("send");
    // Frames queued before the request was read may still arrive: let them drain.
    let _ = collect(&mut ws, Duration::from_millis(500)).await;
    let (after, texts) = collect(&mut ws, Duration::from_millis(700)).await;
    assert!(texts.is_empty(), "{texts:?}");
    assert!(
        !after.contains_key(&(state_sub as u32)),
        "no state after unsubscribing"
    );
    assert!(
        after.contains_key(&(100 + advertised["/tf"].0 as u32)),
        "the other subscriptions go on"
    );
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn publishing_parameters_and_services_are_refused_and_change_nothing() {
    let (_server, addr) = feed_server();
    let (mut ws, chosen) = open(&addr, Some("foxglove.sdk.v1, foxglove.websocket.v1"), None)
        .await
        .expect("handshake");
    assert_eq!(
        chosen.as_deref(),
        Some("foxglove.sdk.v1"),
        "the newer name is preferred"
    );
    let _info = next_json(&mut ws).await;
    let before = next_json(&mut ws).await;
    let attempts = [
        Message::Text(
            json!({"op": "advertise", "channels": [{"id": 1, "topic": "/cmd", "encoding": "json", "schemaName": "cmd"}]})
                .to_string()
                .into(),
        ),
        Message::Binary(vec![1, 1, 0, 0, 0, b'{', b'}'].into()),
        Message::Text(json!({"op": "setParameters", "parameters": [{"name": "rate_hz", "value": 1}]}).to_string().into()),
        Message::Binary(vec![2, 1, 0, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, b'j', b's', b'o', b'n'].into()),
        Message::Text(json!({"op": "fly"}).to_string().into()),
        Message::Text(json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99}]}).to_string().into()),
    ];
    for (i, a) in attempts.into_iter().enumerate() {
        ws.send(a).await.expect("send");
        let s = next_status(&mut ws).await;
        assert_eq!(s["level"], 2, "attempt {i}: an error status: {s}");
        let text = s["message"].as_str().unwrap_or("");
        let says = [
            "read-only",
            "read-only",
            "read-only",
            "read-only",
            "unknown op",
            "no channel 99",
        ][i];
        assert!(text.contains(says), "attempt {i}: {text}");
    }
    // Still the same feed: a second client sees the same channels, and this one still streams.
    let (mut other, _) = open(&addr, Some("foxglove.websocket.v1"), None)
        .await
        .expect("handshake");
    let _ = next_json(&mut other).await;
    assert_eq!(
        next_json(&mut other).await,
        before,
        "the channels are unchanged"
    );
    ws.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": [{"id": 5, "channelId": 1}]})
            .to_string()
            .into(),
    ))
    .await
    .expect("send");
    let (got, _) = collect(&mut ws, Duration::from_millis(500)).await;
    assert!(got.contains_key(&5), "the client still gets data");
}

fn temp_config(name: &str, extra: &str) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/sim-paper.toml")).expect("config");
    let path = std::env::temp_dir().join(format!("coop-fox-{name}-{}.toml", std::process::id()));
    std::fs::write(&path, format!("{text}\n{extra}")).expect("write config");
    path
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_feed_is_off_unless_configured_and_refuses_what_it_should() {
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let off = Server::start("config/sim-paper.toml");
    assert!(off.foxglove.is_none(), "no feed without the config");
    assert!(
        TcpStream::connect(&addr).await.is_err(),
        "nothing listens on {addr}"
    );
    drop(off);

    let config = temp_config(
        "on",
        &format!(
            "[foxglove]\nbind = \"{addr}\"\nmax_clients = 1\nallowed_origins = [\"https://app.foxglove.dev\"]\n"
        ),
    );
    let on = Server::start_with(&["serve", "--config", &config.display().to_string()]);
    assert_eq!(
        on.foxglove.as_deref(),
        Some(addr.as_str()),
        "[foxglove] bind"
    );
    for (protocols, origin, says) in [
        (Some("foxglove.websocket.v2"), None, "HTTP 400"),
        (None, None, "HTTP 400"),
        (
            Some("foxglove.websocket.v1"),
            Some("https://evil.example"),
            "HTTP 403",
        ),
    ] {
        let refused = open(&addr, protocols, origin).await.err();
        assert!(
            refused.as_deref().is_some_and(|r| r.contains(says)),
            "{protocols:?} {origin:?}: {refused:?}"
        );
    }
    let (mut app, _) = open(
        &addr,
        Some("foxglove.websocket.v1"),
        Some("https://app.foxglove.dev"),
    )
    .await
    .expect("the Foxglove app's origin, once allowed, connects");
    assert_eq!(next_json(&mut app).await["op"], "serverInfo");
    assert!(
        open(&addr, Some("foxglove.websocket.v1"), None)
            .await
            .is_err(),
        "max_clients = 1: a second client is turned away"
    );
    drop(app);
    let _ = std::fs::remove_file(&config);
}
