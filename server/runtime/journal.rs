//! The journal: a thread that sees every tick's snapshot, after the loop and never in its way.
//! It keeps the event log (what changed between two ticks, in words: [`Event`]), streams the
//! events to clients, and — while recording — writes every tick to an MCAP file.
//!
//! Lifecycle: [`Journal::start`] spawns the thread; the loop hands it each snapshot with
//! [`JournalSender::offer`], which never blocks (a full queue drops the tick and counts it);
//! [`Journal::record`] starts or stops a recording; dropping every sender ends the thread,
//! which finishes the file (its summary and index) first.
//!
//! The MCAP file (zstd-compressed chunks of at most [`CHUNK_BYTES`], so a SIGKILL loses at most
//! the chunk being filled, about a third of a second at 250 Hz): `/coop/state` (every tick, the
//! `state` message, JSON with its JSON Schema), `/tf` (`foxglove.FrameTransforms`: world → base,
//! base → mount or world → mount, mount → EE, world → object), `/scene`
//! (`foxglove.SceneUpdate`, 30 Hz: the bases as boxes, the object as a sphere, the EEs and
//! their targets as small spheres), `/events` (`foxglove.Log`), and the config as an
//! attachment. The Foxglove app opens it and shows the robots in 3D and plots any field. The
//! channel list and the encoders ([`channels`], [`encode_state`], [`encode_tf`],
//! [`encode_scene`], [`encode_event`]) are shared with the live Foxglove feed
//! (`crate::foxglove`), so a file and the feed cannot differ.

use super::desk::Desk;
use super::snapshot::{Snapshot, freeze_state};
use crate::control::StrainLevel;
use crate::control::gripper::GripperState;
use crate::geometry::Iso;
use crate::modes::{Mode, describe};
use crate::protocol::ServerMessage;
use crate::protocol::event::{Event, EventKind, EventLevel};
use crate::protocol::state::{FreezeCode, RecordState, StopRole};
use crate::system::{Part, System};
use schemars::JsonSchema;
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::sync::broadcast;

/// Events kept for `GET /api/events`.
pub(crate) const KEPT_EVENTS: usize = 500;
/// Uncompressed bytes per MCAP chunk.
pub(crate) const CHUNK_BYTES: u64 = 256 * 1024;
/// The scene is written at most this often, Hz.
pub(crate) const SCENE_HZ: f64 = 30.0;

/// What the journal shares with the rest of the console.
#[derive(Debug)]
pub(crate) struct JournalShared {
    dropped: AtomicU64,
    written: AtomicU64,
    file: Mutex<Option<(bool, String)>>,
    events: Mutex<VecDeque<Event>>,
    /// Every event as it happens.
    pub(crate) live: broadcast::Sender<Arc<Event>>,
}

