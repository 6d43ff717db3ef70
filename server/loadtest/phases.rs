//! The attack phases. Each sets up its clients, runs them through one measured window (see
//! [`Ctx::measure`]), says in its notes what happened to them, and closes them all before it
//! returns (its tasks are aborted when their `JoinSet` drops, on Ctrl-C too).

use super::net::{self, Ws, close_words, released_command};
use super::report::counts;
use super::{Ctx, Measured, Outcome};
use futures_util::{FutureExt, SinkExt, StreamExt};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt, Interest};
use tokio::net::TcpStream;
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio::time::Instant as TokioInstant;
use tokio_tungstenite::tungstenite::Message;

/// The receive buffer asked for by clients that never read (the kernel doubles it).
const TINY_RCVBUF: u32 = 4096;
/// How long connecting a phase's clients may take in all.
const SETUP_LIMIT: Duration = Duration::from_secs(60);
/// Connections opened at once while setting up.
const CONNECT_AT_ONCE: usize = 16;

fn since(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64()
}

/// The end of the next wait of at most `within` before `deadline`, and whether it is a whole
/// one (a write that times out at the deadline did not block for long).
fn step(within: Duration, deadline: TokioInstant) -> (TokioInstant, bool) {
    let whole = TokioInstant::now() + within;
    (whole.min(deadline), whole <= deadline)
}

/// Reads frames until the `hello` (within the connect timeout) and returns it.
async fn hello(ws: &mut Ws) -> anyhow::Result<Value> {
    let read = async {
        loop {
            match ws.next().await {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(&t)?;
                    if v["type"] == "hello" {
                        return Ok(v);
                    }
                }
                Some(Ok(Message::Close(f))) => {
                    anyhow::bail!("closed before hello: {}", close_words(f.as_ref()))
                }
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e.into()),
                None => anyhow::bail!("the connection ended before hello"),
            }
        }
    };
    tokio::time::timeout(net::CONNECT_TIMEOUT, read)
        .await
        .map_err(|_| anyhow::anyhow!("no hello within 5 s"))?
}

/// Opens up to `n` connections, `CONNECT_AT_ONCE` at a time, within [`SETUP_LIMIT`]; returns
/// the ones that opened and the failures by message.
async fn open_many<T, F, Fut>(n: usize, open: F) -> (Vec<T>, BTreeMap<String, usize>, f64)
where
    F: Fn() -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<T>>,
{
    let t0 = Instant::now();
    let results: Vec<anyhow::Result<T>> = futures_util::stream::iter(0..n)
        .map(|_| open())
        .buffer_unordered(CONNECT_AT_ONCE)
        .take_until(tokio::time::sleep(SETUP_LIMIT))
        .collect()
        .await;
    let mut ok = Vec::new();
    let mut failed = BTreeMap::new();
    let missing = n - results.len();
    for r in results {
        match r {
            Ok(c) => ok.push(c),
            Err(e) => *failed.entry(format!("{e:#}")).or_default() += 1,
        }
    }
    if missing > 0 {
        failed.insert(
            format!("not opened within {} s", SETUP_LIMIT.as_secs()),
            missing,
        );
    }
    (ok, failed, since(t0))
}

/// The results of a set of tasks that end by themselves, waiting at most `within`.
async fn join_all<T: 'static>(set: &mut JoinSet<T>, within: Duration) -> Vec<T> {
    let deadline = TokioInstant::now() + within;
    let mut out = Vec::new();
    while let Ok(Some(r)) = tokio::time::timeout_at(deadline, set.join_next()).await {
        if let Ok(t) = r {
            out.push(t);
        }
    }
    set.abort_all();
    out
}

/// Opens `n` observers (as [`open_many`]), each past its `hello`.
async fn open_observers(ctx: &Ctx, n: usize) -> (Vec<Ws>, BTreeMap<String, usize>, f64) {
    open_many(n, || async {
        let (mut ws, _) = net::ws(&ctx.target, "role=observer", None).await?;
        hello(&mut ws).await?;
        Ok(ws)
    })
    .await
}

fn opened_note(what: &str, opened: usize, n: usize, failed: &BTreeMap<String, usize>) -> String {
    if failed.is_empty() {
        format!("{opened}/{n} {what} connected")
    } else {
        format!("{opened}/{n} {what} connected (failed: {})", counts(failed))
    }
}

// ---------------------------------------------------------------------------------------------
// N observers

#[derive(Default)]
struct ObserverTally {
    states: u64,
    missed: u64,
    dropped: Option<(Instant, String)>,
}

