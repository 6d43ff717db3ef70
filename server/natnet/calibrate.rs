//! Marker-to-base calibration: the `base_from_body` offset of a base whose markers' rigid body
//! (Motive's pivot) is not at the base frame (DESIGN §3; the paper spends a paragraph on it).
//!
//! Put the robot with its base frame at a known world pose (footprint centre on a floor mark,
//! heading along a floor line), sample the tracked body for a while, and solve
//! `world_from_base = world_from_body * inverse(base_from_body)` for
//! `base_from_body = inverse(world_from_base) * world_from_body`. `coop-teleop natnet calibrate`
//! does it through the console's own NatNet path (same axis conversion, same body mapping) and
//! prints the line to paste into the config.

use crate::geometry::{Iso, Planar};
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

/// The result of a calibration.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Calibration {
    /// The offset to put in `[unit.base] base_from_body`.
    pub base_from_body: Iso,
    /// Samples used.
    pub samples: usize,
    /// Standard deviation of the sampled body position, metres (how still it was).
    pub position_spread: f64,
    /// Largest angle of a sample from the mean orientation, radians.
    pub angle_spread: f64,
}

/// The mean of poses: mean position, normalised sign-aligned mean quaternion (accurate for
/// the small spread of a still body). `None` for no samples.
pub(crate) fn mean_pose(samples: &[Iso]) -> Option<Iso> {
    let first = samples.first()?;
    let n = samples.len() as f64;
    let p = samples
        .iter()
        .map(|s| s.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let q0 = first.rotation.coords;
    let q = samples
        .iter()
        .map(|s| {
            let c = s.rotation.coords;
            if c.dot(&q0) < 0.0 { -c } else { c }
        })
        .sum::<nalgebra::Vector4<f64>>()
        / n;
    let rotation = UnitQuaternion::try_new(Quaternion::from(q), 1e-9)?;
    Some(Iso::from_parts(Translation3::from(p), rotation))
}

/// Solves for `base_from_body` given where the base is and samples of `world_from_body`.
pub(crate) fn calibrate(world_from_base: &Iso, samples: &[Iso]) -> Option<Calibration> {
    let mean = mean_pose(samples)?;
    let n = samples.len() as f64;
    let var = samples
        .iter()
        .map(|s| (s.translation.vector - mean.translation.vector).norm_squared())
        .sum::<f64>()
        / n;
    let angle_spread = samples
        .iter()
        .map(|s| s.rotation.angle_to(&mean.rotation))
        .fold(0.0, f64::max);
    Some(Calibration {
        base_from_body: world_from_base.inverse() * mean,
        samples: samples.len(),
        position_spread: var.sqrt(),
        angle_spread,
    })
}

/// Parses `x,y,yaw_deg` (metres, degrees) into a level base pose on the floor.
pub(crate) fn parse_at(text: &str) -> Result<Iso, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().map_err(|e| format!("`{s}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, yaw] if v.iter().all(|a| a.is_finite()) => Ok(Planar {
            x,
            y,
            yaw: yaw.to_radians(),
        }
        .to_pose(0.0)),
        _ => Err(format!(
            "expected x,y,yaw_deg (three numbers), got `{text}`"
        )),
    }
}

/// The config line for a calibration.
pub(crate) fn config_line(c: &Calibration) -> String {
    let p = c.base_from_body.translation.vector;
    let (r, pi, y) = c.base_from_body.rotation.euler_angles();
    format!(
        "base_from_body = {{ p = [{:.4}, {:.4}, {:.4}], rpy_deg = [{:.2}, {:.2}, {:.2}] }}",
        p.x,
        p.y,
        p.z,
        r.to_degrees(),
        pi.to_degrees(),
        y.to_degrees()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation_rpy;

    #[test]
    fn recovers_a_known_offset_from_noisy_samples() {
        // Markers 0.3 m up and 5 cm back, tilted 2 degrees; the robot at (1, 2) facing 30 degrees.
        let base_from_body = Iso::from_parts(
            Translation3::new(-0.05, 0.0, 0.3),
            rotation_rpy(0.0, 2f64.to_radians(), 0.0),
        );
        let world_from_base = parse_at("1, 2, 30").expect("pose");
        let truth = world_from_base * base_from_body;
        let samples: Vec<Iso> = (0..200)
            .map(|k| {
                let e = 0.0005 * ((k as f64) * 1.7).sin();
                Iso::from_parts(
                    Translation3::from(truth.translation.vector + Vector3::new(e, -e, 0.5 * e)),
                    rotation_rpy(e, -e, e) * truth.rotation,
                )
            })
            .collect();
        let c = calibrate(&world_from_base, &samples).expect("calibration");
        let err = c.base_from_body.inverse() * base_from_body;
        assert!(
            err.translation.vector.norm() < 1e-4,
            "{:?}",
            c.base_from_body
        );
        assert!(err.rotation.angle() < 1e-3);
        assert!(c.position_spread < 0.001 && c.angle_spread < 0.002);
        // Applying it gives back the base pose, as the console will.
        let back = truth * c.base_from_body.inverse();
        assert!((back.translation.vector - world_from_base.translation.vector).norm() < 1e-4);
        assert!(
            config_line(&c).starts_with("base_from_body = { p = [-0.05"),
            "{}",
            config_line(&c)
        );
    }

    #[test]
    fn refuses_bad_input() {
        assert!(parse_at("1,2").is_err());
        assert!(parse_at("1,x,3").is_err());
        assert!(calibrate(&Iso::identity(), &[]).is_none());
    }
}
