//! Property tests of the control core against the exact kinematic plant: random systems, poses
//! and command sequences, checking the invariants of DESIGN §4-§6 on every tick.

use super::ideal::{CircleSpec, IdealPlant, circle_system};
use super::object::pairwise;
use super::safety::{OperatorCommand, OperatorInput};
use super::{Controller, Event, TickOutput};
use crate::config::{ControlConfig, FilterConfig};
use crate::geometry::{Iso, Planar, distance, wrap_angle};
use crate::sets::ArmSet;
use crate::system::System;
use nalgebra::Vector3;
use proptest::prelude::*;
use std::sync::Arc;

fn spec() -> impl Strategy<Value = CircleSpec> {
    (2usize..=5)
        .prop_flat_map(|k| {
            (
                prop::collection::vec((any::<bool>(), 0usize..3, any::<bool>()), k),
                1.0..1.3f64,
                0.12..0.3f64,
                0.6..0.9f64,
                prop::collection::vec((-0.05..0.05f64, -0.05..0.05f64, -0.2..0.2f64), k),
                0.03..0.4f64,
            )
        })
        .prop_map(
            |(mut units, radius, object_radius, object_height, jitter, reach_slack)| {
                // At least two arms; every unit has an arm or a base.
                units[0].2 = true;
                units[1].2 = true;
                for u in units.iter_mut() {
                    if !u.2 {
                        u.0 = true;
                    }
                }
                CircleSpec {
                    units,
                    radius,
                    object_radius,
                    object_height,
                    jitter,
                    reach_slack,
                    lag: (0.0, 0.0),
                }
            },
        )
}

/// One operator action held for some ticks.
#[derive(Clone, Debug)]
struct Action {
    /// Mode selection by index into the system's mode list (mod its length), if any.
    select: Option<usize>,
    axes: [f64; 6],
    deadman: bool,
    ticks: usize,
}

fn actions() -> impl Strategy<Value = Vec<Action>> {
    let axis = prop_oneof![3 => Just(0.0), 2 => -1.0..1.0f64, 1 => Just(1.0), 1 => Just(-1.0)];
    prop::collection::vec(
        (
            prop::option::of(0usize..64),
            prop::array::uniform6(axis),
            prop::bool::weighted(0.85),
            1usize..40,
        )
            .prop_map(|(select, axes, deadman, ticks)| Action {
                select,
                axes,
                deadman,
                ticks,
            }),
        1..12,
    )
}

/// Actions that push: full-stick deflections held for a while, deadman mostly held, a mode
/// change now and then.
fn hard_actions() -> impl Strategy<Value = Vec<Action>> {
    let axis = prop_oneof![2 => Just(0.0), 2 => Just(1.0), 2 => Just(-1.0), 1 => -1.0..1.0f64];
    prop::collection::vec(
        (
            prop::option::of(0usize..64),
            prop::array::uniform6(axis),
            prop::bool::weighted(0.95),
            50usize..300,
        )
            .prop_map(|(select, axes, deadman, ticks)| Action {
                select,
                axes,
                deadman,
                ticks,
            }),
        2..8,
    )
}

fn config() -> ControlConfig {
    let mut c = ControlConfig::default();
    c.speeds.base_linear = 0.6;
    c.speeds.base_angular = 0.8;
    c.speeds.object_linear = 0.3;
    c.speeds.object_angular = 1.0;
    c
}

struct Run {
    system: Arc<System>,
    plant: IdealPlant,
    ctl: Controller,
    seq: u64,
    dt: f64,
}

impl Run {
    fn new(spec: &CircleSpec) -> Self {
        let (system, plant) = circle_system(spec);
        // Exact localisation: nothing to filter.
        let ctl = Controller::new(Arc::clone(&system), config()).with_filter(FilterConfig {
            enabled: false,
            ..FilterConfig::default()
        });
        let mut run = Run {
            system,
            plant,
            ctl,
            seq: 0,
            dt: 1.0 / 250.0,
        };
        // Connect and arm: one command with the deadman released.
        run.tick([0.0; 6], false, vec![]);
        run
    }

