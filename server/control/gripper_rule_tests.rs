//! The gripper rule against the embedded simulator: a cooperative mode is entered only with
//! every grasping gripper closed, a gripper holding the object in a cooperative group does not
//! open, and the simulated object is held only by closed grippers.

use super::gripper::GripperState;
use super::{Controller, Event, EventError, TickOutput};
use crate::backend::{Backends, ObjectTruth};
use crate::control::safety::OperatorInput;
use crate::sim::{SharedWorld, SimWorld};
use std::path::Path;
use std::sync::Arc;

const TEXT: &str = r#"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = { p = [0, 0.3, 0] }
reach = { max_radius = 0.9 }
[unit.arm.gripper]
close_time_s = 0.2

[[unit]]
id = "right"
[unit.arm]
world_from_mount = { p = [0, -0.3, 0] }
reach = { max_radius = 0.9 }
[unit.arm.gripper]
close_time_s = 0.2
"#;

struct Rig {
    controller: Controller,
    backends: Backends,
    time: f64,
    poses: Vec<Option<super::Stamped>>,
}

impl Rig {
    fn new() -> Rig {
        let plan = crate::config::from_text(TEXT, Path::new("grippers.toml")).expect("valid");
        let system = Arc::new(plan.system);
        let sim = plan.backends.simulator.expect("simulated");
        let world = SharedWorld::new(SimWorld::new(Arc::clone(&system), &sim));
        Rig {
            controller: Controller::new(system, plan.control),
            backends: world.backends(),
            time: 0.0,
            poses: Vec::new(),
        }
    }

    /// Both grippers closed, in group 4 with the object held.
    fn holding() -> Rig {
        let mut rig = Rig::new();
        rig.request(gripper("left.arm", true)).expect("close");
        rig.request(gripper("right.arm", true)).expect("close");
        rig.run(0.4);
        rig.request(group4()).expect("group 4");
        rig.run(0.5);
        rig
    }

    fn tick(&mut self, events: Vec<Event>) -> (TickOutput, Option<ObjectTruth>) {
        self.time += 0.004;
        let r = self.backends.tick(
            &mut self.controller,
            self.time,
            OperatorInput::default(),
            events,
            &mut self.poses,
        );
        (r.output, r.truth)
    }

    fn request(&mut self, e: Event) -> Result<(), EventError> {
        let (out, _) = self.tick(vec![e]);
        out.event_results[0].clone()
    }

    /// Ticks for `s` seconds; the last tick's output.
    fn run(&mut self, s: f64) -> (TickOutput, Option<ObjectTruth>) {
        let mut last = self.tick(Vec::new());
        while self.time < s {
            last = self.tick(Vec::new());
        }
        last
    }
}

fn gripper(arm: &str, close: bool) -> Event {
    Event::Gripper {
        arm: arm.into(),
        close,
    }
}

fn group4() -> Event {
    Event::Select {
        group: 4,
        targets: vec!["left.arm".into(), "right.arm".into()],
    }
}

#[test]
fn a_cooperative_mode_needs_every_grasping_gripper_closed() {
    let mut rig = Rig::new();
    rig.run(0.1);
    let refused = rig.request(group4()).expect_err("both grippers open");
    assert_eq!(refused.code(), "gripper_open");
    assert!(
        refused.to_string().contains("left.arm is open"),
        "{refused}"
    );
    assert_eq!(
        rig.controller.mode().group.number(),
        1,
        "the mode is unchanged"
    );
    // Cycling into a cooperative group is refused the same way.
    assert_eq!(
        rig.request(Event::CycleGroup).map_err(|e| e.code()),
        Err("gripper_open")
    );

    rig.request(gripper("left.arm", true)).expect("close left");
    let (out, _) = rig.tick(Vec::new());
    let left = out.grippers[0].expect("left has a gripper");
    assert_eq!(left.commanded, Some(true));
    assert_eq!(left.feedback.state, GripperState::Closing);
    // Closing is not closed.
    let refused = rig
        .request(group4())
        .expect_err("left still closing, right open");
    assert!(
        refused.to_string().contains("left.arm is closing"),
        "{refused}"
    );
    let t = rig.time;
    rig.run(t + 0.3);
    let refused = rig.request(group4()).expect_err("right open");
    assert!(
        refused.to_string().contains("right.arm is open"),
        "{refused}"
    );

    rig.request(gripper("right.arm", true))
        .expect("close right");
    let t = rig.time;
    let (out, _) = rig.run(t + 0.3);
    assert!(out.grippers.iter().all(|g| g.is_some_and(|g| g.holds())));
    rig.request(group4()).expect("both closed: group 4");
    let t = rig.time;
    let (out, truth) = rig.run(t + 0.1);
    assert!(
        out.object.as_ref().is_some_and(|o| o.held),
        "{:?}",
        out.object
    );
    assert!(out.freeze.is_empty(), "{:?}", out.freeze);
    assert!(
        truth.is_some_and(|t| t.held),
        "the simulated object is held"
    );
}

#[test]
fn a_holding_gripper_does_not_open_in_a_cooperative_group() {
    let mut rig = Rig::holding();
    let refused = rig.request(gripper("left.arm", false)).expect_err("holds");
    assert_eq!(refused.code(), "gripper_holds_object");
    assert!(refused.to_string().contains("left.arm"), "{refused}");
    let (out, _) = rig.tick(Vec::new());
    assert_eq!(out.grippers[0].and_then(|g| g.commanded), Some(true));
    // The gamepad's toggle would open both: refused as a whole.
    assert_eq!(
        rig.request(Event::GripperToggle).map_err(|e| e.code()),
        Err("gripper_holds_object")
    );

    // Leaving the group first: opening is allowed and releases the object, and the
    // simulator drops it.
    rig.request(Event::Select {
        group: 1,
        targets: vec!["left.arm".into()],
    })
    .expect("group 1");
    rig.request(gripper("left.arm", false))
        .expect("open in group 1");
    let (out, truth) = rig.run(0.9);
    assert!(out.object.as_ref().is_none_or(|o| !o.held), "released");
    assert!(truth.is_none_or(|t| !t.held), "the simulator holds nothing");
    assert_eq!(
        out.grippers[0].map(|g| g.feedback.state),
        Some(GripperState::Open)
    );

    // Nothing moves under a latched e-stop, grippers included; unknown arms are named.
    rig.request(Event::Estop).expect("estop");
    let refused = rig.request(gripper("left.arm", true)).expect_err("estop");
    assert_eq!(refused.code(), "estop_latched");
    let refused = rig
        .request(gripper("nobody.arm", true))
        .expect_err("unknown");
    assert_eq!(refused.code(), "no_gripper");
    assert!(refused.to_string().contains("nobody.arm"), "{refused}");
}

#[test]
fn a_gripper_that_lets_go_freezes_cooperative_motion() {
    let mut rig = Rig::holding();
    // The simulated right gripper opens behind the controller's back (a fault).
    if let Some(g) = rig.backends.grippers[1].as_mut() {
        g.command(rig.time, false);
    }
    let (out, truth) = rig.tick(Vec::new());
    assert!(
        out.freeze
            .iter()
            .any(|f| matches!(f, super::Freeze::Gripper(1, GripperState::Opening))),
        "{:?}",
        out.freeze
    );
    assert!(truth.is_some_and(|t| !t.held), "the simulator dropped it");
}
