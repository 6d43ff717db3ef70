//! Decoding MODELDEF: [`parse_model_defs`] with a known version, [`infer_model_defs`] (the most
//! plausible exact fit) when the version is unknown, and the description readers.

use super::reader::{QUAT, Reader, VEC3, repeat};
use super::{
    AssetDesc, AssetMarkerDesc, BodyMarkerDesc, CameraDesc, DataDescription, DeviceDesc,
    ForcePlateDesc, MarkerSetDesc, ModelDefs, RigidBodyDesc, SkeletonDesc, Version, WireError,
};

/// Decodes a MODELDEF payload with `version`'s layout; it must be consumed exactly.
pub fn parse_model_defs(payload: &[u8], version: Version) -> Result<ModelDefs, WireError> {
    version.check_supported()?;
    let mut r = Reader::payload(payload);
    let sized = version.at_least(4, 1);
    // Each description takes at least its type and, in 4.1+, its size (an unknown type's
    // body may be empty), or else 5 bytes of body (an empty marker set).
    let n = r.count("dataset count", if sized { 8 } else { 9 })?;
    // Descriptions are large in memory: grow with what actually decodes.
    let mut descriptions = Vec::new();
    for _ in 0..n {
        let at = r.offset();
        let kind = r.i32("data description type")?;
        let description = if sized {
            let mut body = r.sized("data description size")?;
            let d = description(&mut body, kind, at, version, true)?;
            body.finish_section("data description")?;
            d
        } else {
            description(&mut r, kind, at, version, false)?
        };
        descriptions.push(description);
    }
    r.finish("model definitions")?;
    Ok(ModelDefs { descriptions })
}

/// The model-definition versions [`infer_model_defs`] tries, newest first: each stands for a
/// distinct layout (4.2 rotation offsets, 4.1 sizes, 4.0 marker names, 3.0 marker lists, and
/// 2.0 for all of 2.x, which has none of these).
pub const MODELDEF_INFERENCE_ORDER: [Version; 5] = [
    Version::new(4, 2),
    Version::new(4, 1),
    Version::new(4, 0),
    Version::new(3, 0),
    Version::new(2, 0),
];

/// The model-definition layout a version uses, for messages: "2.x", "3.0-3.1", "4.0", "4.1",
/// "4.2+".
pub fn model_defs_layout(version: Version) -> &'static str {
    if version.at_least(4, 2) {
        "4.2+"
    } else if version.at_least(4, 1) {
        "4.1"
    } else if version.at_least(4, 0) {
        "4.0"
    } else if version.at_least(3, 0) {
        "3.0-3.1"
    } else {
        "2.x"
    }
}

/// Decodes a MODELDEF payload of unknown version with each of [`MODELDEF_INFERENCE_ORDER`] and
/// keeps, among those that consume it exactly, the most plausible one (fewest empty or
/// garbled names, non-finite numbers and non-unit camera quaternions; ties go to the newer).
///
/// Plausibility matters here, unlike for frames: a 3.0 description read as 4.0 can end exactly
/// by coincidence, taking the next description's type bytes (zeros) for empty marker names.
pub fn infer_model_defs(payload: &[u8]) -> Result<(Version, ModelDefs), WireError> {
    let mut attempts = Vec::new();
    let mut best: Option<(usize, Version, ModelDefs)> = None;
    for version in MODELDEF_INFERENCE_ORDER {
        match parse_model_defs(payload, version) {
            Ok(defs) => {
                let score = implausibility(&defs);
                if best.as_ref().is_none_or(|(s, _, _)| score < *s) {
                    best = Some((score, version, defs));
                }
            }
            Err(e) => attempts.push(format!("as {version}: {e}")),
        }
    }
    match best {
        Some((_, version, defs)) => Ok((version, defs)),
        None => Err(WireError::NoLayoutFits {
            what: "model definition",
            attempts: attempts.join("; "),
        }),
    }
}

/// How many things in `defs` look like a misread: empty or garbled names, non-finite numbers,
/// camera orientations that are not unit quaternions.
pub(super) fn implausibility(defs: &ModelDefs) -> usize {
    fn name(n: &str) -> usize {
        usize::from(n.is_empty() || n.chars().any(|c| c.is_control() || c == '\u{fffd}'))
    }
    fn floats(v: &[f32]) -> usize {
        v.iter().filter(|x| !x.is_finite()).count()
    }
    fn body(rb: &RigidBodyDesc) -> usize {
        name(&rb.name)
            + floats(&rb.offset)
            + rb.rotation_offset.map_or(0, |q| floats(&q))
            + rb.markers
                .iter()
                .map(|m| floats(&m.position) + m.name.as_deref().map_or(0, name))
                .sum::<usize>()
    }
    defs.descriptions
        .iter()
        .map(|d| match d {
            DataDescription::MarkerSet(m) => {
                name(&m.name) + m.markers.iter().map(|n| name(n)).sum::<usize>()
            }
            DataDescription::RigidBody(rb) => body(rb),
            DataDescription::Skeleton(s) => name(&s.name) + s.bones.iter().map(body).sum::<usize>(),
            DataDescription::Camera(c) => {
                let norm: f32 = c.orientation.iter().map(|q| q * q).sum();
                name(&c.name)
                    + floats(&c.position)
                    + floats(&c.orientation)
                    + usize::from((norm - 1.0).abs() > 1e-3)
            }
            DataDescription::Asset(a) => {
                name(&a.name)
                    + a.rigid_bodies.iter().map(body).sum::<usize>()
                    + a.markers
                        .iter()
                        .map(|m| name(&m.name) + floats(&m.position))
                        .sum::<usize>()
            }
            DataDescription::ForcePlate(_)
            | DataDescription::Device(_)
            | DataDescription::Unknown { .. } => 0,
        })
        .sum()
}

