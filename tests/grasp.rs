//! The grasp under every cooperative mode, measured on the simulated robots (issue 3): the
//! simulator's ground-truth strain must stay under 5 mm on every streamed state.
//!
//! These tests measure physical behaviour in real time, so they run one at a time in their own
//! test binary: a control loop starved of CPU by ten other consoles would let the simulated
//! bases drive on with stale arm targets, which is what real robots would do too, and not
//! what these tests are about (the loop's overrun count is printed when a check fails).

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;

/// One test at a time in this binary.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Drives for `secs` while the observer checks every state; returns the states seen.
async fn drive(
    op: &mut Operator,
    obs: &mut Client,
    axes: [f64; 6],
    secs: f64,
    mut check: impl FnMut(&Value),
) -> Vec<Value> {
    op.set(axes, true);
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    let mut seen = Vec::new();
    while tokio::time::Instant::now() < deadline {
        let s = obs.state().await;
        check(&s);
        seen.push(s);
    }
    seen
}

/// Stops, selects the mode, waits until the new mode is in force (bases still coasting from
/// the last one are finished by it first), takes the state before motion, and arms (release,
/// then press the deadman with the sticks centred).
async fn enter(op: &mut Operator, obs: &mut Client, group: u64, targets: &[&str]) -> Value {
    op.set([0.0; 6], false);
    op.select(group, targets).await;
    let coasting = |s: &Value| {
        s["safety"]["freeze"]
            .as_array()
            .is_some_and(|f| f.iter().any(|x| x["code"] == "coasting"))
    };
    let before = obs
        .state_where(5.0, "the bases at rest", |s| {
            s["mode"]["group"] == group && !coasting(s)
        })
        .await;
    op.arm_and_drive([0.0; 6]).await;
    before
}

