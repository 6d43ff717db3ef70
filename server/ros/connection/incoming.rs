//! What the bridge sends, into the shared state: feedback messages are parsed, checked and
//! recorded (or their rejection noted), and the bridge's own errors and warnings are kept.

use super::Feed;
use super::state::lock;
use super::task::Task;
use crate::backend::Odometry;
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
            Ok(Incoming::Status { level, id, msg }) => {
                if level == "error" || level == "warning" {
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
        let feed = [Feed::EePose, Feed::Odometry, Feed::Pose]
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
            Feed::Odometry => {
                let parsed = protocol::parse_odometry(msg).map_err(|e| e.to_string());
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
