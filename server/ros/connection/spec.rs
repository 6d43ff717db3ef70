//! What one connection serves ([`Spec`], resolved once from the unit's plan), the topics it uses
//! ([`TopicId`]) and the feedback streams a link can depend on ([`Feed`]), and the rosbridge
//! ops a session sends: advertise and subscribe, the rosapi type queries, publish, unsubscribe
//! and unadvertise.

use crate::config::{
    CmdVelType, GripperMsgType, GripperPlan, GripperStateType, OdometryAnchor, RobotPlan,
};
use crate::geometry::{BaseVelocity, Iso};
use crate::ros::RosVersion;
use crate::ros::protocol::{self, MsgType, RosTime};
use serde_json::Value;
use std::path::PathBuf;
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
    /// The CA file to trust besides the built-in roots, for a `wss://` bridge.
    pub ca_file: Option<PathBuf>,
    /// Base command topic (geometry_msgs/Twist or TwistStamped), when the unit has a base.
    pub cmd_vel_topic: Option<String>,
    /// The message type of `cmd_vel_topic`.
    pub cmd_vel_type: CmdVelType,
    /// `header.frame_id` of TwistStamped commands.
    pub cmd_vel_frame: String,
    /// EE target topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_target_topic: Option<String>,
    /// EE feedback topic (geometry_msgs/PoseStamped), when the unit has an arm.
    pub ee_pose_topic: Option<String>,
    /// Odometry topic (nav_msgs/Odometry), optional.
    pub odom_topic: Option<String>,
    /// World-frame localisation topic (geometry_msgs/PoseStamped), optional.
    pub pose_topic: Option<String>,
    /// With odometry localisation: how the odometry is anchored to the world.
    pub odometry_anchor: Option<OdometryAnchor>,
    /// The arm's gripper, when it has one.
    pub gripper: Option<GripperPlan>,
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
    pub waiting: [Option<Arc<str>>; Feed::COUNT],
    /// Per feed: "no FEED on TOPIC for ".
    pub missing: [Option<Arc<str>>; Feed::COUNT],
    /// Per topic (indexed by [`TopicId::index`]): "connected to URL, asking rosapi the type of
    /// TOPIC".
    pub checking: [Option<Arc<str>>; TopicId::COUNT],
}

impl LinkTexts {
    /// The texts of unit `unit` on bridge `url`, with the name of each topic it uses
    /// (indexed by [`TopicId::index`]).
    fn new(unit: &str, url: &str, topics: [Option<&str>; TopicId::COUNT]) -> LinkTexts {
        let connected = format!("connected to {url}");
        let per_feed = |make: &dyn Fn(Feed, &str) -> String| {
            Feed::ALL.map(|f| topics[TopicId::Feed(f).index()].map(|t| Arc::from(make(f, t))))
        };
        LinkTexts {
            unit: Arc::from(unit),
            connecting: Arc::from(format!("connecting to {url}")),
            waiting: per_feed(&|f, t| format!("{connected}, waiting for {} on {t}", f.label())),
            missing: per_feed(&|f, t| format!("no {} on {t} for ", f.label())),
            checking: topics.map(|t| {
                t.map(|t| Arc::from(format!("{connected}, asking rosapi the type of {t}")))
            }),
            connected: Arc::from(connected),
        }
    }
}

impl Spec {
    /// Resolves a robot's plan; topics for parts the unit lacks are dropped.
    pub(crate) fn new(plan: &RobotPlan) -> Self {
        let (unit_id, parts, config) = (&plan.unit_id, plan.parts, &plan.rosbridge);
        let period = 1.0 / plan.publish_rate_hz;
        let ee_pose_topic = config.ee_pose_topic.clone().filter(|_| parts.arm);
        let gripper = plan.gripper.clone().filter(|_| parts.arm);
        let topics = [
            config.cmd_vel_topic.as_deref().filter(|_| parts.base),
            config.ee_target_topic.as_deref().filter(|_| parts.arm),
            gripper.as_ref().map(|g| g.topic.as_str()),
            ee_pose_topic.as_deref(),
            config.odom_topic.as_deref(),
            config.pose_topic.as_deref(),
            gripper.as_ref().and_then(|g| g.state_topic.as_deref()),
        ];
        Spec {
            texts: LinkTexts::new(unit_id, &config.url, topics),
            unit: unit_id.to_string(),
            url: config.url.clone(),
            ca_file: plan.ca_file.clone(),
            version: config.ros_version,
            cmd_vel_topic: config.cmd_vel_topic.clone().filter(|_| parts.base),
            cmd_vel_type: config.cmd_vel_type,
            cmd_vel_frame: config.cmd_vel_frame.clone().unwrap_or_default(),
            ee_target_topic: config.ee_target_topic.clone().filter(|_| parts.arm),
            ee_pose_topic,
            odom_topic: config.odom_topic.clone(),
            pose_topic: config.pose_topic.clone(),
            odometry_anchor: plan.odometry_anchor.filter(|_| parts.base),
            gripper,
            mount_frame: plan.mount_frame.clone(),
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
            Feed::Gripper => self.gripper.as_ref()?.state_topic.as_deref(),
        }
    }

