//! The state a connection's task shares with the control loop ([`State`]: phase, latest
//! feedback, bridge status) and the link's health judged from it ([`State::link`]).

use super::{Feed, KIND, Spec};
use crate::backend::{Detail, Link, Odometry};
use crate::control::Stamped;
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
    /// Controller time and text of the latest error or warning from the bridge in this session
    /// (a status op, an undecodable frame).
    pub bridge_status: Option<(f64, Arc<str>)>,
}

impl Default for State {
    fn default() -> Self {
        State {
            phase: Phase::Connecting,
            ee: FeedState::default(),
            odom: FeedState::default(),
            pose: FeedState::default(),
            bridge_status: None,
        }
    }
}

impl State {
    fn feed_times(&self, feed: Feed) -> (Option<f64>, Option<&(f64, Arc<str>)>) {
        match feed {
            Feed::EePose => (self.ee.received, self.ee.last_rejection.as_ref()),
            Feed::Odometry => (self.odom.received, self.odom.last_rejection.as_ref()),
            Feed::Pose => (self.pose.received, self.pose.last_rejection.as_ref()),
        }
    }

    /// The link as seen at `now`: up only when connected and, if `need` names a feed, that
    /// feed delivered a valid message in this session within the feedback timeout.
    ///
    /// Runs on the control loop every tick: the detail is assembled from the spec's prepared
    /// texts and numbers, never formatted here (see [`Detail`]).
    pub(crate) fn link(&self, spec: &Spec, need: Option<Feed>, now: f64) -> Link {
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
        let Some(feed) = need.filter(|f| spec.topic(*f).is_some()) else {
            return Link::up(KIND, &texts.connected);
        };
        let (received, rejection) = self.feed_times(feed);
        let received = received.filter(|t| *t >= since);
        let age = now - received.unwrap_or(since);
        if received.is_some() && age <= spec.feedback_timeout_s {
            return Link::up(KIND, &texts.connected);
        }
        let prepared = |t: &[Option<Arc<str>>; 3]| t[feed.index()].clone().unwrap_or_default();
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
        Link::down(KIND, detail)
    }
}

/// Locks the shared state, surviving a poisoned lock (the state stays consistent per field).
pub(super) fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}
