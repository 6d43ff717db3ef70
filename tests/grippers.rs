//! Grippers through the real binary (issue 13, item 5): a close and an open reach the
//! simulator (the state shows them, the simulated object is held only while closed) and a
//! rosbridge peer (the messages arrive on the configured topic with the configured type and
//! values; a mistyped gripper topic is reported), and the mode rule is enforced on the wire.

mod common;

use common::rosbridge::{Flavour, Peer, ideal_arm};
use common::*;
use serde_json::{Value, json};
use tokio::runtime::Runtime;

fn gripper(s: &Value, unit: usize) -> &Value {
    &s["robots"][unit]["arm"]["gripper"]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn close_and_open_reach_the_simulator_and_the_mode_rule_holds() {
    let server = Server::start("config/two-fixed-arms.toml");
    let mut op = Operator::connect(&server).await;
    for unit in op.client.hello["system"]["units"]
        .as_array()
        .expect("units")
    {
        assert_eq!(unit["arm"]["gripper"], true, "hello says it has a gripper");
    }
    // The first tick's state: the one served before it (tick 0) has read no feedback yet, so
    // it honestly says "unknown".
    let s = op
        .client
        .state_where(3.0, "the first tick", |s| s["tick"].as_u64() >= Some(1))
        .await;
    assert_eq!(gripper(&s, 0)["state"], "open");
    assert_eq!(gripper(&s, 0)["commanded"], Value::Null);

    // Both open: group 4 is refused, the error names the open gripper.
    op.client
        .send(json!({"type": "select", "group": 4, "targets": ["left.arm", "right.arm"]}))
        .await;
    let e = op.client.error("gripper_open").await;
    let message = e["message"].as_str().expect("message");
    assert!(
        message.contains("left.arm") && message.contains("open"),
        "{e}"
    );

    for arm in ["left.arm", "right.arm"] {
        op.client
            .send(json!({"type": "gripper", "arm": arm, "close": true}))
            .await;
    }
    let closing = op
        .client
        .state_where(3.0, "closing", |s| gripper(s, 0)["state"] == "closing")
        .await;
    assert_eq!(gripper(&closing, 0)["commanded"], "close");
    assert_eq!(gripper(&closing, 0)["holds"], false);
    op.client
        .state_where(3.0, "both closed", |s| {
            (0..2).all(|u| gripper(s, u)["state"] == "closed" && gripper(s, u)["holds"] == true)
        })
        .await;
    let held = op.select(4, &["left.arm", "right.arm"]).await;
    let held = if held["object"]["held"] == true {
        held
    } else {
        op.client
            .state_where(3.0, "held", |s| s["object"]["held"] == true)
            .await
    };
    assert_eq!(held["object"]["held_simulated"], true, "{}", held["object"]);

    // Opening a holding gripper in group 4 is refused and changes nothing.
    op.client
        .send(json!({"type": "gripper", "arm": "right.arm", "close": false}))
        .await;
    let e = op.client.error("gripper_holds_object").await;
    assert!(
        e["message"]
            .as_str()
            .is_some_and(|m| m.contains("right.arm")),
        "{e}"
    );
    let s = op.client.state().await;
    assert_eq!(gripper(&s, 1)["commanded"], "close");

    // In group 1 it opens, the object is released and the simulator holds nothing.
    op.select(1, &["right.arm"]).await;
    op.client
        .send(json!({"type": "gripper", "arm": "right.arm", "close": false}))
        .await;
    let open = op
        .client
        .state_where(3.0, "right open", |s| gripper(s, 1)["state"] == "open")
        .await;
    assert_ne!(open["object"]["held"], true, "{}", open["object"]);
    assert_ne!(open["object"]["held_simulated"], true);

    // Observers cannot move grippers; an unknown arm is named.
    let mut obs = connect(&server.ws_url("role=observer")).await;
    obs.send(json!({"type": "gripper", "arm": "left.arm", "close": false}))
        .await;
    obs.error("read_only").await;
    op.client
        .send(json!({"type": "gripper", "arm": "nobody.arm", "close": true}))
        .await;
    let e = op.client.error("no_gripper").await;
    assert!(
        e["message"]
            .as_str()
            .is_some_and(|m| m.contains("nobody.arm")),
        "{e}"
    );
    op.close().await;
}

fn ros_gripper_arm(id: &str, y: f64, peer: &Peer, gripper: &str) -> String {
    common::rosbridge::arm_unit(id, y, peer, &format!("[unit.arm.gripper]\n{gripper}"))
}

fn published(peer: &Peer, topic: &str) -> Vec<Value> {
    peer.log()
        .iter()
        .filter(|r| r.delivered && r.op["op"] == "publish" && r.op["topic"] == topic)
        .map(|r| r.op["msg"].clone())
        .collect()
}

fn advertised_type(peer: &Peer, topic: &str) -> Option<Value> {
    peer.log()
        .iter()
        .find(|r| r.op["op"] == "advertise" && r.op["topic"] == topic)
        .map(|r| r.op["type"].clone())
}

#[test]
fn rosbridge_grippers_get_their_configured_messages_and_a_mistyped_one_is_reported() {
    let rt = Runtime::new().expect("runtime");
    let peers = [
        Peer::start(&rt, Flavour::Ros2),
        Peer::start(&rt, Flavour::Ros2),
    ];
    ideal_arm(&peers[0], "left", [0.4, -0.2, 0.2]);
    ideal_arm(&peers[1], "right", [0.4, 0.2, 0.2]);
    // left: GripperCommand with a Float64 state topic; right: Bool without one, but the ROS
    // graph has its topic as a Float64 (a mistake in the config or the driver).
    peers[0].set_feedback("/left/gripper_opening", json!({"data": 0.085}).to_string());
    peers[1].set_graph_type("/right/gripper", "std_msgs/msg/Float64");
    let text = format!(
        "{}{}",
        ros_gripper_arm(
            "left",
            0.5,
            &peers[0],
            "topic = \"/left/gripper\"\ntype = \"gripper_command\"\nopen_m = 0.085\n\
             max_effort = 12.5\nstate_topic = \"/left/gripper_opening\"",
        ),
        ros_gripper_arm(
            "right",
            -0.5,
            &peers[1],
            "topic = \"/right/gripper\"\ntype = \"bool\""
        ),
    );
    let dir = std::env::temp_dir().join(format!("coop-teleop-grippers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("ros-grippers.toml");
    std::fs::write(&file, text).expect("config");
    let server = Server::start(file.to_str().expect("path"));
    rt.block_on(async {
        let mut op = Operator::connect(&server).await;
        let s = op
            .client
            .state_where(10.0, "left's gripper link up, open", |s| {
                gripper(s, 0)["link"]["up"] == true && gripper(s, 0)["state"] == "open"
            })
            .await;
        assert_eq!(gripper(&s, 0)["reported"], true);
        assert_eq!(
            advertised_type(&peers[0], "/left/gripper"),
            Some(json!("control_msgs/msg/GripperCommand"))
        );
        assert!(
            published(&peers[0], "/left/gripper").is_empty(),
            "nothing before a command"
        );

        // The mistyped right gripper: its link is down with the reason, and a command is
        // refused with that.
        let down = op
            .client
            .state_where(10.0, "right's gripper link down", |s| {
                gripper(s, 1)["link"]["up"] == false
                    && gripper(s, 1)["link"]["detail"]
                        .as_str()
                        .is_some_and(|d| d.contains("type mismatch"))
            })
            .await;
        let detail = gripper(&down, 1)["link"]["detail"]
            .as_str()
            .unwrap_or_default();
        assert!(
            detail.contains("std_msgs/msg/Bool") && detail.contains("std_msgs/msg/Float64"),
            "{detail}"
        );
        op.client
            .send(json!({"type": "gripper", "arm": "right.arm", "close": true}))
            .await;
        op.client.error("gripper_link_down").await;

        op.client
            .send(json!({"type": "gripper", "arm": "left.arm", "close": true}))
            .await;
        let closing = op
            .client
            .state_where(5.0, "left closing", |s| gripper(s, 0)["state"] == "closing")
            .await;
        assert_eq!(gripper(&closing, 0)["commanded"], "close");
        let sent = published(&peers[0], "/left/gripper");
        assert_eq!(
            sent.first(),
            Some(&json!({"position": 0.0, "max_effort": 12.5})),
            "{sent:?}"
        );
        // The driver reports it closed on the object (short of fully closed).
        peers[0].set_feedback("/left/gripper_opening", json!({"data": 0.004}).to_string());
        op.client
            .state_where(5.0, "left closed", |s| {
                gripper(s, 0)["state"] == "closed" && gripper(s, 0)["holds"] == true
            })
            .await;
        // Republished at the publish rate while it stays the same.
        let before = published(&peers[0], "/left/gripper").len();
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        assert!(published(&peers[0], "/left/gripper").len() > before + 3);

        op.client
            .send(json!({"type": "gripper", "arm": "left.arm", "close": false}))
            .await;
        op.client
            .state_where(5.0, "left opening", |s| gripper(s, 0)["state"] == "opening")
            .await;
        assert_eq!(
            published(&peers[0], "/left/gripper").last(),
            Some(&json!({"position": 0.085, "max_effort": 12.5}))
        );
        op.close().await;
    });
    let _ = std::fs::remove_dir_all(&dir);
}
