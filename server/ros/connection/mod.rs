//! One robot's rosbridge connection: a background task that keeps one WebSocket to the robot's
//! bridge open, and the shared state through which the control loop talks to it.
//!
//! The task connects (TCP_NODELAY set; TLS for `wss://`), advertises the command topics,
//! subscribes to the feedback topics and asks rosapi (`/rosapi/topic_type`) the type the ROS
//! graph has for each; then it publishes the latest command at the publish rate — and a base
//! command that changes to or from zero at once — and records the feedback it receives, stamped
//! with the shared [`Clock`] at receipt. A topic whose type differs from the expected one, or
//! whose announcement the bridge refused, fails its part's link with the reason and is
//! announced again with backoff; so is a feed that stays silent. On any connection failure the
//! task waits (exponential backoff) and does it all again. Commands reach it through [`watch`] slots that
//! hold only the latest value: nothing is queued, so nothing stale is sent after a reconnect —
//! a command set before the current session started is never published, and a command older
//! than the stale limit (the loop stopped calling) is replaced by one stop (zero Twist for a
//! base; nothing for an arm, which holds its last target). On shutdown it sends a zero Twist if
//! connected, unadvertises, unsubscribes and closes.
//!
//! A ROS 1 bridge reports no errors on the wire, so the link's health is judged from what
//! arrives: see [`State::link`].
//!
//! The parts: `spec` (what a connection serves, and the ops it sends), `command` (the
//! latest-only command slots and when a command is due), `state` (the shared state and the
//! link's health), `control_end` ([`Connection`], the control loop's end), `task` (the
//! background task: connect, announce, serve, reconnect, shut down), `incoming` (what the
//! bridge sends, into the shared state) and `websocket` (dialling and sending with deadlines).
//!
//! [`Clock`]: crate::backend::Clock
//! [`watch`]: tokio::sync::watch

mod command;
mod control_end;
mod incoming;
mod spec;
mod state;
mod task;
mod websocket;

pub(crate) use control_end::Connection;
pub(crate) use spec::{Feed, Spec};
pub(crate) use state::{Need, Phase, State};

/// The [`Link::kind`](crate::backend::Link::kind) of every rosbridge link.
pub(crate) const KIND: &str = "rosbridge";

#[cfg(test)]
mod tests;
