//! Poses, planar base motion and twists: the small amount of geometry every other module shares.
//!
//! Every pose in this project is an [`Iso`] named by what it maps, `a_from_b`: a point expressed in
//! frame `b` becomes the same point expressed in frame `a` (`p_a = a_from_b * p_b`), so transforms
//! chain visibly: `world_from_ee = world_from_base * base_from_mount * mount_from_ee`.
//! Rotations are unit quaternions; Euler angles appear only for display and config input.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A rigid transform `a_from_b` (rotation then translation), metres and unit quaternions.
pub type Iso = Isometry3<f64>;

/// World up (the motion-capture world frame is z-up).
pub fn up() -> Vector3<f64> {
    Vector3::z()
}

/// True when every component of the pose is finite and its quaternion has unit norm.
pub fn pose_is_finite(pose: &Iso) -> bool {
    let t = pose.translation.vector;
    let q = pose.rotation.coords;
    t.iter().all(|v| v.is_finite())
        && q.iter().all(|v| v.is_finite())
        && (q.norm() - 1.0).abs() < 1e-6
}

/// Builds a pose from a position and a quaternion given as `[x, y, z, w]`.
///
/// The quaternion is normalised; `None` when any number is not finite or the quaternion is
/// (numerically) zero, so callers can name the offending field.
pub fn pose_from_pq(p: [f64; 3], q_xyzw: [f64; 4]) -> Option<Iso> {
    if !p.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Iso::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        unit_quaternion(q_xyzw)?,
    ))
}

/// The rotation of a quaternion given as `[x, y, z, w]`, normalised; `None` when a number is not
/// finite or the quaternion is (numerically) zero. It is scaled by its largest component before
/// it is normalised, so a quaternion whose squared norm overflows (a component beyond about
/// 1e154) is still its rotation, not a zero quaternion.
pub fn unit_quaternion(q_xyzw: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    if !q_xyzw.iter().all(|v| v.is_finite()) {
        return None;
    }
    let scale = q_xyzw.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return None;
    }
    let [x, y, z, w] = q_xyzw.map(|v| v / scale);
    let q = nalgebra::Quaternion::new(w, x, y, z);
    if scale * q.norm() < 1e-9 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(q))
}

/// Position of a pose as an array (for JSON).
pub fn position_of(pose: &Iso) -> [f64; 3] {
    let t = pose.translation.vector;
    [t.x, t.y, t.z]
}

/// Quaternion of a pose as `[x, y, z, w]` (for JSON), with `w >= 0` so equal rotations print alike.
pub fn quaternion_xyzw(pose: &Iso) -> [f64; 4] {
    let q = pose.rotation.coords; // nalgebra stores [i, j, k, w]
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.x, s * q.y, s * q.z, s * q.w]
}

/// Rotation from roll, pitch, yaw in radians (extrinsic x, then y, then z).
pub fn rotation_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// Heading of a frame: the angle of its x axis projected on the world's horizontal plane.
///
/// Uses `atan2` of the full projected axis (not partial components, cf. the paper's Eqs. 6-8).
pub fn heading(rotation: &UnitQuaternion<f64>) -> f64 {
    let x = rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// A pose in the horizontal plane: what a base controller acts on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Planar {
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// Heading about world z, radians in `(-pi, pi]`.
    pub yaw: f64,
}

impl Planar {
    /// Planar part of a 3D pose (drops height, roll and pitch).
    pub fn from_pose(pose: &Iso) -> Self {
        let t = pose.translation.vector;
        Planar {
            x: t.x,
            y: t.y,
            yaw: heading(&pose.rotation),
        }
    }

