//! A recording read once into memory for replay and figures: the file's compressed chunks that
//! hold `state` messages (kept as they are in the file), an index of every state (its time, tick
//! and where it is), the event log rebuilt from `/events`, and the config attachment.
//!
//! Memory: the chunks stay compressed (zstd), so a recording costs about its file size plus 24
//! bytes per state for the index, and one decompressed chunk (at most
//! [`crate::runtime::journal::CHUNK_BYTES`], 256 KiB) per reader at a time. A file that ends
//! early (the recorder was killed) is read up to its last whole chunk; [`Recording::truncated`]
//! says why it stopped.

use crate::protocol::event::{Event, EventKind, EventLevel};
use mcap::records::{ChunkHeader, Record};
use serde::Deserialize;
use std::collections::HashMap;

/// The topic of the recorded `state` messages.
pub(crate) const STATE_TOPIC: &str = "/coop/state";
/// The topic of the recorded event log (`foxglove.Log`).
pub(crate) const EVENTS_TOPIC: &str = "/events";
/// The name of the config attachment.
pub(crate) const CONFIG_ATTACHMENT: &str = "config.toml";
/// Most events kept from a recording.
pub(crate) const MAX_EVENTS: usize = 10_000;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// Not an MCAP file at all.
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    /// No `/coop/state` message in it.
    #[error(
        "the file holds no `{STATE_TOPIC}` message: not a coop-teleop recording, or cut before its first chunk"
    )]
    NoStates,
    /// The config attachment is missing.
    #[error("the file has no `{CONFIG_ATTACHMENT}` attachment: not a coop-teleop recording")]
    NoConfig,
    /// A chunk that read at indexing time no longer does.
    #[error("chunk {0}: {1}")]
    Chunk(usize, mcap::McapError),
}

/// One indexed state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Entry {
    /// Controller time, seconds.
    pub(crate) time: f64,
    /// Control tick.
    pub(crate) tick: u64,
    /// Which kept chunk holds it.
    chunk: u32,
    /// Its position among that chunk's states.
    slot: u32,
}

/// A chunk of the file, still compressed.
struct Chunk {
    header: ChunkHeader,
    data: Vec<u8>,
}

/// A recording in memory.
pub struct Recording {
    /// The file's name (no directory).
    pub(crate) name: String,
    /// The recorded config (TOML).
    pub(crate) config: String,
    /// Every state, in time order.
    pub(crate) states: Vec<Entry>,
    /// The recorded events, in time order (at most [`MAX_EVENTS`]).
    pub(crate) events: Vec<Event>,
    /// Why reading stopped before the file's end, if it did.
    pub(crate) truncated: Option<String>,
    chunks: Vec<Chunk>,
    state_channels: Vec<u16>,
}

/// The head of a recorded state: what the index needs.
#[derive(Deserialize)]
struct StateHead {
    time: f64,
    tick: u64,
}

/// The parts of a `foxglove.Log` the event log needs.
#[derive(Deserialize)]
struct LogRecord {
    timestamp: LogTime,
    level: u8,
    message: String,
    file: String,
}

#[derive(Deserialize)]
struct LogTime {
    sec: u64,
    nsec: u32,
}

