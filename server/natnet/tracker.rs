//! Rigid bodies to bases: which Motive rigid body tracks which base, and Motive's frame
//! converted to our z-up world (pure functions, no I/O).
//!
//! A base is tracked by the rigid body with its config's `rigid_body_id` (Motive's streaming
//! id) if set, else by the body whose Motive name is its `rigid_body`, else by the body named
//! like its unit id. The output is `world_from_body`, the tracked body's pose: the calibration
//! `base_from_body` is applied by the control core, not here.
//!
//! ## Up axis
//! Motive's default frame is Y-up: x_M, y_M (up), z_M. Our world is z-up with x_W = x_M and
//! z_W = y_M, so y_W = z_W × x_W = y_M × x_M = -z_M. A point at Motive (x, y, z) is at world
//! (x, -z, y): `world_from_motive` is the rotation of +90° about x (it maps y_M to z_W and z_M
//! to -y_W). A body's own axes follow the same convention as Motive's world (a rigid body
//! created in Motive has its axes aligned with Motive's at creation, so its "up" is its y), and
//! we re-label them the same way, so the orientation is conjugated:
//! `world_from_body = R · motive_from_body · R⁻¹` (position `R p`, rotation `R q R⁻¹`). A body
//! Motive reports with the identity orientation has the identity in our world, and a turn about
//! Motive's up axis is a yaw about our z. With Motive set to Z-up, poses are used as they are.

use super::UpAxis;
use super::wire::{Frame, RigidBodyData};
use crate::control::Stamped;
use crate::geometry::{Iso, pose_from_pq};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

pub(crate) use crate::config::BodySelector;

/// The rotation from Motive's frame to our z-up world.
pub(crate) fn world_from_motive(up: UpAxis) -> UnitQuaternion<f64> {
    match up {
        UpAxis::Y => {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
        }
        UpAxis::Z => UnitQuaternion::identity(),
    }
}

/// Maps rigid bodies of frames to bases.
#[derive(Clone, Debug)]
pub(crate) struct Tracker {
    selectors: Vec<BodySelector>,
    world_from_motive: UnitQuaternion<f64>,
}

impl Tracker {
    /// A tracker for bases tracked by `selectors` (index = base index), Motive's up axis `up`.
    pub(crate) fn new(selectors: Vec<BodySelector>, up: UpAxis) -> Self {
        Tracker {
            selectors,
            world_from_motive: world_from_motive(up),
        }
    }

    /// The selectors, by base.
    pub(crate) fn selectors(&self) -> &[BodySelector] {
        &self.selectors
    }

    /// A body's pose in our world (`world_from_body`); `None` when Motive did not track it in
    /// this frame, or its numbers are not finite or its quaternion is zero.
    pub(crate) fn world_from_body(&self, rb: &RigidBodyData) -> Option<Iso> {
        if !rb.tracking_valid() {
            return None;
        }
        let motive_from_body =
            pose_from_pq(rb.position.map(f64::from), rb.orientation.map(f64::from))?;
        let r = self.world_from_motive;
        Some(Iso::from_parts(
            Translation3::from(r * motive_from_body.translation.vector),
            r * motive_from_body.rotation * r.inverse(),
        ))
    }

