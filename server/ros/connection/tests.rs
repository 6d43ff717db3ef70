//! Unit tests of the connection's pure parts: command staleness, the announced ops, the link's
//! details and the stale limit.

use super::command::{Cmd, Outlet, due};
use super::spec::STALE_MIN_S;
use super::spec::TopicId;
use super::state::TopicStatus;
use super::{Need, Phase, Spec, State};
use crate::config::RobotPlan;
use crate::control::Stamped;
use crate::geometry::Iso;
use crate::ros::{RobotParts, RosbridgeConfig};

fn spec() -> Spec {
    let config: RosbridgeConfig = toml::from_str(
        r#"
url = "ws://10.0.0.5:9090"
ros_version = 2
cmd_vel_topic = "/cmd_vel"
ee_target_topic = "/ee_target"
ee_pose_topic = "/ee_pose"
odom_topic = "/odom"
throttle_ms = 20
feedback_timeout_s = 0.5
"#,
    )
    .expect("valid section");
    let parts = RobotParts {
        base: true,
        arm: true,
    };
    Spec::new(&RobotPlan::new("husky", parts, &config).expect("valid"))
}

fn cmd(value: f64, stamp: f64) -> Option<Cmd<f64>> {
    Some(Cmd {
        value,
        stamp,
        closing: false,
    })
}

#[test]
fn fresh_commands_only_and_one_stop_when_stale() {
    let mut o = Outlet::default();
    let stop = Some(0.0);
    // Nothing set yet, or set before this session: nothing is sent.
    assert_eq!(due(None, 10.0, 10.5, 0.25, stop, &mut o), None);
    assert_eq!(due(cmd(1.0, 9.9), 10.0, 10.05, 0.25, stop, &mut o), None);
    // Fresh: sent as it is, every tick.
    assert_eq!(
        due(cmd(1.0, 10.1), 10.0, 10.2, 0.25, stop, &mut o),
        Some(1.0)
    );
    assert_eq!(
        due(cmd(1.0, 10.1), 10.0, 10.3, 0.25, stop, &mut o),
        Some(1.0)
    );
    // Stale: one stop, then silence.
    assert_eq!(
        due(cmd(1.0, 10.1), 10.0, 10.5, 0.25, stop, &mut o),
        Some(0.0)
    );
    assert_eq!(due(cmd(1.0, 10.1), 10.0, 10.6, 0.25, stop, &mut o), None);
    // An arm has no stop: silence.
    let mut a = Outlet::default();
    assert_eq!(due(cmd(1.0, 10.1), 10.0, 10.6, 0.25, None, &mut a), None);
    // Fresh again: sent again.
    assert_eq!(
        due(cmd(2.0, 10.7), 10.0, 10.7, 0.25, stop, &mut o),
        Some(2.0)
    );
    // Closing: one stop, even from before the session, then nothing ever.
    let closing = Some(Cmd {
        value: 3.0,
        stamp: 1.0,
        closing: true,
    });
    let mut c = Outlet::default();
    assert_eq!(due(closing, 10.0, 10.8, 0.25, stop, &mut c), Some(0.0));
    assert_eq!(due(closing, 10.0, 10.9, 0.25, stop, &mut c), None);
    assert_eq!(due(cmd(4.0, 11.0), 10.0, 11.0, 0.25, stop, &mut c), None);
}