impl JournalShared {
    /// The recording, for the state.
    pub(crate) fn record_state(&self) -> RecordState {
        let file = self
            .file
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        RecordState {
            active: file.as_ref().is_some_and(|(on, _)| *on),
            file: file.map(|(_, f)| f),
            messages: self.written.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }

    /// The kept events, oldest first.
    pub(crate) fn events(&self) -> Vec<Event> {
        self.events
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .cloned()
            .collect()
    }
}

/// The loop's end: hands snapshots over without waiting.
#[derive(Clone, Debug)]
pub(crate) struct JournalSender {
    tx: SyncSender<Arc<Snapshot>>,
    shared: Arc<JournalShared>,
}

impl JournalSender {
    /// Hands a tick over; when the journal is behind, the tick is dropped and counted.
    pub(crate) fn offer(&self, snapshot: &Arc<Snapshot>) {
        match self.tx.try_send(Arc::clone(snapshot)) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Asks the journal to start recording into a directory, or to stop.
#[derive(Debug)]
enum Control {
    Start(PathBuf),
    Stop,
}

/// The journal's handle.
#[derive(Debug)]
pub(crate) struct Journal {
    /// Shared state.
    pub(crate) shared: Arc<JournalShared>,
    control: Mutex<std::sync::mpsc::Sender<Control>>,
    /// Where `record` without a directory goes.
    default_dir: PathBuf,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl Journal {
    /// Starts the journal thread for `system` at `rate_hz`; `config_text` is attached to every
    /// recording. With `record_from_start`, a recording into that directory is opened before
    /// the thread takes its first tick, so it holds every tick of the loop from tick 1.
    /// Returns the handle and the loop's sender.
    pub(crate) fn start(
        system: Arc<System>,
        desk: Arc<Desk>,
        rate_hz: f64,
        config_text: String,
        default_dir: PathBuf,
        record_from_start: Option<PathBuf>,
    ) -> std::io::Result<(Journal, JournalSender)> {
        let capacity = ((rate_hz * 2.0) as usize).max(64);
        let (tx, rx) = std::sync::mpsc::sync_channel(capacity);
        let (control_tx, control_rx) = std::sync::mpsc::channel();
        let (live, _) = broadcast::channel(256);
        let shared = Arc::new(JournalShared {
            dropped: AtomicU64::new(0),
            written: AtomicU64::new(0),
            file: Mutex::new(None),
            events: Mutex::new(VecDeque::with_capacity(KEPT_EVENTS)),
            live,
        });
        let worker = Worker {
            system,
            desk,
            shared: Arc::clone(&shared),
            config_text,
            previous: None,
            recorder: None,
            now: (0, 0.0),
        };
        let thread = std::thread::Builder::new()
            .name("journal".into())
            .spawn(move || worker.run(record_from_start, rx, control_rx))?;
        Ok((
            Journal {
                shared: Arc::clone(&shared),
                control: Mutex::new(control_tx),
                default_dir,
                thread: Mutex::new(Some(thread)),
            },
            JournalSender { tx, shared },
        ))
    }

    /// Starts recording into `dir` (the default directory when `None`), or stops.
    pub(crate) fn record(&self, on: bool, dir: Option<&Path>) {
        let c = if on {
            Control::Start(dir.unwrap_or(&self.default_dir).to_path_buf())
        } else {
            Control::Stop
        };
        let _ = self
            .control
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .send(c);
    }

    /// Waits for the thread to finish (once every sender is gone), up to `limit`.
    pub(crate) fn join(&self, limit: Duration) {
        self.record(false, None);
        let handle = self
            .thread
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some(h) = handle {
            let deadline = std::time::Instant::now() + limit;
            while !h.is_finished() && std::time::Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
    }
}

struct Worker {
    system: Arc<System>,
    desk: Arc<Desk>,
    shared: Arc<JournalShared>,
    config_text: String,
    previous: Option<Digest>,
    recorder: Option<Recorder>,
    /// Tick and controller time of the latest snapshot, for events of the journal's own.
    now: (u64, f64),
}

impl Worker {
    fn run(
        mut self,
        record_from_start: Option<PathBuf>,
        rx: Receiver<Arc<Snapshot>>,
        control: Receiver<Control>,
    ) {
        if let Some(dir) = record_from_start {
            self.control(Control::Start(dir));
        }
        loop {
            while let Ok(c) = control.try_recv() {
                self.control(c);
            }
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(snapshot) => self.tick(&snapshot),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        self.stop_recording(None);
    }

    fn control(&mut self, c: Control) {
        match c {
            Control::Start(dir) => {
                if self.recorder.is_some() {
                    return;
                }
                match Recorder::create(&dir, &self.config_text) {
                    Ok(r) => {
                        let file = r.path.display().to_string();
                        tracing::info!("recording to {file}");
                        *self
                            .shared
                            .file
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner) = Some((true, file.clone()));
                        self.shared.written.store(0, Ordering::Relaxed);
                        self.recorder = Some(r);
                        self.note(Event {
                            tick: self.now.0,
                            time: self.now.1,
                            kind: EventKind::Recording,
                            level: EventLevel::Info,
                            parts: vec![],
                            message: format!("recording to {file}"),
                        });
                    }
                    Err(e) => {
                        tracing::error!("cannot record into {}: {e}", dir.display());
                        self.note(Event {
                            tick: self.now.0,
                            time: self.now.1,
                            kind: EventKind::Recording,
                            level: EventLevel::Error,
                            parts: vec![],
                            message: format!("cannot record into {}: {e}", dir.display()),
                        });
                    }
                }
            }
            Control::Stop => self.stop_recording(None),
        }
    }

    /// Stops the recording: asked to (`failure` is `None`), or because a write failed (a full
    /// disk, a file-size limit), which the event log reports as a warning with the reason.
    fn stop_recording(&mut self, failure: Option<RecordError>) {
        let Some(r) = self.recorder.take() else {
            return;
        };
        let file = r.path.display().to_string();
        // After a failed write this may fail the same way: what is on disk then reads up to its
        // last whole chunk.
        match r.finish() {
            Ok(()) => tracing::info!("recording finished: {file}"),
            Err(e) => tracing::error!("recording {file} could not be finished: {e}"),
        }
        if let Some((active, f)) = self
            .shared
            .file
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .as_mut()
        {
            *active = false;
            f.clone_from(&file);
        }
        let (tick, time) = self.now;
        let (level, message) = match failure {
            None => (EventLevel::Info, format!("recording stopped: {file}")),
            Some(e) => (
                EventLevel::Warning,
                format!("recording stopped, a write failed: {e} ({file})"),
            ),
        };
        self.note(Event {
            tick,
            time,
            kind: EventKind::Recording,
            level,
            parts: vec![],
            message,
        });
    }

    fn note(&mut self, event: Event) {
        let mut kept = self
            .shared
            .events
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if kept.len() >= KEPT_EVENTS {
            kept.pop_front();
        }
        kept.push_back(event.clone());
        drop(kept);
        if let Some(r) = self.recorder.as_mut()
            && let Err(e) = r.event(&event)
        {
            tracing::warn!("cannot record an event: {e}");
        }
        let _ = self.shared.live.send(Arc::new(event));
    }

    fn tick(&mut self, s: &Snapshot) {
        self.now = (s.output.tick, s.output.time);
        let digest = Digest::of(&self.system, s);
        if let Some(previous) = self.previous.take() {
            for e in changes(&self.system, &previous, &digest, s) {
                self.note(e);
            }
        }
        self.previous = Some(digest);
        if let Some(r) = self.recorder.as_mut() {
            let state = encode_state(
                &self.system,
                s,
                self.desk.observers(),
                self.shared.record_state(),
            );
            match r.tick(&self.system, s, &state) {
                Ok(n) => {
                    self.shared.written.fetch_add(n, Ordering::Relaxed);
                }
                Err(e) => {
                    tracing::error!("recording failed, stopping it: {e}");
                    self.stop_recording(Some(e));
                }
            }
        }
    }
}

/// What the event log compares from tick to tick.
#[derive(Clone, Debug, PartialEq)]
struct Digest {
    mode: Mode,
    deadman: bool,
    estop: bool,
    watchdog: bool,
    freezes: Vec<(FreezeCode, Vec<String>)>,
    limits: Vec<(Part, crate::control::limits::LimitKind)>,
    base_up: Vec<bool>,
    arm_up: Vec<bool>,
    localisation_up: bool,
    operator: Option<u64>,
    strain: StrainLevel,
    anchors: u64,
    /// Per arm with a gripper: (arm, commanded, shown state, link up).
    grippers: Vec<(usize, Option<bool>, GripperState, bool)>,
}

impl Digest {
    fn of(system: &System, s: &Snapshot) -> Digest {
        let out = &s.output;
        let mut limits: Vec<_> = out.limits.iter().map(|l| (l.part, l.kind)).collect();
        limits.sort_by_key(|(p, k)| (*p, *k as u8));
        limits.dedup();
        Digest {
            mode: out.mode,
            deadman: out.safety.deadman,
            estop: out.safety.estop,
            watchdog: out.safety.watchdog,
            freezes: out
                .freeze
                .iter()
                .map(|f| {
                    let f = freeze_state(system, f);
                    (f.code, f.parts)
                })
                .collect(),
            limits,
            base_up: s.base_links.iter().map(|l| l.up).collect(),
            arm_up: s.arm_links.iter().map(|l| l.up).collect(),
            localisation_up: s.localisation.up,
            operator: s.operator.session.filter(|_| s.operator.connected),
            strain: out
                .object
                .as_ref()
                .map(|o| o.strain_level)
                .unwrap_or_default(),
            anchors: s.anchored.count,
            grippers: out
                .grippers
                .iter()
                .enumerate()
                .filter_map(|(i, g)| {
                    let g = (*g)?;
                    Some((i, g.commanded, g.shown_state(), g.feedback.link_ok))
                })
                .collect(),
        }
    }
}

/// The events between two ticks.
fn changes(system: &System, a: &Digest, b: &Digest, s: &Snapshot) -> Vec<Event> {
    let (tick, time) = (s.output.tick, s.output.time);
    let mut out = Vec::new();
    let mut push = |kind, level, parts: Vec<String>, message: String| {
        out.push(Event {
            tick,
            time,
            kind,
            level,
            parts,
            message,
        });
    };
    if a.mode != b.mode {
        let info = describe(system, &b.mode);
        push(
            EventKind::Mode,
            EventLevel::Info,
            info.targets.clone(),
            format!(
                "group {} ({}) on {}",
                info.group,
                info.name,
                info.targets.join(", ")
            ),
        );
    }
    if a.anchors != b.anchors {
        let names: Vec<String> = s
            .anchored
            .bases
            .iter()
            .filter_map(|&j| system.bases.get(j).map(|b| b.id.clone()))
            .collect();
        let message = format!(
            "odometry re-anchored: {} at the start pose(s) of the config",
            names.join(", ")
        );
        push(EventKind::Anchor, EventLevel::Info, names, message);
    }
    if a.deadman != b.deadman {
        let what = if b.deadman { "pressed" } else { "released" };
        push(
            EventKind::Deadman,
            EventLevel::Info,
            vec![],
            format!("deadman {what}"),
        );
    }
    if a.estop != b.estop {
        if b.estop {
            let by = match s.estop_by {
                Some(by) => match (by.role, by.session) {
                    (StopRole::Operator, Some(n)) => format!(" by the operator (session {n})"),
                    (StopRole::Observer, Some(n)) => format!(" by an observer (session {n})"),
                    (StopRole::ServerGamepad, _) => " by the server machine's gamepad".into(),
                    _ => String::new(),
                },
                None => String::new(),
            };
            push(
                EventKind::Estop,
                EventLevel::Error,
                vec![],
                format!("e-stop latched{by}: every motion stopped"),
            );
        } else {
            push(
                EventKind::Reset,
                EventLevel::Info,
                vec![],
                "e-stop cleared (release the deadman once to move)".into(),
            );
        }
    }
    if a.watchdog != b.watchdog && b.operator.is_some() {
        let (level, text) = if b.watchdog {
            (
                EventLevel::Warning,
                "watchdog tripped: the operator's commands are late",
            )
        } else {
            (EventLevel::Info, "commands fresh again")
        };
        push(EventKind::Watchdog, level, vec![], text.into());
    }
    let now: Vec<_> = s
        .output
        .freeze
        .iter()
        .map(|f| freeze_state(system, f))
        .collect();
    let before_codes: Vec<FreezeCode> = a.freezes.iter().map(|(c, _)| *c).collect();
    let now_codes: Vec<FreezeCode> = now.iter().map(|f| f.code).collect();
    if before_codes != now_codes {
        for f in now.iter().filter(|f| !before_codes.contains(&f.code)) {
            push(
                EventKind::Freeze,
                EventLevel::Error,
                f.parts.clone(),
                f.message.clone(),
            );
        }
        for (code, parts) in a.freezes.iter().filter(|(c, _)| !now_codes.contains(c)) {
            push(
                EventKind::Unfreeze,
                EventLevel::Info,
                parts.clone(),
                format!("no longer frozen ({code:?})"),
            );
        }
    }
    for (part, kind) in b.limits.iter().filter(|l| !a.limits.contains(l)) {
        let id = system.part_id(*part).to_string();
        push(
            EventKind::Limit,
            EventLevel::Warning,
            vec![id.clone()],
            format!("{id}: {} limit acting", kind.words()),
        );
    }
    for (part, kind) in a.limits.iter().filter(|l| !b.limits.contains(l)) {
        let id = system.part_id(*part).to_string();
        push(
            EventKind::LimitEnd,
            EventLevel::Info,
            vec![id.clone()],
            format!("{id}: {} limit released", kind.words()),
        );
    }
    let links = |ups_a: &[bool], ups_b: &[bool], links: &[crate::backend::Link], ids: &[&str]| {
        let mut ev = Vec::new();
        for (i, (x, y)) in ups_a.iter().zip(ups_b).enumerate() {
            if x != y {
                let id = ids.get(i).copied().unwrap_or("?").to_string();
                let detail = links
                    .get(i)
                    .map(|l| l.detail.to_string())
                    .unwrap_or_default();
                ev.push((*y, id, detail));
            }
        }
        ev
    };
    let base_ids: Vec<&str> = system.bases.iter().map(|b| b.id.as_str()).collect();
    let arm_ids: Vec<&str> = system.arms.iter().map(|a| a.id.as_str()).collect();
    let mut flips = links(&a.base_up, &b.base_up, &s.base_links, &base_ids);
    flips.extend(links(&a.arm_up, &b.arm_up, &s.arm_links, &arm_ids));
    if a.localisation_up != b.localisation_up {
        flips.push((
            b.localisation_up,
            "localisation".into(),
            s.localisation.detail.to_string(),
        ));
    }
    for (up, id, detail) in flips {
        let (kind, level, word) = if up {
            (EventKind::LinkUp, EventLevel::Info, "up")
        } else {
            (EventKind::LinkDown, EventLevel::Error, "down")
        };
        push(
            kind,
            level,
            vec![id.clone()],
            format!("{id} link {word}: {detail}"),
        );
    }
    if a.operator != b.operator {
        let text = match b.operator {
            Some(session) => format!("operator: session {session}"),
            None => "no operator: motion stopped".into(),
        };
        push(EventKind::Operator, EventLevel::Info, vec![], text);
    }
    if a.strain != b.strain {
        let (level, text) = match b.strain {
            StrainLevel::Ok => (EventLevel::Info, "grasp strain back to normal"),
            StrainLevel::Warn => (EventLevel::Warning, "grasp strain above the warning level"),
            StrainLevel::Freeze => (
                EventLevel::Error,
                "grasp strain above the freeze level: cooperative motion frozen",
            ),
        };
        push(EventKind::Strain, level, vec![], text.into());
    }
    for (now, before) in b.grippers.iter().zip(&a.grippers) {
        let (i, commanded, state, up) = *now;
        let id = system.arms[i].id.clone();
        if commanded != before.1 {
            let word = if commanded == Some(true) {
                "close"
            } else {
                "open"
            };
            push(
                EventKind::Gripper,
                EventLevel::Info,
                vec![id.clone()],
                format!("{id}: gripper commanded to {word}"),
            );
        }
        if state != before.2 {
            push(
                EventKind::Gripper,
                EventLevel::Info,
                vec![id.clone()],
                format!("{id}: gripper {}", state.word()),
            );
        }
        if up != before.3 {
            let detail = s
                .gripper_links
                .get(i)
                .and_then(Option::as_ref)
                .map(|l| l.detail.to_string())
                .unwrap_or_default();
            let (level, word) = if up {
                (EventLevel::Info, "up")
            } else {
                (EventLevel::Error, "down")
            };
            push(
                EventKind::Gripper,
                level,
                vec![id.clone()],
                format!("{id}: gripper link {word}: {detail}"),
            );
        }
    }
    out
}

/// An open recording.
struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    state: u16,
    tf: u16,
    scene: u16,
    log: u16,
    sequence: u32,
    last_scene: Option<f64>,
}

fn json_schema<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).unwrap_or_default()
}

/// How every channel's messages are encoded.
pub(crate) const MESSAGE_ENCODING: &str = "json";
/// How every channel's schema is written.
pub(crate) const SCHEMA_ENCODING: &str = "jsonschema";

/// One channel of the recording (and of the live Foxglove feed, which has the same ones).
#[derive(Clone, Debug)]
pub(crate) struct ChannelSpec {
    /// The topic.
    pub(crate) topic: &'static str,
    /// The schema's name (Foxglove's well-known names where one fits).
    pub(crate) schema_name: &'static str,
    /// The JSON Schema of the messages.
    pub(crate) schema: Vec<u8>,
}

/// The channels, in this order: `/coop/state`, `/tf`, `/scene`, `/events`.
pub(crate) fn channels() -> [ChannelSpec; 4] {
    let spec = |topic, schema_name, schema| ChannelSpec {
        topic,
        schema_name,
        schema,
    };
    [
        spec(
            "/coop/state",
            "coop.State",
            json_schema::<crate::protocol::state::State<'static>>(),
        ),
        spec(
            "/tf",
            "foxglove.FrameTransforms",
            json_schema::<FrameTransforms>(),
        ),
        spec(
            "/scene",
            "foxglove.SceneUpdate",
            json_schema::<SceneUpdate>(),
        ),
        spec("/events", "foxglove.Log", json_schema::<Log>()),
    ]
}

/// A `/coop/state` message: the `state` message of the WebSocket protocol, with the tick as
/// its sequence number.
pub(crate) fn encode_state(
    system: &System,
    s: &Snapshot,
    observers: usize,
    record: RecordState,
) -> String {
    ServerMessage::State(s.state(system, s.output.tick, observers, record)).to_json()
}

/// A `/tf` message (`foxglove.FrameTransforms`).
pub(crate) fn encode_tf(system: &System, s: &Snapshot) -> serde_json::Result<Vec<u8>> {
    serde_json::to_vec(&transforms(system, s))
}

/// A `/scene` message (`foxglove.SceneUpdate`).
pub(crate) fn encode_scene(system: &System, s: &Snapshot) -> serde_json::Result<Vec<u8>> {
    serde_json::to_vec(&scene(system, s))
}

/// Whether a scene is due at `time` after the last one at `last` (at most [`SCENE_HZ`]).
pub(crate) fn scene_due(last: Option<f64>, time: f64) -> bool {
    last.is_none_or(|t| time - t >= 1.0 / SCENE_HZ - 1e-9)
}

/// An `/events` message (`foxglove.Log`).
pub(crate) fn encode_event(e: &Event) -> serde_json::Result<Vec<u8>> {
    serde_json::to_vec(&Log {
        timestamp: Time::of(e.time),
        level: match e.level {
            EventLevel::Info => 2,
            EventLevel::Warning => 3,
            EventLevel::Error => 4,
        },
        message: e.message.clone(),
        name: "coop-teleop".into(),
        file: format!("{:?}", e.kind),
        line: 0,
    })
}

impl Recorder {
    fn create(dir: &Path, config_text: &str) -> Result<Recorder, RecordError> {
        std::fs::create_dir_all(dir)?;
        let stamp = time::OffsetDateTime::now_utc();
        let name = format!(
            "coop-{:04}{:02}{:02}-{:02}{:02}{:02}.mcap",
            stamp.year(),
            u8::from(stamp.month()),
            stamp.day(),
            stamp.hour(),
            stamp.minute(),
            stamp.second()
        );
        let path = dir.join(name);
        let file = File::create_new(&path)?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("coop-teleop ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        let mut ids = [0u16; 4];
        for (id, c) in ids.iter_mut().zip(channels()) {
            let schema = writer.add_schema(c.schema_name, SCHEMA_ENCODING, &c.schema)?;
            *id = writer.add_channel(schema, c.topic, MESSAGE_ENCODING, &BTreeMap::new())?;
        }
        let [state, tf, scene, log] = ids;
        writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "config.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(config_text.as_bytes()),
        })?;
        Ok(Recorder {
            path,
            writer,
            state,
            tf,
            scene,
            log,
            sequence: 0,
            last_scene: None,
        })
    }

