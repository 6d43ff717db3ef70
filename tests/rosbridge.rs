//! The rosbridge robot adapter against a test peer that speaks rosbridge v2 as the real server
//! does: a WebSocket server on 127.0.0.1 that takes advertise/subscribe/publish ops, publishes
//! feedback on subscribed topics, sends no status frames (like the ROS 1 bridge), silently drops
//! what a bridge of its ROS version would drop (unknown type names, publish before advertise),
//! and records everything it received. It can be killed and restarted on the same port.
//!
//! Tests wait for conditions with generous limits and never assert exact durations.

mod common;

use common::rosbridge::{
    Flavour, Peer, Rec, TICK, ideal_arm, localhost_certificate, odometry_unit, pose_json,
};
use coop_teleop::backend::{Clock, Manipulator, MobileBase, PoseSource};
use coop_teleop::config::RobotPlan;
use coop_teleop::control::safety::{OperatorCommand, OperatorInput};
use coop_teleop::control::{ArmFeedback, Controller, Event, TickInput};
use coop_teleop::geometry::{BaseVelocity, Iso, rotation_rpy};
use coop_teleop::ros::{RobotParts, RosBase, RosPoses, RosRobot, RosbridgeConfig};
use nalgebra::Translation3;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::runtime::Runtime;

/// How long a condition may take to come true (a ceiling, not a timing claim: generous, so
/// that a loaded CI machine does not fail a test that a quiet one passes in milliseconds).
const LIMIT: Duration = Duration::from_secs(15);

/// Polls `cond` every few ms until it holds or `limit` passes.
fn wait_until(limit: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(TICK);
    }
    cond()
}

/// A control loop: calls `tick` every 10 ms until `cond` holds or `limit` passes.
fn drive(limit: Duration, mut tick: impl FnMut(), mut cond: impl FnMut() -> bool) -> bool {
    wait_until(limit, || {
        tick();
        cond()
    })
}

fn section(text: &str) -> RosbridgeConfig {
    toml::from_str(text).expect("valid rosbridge section")
}

/// Checks a section as the config loader does and starts its robot.
fn connect(
    rt: &Runtime,
    clock: Clock,
    unit: &str,
    parts: RobotParts,
    config: &RosbridgeConfig,
) -> RosRobot {
    let plan = RobotPlan::new(unit, parts, config).expect("valid");
    RosRobot::connect(rt.handle(), clock, &plan)
}

const BOTH: RobotParts = RobotParts {
    base: true,
    arm: true,
};

fn target() -> Iso {
    Iso::from_parts(
        Translation3::new(0.45, -0.05, 0.3),
        rotation_rpy(0.0, 0.3, 0.2),
    )
}

fn first_index(log: &[Rec], session: usize, op: &str, topic: &str) -> Option<usize> {
    log.iter()
        .position(|r| r.session == session && r.op["op"] == op && r.op["topic"] == topic)
}

fn check_commands(flavour: Flavour) {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, flavour);
    let mount = match flavour {
        Flavour::Ros1 => String::new(),
        Flavour::Ros2 => "mount_frame = \"jaco_link_base\"".into(),
    };
    let config = section(&format!(
        r#"
url = "{}"
ros_version = {}
cmd_vel_topic = "/husky/cmd_vel"
ee_target_topic = "/husky/ee_target"
ee_pose_topic = "/husky/ee_pose"
throttle_ms = 10
publish_rate_hz = 50
{mount}
"#,
        peer.url(),
        flavour.version()
    ));
    let clock = Clock::start();
    let mut robot = connect(&rt, clock, "husky", BOTH, &config);
    let mut base = robot.take_base().expect("base");
    let mut arm = robot.take_arm().expect("arm");
    assert!(robot.take_base().is_none() && robot.take_arm().is_none());
    let v = BaseVelocity {
        forward: 0.3,
        lateral: 0.1,
        yaw_rate: -0.2,
    };
    let got = drive(
        LIMIT,
        || {
            base.set_velocity(clock.now(), v);
            arm.set_target(clock.now(), &target());
        },
        || {
            peer.published(1, "/husky/cmd_vel").len() >= 5
                && peer.published(1, "/husky/ee_target").len() >= 5
        },
    );
    assert!(got, "commands arrive: {:?}", peer.log());
    let log = peer.log();
    assert!(
        log.iter()
            .all(|r| r.op["id"].as_str().is_some_and(|i| !i.is_empty())),
        "every op has an id"
    );

    let (twist, pose, feedback) = match flavour {
        Flavour::Ros1 => (
            "geometry_msgs/Twist",
            "geometry_msgs/PoseStamped",
            "geometry_msgs/PoseStamped",
        ),
        Flavour::Ros2 => (
            "geometry_msgs/msg/Twist",
            "geometry_msgs/msg/PoseStamped",
            "geometry_msgs/msg/PoseStamped",
        ),
    };
    for (topic, ty) in [("/husky/cmd_vel", twist), ("/husky/ee_target", pose)] {
        let adv = first_index(&log, 1, "advertise", topic).expect("advertised");
        let publ = first_index(&log, 1, "publish", topic).expect("published");
        assert!(adv < publ, "advertise before publish on {topic}");
        assert_eq!(log[adv].op["type"], ty);
    }
    let sub = first_index(&log, 1, "subscribe", "/husky/ee_pose").expect("subscribed");
    assert_eq!(log[sub].op["type"], feedback);
    assert_eq!(log[sub].op["throttle_rate"], 10);
    assert_eq!(log[sub].op["queue_length"], 1);
    assert!(
        log.iter()
            .filter(|r| r.op["op"] == "publish")
            .all(|r| r.delivered),
        "a {flavour:?} bridge acts on every publish"
    );

    let t = &peer.published(1, "/husky/cmd_vel")[0].op["msg"];
    assert_eq!(
        *t,
        json!({"linear": {"x": 0.3, "y": 0.1, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.2}})
    );
    let msg = &peer.published(1, "/husky/ee_target")[0].op["msg"];
    let header = &msg["header"];
    let stamp = header["stamp"].as_object().expect("stamp object");
    let (secs_key, nsecs_key, frame) = match flavour {
        Flavour::Ros1 => ("secs", "nsecs", "husky_arm_mount"),
        Flavour::Ros2 => ("sec", "nanosec", "jaco_link_base"),
    };
    let mut keys: Vec<&str> = stamp.keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut want = vec![secs_key, nsecs_key];
    want.sort_unstable();
    assert_eq!(keys, want, "stamp fields of {flavour:?}");
    let wall = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock")
        .as_secs();
    let secs = stamp[secs_key].as_u64().expect("integer seconds");
    assert!(
        secs.abs_diff(wall) < 60,
        "stamp {secs} is wall-clock time ({wall})"
    );
    assert!(stamp[nsecs_key].as_u64().expect("integer nanoseconds") < 1_000_000_000);
    assert_eq!(header["frame_id"], frame);
    assert_eq!(header.get("seq").is_some(), flavour == Flavour::Ros1);
    let p = &msg["pose"]["position"];
    let want = target();
    for (k, w) in ["x", "y", "z"].iter().zip(want.translation.vector.iter()) {
        assert!((p[*k].as_f64().expect("number") - w).abs() < 1e-12);
    }
    let o = &msg["pose"]["orientation"];
    let q = want.rotation.coords;
    let dot: f64 = ["x", "y", "z", "w"]
        .iter()
        .zip(q.iter())
        .map(|(k, c)| o[*k].as_f64().expect("number") * c)
        .sum();
    assert!(
        (dot.abs() - 1.0).abs() < 1e-12,
        "orientation {o} is the target's"
    );
}

