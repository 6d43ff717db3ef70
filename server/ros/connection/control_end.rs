//! [`Connection`], the control loop's end of a connection: it starts the task, hands it the
//! latest commands, reads the shared state and shuts the task down (also when dropped).

use super::command::Cmd;
use super::state::{GripperReading, lock};
use super::task::Task;
use super::{Need, Phase, Spec, State};
use crate::backend::{Clock, Link, Odometry};
use crate::control::Stamped;
use crate::control::gripper::GripperState;
use crate::geometry::{BaseVelocity, Iso};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::sync::watch;

/// The control loop's end of a connection. Dropping it shuts the task down.
#[derive(Debug)]
pub(crate) struct Connection {
    /// What it serves.
    pub spec: Arc<Spec>,
    /// The shared clock.
    pub clock: Clock,
    state: Arc<Mutex<State>>,
    base_tx: watch::Sender<Option<Cmd<BaseVelocity>>>,
    arm_tx: watch::Sender<Option<Cmd<Iso>>>,
    gripper_tx: watch::Sender<Option<Cmd<bool>>>,
    shutdown_tx: watch::Sender<bool>,
    done_rx: Mutex<mpsc::Receiver<()>>,
}

impl Connection {
    /// Spawns the connection task on `handle` and returns its control end.
    pub(crate) fn start(handle: &tokio::runtime::Handle, clock: Clock, spec: Spec) -> Connection {
        let spec = Arc::new(spec);
        let state = Arc::new(Mutex::new(State::default()));
        let (base_tx, base_rx) = watch::channel(None);
        let (arm_tx, arm_rx) = watch::channel(None);
        let (gripper_tx, gripper_rx) = watch::channel(None);
        let (shutdown_tx, shutdown_rx) = watch::channel(false);
        let (done_tx, done_rx) = mpsc::channel();
        let task = Task {
            spec: Arc::clone(&spec),
            clock,
            state: Arc::clone(&state),
            base_rx,
            arm_rx,
            gripper_rx,
            shutdown_rx,
            _done: done_tx,
        };
        handle.spawn(task.run());
        Connection {
            spec,
            clock,
            state,
            base_tx,
            arm_tx,
            gripper_tx,
            shutdown_tx,
            done_rx: Mutex::new(done_rx),
        }
    }

    /// Hands the latest base velocity to the task (never blocks on the network). A change to
    /// or from zero wakes the task, which publishes it at once; otherwise the task republishes
    /// the latest value at its publish rate.
    pub(crate) fn set_velocity(&self, velocity: BaseVelocity) {
        let cmd = Cmd {
            value: velocity,
            stamp: self.clock.now(),
            closing: false,
        };
        self.base_tx.send_if_modified(|slot| {
            let edge = slot.is_none_or(|old| old.value.is_zero() != velocity.is_zero());
            *slot = Some(cmd);
            edge
        });
    }

    /// Hands the latest EE target to the task.
    pub(crate) fn set_target(&self, mount_from_ee: Iso) {
        self.arm_tx.send_replace(Some(Cmd {
            value: mount_from_ee,
            stamp: self.clock.now(),
            closing: false,
        }));
    }

    /// Hands the gripper's command (true = close) to the task: a change wakes it and goes out
    /// at once; the same command is republished at the publish rate.
    pub(crate) fn set_gripper(&self, close: bool) {
        let cmd = Cmd {
            value: close,
            stamp: self.clock.now(),
            closing: false,
        };
        self.gripper_tx.send_if_modified(|slot| {
            let edge = slot.is_none_or(|old| old.value != close);
            *slot = Some(cmd);
            edge
        });
    }

    /// The gripper half is gone: publish no more gripper commands (it stays as it is).
    pub(crate) fn release_gripper(&self) {
        self.gripper_tx.send_modify(|slot| {
            if let Some(cmd) = slot {
                cmd.closing = true;
            }
        });
    }

