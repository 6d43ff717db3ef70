//! The control loop's timing: how late each tick wakes against its schedule, as percentiles
//! over a recent window ([`Lateness`]), and the scheduling priority the loop thread asked for
//! and got ([`request_priority`]), and how many scheduled ticks a late one missed
//! ([`missed_slots`]).
//!
//! Nothing here allocates after start: the window is a fixed ring, and the percentiles are
//! recomputed a few times a second in a scratch buffer made once.

use crate::protocol::state::LoopPriority;
use std::time::Duration;

/// Seconds of ticks the percentiles cover.
pub(crate) const WINDOW_S: f64 = 5.0;

/// Wake-up lateness of recent ticks.
#[derive(Debug)]
pub(crate) struct Lateness {
    ring: Vec<f64>,
    next: usize,
    filled: usize,
    scratch: Vec<f64>,
    since_summary: usize,
    summary_every: usize,
}

/// Percentiles of the window, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Summary {
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Lateness {
    /// A window of [`WINDOW_S`] at `rate_hz`, summarised four times a second.
    pub(crate) fn new(rate_hz: f64) -> Lateness {
        let len = ((rate_hz * WINDOW_S).ceil() as usize).clamp(16, 20_000);
        Lateness {
            ring: vec![0.0; len],
            next: 0,
            filled: 0,
            scratch: Vec::with_capacity(len),
            since_summary: 0,
            summary_every: ((rate_hz / 4.0).ceil() as usize).max(1),
        }
    }

    /// Records one tick's lateness; returns a fresh summary when one is due.
    pub(crate) fn record(&mut self, late: Duration) -> Option<Summary> {
        self.ring[self.next] = late.as_secs_f64() * 1e3;
        self.next = (self.next + 1) % self.ring.len();
        self.filled = (self.filled + 1).min(self.ring.len());
        self.since_summary += 1;
        if self.since_summary < self.summary_every {
            return None;
        }
        self.since_summary = 0;
        Some(self.summary())
    }

    fn summary(&mut self) -> Summary {
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.ring[..self.filled]);
        let n = self.scratch.len();
        if n == 0 {
            return Summary::default();
        }
        let rank = |q: f64| (((n - 1) as f64) * q).round() as usize;
        let mut at = |k: usize| {
            let (_, v, _) = self.scratch.select_nth_unstable_by(k, f64::total_cmp);
            *v
        };
        Summary {
            p50_ms: at(rank(0.5)),
            p99_ms: at(rank(0.99)),
            max_ms: at(n - 1),
        }
    }
}

/// The scheduled slots a tick that woke `late` has missed: none within a period, then one per
/// whole period (the loop skips them rather than run them back to back).
pub(crate) fn missed_slots(late: Duration, period: Duration) -> u64 {
    if period.is_zero() || late <= period {
        return 0;
    }
    (late.as_nanos() / period.as_nanos()) as u64
}

/// Asks for real-time scheduling (SCHED_FIFO) for the calling thread and a 1 µs timer slack,
/// and says what it got; logs it, naming the thread as `what`.
pub(crate) fn request_priority(what: &str) -> LoopPriority {
    #[cfg(target_os = "linux")]
    {
        // A finer timer slack makes the sleeps end when asked (the default is 50 µs).
        // SAFETY: prctl with PR_SET_TIMERSLACK takes a plain integer and touches no memory.
        unsafe {
            libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong);
        }
        const PRIORITY: i32 = 20;
        const GRANTED: &str = "SCHED_FIFO 20";
        let param = libc::sched_param {
            sched_priority: PRIORITY,
        };
        // SAFETY: `param` is a valid sched_param for the duration of the call; pid 0 is the
        // calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            tracing::info!("{what} runs at real-time priority (SCHED_FIFO {PRIORITY})");
            return LoopPriority {
                real_time: true,
                detail: GRANTED,
            };
        }
        let why = match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::EPERM) => {
                "SCHED_FIFO not permitted: grant CAP_SYS_NICE or an rtprio limit (limits.conf, \
                 LimitRTPRIO=) for the lowest tick lateness under load"
            }
            _ => "SCHED_FIFO refused by the system",
        };
        tracing::warn!("{what} runs at normal priority: {why}");
        LoopPriority {
            real_time: false,
            detail: why,
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        LoopPriority {
            real_time: false,
            detail: "real-time priority is only requested on Linux",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_late_by_more_than_a_period_misses_one_slot_per_whole_period() {
        let ms = |x: u64| Duration::from_micros(x * 100);
        let period = ms(40); // 4 ms, 250 Hz
        assert_eq!(missed_slots(ms(0), period), 0);
        assert_eq!(missed_slots(ms(39), period), 0);
        assert_eq!(
            missed_slots(ms(40), period),
            0,
            "exactly a period: its slot is now"
        );
        assert_eq!(missed_slots(ms(41), period), 1);
        assert_eq!(missed_slots(ms(79), period), 1);
        assert_eq!(missed_slots(ms(80), period), 2);
        assert_eq!(missed_slots(ms(400), period), 10, "a 40 ms stall");
        assert_eq!(missed_slots(ms(10), Duration::ZERO), 0);
    }

    #[test]
    fn percentiles_cover_the_recent_window_only() {
        let mut l = Lateness::new(16.0 / WINDOW_S); // a ring of 16 ticks, summarised every tick
        let ms = |x: f64| Duration::from_secs_f64(x / 1e3);
        let mut last = None;
        for i in 0..16 {
            last = l.record(ms(f64::from(i)));
        }
        let s = last.unwrap_or_default();
        assert_eq!((s.p50_ms.round(), s.max_ms.round()), (8.0, 15.0), "{s:?}");
        for _ in 0..16 {
            last = l.record(ms(1.0));
        }
        let s = last.unwrap_or_default();
        assert!(
            (s.max_ms - 1.0).abs() < 1e-9,
            "the old ticks left the window: {s:?}"
        );
    }
}