    /// The pose at height `z`, level.
    pub fn to_pose(self, z: f64) -> Iso {
        Iso::from_parts(
            Translation3::new(self.x, self.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }

    /// Composition `self * other` in SE(2).
    pub fn compose(self, other: Planar) -> Planar {
        let (s, c) = self.yaw.sin_cos();
        Planar {
            x: self.x + c * other.x - s * other.y,
            y: self.y + s * other.x + c * other.y,
            yaw: wrap_angle(self.yaw + other.yaw),
        }
    }

    /// Inverse in SE(2).
    pub fn inverse(self) -> Planar {
        let (s, c) = self.yaw.sin_cos();
        Planar {
            x: -(c * self.x + s * self.y),
            y: -(-s * self.x + c * self.y),
            yaw: wrap_angle(-self.yaw),
        }
    }

    /// Position as a 2-vector.
    pub fn xy(self) -> nalgebra::Vector2<f64> {
        nalgebra::Vector2::new(self.x, self.y)
    }
}

/// A base velocity in the base's own frame (paper Eq. 3): x forward, y left, yaw rate about z.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BaseVelocity {
    /// Forward speed, m/s.
    pub forward: f64,
    /// Leftward speed, m/s (always 0 for a non-holonomic base).
    pub lateral: f64,
    /// Yaw rate, rad/s, counter-clockwise seen from above.
    pub yaw_rate: f64,
}

impl BaseVelocity {
    /// The zero velocity.
    pub const ZERO: BaseVelocity = BaseVelocity {
        forward: 0.0,
        lateral: 0.0,
        yaw_rate: 0.0,
    };

    /// Components as an array `[forward, lateral, yaw_rate]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.forward, self.lateral, self.yaw_rate]
    }

    /// From an array `[forward, lateral, yaw_rate]`.
    pub fn from_array(a: [f64; 3]) -> Self {
        BaseVelocity {
            forward: a[0],
            lateral: a[1],
            yaw_rate: a[2],
        }
    }

    /// Every component multiplied by `k`.
    pub fn scaled(self, k: f64) -> Self {
        BaseVelocity::from_array(self.to_array().map(|v| v * k))
    }

    /// True when every component is exactly zero.
    pub fn is_zero(self) -> bool {
        self == BaseVelocity::ZERO
    }

    /// The body-frame displacement after moving at this velocity for `dt` seconds: the exact
    /// SE(2) exponential (a circular arc for a turning base, not a straight-line approximation).
    pub fn displacement(self, dt: f64) -> Planar {
        let th = self.yaw_rate * dt;
        let (vx, vy) = (self.forward * dt, self.lateral * dt);
        // V(th) = [[sin th/th, -(1-cos th)/th], [(1-cos th)/th, sin th/th]]
        let (a, b) = if th.abs() < 1e-6 {
            (1.0 - th * th / 6.0, th / 2.0)
        } else {
            (th.sin() / th, (1.0 - th.cos()) / th)
        };
        Planar {
            x: a * vx - b * vy,
            y: b * vx + a * vy,
            yaw: wrap_angle(th),
        }
    }
}

/// Moves a 3D base pose by a planar body-frame displacement: horizontal motion along the base's
/// heading and a turn about world up, keeping height, roll and pitch.
pub fn move_base(world_from_base: &Iso, delta: Planar) -> Iso {
    let yaw = heading(&world_from_base.rotation);
    let (s, c) = yaw.sin_cos();
    let dp = Vector3::new(c * delta.x - s * delta.y, s * delta.x + c * delta.y, 0.0);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), delta.yaw);
    Iso::from_parts(
        Translation3::from(world_from_base.translation.vector + dp),
        turn * world_from_base.rotation,
    )
}

/// A rigid-body velocity: linear (m/s) and angular (rad/s) parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Twist {
    /// Linear velocity of the reference point.
    pub linear: Vector3<f64>,
    /// Angular velocity.
    pub angular: Vector3<f64>,
}

impl Twist {
    /// The zero twist.
    pub fn zero() -> Self {
        Twist {
            linear: Vector3::zeros(),
            angular: Vector3::zeros(),
        }
    }

