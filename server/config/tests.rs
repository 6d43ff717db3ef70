//! Tests of the loader: validation messages name file, line and field; the plan resolves every
//! back end; a section checked on its own says what is wrong with it.

use super::*;
use crate::system::Part;
use std::path::Path;

const TWO_FIXED: &str = r#"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = { p = [0, 0.5, 0] }
reach = { max_radius = 0.8 }

[[unit]]
id = "right"
[unit.arm]
world_from_mount = { p = [0, -0.5, 0] }
reach = { max_radius = 0.8 }
"#;

fn refusal(text: &str) -> String {
    from_text(text, Path::new("t.toml"))
        .expect_err("invalid")
        .to_string()
}

#[test]
fn loads_two_fixed_arms() {
    let plan = from_text(TWO_FIXED, Path::new("t.toml")).expect("valid");
    let s = &plan.system;
    assert_eq!((s.n(), s.m()), (2, 0));
    assert_eq!(s.name, "t");
    assert_eq!(s.part("left.arm"), Some(Part::Arm(0)));
    assert_eq!(s.part("right.base"), None);
    assert_eq!(s.part("nobody.arm"), None);
    let b = &plan.backends;
    assert_eq!(b.arms, [Drive::Simulator, Drive::Simulator]);
    assert_eq!(b.localisation, LocalisationPlan::Simulator);
    assert!(b.robots.is_empty());
    let sim = b.simulator.as_ref().expect("simulated");
    assert_eq!(sim.arms.len(), 2);
    for (a, setup) in s.arms.iter().zip(&sim.arms) {
        assert!(a.reach.margin(&setup.mount_from_ee.translation.vector) > 0.0);
    }
}

#[test]
fn errors_name_unit_field_and_line() {
    let text = TWO_FIXED.replace(
        "reach = { max_radius = 0.8 }\n\n[[unit]]",
        "reach = { max_radius = -2 }\n\n[[unit]]",
    );
    let msg = refusal(&text);
    assert!(msg.contains("t.toml:6:"), "{msg}");
    assert!(msg.contains("unit `left`"), "{msg}");
    assert!(msg.contains("arm.reach.max_radius"), "{msg}");
}

#[test]
fn refuses_one_arm_and_duplicate_ids() {
    let one =
        "[[unit]]\nid = \"a\"\n[unit.arm]\nworld_from_mount = {}\nreach = { max_radius = 1 }\n";
    let msg = from_text(one, Path::new("o.toml"))
        .expect_err("one arm")
        .to_string();
    assert!(msg.contains("at least 2"), "{msg}");
    let dup = TWO_FIXED.replace("\"right\"", "\"left\"");
    let msg = from_text(&dup, Path::new("d.toml"))
        .expect_err("dup")
        .to_string();
    assert!(
        msg.contains("duplicate unit id `left`") && msg.contains("d.toml:9"),
        "{msg}"
    );
}

#[test]
fn every_numeric_setting_is_checked() {
    // Settings the controller and filter divide by or compare with: each refused with its path.
    for (section, key, value) in [
        ("control.limits", "arm_lag_stop_m", "0.001"),
        ("control.limits", "reach_floor_m", "nan"),
        ("control.strain", "freeze_m", "0.001"),
        ("control.follower", "deadband_m", "-1"),
        ("localisation.filter", "position_noise_m", "0"),
        ("localisation.filter", "settle_s", "inf"),
        ("server", "command_rate_hz", "5"),
        ("server", "max_connections", "4"),
        ("server", "max_observers", "510"),
        ("server", "allowed_hosts", "[\"robots.lab:8080\"]"),
        ("server", "allowed_origins", "[\"https://ops.lab/console\"]"),
        ("server", "allowed_origins", "[\"ops.lab\"]"),
        ("foxglove", "bind", "\"localhost\""),
        ("foxglove", "rate_hz", "0.5"),
        ("foxglove", "rate_hz", "251"),
        ("foxglove", "max_clients", "0"),
        ("foxglove", "max_clients", "65"),
        ("foxglove", "allowed_origins", "[\"app.foxglove.dev\"]"),
    ] {
        let text = format!("[{section}]\n{key} = {value}\n{TWO_FIXED}");
        let msg = refusal(&text);
        assert!(
            msg.contains(&format!("t.toml:2: {section}.{key}:")),
            "{section}.{key} = {value}: {msg}"
        );
    }
    let slow = format!("[control]\nwatchdog_s = 0.02\n{TWO_FIXED}");
    assert!(
        refusal(&slow).contains("control.watchdog_s"),
        "{}",
        refusal(&slow)
    );
}

