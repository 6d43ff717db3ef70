//! What the bridge sends, into the shared state: feedback messages are parsed, checked and
//! recorded (or their rejection noted), and the bridge's own errors and warnings are kept.

use super::Feed;
use super::spec::TopicId;
use super::state::{GripperReading, TopicStatus, lock};
use super::task::Task;
use crate::backend::Odometry;
use crate::config::GripperStateType;
use crate::control::Stamped;
use crate::geometry::Iso;
use crate::ros::protocol::{self, Incoming};
use serde_json::Value;
use std::sync::Arc;
use tracing::{debug, warn};

impl Task {
    /// Handles one text frame from the bridge, received at `now`.
    pub(super) fn on_text(&self, text: &str, now: f64) {
        let unit = &self.spec.unit;
        match protocol::parse_incoming(text) {
            Ok(Incoming::Publish { topic, msg }) => self.on_publish(&topic, &msg, now),
            Ok(Incoming::ServiceResponse { id, result, values }) => {
                self.on_service_response(id.as_deref(), result, &values, now)
            }
            Ok(Incoming::Status { level, id, msg }) => {
                let refused = id.as_deref().and_then(|i| self.announced(i));
                if let (Some(topic), "error") = (refused, level.as_str()) {
                    let what = if topic.advertised() {
                        "advertisement"
                    } else {
                        "subscription"
                    };
                    let name = self.spec.topic_name(topic).unwrap_or_default();
                    self.fail(
                        topic,
                        format!("{name}: the bridge refused the {what}: {msg}"),
                        now,
                    );
                } else if level == "error" || level == "warning" {
                    let id = id.map(|i| format!(" (op {i})")).unwrap_or_default();
                    self.note_bridge(format!("{level}: {msg}{id}"), now);
                } else {
                    debug!(unit = %unit, id = ?id, "rosbridge {level}: {msg}");
                }
            }
            Ok(Incoming::Other { op }) => debug!(unit = %unit, "ignoring a `{op}` op"),
            Err(e) => self.note_bridge(format!("undecodable frame: {e}"), now),
        }
    }

    /// The topic an advertise or subscribe op id names.
    fn announced(&self, id: &str) -> Option<TopicId> {
        let unit = &self.spec.unit;
        let topic = ["advertise", "subscribe"].iter().find_map(|op| {
            id.strip_prefix(op)?
                .strip_prefix(':')?
                .strip_prefix(unit.as_str())?
                .strip_prefix(':')
        })?;
        self.topic_named(topic)
    }

    /// The topic this connection uses under `name`.
    fn topic_named(&self, name: &str) -> Option<TopicId> {
        TopicId::ALL
            .into_iter()
            .find(|id| self.spec.topic_name(*id) == Some(name))
    }