/// One description body; `kind_at` is where its type was read (for errors).
fn description(
    r: &mut Reader<'_>,
    kind: i32,
    kind_at: usize,
    v: Version,
    sized: bool,
) -> Result<DataDescription, WireError> {
    let at = kind_at;
    let unknown = |reason| WireError::UnknownDescription {
        kind,
        offset: at,
        reason,
    };
    Ok(match kind {
        0 => {
            let name = r.cstr("marker set name")?;
            let n = r.count("marker set name count", 1)?;
            let markers = repeat(n, || r.cstr("marker name"))?;
            DataDescription::MarkerSet(MarkerSetDesc { name, markers })
        }
        1 => DataDescription::RigidBody(rigid_body_desc(r, v)?),
        2 => {
            let name = r.cstr("skeleton name")?;
            let id = r.i32("skeleton id")?;
            let n = r.count("skeleton bone count", rigid_body_desc_size(v))?;
            let bones = repeat(n, || rigid_body_desc(r, v))?;
            DataDescription::Skeleton(SkeletonDesc { name, id, bones })
        }
        3 if v.at_least(3, 0) => {
            let id = r.i32("force plate id")?;
            let serial = r.cstr("force plate serial")?;
            let width = r.f32("force plate width")?;
            let length = r.f32("force plate length")?;
            let origin = r.vec3("force plate origin")?;
            let calibration = repeat(144, || r.f32("force plate calibration"))?;
            let corners = [
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
                r.vec3("force plate corner")?,
            ];
            let plate_type = r.i32("force plate type")?;
            let channel_data_type = r.i32("force plate channel data type")?;
            let n = r.count("force plate channel count", 1)?;
            let channels = repeat(n, || r.cstr("force plate channel name"))?;
            DataDescription::ForcePlate(ForcePlateDesc {
                id,
                serial,
                width,
                length,
                origin,
                calibration,
                corners,
                plate_type,
                channel_data_type,
                channels,
            })
        }
        4 if v.at_least(3, 0) => {
            let id = r.i32("device id")?;
            let name = r.cstr("device name")?;
            let serial = r.cstr("device serial")?;
            let device_type = r.i32("device type")?;
            let channel_data_type = r.i32("device channel data type")?;
            let n = r.count("device channel count", 1)?;
            let channels = repeat(n, || r.cstr("device channel name"))?;
            DataDescription::Device(DeviceDesc {
                id,
                name,
                serial,
                device_type,
                channel_data_type,
                channels,
            })
        }
        3 | 4 => {
            return Err(unknown(
                "a force plate or device description, whose layout before 3.0 is not known",
            ));
        }
        5 => DataDescription::Camera(CameraDesc {
            name: r.cstr("camera name")?,
            position: r.vec3("camera position")?,
            orientation: r.quat("camera orientation")?,
        }),
        6 if v.at_least(4, 1) => {
            let name = r.cstr("asset name")?;
            let asset_type = r.i32("asset type")?;
            let id = r.i32("asset id")?;
            let n = r.count("asset rigid body count", rigid_body_desc_size(v))?;
            let rigid_bodies = repeat(n, || rigid_body_desc(r, v))?;
            let n = r.count("asset marker count", 1 + 4 + VEC3 + 4 + 2)?;
            let markers = repeat(n, || {
                Ok(AssetMarkerDesc {
                    name: r.cstr("asset marker name")?,
                    id: r.i32("asset marker id")?,
                    position: r.vec3("asset marker position")?,
                    size: r.f32("asset marker size")?,
                    params: r.u16("asset marker params")?,
                })
            })?;
            DataDescription::Asset(AssetDesc {
                name,
                asset_type,
                id,
                rigid_bodies,
                markers,
            })
        }
        _ if sized => DataDescription::Unknown {
            kind,
            body: r.rest().to_vec(),
        },
        _ => {
            return Err(unknown(
                "unknown before 4.1, where descriptions have no size to skip them by",
            ));
        }
    })
}

fn rigid_body_desc_size(v: Version) -> usize {
    let rotation = if v.at_least(4, 2) { QUAT } else { 0 };
    let markers = if v.at_least(3, 0) { 4 } else { 0 };
    1 + 4 + 4 + VEC3 + rotation + markers
}

fn rigid_body_desc(r: &mut Reader<'_>, v: Version) -> Result<RigidBodyDesc, WireError> {
    let name = r.cstr("rigid body name")?;
    let id = r.i32("rigid body id")?;
    let parent_id = r.i32("rigid body parent id")?;
    let offset = r.vec3("rigid body offset")?;
    let rotation_offset = if v.at_least(4, 2) {
        Some(r.quat("rigid body rotation offset")?)
    } else {
        None
    };
    let markers = if v.at_least(3, 0) {
        let names = v.at_least(4, 0);
        let per_marker = VEC3 + 4 + usize::from(names);
        let n = r.count("rigid body marker count", per_marker)?;
        let positions = repeat(n, || r.vec3("rigid body marker position"))?;
        let labels = repeat(n, || r.i32("rigid body marker required label"))?;
        let marker_names = if names {
            repeat(n, || r.cstr("rigid body marker name").map(Some))?
        } else {
            vec![None; n]
        };
        positions
            .into_iter()
            .zip(labels)
            .zip(marker_names)
            .map(|((position, required_label), name)| BodyMarkerDesc {
                position,
                required_label,
                name,
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(RigidBodyDesc {
        name,
        id,
        parent_id,
        offset,
        rotation_offset,
        markers,
    })
}
