//! The feed's hub: samples the control loop's latest snapshot (the same `watch` channel the
//! state broadcaster reads, so the loop never waits for it) at `[foxglove] rate_hz`, encodes
//! each channel nobody has subscribed to never and each other one once with the recorder's
//! encoders, and hands the bytes to every subscribed client's bounded queue without waiting:
//! a full queue drops the message and counts it. Events come from the journal's live stream.

use super::wire;
use crate::protocol::event::Event;
use crate::runtime::desk::Desk;
use crate::runtime::journal::{self, JournalShared};
use crate::runtime::snapshot::Snapshot;
use crate::system::System;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};

/// The channels (their ids are index + 1), as in the recording.
pub(crate) const CHANNELS: usize = 4;
const STATE: usize = 0;
const TF: usize = 1;
const SCENE: usize = 2;
const EVENTS: usize = 3;

/// Frames a client's queue holds (about a second of every channel at 50 Hz).
pub(crate) const CLIENT_QUEUE: usize = 256;

/// A frame on its way to one client.
#[derive(Debug)]
pub(crate) enum Outgoing {
    /// A JSON frame (a status).
    Text(String),
    /// A message on a subscription: the payload is shared by every client.
    Data {
        /// The client's subscription id.
        subscription: u32,
        /// Log time, ns.
        time_ns: u64,
        /// The encoded message.
        payload: Arc<Vec<u8>>,
    },
}

/// One connected client, as the hub sees it.
#[derive(Debug)]
pub(crate) struct Subscriber {
    /// Per channel, this client's subscription id.
    subscriptions: Mutex<[Option<u32>; CHANNELS]>,
    tx: mpsc::Sender<Outgoing>,
    /// Frames dropped because its queue was full.
    pub(crate) dropped: AtomicU64,
}

/// Why a subscription request is refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum SubscribeError {
    /// No such channel.
    #[error("there is no channel {0} (the channels are 1 to {CHANNELS})")]
    NoChannel(u32),
    /// The id is in use.
    #[error("subscription id {0} is already in use")]
    IdInUse(u32),
    /// The channel is subscribed already.
    #[error("channel {channel} is already subscribed (as {id})")]
    Twice {
        /// The channel.
        channel: u32,
        /// Its subscription.
        id: u32,
    },
    /// Unsubscribing what is not subscribed.
    #[error("no subscription {0}")]
    Unknown(u32),
}

impl Subscriber {
    fn slots(&self) -> std::sync::MutexGuard<'_, [Option<u32>; CHANNELS]> {
        self.subscriptions
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    /// Per channel (index = channel id − 1), the subscription id, if subscribed (for the fuzz
    /// target's checks).
    #[cfg(feature = "fuzzing")]
    pub(crate) fn subscriptions(&self) -> [Option<u32>; CHANNELS] {
        *self.slots()
    }

    /// Subscribes channel `channel` (1-based) as `id`.
    pub(crate) fn subscribe(&self, id: u32, channel: u32) -> Result<(), SubscribeError> {
        let index = usize::try_from(channel)
            .ok()
            .and_then(|c| c.checked_sub(1))
            .filter(|c| *c < CHANNELS)
            .ok_or(SubscribeError::NoChannel(channel))?;
        let mut slots = self.slots();
        if slots.contains(&Some(id)) {
            return Err(SubscribeError::IdInUse(id));
        }
        if let Some(existing) = slots[index] {
            return Err(SubscribeError::Twice {
                channel,
                id: existing,
            });
        }
        slots[index] = Some(id);
        Ok(())
    }

    /// Ends subscription `id`.
    pub(crate) fn unsubscribe(&self, id: u32) -> Result<(), SubscribeError> {
        let mut slots = self.slots();
        let slot = slots
            .iter_mut()
            .find(|s| **s == Some(id))
            .ok_or(SubscribeError::Unknown(id))?;
        *slot = None;
        Ok(())
    }

    /// Queues a frame without waiting; false (and counted) when the queue is full.
    pub(crate) fn offer(&self, frame: Outgoing) -> bool {
        match self.tx.try_send(frame) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(mpsc::error::TrySendError::Closed(_)) => false,
        }
    }
}

/// The clients and what the hub needs to encode for them.
#[derive(Debug, Default)]
pub(crate) struct Hub {
    clients: Mutex<Vec<Arc<Subscriber>>>,
    /// Clients connected or in their handshake.
    pub(crate) open: AtomicUsize,
    /// Events the hub missed because it was behind the journal's stream.
    pub(crate) missed_events: AtomicU64,
}

impl Hub {
    fn clients(&self) -> std::sync::MutexGuard<'_, Vec<Arc<Subscriber>>> {
        self.clients.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// A new client and the receiving end of its queue.
    pub(crate) fn join(&self) -> (Arc<Subscriber>, mpsc::Receiver<Outgoing>) {
        let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
        let s = Arc::new(Subscriber {
            subscriptions: Mutex::new([None; CHANNELS]),
            tx,
            dropped: AtomicU64::new(0),
        });
        self.clients().push(Arc::clone(&s));
        (s, rx)
    }

    /// Forgets a client.
    pub(crate) fn leave(&self, s: &Arc<Subscriber>) {
        self.clients().retain(|c| !Arc::ptr_eq(c, s));
    }

    /// Which channels someone subscribes to.
    fn wanted(&self) -> [bool; CHANNELS] {
        let mut w = [false; CHANNELS];
        for c in self.clients().iter() {
            for (w, s) in w.iter_mut().zip(c.slots().iter()) {
                *w |= s.is_some();
            }
        }
        w
    }

