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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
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
    /// A base acceleration was capped; margin as a fraction of the limit of the worst axis.
    BaseAccel,
    /// A follower could not keep formation at the leader's requested speed; margin as a
    /// fraction of the follower's limit of the worst axis.
    FollowerSpeed,
}

impl LimitKind {
    /// The unit of the margin: "m", "m/s", "rad/s" or "fraction" (of the limit).
    pub fn unit(self) -> &'static str {
        match self {
            LimitKind::Reach => "m",
            LimitKind::Speed => "m/s",
            LimitKind::AngularSpeed => "rad/s",
            LimitKind::BaseVelocity | LimitKind::BaseAccel | LimitKind::FollowerSpeed => "fraction",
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
pub fn cap_velocity(v: BaseVelocity, max: BaseVelocity) -> (BaseVelocity, Option<f64>) {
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
pub fn limit_acceleration(
    request: BaseVelocity,
    previous: BaseVelocity,
    max_accel: BaseVelocity,
    dt: f64,
) -> (BaseVelocity, Option<f64>) {
    let (r, p, a) = (
        request.to_array(),
        previous.to_array(),
        max_accel.to_array(),
    );
    let mut out = r;
    let mut margin: Option<f64> = None;
    for i in 0..3 {
        if r[i] * p[i] >= 0.0 && r[i].abs() <= p[i].abs() {
            continue; // decelerating: immediate
        }
        let from = if r[i] * p[i] < 0.0 { 0.0 } else { p[i] };
        let step = a[i] * dt;
        let delta = r[i] - from;
        if delta.abs() > step {
            out[i] = from + step.copysign(delta);
            let m = if a[i] > 0.0 {
                1.0 - delta.abs() / dt.max(1e-9) / a[i]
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
/// and feasibility does not return once lost (bisection to about 1e-6 of `hi`).
pub fn largest_feasible(hi: f64, mut feasible: impl FnMut(f64) -> bool) -> f64 {
    if feasible(hi) {
        return hi;
    }
    let (mut lo, mut up) = (0.0, hi);
    for _ in 0..20 {
        let mid = 0.5 * (lo + up);
        if feasible(mid) {
            lo = mid;
        } else {
            up = mid;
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
        assert!((a - 0.3).abs() < 1e-5 && a <= 0.3);
        assert_eq!(largest_feasible(1.0, |_| true), 1.0);
        assert_eq!(largest_feasible(0.5, |x| x <= 0.7), 0.5);
    }
}