    /// What the gripper's state topic says at `now` (read with the last command, true =
    /// close): unknown without a fresh message of this session.
    pub(crate) fn gripper_state(&self, now: f64, commanded: Option<bool>) -> GripperState {
        let Some(g) = &self.spec.gripper else {
            return GripperState::Unknown;
        };
        let state = lock(&self.state);
        let Phase::Connected { since } = state.phase else {
            return GripperState::Unknown;
        };
        let fresh = state
            .gripper
            .received
            .is_some_and(|t| t >= since && now - t <= self.spec.feedback_timeout_s);
        match state.gripper.latest.filter(|_| fresh) {
            None => GripperState::Unknown,
            Some(GripperReading::Closed(closed)) => GripperState::of_report(closed, commanded),
            Some(GripperReading::Opening(v)) => {
                if v <= g.closed_below_m {
                    GripperState::of_report(true, commanded)
                } else if v >= g.open_above_m {
                    GripperState::of_report(false, commanded)
                } else {
                    match commanded {
                        Some(true) => GripperState::Closing,
                        Some(false) => GripperState::Opening,
                        None => GripperState::Unknown,
                    }
                }
            }
        }
    }

    /// The base half is gone: send one zero Twist and publish no more base commands.
    pub(crate) fn release_base(&self) {
        self.base_tx.send_replace(Some(Cmd {
            value: BaseVelocity::ZERO,
            stamp: self.clock.now(),
            closing: true,
        }));
    }

    /// The arm half is gone: publish no more EE targets (the arm holds its last one).
    pub(crate) fn release_arm(&self) {
        self.arm_tx.send_modify(|slot| {
            if let Some(cmd) = slot {
                cmd.closing = true;
            }
        });
    }

    /// The link at `now` for `need` (see [`State::link`]).
    pub(crate) fn link(&self, need: Need, now: f64) -> Link {
        lock(&self.state).link(&self.spec, need, now)
    }

    /// Latest EE pose.
    pub(crate) fn ee_pose(&self) -> Option<Stamped> {
        lock(&self.state).ee.latest
    }

    /// Latest odometry.
    pub(crate) fn odometry(&self) -> Option<Odometry> {
        lock(&self.state).odom.latest
    }

    /// Latest localisation pose (`world_from_body`): the pose topic's, or with odometry
    /// localisation the anchored odometry.
    pub(crate) fn pose(&self) -> Option<Stamped> {
        let state = lock(&self.state);
        if self.spec.odometry_anchor.is_some() {
            state.odom_pose
        } else {
            state.pose.latest
        }
    }

    /// Odometry localisation: takes the latest odometry message as the base standing at its
    /// start pose again (as the first message was), from now on. False without odometry
    /// localisation. With no message yet, the first one anchors as usual.
    pub(crate) fn anchor_odometry(&self) -> bool {
        let Some(anchor) = &self.spec.odometry_anchor else {
            return false;
        };
        let mut state = lock(&self.state);
        match state.odom_raw {
            Some(odom_from_base) => {
                state.odom_anchor = Some(anchor.world_from_start * odom_from_base.inverse());
                if let Some(pose) = state.odom_pose.as_mut() {
                    pose.pose = anchor.world_from_start * anchor.base_from_body;
                }
            }
            None => state.odom_anchor = None,
        }
        true
    }

    /// Asks the task to stop (zero Twist, unadvertise, close) without waiting.
    pub(crate) fn shutdown(&self) {
        self.shutdown_tx.send_replace(true);
    }

    /// Asks the task to stop and waits up to `limit` for it to finish; true when it did.
    /// Blocks the calling thread: call it from the control thread, not from async code.
    pub(crate) fn close(&self, limit: Duration) -> bool {
        self.shutdown();
        let rx = self.done_rx.lock().unwrap_or_else(PoisonError::into_inner);
        matches!(
            rx.recv_timeout(limit),
            Err(mpsc::RecvTimeoutError::Disconnected)
        )
    }
}

impl Drop for Connection {
    fn drop(&mut self) {
        self.shutdown();
    }
}