    /// Hands `payload` of `channel` (index) to every subscriber of it.
    fn publish(&self, channel: usize, time_ns: u64, payload: Vec<u8>) {
        let payload = Arc::new(payload);
        for c in self.clients().iter() {
            let Some(subscription) = c.slots()[channel] else {
                continue;
            };
            c.offer(Outgoing::Data {
                subscription,
                time_ns,
                payload: Arc::clone(&payload),
            });
        }
    }
}

/// What the hub samples and encodes from.
pub(crate) struct Sources {
    /// The system.
    pub(crate) system: Arc<System>,
    /// For the observer count in the state.
    pub(crate) desk: Arc<Desk>,
    /// The loop's latest snapshot.
    pub(crate) snapshots: watch::Receiver<Arc<Snapshot>>,
    /// The recording's state, and the live events.
    pub(crate) journal: Arc<JournalShared>,
    /// `/coop/state` and `/tf` rate, Hz.
    pub(crate) rate_hz: f64,
}

/// Runs the hub until `closing` fires.
pub(crate) async fn run(hub: Arc<Hub>, sources: Sources, mut closing: watch::Receiver<bool>) {
    let Sources {
        system,
        desk,
        snapshots,
        journal,
        rate_hz,
    } = sources;
    let mut events = journal.live.subscribe();
    let mut events_open = true;
    let mut interval = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_tick = None;
    let mut last_scene = None;
    loop {
        tokio::select! {
            _ = closing.changed() => return,
            _ = interval.tick() => {
                let s = Arc::clone(&snapshots.borrow());
                if last_tick == Some(s.output.tick) {
                    continue;
                }
                last_tick = Some(s.output.tick);
                sample(&hub, &system, &desk, &journal, &s, &mut last_scene);
            }
            e = events.recv(), if events_open => match e {
                Ok(event) => {
                    if hub.wanted()[EVENTS] {
                        send_event(&hub, &event);
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    hub.missed_events.fetch_add(n, Ordering::Relaxed);
                }
                Err(broadcast::error::RecvError::Closed) => events_open = false,
            },
        }
    }
}

/// One sample: every wanted channel encoded once and handed out.
fn sample(
    hub: &Hub,
    system: &System,
    desk: &Desk,
    journal: &JournalShared,
    s: &Snapshot,
    last_scene: &mut Option<f64>,
) {
    let wanted = hub.wanted();
    let time = s.output.time;
    let ns = wire::log_time_ns(time);
    if wanted[STATE] {
        let state = journal::encode_state(system, s, desk.observers(), journal.record_state());
        hub.publish(STATE, ns, state.into_bytes());
    }
    if wanted[TF] {
        match journal::encode_tf(system, s) {
            Ok(tf) => hub.publish(TF, ns, tf),
            Err(e) => tracing::warn!("foxglove feed: cannot encode /tf: {e}"),
        }
    }
    if wanted[SCENE] && journal::scene_due(*last_scene, time) {
        *last_scene = Some(time);
        match journal::encode_scene(system, s) {
            Ok(scene) => hub.publish(SCENE, ns, scene),
            Err(e) => tracing::warn!("foxglove feed: cannot encode /scene: {e}"),
        }
    }
}

fn send_event(hub: &Hub, event: &Event) {
    match journal::encode_event(event) {
        Ok(log) => hub.publish(EVENTS, wire::log_time_ns(event.time), log),
        Err(e) => tracing::warn!("foxglove feed: cannot encode an event: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscriptions_follow_the_protocol_rules() {
        let hub = Hub::default();
        let (a, _rx) = hub.join();
        assert_eq!(a.subscribe(0, 1), Ok(()));
        assert_eq!(a.subscribe(0, 2), Err(SubscribeError::IdInUse(0)));
        assert_eq!(
            a.subscribe(5, 1),
            Err(SubscribeError::Twice { channel: 1, id: 0 })
        );
        assert_eq!(a.subscribe(5, 0), Err(SubscribeError::NoChannel(0)));
        assert_eq!(a.subscribe(5, 5), Err(SubscribeError::NoChannel(5)));
        assert_eq!(
            a.subscribe(5, u32::MAX),
            Err(SubscribeError::NoChannel(u32::MAX))
        );
        assert_eq!(hub.wanted(), [true, false, false, false]);
        assert_eq!(a.unsubscribe(9), Err(SubscribeError::Unknown(9)));
        assert_eq!(a.unsubscribe(0), Ok(()));
        assert_eq!(hub.wanted(), [false; CHANNELS]);
        assert_eq!(a.subscribe(0, 2), Ok(()), "an id may be used again");
    }

    #[test]
    fn a_full_queue_drops_and_counts_and_only_subscribers_get_data() {
        let hub = Hub::default();
        let (a, mut rx_a) = hub.join();
        let (b, mut rx_b) = hub.join();
        a.subscribe(7, 2).expect("subscribe");
        for _ in 0..CLIENT_QUEUE + 3 {
            hub.publish(TF, 5, b"{}".to_vec());
        }
        assert_eq!(a.dropped.load(Ordering::Relaxed), 3);
        assert_eq!(b.dropped.load(Ordering::Relaxed), 0);
        assert!(rx_b.try_recv().is_err(), "b subscribed to nothing");
        match rx_a.try_recv() {
            Ok(Outgoing::Data {
                subscription,
                time_ns,
                payload,
            }) => assert_eq!(
                (subscription, time_ns, payload.as_slice()),
                (7, 5, &b"{}"[..])
            ),
            other => panic!("{other:?}"),
        }
        hub.leave(&a);
        hub.publish(TF, 6, b"{}".to_vec());
        assert_eq!(
            a.dropped.load(Ordering::Relaxed),
            3,
            "a left: nothing offered"
        );
    }
}
