//! What the fuzz targets share: the properties of a config load (both config targets) and of
//! a rosbridge frame (both rosbridge targets), edge-value edits of JSON, and a tolerant
//! comparison of JSON values.

use arbitrary::{Result, Unstructured};
use coop_teleop::config::{self, ConfigError, Drive, LocalisationPlan, Plan};
use coop_teleop::fuzzing::{
    ROSBRIDGE_MAX_INCOMING_BYTES, rosbridge_incoming, rosbridge_odometry, rosbridge_pose_stamped,
};
use coop_teleop::geometry::Iso;
use coop_teleop::system::Mount;
use serde_json::{Map, Value};
use std::path::Path;

/// Numbers at the edges of what a validation must catch: zeros, subnormals, 1e154 (whose
/// square overflows), the largest doubles, integer limits. (nan and ±inf are added where the
/// format has them: TOML does, JSON does not.)
pub const EDGE_NUMBERS: [&str; 26] = [
    "0",
    "-0.0",
    "1",
    "-1",
    "0.5",
    "2",
    "1e-9",
    "1e-12",
    "5e-324",
    "1e-320",
    "1e154",
    "-1e154",
    "1e200",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967295",
    "4294967296",
    "65535",
    "65536",
    "255",
    "256",
    "1000",
    "1000.0000001",
];

/// Decodes one rosbridge frame as the adapter does and checks what must hold: a frame over the
/// size limit is refused; a `publish` carries an object; an accepted PoseStamped or Odometry
/// has a finite position and a unit quaternion (the controller composes poses as rigid
/// transforms), an accepted odometry velocity is finite; every error has a text.
pub fn check_rosbridge(text: &str) {
    match rosbridge_incoming(text) {
        Ok(op) => {
            assert!(
                text.len() <= ROSBRIDGE_MAX_INCOMING_BYTES,
                "a frame over the limit"
            );
            if let Some((_topic, msg)) = op {
                assert!(msg.is_object(), "publish of {msg}");
                match rosbridge_pose_stamped(&msg) {
                    Ok((_frame, pose)) => valid_pose(&pose, "PoseStamped", text),
                    Err(e) => assert!(!e.is_empty()),
                }
                match rosbridge_odometry(&msg) {
                    Ok((pose, v)) => {
                        valid_pose(&pose, "Odometry", text);
                        let v = [v.forward, v.lateral, v.yaw_rate];
                        assert!(v.iter().all(|x| x.is_finite()), "velocity {v:?} of {text}");
                    }
                    Err(e) => assert!(!e.is_empty()),
                }
            }
        }
        Err(e) => assert!(!e.is_empty()),
    }
}

/// A pose the controller can use: finite position, unit quaternion (`text`: the frame).
fn valid_pose(pose: &Iso, what: &str, text: &str) {
    let t = pose.translation.vector;
    assert!(
        t.iter().all(|x| x.is_finite()),
        "{what} position {t:?} of {text}"
    );
    let q = pose.rotation.coords;
    assert!(
        q.iter().all(|x| x.is_finite()) && (q.norm() - 1.0).abs() < 1e-9,
        "{what} orientation {q:?} (norm {}) is not a unit quaternion: {text}",
        q.norm()
    );
}

