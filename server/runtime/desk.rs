//! The operator's desk: who operates, their latest command, and the queue of their requests.
//!
//! Shared between the WebSocket sessions (many writers) and the control loop (one reader).
//! The loop never waits on a client: it copies the latest command under a short lock and drains
//! requests with `try_recv`. One operator at a time; a takeover tells the previous one and
//! demotes them to observer. Every change of operator is stamped with the control tick at which
//! it happened, so the stream shows how fast motion stopped. A change that starts or stops
//! motion wakes the loop at once ([`Wake`]) rather than waiting for its next scheduled tick.

use super::wake::Wake;
use crate::control::safety::{OperatorCommand, OperatorInput};
use crate::control::{Event, EventError};
use crate::protocol::state::{EstopBy, OperatorInfo};
use crate::protocol::{
    Command, InputSource, ProtocolError, Role, RoleName, RoleReason, ServerMessage,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard};
use tokio::sync::{mpsc, oneshot};

/// A discrete request from the operator, with where to send its result.
#[derive(Debug)]
pub(crate) struct Request {
    /// The requesting session (the loop refuses it if that session no longer operates).
    pub session: u64,
    /// What is asked.
    pub event: Event,
    /// Where the result goes.
    pub reply: oneshot::Sender<Result<(), EventError>>,
}

/// The session id of the server machine's gamepad (connections start at 1).
pub(crate) const GAMEPAD_SESSION: u64 = 0;

/// Capacity of the request queue; beyond it requests are refused with `busy`.
pub(crate) const REQUEST_QUEUE: usize = 64;

/// E-stop requests whose sender is remembered until the loop applies them (a flood of more
/// between two ticks forgets the oldest senders, never a stop).
const STOP_SENDERS: usize = 32;

#[derive(Debug, Default)]
struct State {
    operator: Option<(u64, mpsc::Sender<String>)>,
    browser: Option<(OperatorCommand, u64)>,
    /// Freshness of the operator's commands, from their send times.
    clock: ClientClock,
    gamepad: Option<(OperatorCommand, u64)>,
    changed_tick: u64,
    source: InputSource,
    server_gamepad: bool,
    server_gamepad_scale: f64,
}

impl State {
    fn operates(&self, session: u64) -> bool {
        self.operator.as_ref().is_some_and(|(s, _)| *s == session)
    }
}

/// Estimates when a client sent each command, in controller time, from the send times (`t`,
/// the client's own clock) that its commands carry.
///
/// The client's clock has an unknown offset from ours, so it is learnt: `offset` is the smallest
/// `received - t` seen (the offset plus the quickest transit), allowed to creep up by
/// [`ClientClock::DRIFT`] per second so clock drift is followed. A command is then taken to have
/// been sent at `t + offset`, never later than it arrived: one that sat in a buffer (a stalled
/// network, or this process stopped and resumed) is as old as it really is, and the watchdog
/// treats it so. A client can only make its commands look older than they are, never fresher.
#[derive(Clone, Copy, Debug, Default)]
struct ClientClock {
    /// `(offset, when it was last lowered or crept)`.
    offset: Option<(f64, f64)>,
}

impl ClientClock {
    /// Largest assumed drift between the two clocks, seconds per second.
    const DRIFT: f64 = 1e-3;

    /// When a command that says it was sent at `sent` (client clock) and arrived at `received`
    /// (controller time) was sent, in controller time.
    fn sent_at(&mut self, sent: Option<f64>, received: f64) -> f64 {
        let Some(sent) = sent.filter(|t| t.is_finite()) else {
            return received;
        };
        let sample = received - sent;
        let offset = match self.offset {
            Some((o, at)) => {
                let crept = o + Self::DRIFT * (received - at).max(0.0);
                crept.min(sample)
            }
            None => sample,
        };
        self.offset = Some((offset, received));
        (sent + offset).min(received)
    }
}