#[test]
fn ros1_commands_types_stamps_and_frames() {
    check_commands(Flavour::Ros1);
}

#[test]
fn ros2_commands_types_stamps_and_frames() {
    check_commands(Flavour::Ros2);
}

/// A base-only unit "dingo" on a fresh peer; fields drop in order: halves, robot, peer, runtime.
struct BaseRig {
    base: RosBase,
    robot: RosRobot,
    peer: Peer,
    clock: Clock,
    rt: Runtime,
}

fn base_rig(flavour: Flavour, extra: &str) -> BaseRig {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, flavour);
    base_rig_on(rt, peer, flavour, extra)
}

fn base_rig_on(rt: Runtime, peer: Peer, flavour: Flavour, extra: &str) -> BaseRig {
    let config = section(&format!(
        "url = \"{}\"\nros_version = {}\ncmd_vel_topic = \"/cmd_vel\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.4\n{extra}",
        peer.url(),
        flavour.version()
    ));
    let clock = Clock::start();
    let mut robot = connect(&rt, clock, "dingo", BASE, &config);
    let base = robot.take_base().expect("base");
    BaseRig {
        base,
        robot,
        peer,
        clock,
        rt,
    }
}

const BASE: RobotParts = RobotParts {
    base: true,
    arm: false,
};

fn forward_of(r: &Rec) -> f64 {
    r.op["msg"]["linear"]["x"].as_f64().expect("twist")
}

#[test]
fn publishes_the_latest_command_at_the_publish_rate() {
    let BaseRig {
        mut base,
        robot,
        peer,
        clock,
        rt: _rt,
    } = base_rig(Flavour::Ros1, "publish_rate_hz = 40");
    assert!(wait_until(LIMIT, || robot.link(clock.now()).up), "connects");
    // The loop calls at about 200 Hz with an increasing speed for a second and a half.
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed() < Duration::from_millis(1500) {
        k += 1;
        let forward = f64::from(k) * 1e-3;
        base.set_velocity(
            clock.now(),
            BaseVelocity {
                forward,
                ..BaseVelocity::ZERO
            },
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let elapsed = start.elapsed().as_secs_f64();
    let twists = peer.published(1, "/cmd_vel");
    let rate = twists.len() as f64 / elapsed;
    assert!(
        (12.0..=60.0).contains(&rate),
        "{} twists in {elapsed:.2} s: {rate:.1} Hz, want about 40",
        twists.len()
    );
    // Only the latest value goes out: never an older one after a newer one.
    let speeds: Vec<f64> = twists.iter().map(forward_of).collect();
    assert!(speeds.windows(2).all(|w| w[0] <= w[1]), "{speeds:?}");
    assert!(speeds.iter().all(|s| *s > 0.0));
    // The loop stops calling: one zero Twist, then silence.
    assert!(
        wait_until(LIMIT, || peer
            .published(1, "/cmd_vel")
            .last()
            .is_some_and(|r| forward_of(r) == 0.0)),
        "a stale command is followed by a stop"
    );
    let n = peer.published(1, "/cmd_vel").len();
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        peer.published(1, "/cmd_vel").len(),
        n,
        "nothing is published without a fresh command"
    );
}

#[test]
fn reconnects_readvertises_resubscribes_and_sends_nothing_stale() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    let clock = Clock::start();
    let config = section(&format!(
        r#"
url = "{}"
ros_version = 1
cmd_vel_topic = "/cmd_vel"
ee_target_topic = "/ee_target"
ee_pose_topic = "/ee_pose"
publish_rate_hz = 50
reconnect_min_s = 0.1
reconnect_max_s = 0.4
"#,
        peer.url()
    ));
    let mut robot = connect(&rt, clock, "husky", BOTH, &config);
    let mut base = robot.take_base().expect("base");
    let mut arm = robot.take_arm().expect("arm");
    let moving = BaseVelocity {
        forward: 0.5,
        ..BaseVelocity::ZERO
    };
    let mut tick = |base: &mut dyn MobileBase, v: BaseVelocity| {
        base.set_velocity(clock.now(), v);
        arm.set_target(clock.now(), &target());
    };
    assert!(drive(
        LIMIT,
        || tick(&mut base, moving),
        || peer.published(1, "/cmd_vel").len() >= 3
    ));

    peer.kill();
    let down = wait_until(LIMIT, || {
        tick(&mut base, moving);
        let l = base.link(clock.now());
        !l.up && l.detail.to_string().starts_with("reconnecting in ")
    });
    assert!(down, "link goes down: {:?}", base.link(clock.now()));
    // While disconnected the loop switches to zero, then pauses altogether.
    drive(
        Duration::from_millis(200),
        || tick(&mut base, BaseVelocity::ZERO),
        || false,
    );

    let peer = peer.restart(&rt);
    assert!(
        wait_until(LIMIT, || robot.link(clock.now()).up),
        "reconnects: {:?}",
        robot.link(clock.now())
    );
    assert_eq!(peer.sessions(), 2);
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        peer.published(2, "/cmd_vel").is_empty() && peer.published(2, "/ee_target").is_empty(),
        "nothing from before the reconnection is sent: {:?}",
        peer.log()
            .iter()
            .filter(|r| r.session == 2)
            .collect::<Vec<_>>()
    );
    // The loop resumes with zero: the first Twist is zero; then it moves again.
    assert!(drive(
        LIMIT,
        || tick(&mut base, BaseVelocity::ZERO),
        || !peer.published(2, "/cmd_vel").is_empty()
    ));
    assert_eq!(
        forward_of(&peer.published(2, "/cmd_vel")[0]),
        0.0,
        "first Twist after reconnect"
    );
    let slow = BaseVelocity {
        forward: 0.2,
        ..BaseVelocity::ZERO
    };
    assert!(drive(
        LIMIT,
        || tick(&mut base, slow),
        || {
            peer.published(2, "/cmd_vel")
                .iter()
                .any(|r| forward_of(r) == 0.2)
        }
    ));
    let log = peer.log();
    for topic in ["/cmd_vel", "/ee_target"] {
        let adv = first_index(&log, 2, "advertise", topic).expect("re-advertised");
        let publ = first_index(&log, 2, "publish", topic).expect("published again");
        assert!(
            adv < publ,
            "advertise before publish on {topic} after reconnect"
        );
    }
    assert!(
        first_index(&log, 2, "subscribe", "/ee_pose").is_some(),
        "re-subscribed"
    );
    assert!(
        log.iter()
            .filter(|r| r.op["op"] == "publish")
            .all(|r| r.delivered)
    );
    let speeds: Vec<f64> = peer
        .published(2, "/cmd_vel")
        .iter()
        .map(forward_of)
        .collect();
    assert!(
        !speeds.contains(&0.5),
        "the stale 0.5 m/s never reappears: {speeds:?}"
    );
}

