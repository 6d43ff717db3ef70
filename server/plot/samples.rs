//! What the figures read from a recording: per recorded state, the mode, every base's pose
//! and formation error, every EE, and the object — decoded from the state's JSON (only those
//! fields), with times relative to the recording's first state.

use crate::replay::recording::{Recording, RecordingError};
use serde::Deserialize;

/// One recorded state, as the figures need it.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Sample {
    /// Controller time, seconds (made relative to the first state by [`read`]).
    pub(crate) time: f64,
    /// The mode.
    pub(crate) mode: Mode,
    /// Every unit, in config order.
    pub(crate) robots: Vec<Robot>,
    /// The object.
    pub(crate) object: Option<Object>,
}

/// The mode.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Mode {
    /// Group number.
    pub(crate) group: u8,
}

/// One unit.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Robot {
    /// Its base.
    pub(crate) base: Option<Base>,
    /// Its arm.
    pub(crate) arm: Option<Arm>,
}

/// A pose.
#[derive(Clone, Copy, Debug, Deserialize)]
pub(crate) struct Pose {
    /// Position, metres.
    pub(crate) p: [f64; 3],
}

/// A base.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Base {
    /// Last known pose.
    pub(crate) pose: Option<Pose>,
    /// A follower's formation error.
    pub(crate) formation_error: Option<FormationError>,
}

/// A follower's formation error.
#[derive(Clone, Copy, Debug, Deserialize)]
pub(crate) struct FormationError {
    /// Metres.
    pub(crate) position: f64,
    /// Radians.
    pub(crate) heading: f64,
}

/// An arm.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Arm {
    /// Measured EE.
    pub(crate) ee: Option<Pose>,
}

/// The object.
#[derive(Clone, Debug, Deserialize)]
pub(crate) struct Object {
    /// Held by the grasp set.
    pub(crate) held: bool,
    /// Centre, metres.
    pub(crate) center: [f64; 3],
    /// Measured strain, metres.
    pub(crate) strain_measured: f64,
    /// The simulator's strain, metres.
    pub(crate) strain_simulated: Option<f64>,
}

/// Every state of `rec` with a time in `[from, to]` seconds after its first state (all when
/// `None`), times relative to that first state.
pub(crate) fn read(
    rec: &Recording,
    from: Option<f64>,
    to: Option<f64>,
) -> Result<Vec<Sample>, RecordingError> {
    let start = rec.start();
    let (from, to) = (
        from.unwrap_or(f64::NEG_INFINITY),
        to.unwrap_or(f64::INFINITY),
    );
    let mut out = Vec::new();
    for chunk in 0..rec.chunk_count() {
        for text in rec.chunk_states(chunk)? {
            let Ok(mut s) = serde_json::from_str::<Sample>(&text) else {
                continue;
            };
            s.time -= start;
            if (from..=to).contains(&s.time) {
                out.push(s);
            }
        }
    }
    out.sort_by(|a, b| a.time.total_cmp(&b.time));
    Ok(out)
}