    fn tick(&mut self, axes: [f64; 6], deadman: bool, events: Vec<Event>) -> TickOutput {
        self.seq += 1;
        let operator = OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: self.seq,
                axes,
                deadman,
                received: self.plant.time,
            }),
        };
        let input = self.plant.input(&self.system, operator, events);
        let out = self.ctl.step(&input);
        self.plant.apply(&out, self.dt);
        out
    }

    fn world_from_mount(&self, arm: usize, world_from_base: &[Option<Iso>]) -> Option<Iso> {
        self.system.arms[arm].world_from_mount(|b| world_from_base[b])
    }

    /// World-frame EE targets of the grasp set on this tick (from the same tick's base poses).
    fn world_targets(&self, out: &TickOutput, grasp: ArmSet) -> Vec<Vector3<f64>> {
        grasp
            .iter()
            .filter_map(|a| {
                Some(
                    (self.world_from_mount(a, &out.world_from_base)? * out.arm_targets[a]?)
                        .translation
                        .vector,
                )
            })
            .collect()
    }
}

fn select_event(system: &System, index: usize) -> Event {
    let modes: Vec<_> = crate::modes::iter_modes(system.n(), system.m()).collect();
    let mode = modes[index % modes.len()];
    let d = crate::modes::describe(system, &mode);
    Event::Select {
        group: u64::from(d.group),
        targets: d.targets,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    /// The invariants that hold on every tick of every mode.
    #[test]
    fn invariants_hold_on_every_tick(spec in spec(), actions in actions()) {
        let mut run = Run::new(&spec);
        let mut rest: Option<(ArmSet, Vec<f64>)> = None;
        let mut prev_zero = false;
        for action in &actions {
            let mut events = Vec::new();
            if let Some(i) = action.select {
                events.push(select_event(&run.system, i));
            }
            for t in 0..action.ticks {
                let before_targets: Vec<Option<Iso>> = run.ctl.targets.clone();
                // A mode switch happens with the sticks centred (as the operator must:
                // a deflected stick counts as zero in the new mode until it is centred).
                let switching = t == 0 && !events.is_empty();
                let ev = if t == 0 { std::mem::take(&mut events) } else { Vec::new() };
                let axes = if switching { [0.0; 6] } else { action.axes };
                let out = run.tick(axes, action.deadman, ev);

                // No NaN from finite input.
                for c in &out.base_commands {
                    prop_assert!(c.to_array().iter().all(|v| v.is_finite()), "{c:?}");
                }
                for t in out.arm_targets.iter().flatten() {
                    prop_assert!(crate::geometry::pose_is_finite(t));
                }

                // No deadman: zero motion, at once. The deadman held with the sticks centred:
                // only followers move, to close their formation error (and by no more than
                // their feedback asks for it). Targets hold once the previous tick's motion has
                // been absorbed (two still ticks in a row).
                let zero = !action.deadman || axes.iter().all(|a| *a == 0.0);
                if !action.deadman {
                    prop_assert!(out.base_commands.iter().all(|c| c.is_zero()), "bases move without the deadman: {:?}", out.base_commands);
                }
                if zero {
                    let f = &run.ctl.config.follower;
                    for (b, c) in out.base_commands.iter().enumerate() {
                        match out.formation_errors[b] {
                            Some(e) => {
                                let v = c.forward.hypot(c.lateral);
                                prop_assert!(v <= f.kp * e.position * 1.5 + f.integral_limit + 1e-9,
                                    "follower {b} moves {v} m/s for a {} m error", e.position);
                                prop_assert!(c.yaw_rate.abs() <= f.kp_yaw * e.heading.abs() * 1.5 + f.integral_limit + 1e-9
                                    + (f.unicycle_ky * e.position.abs() + f.unicycle_ktheta) * v,
                                    "follower {b} turns {} rad/s", c.yaw_rate);
                            }
                            None => prop_assert!(c.is_zero(), "base {b} moves without command: {c:?}"),
                        }
                    }
                }
                let still = zero && out.base_commands.iter().all(|c| c.is_zero());
                if still && prev_zero && t > 0 {
                    for (a, (now, before)) in out.arm_targets.iter().zip(&before_targets).enumerate() {
                        if let (Some(now), Some(before)) = (now, before) {
                            prop_assert!(distance(now, before) < 1e-9 && now.rotation.angle_to(&before.rotation) < 1e-9,
                                "arm {a} moved without command");
                        }
                    }
                }
                prev_zero = still;

                // Rigidity: pairwise distances of grasping targets never change while held.
                match (out.mode.group.cooperative(), run.ctl.object()) {
                    (true, Some(obj)) => {
                        let d = pairwise(&run.world_targets(&out, obj.grasp));
                        match &rest {
                            Some((g, d0)) if *g == obj.grasp => {
                                for (a, b) in d.iter().zip(d0) {
                                    prop_assert!((a - b).abs() <= 1e-9 * b.max(1.0), "distance {a} vs {b}");
                                }
                            }
                            _ => rest = Some((obj.grasp, d)),
                        }
                    }
                    (_, None) => rest = None,
                    _ => {}
                }

                // No target ever leaves its reach (the start is feasible), skid-steer followers
                // included: what they cannot follow, their arms absorb, within reach.
                for (a, t) in out.arm_targets.iter().enumerate() {
                    if let Some(t) = t {
                        let m = run.system.arms[a].reach.margin(&t.translation.vector);
                        prop_assert!(m >= -1e-9, "arm {a} target outside reach by {m}");
                    }
                }
            }
        }
    }

    /// Group 4: roll and yaw keep every EE on the sphere about a fixed centre, two EEs on a line
    /// through it (paper Figures 7 and 8); pitch moves no EE of a two-arm grasp.
    #[test]
    fn rotations_in_group_4(spec in spec(), axis in prop_oneof![Just(3usize), Just(4usize), Just(5usize)], rate in prop_oneof![-1.0..-0.2f64, 0.2..1.0f64], ticks in 10usize..120) {
        let mut run = Run::new(&spec);
        let first_two = vec![run.system.arms[0].id.clone(), run.system.arms[1].id.clone()];
        run.tick([0.0; 6], false, vec![Event::Select { group: 4, targets: first_two }]);
        let out = run.tick([0.0; 6], true, vec![]);
        let obj = run.ctl.object().expect("established").clone();
        let p0 = run.world_targets(&out, obj.grasp);
        let c0 = obj.world_from_object.translation.vector;
        let mut axes = [0.0; 6];
        axes[axis] = rate;
        for _ in 0..ticks {
            let out = run.tick(axes, true, vec![]);
            if out.step_scale < 1.0 {
                break; // a reach limit acted: the remaining motion is not a pure rotation test
            }
            let p = run.world_targets(&out, obj.grasp);
            let c = run.ctl.object().expect("held").world_from_object.translation.vector;
            prop_assert!((c - c0).norm() < 1e-9, "the centre does not move");
            prop_assert!(((p[0] - c).norm() - obj.diameter / 2.0).abs() < 1e-9, "on the circle of diameter D");
            prop_assert!(((p[0] - c) + (p[1] - c)).norm() < 1e-9, "on a line through the centre");
            if axis == 4 {
                prop_assert!((p[0] - p0[0]).norm() < 1e-9 && (p[1] - p0[1]).norm() < 1e-9, "pitch turns the EEs without moving them");
            }
        }
    }

    /// Groups 2 and 6 leave the object's world pose unchanged; groups 3 and 5 keep it constant in
    /// the leader's frame; followers' desired poses stay rigid with the leader.
    #[test]
    fn object_and_formation_per_group(spec in spec(), group in prop_oneof![Just(2u64), Just(3u64), Just(5u64), Just(6u64)],
                                      axes in prop::array::uniform6(-1.0..1.0f64), ticks in 5usize..80) {
        let mut run = Run::new(&spec);
        let m = run.system.m();
        prop_assume!(if group >= 5 { m >= 2 } else { m >= 1 });
        run.tick([0.0; 6], false, vec![Event::Select { group, targets: vec![] }]);
        let out = run.tick([0.0; 6], true, vec![]);
        prop_assume!(run.ctl.object().is_some() && out.freeze.is_empty());
        let leader = out.mode.leader().expect("a leader");
        let w_obj0 = run.ctl.object().expect("held").world_from_object;
        let wl0 = run.plant.world_from_base[leader];
        let leader_from_object0 = wl0.inverse() * w_obj0;
        let mut formation0: Option<Vec<Planar>> = None;
        for _ in 0..ticks {
            let wl = out_leader(&run, leader);
            let out = run.tick(axes, true, vec![]);
            let w_obj = run.ctl.object().expect("held").world_from_object;
            match group {
                2 | 6 => prop_assert!(distance(&w_obj, &w_obj0) < 1e-12 && w_obj.rotation.angle_to(&w_obj0.rotation) < 1e-12),
                _ => {
                    let lo = wl.inverse() * w_obj;
                    prop_assert!(distance(&lo, &leader_from_object0) < 1e-9 && lo.rotation.angle_to(&leader_from_object0.rotation) < 1e-9,
                        "object constant in the leader's frame");
                }
            }
            if group >= 5 {
                let wl = Planar::from_pose(&wl);
                let rel: Vec<Planar> = out
                    .mode
                    .moving_bases()
                    .iter()
                    .filter(|b| *b != leader)
                    .filter_map(|b| out.formation_targets[b].map(|d| wl.inverse().compose(d)))
                    .collect();
                match &formation0 {
                    None => formation0 = Some(rel),
                    Some(r0) => {
                        for (a, b) in rel.iter().zip(r0) {
                            prop_assert!((a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9 && wrap_angle(a.yaw - b.yaw).abs() < 1e-9,
                                "desired follower pose rigid with the leader");
                        }
                    }
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    /// Bases that lag and delay their commands and run up to 10 % fast or slow (as their
    /// configs declare): no grasping target ever leaves its reach, in any mode, whatever the
    /// operator does.
    #[test]
    fn no_target_leaves_its_reach_under_base_lag_and_delay(
        spec in spec(),
        slack in 0.03..0.15f64,
        delay in 0.0..0.12f64,
        time_constant in 0.02..0.35f64,
        speed in prop::collection::vec(0.9..1.1f64, 5),
        actions in hard_actions(),
    ) {
        reach_holds_under_lag(spec, slack, (delay, time_constant), &speed, &actions)?;
    }
}

/// The body of `no_target_leaves_its_reach_under_base_lag_and_delay`.
fn reach_holds_under_lag(
    mut spec: CircleSpec,
    slack: f64,
    lag: (f64, f64),
    speed: &[f64],
    actions: &[Action],
) -> Result<(), TestCaseError> {
    spec.lag = lag;
    spec.reach_slack = slack;
    let mut run = Run::new(&spec);
    let m = run.system.m();
    run.plant.lag = Some(super::ideal::LaggedBases::new(
        lag.0,
        lag.1,
        speed[..m].to_vec(),
    ));
    for action in actions {
        let mut events = Vec::new();
        if let Some(i) = action.select {
            events.push(select_event(&run.system, i));
        }
        for t in 0..action.ticks {
            let switching = t == 0 && !events.is_empty();
            let ev = if t == 0 {
                std::mem::take(&mut events)
            } else {
                Vec::new()
            };
            let axes = if switching { [0.0; 6] } else { action.axes };
            let out = run.tick(axes, action.deadman, ev);
            if !out.mode.group.cooperative() {
                continue;
            }
            for (a, target) in out.arm_targets.iter().enumerate() {
                if let Some(target) = target {
                    let margin = run.system.arms[a].reach.margin(&target.translation.vector);
                    prop_assert!(
                        margin >= -1e-9,
                        "arm {a} target outside reach by {margin} (group {:?}, tick {})",
                        out.mode.group,
                        run.seq
                    );
                }
            }
        }
    }
    Ok(())
}

/// An action of a found case: the deadman held throughout.
fn act(select: Option<usize>, axes: [f64; 6], ticks: usize) -> Action {
    Action {
        select,
        axes,
        deadman: true,
        ticks,
    }
}

/// A case the reach property found (2026-12-17): two mobile units and a fixed arm, a base 2 %
/// fast with a 0.15 s lag, full-stick commands across several modes.
#[test]
fn reach_holds_in_the_case_found_with_a_fixed_arm_and_a_fast_lagging_base() {
    let spec = CircleSpec {
        units: vec![(true, 0, true), (true, 0, true), (false, 0, true)],
        radius: 1.250361331969336,
        object_radius: 0.17662247592460356,
        object_height: 0.6,
        jitter: vec![
            (0.0, 0.0, 0.0),
            (
                0.03452204067473574,
                0.020894343487382953,
                0.18738691766766083,
            ),
            (0.0, 0.0, 0.0),
        ],
        reach_slack: 0.03,
        lag: (0.0, 0.0),
    };
    let actions = [
        act(
            Some(11),
            [0.0, -1.0, -1.0, 0.0, 0.0, 0.7334711101258735],
            118,
        ),
        act(Some(21), [1.0, 0.0, 1.0, -1.0, 0.0, -1.0], 285),
        act(None, [0.0, -1.0, 0.0, 0.0, 0.0, 1.0], 92),
        act(
            Some(55),
            [0.47618558350845247, 0.0, -1.0, 0.0, 1.0, -1.0],
            252,
        ),
        act(
            Some(19),
            [-1.0, -1.0, -1.0, 0.36127597214410234, -1.0, 1.0],
            256,
        ),
        act(
            Some(6),
            [1.0, 1.0, 0.0, -0.31614775883595153, 0.0, 1.0],
            190,
        ),
    ];
    let speed = [1.021719327062192, 0.9, 0.9, 0.9, 0.9];
    let r = reach_holds_under_lag(
        spec,
        0.12290337006966966,
        (0.0, 0.1537414079740026),
        &speed,
        &actions,
    );
    assert!(r.is_ok(), "{r:?}");
}

/// A second case the reach property found (2026-12-17): a mobile arm, a fixed arm and three
/// bare bases 10 % slow with a 0.12 s lag; group 5 carries the object at full stick.
#[test]
fn reach_holds_in_the_case_found_with_slow_lagging_bases_carrying_the_object() {
    let spec = CircleSpec {
        units: vec![
            (true, 2, true),
            (false, 0, true),
            (true, 0, false),
            (true, 0, false),
            (true, 0, false),
        ],
        radius: 1.0,
        object_radius: 0.12,
        object_height: 0.6,
        jitter: vec![(0.0, 0.0, 0.0); 5],
        reach_slack: 0.03,
        lag: (0.0, 0.0),
    };
    let actions = [
        act(
            Some(21),
            [1.0, 0.0, -1.0, 0.8518541996033199, 1.0, 1.0],
            126,
        ),
        act(
            None,
            [
                -1.0,
                1.0,
                -0.6583637482506487,
                0.0,
                -0.18089315871539668,
                1.0,
            ],
            224,
        ),
        act(Some(40), [-1.0, -1.0, -1.0, -1.0, 1.0, 0.0], 211),
        act(
            Some(48),
            [
                0.8444661314248333,
                1.0,
                1.0,
                -0.2981229604344128,
                -1.0,
                -1.0,
            ],
            62,
        ),
        act(Some(58), [1.0, 0.0, -1.0, -1.0, 1.0, -1.0], 241),
    ];
    let r = reach_holds_under_lag(spec, 0.03, (0.0, 0.12151714042749115), &[0.9; 5], &actions);
    assert!(r.is_ok(), "{r:?}");
}

/// Two units facing each other across a 0.4 m object, each given as (has base, base kind, has arm).
fn pair(units: [(bool, usize, bool); 2]) -> CircleSpec {
    CircleSpec {
        units: units.to_vec(),
        radius: 1.1,
        object_radius: 0.2,
        object_height: 0.8,
        jitter: vec![(0.0, 0.0, 0.0); 2],
        reach_slack: 0.3,
        lag: (0.0, 0.0),
    }
}

fn out_leader(run: &Run, leader: usize) -> Iso {
    run.plant.world_from_base[leader]
}

#[test]
fn group_one_motion_of_a_grasping_arm_releases_the_object_but_cycling_does_not() {
    let spec = pair([(true, 0, true), (true, 0, true)]);
    let mut run = Run::new(&spec);
    run.tick(
        [0.0; 6],
        false,
        vec![Event::Select {
            group: 4,
            targets: vec![],
        }],
    );
    assert!(
        run.ctl.object().is_some(),
        "entering group 4 establishes the object"
    );
    for _ in 0..8 {
        run.tick([0.0; 6], false, vec![Event::CycleGroup]);
    }
    run.tick(
        [0.0; 6],
        false,
        vec![Event::Select {
            group: 1,
            targets: vec!["u0.arm".into()],
        }],
    );
    assert!(
        run.ctl.object().is_some(),
        "cycling through group 1 releases nothing"
    );
    run.tick(
        [0.0; 6],
        true,
        vec![Event::Select {
            group: 1,
            targets: vec!["u1.base".into()],
        }],
    );
    assert!(
        run.ctl.object().is_some(),
        "a base command of zero releases nothing"
    );
    run.tick([0.5, 0.0, 0.0, 0.0, 0.0, 0.0], true, vec![]);
    assert!(
        run.ctl.object().is_none(),
        "moving a grasping arm's base in group 1 releases"
    );
}

#[test]
fn stale_localisation_freezes_cooperative_motion_but_not_group_one() {
    let spec = pair([(true, 0, true), (true, 0, true)]);
    let mut run = Run::new(&spec);
    run.tick(
        [0.0; 6],
        false,
        vec![Event::Select {
            group: 5,
            targets: vec![],
        }],
    );
    // Localisation stops: every stamp stays at this time.
    let frozen_at = run.plant.time;
    let stale_input = |run: &mut Run, axes: [f64; 6], events: Vec<Event>| {
        run.seq += 1;
        let operator = OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: run.seq,
                axes,
                deadman: true,
                received: run.plant.time,
            }),
        };
        let mut input = run.plant.input(&run.system, operator, events);
        for b in &mut input.bases {
            if let Some(s) = b.world_from_body.as_mut() {
                s.stamp = frozen_at;
            }
        }
        let out = run.ctl.step(&input);
        run.plant.apply(&out, run.dt);
        out
    };
    let mut last = None;
    for _ in 0..100 {
        last = Some(stale_input(
            &mut run,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![],
        ));
    }
    let out = last.expect("ran");
    assert!(
        !out.tracking_ok && !out.freeze.is_empty(),
        "{:?}",
        out.freeze
    );
    assert!(
        out.base_commands.iter().all(|c| c.is_zero()),
        "frozen: {:?}",
        out.base_commands
    );
    stale_input(
        &mut run,
        [0.0; 6],
        vec![Event::Select {
            group: 1,
            targets: vec!["u0.base".into()],
        }],
    );
    let out = stale_input(&mut run, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], vec![]);
    assert!(
        out.tracking_ok && out.base_commands[0].forward > 0.0,
        "group 1 works without localisation: {:?} {:?}",
        out.freeze,
        out.base_commands
    );
}

#[test]
fn estop_latches_until_reset_and_reset_rearms() {
    let spec = pair([(true, 0, true), (true, 0, true)]);
    let mut run = Run::new(&spec);
    let go = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    run.tick(
        [0.0; 6],
        true,
        vec![Event::Select {
            group: 1,
            targets: vec!["u0.base".into()],
        }],
    );
    assert!(run.tick(go, true, vec![]).base_commands[0].forward > 0.0);
    assert!(run.tick(go, true, vec![Event::Estop]).base_commands[0].is_zero());
    for _ in 0..10 {
        let out = run.tick(go, true, vec![]);
        assert!(out.safety.estop && out.base_commands[0].is_zero());
    }
    let out = run.tick(go, true, vec![Event::Reset]);
    assert!(
        !out.safety.estop && out.safety.rearm && out.base_commands[0].is_zero(),
        "reset needs a deadman release"
    );
    run.tick(go, false, vec![]);
    assert!(run.tick(go, true, vec![]).base_commands[0].forward > 0.0);
}

#[test]
fn reach_limit_scales_the_whole_step_and_names_the_arm() {
    let spec = pair([(true, 0, true), (false, 0, true)]);
    let mut run = Run::new(&spec);
    run.tick(
        [0.0; 6],
        false,
        vec![Event::Select {
            group: 4,
            targets: vec![],
        }],
    );
    let mut limited = None;
    for _ in 0..2000 {
        // Push the object straight up: both arms run out of height range.
        let out = run.tick([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], true, vec![]);
        if out.step_scale < 1.0 {
            limited = Some(out);
            break;
        }
    }
    let out = limited.expect("a limit acts before 2000 ticks");
    assert!(
        out.limits
            .iter()
            .any(|l| l.kind == super::limits::LimitKind::Reach),
        "{:?}",
        out.limits
    );
    // Keep pushing: the object slows down and settles `reach_floor_m` from the boundary,
    // nothing leaves reach.
    let mut z = Vec::new();
    let mut last = out;
    for _ in 0..3000 {
        last = run.tick([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], true, vec![]);
        z.push(
            run.ctl
                .object()
                .expect("held")
                .world_from_object
                .translation
                .z,
        );
        for (a, t) in last.arm_targets.iter().enumerate() {
            let m = run.system.arms[a]
                .reach
                .margin(&t.expect("target").translation.vector);
            assert!(m >= -1e-9, "arm {a} outside reach by {m}");
        }
    }
    assert!(
        z[2999] - z[1999] < 1e-3,
        "settled: {} -> {}",
        z[1999],
        z[2999]
    );
    let reach = last
        .limits
        .iter()
        .find(|l| l.kind == super::limits::LimitKind::Reach)
        .expect("still limited");
    let floor = run.ctl.config.limits.reach_floor_m;
    assert!(
        reach.margin >= floor - 1e-6 && reach.margin < floor + 1e-3,
        "at the floor margin from the boundary: {reach:?}"
    );
    assert!(
        last.step_scale < 0.01,
        "almost nothing of the step is applied: {}",
        last.step_scale
    );
}

#[test]
fn a_stick_held_through_a_mode_change_moves_nothing_until_centred() {
    let spec = pair([(true, 0, true), (true, 0, true)]);
    let mut run = Run::new(&spec);
    let push = [0.8, 0.0, 0.0, 0.0, 0.0, 0.0];
    run.tick(
        [0.0; 6],
        false,
        vec![Event::Select {
            group: 4,
            targets: vec![],
        }],
    );
    run.tick([0.0; 6], true, vec![]);
    assert!(
        run.tick(push, true, vec![]).moving,
        "group 4 moves the object"
    );
    // Switch to group 5 with the stick still pushed: the bases must not start.
    let out = run.tick(
        push,
        true,
        vec![Event::Select {
            group: 5,
            targets: vec![],
        }],
    );
    assert!(out.recentre && !out.moving && out.base_commands.iter().all(|c| c.is_zero()));
    for _ in 0..20 {
        let out = run.tick(push, true, vec![]);
        assert!(out.recentre && out.base_commands.iter().all(|c| c.is_zero()));
    }
    let out = run.tick([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], true, vec![]);
    assert!(!out.recentre, "near centre clears it");
    assert!(
        run.tick(push, true, vec![])
            .base_commands
            .iter()
            .any(|c| !c.is_zero()),
        "then the new mode moves"
    );
}

#[test]
fn group_1_moves_no_part_whose_link_is_down() {
    let spec = pair([(true, 0, true), (true, 0, true)]);
    let mut run = Run::new(&spec);
    let step = |run: &mut Run, links_up: bool| {
        run.seq += 1;
        let operator = OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: run.seq,
                axes: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                deadman: true,
                received: run.plant.time,
            }),
        };
        let mut input = run.plant.input(&run.system, operator, vec![]);
        for b in &mut input.bases {
            b.link_ok = links_up;
        }
        for a in &mut input.arms {
            a.link_ok = links_up;
        }
        let out = run.ctl.step(&input);
        run.plant.apply(&out, run.dt);
        out
    };
    for part in ["u0.base", "u0.arm"] {
        let select = Event::Select {
            group: 1,
            targets: vec![part.into()],
        };
        // Centre the sticks after the mode change, then push: with the link up it moves.
        run.tick([0.0; 6], true, vec![select]);
        let mut moved = false;
        for _ in 0..10 {
            moved |= step(&mut run, true).moving;
        }
        assert!(moved, "{part} moves with its link up");
        // Its commands cannot arrive: nothing moves, nothing is shown moving.
        let mut last = None;
        for _ in 0..60 {
            last = Some(step(&mut run, false));
        }
        let out = last.expect("ran");
        assert!(
            !out.moving && out.base_commands.iter().all(|c| c.is_zero()),
            "{part}: {:?}",
            out.base_commands
        );
        let held = step(&mut run, false).arm_targets;
        assert_eq!(held, out.arm_targets, "{part}: arm targets stay put");
    }
}
