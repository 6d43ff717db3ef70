//! The fixed-rate control loop: its own OS thread, never blocked by clients.
//!
//! Lifecycle: [`spawn`] starts the thread; every period it drains the operator's requests
//! (`try_recv`), advances simulated dynamics, reads feedback and localisation, runs one
//! [`Controller::step`], sends every base velocity and arm target, and publishes a
//! [`Snapshot`] (a non-blocking `watch` send). Late ticks are counted and skipped, never
//! bunched. Between ticks it sleeps on the desk's [`Wake`](super::wake::Wake): a change that
//! starts or stops motion runs the next tick at once (at most one such early tick per period)
//! and the schedule restarts from it. [`LoopHandle::stop`] makes it send zero velocity to every
//! base and exit.

use super::desk::{Desk, Request};
use super::journal::JournalSender;
use super::snapshot::{Anchored, LoopStats, MotionInfo, Snapshot};
use super::wake::Woke;
use crate::backend::Clock;
pub(crate) use crate::backend::{Backends, TickRecord};
use crate::control::{Controller, Stamped};
use crate::geometry::{BaseVelocity, Iso};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// A running loop.
pub(crate) struct LoopHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl LoopHandle {
    /// Stops the loop (bases get zero velocity) and waits for the thread.
    pub(crate) fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!("the control loop thread panicked");
        }
    }
}

impl Drop for LoopHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the loop needs.
pub(crate) struct LoopParts {
    /// The control core.
    pub controller: Controller,
    /// Robots and localisation.
    pub backends: Backends,
    /// The operator's desk.
    pub desk: Arc<Desk>,
    /// The desk's request queue.
    pub requests: mpsc::Receiver<Request>,
    /// The console clock.
    pub clock: Clock,
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Where snapshots go.
    pub snapshots: watch::Sender<Arc<Snapshot>>,
    /// Every snapshot also goes to the journal (never waiting for it).
    pub journal: JournalSender,
}

/// Starts the loop thread.
pub(crate) fn spawn(parts: LoopParts) -> std::io::Result<LoopHandle> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("control-loop".into())
        .spawn(move || run(parts, &flag))?;
    Ok(LoopHandle {
        stop,
        thread: Some(thread),
    })
}

fn run(parts: LoopParts, stop: &AtomicBool) {
    let LoopParts {
        controller,
        mut backends,
        desk,
        requests,
        clock,
        rate_hz,
        snapshots,
        journal,
    } = parts;
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        ticks(
            controller,
            &mut backends,
            &desk,
            requests,
            clock,
            rate_hz,
            &snapshots,
            &journal,
            stop,
        )
    }));
    // Whatever ended the loop (a stop, or a panic anywhere in a tick), every base gets zero.
    stop_all(&mut backends, clock, period);
    if ran.is_err() {
        tracing::error!("the control loop panicked: every base was sent zero; the console stops");
        super::fatal();
    }
}

/// Sends zero velocity to every base, a few times over at least 100 ms so that a lossy or
/// rate-limited transport gets it. A back end that panics here does not keep the others from
/// getting theirs.
fn stop_all(backends: &mut Backends, clock: Clock, period: Duration) {
    let repeats = (Duration::from_millis(100).as_secs_f64() / period.as_secs_f64())
        .ceil()
        .clamp(5.0, 100.0) as usize;
    for _ in 0..repeats {
        let now = clock.now();
        for b in &mut backends.bases {
            let sent = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                b.set_velocity(now, BaseVelocity::ZERO)
            }));
            if sent.is_err() {
                tracing::error!("a base back end panicked while being stopped");
            }
        }
        std::thread::sleep(period);
    }
}

