//! What one connection serves ([`Spec`], resolved once from the unit's config), the feedback
//! streams a link can depend on ([`Feed`]), and the rosbridge ops a session sends: advertise and
//! subscribe, publish, unsubscribe and unadvertise.

use crate::geometry::{BaseVelocity, Iso};
use crate::ros::protocol::{self, MsgType, RosTime};
use crate::ros::{RobotParts, RosVersion, RosbridgeConfig};
use serde_json::Value;
use std::sync::Arc;
use std::time::Duration;

/// Commands older than this, seconds (or 3 publish periods if longer), are stale.
pub(super) const STALE_MIN_S: f64 = 0.25;

/// Subscriptions keep only the latest message at the bridge.
const QUEUE_LENGTH: u32 = 1;

/// What one connection serves, resolved once from the unit's config.
#[derive(Clone, Debug)]
pub(crate) struct Spec {
    /// Unit id.
    pub unit: String,
    /// Bridge URL.
    pub url: String,
    /// ROS version of the bridge.
    pub version: RosVersion,
    /// Base command topic (geometry_msgs/Twist), when the unit has a base.
    pub cmd_vel_topic: Option<String>,
    /// EE target topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_target_topic: Option<String>,
    /// EE feedback topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_pose_topic: Option<String>,
    /// Odometry topic (nav_msgs/Odometry), optional.
    pub odom_topic: Option<String>,
    /// World-frame localisation topic (geometry_msgs/PoseStamped), optional.
    pub pose_topic: Option<String>,
    /// `frame_id` of EE targets and expected of EE feedback.
    pub mount_frame: String,
    /// Feedback older than this marks the link down, seconds.
    pub feedback_timeout_s: f64,
    /// Subscription throttle, milliseconds.
    pub throttle_ms: u32,
    /// Period of command publishing.
    pub publish_period: Duration,
    /// Age at which a command is stale, seconds.
    pub stale_s: f64,
    /// First reconnection wait, seconds.
    pub reconnect_min_s: f64,
    /// Longest reconnection wait, seconds.
    pub reconnect_max_s: f64,
    /// The link's sentences, written once here so the loop never formats them.
    pub(crate) texts: LinkTexts,
}

/// The fixed parts of a connection's link details, built with its [`Spec`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LinkTexts {
    /// The unit id.
    pub unit: Arc<str>,
    /// "connecting to URL".
    pub connecting: Arc<str>,
    /// "connected to URL".
    pub connected: Arc<str>,
    /// Per feed (indexed by [`Feed::index`]): "connected to URL, waiting for FEED on TOPIC".
    pub waiting: [Option<Arc<str>>; 3],
    /// Per feed: "no FEED on TOPIC for ".
    pub missing: [Option<Arc<str>>; 3],
}

impl LinkTexts {
    /// The texts of unit `unit` on bridge `url`, with the topic of each feed it subscribes.
    fn new(unit: &str, url: &str, topics: [Option<&str>; 3]) -> LinkTexts {
        let connected = format!("connected to {url}");
        let per_feed = |make: &dyn Fn(Feed, &str) -> String| {
            Feed::ALL.map(|f| topics[f.index()].map(|t| Arc::from(make(f, t))))
        };
        LinkTexts {
            unit: Arc::from(unit),
            connecting: Arc::from(format!("connecting to {url}")),
            waiting: per_feed(&|f, t| format!("{connected}, waiting for {} on {t}", f.label())),
            missing: per_feed(&|f, t| format!("no {} on {t} for ", f.label())),
            connected: Arc::from(connected),
        }
    }
}

impl Spec {
    /// Resolves a validated config section; topics for parts the unit lacks are dropped.
    pub(crate) fn new(
        unit_id: &str,
        parts: RobotParts,
        config: &RosbridgeConfig,
        publish_rate_hz: f64,
    ) -> Self {
        let period = 1.0 / publish_rate_hz;
        let ee_pose_topic = config.ee_pose_topic.clone().filter(|_| parts.arm);
        let feed_topics = [
            ee_pose_topic.as_deref(),
            config.odom_topic.as_deref(),
            config.pose_topic.as_deref(),
        ];
        Spec {
            texts: LinkTexts::new(unit_id, &config.url, feed_topics),
            unit: unit_id.to_string(),
            url: config.url.clone(),
            version: config.ros_version,
            cmd_vel_topic: config.cmd_vel_topic.clone().filter(|_| parts.base),
            ee_target_topic: config.ee_target_topic.clone().filter(|_| parts.arm),
            ee_pose_topic,
            odom_topic: config.odom_topic.clone(),
            pose_topic: config.pose_topic.clone(),
            mount_frame: config.mount_frame_for(unit_id),
            feedback_timeout_s: config.feedback_timeout_s,
            throttle_ms: config.throttle_ms,
            publish_period: Duration::from_secs_f64(period),
            stale_s: STALE_MIN_S.max(3.0 * period),
            reconnect_min_s: config.reconnect_min_s,
            reconnect_max_s: config.reconnect_max_s,
        }
    }