    fn write(&mut self, channel: u16, time: f64, data: &[u8]) -> Result<(), RecordError> {
        self.sequence = self.sequence.wrapping_add(1);
        let ns = (time.max(0.0) * 1e9) as u64;
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            },
            data,
        )?;
        Ok(())
    }

    /// Writes one tick; returns the messages written.
    fn tick(&mut self, system: &System, s: &Snapshot, state: &str) -> Result<u64, RecordError> {
        let time = s.output.time;
        self.write(self.state, time, state.as_bytes())?;
        self.write(self.tf, time, &encode_tf(system, s)?)?;
        let mut n = 2;
        if scene_due(self.last_scene, time) {
            self.last_scene = Some(time);
            self.write(self.scene, time, &encode_scene(system, s)?)?;
            n += 1;
        }
        Ok(n)
    }

    fn event(&mut self, e: &Event) -> Result<(), RecordError> {
        let data = encode_event(e)?;
        self.write(self.log, e.time, &data)
    }

    fn finish(mut self) -> Result<(), RecordError> {
        self.writer.finish()?;
        Ok(())
    }
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub(crate) enum RecordError {
    /// The file system.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The MCAP writer.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// Serialisation.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

// Foxglove's well-known message layouts (https://docs.foxglove.dev/docs/visualization/message-schemas),
// written as our types so that their JSON Schema is generated like every other.

#[derive(Serialize, JsonSchema)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn of(t: f64) -> Time {
        let t = t.max(0.0);
        Time {
            sec: t.floor() as u64,
            nsec: ((t - t.floor()) * 1e9).min(999_999_999.0) as u32,
        }
    }
}

