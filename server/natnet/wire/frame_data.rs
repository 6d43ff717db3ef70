//! What one FRAMEOFDATA holds: [`Frame`] and its rigid bodies, markers, skeletons, assets,
//! analog channels and time stamps, as decoded (Motive's frame and units).

use super::{FRAME_MODELS_CHANGED, RB_TRACKING_VALID, Version};

/// One marker of a pre-3.0 rigid body (the per-body marker arrays removed in 3.0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMarker {
    /// Position, metres.
    pub position: [f32; 3],
    /// Marker id.
    pub id: i32,
    /// Marker size, metres.
    pub size: f32,
}

/// One rigid body (or skeleton bone, or asset body) in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyData {
    /// Streaming id (for bones `skeleton_id << 16 | bone_id`).
    pub id: i32,
    /// Position, metres, in Motive's frame.
    pub position: [f32; 3],
    /// Orientation quaternion as x, y, z, w, in Motive's frame.
    pub orientation: [f32; 4],
    /// Pre-3.0 only: the body's markers (empty from 3.0).
    pub markers: Vec<BodyMarker>,
    /// Mean marker error, metres.
    pub mean_error: f32,
    /// Params (2.6+): bit 0 = tracking valid. `None` before 2.6.
    pub params: Option<u16>,
}

impl RigidBodyData {
    /// True when Motive tracked the body in this frame (params bit 0).
    ///
    /// Streams before 2.6 carry no params and so no flag: their bodies are treated as valid,
    /// because nothing on the wire says otherwise (an untracked body then shows its last or a
    /// zero pose; check the mean error if that matters).
    pub fn tracking_valid(&self) -> bool {
        self.params.is_none_or(|p| p & RB_TRACKING_VALID != 0)
    }
}

/// A named marker set's markers in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSetData {
    /// Marker set name.
    pub name: String,
    /// Marker positions, metres.
    pub markers: Vec<[f32; 3]>,
}

/// A skeleton in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonData {
    /// Skeleton id.
    pub id: i32,
    /// Bones.
    pub bones: Vec<RigidBodyData>,
}

/// A labeled marker in a frame (also the marker entries of assets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabeledMarker {
    /// `model_id << 16 | marker_id` (model 0 = unlabeled).
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Diameter, metres.
    pub size: f32,
    /// Params (2.6+): 0x01 occluded, 0x02 point-cloud solved, 0x04 model solved, …
    pub params: Option<u16>,
    /// Residual, metres per ray (3.0+).
    pub residual: Option<f32>,
}

/// A trained markerset asset in a frame (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetData {
    /// Asset id.
    pub id: i32,
    /// Its rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Its markers.
    pub markers: Vec<LabeledMarker>,
}

/// A force plate's or device's channels in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalogData {
    /// Plate or device id.
    pub id: i32,
    /// Per channel, the samples of this frame.
    pub channels: Vec<Vec<f32>>,
}

/// The server's high-resolution clock ticks of a 3.0+ frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CameraTicks {
    /// Camera mid-exposure.
    pub mid_exposure: u64,
    /// Camera data received by Motive.
    pub data_received: u64,
    /// Frame transmitted.
    pub transmit: u64,
}

/// The 4.1+ precision timestamp (e.g. PTP).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrecisionTime {
    /// Seconds.
    pub seconds: u32,
    /// Fractional seconds.
    pub fraction: u32,
}

/// One FRAMEOFDATA, every section decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame number.
    pub frame_number: i32,
    /// Named marker sets.
    pub marker_sets: Vec<MarkerSetData>,
    /// Legacy "other" (unlabeled) markers.
    pub other_markers: Vec<[f32; 3]>,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Skeletons (2.1+).
    pub skeletons: Vec<SkeletonData>,
    /// Assets (4.1+).
    pub assets: Vec<AssetData>,
    /// Labeled markers (2.3+).
    pub labeled_markers: Vec<LabeledMarker>,
    /// Force plates (2.9+).
    pub force_plates: Vec<AnalogData>,
    /// Devices (2.11+).
    pub devices: Vec<AnalogData>,
    /// Pre-3.0 only: the raw `fLatency` field. Its meaning varied (Motive 1.7 and 1.9 put the
    /// frame timestamp there), so it is reported but never used as a latency.
    pub legacy_latency: Option<f32>,
    /// SMPTE timecode (hh<<24 | mm<<16 | ss<<8 | frame).
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// Seconds since Motive started (2.6+; f32 on the wire in 2.6).
    pub timestamp: Option<f64>,
    /// Tick stamps (3.0+).
    pub ticks: Option<CameraTicks>,
    /// Precision timestamp (4.1+).
    pub precision_time: Option<PrecisionTime>,
    /// Frame params (2.6+): [`FRAME_RECORDING`](super::FRAME_RECORDING), [`FRAME_MODELS_CHANGED`],
    /// others informational.
    pub params: Option<u16>,
}

impl Frame {
    /// An empty frame (no data, zero stamps) in the shape of `version`'s layout: the start of a
    /// synthetic frame.
    pub fn empty(frame_number: i32, version: Version) -> Frame {
        Frame {
            frame_number,
            marker_sets: Vec::new(),
            other_markers: Vec::new(),
            rigid_bodies: Vec::new(),
            skeletons: Vec::new(),
            assets: Vec::new(),
            labeled_markers: Vec::new(),
            force_plates: Vec::new(),
            devices: Vec::new(),
            legacy_latency: (!version.at_least(3, 0)).then_some(0.0),
            timecode: 0,
            timecode_subframe: 0,
            timestamp: version.at_least(2, 6).then_some(0.0),
            ticks: version.at_least(3, 0).then_some(CameraTicks {
                mid_exposure: 0,
                data_received: 0,
                transmit: 0,
            }),
            precision_time: version.at_least(4, 1).then_some(PrecisionTime {
                seconds: 0,
                fraction: 0,
            }),
            params: version.at_least(2, 6).then_some(0),
        }
    }

    /// The model-list-changed bit: request the model definitions again.
    pub fn models_changed(&self) -> bool {
        self.params.is_some_and(|p| p & FRAME_MODELS_CHANGED != 0)
    }

    /// System latency, camera mid-exposure to transmit, seconds, given the server's clock
    /// (SERVERINFO); `None` before 3.0, without a clock, or when the stamps run backwards.
    pub fn latency_s(&self, clock_hz: Option<u64>) -> Option<f64> {
        let t = self.ticks?;
        ticks_to_s(t.transmit.checked_sub(t.mid_exposure)?, clock_hz?)
    }

    /// Software latency, data received to transmit, seconds (as [`Frame::latency_s`]).
    pub fn software_latency_s(&self, clock_hz: Option<u64>) -> Option<f64> {
        let t = self.ticks?;
        ticks_to_s(t.transmit.checked_sub(t.data_received)?, clock_hz?)
    }
}

fn ticks_to_s(ticks: u64, clock_hz: u64) -> Option<f64> {
    (clock_hz > 0).then(|| ticks as f64 / clock_hz as f64)
}