/// One edit of a JSON value chosen by `u`: a value anywhere in it (numbers most often)
/// replaced by an edge number, any `f64` or `i64`, another type, or a copy of another of its
/// values; or a key removed.
pub fn edit_json(value: &mut Value, u: &mut Unstructured<'_>) -> Result<()> {
    let mut paths = Vec::new();
    collect_paths(value, &mut Vec::new(), &mut paths);
    let numbers: Vec<&Vec<Step>> = paths
        .iter()
        .filter(|p| at(value, p).is_some_and(Value::is_number))
        .collect();
    let path = match (u.ratio(3, 4)?, numbers.is_empty()) {
        (true, false) => numbers[u.choose_index(numbers.len())?].clone(),
        _ => paths[u.choose_index(paths.len())?].clone(),
    };
    let other = paths[u.choose_index(paths.len())?].clone();
    let copy = at(value, &other).cloned().unwrap_or(Value::Null);
    let new = match u.int_in_range(0..=9)? {
        0..=4 => serde_json::from_str(EDGE_NUMBERS[u.choose_index(EDGE_NUMBERS.len())?])
            .unwrap_or(Value::Null),
        5 => Value::from(u.arbitrary::<f64>()?),
        6 => Value::from(u.arbitrary::<i64>()?),
        7 => [
            Value::Null,
            Value::Bool(true),
            Value::from("1"),
            Value::Array(Vec::new()),
            Value::Object(Map::new()),
        ][u.choose_index(5)?]
        .clone(),
        8 => copy,
        _ => {
            if let Some((Step::Key(k), parent)) = path.split_last()
                && let Some(Value::Object(m)) = at_mut(value, parent)
            {
                m.shift_remove(k);
            }
            return Ok(());
        }
    };
    if let Some(slot) = at_mut(value, &path) {
        *slot = new;
    }
    Ok(())
}

/// One step into a JSON value.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

fn collect_paths(v: &Value, here: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(here.clone());
    let children: Vec<(Step, &Value)> = match v {
        Value::Object(m) => m.iter().map(|(k, v)| (Step::Key(k.clone()), v)).collect(),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, v)| (Step::Index(i), v))
            .collect(),
        _ => Vec::new(),
    };
    for (step, child) in children {
        here.push(step);
        collect_paths(child, here, out);
        here.pop();
    }
}

fn at<'a>(v: &'a Value, path: &[Step]) -> Option<&'a Value> {
    path.iter().try_fold(v, |v, step| match step {
        Step::Key(k) => v.get(k),
        Step::Index(i) => v.get(i),
    })
}

fn at_mut<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, step| match step {
        Step::Key(k) => v.get_mut(k),
        Step::Index(i) => v.get_mut(i),
    })
}

/// Loads config `text` as `file` and checks what must hold of the result: an error names the
/// file, and each of its lines is a line of the text; a plan holds only finite numbers and
/// every cross-reference in it resolves, and every pose in it is a rigid transform (a unit
/// quaternion: the controller composes them).
pub fn check_config(text: &str, file: &Path) {
    match config::from_text(text, file) {
        Ok(plan) => check_plan(&plan),
        Err(e) => check_error(&e, text, file),
    }
}

fn check_error(e: &ConfigError, text: &str, file: &Path) {
    let shown = e.to_string();
    let name = file.display().to_string();
    assert!(
        shown.contains(&name),
        "error without the file name: {shown}"
    );
    let last_line = text.lines().count() + 1;
    match e {
        ConfigError::Parse { line, message, .. } => {
            assert!((1..=last_line).contains(line), "line {line}: {shown}");
            assert!(!message.trim().is_empty(), "empty parse message: {shown}");
        }
        ConfigError::Invalid { issues, .. } => {
            assert!(!issues.is_empty(), "invalid without an issue: {shown}");
            for (line, issue) in issues {
                assert!(
                    line.is_none_or(|l| (1..=last_line).contains(&l)),
                    "line {line:?} of {last_line}: {issue}"
                );
                assert!(!issue.message.trim().is_empty(), "empty issue: {shown}");
            }
        }
        ConfigError::Io { .. } => panic!("from_text read a file: {shown}"),
    }
}