const ROS_BASE: &str = r#"
[[unit]]
id = "left"
[unit.arm]
world_from_mount = { p = [0, 0.5, 0] }
reach = { max_radius = 0.8 }

[[unit]]
id = "husky"
[unit.base]
kind = "skid_steer"
[unit.arm]
base_from_mount = { p = [0.2, 0, 0.4] }
reach = { max_radius = 0.8 }
[unit.rosbridge]
url = "ws://10.0.0.2:9090"
ros_version = 1
cmd_vel_topic = "/cmd_vel"
ee_target_topic = "/ee_target"
ee_pose_topic = "/ee_pose"
"#;

#[test]
fn the_foxglove_feed_is_off_by_default_and_its_section_parses() {
    let plan = from_text(TWO_FIXED, Path::new("t.toml")).expect("valid");
    assert_eq!(plan.foxglove.bind, None);
    assert_eq!(
        (plan.foxglove.rate_hz, plan.foxglove.max_clients),
        (50.0, 8)
    );
    let on = format!(
        "[foxglove]\nbind = \"127.0.0.1:8765\"\nallowed_origins = [\"https://app.foxglove.dev\"]\n{TWO_FIXED}"
    );
    let plan = from_text(&on, Path::new("t.toml")).expect("valid");
    assert_eq!(plan.foxglove.bind.as_deref(), Some("127.0.0.1:8765"));
    assert_eq!(plan.foxglove.allowed_origins, ["https://app.foxglove.dev"]);
    let typo = refusal(&format!(
        "[foxglove]\nbnid = \"127.0.0.1:8765\"\n{TWO_FIXED}"
    ));
    assert!(typo.contains("t.toml:2") && typo.contains("bnid"), "{typo}");
}

#[test]
fn the_whole_is_checked_not_only_the_parts() {
    // The simulator cannot localise a real robot.
    let msg = refusal(ROS_BASE);
    assert!(
        msg.contains("unit `husky`: rosbridge:") && msg.contains("cannot localise husky.base"),
        "{msg}"
    );
    // ROS localisation needs a pose topic for every base.
    let ros = format!("[localisation]\nsource = \"ros\"\n{ROS_BASE}");
    let msg = refusal(&ros);
    assert!(msg.contains("rosbridge.pose_topic: required"), "{msg}");
    let ok = ros.replace(
        "ee_pose_topic",
        "pose_topic = \"/mocap/husky\"\nee_pose_topic",
    );
    let plan = from_text(&ok, Path::new("t.toml")).expect("valid");
    let b = &plan.backends;
    assert_eq!(b.localisation, LocalisationPlan::Ros(vec![0]));
    assert_eq!(b.bases, [Drive::Robot(0)]);
    assert_eq!(b.arms, [Drive::Simulator, Drive::Robot(0)]);
    assert_eq!(b.robots[0].unit_id, "husky");
    assert_eq!(b.robots[0].mount_frame, "husky_arm_mount");
    assert_eq!(b.robots[0].publish_rate_hz, 50.0);
    assert_eq!(b.robots[0].odometry_anchor, None);
    // A ROS-localised base needs a rosbridge section at all.
    let sim_base = format!(
        "[localisation]\nsource = \"ros\"\n{TWO_FIXED}\n[[unit]]\nid = \"dingo\"\n[unit.base]\nkind = \"holonomic\"\n"
    );
    let msg = refusal(&sim_base);
    assert!(
        msg.contains("unit `dingo`: base: localisation source is \"ros\""),
        "{msg}"
    );
    // Two bases tracked by one Motive body.
    let natnet = format!(
        "[localisation]\nsource = \"natnet\"\n{TWO_FIXED}\n[[unit]]\nid = \"a\"\n[unit.base]\nkind = \"holonomic\"\nrigid_body_id = 3\n[[unit]]\nid = \"b\"\n[unit.base]\nkind = \"holonomic\"\nrigid_body_id = 3\n"
    );
    let msg = refusal(&natnet);
    assert!(
        msg.contains("unit `b`: base.rigid_body: rigid body id 3 already tracks unit `a`"),
        "{msg}"
    );
    let plan = from_text(
        &natnet.replace("rigid_body_id = 3\n[[", "[["),
        Path::new("t.toml"),
    )
    .expect("valid");
    match &plan.backends.localisation {
        LocalisationPlan::NatNet(n) => assert_eq!(
            n.bodies,
            [BodySelector::Name("a".into()), BodySelector::Id(3)]
        ),
        other => panic!("{other:?}"),
    }
}

