//! Simulated arms: the EE tracks its target with feed-forward and a lag, within speed and reach.

use crate::config::SimArmSetup;
use crate::geometry::Iso;
use crate::system::Arm;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

/// One simulated arm.
#[derive(Clone, Debug)]
pub(crate) struct SimArmState {
    /// True EE pose in the mount frame.
    pub mount_from_ee: Iso,
    target: Option<(f64, Iso)>,
    /// Target rate estimated from the last two targets (linear m/s, angular rad/s).
    target_rate: (Vector3<f64>, Vector3<f64>),
    time_constant: f64,
    /// Fraction of the arm's speed limits it can use (1; less when held back, a fault).
    pub speed_fraction: f64,
}

impl SimArmState {
    /// An arm at its configured initial EE pose (default: ahead of the shoulder, 60 % of its
    /// reach out, at shoulder height, clamped into its reach).
    pub(crate) fn new(setup: &SimArmSetup) -> Self {
        let mount_from_ee = setup.mount_from_ee;
        SimArmState {
            mount_from_ee,
            target: None,
            target_rate: (Vector3::zeros(), Vector3::zeros()),
            time_constant: setup.time_constant_s,
            speed_fraction: 1.0,
        }
    }

    /// Receives a target at time `now`.
    pub(crate) fn command(&mut self, now: f64, target: Iso) {
        if let Some((t0, prev)) = self.target {
            let dt = now - t0;
            if dt > 1e-6 {
                let lin = (target.translation.vector - prev.translation.vector) / dt;
                let ang = (target.rotation * prev.rotation.inverse()).scaled_axis() / dt;
                // Do not extrapolate a target that stopped arriving long ago.
                self.target_rate = if dt < 0.1 {
                    (lin, ang)
                } else {
                    (Vector3::zeros(), Vector3::zeros())
                };
            } else if dt < 0.0 {
                self.target_rate = (Vector3::zeros(), Vector3::zeros());
            }
        }
        self.target = Some((now, target));
    }

    /// Integrates one step.
    pub(crate) fn step(&mut self, now: f64, dt: f64, arm: &Arm) {
        let Some((t0, target)) = self.target else {
            return;
        };
        // Feed-forward only while targets keep coming (a stale target is held, not extrapolated).
        let fresh = now - t0 < 0.05;
        let (ff_lin, ff_ang) = if fresh {
            self.target_rate
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let k = 1.0 / self.time_constant.max(1e-6);
        let p = self.mount_from_ee.translation.vector;
        let mut v = ff_lin + (target.translation.vector - p) * k;
        let vn = v.norm();
        let max_speed = arm.max_speed * self.speed_fraction;
        if vn > max_speed {
            v *= max_speed / vn;
        }
        let err = (target.rotation * self.mount_from_ee.rotation.inverse()).scaled_axis();
        let mut w = ff_ang + err * k;
        let wn = w.norm();
        let max_angular_speed = arm.max_angular_speed * self.speed_fraction;
        if wn > max_angular_speed {
            w *= max_angular_speed / wn;
        }
        // Do not overshoot the target in one step.
        let step = v * dt;
        let to_target = target.translation.vector - p;
        let step = if step.norm() > to_target.norm() && ff_lin.norm() < 1e-9 {
            to_target
        } else {
            step
        };
        let turn = w * dt;
        let turn = if turn.norm() > err.norm() && ff_ang.norm() < 1e-9 {
            err
        } else {
            turn
        };
        let p = arm.reach.clamp(&(p + step));
        let q = UnitQuaternion::from_scaled_axis(turn) * self.mount_from_ee.rotation;
        self.mount_from_ee = Iso::from_parts(Translation3::from(p), q);
    }
}