#[derive(Serialize, JsonSchema)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, JsonSchema)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, JsonSchema)]
struct Pose3 {
    position: Vector3,
    orientation: Quaternion,
}

impl Pose3 {
    fn of(iso: &Iso) -> Pose3 {
        let t = iso.translation.vector;
        let q = iso.rotation;
        Pose3 {
            position: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

#[derive(Serialize, JsonSchema)]
struct FrameTransform {
    timestamp: Time,
    parent_frame_id: String,
    child_frame_id: String,
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Serialize, JsonSchema)]
struct FrameTransforms {
    transforms: Vec<FrameTransform>,
}

#[derive(Serialize, JsonSchema)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Serialize, JsonSchema)]
struct Primitive {
    pose: Pose3,
    size: Vector3,
    color: Color,
}

#[derive(Serialize, JsonSchema)]
struct SceneEntity {
    timestamp: Time,
    frame_id: String,
    id: String,
    lifetime: Time,
    frame_locked: bool,
    metadata: Vec<()>,
    arrows: Vec<()>,
    cubes: Vec<Primitive>,
    spheres: Vec<Primitive>,
    cylinders: Vec<()>,
    lines: Vec<()>,
    triangles: Vec<()>,
    texts: Vec<()>,
    models: Vec<()>,
}

#[derive(Serialize, JsonSchema)]
struct SceneUpdate {
    deletions: Vec<()>,
    entities: Vec<SceneEntity>,
}

#[derive(Serialize, JsonSchema)]
struct Log {
    timestamp: Time,
    level: u8,
    message: String,
    name: String,
    file: String,
    line: u32,
}

fn transform(time: f64, parent: &str, child: &str, iso: &Iso) -> FrameTransform {
    let p = Pose3::of(iso);
    FrameTransform {
        timestamp: Time::of(time),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: p.position,
        rotation: p.orientation,
    }
}

/// world → base (last known), base → mount or world → mount, mount → EE (measured),
/// world → object.
fn transforms(system: &System, s: &Snapshot) -> FrameTransforms {
    let time = s.output.time;
    let mut t = Vec::new();
    for (j, base) in system.bases.iter().enumerate() {
        if let Some(w) = s.last_world_from_base.get(j).copied().flatten() {
            t.push(transform(time, "world", &base.id, &w));
        }
    }
    for (i, arm) in system.arms.iter().enumerate() {
        let mount = format!("{}.mount", arm.id);
        match &arm.mount {
            crate::system::Mount::OnBase {
                base,
                base_from_mount,
            } => {
                t.push(transform(
                    time,
                    &system.bases[*base].id,
                    &mount,
                    base_from_mount,
                ));
            }
            crate::system::Mount::Fixed { world_from_mount } => {
                t.push(transform(time, "world", &mount, world_from_mount));
            }
        }
        if let Some(ee) = s.mount_from_ee.get(i).copied().flatten() {
            t.push(transform(time, &mount, &arm.id, &ee));
        }
    }
    if let Some(o) = &s.output.object {
        t.push(transform(time, "world", "object", &o.world_from_object));
    }
    FrameTransforms { transforms: t }
}

fn entity(time: f64, id: &str, cubes: Vec<Primitive>, spheres: Vec<Primitive>) -> SceneEntity {
    SceneEntity {
        timestamp: Time::of(time),
        frame_id: "world".into(),
        id: id.into(),
        lifetime: Time { sec: 0, nsec: 0 },
        frame_locked: false,
        metadata: vec![],
        arrows: vec![],
        cubes,
        spheres,
        cylinders: vec![],
        lines: vec![],
        triangles: vec![],
        texts: vec![],
        models: vec![],
    }
}

/// The bases as boxes, the object as a sphere, EEs and targets as small spheres.
fn scene(system: &System, s: &Snapshot) -> SceneUpdate {
    let time = s.output.time;
    let mut entities = Vec::new();
    let grey = || Color {
        r: 0.55,
        g: 0.6,
        b: 0.65,
        a: 0.8,
    };
    for (j, base) in system.bases.iter().enumerate() {
        let Some(w) = s.last_world_from_base.get(j).copied().flatten() else {
            continue;
        };
        let [l, wd, h] = base.size;
        let centre = w * nalgebra::Translation3::new(0.0, 0.0, h / 2.0);
        entities.push(entity(
            time,
            &base.id,
            vec![Primitive {
                pose: Pose3::of(&centre),
                size: Vector3 { x: l, y: wd, z: h },
                color: grey(),
            }],
            vec![],
        ));
    }
    let ball = |iso: &Iso, d: f64, c: Color| Primitive {
        pose: Pose3::of(iso),
        size: Vector3 { x: d, y: d, z: d },
        color: c,
    };
    if let Some(o) = &s.output.object {
        let a = if o.held { 0.5 } else { 0.2 };
        entities.push(entity(
            time,
            "object",
            vec![],
            vec![ball(
                &o.world_from_object,
                o.diameter,
                Color {
                    r: 0.95,
                    g: 0.6,
                    b: 0.15,
                    a,
                },
            )],
        ));
    }
    for (i, arm) in system.arms.iter().enumerate() {
        let Some(world_from_mount) =
            arm.world_from_mount(|b| s.last_world_from_base.get(b).copied().flatten())
        else {
            continue;
        };
        let mut spheres = Vec::new();
        if let Some(ee) = s.mount_from_ee.get(i).copied().flatten() {
            let c = Color {
                r: 0.2,
                g: 0.7,
                b: 1.0,
                a: 1.0,
            };
            spheres.push(ball(&(world_from_mount * ee), 0.05, c));
        }
        if let Some(t) = s.output.arm_targets.get(i).copied().flatten() {
            let c = Color {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 0.4,
            };
            spheres.push(ball(&(world_from_mount * t), 0.035, c));
        }
        entities.push(entity(time, &arm.id, vec![], spheres));
    }
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording asked for at start-up (`--record`, `record.on_start`) holds the loop's first
    /// tick, even when the loop hands it over before the journal thread has run at all.
    #[test]
    fn a_recording_from_start_up_begins_with_tick_1() {
        let plan = crate::config::from_text(super::super::BUILTIN_CONFIG, Path::new("sim.toml"))
            .expect("the built-in config");
        let system = Arc::new(plan.system.clone());
        let (desk, _requests) = Desk::new("journal-test".into());
        let dir = std::env::temp_dir().join(format!("coop-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (journal, sender) = Journal::start(
            Arc::clone(&system),
            Arc::new(desk),
            250.0,
            "[config]".into(),
            dir.join("unused"),
            Some(dir.clone()),
        )
        .expect("the journal thread");
        let mut snapshot = super::super::initial_snapshot(&system, &plan);
        for tick in 1..=3 {
            snapshot.output.tick = tick;
            snapshot.output.time = tick as f64 * 0.004;
            sender.offer(&Arc::new(snapshot.clone()));
        }
        // Without its sender, the journal takes the queued ticks, finishes the file and ends.
        drop(sender);
        let thread = journal.thread.lock().ok().and_then(|mut t| t.take());
        thread
            .expect("the journal thread")
            .join()
            .expect("the journal ends");
        let recordings: Vec<PathBuf> = std::fs::read_dir(&dir)
            .expect("the recording directory")
            .filter_map(Result::ok)
            .map(|e| e.path())
            .collect();
        let bytes = std::fs::read(&recordings[0]).expect("the recording");
        let _ = std::fs::remove_dir_all(&dir);
        let ticks: Vec<u64> = mcap::MessageStream::new(&bytes)
            .expect("an MCAP file")
            .map(|m| m.expect("a finished recording reads to the end"))
            .filter(|m| m.channel.topic == "/coop/state")
            .filter_map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).ok())
            .filter_map(|v| v["tick"].as_u64())
            .collect();
        assert_eq!(recordings.len(), 1, "{recordings:?}");
        assert_eq!(ticks, [1, 2, 3]);
    }
}