    pub(super) fn topic(&self, feed: Feed) -> Option<&str> {
        match feed {
            Feed::EePose => self.ee_pose_topic.as_deref(),
            Feed::Odometry => self.odom_topic.as_deref(),
            Feed::Pose => self.pose_topic.as_deref(),
        }
    }

    fn id(&self, op: &str, topic: &str) -> String {
        format!("{op}:{}:{topic}", self.unit)
    }

    /// The advertise and subscribe ops that open a session, in order.
    pub(crate) fn announce_ops(&self) -> Vec<Value> {
        let v = self.version;
        let mut ops = Vec::new();
        let advertised = [
            (&self.cmd_vel_topic, MsgType::Twist),
            (&self.ee_target_topic, MsgType::PoseStamped),
        ];
        for (topic, ty) in advertised {
            if let Some(t) = topic {
                ops.push(protocol::advertise(&self.id("advertise", t), t, ty.name(v)));
            }
        }
        for feed in [Feed::EePose, Feed::Odometry, Feed::Pose] {
            if let Some(t) = self.topic(feed) {
                ops.push(protocol::subscribe(
                    &self.id("subscribe", t),
                    t,
                    feed.msg_type().name(v),
                    self.throttle_ms,
                    QUEUE_LENGTH,
                ));
            }
        }
        ops
    }

    /// The unsubscribe and unadvertise ops that close a session.
    pub(super) fn farewell_ops(&self) -> Vec<Value> {
        let mut ops = Vec::new();
        for feed in [Feed::EePose, Feed::Odometry, Feed::Pose] {
            if let Some(t) = self.topic(feed) {
                ops.push(protocol::unsubscribe(&self.id("subscribe", t), t));
            }
        }
        for t in [&self.cmd_vel_topic, &self.ee_target_topic]
            .into_iter()
            .flatten()
        {
            ops.push(protocol::unadvertise(&self.id("advertise", t), t));
        }
        ops
    }

    pub(super) fn twist_op(&self, v: BaseVelocity) -> Option<Value> {
        let t = self.cmd_vel_topic.as_deref()?;
        Some(protocol::publish(
            &self.id("publish", t),
            t,
            protocol::twist(v),
        ))
    }

    pub(super) fn target_op(&self, mount_from_ee: &Iso) -> Option<Value> {
        let t = self.ee_target_topic.as_deref()?;
        let msg = protocol::pose_stamped(
            self.version,
            &self.mount_frame,
            RosTime::now(),
            mount_from_ee,
        );
        Some(protocol::publish(&self.id("publish", t), t, msg))
    }
}

/// A feedback stream the link can depend on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Feed {
    /// The arm's EE pose.
    EePose,
    /// The base's odometry.
    Odometry,
    /// The base's world-frame localisation.
    Pose,
}

impl Feed {
    /// Every feed, in [`Feed::index`] order.
    pub(super) const ALL: [Feed; 3] = [Feed::EePose, Feed::Odometry, Feed::Pose];

    /// Position in [`Feed::ALL`].
    pub(super) fn index(self) -> usize {
        match self {
            Feed::EePose => 0,
            Feed::Odometry => 1,
            Feed::Pose => 2,
        }
    }

    pub(super) fn label(self) -> &'static str {
        match self {
            Feed::EePose => "EE pose",
            Feed::Odometry => "odometry",
            Feed::Pose => "pose",
        }
    }

    fn msg_type(self) -> MsgType {
        match self {
            Feed::Odometry => MsgType::Odometry,
            Feed::EePose | Feed::Pose => MsgType::PoseStamped,
        }
    }
}