    /// Both parts multiplied by `k`.
    pub fn scaled(self, k: f64) -> Self {
        Twist {
            linear: self.linear * k,
            angular: self.angular * k,
        }
    }

    /// True when both parts are exactly zero.
    pub fn is_zero(&self) -> bool {
        self.linear == Vector3::zeros() && self.angular == Vector3::zeros()
    }
}

/// Which axes a rotation rate is expressed in.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum AxesFrame {
    /// The moved frame's own axes (the object's axes for the object).
    #[default]
    Local,
    /// The world's axes.
    World,
}

/// Applies a twist for `dt` seconds to a frame `world_from_frame` about the frame's own origin:
/// the origin translates by `linear * dt` along world (`World`) or local (`Local`) axes, and the
/// frame rotates about its origin by `angular * dt` about world or local axes. The origin never
/// moves because of the rotation part (rotation "about the object centre").
pub fn apply_twist(
    world_from_frame: &Iso,
    twist: &Twist,
    dt: f64,
    translation_axes: AxesFrame,
    rotation_axes: AxesFrame,
) -> Iso {
    let rot = &world_from_frame.rotation;
    let dp = match translation_axes {
        AxesFrame::World => twist.linear * dt,
        AxesFrame::Local => rot * (twist.linear * dt),
    };
    let dq = UnitQuaternion::from_scaled_axis(twist.angular * dt);
    let rotation = match rotation_axes {
        AxesFrame::World => dq * rot,
        AxesFrame::Local => rot * dq,
    };
    Iso::from_parts(
        Translation3::from(world_from_frame.translation.vector + dp),
        rotation,
    )
}

/// Distance between the origins of two poses.
pub fn distance(a: &Iso, b: &Iso) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Origin of a pose as a point.
pub fn origin(pose: &Iso) -> Point3<f64> {
    Point3::from(pose.translation.vector)
}

