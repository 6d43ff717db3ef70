//! Commands handed to the task through latest-only slots ([`Cmd`]), and the rule of what a slot
//! publishes on a tick ([`due`]): the fresh command, one stop when it went stale or its sender
//! closed, nothing for a command older than the session.

/// A command handed to the task: the latest value, when it was set (controller time), and
/// whether its sender is gone (`closing`: a base then gets one last zero Twist).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Cmd<T> {
    /// The command.
    pub value: T,
    /// Controller time it was set.
    pub stamp: f64,
    /// The driver half was dropped: stop and publish no more.
    pub closing: bool,
}

/// Per-session publishing state of one command topic.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Outlet {
    /// The stop for a stale command has been sent.
    stopped: bool,
    /// The sender is gone and its stop has been sent.
    closed: bool,
}

/// What to publish on this tick for one command slot: the fresh command; or, once, `stop` when
/// the command went stale or its sender closed; nothing for a command older than the session.
pub(super) fn due<T: Copy>(
    slot: Option<Cmd<T>>,
    session_start: f64,
    now: f64,
    stale_s: f64,
    stop: Option<T>,
    outlet: &mut Outlet,
) -> Option<T> {
    let cmd = slot?;
    if outlet.closed {
        return None;
    }
    if cmd.closing {
        outlet.closed = true;
        return stop;
    }
    if cmd.stamp < session_start {
        return None;
    }
    if now - cmd.stamp <= stale_s {
        outlet.stopped = false;
        return Some(cmd.value);
    }
    if outlet.stopped {
        None
    } else {
        outlet.stopped = true;
        stop
    }
}
