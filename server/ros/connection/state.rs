//! The state a connection's task shares with the control loop ([`State`]: phase, latest
//! feedback, what the bridge said of each topic, bridge status) and the link's health judged
//! from it ([`State::link`]).

use super::spec::TopicId;
use super::{Feed, KIND, Spec};
use crate::backend::{Detail, Link, Odometry};
use crate::control::Stamped;
use crate::geometry::Iso;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// Where the connection is.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Phase {
    /// Dialling the bridge.
    Connecting,
    /// Connected, topics announced, since this controller time.
    Connected {
        /// Controller time the session started.
        since: f64,
    },
    /// Waiting to dial again.
    Retrying {
        /// Controller time of the next attempt.
        at: f64,
        /// Why the last attempt or session failed.
        error: Arc<str>,
    },
    /// Shut down.
    Closed,
}

/// The latest value of one feedback stream and how it has been going.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FeedState<T> {
    /// Latest valid value.
    pub latest: Option<T>,
    /// Controller time the latest valid value arrived.
    pub received: Option<f64>,
    /// Messages rejected so far.
    pub rejected: u64,
    /// Controller time and reason of the latest rejection.
    pub last_rejection: Option<(f64, Arc<str>)>,
}

impl<T> Default for FeedState<T> {
    fn default() -> Self {
        FeedState {
            latest: None,
            received: None,
            rejected: 0,
            last_rejection: None,
        }
    }
}

impl<T> FeedState<T> {
    pub(super) fn accept(&mut self, value: T, now: f64) {
        self.latest = Some(value);
        self.received = Some(now);
    }

    /// Records a rejection; true when its reason differs from the previous one (worth a log).
    pub(super) fn reject(&mut self, reason: String, now: f64) -> bool {
        self.rejected += 1;
        let new = self
            .last_rejection
            .as_ref()
            .is_none_or(|(_, r)| **r != *reason);
        if new {
            self.last_rejection = Some((now, Arc::from(reason)));
        } else if let Some((at, _)) = &mut self.last_rejection {
            *at = now;
        }
        new
    }

    /// Accepts a parsed message (converted by `make`) or records why it was rejected; returns
    /// the reason when it is worth a log.
    pub(super) fn update<M>(
        &mut self,
        parsed: Result<M, String>,
        now: f64,
        make: impl FnOnce(M) -> T,
    ) -> Option<String> {
        match parsed {
            Ok(m) => {
                self.accept(make(m), now);
                None
            }
            Err(reason) => self.reject(reason.clone(), now).then_some(reason),
        }
    }
}

/// What is known of one topic at the bridge in this session.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) enum TopicStatus {
    /// Not used by this connection, or not announced yet.
    #[default]
    Unknown,
    /// Announced; rosapi has been asked its type, no answer yet (until this controller time).
    Checking {
        /// When the question counts as unanswered.
        deadline: f64,
    },
    /// rosapi confirmed the type.
    Verified,
    /// rosapi could not be asked (not running, or it failed): the type is taken on trust.
    Unverified,
    /// A feed rosapi knows no publisher (nor subscriber) of: it stays silent until one appears.
    NoPublisher,
    /// The topic cannot be used: the sentence says why (prepared on the task, as the reason
    /// changes), and the task announces it again at `retry_at`.
    Failed {
        /// "/cmd_vel: topic type mismatch: expected …, the bridge has …".
        reason: Arc<str>,
        /// Controller time of the next announcement.
        retry_at: f64,
    },
}

/// One topic's standing and its retry pacing.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct TopicState {
    /// What the bridge said of it.
    pub status: TopicStatus,
    /// The next wait before re-announcing it, seconds (doubles up to `reconnect_max_s`).
    pub backoff: f64,
    /// A feed: controller time of its latest (re)subscription.
    pub subscribed: f64,
    /// A feed: controller time of the next re-subscription while it stays silent.
    pub resubscribe_at: Option<f64>,
}

/// Everything the task shares with the control loop.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct State {
    /// Connection phase.
    pub phase: Phase,
    /// EE pose feedback (`mount_from_ee`).
    pub ee: FeedState<Stamped>,
    /// Odometry.
    pub odom: FeedState<Odometry>,
    /// Localisation (`world_from_body`).
    pub pose: FeedState<Stamped>,
    /// The gripper's state topic.
    pub gripper: FeedState<GripperReading>,
    /// Controller time and text of the latest error or warning from the bridge in this session
    /// (a status op, an undecodable frame).
    pub bridge_status: Option<(f64, Arc<str>)>,
    /// Per topic ([`TopicId::index`]): what the bridge said of it in this session.
    pub topics: [TopicState; TopicId::COUNT],
    /// Why topic types could not be verified in this session, when they could not.
    pub types_unverified: Option<Arc<str>>,
    /// Odometry localisation: `world_from_odom`, fixed by the first odometry message (kept
    /// across reconnections: the driver's odometry frame outlives the bridge connection).
    pub odom_anchor: Option<Iso>,
    /// Odometry localisation: the latest anchored pose (`world_from_body`).
    pub odom_pose: Option<Stamped>,
    /// Odometry localisation: the latest odometry pose as received (`odom_from_base`).
    pub odom_raw: Option<Iso>,
}

impl Default for State {
    fn default() -> Self {
        State {
            phase: Phase::Connecting,
            ee: FeedState::default(),
            odom: FeedState::default(),
            pose: FeedState::default(),
            gripper: FeedState::default(),
            bridge_status: None,
            topics: Default::default(),
            types_unverified: None,
            odom_anchor: None,
            odom_pose: None,
            odom_raw: None,
        }
    }
}