#[allow(clippy::too_many_arguments)]
fn ticks(
    mut controller: Controller,
    backends: &mut Backends,
    desk: &Desk,
    mut requests: mpsc::Receiver<Request>,
    clock: Clock,
    rate_hz: f64,
    snapshots: &watch::Sender<Arc<Snapshot>>,
    journal: &JournalSender,
    stop: &AtomicBool,
) {
    let m = controller.system().m();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut next = Instant::now();
    // When an early tick may next run: one per period at most.
    let mut early_from = next;
    let mut early = false;
    let mut stats = LoopStats {
        rate_hz,
        priority: super::timing::request_priority("the control loop"),
        ..LoopStats::default()
    };
    let mut lateness = super::timing::Lateness::new(rate_hz);
    let mut motion = MotionInfo::default();
    let mut poses: Vec<Option<Stamped>> = vec![None; m];
    let mut last_world_from_base: Vec<Option<Iso>> = vec![None; m];
    let mut stops_applied = 0u64;
    let mut estop_by = None;
    let mut anchored = Arc::new(Anchored::default());
    tracing::info!(rate_hz, "control loop started");
    while !stop.load(Ordering::Relaxed) {
        let started = Instant::now();
        // An early tick has no schedule to be late against.
        if !early {
            let late = started.saturating_duration_since(next);
            if let Some(summary) = lateness.record(late) {
                stats.late_p50_ms = summary.p50_ms;
                stats.late_p99_ms = summary.p99_ms;
                stats.late_max_ms = summary.max_ms;
            }
            if late > period {
                // The slots after this tick's have passed too: they are skipped (each counts),
                // never run back to back, and the schedule restarts from now.
                stats.overruns += super::timing::missed_slots(late, period);
                next = started;
            }
        }
        let now = clock.now();
        desk.set_tick(stats.ticks + 1);

        let mut events = Vec::new();
        let mut replies = Vec::new();
        // Stops first: an e-stop request is a counter on the desk, never a queued message.
        let stops = desk.stops();
        let stop_now = stops > stops_applied;
        if stop_now {
            events.push(crate::control::Event::Estop);
        }
        while let Ok(req) = requests.try_recv() {
            if desk.accepts(req.session, &req.event) {
                events.push(req.event);
                replies.push(req.reply);
            }
            // Otherwise the reply is dropped: the session reports it as read-only.
        }
        let (operator, info) = desk.operator_input();
        let TickRecord {
            output: out,
            mount_from_ee,
            base_links,
            arm_links,
            gripper_links,
            truth,
        } = backends.tick(&mut controller, now, operator, events, &mut poses);
        if stop_now {
            // The first stop since the e-stop was last clear latched it: that sender is shown.
            let sender = desk.stop_sender(stops_applied, stops);
            if estop_by.is_none() {
                estop_by = sender;
            }
            // The e-stop's own result (always Ok) has no one waiting on the queue.
            stops_applied = stops;
        }
        if !out.safety.estop {
            estop_by = None;
        }
        if out.anchor_odometry {
            let bases = backends.poses.anchor_odometry();
            let names: Vec<&str> = bases
                .iter()
                .filter_map(|&j| controller.system().bases.get(j).map(|b| b.id.as_str()))
                .collect();
            tracing::info!(bases = ?names, "odometry re-anchored at the start poses");
            anchored = Arc::new(Anchored {
                count: anchored.count + 1,
                bases,
            });
        }
        let queued_results = &out.event_results[usize::from(stop_now)..];
        for (reply, result) in replies.into_iter().zip(queued_results.iter()) {
            let _ = reply.send(result.clone());
        }

        let active = out.moving || out.base_commands.iter().any(|c| !c.is_zero());
        if active != motion.active {
            motion = MotionInfo {
                active,
                changed_tick: out.tick,
            };
        }
        for (last, fresh) in last_world_from_base.iter_mut().zip(&out.world_from_base) {
            if fresh.is_some() {
                *last = *fresh;
            }
        }
        stats.ticks += 1;
        let elapsed = started.elapsed().as_secs_f64() * 1e3;
        stats.last_tick_ms = elapsed;
        stats.max_tick_ms = stats.max_tick_ms.max(elapsed);
        let snapshot = Snapshot {
            last_world_from_base: last_world_from_base.clone(),
            mount_from_ee: mount_from_ee.iter().map(|s| s.map(|s| s.pose)).collect(),
            odometry: backends.bases.iter().map(|b| b.odometry()).collect(),
            localisation: backends.poses.link(now),
            base_links,
            arm_links,
            gripper_links,
            truth,
            operator: info,
            motion: motion.clone(),
            stats: stats.clone(),
            object_axes: controller.object_axes(),
            stops_applied,
            estop_by,
            anchored: Arc::clone(&anchored),
            output: out,
        };
        let snapshot = Arc::new(snapshot);
        journal.offer(&snapshot);
        snapshots.send_replace(snapshot);

        // A tick that computes for longer than a period makes the next one late: counted there.
        next += period;
        early = desk.wake().wait(next, early_from) == Woke::Early;
        if early {
            let woke = Instant::now();
            stats.early_ticks += 1;
            early_from = woke + period;
            next = woke;
        }
    }
    tracing::info!(
        ticks = stats.ticks,
        early_ticks = stats.early_ticks,
        overruns = stats.overruns,
        "control loop stopped"
    );
}
