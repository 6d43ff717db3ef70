//! Wakes the control loop early for a change that must reach the robots at once.
//!
//! The loop runs on a fixed schedule, so a command waits up to one period to be read. A change
//! that starts or stops motion — an e-stop, the deadman pressed or released, the sticks leaving
//! or returning to zero, the operator lost or replaced, a source switch — should not wait: the
//! desk [`Wake::notify`]s, and the loop, sleeping in [`Wake::wait`], runs its next tick at once
//! instead of at its scheduled time. The schedule then restarts from that tick.
//!
//! Early ticks are bounded: at most one per period (the caller passes when the next one may
//! run), so no client can make the loop run faster than twice its rate. A notification that
//! finds the scheduled tick already due (a loop running late) is served by that tick. The loop stays
//! deterministic given its inputs: every tick's time is passed into the core and recorded.

use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Instant;

/// A flag the desk raises and the loop sleeps on.
#[derive(Debug, Default)]
pub(crate) struct Wake {
    pending: Mutex<bool>,
    cv: Condvar,
}

/// How a [`Wake::wait`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Woke {
    /// The scheduled time came.
    Scheduled,
    /// A change was notified: run a tick now.
    Early,
}

impl Wake {
    /// Asks for a tick now (never blocks on the loop: a short lock and a futex wake).
    pub(crate) fn notify(&self) {
        *self.pending.lock().unwrap_or_else(PoisonError::into_inner) = true;
        self.cv.notify_one();
    }

    /// Sleeps until `scheduled`, or until a change is notified and `early_from` has come,
    /// whichever is first. A notification before `early_from` (an early tick ran less than a
    /// period ago) is kept and acted on at `early_from`, or by the scheduled tick if that
    /// comes first. Either way the pending flag is cleared: the tick that follows reads the
    /// desk afresh.
    pub(crate) fn wait(&self, scheduled: Instant, early_from: Instant) -> Woke {
        let mut pending = self.pending.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            let now = Instant::now();
            if now >= scheduled {
                *pending = false;
                return Woke::Scheduled;
            }
            if *pending && now >= early_from {
                *pending = false;
                return Woke::Early;
            }
            let until = if *pending {
                early_from.min(scheduled)
            } else {
                scheduled
            };
            pending = self
                .cv
                .wait_timeout(pending, until.saturating_duration_since(now))
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Duration;

    #[test]
    fn sleeps_to_the_schedule_without_a_notification() {
        let wake = Wake::default();
        let start = Instant::now();
        let scheduled = start + Duration::from_millis(20);
        assert_eq!(wake.wait(scheduled, start), Woke::Scheduled);
        assert!(Instant::now() >= scheduled);
    }

    #[test]
    fn a_notification_wakes_it_before_the_schedule() {
        let wake = Arc::new(Wake::default());
        let other = Arc::clone(&wake);
        let start = Instant::now();
        // Far enough away that only the notification can end the wait first.
        let scheduled = start + Duration::from_secs(30);
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            other.notify();
        });
        assert_eq!(wake.wait(scheduled, start), Woke::Early);
        assert!(Instant::now() < scheduled);
        t.join().ok();
    }

    #[test]
    fn a_notification_already_pending_returns_at_once() {
        let wake = Wake::default();
        wake.notify();
        let start = Instant::now();
        assert_eq!(
            wake.wait(start + Duration::from_secs(30), start),
            Woke::Early
        );
        // The flag was cleared: the next wait sleeps to its schedule.
        let next = Instant::now() + Duration::from_millis(5);
        assert_eq!(wake.wait(next, start), Woke::Scheduled);
    }

    #[test]
    fn an_early_tick_waits_for_its_budget() {
        let wake = Wake::default();
        wake.notify();
        let start = Instant::now();
        let early_from = start + Duration::from_millis(15);
        assert_eq!(
            wake.wait(start + Duration::from_secs(30), early_from),
            Woke::Early
        );
        assert!(Instant::now() >= early_from);
    }

    #[test]
    fn the_schedule_wins_over_a_later_budget() {
        let wake = Wake::default();
        wake.notify();
        let start = Instant::now();
        let scheduled = start + Duration::from_millis(10);
        assert_eq!(
            wake.wait(scheduled, start + Duration::from_secs(30)),
            Woke::Scheduled
        );
        // The scheduled tick reads the change: nothing is left pending.
        let next = Instant::now() + Duration::from_millis(5);
        assert_eq!(wake.wait(next, Instant::now()), Woke::Scheduled);
    }
}