#[test]
fn natnet_settings_are_checked_and_parsed() {
    let bad_local = NatNetConfig {
        local: "eth0".into(),
        ..NatNetConfig::default()
    };
    let e = NatNetSettings::from_config(&bad_local).expect_err("refused");
    assert!(e.to_string().contains("localisation.natnet.local"), "{e}");
    let bad_group = NatNetConfig {
        multicast_group: "192.168.0.1".into(),
        ..NatNetConfig::default()
    };
    let e = NatNetSettings::from_config(&bad_group).expect_err("refused");
    assert!(e.to_string().contains("multicast_group"), "{e}");
    let bad_keepalive = NatNetConfig {
        keepalive_s: f64::NAN,
        transport: Transport::Unicast,
        ..NatNetConfig::default()
    };
    let e = NatNetSettings::from_config(&bad_keepalive).expect_err("refused");
    assert!(e.to_string().contains("keepalive_s"), "{e}");
    let ok = NatNetSettings::from_config(&NatNetConfig::default()).expect("defaults");
    assert_eq!(
        ok.multicast_group,
        std::net::Ipv4Addr::new(239, 255, 42, 99)
    );
    assert_eq!(ok.keepalive, std::time::Duration::from_secs(1));
    // Unless Motive localises, its section is not the console's concern.
    let text = format!("[localisation.natnet]\nlocal = \"eth0\"\n{TWO_FIXED}");
    assert!(from_text(&text, Path::new("t.toml")).is_ok());
    let text = format!(
        "[localisation]\nsource = \"natnet\"\n[localisation.natnet]\nlocal = \"eth0\"\n{TWO_FIXED}"
    );
    assert!(refusal(&text).contains("t.toml:4: localisation.natnet.local"));
}

#[test]
fn pose_config_rejects_two_rotations() {
    let p = PoseConfig {
        p: [0.0; 3],
        rpy_deg: Some([0.0; 3]),
        q: Some([0.0, 0.0, 0.0, 1.0]),
    };
    assert!(p.to_iso().is_err());
}

