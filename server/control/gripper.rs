//! Grippers as the control core sees them: what a gripper reports ([`GripperState`],
//! [`GripperFeedback`]), what the controller commanded, and the rule that joins them — whether
//! a gripper holds its share of the object ([`GripperStatus::holds`]).
//!
//! The rule (README, "Grippers"): entering a cooperative group needs every gripper of the
//! grasp set holding; opening a gripper that holds the held object in a cooperative group is
//! refused; a grasping gripper that stops holding in a cooperative group freezes cooperative
//! motion. A gripper holds when its link is up, it was not commanded open, and it reports
//! closed (a gripper that starts closed holds before any command) — or, when it reports
//! nothing at all (a rosbridge gripper without a state topic), when it was commanded closed.
//! Pure: no I/O, no clock.

use schemars::JsonSchema;
use serde::Serialize;

/// What a gripper reports (or, commanded but silent, is taken to be doing).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GripperState {
    /// Fully open.
    Open,
    /// Moving towards closed.
    Closing,
    /// Closed (on the object, or fully).
    Closed,
    /// Moving towards open.
    Opening,
    /// Nothing known: no feedback (yet), or the link is down.
    #[default]
    Unknown,
}

impl GripperState {
    /// The word the state and the event log use.
    pub fn word(self) -> &'static str {
        match self {
            GripperState::Open => "open",
            GripperState::Closing => "closing",
            GripperState::Closed => "closed",
            GripperState::Opening => "opening",
            GripperState::Unknown => "unknown",
        }
    }

    /// The state a two-valued report (`closed` true or false) means while the gripper was last
    /// commanded `commanded` (true = close): a report that still disagrees with the command is
    /// the gripper on its way.
    pub fn of_report(closed: bool, commanded: Option<bool>) -> GripperState {
        match (closed, commanded) {
            (true, Some(false)) => GripperState::Opening,
            (false, Some(true)) => GripperState::Closing,
            (true, _) => GripperState::Closed,
            (false, _) => GripperState::Open,
        }
    }
}

/// One gripper's feedback for one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GripperFeedback {
    /// What it reports now.
    pub state: GripperState,
    /// It has a way to report at all (a simulated gripper, a state topic); without one its
    /// state stays unknown and the command is taken for it.
    pub reports: bool,
    /// Its connection is up.
    pub link_ok: bool,
}

/// One gripper as the controller reports it each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperStatus {
    /// The last command: `Some(true)` close, `Some(false)` open, `None` nothing commanded yet
    /// (nothing is sent to a gripper until the operator commands it).
    pub commanded: Option<bool>,
    /// Its feedback.
    pub feedback: GripperFeedback,
}

impl GripperStatus {
    /// Whether it holds its share of the object: link up, not commanded open, and reported
    /// closed — or, reporting nothing, commanded closed.
    pub fn holds(&self) -> bool {
        let f = &self.feedback;
        self.commanded != Some(false)
            && f.link_ok
            && match f.state {
                GripperState::Closed => true,
                GripperState::Unknown => !f.reports && self.commanded == Some(true),
                _ => false,
            }
    }

    /// What to call its state: the report, or for a gripper without one, what was commanded.
    pub fn shown_state(&self) -> GripperState {
        let f = &self.feedback;
        match (f.reports, f.link_ok, self.commanded) {
            (false, true, Some(true)) => GripperState::Closed,
            (false, true, Some(false)) => GripperState::Open,
            _ => f.state,
        }
    }
}

/// Why a gripper request was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GripperError {
    /// The part id names no arm, or an arm without a gripper.
    #[error("`{0}` is not an arm with a gripper (hello.system lists each arm's `gripper`)")]
    NoGripper(String),
    /// The e-stop is latched: nothing moves, grippers included.
    #[error("the e-stop is latched: reset it before moving the gripper of {0}")]
    Estop(String),
    /// Opening it would drop the object the cooperative group holds.
    #[error(
        "the gripper of {0} holds the object in a cooperative group: opening it would drop the \
         object; leave the group first (group 1)"
    )]
    HoldsObject(String),
    /// Its link is down: the command could not reach it.
    #[error("the gripper of {0} is not connected (its link is down: see its `link` in the state)")]
    LinkDown(String),
}

impl GripperError {
    /// The protocol's error code.
    pub fn code(&self) -> &'static str {
        match self {
            GripperError::NoGripper(_) => "no_gripper",
            GripperError::Estop(_) => "estop_latched",
            GripperError::HoldsObject(_) => "gripper_holds_object",
            GripperError::LinkDown(_) => "gripper_link_down",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(commanded: Option<bool>, state: GripperState, reports: bool) -> GripperStatus {
        GripperStatus {
            commanded,
            feedback: GripperFeedback {
                state,
                reports,
                link_ok: true,
            },
        }
    }

    #[test]
    fn holds_only_when_closed_and_not_commanded_open() {
        use GripperState::*;
        assert!(status(Some(true), Closed, true).holds());
        for s in [Open, Closing, Opening, Unknown] {
            assert!(!status(Some(true), s, true).holds(), "{s:?}");
        }
        assert!(!status(Some(false), Closed, true).holds(), "commanded open");
        assert!(
            status(None, Closed, true).holds(),
            "closed from the start: it holds"
        );
        assert!(
            !status(None, Unknown, false).holds(),
            "silent and never commanded"
        );
        // Without feedback the command is taken for the state, but only while the link is up.
        let silent = status(Some(true), Unknown, false);
        assert!(silent.holds());
        assert_eq!(silent.shown_state(), Closed);
        let mut down = silent;
        down.feedback.link_ok = false;
        assert!(!down.holds());
        assert_eq!(down.shown_state(), Unknown);
    }

    #[test]
    fn a_report_that_disagrees_with_the_command_is_on_its_way() {
        use GripperState::*;
        assert_eq!(GripperState::of_report(true, Some(true)), Closed);
        assert_eq!(GripperState::of_report(false, Some(true)), Closing);
        assert_eq!(GripperState::of_report(true, Some(false)), Opening);
        assert_eq!(GripperState::of_report(false, None), Open);
    }
}
