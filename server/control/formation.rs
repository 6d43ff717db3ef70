//! Leader/follower base formation for groups 5 and 6 (DESIGN §5).
//!
//! When a base-set mode is entered, each follower's pose relative to the leader is captured
//! (`leader_from_follower`, planar). Its desired pose is then
//! `world_from_follower* = world_from_leader(t) * leader_from_follower` (the paper's Eqs. 17-18).
//! The closed-loop law feeds forward the leader's rigid-body velocity carried to the follower's
//! desired point and adds feedback on the measured pose error: PI with saturation and
//! anti-windup for holonomic and legged bases, the Kanayama unicycle tracking law for skid-steer
//! bases. The open-loop law is the paper's: the carried leader velocity alone, no measurement of
//! the follower, kept as the benchmark baseline.

use crate::config::{FollowerConfig, FollowerLaw};
use crate::geometry::{BaseVelocity, Planar, wrap_angle};
use nalgebra::{Rotation2, Vector2};

/// A world-frame planar velocity of a point: linear (m/s) and yaw rate (rad/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarTwist {
    /// World-frame linear velocity.
    pub linear: Vector2<f64>,
    /// Yaw rate.
    pub yaw_rate: f64,
}

/// The velocity the point `at` has when it moves rigidly with a base at `leader` driven at the
/// body-frame velocity `command`.
pub fn carried_velocity(leader: Planar, command: BaseVelocity, at: Vector2<f64>) -> PlanarTwist {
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
pub struct Integral {
    /// Integrated world-frame position error, m·s.
    pub position: Vector2<f64>,
    /// Integrated heading error, rad·s.
    pub yaw: f64,
}

/// One follower's tracking state.
#[derive(Clone, Debug, PartialEq)]
pub struct Follower {
    /// Base index.
    pub base: usize,
    /// Pose relative to the leader, captured at mode entry.
    pub leader_from_follower: Planar,
    /// PI integral.
    pub integral: Integral,
}

impl Follower {
    /// Desired pose of this follower given the leader's pose.
    pub fn desired(&self, world_from_leader: Planar) -> Planar {
        world_from_leader.compose(self.leader_from_follower)
    }
}

/// Inputs of one follower law evaluation.
#[derive(Clone, Copy, Debug)]
pub struct FollowerInput {
    /// Where the follower should be.
    pub desired: Planar,
    /// Where it is (measured).
    pub measured: Planar,
    /// The desired point's velocity (the leader's carried to it).
    pub feed_forward: PlanarTwist,
    /// Whether the base can move sideways.
    pub holonomic: bool,
    /// Tick length, seconds.
    pub dt: f64,
}

/// The follower's body-frame velocity command (before base limits). Updates the integral.
pub fn follower_command(
    law: &FollowerConfig,
    input: &FollowerInput,
    integral: &mut Integral,
) -> BaseVelocity {
    let FollowerInput {
        desired,
        measured,
        feed_forward,
        holonomic,
        dt,
    } = *input;
    match law.law {
        FollowerLaw::OpenLoop => {
            // The paper: the carried velocity expressed along the *desired* heading, no feedback.
            let v = Rotation2::new(-desired.yaw) * feed_forward.linear;
            BaseVelocity {
                forward: v.x,
                lateral: if holonomic { v.y } else { 0.0 },
                yaw_rate: feed_forward.yaw_rate,
            }
        }
        FollowerLaw::ClosedLoop => {
            let to_body = Rotation2::new(-measured.yaw);
            let error_world = desired.xy() - measured.xy();
            let e = to_body * error_world;
            let e_yaw = wrap_angle(desired.yaw - measured.yaw);
            if holonomic {
                // Integrate, then clamp each integral's contribution (anti-windup by clamping).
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
                let ff = to_body * feed_forward.linear;
                let i = to_body * integral.position;
                BaseVelocity {
                    forward: ff.x + law.kp * e.x + law.ki * i.x,
                    lateral: ff.y + law.kp * e.y + law.ki * i.y,
                    yaw_rate: feed_forward.yaw_rate
                        + law.kp_yaw * e_yaw
                        + law.ki_yaw * integral.yaw,
                }
            } else {
                // Kanayama et al. (1990): v = v_r cos e_th + k_x e_x,
                // w = w_r + v_r (k_y e_y + k_th sin e_th).
                let v_r = (Rotation2::new(-desired.yaw) * feed_forward.linear).x;
                BaseVelocity {
                    forward: v_r * e_yaw.cos() + law.kp * e.x,
                    lateral: 0.0,
                    yaw_rate: feed_forward.yaw_rate
                        + v_r * (law.unicycle_ky * e.y + law.unicycle_ktheta * e_yaw.sin()),
                }
            }
        }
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
                desired,
                measured,
                feed_forward: ff,
                holonomic,
                dt,
            };
            let cmd = follower_command(&cfg, &input, &mut integral);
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