/// The desk (one per console).
#[derive(Debug)]
pub(crate) struct Desk {
    state: Mutex<State>,
    token: String,
    tick: AtomicU64,
    /// E-stop requests so far: the loop latches the e-stop whenever this moves on. A stop is a
    /// counter, not a queued message, so no queue, rate limit or lock order can lose it.
    stops: AtomicU64,
    /// Who sent the latest e-stop requests, by request number.
    stop_senders: Mutex<VecDeque<(u64, EstopBy)>>,
    next_session: AtomicU64,
    sessions: AtomicUsize,
    requests: mpsc::Sender<Request>,
    /// Wakes the loop for a change that must not wait for the next tick.
    wake: Wake,
}

/// True when going from command `old` to `new` can start or stop motion: the deadman pressed
/// or released, or the sticks leaving or returning to zero. Only such a change wakes the loop
/// early; a stick merely moving is read at the next scheduled tick.
fn motion_edge(old: Option<&OperatorCommand>, new: &OperatorCommand) -> bool {
    let moving = |c: &OperatorCommand| c.axes.iter().any(|a| *a != 0.0);
    match old {
        None => new.deadman || moving(new),
        Some(old) => old.deadman != new.deadman || moving(old) != moving(new),
    }
}

/// Why a claim for the operator role was refused.
#[derive(Debug, PartialEq)]
pub(crate) enum ClaimError {
    /// Wrong token.
    Unauthorized,
    /// Someone operates and no takeover was asked.
    Busy,
}

impl Desk {
    /// A desk with the operator token; returns the receiving end of the request queue for the loop.
    pub(crate) fn new(token: String) -> (Desk, mpsc::Receiver<Request>) {
        let (tx, rx) = mpsc::channel(REQUEST_QUEUE);
        (
            Desk {
                state: Mutex::new(State::default()),
                token,
                tick: AtomicU64::new(0),
                stops: AtomicU64::new(0),
                stop_senders: Mutex::new(VecDeque::with_capacity(STOP_SENDERS)),
                next_session: AtomicU64::new(1),
                sessions: AtomicUsize::new(0),
                requests: tx,
                wake: Wake::default(),
            },
            rx,
        )
    }

    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// What the loop sleeps on between ticks.
    pub(crate) fn wake(&self) -> &Wake {
        &self.wake
    }

    /// A new session id.
    pub(crate) fn new_session(&self) -> u64 {
        self.next_session.fetch_add(1, Ordering::Relaxed)
    }

    /// The control tick now (set by the loop).
    pub(crate) fn tick(&self) -> u64 {
        self.tick.load(Ordering::Relaxed)
    }

    /// Called by the loop at the start of each tick.
    pub(crate) fn set_tick(&self, tick: u64) {
        self.tick.store(tick, Ordering::Relaxed);
    }

    /// Checks a token in constant time (only its length can be told apart).
    pub(crate) fn token_ok(&self, token: &str) -> bool {
        use subtle::ConstantTimeEq;
        bool::from(self.token.as_bytes().ct_eq(token.as_bytes()))
    }

    /// Gives session `session` the operator role. With `takeover`, the current operator is told
    /// (a `role` message on `notify` of theirs) and demoted.
    pub(crate) fn claim(
        &self,
        session: u64,
        token: &str,
        takeover: bool,
        notify: mpsc::Sender<String>,
    ) -> Result<(), ClaimError> {
        if !self.token_ok(token) {
            return Err(ClaimError::Unauthorized);
        }
        let mut st = self.state();
        if let Some((current, old_notify)) = &st.operator {
            if *current == session {
                return Ok(());
            }
            if !takeover {
                return Err(ClaimError::Busy);
            }
            let msg = ServerMessage::Role(Role {
                role: RoleName::Observer,
                reason: RoleReason::TakenOver,
                message: Some("another operator took over; you are now an observer".into()),
            });
            // If their queue is full they will still see the role in the next state.
            let _ = old_notify.try_send(msg.to_json());
        }
        let replaced = st.operator.is_some();
        st.operator = Some((session, notify));
        st.browser = None;
        st.clock = ClientClock::default();
        st.changed_tick = self.tick();
        drop(st);
        if replaced {
            // The previous operator's motion stops now, not at the next tick.
            self.wake.notify();
        }
        Ok(())
    }