#[test]
fn refused_connection_is_reported_and_retried() {
    let rt = Runtime::new().expect("runtime");
    // A port with nobody listening.
    let addr = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port");
    let config = section(&format!(
        "url = \"ws://{addr}\"\nros_version = 2\ncmd_vel_topic = \"/cmd_vel\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.2"
    ));
    let clock = Clock::start();
    let mut robot = connect(&rt, clock, "a1", BASE, &config);
    let base = robot.take_base().expect("base");
    let seen = wait_until(LIMIT, || {
        let l = base.link(clock.now());
        !l.up
            && l.detail.to_string().starts_with("reconnecting in ")
            && l.detail.to_string().ends_with("s: connection refused")
    });
    assert!(seen, "{:?}", base.link(clock.now()));
    assert_eq!(base.link(clock.now()).kind, "rosbridge");
}

#[test]
fn dropping_the_base_stops_it_and_close_withdraws_the_topics() {
    let BaseRig {
        mut base,
        robot,
        peer,
        clock,
        rt: _rt,
    } = base_rig(Flavour::Ros2, "publish_rate_hz = 50");
    let v = BaseVelocity {
        forward: 0.4,
        ..BaseVelocity::ZERO
    };
    assert!(drive(
        LIMIT,
        || base.set_velocity(clock.now(), v),
        || peer.published(1, "/cmd_vel").len() >= 3
    ));
    drop(base);
    assert!(
        wait_until(LIMIT, || peer
            .published(1, "/cmd_vel")
            .last()
            .is_some_and(|r| forward_of(r) == 0.0)),
        "a dropped base is sent a zero Twist"
    );
    assert!(robot.close(LIMIT), "closes in time");
    // Sent before `close` returned; the peer records it when it gets to it.
    let withdrawn = wait_until(LIMIT, || {
        first_index(&peer.log(), 1, "unadvertise", "/cmd_vel").is_some()
    });
    assert!(withdrawn, "{:?}", peer.log());
    let last_twist = peer.published(1, "/cmd_vel").pop().expect("twists");
    assert_eq!(forward_of(&last_twist), 0.0);
    assert_eq!(robot.link(clock.now()).detail.to_string(), "closed");
}

#[test]
fn ee_feedback_updates_the_pose_and_the_link_follows_it() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros2);
    let config = section(&format!(
        r#"
url = "{}"
ros_version = 2
ee_target_topic = "/jaco/ee_target"
ee_pose_topic = "/jaco/ee_pose"
feedback_timeout_s = 0.3
"#,
        peer.url()
    ));
    let parts = RobotParts {
        base: false,
        arm: true,
    };
    let topic = "/jaco/ee_pose";
    let frame = "jaco_arm_mount";
    let identity = [0.0, 0.0, 0.0, 1.0];
    peer.set_feedback(
        topic,
        pose_json(Flavour::Ros2, frame, [0.4, 0.1, 0.3], identity),
    );
    let clock = Clock::start();
    let mut robot = connect(&rt, clock, "jaco", parts, &config);
    let arm = robot.take_arm().expect("arm");
    let x_is = |x: f64| {
        arm.ee_pose()
            .is_some_and(|s| (s.pose.translation.vector.x - x).abs() < 1e-12)
    };
    assert!(
        wait_until(LIMIT, || x_is(0.4) && arm.link(clock.now()).up),
        "{:?}",
        arm.link(clock.now())
    );
    let first = arm.ee_pose().expect("pose");
    assert!(
        first.stamp >= 0.0 && first.stamp <= clock.now(),
        "stamped in controller time at receipt"
    );
    assert!(
        wait_until(LIMIT, || arm
            .ee_pose()
            .is_some_and(|s| s.stamp > first.stamp)),
        "keeps arriving"
    );
    peer.set_feedback(
        topic,
        pose_json(Flavour::Ros2, frame, [0.5, 0.1, 0.3], identity),
    );
    assert!(wait_until(LIMIT, || x_is(0.5)), "updates");

    // Invalid feedback is rejected, never used, and the link says why.
    let bad = [
        (pose_json(Flavour::Ros2, frame, [0.6, 0.1, 0.3], [0.0; 4]), "zero quaternion"),
        (pose_json(Flavour::Ros2, "world", [0.6, 0.1, 0.3], identity), "frame_id `world`, expected `jaco_arm_mount`"),
        (
            r#"{"header":{"frame_id":"jaco_arm_mount"},"pose":{"position":{"x":NaN,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}}"#.to_string(),
            "undecodable frame",
        ),
    ];
    for (msg, reason) in bad {
        peer.set_feedback(topic, msg);
        let said = wait_until(LIMIT, || {
            let l = arm.link(clock.now());
            !l.up && l.detail.to_string().contains(reason)
        });
        assert!(said, "{reason}: {:?}", arm.link(clock.now()));
        assert!(x_is(0.5), "the last valid pose stays");
        peer.set_feedback(
            topic,
            pose_json(Flavour::Ros2, frame, [0.5, 0.1, 0.3], identity),
        );
        assert!(wait_until(LIMIT, || arm.link(clock.now()).up), "recovers");
    }

    // The bridge stays connected but goes silent: the link goes down within the timeout.
    peer.set_publishing(false);
    let down = wait_until(LIMIT, || {
        let l = arm.link(clock.now());
        !l.up
            && l.detail
                .to_string()
                .starts_with("no EE pose on /jaco/ee_pose for ")
    });
    assert!(down, "{:?}", arm.link(clock.now()));
    assert!(robot.link(clock.now()).up, "the connection itself is fine");
    peer.set_publishing(true);
    assert!(
        wait_until(LIMIT, || arm.link(clock.now()).up),
        "up again when feedback resumes"
    );
}