fn check_plan(plan: &Plan) {
    let debug = format!("{plan:?}");
    if let Some(word) = non_finite(&debug) {
        panic!("an accepted config planned a {word}: {debug}");
    }
    let system = &plan.system;
    let b = &plan.backends;
    let mut poses: Vec<&Iso> = system.bases.iter().map(|b| &b.base_from_body).collect();
    poses.extend(system.arms.iter().map(|a| match &a.mount {
        Mount::OnBase {
            base_from_mount: p, ..
        }
        | Mount::Fixed {
            world_from_mount: p,
        } => p,
    }));
    if let Some(sim) = &b.simulator {
        poses.extend(sim.bases.iter().map(|s| &s.world_from_base));
        poses.extend(sim.arms.iter().map(|s| &s.mount_from_ee));
    }
    for pose in poses {
        let norm = pose.rotation.coords.norm();
        assert!(
            (norm - 1.0).abs() < 1e-9,
            "an accepted config planned {pose:?} (|q| = {norm})"
        );
    }
    assert!(
        system.arms.len() >= 2,
        "a plan with {} arms",
        system.arms.len()
    );
    assert_eq!(b.bases.len(), system.bases.len());
    assert_eq!(b.arms.len(), system.arms.len());
    let robots = b.robots.len();
    for drive in b.bases.iter().chain(&b.arms) {
        if let Drive::Robot(r) = drive {
            assert!(*r < robots, "drive by robot {r} of {robots}");
        }
    }
    match &b.localisation {
        LocalisationPlan::Ros(by) => {
            assert_eq!(by.len(), system.bases.len());
            assert!(by.iter().all(|r| *r < robots), "pose topics of {by:?}");
        }
        LocalisationPlan::NatNet(n) => assert_eq!(n.bodies.len(), system.bases.len()),
        LocalisationPlan::Simulator => assert!(b.simulator.is_some(), "no simulator to localise"),
    }
}

/// The first `NaN`, `inf` or `-inf` in Rust `Debug` text, outside string and char literals.
pub fn non_finite(debug: &str) -> Option<&'static str> {
    let mut chars = debug.char_indices().peekable();
    let mut word_start: Option<usize> = None;
    let check = |start: Option<usize>, end: usize| match start.map(|s| &debug[s..end]) {
        Some("NaN") => Some("NaN"),
        Some("inf") => Some("infinity"),
        _ => None,
    };
    while let Some((i, c)) = chars.next() {
        if c.is_alphanumeric() || c == '_' {
            word_start.get_or_insert(i);
            continue;
        }
        if let Some(found) = check(word_start.take(), i) {
            return Some(found);
        }
        if c == '"' {
            // Skip the literal, escapes included.
            while let Some((_, c)) = chars.next() {
                match c {
                    '\\' => {
                        chars.next();
                    }
                    '"' => break,
                    _ => {}
                }
            }
        } else if c == '\'' {
            // A char literal: 'x' or '\x'.
            if let Some((_, '\\')) = chars.next() {
                chars.next();
            }
            chars.next();
        }
    }
    check(word_start, debug.len())
}

/// `a` and `b` are the same JSON but for floats a few ulps apart.
pub fn json_close(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            match (x.as_f64(), y.as_f64()) {
                (Some(x), Some(y)) => ulps_apart(x, y) <= 4,
                _ => false,
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| json_close(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|((kx, vx), (ky, vy))| kx == ky && json_close(vx, vy))
        }
        _ => a == b,
    }
}

/// How many representable doubles lie between `x` and `y` (`u64::MAX` across a sign change).
fn ulps_apart(x: f64, y: f64) -> u64 {
    if x == y {
        0
    } else if x.is_sign_negative() != y.is_sign_negative() {
        u64::MAX
    } else {
        x.to_bits().abs_diff(y.to_bits())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_non_finite_numbers_outside_strings() {
        assert_eq!(non_finite("A { x: 1.0, y: NaN }"), Some("NaN"));
        assert_eq!(non_finite("[-inf, 0.0]"), Some("infinity"));
        assert_eq!(non_finite("x: inf"), Some("infinity"));
        assert_eq!(
            non_finite(r#"A { name: "NaN inf \" inf", c: '"', info: 1e300 }"#),
            None
        );
        assert_eq!(non_finite("Infinite { inform: 2.5s }"), None);
    }

    #[test]
    fn close_json_tolerates_ulps_only() {
        let a = serde_json::json!({"t": 0.1, "v": [1, "x"]});
        let b = serde_json::json!({"t": f64::from_bits(0.1f64.to_bits() + 1), "v": [1, "x"]});
        assert!(json_close(&a, &b));
        assert!(!json_close(
            &a,
            &serde_json::json!({"t": 0.2, "v": [1, "x"]})
        ));
        assert!(!json_close(
            &a,
            &serde_json::json!({"v": [1, "x"], "t": 0.1})
        ));
    }
}
