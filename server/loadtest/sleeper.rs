//! The machine's own missed ticks: a thread in this tool that sleeps to a fixed schedule at the
//! console's loop rate, at the real-time priority the loop asks for, and counts the slots it
//! misses exactly as the loop counts its overruns ([`missed_slots`]). It does no work, so what
//! it misses in a phase the machine missed (a virtual CPU descheduled by its host, another
//! process): the figure to read the console's overruns against.
//!
//! Lifecycle: [`Sleeper::start`] before the first phase; [`Sleeper::missed`] is read at each
//! phase's ends; dropping it stops the thread.

use crate::protocol::state::LoopPriority;
use crate::runtime::timing::{missed_slots, request_priority};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The running sleeper.
pub(super) struct Sleeper {
    missed: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// The scheduling it got (as the loop reports its own).
    pub(super) priority: LoopPriority,
}

impl Sleeper {
    /// Starts sleeping at `rate_hz`.
    pub(super) fn start(rate_hz: f64) -> std::io::Result<Sleeper> {
        let period = Duration::from_secs_f64(1.0 / rate_hz.clamp(1.0, 10_000.0));
        let missed = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (m, s) = (Arc::clone(&missed), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("machine-sleeper".into())
            .spawn(move || {
                let _ = tx.send(request_priority("the load tool's sleeper"));
                let mut next = Instant::now();
                while !s.load(Ordering::Relaxed) {
                    next += period;
                    let now = Instant::now();
                    if next > now {
                        std::thread::sleep(next - now);
                    }
                    let late = Instant::now().saturating_duration_since(next);
                    let skipped = missed_slots(late, period);
                    if skipped > 0 {
                        m.fetch_add(skipped, Ordering::Relaxed);
                        next = Instant::now();
                    }
                }
            })?;
        let priority = rx.recv().unwrap_or(LoopPriority {
            real_time: false,
            detail: "the sleeper thread ended at once",
        });
        Ok(Sleeper {
            missed,
            stop,
            thread: Some(thread),
            priority,
        })
    }

    /// Slots missed so far.
    pub(super) fn missed(&self) -> u64 {
        self.missed.load(Ordering::Relaxed)
    }
}

impl Drop for Sleeper {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_sleeps_and_stops() {
        let s = Sleeper::start(1000.0).expect("sleeper");
        std::thread::sleep(Duration::from_millis(20));
        // Whatever the machine did, the count is a count, and dropping it ends the thread.
        let _ = s.missed();
        assert!(!s.priority.detail.is_empty());
        drop(s);
    }
}