impl Recording {
    /// Reads a whole file's bytes; `name` names it.
    pub fn read(bytes: &[u8], name: &str) -> Result<Recording, RecordingError> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap(
                "it does not start with the MCAP magic bytes".into(),
            ));
        }
        let reader = mcap::read::LinearReader::new_with_options(
            bytes,
            mcap::read::Options::IgnoreEndMagic.into(),
        )
        .map_err(|e| RecordingError::NotMcap(e.to_string()))?;
        let mut topics: HashMap<u16, String> = HashMap::new();
        let mut rec = Recording {
            name: name.to_string(),
            config: String::new(),
            states: Vec::new(),
            events: Vec::new(),
            truncated: None,
            chunks: Vec::new(),
            state_channels: Vec::new(),
        };
        let mut config = None;
        let mut finished = false;
        for record in reader {
            let record = match record {
                Ok(r) => r,
                Err(e) => {
                    rec.truncated = Some(e.to_string());
                    break;
                }
            };
            match record {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Attachment { header, data, .. } if header.name == CONFIG_ATTACHMENT => {
                    config = Some(String::from_utf8_lossy(&data).into_owned());
                }
                Record::Chunk { header, data } => {
                    if let Err(e) = rec.index_chunk(header, data.into_owned(), &mut topics) {
                        rec.truncated = Some(e.to_string());
                        break;
                    }
                }
                Record::DataEnd(_) | Record::Footer(_) => finished = true,
                _ => {}
            }
        }
        if rec.truncated.is_none() && !finished {
            rec.truncated = Some("the file ends before its summary (not finished)".into());
        }
        rec.config = config.ok_or(RecordingError::NoConfig)?;
        if rec.states.is_empty() {
            return Err(RecordingError::NoStates);
        }
        // Written in tick order; a stable sort keeps it so and orders anything that is not.
        rec.states.sort_by(|a, b| a.time.total_cmp(&b.time));
        rec.events.sort_by(|a, b| a.time.total_cmp(&b.time));
        let (start, end) = (rec.start(), rec.end());
        for e in &mut rec.events {
            // The "recording to" event is logged before the first tick, at time 0.
            e.time = e.time.clamp(start, end);
            e.tick = rec.states[nearest(&rec.states, e.time)].tick;
        }
        Ok(rec)
    }

    /// Indexes one chunk's states and events; keeps the chunk when it holds states.
    fn index_chunk(
        &mut self,
        header: ChunkHeader,
        data: Vec<u8>,
        topics: &mut HashMap<u16, String>,
    ) -> Result<(), mcap::McapError> {
        let chunk = self.chunks.len() as u32;
        let mut slot = 0u32;
        let mut entries = Vec::new();
        for record in mcap::read::ChunkReader::new(header.clone(), &data)? {
            match record? {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Message { header: m, data } => match topics.get(&m.channel_id) {
                    Some(t) if t == STATE_TOPIC => {
                        if !self.state_channels.contains(&m.channel_id) {
                            self.state_channels.push(m.channel_id);
                        }
                        if let Ok(head) = serde_json::from_slice::<StateHead>(&data) {
                            entries.push(Entry {
                                time: head.time,
                                tick: head.tick,
                                chunk,
                                slot,
                            });
                        }
                        slot += 1;
                    }
                    Some(t) if t == EVENTS_TOPIC && self.events.len() < MAX_EVENTS => {
                        if let Some(e) = event_of(&data) {
                            self.events.push(e);
                        }
                    }
                    _ => {}
                },
                _ => {}
            }
        }
        if slot > 0 {
            self.states.extend(entries);
            self.chunks.push(Chunk { header, data });
        }
        Ok(())
    }

    /// Controller time of the first state, seconds.
    pub(crate) fn start(&self) -> f64 {
        self.states.first().map_or(0.0, |e| e.time)
    }

    /// Controller time of the last state, seconds.
    pub(crate) fn end(&self) -> f64 {
        self.states.last().map_or(0.0, |e| e.time)
    }

    /// The index of the state nearest `time` (the first of equals).
    pub(crate) fn nearest(&self, time: f64) -> usize {
        nearest(&self.states, time)
    }

    /// Bytes held for the chunks (compressed) and the index.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.chunks.iter().map(|c| c.data.len()).sum::<usize>()
            + self.states.len() * std::mem::size_of::<Entry>()
            + self.events.len() * std::mem::size_of::<Event>()
    }

    /// How many chunks hold states.
    pub(crate) fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    /// Which chunk holds state `i`, and where in it.
    pub(crate) fn locate(&self, i: usize) -> Option<(usize, usize)> {
        self.states
            .get(i)
            .map(|e| (e.chunk as usize, e.slot as usize))
    }

    /// Every state of chunk `chunk`, as recorded (JSON text), in file order.
    pub(crate) fn chunk_states(&self, chunk: usize) -> Result<Vec<String>, RecordingError> {
        let Some(c) = self.chunks.get(chunk) else {
            return Ok(Vec::new());
        };
        let fail = |e| RecordingError::Chunk(chunk, e);
        let mut out = Vec::new();
        for record in mcap::read::ChunkReader::new(c.header.clone(), &c.data).map_err(fail)? {
            if let Record::Message { header, data } = record.map_err(fail)?
                && self.state_channels.contains(&header.channel_id)
            {
                out.push(String::from_utf8_lossy(&data).into_owned());
            }
        }
        Ok(out)
    }
}

/// The index of the entry nearest `time` in time-ordered `states` (0 when empty).
pub(crate) fn nearest(states: &[Entry], time: f64) -> usize {
    let after = states.partition_point(|e| e.time < time);
    match (after.checked_sub(1), states.get(after)) {
        (Some(before), Some(next)) if time - states[before].time <= next.time - time => before,
        (Some(before), None) => before,
        _ => after.min(states.len().saturating_sub(1)),
    }
}

/// The event a recorded `foxglove.Log` stands for (its `file` names the kind, its level maps
/// 2/3/4 to info/warning/error). The parts concerned are not recorded in the log: empty.
fn event_of(data: &[u8]) -> Option<Event> {
    let log: LogRecord = serde_json::from_slice(data).ok()?;
    Some(Event {
        tick: 0,
        time: log.timestamp.sec as f64 + f64::from(log.timestamp.nsec) * 1e-9,
        kind: EventKind::from_rust_name(&log.file)?,
        level: match log.level {
            0..=2 => EventLevel::Info,
            3 => EventLevel::Warning,
            _ => EventLevel::Error,
        },
        parts: Vec::new(),
        message: log.message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(times: &[f64]) -> Vec<Entry> {
        times
            .iter()
            .enumerate()
            .map(|(i, &time)| Entry {
                time,
                tick: i as u64,
                chunk: 0,
                slot: i as u32,
            })
            .collect()
    }

    #[test]
    fn the_nearest_state_is_found_on_both_sides_and_beyond_the_ends() {
        let s = entries(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(nearest(&s, -5.0), 0);
        assert_eq!(nearest(&s, 1.4), 0);
        assert_eq!(nearest(&s, 1.6), 1);
        assert_eq!(nearest(&s, 2.5), 1, "a tie goes to the earlier");
        assert_eq!(nearest(&s, 4.0), 3);
        assert_eq!(nearest(&s, 99.0), 3);
        assert_eq!(nearest(&[], 1.0), 0);
    }

    #[test]
    fn a_recorded_log_is_an_event_again() {
        let log = br#"{"timestamp":{"sec":12,"nsec":500000000},"level":3,"message":"m","name":"coop-teleop","file":"LimitEnd","line":0}"#;
        let e = event_of(log).expect("an event");
        assert_eq!(e.kind, EventKind::LimitEnd);
        assert_eq!(e.level, EventLevel::Warning);
        assert!((e.time - 12.5).abs() < 1e-9);
        for k in EventKind::ALL {
            assert_eq!(EventKind::from_rust_name(&format!("{k:?}")), Some(k));
        }
        assert!(
            event_of(
                br#"{"timestamp":{"sec":1,"nsec":0},"level":2,"message":"m","file":"Teleport"}"#
            )
            .is_none()
        );
    }

    #[test]
    fn what_is_not_mcap_is_refused() {
        assert!(matches!(
            Recording::read(b"hello", "x"),
            Err(RecordingError::NotMcap(_))
        ));
    }
}
