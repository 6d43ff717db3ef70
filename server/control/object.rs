//! The held object and the one rule every grasping arm follows (DESIGN §4).
//!
//! The object O is established from the end-effector poses of the grasp set: centre at the mean
//! EE position; for two arms its y axis runs from the second EE to the first, z is world up made
//! orthogonal to it, x = y × z, diameter D = EE distance; for three or more, y points from the
//! centre to the first EE (horizontal), z is up, D = twice the largest distance to the centre.
//! Each grasp `object_from_ee = inverse(world_from_object) * world_from_ee` is then constant, and
//! every tick each grasping arm's target is `mount_from_ee* = inverse(world_from_mount) *
//! world_from_object * object_from_ee`: one rigid transform, no Euler angles (this replaces the
//! paper's Eqs. 10-14).

use crate::geometry::{Iso, up};
use crate::sets::ArmSet;
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Smallest EE separation that defines an object, metres.
pub(crate) const MIN_GRASP_SEPARATION: f64 = 1e-3;

/// A rigid object held by the arms of a grasp set.
#[derive(Clone, Debug, PartialEq)]
pub struct HeldObject {
    /// The object frame in the world.
    pub world_from_object: Iso,
    /// Sphere diameter, metres.
    pub diameter: f64,
    /// The arms holding it (bit i = arm i).
    pub grasp: ArmSet,
    /// Each grasping arm's EE in the object frame (`G_i`), in arm order.
    pub object_from_ee: Vec<(usize, Iso)>,
    /// Pairwise EE distances at establishment, for the strain, in `(i, j)` order of the grasp.
    rest_distances: Vec<f64>,
}

/// Why an object could not be established.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GraspError {
    /// Fewer than two EE poses.
    #[error("a grasp needs at least two end effectors")]
    TooFew,
    /// Two EEs are (nearly) at the same place.
    #[error("end effectors of {0} and {1} are closer than 1 mm: no object can be defined")]
    Coincident(usize, usize),
}

/// The object frame and diameter defined by EE positions (first EE first), or why not.
pub(crate) fn object_frame(positions: &[(usize, Vector3<f64>)]) -> Result<(Iso, f64), GraspError> {
    if positions.len() < 2 {
        return Err(GraspError::TooFew);
    }
    for (a, (ia, pa)) in positions.iter().enumerate() {
        for (ib, pb) in &positions[a + 1..] {
            if (pa - pb).norm() < MIN_GRASP_SEPARATION {
                return Err(GraspError::Coincident(*ia, *ib));
            }
        }
    }
    let c = positions.iter().map(|(_, p)| p).sum::<Vector3<f64>>() / positions.len() as f64;
    let (y, z, diameter) = if positions.len() == 2 {
        let d = positions[0].1 - positions[1].1;
        let y = d.normalize();
        // z: world up made orthogonal to y; if y is vertical, fall back to world x.
        let z = orthogonal_to(&up(), &y)
            .unwrap_or_else(|| orthogonal_to(&Vector3::x(), &y).unwrap_or_else(Vector3::y));
        (y, z, d.norm())
    } else {
        let horizontal = |v: Vector3<f64>| Vector3::new(v.x, v.y, 0.0);
        let y = positions
            .iter()
            .map(|(_, p)| horizontal(p - c))
            .find(|h| h.norm() > MIN_GRASP_SEPARATION)
            .map(|h| h.normalize())
            .unwrap_or_else(Vector3::y);
        let r = positions
            .iter()
            .map(|(_, p)| (p - c).norm())
            .fold(0.0, f64::max);
        (y, up(), 2.0 * r)
    };
    let x = y.cross(&z);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    Ok((Iso::from_parts(Translation3::from(c), rotation), diameter))
}

fn orthogonal_to(v: &Vector3<f64>, axis: &Vector3<f64>) -> Option<Vector3<f64>> {
    let o = v - axis * v.dot(axis);
    (o.norm() > 1e-6).then(|| o.normalize())
}

impl HeldObject {
    /// Establishes the object from the world EE poses of the grasp set's arms (arm order).
    pub fn establish(grasp: ArmSet, world_from_ee: &[(usize, Iso)]) -> Result<Self, GraspError> {
        let positions: Vec<(usize, Vector3<f64>)> = world_from_ee
            .iter()
            .map(|(i, p)| (*i, p.translation.vector))
            .collect();
        let (world_from_object, diameter) = object_frame(&positions)?;
        let object_from_world = world_from_object.inverse();
        let object_from_ee = world_from_ee
            .iter()
            .map(|(i, w)| (*i, object_from_world * w))
            .collect::<Vec<_>>();
        let rest_distances = pairwise(&positions.iter().map(|(_, p)| *p).collect::<Vec<_>>());
        Ok(HeldObject {
            world_from_object,
            diameter,
            grasp,
            object_from_ee,
            rest_distances,
        })
    }