    /// The name of topic `id`, when this connection uses it.
    pub(super) fn topic_name(&self, id: TopicId) -> Option<&str> {
        match id {
            TopicId::CmdVel => self.cmd_vel_topic.as_deref(),
            TopicId::EeTarget => self.ee_target_topic.as_deref(),
            TopicId::Gripper => self.gripper.as_ref().map(|g| g.topic.as_str()),
            TopicId::Feed(f) => self.topic(f),
        }
    }

    /// The type the bridge must have for topic `id`.
    pub(super) fn topic_type(&self, id: TopicId) -> &'static str {
        let ty = match id {
            TopicId::CmdVel => match self.cmd_vel_type {
                CmdVelType::Twist => MsgType::Twist,
                CmdVelType::TwistStamped => MsgType::TwistStamped,
            },
            TopicId::EeTarget => MsgType::PoseStamped,
            TopicId::Gripper => match self.gripper.as_ref().map(|g| g.msg_type) {
                Some(GripperMsgType::Bool) => MsgType::Bool,
                Some(GripperMsgType::GripperCommand) => MsgType::GripperCommand,
                Some(GripperMsgType::Float64) | None => MsgType::Float64,
            },
            TopicId::Feed(Feed::Gripper) => match self.gripper.as_ref().map(|g| g.state_type) {
                Some(GripperStateType::Bool) => MsgType::Bool,
                Some(GripperStateType::Float64) | None => MsgType::Float64,
            },
            TopicId::Feed(f) => f.msg_type(),
        };
        ty.name(self.version)
    }

    /// The feed that localises the base: odometry when anchored, else the pose topic.
    pub(super) fn localisation_feed(&self) -> Feed {
        if self.odometry_anchor.is_some() {
            Feed::Odometry
        } else {
            Feed::Pose
        }
    }

    fn id(&self, op: &str, topic: &str) -> String {
        format!("{op}:{}:{topic}", self.unit)
    }

    /// The id of the rosapi type query of `topic`.
    pub(super) fn query_id(&self, topic: &str) -> String {
        self.id("topic_type", topic)
    }

    /// The topic a query id asks about.
    pub(super) fn queried<'a>(&self, id: &'a str) -> Option<&'a str> {
        id.strip_prefix("topic_type:")?
            .strip_prefix(self.unit.as_str())?
            .strip_prefix(':')
    }

    /// The op that announces topic `id` (advertise or subscribe), when it is used.
    pub(super) fn announce_op(&self, id: TopicId) -> Option<Value> {
        let t = self.topic_name(id)?;
        let ty = self.topic_type(id);
        Some(match id {
            TopicId::CmdVel | TopicId::EeTarget | TopicId::Gripper => {
                protocol::advertise(&self.id("advertise", t), t, ty)
            }
            TopicId::Feed(_) => protocol::subscribe(
                &self.id("subscribe", t),
                t,
                ty,
                self.throttle_ms,
                QUEUE_LENGTH,
            ),
        })
    }

    /// The op that withdraws topic `id` (unadvertise or unsubscribe), when it is used.
    pub(super) fn withdraw_op(&self, id: TopicId) -> Option<Value> {
        let t = self.topic_name(id)?;
        Some(match id {
            TopicId::CmdVel | TopicId::EeTarget | TopicId::Gripper => {
                protocol::unadvertise(&self.id("advertise", t), t)
            }
            TopicId::Feed(_) => protocol::unsubscribe(&self.id("subscribe", t), t),
        })
    }

    /// The rosapi query of topic `id`'s type, when it is used.
    pub(super) fn query_op(&self, id: TopicId) -> Option<Value> {
        let t = self.topic_name(id)?;
        Some(protocol::topic_type_query(&self.query_id(t), t))
    }

    /// The advertise and subscribe ops that open a session, in order, then the type queries.
    pub(crate) fn announce_ops(&self) -> Vec<Value> {
        let mut ops: Vec<Value> = TopicId::ALL
            .iter()
            .filter_map(|id| self.announce_op(*id))
            .collect();
        ops.extend(TopicId::ALL.iter().filter_map(|id| self.query_op(*id)));
        ops
    }

    /// The unsubscribe and unadvertise ops that close a session.
    pub(super) fn farewell_ops(&self) -> Vec<Value> {
        TopicId::ALL
            .iter()
            .rev()
            .filter_map(|id| self.withdraw_op(*id))
            .collect()
    }

    pub(super) fn twist_op(&self, v: BaseVelocity) -> Option<Value> {
        let t = self.cmd_vel_topic.as_deref()?;
        let msg = match self.cmd_vel_type {
            CmdVelType::Twist => protocol::twist(v),
            CmdVelType::TwistStamped => {
                protocol::twist_stamped(self.version, &self.cmd_vel_frame, RosTime::now(), v)
            }
        };
        Some(protocol::publish(&self.id("publish", t), t, msg))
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

    /// The gripper command (true = close) as the configured message, when there is a gripper.
    pub(super) fn gripper_op(&self, close: bool) -> Option<Value> {
        let g = self.gripper.as_ref()?;
        let opening = if close { g.closed_m } else { g.open_m };
        let msg = match g.msg_type {
            GripperMsgType::Float64 => protocol::float64(opening),
            GripperMsgType::Bool => protocol::bool_msg(close),
            GripperMsgType::GripperCommand => protocol::gripper_command(opening, g.max_effort),
        };
        Some(protocol::publish(
            &self.id("publish", &g.topic),
            &g.topic,
            msg,
        ))
    }
}

