//! The live Foxglove feed (off by default): the Foxglove WebSocket protocol on a port of its
//! own (`[foxglove] bind`, `serve --foxglove ADDR`), with the recording's channels —
//! `/coop/state` (JSON, its JSON Schema), `/tf` (`foxglove.FrameTransforms`), `/scene`
//! (`foxglove.SceneUpdate`) and `/events` (`foxglove.Log`), encoded by the recorder's own
//! encoders — so the Foxglove app connects as one more read-only observer.
//!
//! Read-only: `serverInfo` announces no capability (no client publishing, parameters or
//! services), and whatever a client asks besides subscribing gets a status error and changes
//! nothing; the feed holds no handle to the desk's commands at all.
//!
//! Never in the control loop's way: the [`hub`] samples the same latest-value `watch` channel
//! the state broadcaster reads, and hands each message to every client's bounded queue without
//! waiting (a full queue drops and counts). At most `[foxglove] max_clients` clients (counting
//! those in their handshake); one more is turned away at once.
//!
//! Lifecycle: [`Feed::start`] binds and spawns the accept loop and the hub on the current
//! runtime; [`Feed::stop`] (or dropping the feed) closes the port and every client.

pub(crate) mod hub;
pub(crate) mod session;
pub(crate) mod wire;

use crate::config::FoxgloveConfig;
use crate::runtime::journal;
use crate::web::guard::Allowed;
use anyhow::Context;
use hub::Hub;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tokio::sync::watch;

/// A running feed.
#[derive(Debug)]
pub(crate) struct Feed {
    /// Where it listens.
    pub(crate) addr: SocketAddr,
    stop: watch::Sender<bool>,
}

/// The `serverInfo` and `advertise` frames every client gets first.
fn greeting(system_name: &str, session_id: &str) -> [String; 2] {
    let channels: Vec<wire::Advertised> = journal::channels()
        .into_iter()
        .enumerate()
        .map(|(i, c)| wire::Advertised {
            id: i as u32 + 1,
            topic: c.topic.into(),
            encoding: journal::MESSAGE_ENCODING.into(),
            schema_name: c.schema_name.into(),
            schema: String::from_utf8_lossy(&c.schema).into_owned(),
            schema_encoding: journal::SCHEMA_ENCODING.into(),
        })
        .collect();
    let name = format!("coop-teleop {} ({system_name})", env!("CARGO_PKG_VERSION"));
    let mut metadata = BTreeMap::new();
    metadata.insert("system", system_name.to_string());
    metadata.insert("read_only", "true".to_string());
    [
        wire::ServerOp::ServerInfo {
            name: &name,
            capabilities: [],
            supported_encodings: [],
            metadata,
            session_id,
        }
        .to_json(),
        wire::ServerOp::Advertise {
            channels: &channels,
        }
        .to_json(),
    ]
}

impl Feed {
    /// Binds `bind` and starts serving `sources` (`config` gives the rate, the client cap and
    /// the origins; `allowed_hosts` are the console's `[server] allowed_hosts`).
    pub(crate) async fn start(
        bind: &str,
        config: &FoxgloveConfig,
        allowed_hosts: &[String],
        sources: hub::Sources,
    ) -> anyhow::Result<Feed> {
        let listener = TcpListener::bind(bind)
            .await
            .with_context(|| format!("cannot serve the Foxglove feed on {bind}"))?;
        let addr = listener.local_addr()?;
        let (stop, closing) = watch::channel(false);
        let session_id = time::OffsetDateTime::now_utc().unix_timestamp_nanos() / 1_000_000;
        let hub = Arc::new(Hub::default());
        let shared = Arc::new(session::Shared {
            hub: Arc::clone(&hub),
            allowed: Allowed::new(allowed_hosts, &config.allowed_origins),
            greeting: greeting(&sources.system.name, &session_id.to_string()),
            closing: closing.clone(),
        });
        tokio::spawn(hub::run(Arc::clone(&hub), sources, closing.clone()));
        tokio::spawn(accept(listener, shared, config.max_clients, closing));
        tracing::info!("Foxglove feed on ws://{addr} (read-only)");
        Ok(Feed { addr, stop })
    }

    /// Closes the port and every client.
    pub(crate) fn stop(&self) {
        self.stop.send_replace(true);
    }
}

impl Drop for Feed {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A client's slot, given back when its session ends (or as soon as its handshake is refused).
pub(crate) struct Slot(Arc<Hub>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn accept(
    listener: TcpListener,
    shared: Arc<session::Shared>,
    max_clients: usize,
    mut closing: watch::Receiver<bool>,
) {
    let mut last_refusal_log: Option<Instant> = None;
    loop {
        let (tcp, peer) = tokio::select! {
            _ = closing.changed() => return,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    tracing::warn!("foxglove feed: cannot accept a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let hub = &shared.hub;
        if hub.open.load(Ordering::Relaxed) >= max_clients {
            if last_refusal_log.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                last_refusal_log = Some(Instant::now());
                tracing::warn!(
                    "foxglove feed: refused {peer}: {max_clients} clients already \
                     ([foxglove] max_clients)"
                );
            }
            drop(tcp);
            continue;
        }
        hub.open.fetch_add(1, Ordering::Relaxed);
        let slot = Slot(Arc::clone(hub));
        let shared = Arc::clone(&shared);
        tokio::spawn(session::run(tcp, peer, shared, slot));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_greeting_advertises_the_recordings_channels_with_their_schemas() {
        let [info, advertise] = greeting("paper", "42");
        let info: serde_json::Value = serde_json::from_str(&info).unwrap();
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["capabilities"], serde_json::json!([]));
        let a: serde_json::Value = serde_json::from_str(&advertise).unwrap();
        let channels = a["channels"].as_array().unwrap();
        let specs = journal::channels();
        assert_eq!(channels.len(), specs.len());
        for (i, (c, spec)) in channels.iter().zip(&specs).enumerate() {
            assert_eq!(c["id"], i + 1);
            assert_eq!(c["topic"], spec.topic);
            assert_eq!(c["schemaName"], spec.schema_name);
            assert_eq!(c["encoding"], "json");
            assert_eq!(c["schemaEncoding"], "jsonschema");
            let schema: serde_json::Value =
                serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
            let recorded: serde_json::Value = serde_json::from_slice(&spec.schema).unwrap();
            assert_eq!(schema, recorded);
        }
        assert_eq!(specs.len(), hub::CHANNELS);
    }
}
