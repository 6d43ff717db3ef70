//! Motion limits (DESIGN §6): base velocity and acceleration limits, and the search for the
//! largest feasible fraction of a commanded step.
//!
//! The controller scales the *whole* cooperative step (object twist and leader velocity together)
//! by one fraction so the grasp stays rigid; this module holds the pieces: uniform velocity
//! scaling that keeps the direction of motion, an acceleration limit that never delays a stop,
//! and a bisection for the largest fraction a predicate accepts.

use crate::geometry::BaseVelocity;
use crate::system::Part;
use serde::Serialize;

/// What kind of limit acted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    /// An arm target would leave (or is outside) the arm's reach; margin in metres to the
    /// boundary (negative: outside).
    Reach,
    /// An arm target would move faster than the arm's EE speed; margin in m/s (negative: by how
    /// much the request exceeded the limit).
    Speed,
    /// An arm target would turn faster than the arm's angular speed; margin in rad/s.
    AngularSpeed,
    /// A base velocity was capped by the base's limits; margin as a fraction of the limit of
    /// the worst axis (−0.5: asked for 1.5 times the limit).
    BaseVelocity,
    /// A base acceleration was capped; margin as a fraction of the limit of the worst axis
    /// (for a leader in a cooperative mode: the fraction of the request applied less one).
    BaseAccel,
    /// A follower could not keep formation at the leader's requested speed; margin: the
    /// fraction of the request applied less one (−0.3: 70 % of the request went through).
    FollowerSpeed,
    /// A follower could not speed up as fast as the formation asked; margin as for
    /// `follower_speed`.
    FollowerAccel,
    /// An arm lags its target (measured EE against target); margin in metres to the lag at
    /// which the step stops (`arm_lag_stop_m`).
    ArmLag,
    /// A skid-steer follower is asked to move sideways, which it cannot: the formation
    /// deforms and its arm absorbs it; margin: minus the sideways speed asked, m/s.
    FollowerSideways,
}

impl LimitKind {
    /// Every kind, in the order `hello.control.limits` lists them.
    pub const ALL: [LimitKind; 9] = [
        LimitKind::Reach,
        LimitKind::Speed,
        LimitKind::AngularSpeed,
        LimitKind::BaseVelocity,
        LimitKind::BaseAccel,
        LimitKind::FollowerSpeed,
        LimitKind::FollowerAccel,
        LimitKind::ArmLag,
        LimitKind::FollowerSideways,
    ];

    /// The kind's name in words ("base accel", "follower speed", …).
    pub fn words(self) -> &'static str {
        match self {
            LimitKind::Reach => "reach",
            LimitKind::Speed => "speed",
            LimitKind::AngularSpeed => "angular speed",
            LimitKind::BaseVelocity => "base velocity",
            LimitKind::BaseAccel => "base accel",
            LimitKind::FollowerSpeed => "follower speed",
            LimitKind::FollowerAccel => "follower accel",
            LimitKind::ArmLag => "arm lag",
            LimitKind::FollowerSideways => "follower sideways",
        }
    }

    /// The unit of the margin: "m", "m/s", "rad/s" or "fraction" (of the limit).
    pub fn unit(self) -> &'static str {
        match self {
            LimitKind::Reach | LimitKind::ArmLag => "m",
            LimitKind::Speed | LimitKind::FollowerSideways => "m/s",
            LimitKind::AngularSpeed => "rad/s",
            LimitKind::BaseVelocity
            | LimitKind::BaseAccel
            | LimitKind::FollowerSpeed
            | LimitKind::FollowerAccel => "fraction",
        }
    }
}

/// A limit acting on this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// The limited part.
    pub part: Part,
    /// Which limit.
    pub kind: LimitKind,
    /// How much room is left (units per [`LimitKind`]); negative when the request exceeded it.
    pub margin: f64,
}

/// Scales `v` uniformly (keeping its direction and turning radius) so no axis exceeds `max`.
/// Returns the scaled velocity and, if it had to scale, the margin of the worst axis as a
/// fraction of its limit (negative).
pub(crate) fn cap_velocity(v: BaseVelocity, max: BaseVelocity) -> (BaseVelocity, Option<f64>) {
    let req = v.to_array();
    let lim = max.to_array();
    let mut k: f64 = 1.0;
    let mut margin = f64::INFINITY;
    for (r, l) in req.iter().zip(lim.iter()) {
        if r.abs() > *l {
            k = k.min(if *l > 0.0 { l / r.abs() } else { 0.0 });
            margin = margin.min(if *l > 0.0 { 1.0 - r.abs() / l } else { -1.0 });
        }
    }
    if k < 1.0 {
        (v.scaled(k), Some(margin))
    } else {
        (v, None)
    }
}