    /// Ends session `session`'s operator role, if it has it (release or disconnect).
    pub(crate) fn release(&self, session: u64) {
        let mut st = self.state();
        if st.operates(session) {
            st.operator = None;
            st.browser = None;
            st.changed_tick = self.tick();
            drop(st);
            self.wake.notify();
        }
    }

    /// True when `session` operates.
    pub(crate) fn is_operator(&self, session: u64) -> bool {
        self.state().operates(session)
    }

    /// Stores a browser command of `session`, received at controller time `now`; `sent` is the
    /// send time it carries (the client's clock, seconds), if any.
    ///
    /// Commands are taken in `seq` order: one whose `seq` is not newer than the stored one's is
    /// refused (`stale_seq`) and changes nothing. A command is stamped with when it was sent
    /// (see [`ClientClock`]), so one that arrives late counts as old for the watchdog.
    pub(crate) fn browser_command(
        &self,
        session: u64,
        command: &Command,
        now: f64,
    ) -> Result<(), ProtocolError> {
        let mut st = self.state();
        if !st.operates(session) {
            return Err(ProtocolError::new(
                "read_only",
                "you are an observer: only the operator sends commands",
            ));
        }
        if st.source != InputSource::Browser {
            return Err(ProtocolError::new(
                "source_inactive",
                "the server's gamepad drives now; choose the browser as input source to drive from here",
            ));
        }
        if let Some((last, _)) = st.browser
            && command.seq <= last.seq
        {
            return Err(ProtocolError::new(
                "stale_seq",
                format!(
                    "command seq {} is not newer than {}: it was ignored",
                    command.seq, last.seq
                ),
            ));
        }
        let received = st.clock.sent_at(command.t, now);
        let tick = self.tick();
        let command = OperatorCommand {
            seq: command.seq,
            axes: command.axes,
            deadman: command.deadman,
            received,
        };
        self.store_command(st, InputSource::Browser, command, tick);
        Ok(())
    }

    /// Latches the e-stop on the loop's next tick, whoever asks (the caller checks who may);
    /// `by` is remembered so the state can say who latched it. Returns the request's number:
    /// the e-stop is applied once [`Snapshot::stops_applied`](super::snapshot::Snapshot)
    /// reaches it.
    pub(crate) fn request_stop(&self, by: EstopBy) -> u64 {
        let mut senders = self.stop_senders.lock().unwrap_or_else(|p| p.into_inner());
        // Numbered under the lock, so the senders stay in request order.
        let n = self.stops.fetch_add(1, Ordering::SeqCst) + 1;
        if senders.len() == STOP_SENDERS {
            senders.pop_front();
        }
        senders.push_back((n, by));
        drop(senders);
        self.wake.notify();
        n
    }

    /// Who sent the first of the e-stop requests `after + 1 ..= upto` (the one that latched
    /// the e-stop), forgetting every sender up to `upto`; `None` if it is no longer known.
    pub(crate) fn stop_sender(&self, after: u64, upto: u64) -> Option<EstopBy> {
        let mut senders = self.stop_senders.lock().unwrap_or_else(|p| p.into_inner());
        let first = senders
            .iter()
            .find(|(n, _)| *n > after && *n <= upto)
            .map(|(_, by)| *by);
        senders.retain(|(n, _)| *n > upto);
        first
    }

    /// The number of e-stop requests so far (read by the loop every tick).
    pub(crate) fn stops(&self) -> u64 {
        self.stops.load(Ordering::SeqCst)
    }

    /// Stores a command from the server machine's gamepad (ignored unless it is the active source).
    pub(crate) fn gamepad_command(&self, command: OperatorCommand) {
        let tick = self.tick();
        let st = self.state();
        self.store_command(st, InputSource::ServerGamepad, command, tick);
    }