/// A topic a connection uses: one of its command topics or a feedback stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum TopicId {
    /// The base's velocity commands (advertised).
    CmdVel,
    /// The arm's EE targets (advertised).
    EeTarget,
    /// The gripper's commands (advertised).
    Gripper,
    /// A feedback stream (subscribed).
    Feed(Feed),
}

impl TopicId {
    /// Every topic, in [`TopicId::index`] order: advertised first, then subscribed.
    pub(super) const ALL: [TopicId; TopicId::COUNT] = [
        TopicId::CmdVel,
        TopicId::EeTarget,
        TopicId::Gripper,
        TopicId::Feed(Feed::EePose),
        TopicId::Feed(Feed::Odometry),
        TopicId::Feed(Feed::Pose),
        TopicId::Feed(Feed::Gripper),
    ];

    /// How many topics there are.
    pub(crate) const COUNT: usize = 7;

    /// Position in [`TopicId::ALL`].
    pub(super) fn index(self) -> usize {
        match self {
            TopicId::CmdVel => 0,
            TopicId::EeTarget => 1,
            TopicId::Gripper => 2,
            TopicId::Feed(f) => 3 + f.index(),
        }
    }

    /// Whether the console publishes on it.
    pub(super) fn advertised(self) -> bool {
        !matches!(self, TopicId::Feed(_))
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
    /// The gripper's state.
    Gripper,
}

impl Feed {
    /// Every feed, in [`Feed::index`] order.
    pub(super) const ALL: [Feed; Feed::COUNT] =
        [Feed::EePose, Feed::Odometry, Feed::Pose, Feed::Gripper];

    /// How many feeds there are.
    pub(crate) const COUNT: usize = 4;

    /// Position in [`Feed::ALL`].
    pub(super) fn index(self) -> usize {
        match self {
            Feed::EePose => 0,
            Feed::Odometry => 1,
            Feed::Pose => 2,
            Feed::Gripper => 3,
        }
    }

    pub(super) fn label(self) -> &'static str {
        match self {
            Feed::EePose => "EE pose",
            Feed::Odometry => "odometry",
            Feed::Pose => "pose",
            Feed::Gripper => "gripper state",
        }
    }

    fn msg_type(self) -> MsgType {
        match self {
            Feed::Odometry => MsgType::Odometry,
            Feed::EePose | Feed::Pose => MsgType::PoseStamped,
            // The spec decides (its `state_type`); see `Spec::topic_type`.
            Feed::Gripper => MsgType::Float64,
        }
    }
}