const BASE_SYSTEM: &str = r#"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = { p = [0, 0.5, 0] }
reach = { max_radius = 0.9 }

[[unit]]
id = "right"
[unit.arm]
world_from_mount = { p = [0, -0.5, 0] }
reach = { max_radius = 0.9 }

[[unit]]
id = "dingo"
[unit.base]
kind = "holonomic"
"#;

#[test]
fn odometry_and_localisation_pose_topics() {
    let BaseRig {
        base,
        robot,
        peer,
        clock,
        rt: _rt,
    } = base_rig(
        Flavour::Ros1,
        "odom_topic = \"/odom\"\npose_topic = \"/mocap/dingo/pose\"\nfeedback_timeout_s = 0.3",
    );
    let odom = json!({
        "header": {"seq": 1, "stamp": {"secs": 1, "nsecs": 0}, "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": 3.0, "y": 0.0, "z": 0.0},
                          "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                 "covariance": vec![0.0; 36]},
        "twist": {"twist": {"linear": {"x": 0.2, "y": -0.1, "z": 0.0},
                            "angular": {"x": 0.0, "y": 0.0, "z": 0.3}},
                  "covariance": vec![0.0; 36]},
    });
    // A ROS-localised base needs a rosbridge section: the loader refuses the config otherwise.
    let ros_localised = format!("[localisation]\nsource = \"ros\"\n{BASE_SYSTEM}");
    let refused = coop_teleop::config::from_text(&ros_localised, Path::new("t.toml"))
        .expect_err("dingo has no rosbridge section")
        .to_string();
    assert!(
        refused.contains("unit `dingo`: base: localisation source is \"ros\""),
        "{refused}"
    );
    let mut poses = RosPoses::new(&[&robot]);
    // Connected, but odometry is configured and has not arrived: the base link is down.
    assert!(wait_until(LIMIT, || robot.link(clock.now()).up));
    let says_odometry =
        |l: &coop_teleop::backend::Link| !l.up && l.detail.to_string().contains("odometry");
    wait_until(LIMIT, || says_odometry(&base.link(clock.now())));
    let l = base.link(clock.now());
    assert!(says_odometry(&l), "{l:?}");
    assert!(!poses.link(clock.now()).up);

    peer.set_feedback("/odom", odom.to_string());
    peer.set_feedback(
        "/mocap/dingo/pose",
        pose_json(
            Flavour::Ros1,
            "world",
            [1.0, 2.0, 0.1],
            [
                0.0,
                0.0,
                std::f64::consts::FRAC_1_SQRT_2,
                std::f64::consts::FRAC_1_SQRT_2,
            ],
        ),
    );
    assert!(
        wait_until(LIMIT, || base.link(clock.now()).up),
        "{:?}",
        base.link(clock.now())
    );
    let o = base.odometry().expect("odometry");
    assert_eq!(
        o.velocity,
        BaseVelocity {
            forward: 0.2,
            lateral: -0.1,
            yaw_rate: 0.3
        }
    );
    assert!(
        wait_until(LIMIT, || poses.link(clock.now()).up),
        "{:?}",
        poses.link(clock.now())
    );
    let mut out = [None];
    poses.poses(clock.now(), &mut out);
    let p = out[0].expect("localised");
    assert!((p.pose.translation.vector - nalgebra::Vector3::new(1.0, 2.0, 0.1)).norm() < 1e-12);
    assert!(
        (coop_teleop::geometry::heading(&p.pose.rotation) - std::f64::consts::FRAC_PI_2).abs()
            < 1e-6
    );
    assert_eq!(robot.pose().map(|s| s.pose), Some(p.pose));

    peer.set_publishing(false);
    assert!(
        wait_until(LIMIT, || {
            let (b, l) = (base.link(clock.now()), poses.link(clock.now()));
            !b.up
                && b.detail.to_string().starts_with("no odometry on /odom")
                && !l.up
                && l.detail
                    .to_string()
                    .starts_with("dingo: no pose on /mocap/dingo/pose")
        }),
        "{:?} / {:?}",
        base.link(clock.now()),
        poses.link(clock.now())
    );
}

/// Two bridges of one flavour, one per robot.
fn peer_pair(rt: &Runtime, flavour: Flavour) -> [Peer; 2] {
    [Peer::start(rt, flavour), Peer::start(rt, flavour)]
}

fn arm_unit(id: &str, y: f64, peer: &Peer) -> String {
    common::rosbridge::arm_unit(id, y, peer, "")
}

