//! Simulated grippers: the jaws close and open at a constant rate (`close_time_s` from fully
//! open to closed), and a gripper holds the object only once it is fully closed.

use crate::config::SimGripperSetup;
use crate::control::gripper::GripperState;

/// One simulated gripper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SimGripperState {
    /// How far closed: 0 open, 1 closed.
    pub closure: f64,
    /// The last command (true = close), if any.
    pub commanded: Option<bool>,
    /// Closure per second.
    rate: f64,
}

impl SimGripperState {
    /// A gripper as its setup says (open unless it starts closed).
    pub(crate) fn new(setup: &SimGripperSetup) -> Self {
        SimGripperState {
            closure: if setup.start_closed { 1.0 } else { 0.0 },
            commanded: None,
            rate: 1.0 / setup.close_time_s.max(1e-3),
        }
    }

    /// Receives a command.
    pub(crate) fn command(&mut self, close: bool) {
        self.commanded = Some(close);
    }

    /// Integrates one step of `dt` seconds.
    pub(crate) fn step(&mut self, dt: f64) {
        let goal = match self.commanded {
            Some(true) => 1.0,
            Some(false) => 0.0,
            None => return,
        };
        let step = self.rate * dt;
        self.closure = if goal > self.closure {
            (self.closure + step).min(goal)
        } else {
            (self.closure - step).max(goal)
        };
    }

    /// Fully closed: it holds what is between its jaws.
    pub(crate) fn closed(&self) -> bool {
        self.closure >= 1.0
    }

    /// What it reports.
    pub(crate) fn state(&self) -> GripperState {
        if self.closure >= 1.0 {
            GripperState::Closed
        } else if self.closure <= 0.0 {
            GripperState::Open
        } else if self.commanded == Some(false) {
            GripperState::Opening
        } else {
            GripperState::Closing
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closes_and_opens_over_its_time() {
        let mut g = SimGripperState::new(&SimGripperSetup {
            close_time_s: 0.5,
            start_closed: false,
        });
        assert_eq!(g.state(), GripperState::Open);
        g.step(1.0);
        assert_eq!(
            g.state(),
            GripperState::Open,
            "nothing commanded, nothing moves"
        );
        g.command(true);
        g.step(0.25);
        assert_eq!(g.state(), GripperState::Closing);
        assert!((g.closure - 0.5).abs() < 1e-12);
        assert!(!g.closed());
        g.step(0.3);
        assert_eq!(g.state(), GripperState::Closed);
        assert!(g.closed());
        g.command(false);
        g.step(0.1);
        assert_eq!(g.state(), GripperState::Opening);
        g.step(1.0);
        assert_eq!(g.state(), GripperState::Open);
    }
}