/// Translation distance and rotation angle between two poses: how far `b` is from `a`.
pub fn pose_delta(a: &Iso, b: &Iso) -> (f64, f64) {
    (distance(a, b), a.rotation.angle_to(&b.rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn planar() -> impl Strategy<Value = Planar> {
        (-10.0..10.0f64, -10.0..10.0f64, -PI..PI).prop_map(|(x, y, yaw)| Planar { x, y, yaw })
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-7.0, -PI, -1.0, 0.0, 1.0, PI, 7.0, 100.0] {
            let w = wrap_angle(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12, "{a} -> {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn pose_from_pq_rejects_bad_numbers() {
        assert!(pose_from_pq([0.0, f64::NAN, 0.0], [0.0, 0.0, 0.0, 1.0]).is_none());
        assert!(pose_from_pq([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]).is_none());
        assert!(pose_from_pq([0.0, 0.0, 0.0], [0.0, 0.0, f64::INFINITY, 1.0]).is_none());
        let p = pose_from_pq([1.0, 2.0, 3.0], [0.0, 0.0, 2.0, 0.0]).expect("valid");
        assert!(pose_is_finite(&p));
        assert!((quaternion_xyzw(&p)[2] - 1.0).abs() < 1e-12);
    }

    /// Found by the `rosbridge_edits` fuzz target: an orientation of {x: -1e308, ...} in a
    /// PoseStamped normalised to the zero quaternion (its squared norm overflowed), and the
    /// rosbridge adapter accepted that as a pose.
    #[test]
    fn huge_quaternions_are_rotations() {
        for q in [
            [-1e308, 0.0, 0.38, 0.92],
            [1e200, 1e200, 1e200, 1e200],
            [0.0, 0.0, 0.0, f64::MAX],
        ] {
            let p = pose_from_pq([0.0; 3], q).expect("a finite, non-zero quaternion");
            assert!(pose_is_finite(&p), "{q:?} gave {p:?}");
        }
        let p = pose_from_pq([0.0; 3], [-1e308, 0.0, 0.38, 0.92]).expect("valid");
        assert!((quaternion_xyzw(&p)[0].abs() - 1.0).abs() < 1e-12);
        // Tiny ones are still (numerically) zero.
        assert!(pose_from_pq([0.0; 3], [1e-10, 0.0, 0.0, 0.0]).is_none());
        assert!(pose_from_pq([0.0; 3], [5e-324, 0.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn straight_and_turning_displacements() {
        let d = BaseVelocity {
            forward: 1.0,
            lateral: 0.0,
            yaw_rate: 0.0,
        }
        .displacement(2.0);
        assert!((d.x - 2.0).abs() < 1e-12 && d.y.abs() < 1e-12 && d.yaw.abs() < 1e-12);
        // A quarter circle of radius 1: forward 1 m/s, yaw pi/2 rad/s for 1 s ends at (1, 1).
        let d = BaseVelocity {
            forward: PI / 2.0,
            lateral: 0.0,
            yaw_rate: PI / 2.0,
        }
        .displacement(1.0);
        assert!(
            (d.x - 1.0).abs() < 1e-9 && (d.y - 1.0).abs() < 1e-9 && (d.yaw - PI / 2.0).abs() < 1e-9
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]
        #[test]
        fn planar_compose_inverse_is_identity(a in planar(), b in planar()) {
            let i = a.compose(a.inverse());
            prop_assert!(i.x.abs() < 1e-9 && i.y.abs() < 1e-9 && i.yaw.abs() < 1e-9);
            // SE(2) composition matches 3D composition of level poses.
            let c3 = a.to_pose(0.0) * b.to_pose(0.0);
            let c2 = Planar::from_pose(&c3);
            let c = a.compose(b);
            prop_assert!((c.x - c2.x).abs() < 1e-9 && (c.y - c2.y).abs() < 1e-9);
            prop_assert!(wrap_angle(c.yaw - c2.yaw).abs() < 1e-9);
        }

        #[test]
        fn displacement_composes_over_time(f in -2.0..2.0f64, l in -2.0..2.0f64, w in -3.0..3.0f64, t in 0.0..2.0f64) {
            // Constant velocity: moving t then t equals moving 2t.
            let v = BaseVelocity { forward: f, lateral: l, yaw_rate: w };
            let a = v.displacement(t).compose(v.displacement(t));
            let b = v.displacement(2.0 * t);
            prop_assert!((a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9);
            prop_assert!(wrap_angle(a.yaw - b.yaw).abs() < 1e-9);
        }

        #[test]
        fn move_base_matches_planar_compose(p in planar(), f in -2.0..2.0f64, w in -3.0..3.0f64) {
            let delta = BaseVelocity { forward: f, lateral: 0.0, yaw_rate: w }.displacement(0.5);
            let moved = Planar::from_pose(&move_base(&p.to_pose(0.3), delta));
            let expect = p.compose(delta);
            prop_assert!((moved.x - expect.x).abs() < 1e-9 && (moved.y - expect.y).abs() < 1e-9);
            prop_assert!(wrap_angle(moved.yaw - expect.yaw).abs() < 1e-9);
        }

        #[test]
        fn rotation_part_of_twist_keeps_origin(x in -1.0..1.0f64, y in -1.0..1.0f64, z in -1.0..1.0f64,
                                               r in -1.0..1.0f64, p in -1.0..1.0f64, yw in -1.0..1.0f64) {
            let start = Iso::from_parts(Translation3::new(x, y, z), rotation_rpy(r, p, yw));
            let twist = Twist { linear: Vector3::zeros(), angular: Vector3::new(r, p, yw) };
            for frame in [AxesFrame::Local, AxesFrame::World] {
                let moved = apply_twist(&start, &twist, 0.3, AxesFrame::World, frame);
                prop_assert!(distance(&moved, &start) < 1e-12);
            }
        }
    }
}