/// Reads every frame until `stop`, counting states while `counting`.
async fn observe(
    mut ws: Ws,
    counting: Arc<AtomicBool>,
    mut stop: watch::Receiver<bool>,
) -> ObserverTally {
    let mut tally = ObserverTally::default();
    let mut last = None;
    loop {
        let frame = tokio::select! {
            _ = stop.changed() => break,
            f = tokio::time::timeout(Duration::from_secs(10), ws.next()) => f,
        };
        let ended = match frame {
            Ok(Some(Ok(Message::Text(t)))) => {
                if let Some(seq) = net::state_seq(&t) {
                    if counting.load(Ordering::Relaxed) {
                        tally.states += 1;
                        if let Some(l) = last
                            && seq > l + 1
                        {
                            tally.missed += seq - l - 1;
                        }
                    }
                    last = Some(seq);
                }
                None
            }
            Ok(Some(Ok(Message::Close(f)))) => Some(close_words(f.as_ref())),
            Ok(Some(Ok(_))) | Err(_) => None,
            Ok(Some(Err(e))) => Some(format!("read failed: {e}")),
            Ok(None) => Some("the connection ended".to_string()),
        };
        if let Some(why) = ended {
            tally.dropped = Some((Instant::now(), why));
            return tally;
        }
    }
    let _ = tokio::time::timeout(Duration::from_millis(500), ws.close(None)).await;
    tally
}

#[derive(Serialize)]
struct ObserversDetails {
    asked: usize,
    connected: usize,
    failed: BTreeMap<String, usize>,
    setup_s: f64,
    mean_state_rate_hz: Option<f64>,
    min_state_rate_hz: Option<f64>,
    states_missed: u64,
    dropped_by_server: usize,
}

/// N observers, each reading every state.
pub(super) async fn observers(ctx: &Ctx) -> (Measured, Outcome) {
    let mut out = Outcome::default();
    let n = ctx.observers;
    let (opened, failed, setup_s) = open_observers(ctx, n).await;
    let connected = opened.len();
    let counting = Arc::new(AtomicBool::new(false));
    let (stop, stop_rx) = watch::channel(false);
    let mut set = JoinSet::new();
    for ws in opened {
        set.spawn(observe(ws, Arc::clone(&counting), stop_rx.clone()));
    }
    let deadline = TokioInstant::now() + ctx.secs;
    let t0 = Instant::now();
    counting.store(true, Ordering::Relaxed);
    let (m, _) = ctx.measure(deadline, async {}).await;
    counting.store(false, Ordering::Relaxed);
    let _ = stop.send(true);
    let tallies = join_all(&mut set, Duration::from_secs(3)).await;

    out.note(format!(
        "{} in {setup_s:.1} s",
        opened_note("observers", connected, n, &failed)
    ));
    let rates: Vec<f64> = tallies
        .iter()
        .map(|t| t.states as f64 / m.secs.max(1e-9))
        .collect();
    let mean = (!rates.is_empty()).then(|| rates.iter().sum::<f64>() / rates.len() as f64);
    let min = rates.iter().copied().reduce(f64::min);
    let missed: u64 = tallies.iter().map(|t| t.missed).sum();
    if let (Some(mean), Some(min)) = (mean, min) {
        out.note(format!(
            "each received {mean:.1} states/s on average (the slowest {min:.1}), {missed} states skipped in all"
        ));
    }
    let mut dropped: Vec<(f64, &str)> = tallies
        .iter()
        .filter_map(|t| {
            t.dropped
                .as_ref()
                .map(|(at, why)| (at.duration_since(t0).as_secs_f64(), why.as_str()))
        })
        .collect();
    dropped.sort_by(|a, b| a.0.total_cmp(&b.0));
    if let Some((first, why)) = dropped.first() {
        out.note(format!(
            "the server dropped {} observers (the first after {first:.1} s: {why})",
            dropped.len()
        ));
    }
    out.detail(
        "observers",
        ObserversDetails {
            asked: n,
            connected,
            failed,
            setup_s,
            mean_state_rate_hz: mean,
            min_state_rate_hz: min,
            states_missed: missed,
            dropped_by_server: dropped.len(),
        },
    );
    (m, out)
}

// ---------------------------------------------------------------------------------------------
// A stalled observer: never reads, sends PINGs back to back; and a silent one

/// Whether the peer closed (or reset) the connection, without reading from it.
fn peer_closed(s: &TcpStream) -> Option<&'static str> {
    match s
        .ready(Interest::READABLE | Interest::ERROR)
        .now_or_never()?
    {
        Ok(r) if r.is_error() => Some("connection error (reset)"),
        Ok(r) if r.is_read_closed() => Some("closed by the server"),
        Ok(_) => None,
        Err(_) => Some("connection error"),
    }
}

