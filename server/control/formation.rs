//! Leader/follower base formation for groups 5 and 6 (DESIGN §5).
//!
//! When a base-set mode is entered, each follower's pose relative to the leader is captured
//! (`leader_from_follower`, planar). Its desired pose is then
//! `world_from_follower* = world_from_leader(t) * leader_from_follower` (the paper's Eqs. 17-18).
//!
//! The closed-loop law is built for bases that lag and delay their commands (legged ones
//! above all): a command sent now acts only after the follower's delay, so the law works on
//! the situation *then*, predicted from the commands in flight of the leader and of the
//! follower (a Smith predictor). It feeds forward the velocity the desired point will have
//! then plus what the follower's lag will lose of it (its acceleration times the time
//! constant), and corrects the predicted pose error: PI with saturation and anti-windup for
//! holonomic and legged bases, the Kanayama unicycle tracking law for skid-steer bases. It keeps
//! correcting while the mode is active and the deadman held, also with the stick at rest
//! (errors inside a small deadband excepted). The open-loop law is the paper's: the leader's
//! command carried to the follower, no measurement of the follower, kept as the baseline.

use crate::config::{FollowerConfig, FollowerLaw};
use crate::geometry::{BaseVelocity, Planar, wrap_angle};
use nalgebra::{Rotation2, Vector2};

/// A world-frame planar velocity of a point: linear (m/s) and yaw rate (rad/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PlanarTwist {
    /// World-frame linear velocity.
    pub linear: Vector2<f64>,
    /// Yaw rate.
    pub yaw_rate: f64,
}

/// The velocity the point `at` has when it moves rigidly with a base at `leader` driven at the
/// body-frame velocity `command`.
pub(crate) fn carried_velocity(
    leader: Planar,
    command: BaseVelocity,
    at: Vector2<f64>,
) -> PlanarTwist {
    let v_leader = Rotation2::new(leader.yaw) * Vector2::new(command.forward, command.lateral);
    let r = at - leader.xy();
    let w = command.yaw_rate;
    PlanarTwist {
        linear: v_leader + Vector2::new(-w * r.y, w * r.x),
        yaw_rate: w,
    }
}

/// Integral state of one follower's PI loop (world-frame position, heading).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Integral {
    /// Integrated world-frame position error, m·s.
    pub position: Vector2<f64>,
    /// Integrated heading error, rad·s.
    pub yaw: f64,
}

/// One follower's tracking state.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Follower {
    /// Base index.
    pub base: usize,
    /// Pose relative to the leader, captured at mode entry.
    pub leader_from_follower: Planar,
    /// PI integral.
    pub integral: Integral,
}

impl Follower {
    /// Desired pose of this follower given the leader's pose.
    pub(crate) fn desired(&self, world_from_leader: Planar) -> Planar {
        world_from_leader.compose(self.leader_from_follower)
    }
}

/// What a follower law sees on one tick. "Then" is when a command sent now starts to act on
/// the follower (now plus its command delay): the leader's and the follower's motion until
/// then is already decided by the commands in flight, so the law corrects the error it will
/// have then (a Smith predictor), not the one it has now.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FollowerInput {
    /// Where the follower should be now (for the paper's open loop).
    pub desired_now: Planar,
    /// The leader's velocity command of this tick carried to the desired point (open loop).
    pub carried_command: PlanarTwist,
    /// Where the follower should be then.
    pub desired: Planar,
    /// The desired point's world velocity then.
    pub desired_velocity: PlanarTwist,
    /// The desired point's world acceleration then.
    pub desired_accel: PlanarTwist,
    /// Where the follower will be then.
    pub predicted: Planar,
    /// The follower's velocity lag, seconds (compensated in the feed-forward).
    pub time_constant: f64,
    /// Whether the base can move sideways.
    pub holonomic: bool,
    /// Tick length, seconds.
    pub dt: f64,
}