    /// Stores `from`'s latest command with the tick it arrived in, and wakes the loop when it
    /// is a motion edge ([`motion_edge`]) of the active source. `st` is released before the
    /// wake.
    fn store_command(
        &self,
        mut st: MutexGuard<'_, State>,
        from: InputSource,
        command: OperatorCommand,
        tick: u64,
    ) {
        let slot = match from {
            InputSource::Browser => &mut st.browser,
            InputSource::ServerGamepad => &mut st.gamepad,
        };
        let edge = motion_edge(slot.as_ref().map(|(c, _)| c), &command);
        *slot = Some((command, tick));
        let active = st.source == from;
        drop(st);
        if edge && active {
            self.wake.notify();
        }
    }

    /// Records the server gamepad's speed scale (for the UI).
    pub(crate) fn set_gamepad_scale(&self, scale: f64) {
        self.state().server_gamepad_scale = scale;
    }

    /// Records whether a gamepad is plugged into the server machine.
    pub(crate) fn set_server_gamepad(&self, present: bool) {
        let mut st = self.state();
        st.server_gamepad = present;
        if !present {
            let driving = st.source == InputSource::ServerGamepad && st.gamepad.is_some();
            st.gamepad = None;
            drop(st);
            if driving {
                self.wake.notify();
            }
        }
    }

    /// Chooses the active input source (operator only).
    pub(crate) fn set_source(
        &self,
        session: u64,
        source: InputSource,
    ) -> Result<(), ProtocolError> {
        let mut st = self.state();
        if !st.operates(session) {
            return Err(ProtocolError::new(
                "read_only",
                "you are an observer: only the operator chooses the input",
            ));
        }
        if source == InputSource::ServerGamepad && !st.server_gamepad {
            return Err(ProtocolError::new(
                "no_gamepad",
                "no gamepad is plugged into the server machine",
            ));
        }
        if st.source != source {
            st.source = source;
            // A switch never carries an old command over: the new source starts from nothing.
            st.browser = None;
            st.gamepad = None;
            st.changed_tick = self.tick();
            drop(st);
            self.wake.notify();
        }
        Ok(())
    }

    /// What the loop reads each tick: the operator session and the active source's command.
    pub(crate) fn operator_input(&self) -> (OperatorInput, OperatorInfo) {
        let st = self.state();
        let session = st.operator.as_ref().map(|(s, _)| *s);
        let active = match st.source {
            InputSource::Browser => st.browser,
            InputSource::ServerGamepad => st.gamepad,
        };
        let input = OperatorInput {
            // A source switch counts as a new session for the re-arm rule.
            session: session.map(|s| s * 2 + u64::from(st.source == InputSource::ServerGamepad)),
            command: active.map(|(c, _)| c),
        };
        let info = OperatorInfo {
            connected: session.is_some(),
            session,
            command_seq: active.map(|(c, _)| c.seq),
            command_tick: active.map(|(_, t)| t),
            changed_tick: st.changed_tick,
            source: st.source,
            server_gamepad: st.server_gamepad,
            server_gamepad_scale: st
                .server_gamepad
                .then_some(if st.server_gamepad_scale > 0.0 {
                    st.server_gamepad_scale
                } else {
                    1.0
                }),
        };
        (input, info)
    }

    /// Queues a request of `session` for the loop; the result arrives on the returned channel.
    pub(crate) fn request(
        &self,
        session: u64,
        event: Event,
    ) -> Result<oneshot::Receiver<Result<(), EventError>>, ProtocolError> {
        if !self.is_operator(session) {
            return Err(ProtocolError::new(
                "read_only",
                "you are an observer: only the operator changes the mode or safety state",
            ));
        }
        let (reply, rx) = oneshot::channel();
        self.requests
            .try_send(Request {
                session,
                event,
                reply,
            })
            .map_err(|_| ProtocolError::new("busy", "too many requests in flight; try again"))?;
        Ok(rx)
    }

