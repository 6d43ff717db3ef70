//! The safety gate in front of all motion (DESIGN §6): deadman, watchdog, latched e-stop, re-arm.
//!
//! Motion is allowed only while all of these hold: an operator is connected, their latest command
//! is younger than the watchdog timeout, it holds the deadman, the e-stop is not latched, and the
//! deadman has been released at least once since the last arming event. Arming events are
//! start-up, an e-stop reset, a change of operator (connect, disconnect, takeover) and a watchdog
//! trip: someone holding the button (or a stuck button, or a link that comes back after a stall)
//! at that moment does not start motion.

use serde::{Deserialize, Serialize};

/// An operator's high-level command (the protocol's `command` message), as received.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperatorCommand {
    /// The client's sequence number.
    pub seq: u64,
    /// `[x, y, z, roll, pitch, yaw]`, each in [-1, 1].
    pub axes: [f64; 6],
    /// Deadman (enable) held.
    pub deadman: bool,
    /// When it was received, in controller time (seconds).
    pub received: f64,
}

/// Who is operating, as the controller sees it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OperatorInput {
    /// Id of the connected operator session; `None` when nobody operates.
    pub session: Option<u64>,
    /// The latest command of the active input source of that session.
    pub command: Option<OperatorCommand>,
}

/// The result of the safety gate on one tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SafetyStatus {
    /// The deadman is held now (in a fresh command).
    pub deadman: bool,
    /// The e-stop is latched.
    pub estop: bool,
    /// The watchdog tripped: no command, or the last one is older than the timeout.
    pub watchdog: bool,
    /// The deadman must be released once before motion is allowed.
    pub rearm: bool,
    /// Motion is allowed this tick.
    pub active: bool,
}

/// Safety state carried from tick to tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Safety {
    estop: bool,
    rearm: bool,
    session: Option<u64>,
    /// Time of the previous evaluation.
    last: Option<f64>,
}

impl Default for Safety {
    fn default() -> Self {
        Safety {
            estop: false,
            rearm: true,
            session: None,
            last: None,
        }
    }
}

impl Safety {
    /// Latches the e-stop.
    pub fn estop(&mut self) {
        self.estop = true;
    }

    /// Clears a latched e-stop; motion then needs the deadman released and pressed again.
    pub fn reset(&mut self) {
        if self.estop {
            self.estop = false;
            self.rearm = true;
        }
    }

    /// Whether the e-stop is latched.
    pub fn latched(&self) -> bool {
        self.estop
    }

    /// Evaluates the gate for this tick.
    pub fn evaluate(
        &mut self,
        time: f64,
        operator: &OperatorInput,
        watchdog_s: f64,
    ) -> SafetyStatus {
        if operator.session != self.session {
            self.session = operator.session;
            self.rearm = true;
        }
        let fresh = operator.command.filter(|c| {
            operator.session.is_some()
                && time - c.received <= watchdog_s
                && time >= c.received - 1.0
        });
        // A gap between ticks longer than the watchdog (this process was stalled or stopped)
        // trips it too: commands were not being applied, whatever arrives now.
        let stalled = self.last.is_some_and(|t| time - t > watchdog_s);
        self.last = Some(time);
        let watchdog = fresh.is_none() || stalled;
        if watchdog {
            // Commands that resume after a gap do not resume motion: release first.
            self.rearm = true;
        }
        let deadman = fresh.is_some_and(|c| c.deadman) && !stalled;
        if !stalled && fresh.is_some_and(|c| !c.deadman) {
            self.rearm = false;
        }
        SafetyStatus {
            deadman,
            estop: self.estop,
            watchdog,
            rearm: self.rearm,
            active: deadman && !self.estop && !self.rearm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(deadman: bool, received: f64) -> OperatorInput {
        OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: 0,
                axes: [0.0; 6],
                deadman,
                received,
            }),
        }
    }

    #[test]
    fn needs_a_release_before_the_first_motion() {
        let mut s = Safety::default();
        assert!(
            !s.evaluate(0.0, &cmd(true, 0.0), 0.2).active,
            "held at connect: no motion"
        );
        assert!(!s.evaluate(0.1, &cmd(false, 0.1), 0.2).active);
        assert!(s.evaluate(0.2, &cmd(true, 0.2), 0.2).active);
    }

    #[test]
    fn watchdog_and_estop() {
        let mut s = Safety::default();
        s.evaluate(0.0, &cmd(false, 0.0), 0.2);
        assert!(s.evaluate(0.1, &cmd(true, 0.1), 0.2).active);
        let st = s.evaluate(0.35, &cmd(true, 0.1), 0.2);
        assert!(st.watchdog && !st.active, "stale command counts as zero");
        let st = s.evaluate(0.4, &cmd(true, 0.4), 0.2);
        assert!(
            !st.active && st.rearm,
            "fresh commands after a trip do not resume motion by themselves"
        );
        s.evaluate(0.45, &cmd(false, 0.45), 0.2);
        assert!(
            s.evaluate(0.5, &cmd(true, 0.5), 0.2).active,
            "a release re-arms"
        );
        s.estop();
        assert!(!s.evaluate(0.55, &cmd(true, 0.55), 0.2).active);
        s.reset();
        assert!(
            !s.evaluate(0.6, &cmd(true, 0.6), 0.2).active,
            "reset re-arms"
        );
        s.evaluate(0.7, &cmd(false, 0.7), 0.2);
        assert!(s.evaluate(0.8, &cmd(true, 0.8), 0.2).active);
    }

    #[test]
    fn a_stall_of_the_loop_itself_trips_the_watchdog() {
        let mut s = Safety::default();
        s.evaluate(0.0, &cmd(false, 0.0), 0.2);
        assert!(s.evaluate(0.1, &cmd(true, 0.1), 0.2).active);
        // The process was stopped for a second; a fresh command is waiting when it resumes.
        let st = s.evaluate(1.1, &cmd(true, 1.1), 0.2);
        assert!(st.watchdog && !st.active && st.rearm, "{st:?}");
        assert!(!s.evaluate(1.11, &cmd(true, 1.11), 0.2).active);
        s.evaluate(1.12, &cmd(false, 1.12), 0.2);
        assert!(s.evaluate(1.13, &cmd(true, 1.13), 0.2).active);
    }

    #[test]
    fn operator_change_rearms() {
        let mut s = Safety::default();
        s.evaluate(0.0, &cmd(false, 0.0), 0.2);
        assert!(s.evaluate(0.1, &cmd(true, 0.1), 0.2).active);
        let mut other = cmd(true, 0.2);
        other.session = Some(2);
        assert!(!s.evaluate(0.2, &other, 0.2).active);
        let gone = OperatorInput {
            session: None,
            command: Some(OperatorCommand {
                seq: 0,
                axes: [0.0; 6],
                deadman: true,
                received: 0.3,
            }),
        };
        assert!(
            !s.evaluate(0.3, &gone, 0.2).active,
            "no operator, no motion"
        );
    }
}