/// The `config` fuzz target's property that an accepted config plans only unit quaternions:
/// `q = [0, 0, 1e200, 1e200]` was accepted and planned as the zero quaternion (the squared norm
/// overflowed).
#[test]
fn huge_quaternion_is_its_rotation() {
    let p = PoseConfig {
        p: [0.0; 3],
        rpy_deg: None,
        q: Some([0.0, 0.0, 1e200, 1e200]),
    };
    let rotation = p.to_iso().expect("a finite, non-zero quaternion").rotation;
    assert!((rotation.coords.norm() - 1.0).abs() < 1e-12, "{rotation:?}");
    assert!((rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let tiny = PoseConfig {
        q: Some([1e-10, 0.0, 0.0, 0.0]),
        ..p
    };
    assert!(tiny.to_iso().is_err());
}

mod rosbridge {
    use super::*;

    const BOTH: RobotParts = RobotParts {
        base: true,
        arm: true,
    };

    fn section(text: &str) -> RosbridgeConfig {
        toml::from_str(text).expect("parses")
    }

    fn issues(c: &RosbridgeConfig, unit: &str, parts: RobotParts) -> Issues {
        RobotPlan::new(unit, parts, c).expect_err("invalid")
    }

    fn fields(e: &Issues) -> Vec<String> {
        e.0.iter()
            .map(|i| match i.path.0.last() {
                Some(PathStep::Key(k)) => k.clone(),
                _ => String::new(),
            })
            .collect()
    }

    #[test]
    fn defaults_and_derived_values() {
        let c =
            section("url = \"ws://10.0.0.2:9090\"\nros_version = 1\ncmd_vel_topic = \"/cmd_vel\"");
        assert_eq!(c.feedback_timeout_s, 0.5);
        assert_eq!((c.throttle_ms, c.publish_rate_hz), (0, 50.0));
        assert_eq!(c.cmd_vel_type, crate::config::CmdVelType::Twist);
        assert_eq!(c.localise_from, crate::config::LocaliseFrom::PoseTopic);
        assert_eq!((c.reconnect_min_s, c.reconnect_max_s), (0.25, 5.0));
        let parts = RobotParts {
            base: true,
            arm: false,
        };
        let plan = RobotPlan::new("husky", parts, &c).expect("valid");
        assert_eq!(plan.mount_frame, "husky_arm_mount");
        assert_eq!(
            plan.publish_rate_hz, 50.0,
            "50 Hz unless set, whatever the control rate"
        );
        assert_eq!((plan.ca_file.as_ref(), plan.odometry_anchor), (None, None));
        assert!(toml::from_str::<RosbridgeConfig>("url = \"ws://h:1\"\nros_version = 3").is_err());
        assert!(
            toml::from_str::<RosbridgeConfig>(
                "url = \"ws://h:1\"\nros_version = 1\ncmd_vel = \"/c\""
            )
            .is_err(),
            "unknown fields are refused"
        );
    }

    #[test]
    fn missing_topics_name_unit_and_field() {
        let c = section("url = \"ws://10.0.0.2:9090\"\nros_version = 2");
        let err = issues(&c, "husky", BOTH);
        assert_eq!(
            fields(&err),
            ["cmd_vel_topic", "ee_target_topic", "ee_pose_topic"]
        );
        assert!(err.0.iter().all(|i| i.unit.as_deref() == Some("husky")));
        let text = err.to_string();
        assert!(
            text.contains("unit `husky`: rosbridge.cmd_vel_topic: required: the unit has a base"),
            "{text}"
        );
        assert!(
            text.contains("rosbridge.ee_pose_topic: required: the unit has an arm"),
            "{text}"
        );
    }

    #[test]
    fn refuses_bad_values() {
        let c = section(
            r#"
url = "http://10.0.0.2:9090"
ros_version = 1
cmd_vel_topic = "/cmd vel"
ee_target_topic = "/ee"
ee_pose_topic = "/ee"
mount_frame = ""
feedback_timeout_s = 0.2
throttle_ms = 300
publish_rate_hz = 0
reconnect_min_s = 2
reconnect_max_s = 1
"#,
        );
        let err = issues(&c, "dingo", BOTH);
        assert_eq!(
            fields(&err),
            [
                "url",
                "cmd_vel_topic",
                "ee_pose_topic",
                "mount_frame",
                "throttle_ms",
                "publish_rate_hz",
                "reconnect_max_s"
            ],
            "{err}"
        );
        let parts = RobotParts {
            base: false,
            arm: false,
        };
        let wss = section("url = \"wss://h:9090\"\nros_version = 1");
        assert!(
            RobotPlan::new("u", parts, &wss).is_ok(),
            "wss:// is dialled with TLS"
        );
        let nan = section("url = \"ws://h:9090\"\nros_version = 1\nfeedback_timeout_s = nan");
        assert_eq!(fields(&issues(&nan, "u", parts))[0], "feedback_timeout_s");
        let no_rate = section("url = \"ws://h:9090\"\nros_version = 1\npublish_rate_hz = nan");
        let e = RobotPlan::new("u", parts, &no_rate).expect_err("no rate");
        assert_eq!(fields(&e), ["publish_rate_hz"]);
    }

    #[test]
    fn twist_stamped_needs_a_frame_and_a_ca_file_needs_wss() {
        let base = RobotParts {
            base: true,
            arm: false,
        };
        let head = "url = \"ws://h:9090\"\nros_version = 2\ncmd_vel_topic = \"/cmd_vel\"\n";
        let no_frame = section(&format!("{head}cmd_vel_type = \"twist_stamped\""));
        let e = issues(&no_frame, "u", base);
        assert_eq!(fields(&e), ["cmd_vel_frame"]);
        assert!(
            e.to_string()
                .contains("required with cmd_vel_type = \"twist_stamped\""),
            "{e}"
        );
        let framed = section(&format!(
            "{head}cmd_vel_type = \"twist_stamped\"\ncmd_vel_frame = \"base_link\""
        ));
        assert!(RobotPlan::new("u", base, &framed).is_ok());
        let stray = section(&format!("{head}cmd_vel_frame = \"base_link\""));
        assert_eq!(fields(&issues(&stray, "u", base)), ["cmd_vel_frame"]);
        let plain_ca = section(&format!("{head}ca_file = \"ca.pem\""));
        let e = issues(&plain_ca, "u", base);
        assert!(e.to_string().contains("only used with a wss://"), "{e}");
        let missing_ca = section(
            "url = \"wss://h:9090\"\nros_version = 2\ncmd_vel_topic = \"/c\"\nca_file = \"/nonexistent/ca.pem\"",
        );
        let e = issues(&missing_ca, "u", base);
        assert!(
            e.to_string()
                .contains("cannot read CA file /nonexistent/ca.pem"),
            "{e}"
        );
    }

    #[test]
    fn odometry_localisation_needs_a_topic_and_a_start_pose() {
        let base = RobotParts {
            base: true,
            arm: false,
        };
        let head = "url = \"ws://h:9090\"\nros_version = 1\ncmd_vel_topic = \"/cmd_vel\"\n";
        let bare = section(&format!("{head}localise_from = \"odometry\""));
        let e = issues(&bare, "dingo", base);
        assert_eq!(fields(&e), ["odom_topic", "odom_start"], "{e}");
        let ok = section(&format!(
            "{head}localise_from = \"odometry\"\nodom_topic = \"/odom\"\nodom_start = {{ p = [1, 2, 0], rpy_deg = [0, 0, 90] }}"
        ));
        let plan = RobotPlan::new("dingo", base, &ok).expect("valid");
        let anchor = plan.odometry_anchor.expect("anchored");
        assert!((anchor.world_from_start.translation.vector.x - 1.0).abs() < 1e-12);
        let stray = section(&format!("{head}odom_start = {{ p = [0, 0, 0] }}"));
        assert_eq!(fields(&issues(&stray, "dingo", base)), ["odom_start"]);
        let arm = RobotParts {
            base: false,
            arm: true,
        };
        let no_base = section(
            "url = \"ws://h:9090\"\nros_version = 1\nee_target_topic = \"/t\"\nee_pose_topic = \"/p\"\nlocalise_from = \"odometry\"",
        );
        assert_eq!(fields(&issues(&no_base, "arm1", arm)), ["localise_from"]);
    }

    #[test]
    fn topics_for_absent_parts_are_refused() {
        let c = section(
            "url = \"ws://h:9090\"\nros_version = 1\ncmd_vel_topic = \"/cmd_vel\"\nee_target_topic = \"/t\"\nee_pose_topic = \"/p\"",
        );
        let arm_only = RobotParts {
            base: false,
            arm: true,
        };
        let err = issues(&c, "arm1", arm_only);
        assert_eq!(err.0.len(), 1);
        let odom = section(
            "url = \"ws://h:9090\"\nros_version = 1\nodom_topic = \"/odom\"\npose_topic = \"/p\"",
        );
        let fixed = issues(&odom, "arm1", arm_only).to_string();
        assert!(
            fixed.contains("rosbridge.odom_topic: the unit has no base")
                && fixed.contains("rosbridge.pose_topic"),
            "{fixed}"
        );
        assert_eq!(
            err.0[0].to_string(),
            "unit `arm1`: rosbridge.cmd_vel_topic: the unit has no base; remove this topic"
        );
    }
}

#[test]
fn gripper_sections_are_checked_for_their_back_end() {
    // A simulated arm takes the simulator's keys only; the error names file, line and key.
    let sim = TWO_FIXED.replacen(
        "reach = { max_radius = 0.8 }\n",
        "reach = { max_radius = 0.8 }\n[unit.arm.gripper]\nclose_time_s = 0\ntopic = \"/g\"\n",
        1,
    );
    let e = refusal(&sim);
    assert!(
        e.contains("t.toml:8: unit `left`: arm.gripper.close_time_s"),
        "{e}"
    );
    assert!(
        e.contains("t.toml:9: unit `left`: arm.gripper.topic") && e.contains("rosbridge"),
        "{e}"
    );
    let ok = TWO_FIXED.replacen(
        "reach = { max_radius = 0.8 }\n",
        "reach = { max_radius = 0.8 }\n[unit.arm.gripper]\nstart_closed = true\n",
        1,
    );
    let plan = from_text(&ok, Path::new("t.toml")).expect("valid");
    assert!(plan.system.arms[0].gripper && !plan.system.arms[1].gripper);
    let sim = plan.backends.simulator.expect("simulated");
    assert_eq!(
        sim.arms[0].gripper,
        Some(SimGripperSetup {
            close_time_s: 0.5,
            start_closed: true
        })
    );

    // A rosbridge arm needs a topic; its keys are checked against each other.
    let ros = |gripper: &str| {
        format!(
            "[[unit]]\nid = \"a\"\n[unit.arm]\nworld_from_mount = {{ p = [0, 0.5, 0] }}\n\
             reach = {{ max_radius = 0.8 }}\n[unit.arm.gripper]\n{gripper}\n\
             [unit.rosbridge]\nurl = \"ws://h:9090\"\nros_version = 2\n\
             ee_target_topic = \"/t\"\nee_pose_topic = \"/p\"\n\
             [localisation]\nsource = \"ros\"\n{}",
            &TWO_FIXED[TWO_FIXED.find("[[unit]]\nid = \"right\"").unwrap_or(0)..]
        )
    };
    let e = refusal(&ros("close_time_s = 1"));
    assert!(
        e.contains("arm.gripper.topic") && e.contains("required"),
        "{e}"
    );
    assert!(
        e.contains("arm.gripper.close_time_s") && e.contains("simulated"),
        "{e}"
    );
    let e = refusal(&ros("topic = \"/p\"\ntype = \"bool\"\nmax_effort = 3"));
    assert!(e.contains("is also rosbridge `ee_pose_topic`"), "{e}");
    assert!(e.contains("arm.gripper.max_effort"), "{e}");
    let e = refusal(&ros("topic = \"/g\"\nopen_m = 0.01\nclosed_m = 0.02"));
    assert!(
        e.contains("arm.gripper.open_m") && e.contains("greater than closed_m"),
        "{e}"
    );
    let e = refusal(&ros("topic = \"/g\"\nstate_type = \"bool\""));
    assert!(
        e.contains("arm.gripper.state_type") && e.contains("state_topic"),
        "{e}"
    );
    let plan = from_text(
        &ros("topic = \"/g\"\ntype = \"gripper_command\"\nstate_topic = \"/s\""),
        Path::new("t.toml"),
    )
    .expect("valid");
    let g = plan.backends.robots[0].gripper.clone().expect("gripper");
    assert_eq!((g.open_m, g.closed_m, g.max_effort), (0.08, 0.0, 20.0));
    assert_eq!(g.state_type, GripperStateType::Float64);
    assert!((g.closed_below_m - 0.008).abs() < 1e-12 && (g.open_above_m - 0.072).abs() < 1e-12);
}