#[derive(Default, Serialize)]
struct PingFlood {
    receive_buffer: Option<u32>,
    pings_sent: u64,
    /// When a write first blocked for 200 ms (the server stopped reading), s.
    blocked_at_s: Option<f64>,
    dropped_at_s: Option<f64>,
    dropped: Option<String>,
    /// When the flood stopped because the server's RSS passed `--max-rss-mb`, s.
    capped_at_s: Option<f64>,
    error: Option<String>,
}

const PING_FRAME: usize = 2 + 4 + 125;

/// Writes 125-byte PING frames back to back until `deadline` (or the RSS cap); returns the
/// connection too, so that it stays open until the measurement is over.
async fn ping_flood(
    mut s: TcpStream,
    deadline: TokioInstant,
    capped: &AtomicBool,
    t0: Instant,
) -> (PingFlood, TcpStream) {
    let mut tally = PingFlood::default();
    let mut buf = Vec::with_capacity(256 * PING_FRAME);
    for _ in 0..256 {
        net::masked_frame(0x9, &[b'p'; 125], &mut buf);
    }
    let (mut off, mut bytes) = (0usize, 0u64);
    while TokioInstant::now() < deadline {
        if capped.load(Ordering::SeqCst) {
            tally.capped_at_s = Some(since(t0));
            break;
        }
        let (until, whole) = step(Duration::from_millis(200), deadline);
        // `write` is cancel-safe: on a timeout nothing was written, so frames stay whole.
        match tokio::time::timeout_at(until, s.write(&buf[off..])).await {
            Ok(Ok(0)) => {
                tally.dropped = Some("the connection closed".into());
                break;
            }
            Ok(Ok(n)) => {
                bytes += n as u64;
                off = (off + n) % buf.len();
            }
            Ok(Err(e)) => {
                tally.dropped = Some(format!("write failed: {e}"));
                break;
            }
            Err(_) => {
                if whole {
                    tally.blocked_at_s.get_or_insert(since(t0));
                }
                if let Some(why) = peer_closed(&s) {
                    tally.dropped = Some(why.into());
                    break;
                }
            }
        }
    }
    if tally.dropped.is_some() {
        tally.dropped_at_s = Some(since(t0));
    }
    tally.pings_sent = bytes / PING_FRAME as u64;
    (tally, s)
}

