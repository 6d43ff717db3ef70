//! The control goals of issue 8, asserted on the deterministic bench scenarios (every shipped
//! simulated config, every cooperative group, full and half stick, noise on and off), and the
//! measured strain guard against a simulated fault. These are outcomes of simulated physics
//! with time as an input: exactly reproducible, independent of the machine's speed.

use coop_teleop::bench::{self, BenchConfig, Session};
use coop_teleop::config::FollowerLaw;
use coop_teleop::control::{Event, Freeze};
use std::path::Path;

#[test]
fn the_bench_goals_hold_on_every_shipped_config() {
    let files = bench::shipped_configs(Path::new("config")).expect("config/");
    assert!(files.len() >= 5, "the shipped simulated configs: {files:?}");
    let configs: Vec<BenchConfig> = files
        .iter()
        .map(|f| BenchConfig::load(f).expect("a valid config"))
        .collect();
    let outcomes = bench::run_all(&configs, 2);
    let g = bench::goals(&outcomes, "legged-sim");
    let table = bench::table(&outcomes);
    assert!(
        g.legged_follower_rms <= 0.02,
        "legged follower RMS {} m > 2 cm\n{table}",
        g.legged_follower_rms
    );
    assert!(
        g.legged_follower_max <= 0.05,
        "legged follower max {} m > 5 cm\n{table}",
        g.legged_follower_max
    );
    assert!(
        g.legged_ratio <= 0.1,
        "closed loop / open loop {} > 1/10\n{table}",
        g.legged_ratio
    );
    assert!(
        g.strain_max <= 0.002,
        "grasp strain {} m > 2 mm\n{table}",
        g.strain_max
    );
    assert_eq!(
        g.reach_violations, 0,
        "targets outside their reach\n{table}"
    );
    assert!(
        g.straight_speed_min >= 0.5,
        "a straight drive got {} of the speed asked\n{table}",
        g.straight_speed_min
    );
    // The open loop really is the paper's: it drifts.
    let open_worst = outcomes
        .iter()
        .filter(|o| o.scenario.law == FollowerLaw::OpenLoop && o.scenario.config == "legged-sim")
        .filter_map(|o| o.metrics.follower_max)
        .fold(0.0, f64::max);
    assert!(
        open_worst > 0.1,
        "the open-loop baseline drifts: {open_worst} m"
    );
}

#[test]
fn the_strain_guard_freezes_when_an_arm_is_stuck_and_lets_go_when_it_is_not() {
    let bc = BenchConfig::load(Path::new("config/sim-paper.toml")).expect("config");
    let mut s = Session::new(&bc, FollowerLaw::ClosedLoop, true);
    let freeze_m = s.plan.control.strain.freeze_m;
    let warn_m = s.plan.control.strain.warn_m;
    let select = Event::Select {
        group: 4,
        targets: vec!["husky.arm".into(), "dingo.arm".into()],
    };
    let mut events = vec![select];
    // Settle, arm, and start moving the object.
    while s.time() < 1.5 {
        let deadman = s.time() > 1.2;
        s.tick([0.0; 6], deadman, std::mem::take(&mut events));
    }
    // The Husky's arm jams.
    s.world.lock().hold_back_arm(0, 0.0);
    // Along the diameter (world y), so the jammed arm changes the EEs' distance directly.
    let push = [0.0, 0.8, 0.0, 0.0, 0.0, 0.0];
    let mut tripped = None;
    while s.time() < 6.0 {
        let rec = s.tick(push, true, vec![]);
        let strain = rec.output.freeze.iter().find_map(|f| match f {
            Freeze::Strain(_, _, strain) => Some(*strain),
            _ => None,
        });
        if let Some(measured) = strain {
            let truth = rec.truth.as_ref().expect("the simulator's truth").strain;
            tripped = Some((s.time(), measured, truth, rec.output.object.clone()));
            break;
        }
    }
    let (at, measured, truth, object) = tripped.expect("the guard trips within 4.5 s");
    assert!(measured > freeze_m, "tripped at {measured} m");
    assert!(
        (measured - truth).abs() < 0.004,
        "the measured strain ({measured} m) is the true one ({truth} m) at {at} s"
    );
    let center = object.expect("held").world_from_object.translation.vector;
    // Frozen: the operator still pushes, nothing moves, the strain does not grow.
    for _ in 0..250 {
        let rec = s.tick(push, true, vec![]);
        let o = rec.output.object.as_ref().expect("held");
        assert!(
            (o.world_from_object.translation.vector - center).norm() < 1e-9,
            "the object stays put while frozen"
        );
        assert!(rec.output.base_commands.iter().all(|c| c.is_zero()));
        assert!(
            rec.output
                .freeze
                .iter()
                .any(|f| matches!(f, Freeze::Strain(..))),
            "still frozen"
        );
        let truth = rec.truth.as_ref().expect("truth").strain;
        assert!(
            truth < measured + 0.002,
            "the strain does not grow: {truth}"
        );
    }
    // The arm comes free and catches up with its target: below the warning level the freeze
    // lifts and the object moves again.
    s.world.lock().hold_back_arm(0, 1.0);
    let mut resumed = false;
    for _ in 0..1500 {
        let rec = s.tick(push, true, vec![]);
        let o = rec.output.object.as_ref().expect("held");
        if rec.output.freeze.is_empty()
            && (o.world_from_object.translation.vector - center).norm() > 0.005
        {
            assert!(o.strain < warn_m, "{}", o.strain);
            resumed = true;
            break;
        }
    }
    assert!(resumed, "motion resumes once the arm has caught up");
}
