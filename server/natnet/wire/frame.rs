//! Decoding FRAMEOFDATA: [`parse_frame`] with a known version, [`infer_frame`] when the version
//! is unknown, and the readers of its sections (rigid bodies, markers, analog channels).

use super::reader::{QUAT, Reader, VEC3, repeat};
use super::{
    AnalogData, AssetData, BodyMarker, CameraTicks, Frame, FrameLayout, LabeledMarker,
    MarkerSetData, PrecisionTime, RigidBodyData, SkeletonData, Version, WireError,
};

/// Decodes a FRAMEOFDATA payload with `version`'s layout; it must end exactly with a zero
/// end-of-data tag.
pub fn parse_frame(payload: &[u8], version: Version) -> Result<Frame, WireError> {
    version.check_supported()?;
    let mut r = Reader::payload(payload);
    let frame = frame_body(&mut r, version)?;
    r.finish("frame")?;
    Ok(frame)
}

/// Decodes a FRAMEOFDATA payload of unknown version: tries `preferred` (e.g. the layout the
/// last frame had), then [`FrameLayout::INFERENCE_ORDER`] (newest first), and accepts the first
/// layout that decodes the payload exactly to a zero end-of-data tag.
///
/// Layouts differ enough (4.1+ section sizes, 3.0+ tick stamps, 2.x per-body marker arrays)
/// that a real frame fits only its own; when several fit (only contrived frames do) the order
/// decides.
pub fn infer_frame(
    payload: &[u8],
    preferred: Option<FrameLayout>,
) -> Result<(FrameLayout, Frame), WireError> {
    let mut attempts = Vec::new();
    for layout in preferred.into_iter().chain(FrameLayout::INFERENCE_ORDER) {
        if attempts.iter().any(|(l, _)| *l == layout) {
            continue;
        }
        match parse_frame(payload, layout.version()) {
            Ok(frame) => return Ok((layout, frame)),
            Err(e) => attempts.push((layout, e)),
        }
    }
    Err(WireError::NoLayoutFits {
        what: "frame",
        attempts: attempts
            .iter()
            .map(|(l, e)| format!("as {l}: {e}"))
            .collect::<Vec<_>>()
            .join("; "),
    })
}

fn frame_body(r: &mut Reader<'_>, v: Version) -> Result<Frame, WireError> {
    let frame_number = r.i32("frame number")?;
    let marker_sets = section(r, v, "marker set", 5, |r| {
        let name = r.cstr("marker set name")?;
        let n = r.count("marker set marker count", VEC3)?;
        let markers = repeat(n, || r.vec3("marker set marker"))?;
        Ok(MarkerSetData { name, markers })
    })?;
    let other_markers = section(r, v, "other marker", VEC3, |r| r.vec3("other marker"))?;
    let rigid_bodies = section(r, v, "rigid body", rigid_body_size(v), |r| rigid_body(r, v))?;
    let skeletons = if v.at_least(2, 1) {
        section(r, v, "skeleton", 8, |r| {
            let id = r.i32("skeleton id")?;
            let n = r.count("skeleton bone count", rigid_body_size(v))?;
            let bones = repeat(n, || rigid_body(r, v))?;
            Ok(SkeletonData { id, bones })
        })?
    } else {
        Vec::new()
    };
    let assets = if v.at_least(4, 1) {
        section(r, v, "asset", 12, |r| {
            let id = r.i32("asset id")?;
            let n = r.count("asset rigid body count", rigid_body_size(v))?;
            let rigid_bodies = repeat(n, || rigid_body(r, v))?;
            let n = r.count("asset marker count", labeled_marker_size(v))?;
            let markers = repeat(n, || labeled_marker(r, v))?;
            Ok(AssetData {
                id,
                rigid_bodies,
                markers,
            })
        })?
    } else {
        Vec::new()
    };
    let labeled_markers = if v.at_least(2, 3) {
        section(r, v, "labeled marker", labeled_marker_size(v), |r| {
            labeled_marker(r, v)
        })?
    } else {
        Vec::new()
    };
    let force_plates = if v.at_least(2, 9) {
        section(r, v, "force plate", 8, |r| analog(r, "force plate"))?
    } else {
        Vec::new()
    };
    let devices = if v.at_least(2, 11) {
        section(r, v, "device", 8, |r| analog(r, "device"))?
    } else {
        Vec::new()
    };
    let legacy_latency = if v.at_least(3, 0) {
        None
    } else {
        Some(r.f32("legacy latency")?)
    };
    let timecode = r.u32("timecode")?;
    let timecode_subframe = r.u32("timecode subframe")?;
    let timestamp = if v.at_least(2, 7) {
        Some(r.f64("timestamp")?)
    } else if v.at_least(2, 6) {
        Some(f64::from(r.f32("timestamp")?))
    } else {
        None
    };
    let ticks = if v.at_least(3, 0) {
        Some(CameraTicks {
            mid_exposure: r.u64("mid-exposure ticks")?,
            data_received: r.u64("data-received ticks")?,
            transmit: r.u64("transmit ticks")?,
        })
    } else {
        None
    };
    let precision_time = if v.at_least(4, 1) {
        Some(PrecisionTime {
            seconds: r.u32("precision timestamp seconds")?,
            fraction: r.u32("precision timestamp fraction")?,
        })
    } else {
        None
    };
    let params = if v.at_least(2, 6) {
        Some(r.u16("frame params")?)
    } else {
        None
    };
    let tag_at = r.offset();
    let tag = r.i32("end-of-data tag")?;
    if tag != 0 {
        return Err(WireError::BadEndTag {
            offset: tag_at,
            value: tag,
        });
    }
    Ok(Frame {
        frame_number,
        marker_sets,
        other_markers,
        rigid_bodies,
        skeletons,
        assets,
        labeled_markers,
        force_plates,
        devices,
        legacy_latency,
        timecode,
        timecode_subframe,
        timestamp,
        ticks,
        precision_time,
        params,
    })
}