/// What a link stands for: the connection alone, or one of the robot's capabilities.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Need {
    /// The WebSocket alone.
    Connection,
    /// The base: its command topic, and its odometry when it has an `odom_topic`.
    Base,
    /// The arm: its EE target topic and its EE feedback.
    Arm,
    /// Localisation: the pose topic, or the odometry when the base is localised by it.
    Localisation,
    /// The gripper: its command topic, and its state topic when it has one.
    Gripper,
}

/// What a gripper's state topic said.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum GripperReading {
    /// std_msgs/Float64: the opening, metres.
    Opening(f64),
    /// std_msgs/Bool: closed (true) or open.
    Closed(bool),
}

impl State {
    /// Controller time the latest valid message of `feed` arrived.
    pub(super) fn feed_received(&self, feed: Feed) -> Option<f64> {
        self.feed_times(feed).0
    }

    fn feed_times(&self, feed: Feed) -> (Option<f64>, Option<&(f64, Arc<str>)>) {
        match feed {
            Feed::EePose => (self.ee.received, self.ee.last_rejection.as_ref()),
            Feed::Odometry => (self.odom.received, self.odom.last_rejection.as_ref()),
            Feed::Pose => (self.pose.received, self.pose.last_rejection.as_ref()),
            Feed::Gripper => (self.gripper.received, self.gripper.last_rejection.as_ref()),
        }
    }

    /// The state of topic `id`.
    pub(super) fn topic(&self, id: TopicId) -> &TopicState {
        &self.topics[id.index()]
    }

    /// The link as seen at `now` for `need`: up only when connected, no topic it depends on
    /// has failed (a type mismatch, a refused announcement) or is still being checked (an
    /// advertised one), and the feed it depends on delivered a valid message in this session
    /// within the feedback timeout.
    ///
    /// Runs on the control loop every tick: the detail is assembled from the spec's prepared
    /// texts, the reasons the task prepared and numbers, never formatted here (see [`Detail`]).
    pub(crate) fn link(&self, spec: &Spec, need: Need, now: f64) -> Link {
        let texts = &spec.texts;
        let since = match &self.phase {
            Phase::Connecting => return Link::down(KIND, &texts.connecting),
            Phase::Retrying { at, error } => {
                let detail = Detail::new()
                    .text("reconnecting in ")
                    .number((at - now).max(0.0), 1)
                    .text(" s: ")
                    .shared(error);
                return Link::down(KIND, detail);
            }
            Phase::Closed => return Link::down(KIND, "closed"),
            Phase::Connected { since } => *since,
        };
        let (commands, feed) = match need {
            Need::Connection => (None, None),
            Need::Base => (
                Some(TopicId::CmdVel),
                spec.odom_topic.as_ref().map(|_| Feed::Odometry),
            ),
            Need::Arm => (Some(TopicId::EeTarget), Some(Feed::EePose)),
            Need::Localisation => (None, Some(spec.localisation_feed())),
            Need::Gripper => (Some(TopicId::Gripper), Some(Feed::Gripper)),
        };
        let feed = feed.filter(|f| spec.topic(*f).is_some());
        let used = [commands, feed.map(TopicId::Feed)];
        for id in used.into_iter().flatten() {
            match &self.topic(id).status {
                TopicStatus::Failed { reason, retry_at } => {
                    let again = if id.advertised() {
                        " (advertising again in "
                    } else {
                        " (subscribing again in "
                    };
                    let detail = Detail::new()
                        .shared(reason)
                        .text(again)
                        .number((retry_at - now).max(0.0), 1)
                        .text(" s)");
                    return Link::down(KIND, detail);
                }
                TopicStatus::Checking { .. } if id.advertised() => {
                    let checking = texts.checking[id.index()].clone().unwrap_or_default();
                    return Link::down(KIND, &checking);
                }
                _ => {}
            }
        }
        let up = || match &self.types_unverified {
            Some(why) if commands.is_some() || feed.is_some() => Link::up(
                KIND,
                Detail::new()
                    .shared(&texts.connected)
                    .text(" (")
                    .shared(why)
                    .text(")"),
            ),
            _ => Link::up(KIND, &texts.connected),
        };
        let Some(feed) = feed else {
            return up();
        };
        let (received, rejection) = self.feed_times(feed);
        let received = received.filter(|t| *t >= since);
        let age = now - received.unwrap_or(since);
        if received.is_some() && age <= spec.feedback_timeout_s {
            return up();
        }
        let prepared =
            |t: &[Option<Arc<str>>; Feed::COUNT]| t[feed.index()].clone().unwrap_or_default();
        let mut detail = if received.is_none() && age <= spec.feedback_timeout_s {
            Detail::new().shared(&prepared(&texts.waiting))
        } else {
            Detail::new()
                .shared(&prepared(&texts.missing))
                .number(age.max(0.0), 1)
                .text(" s")
        };
        if let Some((t, reason)) = rejection
            && received.is_none_or(|r| *t > r)
        {
            detail = detail
                .text(" (last message rejected: ")
                .shared(reason)
                .text(")");
        }
        if let Some((t, s)) = &self.bridge_status
            && received.is_none_or(|r| *t > r)
        {
            detail = detail.text(" (bridge: ").shared(s).text(")");
        }
        let topic = self.topic(TopicId::Feed(feed));
        if topic.status == TopicStatus::NoPublisher {
            detail = detail.text(" (rosapi knows no publisher of it)");
        }
        if let Some(at) = topic.resubscribe_at {
            detail = detail
                .text(" (subscribing again in ")
                .number((at - now).max(0.0), 1)
                .text(" s)");
        }
        Link::down(KIND, detail)
    }
}

/// Locks the shared state, surviving a poisoned lock (the state stays consistent per field).
pub(super) fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}