#[test]
fn announce_advertises_then_subscribes() {
    let s = spec();
    let ops = s.announce_ops();
    let summary: Vec<(String, String, String)> = ops
        .iter()
        .map(|o| {
            (
                o["op"].as_str().unwrap_or_default().to_string(),
                o["topic"].as_str().unwrap_or_default().to_string(),
                o["type"].as_str().unwrap_or_default().to_string(),
            )
        })
        .collect();
    let expect = [
        ("advertise", "/cmd_vel", "geometry_msgs/msg/Twist"),
        ("advertise", "/ee_target", "geometry_msgs/msg/PoseStamped"),
        ("subscribe", "/ee_pose", "geometry_msgs/msg/PoseStamped"),
        ("subscribe", "/odom", "nav_msgs/msg/Odometry"),
        ("call_service", "", ""),
        ("call_service", "", ""),
        ("call_service", "", ""),
        ("call_service", "", ""),
    ];
    assert_eq!(summary.len(), expect.len());
    for (got, want) in summary.iter().zip(expect) {
        assert_eq!((got.0.as_str(), got.1.as_str(), got.2.as_str()), want);
    }
    assert!(
        ops.iter()
            .all(|o| o["id"].as_str().is_some_and(|i| i.contains("husky")))
    );
    let asked: Vec<&str> = ops[4..]
        .iter()
        .map(|o| o["args"]["topic"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(asked, ["/cmd_vel", "/ee_target", "/ee_pose", "/odom"]);
    assert!(
        ops[4..]
            .iter()
            .all(|o| o["service"] == "/rosapi/topic_type")
    );
    let id = ops[4]["id"].as_str().unwrap_or_default();
    assert_eq!(s.queried(id), Some("/cmd_vel"));
    assert_eq!(ops[2]["throttle_rate"], 20);
    assert_eq!(ops[2]["queue_length"], 1);
    let target = s.target_op(&Iso::identity()).expect("arm");
    assert_eq!(target["msg"]["header"]["frame_id"], "husky_arm_mount");
    assert!(target["msg"]["header"]["stamp"]["nanosec"].is_u64());
}

#[test]
fn link_details() {
    let s = spec();
    let mut st = State::default();
    let ee = Need::Arm;
    assert_eq!(
        st.link(&s, ee, 0.0).detail.to_string(),
        "connecting to ws://10.0.0.5:9090"
    );
    st.phase = Phase::Retrying {
        at: 3.0,
        error: "connection refused".into(),
    };
    let l = st.link(&s, ee, 1.0);
    assert!(!l.up);
    assert_eq!(
        l.detail.to_string(),
        "reconnecting in 2.0 s: connection refused"
    );
    st.phase = Phase::Connected { since: 10.0 };
    // Connected, no feedback yet: down, waiting; the connection alone is up.
    let l = st.link(&s, ee, 10.2);
    assert!(
        !l.up
            && l.detail
                .to_string()
                .contains("waiting for EE pose on /ee_pose"),
        "{l:?}"
    );
    assert!(st.link(&s, Need::Connection, 10.2).up);
    let l = st.link(&s, ee, 10.8);
    assert_eq!(l.detail.to_string(), "no EE pose on /ee_pose for 0.8 s");
    // Feedback from before the session does not count.
    st.ee.accept(
        Stamped {
            pose: Iso::identity(),
            stamp: 9.0,
        },
        9.0,
    );
    assert!(!st.link(&s, ee, 10.1).up);
    st.ee.accept(
        Stamped {
            pose: Iso::identity(),
            stamp: 10.9,
        },
        10.9,
    );
    let l = st.link(&s, ee, 11.0);
    assert_eq!(
        (l.up, l.detail.to_string().as_str()),
        (true, "connected to ws://10.0.0.5:9090")
    );
    assert_eq!(l.kind, "rosbridge");
    let l = st.link(&s, ee, 11.7);
    assert_eq!(
        (l.up, l.detail.to_string().as_str()),
        (false, "no EE pose on /ee_pose for 0.8 s")
    );
    assert!(st.ee.reject("zero quaternion".into(), 11.2));
    assert!(
        !st.ee.reject("zero quaternion".into(), 11.3),
        "same reason logs once"
    );
    let l = st.link(&s, ee, 11.7);
    assert!(
        l.detail
            .to_string()
            .ends_with("(last message rejected: zero quaternion)"),
        "{l:?}"
    );
    st.bridge_status = Some((11.5, "error: unknown topic".into()));
    let l = st.link(&s, ee, 11.7);
    assert!(
        l.detail
            .to_string()
            .ends_with("(bridge: error: unknown topic)"),
        "{l:?}"
    );
    // A base with odometry depends on it.
    assert!(!st.link(&s, Need::Base, 11.0).up);
    st.phase = Phase::Closed;
    assert_eq!(
        st.link(&s, Need::Connection, 12.0).detail.to_string(),
        "closed"
    );
}

#[test]
fn topic_states_decide_the_links() {
    let s = spec();
    let mut st = State {
        phase: Phase::Connected { since: 10.0 },
        ..State::default()
    };
    let fresh = |st: &mut State, t: f64| {
        let pose = Stamped {
            pose: Iso::identity(),
            stamp: t,
        };
        st.ee.accept(pose, t);
    };
    fresh(&mut st, 10.1);
    // An advertised topic still being checked keeps its part down; a feed's check does not.
    st.topics[TopicId::EeTarget.index()].status = TopicStatus::Checking { deadline: 12.0 };
    st.topics[TopicId::Feed(super::Feed::EePose).index()].status =
        TopicStatus::Checking { deadline: 12.0 };
    let l = st.link(&s, Need::Arm, 10.2);
    assert_eq!(
        (l.up, l.detail.to_string().as_str()),
        (
            false,
            "connected to ws://10.0.0.5:9090, asking rosapi the type of /ee_target"
        )
    );
    st.topics[TopicId::EeTarget.index()].status = TopicStatus::Verified;
    assert!(st.link(&s, Need::Arm, 10.2).up);
    // A failed command topic: that part is down with the reason, the others are not.
    st.topics[TopicId::CmdVel.index()].status = TopicStatus::Failed {
        reason: "/cmd_vel: topic type mismatch: expected geometry_msgs/msg/Twist, the bridge has geometry_msgs/msg/TwistStamped".into(),
        retry_at: 12.0,
    };
    let l = st.link(&s, Need::Base, 10.5);
    assert!(!l.up);
    assert_eq!(
        l.detail.to_string(),
        "/cmd_vel: topic type mismatch: expected geometry_msgs/msg/Twist, the bridge has \
         geometry_msgs/msg/TwistStamped (advertising again in 1.5 s)"
    );
    assert!(st.link(&s, Need::Arm, 10.5).up && st.link(&s, Need::Connection, 10.5).up);
    // Types taken on trust: up, and the link says so.
    st.types_unverified = Some("topic types not verified: rosapi answered oops".into());
    let l = st.link(&s, Need::Arm, 10.5);
    assert_eq!(
        (l.up, l.detail.to_string().as_str()),
        (
            true,
            "connected to ws://10.0.0.5:9090 (topic types not verified: rosapi answered oops)"
        )
    );
    // A silent feed being subscribed again, which rosapi knows no publisher of.
    let feed = TopicId::Feed(super::Feed::EePose).index();
    st.topics[feed].status = TopicStatus::NoPublisher;
    st.topics[feed].resubscribe_at = Some(11.5);
    let l = st.link(&s, Need::Arm, 11.0);
    assert_eq!(
        l.detail.to_string(),
        "no EE pose on /ee_pose for 0.9 s (rosapi knows no publisher of it) (subscribing again in 0.5 s)"
    );
}

#[test]
fn stale_limit_follows_publish_rate() {
    let config: RosbridgeConfig =
        toml::from_str("url = \"ws://h:1\"\nros_version = 1\ncmd_vel_topic = \"/c\"")
            .expect("valid");
    let parts = RobotParts {
        base: true,
        arm: false,
    };
    let mut plan = RobotPlan::new("u", parts, &config).expect("valid");
    assert_eq!(Spec::new(&plan).stale_s, STALE_MIN_S);
    plan.publish_rate_hz = 2.0;
    assert!((Spec::new(&plan).stale_s - 1.5).abs() < 1e-12);
}