    /// The body tracking `base` in `frame`, if the frame has it.
    pub(crate) fn body<'f>(
        &self,
        base: usize,
        frame: &'f Frame,
        names: &HashMap<i32, String>,
    ) -> Option<&'f RigidBodyData> {
        let selector = self.selectors.get(base)?;
        frame
            .rigid_bodies
            .iter()
            .find(|rb| selector.matches(rb.id, names))
    }

    /// Writes each base's pose from `frame`, stamped `stamp`, into `out` (index = base); `None`
    /// where the frame lacks the body, its tracking is invalid, or its name is not known yet.
    pub(crate) fn update(
        &self,
        frame: &Frame,
        names: &HashMap<i32, String>,
        stamp: f64,
        out: &mut [Option<Stamped>],
    ) {
        for (base, slot) in out.iter_mut().enumerate() {
            *slot = self
                .body(base, frame, names)
                .and_then(|rb| self.world_from_body(rb))
                .map(|pose| Stamped { pose, stamp });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::natnet::wire::{RB_TRACKING_VALID, Version};
    use nalgebra::Point3;
    use std::path::Path;

    fn body(id: i32, p: [f32; 3], q: [f32; 4], params: Option<u16>) -> RigidBodyData {
        RigidBodyData {
            id,
            position: p,
            orientation: q,
            markers: Vec::new(),
            mean_error: 0.0,
            params,
        }
    }

    const IDENTITY: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

    fn close(a: &Vector3<f64>, b: [f64; 3]) -> bool {
        (a - Vector3::from(b)).norm() < 1e-6
    }

    #[test]
    fn y_up_position_maps_to_z_up() {
        let t = Tracker::new(Vec::new(), UpAxis::Y);
        let pose = t
            .world_from_body(&body(1, [1.0, 2.0, 3.0], IDENTITY, Some(1)))
            .expect("valid");
        assert!(close(&pose.translation.vector, [1.0, -3.0, 2.0]), "{pose}");
        // An identity orientation stays the identity (the body's axes are re-labelled too).
        assert!(pose.rotation.angle() < 1e-9);
        // Z-up: untouched.
        let z = Tracker::new(Vec::new(), UpAxis::Z);
        let pose = z
            .world_from_body(&body(1, [1.0, 2.0, 3.0], IDENTITY, Some(1)))
            .expect("valid");
        assert!(close(&pose.translation.vector, [1.0, 2.0, 3.0]));
    }

    #[test]
    fn world_from_motive_is_plus_90_about_x() {
        let r = world_from_motive(UpAxis::Y);
        assert!(
            close(&(r * Vector3::y()), [0.0, 0.0, 1.0]),
            "Motive up is our up"
        );
        assert!(close(&(r * Vector3::z()), [0.0, -1.0, 0.0]));
        assert!(close(&(r * Vector3::x()), [1.0, 0.0, 0.0]));
        assert!((r.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(close(
            &r.axis().expect("axis").into_inner(),
            [1.0, 0.0, 0.0]
        ));
    }

    #[test]
    fn turn_about_motive_up_is_yaw() {
        let t = Tracker::new(Vec::new(), UpAxis::Y);
        let angle = 0.7_f64;
        let (s, c) = ((angle / 2.0).sin() as f32, (angle / 2.0).cos() as f32);
        // A rotation of `angle` about Motive's y (up).
        let pose = t
            .world_from_body(&body(1, [0.0; 3], [0.0, s, 0.0, c], Some(1)))
            .expect("valid");
        let (roll, pitch, yaw) = pose.rotation.euler_angles();
        assert!(roll.abs() < 1e-6 && pitch.abs() < 1e-6, "{roll} {pitch}");
        assert!((yaw - angle).abs() < 1e-6, "yaw {yaw}");
    }

    #[test]
    fn conversion_is_consistent_for_points_on_the_body() {
        // A marker at body-frame point b (Motive's y-up body convention) sits at Motive point
        // motive_from_body * b; after conversion it must sit at world_from_body * (R b).
        let t = Tracker::new(Vec::new(), UpAxis::Y);
        let q = UnitQuaternion::from_euler_angles(0.3, -0.5, 1.1);
        let c = q.coords;
        let p = [0.4_f32, 1.2, -0.8];
        let rb = body(
            1,
            p,
            [c.x as f32, c.y as f32, c.z as f32, c.w as f32],
            Some(1),
        );
        let world_from_body = t.world_from_body(&rb).expect("valid");
        let motive_from_body =
            pose_from_pq(p.map(f64::from), rb.orientation.map(f64::from)).expect("pose");
        let r = world_from_motive(UpAxis::Y);
        let b = Point3::new(0.1, 0.2, 0.3);
        let in_motive = motive_from_body * b;
        let expected = r * in_motive.coords;
        let got = world_from_body * Point3::from(r * b.coords);
        assert!((got.coords - expected).norm() < 1e-6, "{got} vs {expected}");
    }

    #[test]
    fn invalid_or_broken_tracking_is_none() {
        let t = Tracker::new(Vec::new(), UpAxis::Y);
        assert!(
            t.world_from_body(&body(1, [0.0; 3], IDENTITY, Some(0)))
                .is_none()
        );
        assert!(
            t.world_from_body(&body(1, [0.0; 3], [0.0; 4], Some(1)))
                .is_none()
        );
        assert!(
            t.world_from_body(&body(1, [f32::NAN, 0.0, 0.0], IDENTITY, Some(1)))
                .is_none()
        );
        // Before 2.6 there is no flag: valid.
        assert!(
            t.world_from_body(&body(1, [0.0; 3], IDENTITY, None))
                .is_some()
        );
    }

    fn frame(bodies: Vec<RigidBodyData>) -> Frame {
        let mut f = Frame::empty(7, Version::new(3, 0));
        f.rigid_bodies = bodies;
        f
    }

    #[test]
    fn maps_by_id_then_name_then_unit_id() {
        let t = Tracker::new(
            vec![
                BodySelector::Id(54),
                BodySelector::Name("RaceQuad".into()),
                BodySelector::Name("husky".into()),
                BodySelector::Name("absent".into()),
            ],
            UpAxis::Z,
        );
        let names: HashMap<i32, String> = [(2, "RaceQuad"), (54, "crossbow"), (9, "husky")]
            .map(|(i, n)| (i, n.to_string()))
            .into();
        let f = frame(vec![
            body(2, [2.0, 0.0, 0.0], IDENTITY, Some(RB_TRACKING_VALID)),
            body(54, [54.0, 0.0, 0.0], IDENTITY, Some(RB_TRACKING_VALID)),
            body(9, [9.0, 0.0, 0.0], IDENTITY, Some(0)),
        ]);
        let mut out = [None; 4];
        t.update(&f, &names, 12.5, &mut out);
        let x = |o: &Option<Stamped>| o.map(|s| (s.pose.translation.x, s.stamp));
        assert_eq!(x(&out[0]), Some((54.0, 12.5)));
        assert_eq!(x(&out[1]), Some((2.0, 12.5)));
        assert_eq!(out[2], None, "tracked invalid");
        assert_eq!(out[3], None, "not in the frame");
        // Without names, only the id selector resolves.
        let mut out = [None; 4];
        t.update(&f, &HashMap::new(), 1.0, &mut out);
        assert!(out[0].is_some() && out[1].is_none());
    }

    #[test]
    fn selectors_come_from_the_config_and_ignore_calibration() {
        let text = r#"
[localisation]
source = "natnet"

[[unit]]
id = "husky"
[unit.base]
kind = "skid_steer"
rigid_body_id = 7
base_from_body = { p = [0.1, 0.0, 0.3], rpy_deg = [0, 0, 90] }
[unit.arm]
base_from_mount = {}
reach = { max_radius = 0.8 }

[[unit]]
id = "dingo"
[unit.base]
kind = "holonomic"
rigid_body = "Dingo RB"
[unit.arm]
base_from_mount = {}
reach = { max_radius = 0.8 }

[[unit]]
id = "spot"
[unit.base]
kind = "legged"
"#;
        let plan = crate::config::from_text(text, Path::new("t.toml")).expect("valid");
        let crate::config::LocalisationPlan::NatNet(natnet) = plan.backends.localisation else {
            panic!("localised by Motive");
        };
        let selectors = natnet.bodies;
        assert_eq!(
            selectors,
            vec![
                BodySelector::Id(7),
                BodySelector::Name("Dingo RB".into()),
                BodySelector::Name("spot".into()),
            ]
        );
        // The tracker outputs the body pose; the base_from_body offset is the core's business.
        let t = Tracker::new(selectors, UpAxis::Z);
        let f = frame(vec![body(7, [1.0, 2.0, 3.0], IDENTITY, Some(1))]);
        let mut out = [None; 3];
        t.update(&f, &HashMap::new(), 0.0, &mut out);
        let pose = out[0].expect("tracked").pose;
        assert!(close(&pose.translation.vector, [1.0, 2.0, 3.0]));
        assert!(pose.rotation.angle() < 1e-9);
    }
}