#[test]
fn a_silent_arm_freezes_cooperative_motion() {
    let rt = Runtime::new().expect("runtime");
    let peers = peer_pair(&rt, Flavour::Ros2);
    let text = format!(
        "[control]\nrate_hz = 100\n{}{}",
        arm_unit("left", 0.5, &peers[0]),
        arm_unit("right", -0.5, &peers[1])
    );
    let plan = coop_teleop::config::from_text(&text, Path::new("coop.toml")).expect("valid system");
    // Each peer is an ideal arm: it reports the last target it received as the EE pose.
    let starts = [[0.4, -0.3, 0.2], [0.4, 0.3, 0.2]];
    for ((peer, id), p) in peers.iter().zip(["left", "right"]).zip(starts) {
        ideal_arm(peer, id, p);
    }
    let clock = Clock::start();
    let mut arms: Vec<_> = plan
        .backends
        .robots
        .iter()
        .map(|r| {
            let mut r = RosRobot::connect(rt.handle(), clock, r);
            let arm = r.take_arm().expect("arm");
            (r, arm)
        })
        .collect();
    let mut controller = Controller::new(Arc::new(plan.system), plan.control.clone());
    let mut seq = 0;
    let mut step = |arms: &mut Vec<(RosRobot, coop_teleop::ros::RosArm)>,
                    deadman: bool,
                    events: Vec<Event>| {
        let now = clock.now();
        seq += 1;
        let input = TickInput {
            time: now,
            operator: OperatorInput {
                session: Some(1),
                command: Some(OperatorCommand {
                    seq,
                    axes: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    deadman,
                    received: now,
                }),
            },
            events,
            bases: Vec::new(),
            arms: arms
                .iter()
                .map(|(_, a)| ArmFeedback {
                    mount_from_ee: a.ee_pose(),
                    link_ok: a.link(now).up,
                    gripper: None,
                })
                .collect(),
        };
        let out = controller.step(&input);
        for ((_, arm), t) in arms.iter_mut().zip(&out.arm_targets) {
            if let Some(t) = t {
                arm.set_target(now, t);
            }
        }
        out
    };

    // Both arms report; the operator selects group 4 on both arms, deadman released.
    let select = Event::Select {
        group: 4,
        targets: vec!["left.arm".into(), "right.arm".into()],
    };
    let out = step(&mut arms, false, vec![select]);
    assert_eq!(out.event_results, vec![Ok(())]);
    assert!(
        wait_until(LIMIT, || {
            let out = step(&mut arms, false, Vec::new());
            out.object.as_ref().is_some_and(|o| o.held) && out.freeze.is_empty()
        }),
        "the object is established from both arms' feedback"
    );
    let initial = step(&mut arms, false, Vec::new()).arm_targets;

    // Deadman held: the object, hence both targets, move.
    let moved = |targets: &[Option<Iso>]| {
        targets.iter().zip(&initial).all(|(t, i)| match (t, i) {
            (Some(t), Some(i)) => (t.translation.vector - i.translation.vector).norm() > 0.01,
            _ => false,
        })
    };
    assert!(
        wait_until(LIMIT, || {
            let out = step(&mut arms, true, Vec::new());
            out.freeze.is_empty() && out.moving && moved(&out.arm_targets)
        }),
        "cooperative motion runs while both links are up"
    );

    // The left bridge stays connected but its feedback stops: the left link goes down, and
    // cooperative motion freezes with the deadman still held.
    peers[0].set_publishing(false);
    let mut frozen = None;
    assert!(
        wait_until(LIMIT, || {
            let out = step(&mut arms, true, Vec::new());
            let stop = !out.freeze.is_empty();
            if stop {
                frozen = Some(out);
            }
            stop
        }),
        "freezes when the left arm's link goes down"
    );
    let frozen = frozen.expect("frozen output");
    assert!(!arms[0].1.link(clock.now()).up && arms[1].1.link(clock.now()).up);
    for _ in 0..20 {
        std::thread::sleep(TICK);
        let out = step(&mut arms, true, Vec::new());
        assert!(!out.freeze.is_empty() && !out.moving, "{:?}", out.freeze);
        assert_eq!(out.arm_targets, frozen.arm_targets, "targets stop changing");
    }

    // Feedback resumes: motion resumes.
    peers[0].set_publishing(true);
    assert!(
        wait_until(LIMIT, || {
            let out = step(&mut arms, true, Vec::new());
            out.freeze.is_empty() && out.arm_targets != frozen.arm_targets
        }),
        "motion resumes with the link"
    );
}