    /// Queues a request from the server machine's gamepad: an e-stop always; anything else only
    /// while an operator is connected and has chosen the gamepad as input.
    pub(crate) fn gamepad_request(
        &self,
        event: Event,
    ) -> Result<oneshot::Receiver<Result<(), EventError>>, ProtocolError> {
        if event == Event::Estop {
            self.request_stop(EstopBy::server_gamepad());
            let (reply, rx) = oneshot::channel();
            let _ = reply.send(Ok(()));
            return Ok(rx);
        }
        if !self.accepts(GAMEPAD_SESSION, &event) {
            return Err(ProtocolError::new(
                "source_inactive",
                "the server gamepad is not the operator's input source",
            ));
        }
        let (reply, rx) = oneshot::channel();
        self.requests
            .try_send(Request {
                session: GAMEPAD_SESSION,
                event,
                reply,
            })
            .map_err(|_| ProtocolError::new("busy", "too many requests in flight"))?;
        Ok(rx)
    }

    /// Whether a request of `session` is to be carried out now (checked again by the loop, as
    /// the operator may have changed since it was queued).
    pub(crate) fn accepts(&self, session: u64, event: &Event) -> bool {
        let st = self.state();
        if session == GAMEPAD_SESSION {
            matches!(event, Event::Estop)
                || (st.operator.is_some()
                    && st.source == InputSource::ServerGamepad
                    && st.server_gamepad)
        } else {
            st.operates(session)
        }
    }

    /// Counts a connection in (`true`) or out.
    pub(crate) fn session_open(&self, open: bool) {
        if open {
            self.sessions.fetch_add(1, Ordering::Relaxed);
        } else {
            self.sessions.fetch_sub(1, Ordering::Relaxed);
        }
    }