/// A counted frame section: `count`, in 4.1+ an i32 byte size of the rest, then the items.
fn section<'a, T>(
    r: &mut Reader<'a>,
    v: Version,
    what: &'static str,
    min_item: usize,
    mut item: impl FnMut(&mut Reader<'a>) -> Result<T, WireError>,
) -> Result<Vec<T>, WireError> {
    let count_at = r.offset();
    let count = r.i32(what)?;
    if v.at_least(4, 1) {
        let mut body = r.sized(what)?;
        let n = body.check_count(what, count_at, count, min_item)?;
        let items = repeat(n, || item(&mut body))?;
        body.finish_section(what)?;
        Ok(items)
    } else {
        let n = r.check_count(what, count_at, count, min_item)?;
        repeat(n, || item(r))
    }
}

/// Smallest wire size of a rigid body entry in `v` (for count checks).
fn rigid_body_size(v: Version) -> usize {
    let legacy_markers = if v.at_least(3, 0) { 0 } else { 4 };
    let params = if v.at_least(2, 6) { 2 } else { 0 };
    4 + VEC3 + QUAT + legacy_markers + 4 + params
}

fn labeled_marker_size(v: Version) -> usize {
    let params = if v.at_least(2, 6) { 2 } else { 0 };
    let residual = if v.at_least(3, 0) { 4 } else { 0 };
    4 + VEC3 + 4 + params + residual
}

fn rigid_body(r: &mut Reader<'_>, v: Version) -> Result<RigidBodyData, WireError> {
    let id = r.i32("rigid body id")?;
    let position = r.vec3("rigid body position")?;
    let orientation = r.quat("rigid body orientation")?;
    let markers = if v.at_least(3, 0) {
        Vec::new()
    } else {
        let n = r.count("rigid body marker count", VEC3 + 4 + 4)?;
        let positions = repeat(n, || r.vec3("rigid body marker position"))?;
        let ids = repeat(n, || r.i32("rigid body marker id"))?;
        let sizes = repeat(n, || r.f32("rigid body marker size"))?;
        positions
            .into_iter()
            .zip(ids)
            .zip(sizes)
            .map(|((position, id), size)| BodyMarker { position, id, size })
            .collect()
    };
    let mean_error = r.f32("rigid body mean error")?;
    let params = if v.at_least(2, 6) {
        Some(r.u16("rigid body params")?)
    } else {
        None
    };
    Ok(RigidBodyData {
        id,
        position,
        orientation,
        markers,
        mean_error,
        params,
    })
}

fn labeled_marker(r: &mut Reader<'_>, v: Version) -> Result<LabeledMarker, WireError> {
    Ok(LabeledMarker {
        id: r.i32("labeled marker id")?,
        position: r.vec3("labeled marker position")?,
        size: r.f32("labeled marker size")?,
        params: if v.at_least(2, 6) {
            Some(r.u16("labeled marker params")?)
        } else {
            None
        },
        residual: if v.at_least(3, 0) {
            Some(r.f32("labeled marker residual")?)
        } else {
            None
        },
    })
}

fn analog(r: &mut Reader<'_>, what: &'static str) -> Result<AnalogData, WireError> {
    let id = r.i32(what)?;
    let n = r.count("channel count", 4)?;
    let channels = repeat(n, || {
        let frames = r.count("channel sample count", 4)?;
        repeat(frames, || r.f32("channel sample"))
    })?;
    Ok(AnalogData { id, channels })
}