/// The whole console against two rosbridge peers: the stream shows the robots' feedback and
/// links, cooperative motion reaches the peers as EE targets, and a silent robot freezes it.
#[test]
fn the_console_drives_rosbridge_robots_and_freezes_on_a_silent_one() {
    let rt = Runtime::new().expect("runtime");
    let peers = peer_pair(&rt, Flavour::Ros2);
    let starts = [[0.4, -0.3, 0.2], [0.4, 0.3, 0.2]];
    for ((peer, id), p) in peers.iter().zip(["left", "right"]).zip(starts) {
        ideal_arm(peer, id, p);
    }
    let text = format!(
        "name = \"two ROS arms\"\n{}{}",
        arm_unit("left", 0.5, &peers[0]),
        arm_unit("right", -0.5, &peers[1])
    );
    let dir = std::env::temp_dir().join(format!("coop-teleop-ros-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("ros.toml");
    std::fs::write(&file, text).expect("config");
    let server = common::Server::start(file.to_str().expect("path"));
    rt.block_on(async {
        let mut obs = common::connect(&server.ws_url("role=observer")).await;
        let s = obs
            .state_where(10.0, "both links up", |s| {
                (0..2).all(|i| s["robots"][i]["arm"]["link"]["up"] == true)
            })
            .await;
        assert_eq!(s["robots"][0]["arm"]["link"]["kind"], "rosbridge");
        // left's mount is at (0, 0.5, 0): the reported EE (0.4, -0.3, 0.2) is (0.4, 0.2, 0.2) in the world.
        let ee = common::ee_p(&s, 0);
        assert!(
            common::dist(ee, [0.4, 0.2, 0.2]) < 1e-6,
            "streamed EE from ROS feedback: {ee:?}"
        );

        let mut op = common::Operator::connect(&server).await;
        op.select(4, &["left.arm", "right.arm"]).await;
        op.arm_and_drive([0.0; 6]).await;
        let held = obs
            .state_where(5.0, "held", |s| s["object"]["held"] == true)
            .await;
        let c0 = common::p3(&held["object"]["center"]);
        op.set([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], true);
        let moved = obs
            .state_where(5.0, "the object rising", |s| {
                common::p3(&s["object"]["center"])[2] > c0[2] + 0.02
            })
            .await;
        assert!(
            moved["safety"]["freeze"]
                .as_array()
                .is_some_and(|f| f.is_empty())
        );
        // The peers got the targets (and echoed them back as the EE poses the stream shows).
        let published = peers[0]
            .log()
            .iter()
            .filter(|r| r.op["op"] == "publish" && r.op["topic"] == "/left/ee_target")
            .count();
        assert!(published > 10, "EE targets reached the robot ({published})");
        assert!(
            common::ee_p(&moved, 0)[2] > 0.2 + 0.01,
            "the robot's feedback follows its targets"
        );

        // The left robot falls silent: cooperative motion freezes, the stream says why.
        peers[0].set_publishing(false);
        let frozen = obs
            .state_where(5.0, "frozen on left", |s| {
                s["safety"]["freeze"].as_array().is_some_and(|f| {
                    f.iter()
                        .any(|x| x["code"] == "link_down" && x["parts"][0] == "left.arm")
                })
            })
            .await;
        assert_eq!(frozen["robots"][0]["arm"]["link"]["up"], false);
        let c1 = common::p3(&frozen["object"]["center"]);
        for _ in 0..10 {
            let s = obs.state().await;
            assert!(
                common::dist(common::p3(&s["object"]["center"]), c1) < 1e-9,
                "nothing moves while frozen"
            );
        }
        // It speaks again: motion resumes.
        peers[0].set_publishing(true);
        obs.state_where(5.0, "moving again", |s| {
            common::p3(&s["object"]["center"])[2] > c1[2] + 0.005
        })
        .await;
        op.close().await;
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits until the link satisfies `cond` (driving the base with `v` meanwhile).
fn base_link_where(
    rig: &mut BaseRig,
    v: BaseVelocity,
    cond: impl Fn(&coop_teleop::backend::Link) -> bool,
) -> coop_teleop::backend::Link {
    let clock = rig.clock;
    let ok = wait_until(LIMIT, || {
        rig.base.set_velocity(clock.now(), v);
        cond(&rig.base.link(clock.now()))
    });
    let l = rig.base.link(clock.now());
    assert!(ok, "{l:?}");
    l
}

const MOVING: BaseVelocity = BaseVelocity {
    forward: 0.3,
    lateral: 0.0,
    yaw_rate: 0.0,
};

#[test]
fn a_mistyped_command_topic_downs_the_base_with_the_reason_and_is_advertised_again() {
    // The driver subscribes /cmd_vel as TwistStamped; the console is told Twist. A ROS 1
    // bridge refuses the advertisement silently.
    // The driver is there before the console connects (set first: the console asks for the
    // type as soon as it is connected, and a loaded machine lets it connect at once).
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    peer.set_graph_type("/cmd_vel", "geometry_msgs/TwistStamped");
    let mut rig = base_rig_on(rt, peer, Flavour::Ros1, "publish_rate_hz = 50");
    let l = base_link_where(&mut rig, MOVING, |l| {
        !l.up && l.detail.to_string().contains("topic type mismatch")
    });
    assert!(
        l.detail.to_string().starts_with(
            "/cmd_vel: topic type mismatch: expected geometry_msgs/Twist, the bridge has \
             geometry_msgs/TwistStamped (advertising again in "
        ),
        "{l:?}"
    );
    assert!(
        rig.robot.link(rig.clock.now()).up,
        "the connection itself is up"
    );
    assert!(
        rig.peer
            .published(1, "/cmd_vel")
            .iter()
            .all(|r| !r.delivered),
        "nothing got through"
    );
    // It is advertised again (with backoff) while it fails.
    let adverts = |peer: &Peer| {
        peer.log()
            .iter()
            .filter(|r| r.op["op"] == "advertise" && r.op["topic"] == "/cmd_vel")
            .count()
    };
    let clock = rig.clock;
    assert!(wait_until(LIMIT, || {
        rig.base.set_velocity(clock.now(), MOVING);
        adverts(&rig.peer) >= 3
    }));
    // The driver comes back with Twist: the next attempt succeeds and commands flow.
    rig.peer.set_graph_type("/cmd_vel", "geometry_msgs/Twist");
    base_link_where(&mut rig, MOVING, |l| l.up);
    let clock = rig.clock;
    assert!(drive(
        LIMIT,
        || rig.base.set_velocity(clock.now(), MOVING),
        || rig
            .peer
            .published(1, "/cmd_vel")
            .iter()
            .any(|r| r.delivered)
    ));
    // After a reconnection the types are asked again.
    // The driver changes type while the bridge restarts (set first: a reconnection racing
    // the kill must see it too; the running session asked already and does not ask again).
    rig.peer
        .set_graph_type("/cmd_vel", "geometry_msgs/TwistStamped");
    rig.peer.kill();
    base_link_where(&mut rig, BaseVelocity::ZERO, |l| {
        l.detail.to_string().starts_with("reconnecting in ")
    });
    let peer = std::mem::replace(&mut rig.peer, Peer::start(&rig.rt, Flavour::Ros1));
    rig.peer = peer.restart(&rig.rt);
    let ok = wait_until(LIMIT, || {
        rig.base.set_velocity(clock.now(), BaseVelocity::ZERO);
        let l = rig.base.link(clock.now());
        !l.up && l.detail.to_string().contains("topic type mismatch")
    });
    let later: Vec<String> = rig
        .peer
        .log()
        .iter()
        .filter(|r| r.session >= 2 && r.op["op"] != "publish")
        .map(|r| format!("{} {}", r.session, r.op))
        .collect();
    assert!(
        ok,
        "{:?} after {} sessions: {later:#?}",
        rig.base.link(clock.now()),
        rig.peer.sessions()
    );
    assert!(
        rig.peer
            .log()
            .iter()
            .any(|r| r.session >= 2 && r.op["op"] == "call_service"),
        "queried again in the new session"
    );
}

#[test]
fn an_unknown_command_type_and_a_mistyped_feed_are_named() {
    // A ROS 2 type name on a ROS 1 bridge (`ros_version` wrong): the bridge does not know it.
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    peer.set_graph_type("/jaco/ee_pose", "geometry_msgs/Pose");
    let config = section(&format!(
        "url = \"{}\"\nros_version = 2\nee_target_topic = \"/jaco/ee_target\"\nee_pose_topic = \"/jaco/ee_pose\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.2",
        peer.url()
    ));
    let clock = Clock::start();
    let parts = RobotParts {
        base: false,
        arm: true,
    };
    let mut robot = connect(&rt, clock, "jaco", parts, &config);
    let arm = robot.take_arm().expect("arm");
    let said = |want: &str| {
        wait_until(LIMIT, || {
            let l = arm.link(clock.now());
            !l.up && l.detail.to_string().contains(want)
        })
    };
    assert!(
        said(
            "/jaco/ee_target: the bridge did not advertise it (unknown type geometry_msgs/msg/PoseStamped?"
        ),
        "{:?}",
        arm.link(clock.now())
    );
    // Once the target topic is fine, the feed's type mismatch shows.
    peer.set_graph_type("/jaco/ee_target", "geometry_msgs/msg/PoseStamped");
    let mut robot2 = {
        // The ROS 2 names are unknown to this bridge: a ROS 1 section sees the feed's problem.
        let c = section(&format!(
            "url = \"{}\"\nros_version = 1\nee_target_topic = \"/jaco/ee_target1\"\nee_pose_topic = \"/jaco/ee_pose\"",
            peer.url()
        ));
        connect(&rt, clock, "jaco1", parts, &c)
    };
    let arm1 = robot2.take_arm().expect("arm");
    assert!(
        wait_until(LIMIT, || {
            arm1.link(clock.now()).detail.to_string().starts_with(
            "/jaco/ee_pose: topic type mismatch: expected geometry_msgs/PoseStamped, the bridge \
             has geometry_msgs/Pose (subscribing again in "
        )
        }),
        "{:?}",
        arm1.link(clock.now())
    );
}

#[test]
fn a_refused_subscription_is_retried_and_the_link_says_so() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros2);
    let topic = "/jaco/ee_pose";
    peer.set_feedback(
        topic,
        pose_json(
            Flavour::Ros2,
            "jaco_arm_mount",
            [0.4, 0.0, 0.3],
            [0.0, 0.0, 0.0, 1.0],
        ),
    );
    peer.refuse_subscriptions(topic, 2);
    let config = section(&format!(
        "url = \"{}\"\nros_version = 2\nee_target_topic = \"/jaco/ee_target\"\nee_pose_topic = \"{topic}\"\nfeedback_timeout_s = 0.3\nreconnect_min_s = 0.1\nreconnect_max_s = 0.4",
        peer.url()
    ));
    let clock = Clock::start();
    let parts = RobotParts {
        base: false,
        arm: true,
    };
    let mut robot = connect(&rt, clock, "jaco", parts, &config);
    let arm = robot.take_arm().expect("arm");
    let retrying = wait_until(LIMIT, || {
        let d = arm.link(clock.now()).detail.to_string();
        d.starts_with("no EE pose on /jaco/ee_pose for ") && d.contains("(subscribing again in ")
    });
    assert!(retrying, "{:?}", arm.link(clock.now()));
    assert!(
        wait_until(LIMIT, || arm.link(clock.now()).up),
        "{:?}",
        arm.link(clock.now())
    );
    let subscribes = peer
        .log()
        .iter()
        .filter(|r| r.op["op"] == "subscribe" && r.op["topic"] == topic)
        .count();
    assert_eq!(subscribes, 3, "two refused, the third taken");
    assert_eq!(peer.sessions(), 1, "retried within the connection");
}

#[test]
fn without_rosapi_types_are_taken_on_trust_and_the_link_says_so() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros1);
    peer.set_rosapi(false);
    let mut rig = base_rig_on(rt, peer, Flavour::Ros1, "");
    let l = base_link_where(&mut rig, BaseVelocity::ZERO, |l| {
        l.detail.to_string().contains("asking rosapi")
    });
    assert!(
        !l.up
            && l.detail
                .to_string()
                .ends_with("asking rosapi the type of /cmd_vel"),
        "{l:?}"
    );
    let l = base_link_where(&mut rig, BaseVelocity::ZERO, |l| l.up);
    assert!(
        l.detail
            .to_string()
            .ends_with("(topic types not verified: /rosapi/topic_type did not answer within 2 s (is rosapi running?))"),
        "{l:?}"
    );
}

#[test]
fn twist_stamped_base_commands_carry_the_configured_frame() {
    let rt = Runtime::new().expect("runtime");
    let peer = Peer::start(&rt, Flavour::Ros2);
    peer.set_graph_type("/cmd_vel", "geometry_msgs/msg/TwistStamped");
    let mut rig = base_rig_on(
        rt,
        peer,
        Flavour::Ros2,
        "cmd_vel_type = \"twist_stamped\"\ncmd_vel_frame = \"base_link\"",
    );
    base_link_where(&mut rig, MOVING, |l| l.up);
    let clock = rig.clock;
    assert!(drive(
        LIMIT,
        || rig.base.set_velocity(clock.now(), MOVING),
        || rig
            .peer
            .published(1, "/cmd_vel")
            .iter()
            .any(|r| r.delivered)
    ));
    let log = rig.peer.log();
    let adv = first_index(&log, 1, "advertise", "/cmd_vel").expect("advertised");
    assert_eq!(log[adv].op["type"], "geometry_msgs/msg/TwistStamped");
    let sent = rig.peer.published(1, "/cmd_vel");
    let msg = &sent.last().expect("published").op["msg"];
    assert_eq!(msg["header"]["frame_id"], "base_link");
    assert!(msg["header"]["stamp"]["nanosec"].is_u64(), "{msg}");
    assert_eq!(msg["twist"]["linear"]["x"], 0.3);
    assert!(sent.iter().all(|r| r.delivered));
}

#[test]
fn a_change_to_or_from_zero_goes_out_at_once_not_at_the_next_period() {
    // One publish a second: only the immediate publication of a change explains a fast arrival.
    let mut rig = base_rig(Flavour::Ros1, "publish_rate_hz = 1");
    base_link_where(&mut rig, BaseVelocity::ZERO, |l| l.up);
    let clock = rig.clock;
    let tick = Duration::from_millis(4);
    let arrival = |rig: &BaseRig, moving: bool, since: Instant| {
        rig.peer
            .published(1, "/cmd_vel")
            .into_iter()
            .find(|r| r.at >= since && (forward_of(r) != 0.0) == moving)
            .map(|r| r.at - since)
    };
    for moving in [true, false, true, false] {
        let v = if moving { MOVING } else { BaseVelocity::ZERO };
        let since = Instant::now();
        let mut got = None;
        while since.elapsed() < Duration::from_millis(900) && got.is_none() {
            rig.base.set_velocity(clock.now(), v);
            std::thread::sleep(tick);
            got = arrival(&rig, moving, since);
        }
        let after = got.expect("the change reached the peer before the next period");
        // Generous for a loaded machine, far below the one-second period; the latency itself
        // is measured by tests/ros_latency.rs.
        assert!(after < Duration::from_millis(250), "{after:?}");
    }
}

#[test]
fn wss_bridges_are_dialled_with_tls_and_the_configured_ca() {
    let rt = Runtime::new().expect("runtime");
    let (acceptor, pem) = localhost_certificate();
    let peer = Peer::start_with(&rt, Flavour::Ros2, Some(acceptor));
    let dir = std::env::temp_dir().join(format!("coop-teleop-wss-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let ca = dir.join("ca.pem");
    std::fs::write(&ca, pem).expect("ca file");
    let clock = Clock::start();
    // Without the CA the certificate is refused, and the link says why.
    let untrusted = section(&format!(
        "url = \"{}\"\nros_version = 2\ncmd_vel_topic = \"/cmd_vel\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.2",
        peer.url()
    ));
    let mut refused = connect(&rt, clock, "dingo", BASE, &untrusted);
    let refused_base = refused.take_base().expect("base");
    assert!(
        wait_until(LIMIT, || refused_base
            .link(clock.now())
            .detail
            .to_string()
            .contains("certificate")),
        "{:?}",
        refused_base.link(clock.now())
    );
    let trusted = section(&format!(
        "url = \"{}\"\nros_version = 2\ncmd_vel_topic = \"/cmd_vel\"\nca_file = \"{}\"",
        peer.url(),
        ca.display()
    ));
    let mut robot = connect(&rt, clock, "dingo", BASE, &trusted);
    let mut base = robot.take_base().expect("base");
    assert!(
        drive(
            LIMIT,
            || base.set_velocity(clock.now(), MOVING),
            || peer
                .log()
                .iter()
                .any(|r| r.op["op"] == "publish" && r.delivered)
        ),
        "{:?}",
        base.link(clock.now())
    );
    assert!(base.link(clock.now()).up);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The paper's future work: no motion capture. Two mobile manipulators localised by their
/// odometry (anchored at their start poses) carry the object together in group 5 through the
/// whole console; the stream flags the localisation as drifting.
#[test]
fn odometry_localisation_drives_a_group_5_run_through_the_console() {
    let rt = Runtime::new().expect("runtime");
    let peers = peer_pair(&rt, Flavour::Ros1);
    let units = [
        ("husky", 0.5, [0.3, -0.4, 0.1]),
        ("dingo", -0.5, [0.3, 0.4, 0.1]),
    ];
    for (peer, (id, _, ee)) in peers.iter().zip(units) {
        peer.simulate_base(&format!("/{id}/cmd_vel"), &format!("/{id}/odom"));
        ideal_arm(peer, id, ee);
    }
    let text = format!(
        "name = \"odometry pair\"\n[localisation]\nsource = \"ros\"\n{}{}",
        odometry_unit("husky", 0.5, &peers[0]),
        odometry_unit("dingo", -0.5, &peers[1])
    );
    let dir = std::env::temp_dir().join(format!("coop-teleop-odom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let file = dir.join("odometry.toml");
    std::fs::write(&file, text).expect("config");
    let checked = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .arg("check-config")
        .arg(&file)
        .output()
        .expect("check-config");
    assert!(
        checked.status.success(),
        "{}",
        String::from_utf8_lossy(&checked.stderr)
    );
    let server = common::Server::start(file.to_str().expect("path"));
    rt.block_on(async {
        let mut obs = common::connect(&server.ws_url("role=observer")).await;
        let s = obs
            .state_where(10.0, "localised by odometry", |s| {
                s["localisation"]["up"] == true
                    && (0..2).all(|i| s["robots"][i]["base"]["tracked"] == true)
            })
            .await;
        let detail = s["localisation"]["detail"].as_str().unwrap_or_default();
        assert!(
            detail.starts_with("odometry (drifting): husky, dingo anchored at their start poses"),
            "{detail}"
        );
        assert!(common::dist(common::base_p(&s, 0), [0.0, 0.5, 0.0]) < 1e-6);
        assert!(common::dist(common::base_p(&s, 1), [0.0, -0.5, 0.0]) < 1e-6);

        let mut op = common::Operator::connect(&server).await;
        op.select(5, &["husky.base", "dingo.base"]).await;
        op.arm_and_drive([0.0; 6]).await;
        let held = obs
            .state_where(10.0, "held", |s| {
                s["object"]["held"] == true
                    && s["safety"]["freeze"]
                        .as_array()
                        .is_some_and(|f| f.is_empty())
            })
            .await;
        let c0 = common::p3(&held["object"]["center"]);
        op.set([0.6, 0.0, 0.0, 0.0, 0.0, 0.0], true);
        let moved = obs
            .state_where(15.0, "both bases carried the object forward", |s| {
                common::base_p(s, 0)[0] > 0.15
                    && common::base_p(s, 1)[0] > 0.15
                    && common::p3(&s["object"]["center"])[0] > c0[0] + 0.15
            })
            .await;
        assert!(
            moved["localisation"]["detail"]
                .as_str()
                .is_some_and(|d| d.starts_with("odometry (drifting)")),
            "{}",
            moved["localisation"]
        );
        // The formation held: the bases kept their 1 m spacing.
        let gap = common::dist(common::base_p(&moved, 0), common::base_p(&moved, 1));
        assert!((gap - 1.0).abs() < 0.05, "spacing {gap}");
        // Re-anchoring: what localises each base is in hello; refused while driving.
        for u in op.client.hello["system"]["units"]
            .as_array()
            .expect("units")
        {
            assert_eq!(u["base"]["localised_by"], "odometry", "{u}");
        }
        op.client.send(json!({"type": "anchor_odometry"})).await;
        op.client.error("moving").await;
        op.set([0.0; 6], false);
        let still = obs
            .state_where(10.0, "the bases at rest", common::bases_still)
            .await;
        assert!(common::base_p(&still, 0)[0] > 0.15, "still where it drove");
        // Brief pause so that no base is coasting any more, then anchor again.
        tokio::time::sleep(std::time::Duration::from_millis(600)).await;
        op.client.send(json!({"type": "anchor_odometry"})).await;
        let event = op
            .client
            .frame_where(5.0, "the anchor event", |v| {
                v["type"] == "event" && v["kind"] == "anchor"
            })
            .await;
        assert_eq!(
            event["parts"],
            json!(["husky.base", "dingo.base"]),
            "{event}"
        );
        let anchored = obs
            .state_where(5.0, "the bases back at their start poses", |s| {
                common::dist(common::base_p(s, 0), [0.0, 0.5, 0.0]) < 0.01
                    && common::dist(common::base_p(s, 1), [0.0, -0.5, 0.0]) < 0.01
            })
            .await;
        assert!(
            anchored["localisation"]["up"] == true,
            "{}",
            anchored["localisation"]
        );
        // Nothing moved because of it.
        for _ in 0..20 {
            let s = obs.state().await;
            assert!(common::bases_still(&s), "a base moved after re-anchoring");
        }
        op.close().await;
    });
    // The drivers moved: their odometry is what localised them.
    for peer in &peers {
        let p = peer.base_poses()[0];
        assert!(p[0] > 0.15, "{p:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