    /// Number of connections that do not operate.
    pub(crate) fn observers(&self) -> usize {
        let operating = usize::from(self.state().operator.is_some());
        self.sessions
            .load(Ordering::Relaxed)
            .saturating_sub(operating)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_operator_takeover_and_read_only() {
        let (desk, _rx) = Desk::new("secret".into());
        let (tx1, mut rx1) = mpsc::channel(4);
        let (tx2, _rx2) = mpsc::channel(4);
        assert_eq!(
            desk.claim(1, "wrong", false, tx1.clone()),
            Err(ClaimError::Unauthorized)
        );
        assert_eq!(desk.claim(1, "secret", false, tx1), Ok(()));
        assert_eq!(
            desk.claim(2, "secret", false, tx2.clone()),
            Err(ClaimError::Busy)
        );
        assert_eq!(
            desk.browser_command(
                2,
                &Command {
                    seq: 1,
                    axes: [0.0; 6],
                    deadman: true,
                    t: None,
                },
                0.0
            )
            .map_err(|e| e.code),
            Err("read_only")
        );
        assert_eq!(desk.claim(2, "secret", true, tx2), Ok(()));
        assert!(rx1.try_recv().expect("told").contains("taken_over"));
        assert!(!desk.is_operator(1) && desk.is_operator(2));
        desk.browser_command(
            2,
            &Command {
                seq: 7,
                axes: [0.1; 6],
                deadman: true,
                t: None,
            },
            1.0,
        )
        .expect("operator");
        let (input, info) = desk.operator_input();
        assert_eq!(info.command_seq, Some(7));
        assert!(input.command.is_some_and(|c| c.deadman));
        desk.release(2);
        let (input, info) = desk.operator_input();
        assert!(!info.connected && input.session.is_none() && input.command.is_none());
    }

    fn command(seq: u64, deadman: bool, sent: Option<f64>) -> Command {
        Command {
            seq,
            axes: [0.2; 6],
            deadman,
            t: sent,
        }
    }

    #[test]
    fn only_a_change_that_can_start_or_stop_motion_is_an_edge() {
        let c = |deadman: bool, x: f64| OperatorCommand {
            seq: 1,
            axes: [x, 0.0, 0.0, 0.0, 0.0, 0.0],
            deadman,
            received: 0.0,
        };
        assert!(
            !motion_edge(None, &c(false, 0.0)),
            "a first release at rest"
        );
        assert!(motion_edge(None, &c(true, 0.0)), "a first press");
        assert!(motion_edge(None, &c(false, 0.5)), "a first stick");
        assert!(
            !motion_edge(Some(&c(true, 0.5)), &c(true, -0.3)),
            "a stick moving"
        );
        assert!(
            motion_edge(Some(&c(true, 0.5)), &c(false, 0.5)),
            "a release"
        );
        assert!(
            motion_edge(Some(&c(true, 0.5)), &c(true, 0.0)),
            "sticks back to zero"
        );
        assert!(motion_edge(Some(&c(false, 0.0)), &c(true, 0.0)), "a press");
    }

    #[test]
    fn edges_stops_and_losing_the_operator_wake_the_loop() {
        use crate::runtime::wake::Woke;
        use std::time::{Duration, Instant};
        let (desk, _rx) = Desk::new("t".into());
        // Pending: returns at once; nothing pending: sleeps to its (near) schedule.
        let woken = |desk: &Desk| {
            let now = Instant::now();
            desk.wake().wait(now + Duration::from_millis(5), now) == Woke::Early
        };
        let (tx, _r) = mpsc::channel(4);
        desk.claim(1, "t", false, tx).expect("claim");
        assert!(!woken(&desk), "a first claim moves nothing");
        desk.browser_command(1, &command(1, true, None), 0.0)
            .expect("press");
        assert!(woken(&desk), "the press");
        desk.browser_command(1, &command(2, true, None), 0.01)
            .expect("held");
        assert!(!woken(&desk), "the same press again");
        desk.browser_command(1, &command(3, false, None), 0.02)
            .expect("release");
        assert!(woken(&desk), "the release");
        desk.request_stop(EstopBy::session(1, true));
        assert!(woken(&desk), "an e-stop");
        desk.release(1);
        assert!(woken(&desk), "the operator gone");
    }

    #[test]
    fn an_older_seq_never_overrides_a_newer_one() {
        let (desk, _rx) = Desk::new("t".into());
        let (tx, _r) = mpsc::channel(4);
        desk.claim(1, "t", false, tx).expect("claim");
        desk.browser_command(1, &command(5, true, None), 0.0)
            .expect("first");
        for seq in [5, 4, 0] {
            assert_eq!(
                desk.browser_command(1, &command(seq, false, None), 0.1)
                    .map_err(|e| e.code),
                Err("stale_seq")
            );
        }
        let (input, _) = desk.operator_input();
        assert_eq!(input.command.map(|c| (c.seq, c.deadman)), Some((5, true)));
        desk.browser_command(1, &command(6, false, None), 0.2)
            .expect("newer");
        assert_eq!(desk.operator_input().0.command.map(|c| c.seq), Some(6));
    }

    #[test]
    fn a_command_that_arrives_late_is_as_old_as_it_was_sent() {
        let (desk, _rx) = Desk::new("t".into());
        let (tx, _r) = mpsc::channel(4);
        desk.claim(1, "t", false, tx).expect("claim");
        // The client's clock is 1000 s ahead of ours; commands take 2 ms to arrive.
        for k in 0..50u64 {
            let sent = 1000.0 + k as f64 * 0.02;
            desk.browser_command(1, &command(k + 1, true, Some(sent)), sent - 1000.0 + 0.002)
                .expect("command");
        }
        let received = desk.operator_input().0.command.map(|c| c.received);
        assert!(
            received.is_some_and(|r| (r - (49.0 * 0.02 + 0.002)).abs() < 1e-9),
            "{received:?}"
        );
        // The process stalls for 1 s: a command sent before the stall arrives after it.
        let sent = 1000.0 + 50.0 * 0.02;
        desk.browser_command(1, &command(51, true, Some(sent)), 2.0)
            .expect("late command");
        let c = desk.operator_input().0.command.expect("stored");
        assert!(
            (c.received - (sent - 1000.0 + 0.002)).abs() < 2e-3,
            "stamped when it was sent ({}), not when it arrived (2.0)",
            c.received
        );
        // Without a send time, the arrival time stands.
        desk.browser_command(1, &command(52, true, None), 2.5)
            .expect("command");
        assert_eq!(
            desk.operator_input().0.command.map(|c| c.received),
            Some(2.5)
        );
    }

    #[test]
    fn switching_source_drops_old_commands() {
        let (desk, _rx) = Desk::new("t".into());
        let (tx, _r) = mpsc::channel(4);
        desk.claim(1, "t", false, tx).expect("claim");
        desk.browser_command(
            1,
            &Command {
                seq: 1,
                axes: [0.5; 6],
                deadman: true,
                t: None,
            },
            0.0,
        )
        .expect("cmd");
        assert_eq!(
            desk.set_source(1, InputSource::ServerGamepad)
                .map_err(|e| e.code),
            Err("no_gamepad")
        );
        desk.set_server_gamepad(true);
        desk.set_source(1, InputSource::ServerGamepad)
            .expect("switch");
        assert!(
            desk.operator_input().0.command.is_none(),
            "no command carried over"
        );
        assert_eq!(
            desk.browser_command(
                1,
                &Command {
                    seq: 2,
                    axes: [0.0; 6],
                    deadman: false,
                    t: None,
                },
                0.0
            )
            .map_err(|e| e.code),
            Err("source_inactive")
        );
    }

    #[test]
    fn the_sender_of_the_stop_that_latched_is_known() {
        let (desk, _rx) = Desk::new("t".into());
        let observer = EstopBy::session(7, false);
        assert_eq!(desk.request_stop(observer), 1);
        assert_eq!(desk.request_stop(EstopBy::session(2, true)), 2);
        assert_eq!(
            desk.stop_sender(0, 2),
            Some(observer),
            "the first one latched"
        );
        assert_eq!(desk.stop_sender(0, 2), None, "and is then forgotten");
        for _ in 0..2 * STOP_SENDERS {
            desk.request_stop(observer);
        }
        let n = desk.request_stop(EstopBy::server_gamepad());
        assert_eq!(n, 3 + 2 * STOP_SENDERS as u64);
        assert_eq!(desk.stop_sender(n - 1, n), Some(EstopBy::server_gamepad()));
    }

    #[test]
    fn the_server_gamepad_drives_only_when_chosen_but_can_always_stop() {
        let (desk, mut rx) = Desk::new("t".into());
        assert!(
            desk.gamepad_request(Event::Estop).is_ok(),
            "e-stop from the pad, even with nobody operating"
        );
        assert_eq!(desk.stops(), 1, "as a stop request, not through the queue");
        assert!(rx.try_recv().is_err());
        assert_eq!(
            desk.gamepad_request(Event::CycleGroup)
                .map(|_| ())
                .map_err(|e| e.code),
            Err("source_inactive")
        );
        let (tx, _r) = mpsc::channel(4);
        desk.claim(1, "t", false, tx).expect("claim");
        desk.set_server_gamepad(true);
        desk.gamepad_command(OperatorCommand {
            seq: 1,
            axes: [0.3; 6],
            deadman: true,
            received: 0.0,
        });
        assert!(
            desk.operator_input().0.command.is_none(),
            "the browser is still the source"
        );
        assert!(desk.gamepad_request(Event::CycleGroup).is_err());
        desk.set_source(1, InputSource::ServerGamepad)
            .expect("choose the pad");
        desk.gamepad_command(OperatorCommand {
            seq: 2,
            axes: [0.3; 6],
            deadman: true,
            received: 0.0,
        });
        assert_eq!(desk.operator_input().0.command.map(|c| c.seq), Some(2));
        assert!(desk.gamepad_request(Event::CycleGroup).is_ok());
        desk.set_server_gamepad(false);
        assert!(
            desk.operator_input().0.command.is_none(),
            "an unplugged pad's command is dropped"
        );
    }
}