/// Holds a connection it never reads from until `deadline`; returns when the server closed
/// it, and the connection. A client that never reads may never see the close (the server's
/// FIN waits behind the data it did not read), so `server_let_go` asks the server's side too.
async fn silent(
    s: TcpStream,
    deadline: TokioInstant,
    t0: Instant,
    server_let_go: impl Fn() -> bool,
) -> (Option<(f64, &'static str)>, TcpStream) {
    while TokioInstant::now() < deadline {
        if let Some(why) = peer_closed(&s) {
            return (Some((since(t0), why)), s);
        }
        if server_let_go() {
            return (
                Some((
                    since(t0),
                    "the server no longer counts it; its close waits behind the unread data",
                )),
                s,
            );
        }
        tokio::time::sleep_until(step(Duration::from_millis(100), deadline).0).await;
    }
    (None, s)
}

fn held_or_dropped(what: &str, dropped: Option<(f64, &str)>, secs: f64) -> String {
    match dropped {
        Some((at, why)) => format!("{what}: dropped after {at:.1} s ({why})"),
        None => format!("{what}: still connected after {secs:.0} s"),
    }
}

/// An observer that never reads and sends PINGs back to back (the memory attack), and one that
/// only never reads.
pub(super) async fn stalled(ctx: &Ctx) -> (Measured, Outcome) {
    let mut out = Outcome::default();
    let pinger = net::raw_ws(&ctx.target, "role=observer", Some(TINY_RCVBUF)).await;
    let quiet = net::raw_ws(&ctx.target, "role=observer", Some(TINY_RCVBUF)).await;
    let deadline = TokioInstant::now() + ctx.secs;
    let t0 = Instant::now();
    let attack = async {
        let flood = async {
            match pinger {
                Ok((s, rcvbuf)) => {
                    let (mut t, s) = ping_flood(s, deadline, &ctx.rss_capped, t0).await;
                    t.receive_buffer = rcvbuf;
                    (t, Some(s))
                }
                Err(e) => {
                    let error = Some(format!("{e:#}"));
                    (
                        PingFlood {
                            error,
                            ..PingFlood::default()
                        },
                        None,
                    )
                }
            }
        };
        let idle = async {
            match quiet {
                Ok((s, _)) => {
                    // Once the PING flooder is gone, it is the only observer above the quiet
                    // phase's count.
                    let baseline = *super::lock(&ctx.baseline_clients);
                    let gone = || ctx.probe.live().observers.is_some_and(|n| n <= baseline);
                    let (dropped, s) = silent(s, deadline, t0, gone).await;
                    (Ok(dropped), Some(s))
                }
                Err(e) => (Err(format!("{e:#}")), None),
            }
        };
        tokio::join!(flood, idle)
    };
    let (m, result) = ctx.measure(deadline, attack).await;
    let secs = m.secs;
    // The connections close only now, once the measurement (the RSS at its end) is taken.
    let Some(((flood, _pinger), (idle, _quiet))) = result else {
        out.note("the stalled clients did not finish in time");
        return (m, out);
    };
    match &flood.error {
        Some(e) => out.note(format!("the PING flooder could not connect: {e}")),
        None => {
            let rate = flood.pings_sent as f64 / flood.dropped_at_s.unwrap_or(secs).max(1e-9);
            out.note(format!(
                "the PING flooder (never reads, receive buffer {} B) sent {} PINGs of 125 B ({rate:.0}/s)",
                flood.receive_buffer.map_or("?".into(), |b| b.to_string()),
                flood.pings_sent
            ));
            if let Some(at) = flood.blocked_at_s {
                out.note(format!(
                    "its writes blocked from {at:.1} s (the server stopped reading)"
                ));
            }
            if let Some(at) = flood.capped_at_s {
                out.note(format!(
                    "the flood was stopped at {at:.1} s: the server's RSS passed --max-rss-mb {}",
                    ctx.max_rss_mb
                ));
            }
            let dropped = flood.dropped_at_s.zip(flood.dropped.as_deref());
            out.note(held_or_dropped("the PING flooder", dropped, secs));
        }
    }
    match &idle {
        Ok(dropped) => out.note(held_or_dropped(
            "the silent observer (never reads)",
            *dropped,
            secs,
        )),
        Err(e) => out.note(format!("the silent observer could not connect: {e}")),
    }
    out.detail("ping_flooder", &flood);
    out.detail(
        "silent_observer_dropped_at_s",
        idle.as_ref().ok().and_then(|d| d.map(|(at, _)| at)),
    );
    (m, out)
}

// ---------------------------------------------------------------------------------------------
// A flooding observer

#[derive(Default, Serialize)]
struct Flood {
    sent: u64,
    blocked_at_s: Option<f64>,
    write_error: Option<String>,
    errors: BTreeMap<String, u64>,
    states: u64,
    other_frames: u64,
    dropped_at_s: Option<f64>,
    dropped: Option<String>,
}

/// What the flooder sends, in turn: valid pings, commands an observer may not send, junk, a
/// binary frame, a message with an unknown field, one over the size limit now and then.
fn flood_messages() -> Vec<Message> {
    let text = |s: &str| Message::Text(s.to_string().into());
    let mut m = vec![
        text(r#"{"type":"ping","t":0}"#),
        text(&released_command(1, 0.0)),
        text(r#"{"type":"#),
        text("not json at all"),
        text(r#"{"type":"nope"}"#),
        text(r#"{"type":"ping","t":0,"extra":1}"#),
        text(r#"{"type":"select","group":4}"#),
        Message::Binary(vec![0u8; 16].into()),
    ];
    m.extend(std::iter::repeat_n(text(r#"{"type":"ping","t":1}"#), 7));
    m
}

/// One flooder until `deadline`: sends as fast as it can while reading what comes back.
async fn one_flooder(ws: Ws, deadline: TokioInstant, t0: Instant) -> Flood {
    let (mut sink, mut stream) = ws.split();
    let closed = std::cell::OnceCell::new();
    let writer = async {
        let messages = flood_messages();
        let oversize =
            Message::Text(format!(r#"{{"type":"ping","t":"{}"}}"#, "x".repeat(9000)).into());
        let mut t = Flood::default();
        let mut i = 0usize;
        while TokioInstant::now() < deadline && closed.get().is_none() {
            let (until, whole) = step(Duration::from_millis(500), deadline);
            let m = if i % 64 == 63 {
                oversize.clone()
            } else {
                messages[i % messages.len()].clone()
            };
            i += 1;
            let sent = if i.is_multiple_of(32) {
                tokio::time::timeout_at(until, async {
                    sink.feed(m).await?;
                    sink.flush().await
                })
                .await
            } else {
                tokio::time::timeout_at(until, sink.feed(m)).await
            };
            match sent {
                Ok(Ok(())) => t.sent += 1,
                Ok(Err(e)) => {
                    t.write_error = Some(format!("at {:.1} s: {e}", since(t0)));
                    break;
                }
                Err(_) if whole => {
                    t.blocked_at_s.get_or_insert(since(t0));
                }
                Err(_) => {}
            }
        }
        t
    };
    let reader = async {
        let mut t = Flood::default();
        loop {
            let ended = match tokio::time::timeout_at(deadline, stream.next()).await {
                Err(_) => break,
                Ok(Some(Ok(Message::Text(text)))) => {
                    if let Some(code) = net::error_code(&text) {
                        *t.errors.entry(code.to_string()).or_default() += 1;
                    } else if net::state_seq(&text).is_some() {
                        t.states += 1;
                    } else {
                        t.other_frames += 1;
                    }
                    None
                }
                Ok(Some(Ok(Message::Close(f)))) => Some(close_words(f.as_ref())),
                Ok(Some(Ok(_))) => None,
                Ok(Some(Err(e))) => Some(format!("read failed: {e}")),
                Ok(None) => Some("the connection ended".to_string()),
            };
            if let Some(why) = ended {
                t.dropped_at_s = Some(since(t0));
                let _ = closed.set(());
                t.dropped = Some(why);
                break;
            }
        }
        t
    };
    let (w, r) = tokio::join!(writer, reader);
    Flood {
        sent: w.sent,
        blocked_at_s: w.blocked_at_s,
        write_error: w.write_error,
        ..r
    }
}

/// `--flooders` observers, with no token, each sending as fast as it can while reading what
/// comes back.
pub(super) async fn flood(ctx: &Ctx) -> (Measured, Outcome) {
    let mut out = Outcome::default();
    let n = ctx.flooders;
    let (opened, failed, _) = open_observers(ctx, n).await;
    if !failed.is_empty() {
        out.note(opened_note("flooders", opened.len(), n, &failed));
    }
    let deadline = TokioInstant::now() + ctx.secs;
    let t0 = Instant::now();
    let attack =
        futures_util::future::join_all(opened.into_iter().map(|ws| one_flooder(ws, deadline, t0)));
    let (m, result) = ctx.measure(deadline, attack).await;
    let Some(flooders) = result else {
        out.note("the flooders did not finish in time");
        return (m, out);
    };
    for (i, f) in flooders.iter().enumerate() {
        let who = if n == 1 {
            "the flooder".to_string()
        } else {
            format!("flooder {}", i + 1)
        };
        let active = f.dropped_at_s.unwrap_or(m.secs).max(1e-9);
        let errors: u64 = f.errors.values().sum();
        out.note(format!(
            "{who} (no token) sent {} messages in {active:.1} s ({:.0}/s); it got back {errors} errors{}, {} states and {} other frames",
            f.sent,
            f.sent as f64 / active,
            if f.errors.is_empty() {
                String::new()
            } else {
                format!(" ({})", counts(&f.errors))
            },
            f.states,
            f.other_frames
        ));
        if let Some(at) = f.blocked_at_s {
            out.note(format!("its writes blocked from {at:.1} s"));
        }
        match (&f.dropped_at_s, &f.dropped) {
            (Some(at), Some(why)) => out.note(format!("{who} dropped after {at:.1} s ({why})")),
            _ => out.note(format!("{who} was not dropped in {:.0} s", m.secs)),
        }
        if let Some(e) = &f.write_error {
            out.note(format!("its writes failed {e}"));
        }
    }
    out.detail("flooders", &flooders);
    (m, out)
}

// ---------------------------------------------------------------------------------------------
// A blind operator

#[derive(Default, Serialize)]
struct Blind {
    session: Option<u64>,
    receive_buffer: Option<u32>,
    /// Seconds from the blind operator's connect.
    took_over_at_s: Option<f64>,
    probe_told_at_s: Option<f64>,
    /// When the probe saw `state.operator.session` leave the blind operator's session.
    role_dropped_at_s: Option<f64>,
    /// Who operated then (`None`: nobody).
    operator_after: Option<u64>,
    probe_operates_again_at_s: Option<f64>,
    commands_sent: u64,
    blocked_at_s: Option<f64>,
    write_error: Option<String>,
    error: Option<String>,
}

/// A second operator that takes over, keeps sending deadman-released commands and never reads;
/// the probe waits for the server to drop its role, then claims the role back.
pub(super) async fn blind(ctx: &Ctx) -> (Measured, Outcome) {
    let mut out = Outcome::default();
    let deadline = TokioInstant::now() + ctx.secs;
    let attack = async {
        let t0 = Instant::now();
        let mut b = Blind::default();
        let connected = async {
            let query = ctx.target.operator_query();
            let (mut ws, rcvbuf) = net::ws(&ctx.target, &query, Some(TINY_RCVBUF)).await?;
            let hello = hello(&mut ws).await?;
            anyhow::Ok((ws, hello, rcvbuf))
        }
        .await;
        let (ws, hello, rcvbuf) = match connected {
            Ok(c) => c,
            Err(e) => {
                b.error = Some(format!("could not connect: {e:#}"));
                return b;
            }
        };
        b.receive_buffer = rcvbuf;
        b.session = hello["session"].as_u64();
        if hello["role"] != "operator" {
            b.error = Some(format!(
                "was not given the operator role ({})",
                hello["role"]
            ));
            return b;
        }
        b.took_over_at_s = Some(since(t0));
        // The read half is kept, and never polled again: the blind operator never reads.
        let (mut sink, _unread) = ws.split();
        let rate = ctx.server.command_rate_hz;
        let writer = async {
            let mut every = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
            every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let (mut sent, mut blocked, mut failed) = (0u64, None, None);
            loop {
                tokio::select! {
                    () = tokio::time::sleep_until(deadline) => break,
                    _ = every.tick() => {}
                }
                let text = released_command(sent + 1, since(t0));
                let (until, whole) = step(Duration::from_secs(1), deadline);
                match tokio::time::timeout_at(until, sink.send(Message::Text(text.into()))).await {
                    Ok(Ok(())) => sent += 1,
                    Ok(Err(e)) => {
                        failed = Some(format!("at {:.1} s: {e}", since(t0)));
                        break;
                    }
                    Err(_) if whole => {
                        blocked.get_or_insert(since(t0));
                    }
                    Err(_) => {}
                }
            }
            (sent, blocked, failed)
        };
        let watcher = async {
            let mut view = Blind::default();
            let mut claimed: Option<Instant> = None;
            while TokioInstant::now() < deadline {
                let live = ctx.probe.live();
                let blind_holds = b.session.is_some() && live.operator_session == b.session;
                if view.probe_told_at_s.is_none() && !live.operating {
                    view.probe_told_at_s = Some(since(t0));
                }
                if view.role_dropped_at_s.is_none() && view.took_over_at_s.is_none() && blind_holds
                {
                    view.took_over_at_s = Some(since(t0));
                }
                if view.took_over_at_s.is_some() && view.role_dropped_at_s.is_none() && !blind_holds
                {
                    view.role_dropped_at_s = Some(since(t0));
                    view.operator_after = live.operator_session;
                }
                if view.role_dropped_at_s.is_some() {
                    if live.operating {
                        view.probe_operates_again_at_s.get_or_insert(since(t0));
                    } else if claimed.is_none_or(|c| c.elapsed() > Duration::from_millis(500)) {
                        ctx.probe.send(ctx.target.claim(false));
                        claimed = Some(Instant::now());
                    }
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            view
        };
        let ((sent, blocked, failed), view) = tokio::join!(writer, watcher);
        Blind {
            commands_sent: sent,
            blocked_at_s: blocked,
            write_error: failed,
            probe_told_at_s: view.probe_told_at_s,
            role_dropped_at_s: view.role_dropped_at_s,
            operator_after: view.operator_after,
            probe_operates_again_at_s: view.probe_operates_again_at_s,
            ..b
        }
    };
    let (m, result) = ctx.measure(deadline, attack).await;
    let Some(b) = result else {
        out.note("the blind operator did not finish in time");
        ctx.probe.send(ctx.target.claim(true));
        return (m, out);
    };
    if let Some(e) = &b.error {
        out.note(format!("the blind operator {e}"));
    } else {
        out.note(format!(
            "the blind operator (session {}, never reads, receive buffer {} B) took over at {:.2} s{}",
            b.session.map_or("?".into(), |s| s.to_string()),
            b.receive_buffer.map_or("?".into(), |r| r.to_string()),
            b.took_over_at_s.unwrap_or(0.0),
            b.probe_told_at_s
                .map_or(String::new(), |t| format!(", the probe was told at {t:.2} s"))
        ));
        out.note(format!(
            "it sent {} deadman-released commands{}",
            b.commands_sent,
            b.blocked_at_s.map_or(String::new(), |t| format!(
                ", its writes blocked from {t:.1} s"
            ))
        ));
        if let Some(e) = &b.write_error {
            out.note(format!("its writes failed {e}"));
        }
        let probe_session = ctx.probe.live().session;
        match b.role_dropped_at_s {
            Some(at) if b.operator_after.is_some() && b.operator_after == probe_session => {
                out.note(format!(
                    "the probe took the role back at {at:.2} s by reconnecting: the server had not dropped the blind operator"
                ));
            }
            Some(at) => {
                let held = at - b.took_over_at_s.unwrap_or(0.0);
                out.note(format!(
                    "the server dropped the blind operator's role {held:.2} s after it took over"
                ));
                match b.probe_operates_again_at_s {
                    Some(again) => out.note(format!(
                        "the probe operated again {:.2} s later",
                        again - at
                    )),
                    None => out.note("the probe's claim did not get the role back in the phase"),
                }
            }
            None => {
                out.note(format!(
                    "the server did not drop the blind operator's role in {:.0} s: the probe took it back (takeover)",
                    m.secs
                ));
            }
        }
    }
    if !ctx.probe.live().operating {
        ctx.probe.send(ctx.target.claim(true));
    }
    out.detail("blind_operator", &b);
    (m, out)
}

// ---------------------------------------------------------------------------------------------
// Slowloris

#[derive(Default)]
struct SlowTally {
    sent: u64,
    closed: Option<(f64, String)>,
    response: Option<String>,
}

/// The interval between two bytes of a slowloris request.
const SLOW_BYTE: Duration = Duration::from_millis(200);

/// Sends `request` one byte every [`SLOW_BYTE`] (then `a`s, never ending the header), until
/// `deadline` or the server closes.
async fn slow_request(
    mut s: TcpStream,
    request: Arc<Vec<u8>>,
    deadline: TokioInstant,
    t0: Instant,
) -> SlowTally {
    let mut t = SlowTally::default();
    let mut every = tokio::time::interval(SLOW_BYTE);
    let mut buf = [0u8; 512];
    loop {
        tokio::select! {
            () = tokio::time::sleep_until(deadline) => return t,
            _ = every.tick() => {
                let byte = request.get(t.sent as usize).copied().unwrap_or(b'a');
                match tokio::time::timeout_at(deadline, s.write_all(&[byte])).await {
                    Ok(Ok(())) => t.sent += 1,
                    Ok(Err(e)) => {
                        t.closed = Some((since(t0), format!("write failed: {e}")));
                        return t;
                    }
                    Err(_) => return t,
                }
            }
            r = s.read(&mut buf) => match r {
                Ok(0) => {
                    t.closed = Some((since(t0), "closed".into()));
                    return t;
                }
                Ok(n) => {
                    if t.response.is_none() {
                        let text = String::from_utf8_lossy(&buf[..n]);
                        t.response = text.lines().next().map(str::to_string);
                    }
                }
                Err(e) => {
                    t.closed = Some((since(t0), format!("reset: {e}")));
                    return t;
                }
            },
        }
    }
}

/// Sends a frame header promising 1 MiB and 10 bytes of it, then reads (and drops) what the
/// server sends until `deadline`; returns when the server closed the connection.
async fn partial_frame(
    mut s: TcpStream,
    deadline: TokioInstant,
    t0: Instant,
) -> Result<Option<(f64, String)>, String> {
    let mut frame = Vec::new();
    net::frame_header(0x2, 1 << 20, &mut frame);
    frame.extend(net::mask_payload(&[0u8; 10]));
    match tokio::time::timeout_at(deadline, s.write_all(&frame)).await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(format!("write failed: {e}")),
        Err(_) => return Err("the write blocked".into()),
    }
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match tokio::time::timeout_at(deadline, s.read(&mut buf)).await {
            Err(_) => return Ok(None),
            Ok(Ok(0)) => return Ok(Some((since(t0), "closed".into()))),
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Ok(Some((since(t0), format!("reset: {e}")))),
        }
    }
}

#[derive(Serialize)]
struct SlowlorisDetails {
    asked: usize,
    connected: usize,
    failed: BTreeMap<String, usize>,
    closed_by_server: usize,
    closed_at_s: Vec<f64>,
    responses: BTreeMap<String, usize>,
    partial_frame_closed_at_s: Option<f64>,
}

/// M connections sending a request header one byte at a time, and a WebSocket frame that
/// promises 1 MiB and stops after 10 bytes.
pub(super) async fn slowloris(ctx: &Ctx) -> (Measured, Outcome) {
    let mut out = Outcome::default();
    let n = ctx.slowloris;
    let (opened, failed, setup_s) =
        open_many(n, || async { Ok(net::tcp(&ctx.target, None).await?.0) }).await;
    let frame_conn = net::raw_ws(&ctx.target, "role=observer", None).await;
    let request = Arc::new(
        format!(
            "GET /ws?role=observer HTTP/1.1\r\nHost: {}\r\nX-Slowloris: ",
            ctx.target.authority
        )
        .into_bytes(),
    );
    let deadline = TokioInstant::now() + ctx.secs;
    let t0 = Instant::now();
    let connected = opened.len();
    let mut set = JoinSet::new();
    for s in opened {
        set.spawn(slow_request(s, Arc::clone(&request), deadline, t0));
    }
    let frame_attack = async {
        match frame_conn {
            Ok((s, _)) => partial_frame(s, deadline, t0).await,
            Err(e) => Err(format!("could not connect: {e:#}")),
        }
    };
    let (m, frame) = ctx.measure(deadline, frame_attack).await;
    let tallies = join_all(&mut set, Duration::from_secs(3)).await;

    out.note(format!(
        "{} in {setup_s:.1} s, each sending a request header one byte every {} ms",
        opened_note("slowloris connections", connected, n, &failed),
        SLOW_BYTE.as_millis()
    ));
    let mut closed: Vec<f64> = tallies
        .iter()
        .filter_map(|t| t.closed.as_ref().map(|c| c.0))
        .collect();
    closed.sort_by(f64::total_cmp);
    let mut responses = BTreeMap::new();
    for r in tallies.iter().filter_map(|t| t.response.clone()) {
        *responses.entry(r).or_default() += 1;
    }
    if closed.is_empty() {
        out.note(format!("the server closed none of them in {:.0} s", m.secs));
    } else {
        out.note(format!(
            "the server closed {} of them (the first after {:.1} s, the median {:.1} s, the last {:.1} s){}",
            closed.len(),
            closed[0],
            closed[closed.len() / 2],
            closed[closed.len() - 1],
            if responses.is_empty() {
                String::new()
            } else {
                format!(", answering {}", counts(&responses))
            }
        ));
    }
    let frame_closed = match &frame {
        None => {
            out.note("the partial frame's connection did not finish in time");
            None
        }
        Some(Err(e)) => {
            out.note(format!("the partial frame (1 MiB promised): {e}"));
            None
        }
        Some(Ok(Some((at, why)))) => {
            out.note(format!(
                "a frame header promising 1 MiB then 10 bytes: the server closed it after {at:.1} s ({why})"
            ));
            Some(*at)
        }
        Some(Ok(None)) => {
            out.note(format!(
                "a frame header promising 1 MiB then 10 bytes: held open for {:.0} s",
                m.secs
            ));
            None
        }
    };
    out.detail(
        "slowloris",
        SlowlorisDetails {
            asked: n,
            connected,
            failed,
            closed_by_server: closed.len(),
            closed_at_s: closed,
            responses,
            partial_frame_closed_at_s: frame_closed,
        },
    );
    (m, out)
}

#[cfg(test)]
mod tests {
    //! The detectors against a local peer that does what a hardened server would: close a
    //! client that never reads, answer a slow request with 408, stop reading a flood.
    use super::*;
    use tokio::net::TcpListener;

    async fn pair() -> (TcpStream, TcpStream) {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (client, server) = tokio::join!(TcpStream::connect(addr), listener.accept());
        (client.expect("connect"), server.expect("accept").0)
    }

    #[tokio::test]
    async fn a_close_is_seen_without_reading() {
        let (client, mut server) = pair().await;
        server.write_all(&[7u8; 4096]).await.expect("write");
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert_eq!(peer_closed(&client), None, "unread data is not a close");
        let t0 = Instant::now();
        let deadline = TokioInstant::now() + Duration::from_secs(5);
        let closer = async {
            tokio::time::sleep(Duration::from_millis(200)).await;
            drop(server);
        };
        let ((dropped, _), ()) = tokio::join!(silent(client, deadline, t0, || false), closer);
        let (at, _) = dropped.expect("the close is seen");
        assert!(at < 2.0, "seen after {at} s");
    }

    #[tokio::test]
    async fn a_slow_request_sees_the_answer_and_the_close() {
        let (client, mut server) = pair().await;
        let t0 = Instant::now();
        let deadline = TokioInstant::now() + Duration::from_secs(5);
        let request = Arc::new(b"GET / HTTP/1.1\r\n".to_vec());
        let answer = async {
            let mut got = [0u8; 2];
            server.read_exact(&mut got).await.expect("two bytes");
            assert_eq!(&got, b"GE");
            server
                .write_all(b"HTTP/1.1 408 Request Timeout\r\n\r\n")
                .await
                .expect("answer");
            drop(server);
        };
        let (t, ()) = tokio::join!(slow_request(client, request, deadline, t0), answer);
        assert_eq!(t.response.as_deref(), Some("HTTP/1.1 408 Request Timeout"));
        assert!(t.closed.is_some());
        assert!(t.sent >= 2);
    }

    #[tokio::test]
    async fn a_ping_flood_sees_backpressure_and_the_drop() {
        let (client, server) = pair().await;
        let t0 = Instant::now();
        let deadline = TokioInstant::now() + Duration::from_secs(5);
        let capped = AtomicBool::new(false);
        // The peer never reads for a second (the writes block), then closes.
        let closer = async {
            tokio::time::sleep(Duration::from_secs(1)).await;
            drop(server);
        };
        let ((t, _), ()) = tokio::join!(ping_flood(client, deadline, &capped, t0), closer);
        assert!(t.pings_sent > 0);
        assert!(
            t.blocked_at_s.is_some_and(|b| b < 1.0),
            "{:?}",
            t.blocked_at_s
        );
        assert!(t.dropped.is_some() && t.dropped_at_s.is_some_and(|d| d < 4.0));
    }
}