/// The follower's body-frame velocity command (before base limits), and the part of it that is
/// feed-forward. Updates the integral.
pub(crate) fn follower_command(
    law: &FollowerConfig,
    input: &FollowerInput,
    integral: &mut Integral,
) -> (BaseVelocity, BaseVelocity) {
    match law.law {
        FollowerLaw::OpenLoop => {
            // The paper: the carried velocity expressed along the *desired* heading, no feedback.
            let v = Rotation2::new(-input.desired_now.yaw) * input.carried_command.linear;
            let cmd = BaseVelocity {
                forward: v.x,
                lateral: if input.holonomic { v.y } else { 0.0 },
                yaw_rate: input.carried_command.yaw_rate,
            };
            (cmd, cmd)
        }
        FollowerLaw::ClosedLoop => closed_loop(law, input, integral),
    }
}

fn closed_loop(
    law: &FollowerConfig,
    input: &FollowerInput,
    integral: &mut Integral,
) -> (BaseVelocity, BaseVelocity) {
    let FollowerInput {
        desired,
        desired_velocity,
        desired_accel,
        predicted,
        time_constant,
        holonomic,
        dt,
        ..
    } = *input;
    // Feed-forward: the velocity the follower must have then, plus what its lag will lose of it.
    let lead = |v: PlanarTwist, a: PlanarTwist| PlanarTwist {
        linear: v.linear + a.linear * time_constant,
        yaw_rate: v.yaw_rate + a.yaw_rate * time_constant,
    };
    let ff = lead(desired_velocity, desired_accel);
    let to_body = Rotation2::new(-predicted.yaw);
    let error_world = desired.xy() - predicted.xy();
    let e_yaw = wrap_angle(desired.yaw - predicted.yaw);
    let still = ff.linear.norm() < 1e-9 && ff.yaw_rate.abs() < 1e-9;
    // At rest, errors inside the deadband are left alone: a base (a legged one above all) is
    // not kept stepping for millimetres.
    let inside = error_world.norm() <= law.deadband_m && e_yaw.abs() <= law.deadband_rad;
    if still && inside {
        return (BaseVelocity::ZERO, BaseVelocity::ZERO);
    }
    if holonomic {
        integral.position += error_world * dt;
        integral.yaw += e_yaw * dt;
        let lim = law.integral_limit;
        if law.ki > 0.0 {
            let max = lim / law.ki;
            let n = integral.position.norm();
            if n > max {
                integral.position *= max / n;
            }
        }
        if law.ki_yaw > 0.0 {
            let max = lim / law.ki_yaw;
            integral.yaw = integral.yaw.clamp(-max, max);
        }
        let f = to_body * ff.linear;
        let e = to_body * error_world;
        let i = to_body * integral.position;
        let feed_forward = BaseVelocity {
            forward: f.x,
            lateral: f.y,
            yaw_rate: ff.yaw_rate,
        };
        (
            BaseVelocity {
                forward: f.x + law.kp * e.x + law.ki * i.x,
                lateral: f.y + law.kp * e.y + law.ki * i.y,
                yaw_rate: ff.yaw_rate + law.kp_yaw * e_yaw + law.ki_yaw * integral.yaw,
            },
            feed_forward,
        )
    } else {
        // Kanayama et al. (1990) on the predicted error: v = v_r cos e_th + k_x e_x,
        // w = w_r + v_r (k_y e_y + k_th sin e_th).
        let e = to_body * error_world;
        let v_r = (Rotation2::new(-desired.yaw) * ff.linear).x;
        let feed_forward = BaseVelocity {
            forward: v_r,
            lateral: 0.0,
            yaw_rate: ff.yaw_rate,
        };
        (
            BaseVelocity {
                forward: v_r * e_yaw.cos() + law.kp * e.x,
                lateral: 0.0,
                yaw_rate: ff.yaw_rate
                    + v_r * (law.unicycle_ky * e.y + law.unicycle_ktheta * e_yaw.sin())
                    + law.kp_yaw * e_yaw * (1.0 - (v_r.abs() / 0.05).min(1.0)),
            },
            feed_forward,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains(law: FollowerLaw) -> FollowerConfig {
        FollowerConfig {
            law,
            ..FollowerConfig::default()
        }
    }

    #[test]
    fn carried_velocity_of_a_turning_leader() {
        // Leader at the origin facing +x, turning at 1 rad/s: a point 1 m to its left moves at
        // 1 m/s towards -x.
        let v = carried_velocity(
            Planar {
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            },
            BaseVelocity {
                forward: 0.0,
                lateral: 0.0,
                yaw_rate: 1.0,
            },
            Vector2::new(0.0, 1.0),
        );
        assert!((v.linear - Vector2::new(-1.0, 0.0)).norm() < 1e-12);
    }

    /// Simulates a follower tracking a moving desired pose with an imperfect base (5 % slow and a
    /// constant side slip) and returns the final position error.
    fn track(law: FollowerLaw, holonomic: bool) -> f64 {
        let cfg = gains(law);
        let dt = 0.01;
        let mut measured = Planar {
            x: 0.0,
            y: -1.0,
            yaw: 0.0,
        };
        let mut integral = Integral::default();
        let leader_v = BaseVelocity {
            forward: 0.3,
            lateral: 0.0,
            yaw_rate: 0.0,
        };
        let mut leader = Planar {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        let offset = Planar {
            x: 0.0,
            y: -1.0,
            yaw: 0.0,
        };
        for _ in 0..2000 {
            let desired = leader.compose(offset);
            let ff = carried_velocity(leader, leader_v, desired.xy());
            let input = FollowerInput {
                desired_now: desired,
                carried_command: ff,
                desired,
                desired_velocity: ff,
                desired_accel: PlanarTwist {
                    linear: Vector2::zeros(),
                    yaw_rate: 0.0,
                },
                predicted: measured,
                time_constant: 0.0,
                holonomic,
                dt,
            };
            let (cmd, _) = follower_command(&cfg, &input, &mut integral);
            let achieved = BaseVelocity {
                forward: cmd.forward * 0.95,
                lateral: cmd.lateral * 0.95 + if holonomic { 0.01 } else { 0.0 },
                yaw_rate: cmd.yaw_rate,
            };
            measured = measured.compose(achieved.displacement(dt));
            leader = leader.compose(leader_v.displacement(dt));
        }
        (leader.compose(offset).xy() - measured.xy()).norm()
    }

    #[test]
    fn at_rest_an_error_inside_the_deadband_is_left_alone() {
        let cfg = gains(FollowerLaw::ClosedLoop);
        let at = Planar {
            x: 1.0,
            y: 0.0,
            yaw: 0.0,
        };
        let zero = PlanarTwist {
            linear: Vector2::zeros(),
            yaw_rate: 0.0,
        };
        let input = |off: f64| FollowerInput {
            desired_now: at,
            carried_command: zero,
            desired: at,
            desired_velocity: zero,
            desired_accel: zero,
            predicted: Planar { x: 1.0 + off, ..at },
            time_constant: 0.3,
            holonomic: true,
            dt: 0.004,
        };
        let mut i = Integral::default();
        let (cmd, _) = follower_command(&cfg, &input(0.5 * cfg.deadband_m), &mut i);
        assert!(cmd.is_zero() && i == Integral::default());
        let (cmd, _) = follower_command(&cfg, &input(0.02), &mut i);
        assert!(
            cmd.forward < 0.0,
            "a larger error is corrected at rest: {cmd:?}"
        );
    }

    #[test]
    fn closed_loop_removes_the_drift_that_open_loop_accumulates() {
        let open = track(FollowerLaw::OpenLoop, true);
        let closed = track(FollowerLaw::ClosedLoop, true);
        assert!(
            open > 0.25,
            "open loop drifts ({open} m over 20 s at 5 % speed error)"
        );
        assert!(closed < 0.01, "PI removes it ({closed} m)");
        let unicycle = track(FollowerLaw::ClosedLoop, false);
        assert!(
            unicycle < 0.02,
            "unicycle law tracks a straight line ({unicycle} m)"
        );
    }
}