    /// rosapi's answer to a type query: the topic is verified, or fails with the reason.
    fn on_service_response(&self, id: Option<&str>, result: bool, values: &Value, now: f64) {
        let spec = &self.spec;
        let Some(topic) = id
            .and_then(|i| spec.queried(i))
            .and_then(|t| self.topic_named(t))
        else {
            debug!(unit = %spec.unit, "ignoring a service response (id {id:?})");
            return;
        };
        let name = spec.topic_name(topic).unwrap_or_default();
        let expected = spec.topic_type(topic);
        let actual = values.get("type").and_then(Value::as_str);
        let actual = match (result, actual) {
            (true, Some(actual)) => actual,
            _ => {
                // rosapi is missing or failed: take the types on trust, and say so.
                let why = match values {
                    Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                let mut state = lock(&self.state);
                state.topics[topic.index()].status = TopicStatus::Unverified;
                if state.types_unverified.is_none() {
                    let text = format!("topic types not verified: rosapi answered {why}");
                    warn!(unit = %spec.unit, "rosbridge at {}: {text}", spec.url);
                    state.types_unverified = Some(Arc::from(text));
                }
                return;
            }
        };
        if actual == expected {
            lock(&self.state).topics[topic.index()].status = TopicStatus::Verified;
        } else if actual.is_empty() && !topic.advertised() {
            lock(&self.state).topics[topic.index()].status = TopicStatus::NoPublisher;
        } else if actual.is_empty() {
            self.fail(
                topic,
                format!(
                    "{name}: the bridge did not advertise it (unknown type {expected}? a ROS {} \
                     bridge drops types it cannot load)",
                    u8::from(spec.version)
                ),
                now,
            );
        } else {
            let hint = if actual.replace("/msg/", "/") == expected.replace("/msg/", "/") {
                " (is ros_version right?)"
            } else {
                ""
            };
            self.fail(
                topic,
                format!(
                    "{name}: topic type mismatch: expected {expected}, the bridge has {actual}{hint}"
                ),
                now,
            );
        }
    }

    /// Marks `topic` failed for `reason` (logged when it changes) and schedules its next
    /// announcement with backoff.
    fn fail(&self, topic: TopicId, reason: String, now: f64) {
        let max = self.spec.reconnect_max_s;
        let mut state = lock(&self.state);
        let t = &mut state.topics[topic.index()];
        let same = matches!(&t.status, TopicStatus::Failed { reason: r, .. } if **r == *reason);
        if !same {
            warn!(unit = %self.spec.unit, "rosbridge at {}: {reason}", self.spec.url);
        }
        t.status = TopicStatus::Failed {
            reason: Arc::from(reason),
            retry_at: now + t.backoff,
        };
        t.backoff = (t.backoff * 2.0).min(max);
    }

    /// Records a problem the bridge reported or caused; logs it when it differs from the last.
    fn note_bridge(&self, text: String, now: f64) {
        let mut state = lock(&self.state);
        match &mut state.bridge_status {
            Some((at, s)) if **s == *text => *at = now,
            status => {
                warn!(unit = %self.spec.unit, "rosbridge at {}: {text}", self.spec.url);
                *status = Some((now, Arc::from(text)));
            }
        }
    }

    fn on_publish(&self, topic: &str, msg: &Value, now: f64) {
        let spec = &self.spec;
        let feed = Feed::ALL
            .into_iter()
            .find(|f| spec.topic(*f) == Some(topic));
        let Some(feed) = feed else {
            debug!(unit = %spec.unit, "ignoring a message on unsubscribed topic {topic}");
            return;
        };
        let mut state = lock(&self.state);
        let stamped = |pose| Stamped { pose, stamp: now };
        let logged = match feed {
            Feed::EePose => state.ee.update(self.parse_ee(msg), now, stamped),
            Feed::Pose => {
                let parsed = protocol::parse_pose_stamped(msg).map_err(|e| e.to_string());
                state.pose.update(parsed, now, |m| stamped(m.pose))
            }
            Feed::Gripper => {
                let bool_state = spec
                    .gripper
                    .as_ref()
                    .is_some_and(|g| g.state_type == GripperStateType::Bool);
                let parsed = if bool_state {
                    protocol::parse_bool(msg).map(GripperReading::Closed)
                } else {
                    protocol::parse_float64(msg).map(GripperReading::Opening)
                };
                state
                    .gripper
                    .update(parsed.map_err(|e| e.to_string()), now, |r| r)
            }
            Feed::Odometry => {
                let parsed = protocol::parse_odometry(msg).map_err(|e| e.to_string());
                if let (Ok(m), Some(anchor)) = (&parsed, &spec.odometry_anchor) {
                    // The first message is the base at its start pose; after that it moves as
                    // its odometry says.
                    let world_from_odom = *state
                        .odom_anchor
                        .get_or_insert_with(|| anchor.world_from_start * m.pose.inverse());
                    state.odom_pose =
                        Some(stamped(world_from_odom * m.pose * anchor.base_from_body));
                    state.odom_raw = Some(m.pose);
                }
                state.odom.update(parsed, now, |m| Odometry {
                    velocity: m.velocity,
                    stamp: now,
                })
            }
        };
        if let Some(reason) = logged {
            warn!(unit = %spec.unit, "rejected a {} message on {topic}: {reason}", feed.label());
        }
    }

    /// An EE pose must be in the mount frame (an empty frame_id is taken as the mount frame).
    fn parse_ee(&self, msg: &Value) -> Result<Iso, String> {
        let m = protocol::parse_pose_stamped(msg).map_err(|e| e.to_string())?;
        let frame = m.frame_id.trim_start_matches('/');
        if !frame.is_empty() && frame != self.spec.mount_frame.trim_start_matches('/') {
            return Err(format!(
                "frame_id `{}`, expected `{}`",
                m.frame_id, self.spec.mount_frame
            ));
        }
        Ok(m.pose)
    }
}