    /// The world pose arm `arm`'s EE must have for the object at `world_from_object`.
    pub fn world_from_ee_at(&self, world_from_object: &Iso, arm: usize) -> Option<Iso> {
        self.object_from_ee
            .iter()
            .find(|(i, _)| *i == arm)
            .map(|(_, g)| world_from_object * g)
    }

    /// Grasp strain: the largest change of any pairwise EE distance from its value at
    /// establishment, metres (0 for a perfectly rigid grasp; measured EEs in the world, arm order).
    pub fn strain(&self, world_from_ee: &[Vector3<f64>]) -> f64 {
        pairwise(world_from_ee)
            .iter()
            .zip(&self.rest_distances)
            .map(|(d, d0)| (d - d0).abs())
            .fold(0.0, f64::max)
    }

    /// Arms of the grasp in order.
    pub fn arms(&self) -> impl Iterator<Item = usize> {
        self.grasp.iter()
    }
}

/// Distances between every pair of points, in `(i, j)` order with `i < j`.
pub(crate) fn pairwise(points: &[Vector3<f64>]) -> Vec<f64> {
    let mut d = Vec::with_capacity(points.len() * points.len().saturating_sub(1) / 2);
    for (a, pa) in points.iter().enumerate() {
        for pb in &points[a + 1..] {
            d.push((pa - pb).norm());
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation_rpy;
    use proptest::prelude::*;

    fn at(x: f64, y: f64, z: f64) -> Iso {
        Iso::translation(x, y, z)
    }

    #[test]
    fn two_arm_frame_follows_the_design() {
        // EE 1 at +y, EE 2 at -y: y axis from the second to the first, z up, x = y × z = +x.
        let obj = HeldObject::establish(
            ArmSet::from_bits(0b11),
            &[(0, at(1.0, 0.3, 0.5)), (1, at(1.0, -0.3, 0.5))],
        )
        .expect("ok");
        assert!((obj.diameter - 0.6).abs() < 1e-12);
        let r = obj.world_from_object.rotation;
        assert!((r * Vector3::y() - Vector3::y()).norm() < 1e-12);
        assert!((r * Vector3::z() - Vector3::z()).norm() < 1e-12);
        assert!((r * Vector3::x() - Vector3::x()).norm() < 1e-12);
        assert!(
            (obj.world_from_object.translation.vector - Vector3::new(1.0, 0.0, 0.5)).norm() < 1e-12
        );
    }

    #[test]
    fn vertical_and_coincident_grasps() {
        let obj = HeldObject::establish(
            ArmSet::from_bits(0b11),
            &[(0, at(0.0, 0.0, 1.0)), (1, at(0.0, 0.0, 0.0))],
        )
        .expect("vertical is fine");
        assert!(
            obj.world_from_object
                .rotation
                .coords
                .iter()
                .all(|v| v.is_finite())
        );
        assert_eq!(
            HeldObject::establish(
                ArmSet::from_bits(0b11),
                &[(0, at(0.0, 0.0, 0.0)), (1, at(0.0, 0.0, 0.0005))]
            ),
            Err(GraspError::Coincident(0, 1))
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]
        #[test]
        fn grasps_reproduce_the_ees(pts in prop::collection::vec((-2.0..2.0f64, -2.0..2.0f64, 0.0..2.0f64, -3.0..3.0f64), 2..6)) {
            let ees: Vec<(usize, Iso)> = pts.iter().enumerate()
                .map(|(i, (x, y, z, a))| (i, Iso::from_parts(Translation3::new(*x, *y, *z), rotation_rpy(*a, -*a, 0.5 * *a))))
                .collect();
            let grasp = ArmSet::full(ees.len());
            match HeldObject::establish(grasp, &ees) {
                Ok(obj) => {
                    let r = obj.world_from_object.rotation.to_rotation_matrix();
                    prop_assert!((r.matrix().determinant() - 1.0).abs() < 1e-9, "proper rotation");
                    for (i, w) in &ees {
                        let back = obj.world_from_ee_at(&obj.world_from_object, *i).expect("arm in grasp");
                        prop_assert!((back.translation.vector - w.translation.vector).norm() < 1e-9);
                        prop_assert!(back.rotation.angle_to(&w.rotation) < 1e-9);
                        // Every EE lies within the sphere.
                        let r = (w.translation.vector - obj.world_from_object.translation.vector).norm();
                        prop_assert!(r <= obj.diameter / 2.0 + 1e-9);
                    }
                    let pos: Vec<_> = ees.iter().map(|(_, p)| p.translation.vector).collect();
                    prop_assert!(obj.strain(&pos) < 1e-12);
                }
                Err(GraspError::Coincident(..)) => {}
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }
}