fn strain_ok(s: &Value) {
    if let Some(o) = s.get("object").filter(|o| o["held"] == true) {
        assert_eq!(o["strain_source"], "simulator");
        let strain = o["grasp_strain"].as_f64().expect("strain");
        assert!(
            strain < 0.005,
            "grasp strain {strain} m at tick {} (group {}, loop {})",
            s["tick"],
            s["mode"]["group"],
            s["loop"]
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_mode_group_of_the_paper_system_keeps_the_grasp_rigid() {
    let _serial = SERIAL.lock().await;
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    assert_eq!(obs.hello["role"], "observer");
    assert_eq!(obs.hello["modes"]["total"], 11);

    // Group 4: roll, then yaw, then translate; the object turns about its centre and moves.
    let s = op.select(4, &["husky.arm", "dingo.arm"]).await;
    op.arm_and_drive([0.0; 6]).await;
    let held = obs
        .state_where(2.0, "object held", |s| s["object"]["held"] == true)
        .await;
    let c0 = p3(&held["object"]["center"]);
    let d0 = held["object"]["diameter"].as_f64().expect("diameter");
    assert!(
        (d0 - 0.4).abs() < 0.01,
        "the paper system's EEs are 0.4 m apart: {d0}"
    );
    let _ = s;
    let states = drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.0, 0.8, 0.0, 0.0],
        1.5,
        strain_ok,
    )
    .await;
    let last = states.last().expect("states");
    assert!(
        dist(p3(&last["object"]["center"]), c0) < 0.005,
        "roll keeps the centre"
    );
    let (e0, e1) = (ee_p(last, 0), ee_p(last, 1));
    assert!(
        (dist(e0, e1) - d0).abs() < 0.005,
        "EEs stay a diameter apart while rolling"
    );
    assert!(
        (e0[2] - e1[2]).abs() > 0.05,
        "the roll tilted the diameter: {e0:?} {e1:?}"
    );
    drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.0, 0.0, 0.0, -0.8],
        1.0,
        strain_ok,
    )
    .await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.6, 0.0, 0.4, 0.0, 0.0, 0.0],
        1.5,
        strain_ok,
    )
    .await;
    let moved = p3(&states.last().expect("states")["object"]["center"]);
    assert!(
        dist(moved, c0) > 0.05,
        "translation moved the object: {c0:?} -> {moved:?}"
    );

    // Group 2: the Husky drives towards the object; the object stays where it is.
    let before = enter(&mut op, &mut obs, 2, &["husky.base"]).await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        1.5,
        strain_ok,
    )
    .await;
    let after = states.last().expect("states");
    assert!(
        dist(base_p(after, 0), base_p(&before, 0)) > 0.08,
        "the husky moved"
    );
    assert!(
        dist(
            p3(&after["object"]["center"]),
            p3(&before["object"]["center"])
        ) < 0.005,
        "object fixed in the world"
    );
    assert!(
        dist(base_p(after, 1), base_p(&before, 1)) < 0.002,
        "the dingo stood still"
    );

    // Group 3: the Dingo backs away and carries the object; the Husky's arm follows it.
    let before = enter(&mut op, &mut obs, 3, &["dingo.base"]).await;
    let states = drive(
        &mut op,
        &mut obs,
        [-0.4, 0.2, 0.0, 0.0, 0.0, 0.0],
        1.5,
        strain_ok,
    )
    .await;
    let after = states.last().expect("states");
    let base_move = dist(base_p(after, 1), base_p(&before, 1));
    let obj_move = dist(
        p3(&after["object"]["center"]),
        p3(&before["object"]["center"]),
    );
    assert!(base_move > 0.05, "the dingo moved {base_move}");
    assert!(
        (obj_move - base_move).abs() < 0.01,
        "the object moved with it: {obj_move} vs {base_move}"
    );

    // Group 5: both bases together with the object; the follower keeps formation.
    let before = enter(&mut op, &mut obs, 5, &["husky.base", "dingo.base"]).await;
    let gap0 = dist(base_p(&before, 0), base_p(&before, 1));
    let states = drive(
        &mut op,
        &mut obs,
        [0.5, 0.0, 0.0, 0.0, 0.0, 0.3],
        2.0,
        |s| {
            strain_ok(s);
            let gap = dist(base_p(s, 0), base_p(s, 1));
            assert!(
                (gap - gap0).abs() < 0.03,
                "formation kept: gap {gap} vs {gap0}"
            );
        },
    )
    .await;
    let after = states.last().expect("states");
    assert!(
        dist(base_p(after, 1), base_p(&before, 1)) > 0.08,
        "the follower moved"
    );
    assert!(
        !after["robots"][1]["base"]["formation_target"].is_null(),
        "the follower's formation target is streamed"
    );

    // Group 6: both bases move, the object stays fixed in the world.
    let before = enter(&mut op, &mut obs, 6, &["husky.base", "dingo.base"]).await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.4],
        1.5,
        strain_ok,
    )
    .await;
    let after = states.last().expect("states");
    assert!(
        dist(base_p(after, 1), base_p(&before, 1)) > 0.02,
        "the follower swung round the turning leader"
    );
    assert_ne!(
        after["robots"][0]["base"]["pose"]["q"], before["robots"][0]["base"]["pose"]["q"],
        "the leader turned"
    );
    assert!(
        dist(
            p3(&after["object"]["center"]),
            p3(&before["object"]["center"])
        ) < 0.005,
        "object fixed in the world"
    );

    // Group 1: a grasping arm moved alone releases the object; a base drives alone.
    let before = enter(&mut op, &mut obs, 1, &["husky.arm"]).await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.8, 0.0, 0.0, 0.0],
        1.0,
        |_| {},
    )
    .await;
    let after = states.last().expect("states");
    assert!(
        ee_p(after, 0)[2] - ee_p(&before, 0)[2] > 0.03,
        "the husky arm rose"
    );
    assert_eq!(
        after["object"]["held"], false,
        "a group-1 motion of a grasping arm releases the object"
    );
    op.set([0.0; 6], false);
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.0; 6]).await;
    let before = obs.state().await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.8],
        1.0,
        |_| {},
    )
    .await;
    let q0 = before["robots"][1]["base"]["pose"]["q"].clone();
    assert_ne!(
        states.last().expect("states")["robots"][1]["base"]["pose"]["q"],
        q0,
        "the dingo turned"
    );
    op.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn large_system_direct_selection_and_cooperative_motion() {
    let _serial = SERIAL.lock().await;
    let server = Server::start("config/large.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    // Three of six arms, then four bases led by the legged one.
    let s = op.select(4, &["m1.arm", "f1.arm", "m4.arm"]).await;
    assert_eq!(s["mode"]["targets"], json!(["m1.arm", "f1.arm", "m4.arm"]));
    op.arm_and_drive([0.0; 6]).await;
    let s = obs
        .state_where(3.0, "held by three", |s| s["object"]["held"] == true)
        .await;
    assert_eq!(s["object"]["grasp"], json!(["m1.arm", "f1.arm", "m4.arm"]));
    drive(
        &mut op,
        &mut obs,
        [0.0, 0.0, 0.5, 0.0, 0.0, 0.5],
        1.5,
        strain_ok,
    )
    .await;
    op.set([0.0; 6], false);
    let s = op
        .select(5, &["m2.base", "m1.base", "m3.base", "m4.base"])
        .await;
    assert_eq!(s["mode"]["leader"], "m2.base");
    op.arm_and_drive([0.0; 6]).await;
    drive(
        &mut op,
        &mut obs,
        [0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
        1.5,
        strain_ok,
    )
    .await;
    op.close().await;
}

/// Issue 8's drive on the paper's legged system, in real time: group 5 with the left stick up
/// (0.9) and the right stick at 0.3 for 4 s, then group 6 with the left stick up-left for 3 s.
/// It used to crush the object by 75 mm and leave aliengo.arm 7.7 cm outside its reach.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_legged_drive_of_issue_8_keeps_the_grasp_and_the_reach() {
    let _serial = SERIAL.lock().await;
    let server = Server::start("config/legged-sim.toml");
    let mut op = Operator::connect(&server).await;
    let mut obs = connect(&server.ws_url("role=observer")).await;
    let check = |s: &Value| {
        if let Some(o) = s.get("object").filter(|o| o["held"] == true) {
            let strain = o["strain_simulated"].as_f64().expect("simulated strain");
            assert!(
                strain < 0.004,
                "grasp strain {strain} m at tick {} (group {}, loop {})",
                s["tick"],
                s["mode"]["group"],
                s["loop"]
            );
        }
        for r in s["robots"].as_array().expect("robots") {
            if let Some(m) = r["arm"]["reach_margin"].as_f64() {
                assert!(m >= -1e-6, "{} target outside its reach by {m} m", r["id"]);
            }
        }
    };
    enter(&mut op, &mut obs, 5, &["a1.base", "aliengo.base"]).await;
    obs.state_where(5.0, "the object held", |s| s["object"]["held"] == true)
        .await;
    let states = drive(
        &mut op,
        &mut obs,
        [0.9, 0.0, 0.0, 0.0, 0.0, 0.3],
        4.0,
        check,
    )
    .await;
    let moved = states.last().expect("states");
    assert!(
        dist(base_p(moved, 0), base_p(&states[0], 0)) > 0.3,
        "the formation drove"
    );
    // Press 6 with the stick still up-left: it counts as zero until centred, then drives.
    op.select(6, &["a1.base", "aliengo.base"]).await;
    drive(
        &mut op,
        &mut obs,
        [0.9, 0.9, 0.0, 0.0, 0.0, 0.0],
        0.5,
        check,
    )
    .await;
    op.set([0.0; 6], true);
    drive(&mut op, &mut obs, [0.0; 6], 0.5, check).await;
    drive(
        &mut op,
        &mut obs,
        [0.9, 0.9, 0.0, 0.0, 0.0, 0.0],
        3.0,
        check,
    )
    .await;
    op.set([0.0; 6], false);
    drive(&mut op, &mut obs, [0.0; 6], 1.5, check).await;
    op.close().await;
}