/// Limits the change from `previous` to `request` over `dt` to `max_accel` per axis. Slowing down
/// (towards zero, same sign) is never limited: a stop is never delayed. Returns the limited
/// velocity and, if it had to limit, the margin of the worst axis as a fraction of its limit.
pub(crate) fn limit_acceleration(
    request: BaseVelocity,
    previous: BaseVelocity,
    max_accel: BaseVelocity,
    dt: f64,
) -> (BaseVelocity, Option<f64>) {
    let room = BaseVelocity::from_array(max_accel.to_array().map(|a| a * dt));
    limit_speed_up(request, previous, room)
}

/// Limits how far `request` may speed up beyond `from`, per axis, to `room` (m/s, rad/s):
/// [`limit_acceleration`] for a base that responds at once (`from` the last command, `room` one
/// tick of acceleration), or for one that lags its command (`from` the velocity it will have
/// when the command arrives, `room` its acceleration limit times its time constant, so that its
/// response accelerates no faster than the limit). Slowing down is never limited. Returns the
/// limited velocity and, if it had to limit, the margin of the worst axis as a fraction of the
/// room (−1: asked for twice the room).
pub(crate) fn limit_speed_up(
    request: BaseVelocity,
    from: BaseVelocity,
    room: BaseVelocity,
) -> (BaseVelocity, Option<f64>) {
    let (r, p, a) = (request.to_array(), from.to_array(), room.to_array());
    let mut out = r;
    let mut margin: Option<f64> = None;
    for i in 0..3 {
        if r[i] * p[i] >= 0.0 && r[i].abs() <= p[i].abs() {
            continue; // decelerating: immediate
        }
        let start = if r[i] * p[i] < 0.0 { 0.0 } else { p[i] };
        let step = a[i].max(0.0);
        let delta = r[i] - start;
        if delta.abs() > step {
            out[i] = start + step.copysign(delta);
            let m = if step > 0.0 {
                1.0 - delta.abs() / step
            } else {
                -1.0
            };
            margin = Some(margin.map_or(m, |x: f64| x.min(m)));
        } else {
            out[i] = r[i];
        }
    }
    (BaseVelocity::from_array(out), margin)
}

/// Largest `alpha` in `[0, hi]` such that `feasible(alpha)` holds, assuming `feasible(0)` holds
/// and feasibility does not return once lost (bisection to 1/1024 of `hi`).
pub(crate) fn largest_feasible(hi: f64, mut feasible: impl FnMut(f64) -> bool) -> f64 {
    if feasible(hi) {
        return hi;
    }
    let (mut lo, mut up) = (0.0, hi);
    for _ in 0..10 {
        let mid = 0.5 * (lo + up);
        if feasible(mid) {
            lo = mid;
        } else {
            up = mid;
        }
    }
    lo
}

/// Bisection between a feasible `lo` and an infeasible `hi` (8 halvings): the largest value
/// found feasible.
pub(crate) fn bisect(mut lo: f64, mut hi: f64, mut feasible: impl FnMut(f64) -> bool) -> f64 {
    for _ in 0..8 {
        let mid = 0.5 * (lo + hi);
        if feasible(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(f: f64, l: f64, w: f64) -> BaseVelocity {
        BaseVelocity {
            forward: f,
            lateral: l,
            yaw_rate: w,
        }
    }

    #[test]
    fn capping_keeps_direction() {
        let (c, m) = cap_velocity(v(2.0, 0.0, 1.0), v(1.0, 1.0, 1.0));
        assert_eq!(c, v(1.0, 0.0, 0.5));
        assert_eq!(m, Some(-1.0));
        let (c, m) = cap_velocity(v(0.5, 0.0, 0.1), v(1.0, 1.0, 1.0));
        assert_eq!((c, m), (v(0.5, 0.0, 0.1), None));
    }

    #[test]
    fn acceleration_is_limited_but_stops_are_not() {
        let max = v(1.0, 1.0, 2.0);
        let (a, m) = limit_acceleration(v(1.0, 0.0, 0.0), BaseVelocity::ZERO, max, 0.1);
        assert!((a.forward - 0.1).abs() < 1e-12 && m.is_some());
        let (a, m) = limit_acceleration(BaseVelocity::ZERO, v(1.0, 0.5, -1.0), max, 0.01);
        assert_eq!((a, m), (BaseVelocity::ZERO, None));
        // Reversal: immediate stop, then the limited acceleration the other way.
        let (a, _) = limit_acceleration(v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0), max, 0.1);
        assert!((a.forward + 0.1).abs() < 1e-12);
    }

    #[test]
    fn bisection_finds_the_boundary() {
        let a = largest_feasible(1.0, |x| x <= 0.3);
        assert!((a - 0.3).abs() < 1e-3 && a <= 0.3);
        assert_eq!(largest_feasible(1.0, |_| true), 1.0);
        assert_eq!(largest_feasible(0.5, |x| x <= 0.7), 0.5);
        let b = bisect(0.2, 0.9, |x| x <= 0.5);
        assert!(b <= 0.5 && b > 0.5 - 0.7 / 256.0 - 1e-12, "{b}");
    }
}
