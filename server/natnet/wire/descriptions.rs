//! What MODELDEF holds: [`ModelDefs`], the list of [`DataDescription`]s (marker sets, rigid
//! bodies, skeletons, force plates, devices, cameras, assets) in wire order.

/// A marker set description.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSetDesc {
    /// Name.
    pub name: String,
    /// Marker names.
    pub markers: Vec<String>,
}

/// One marker of a rigid-body description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct BodyMarkerDesc {
    /// Position in the body frame, metres.
    pub position: [f32; 3],
    /// Required active label (0 = none).
    pub required_label: i32,
    /// Marker name (4.0+).
    pub name: Option<String>,
}

/// A rigid-body description (also skeleton bones and asset bodies).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyDesc {
    /// Name.
    pub name: String,
    /// Streaming id.
    pub id: i32,
    /// Parent id (-1 = none).
    pub parent_id: i32,
    /// Offset from the parent, metres.
    pub offset: [f32; 3],
    /// Rotation offset from the parent, x, y, z, w (4.2+).
    pub rotation_offset: Option<[f32; 4]>,
    /// Markers (3.0+; empty before).
    pub markers: Vec<BodyMarkerDesc>,
}

/// A skeleton description.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonDesc {
    /// Name.
    pub name: String,
    /// Id.
    pub id: i32,
    /// Bone descriptions (parent ids give the hierarchy).
    pub bones: Vec<RigidBodyDesc>,
}

/// A force plate description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct ForcePlateDesc {
    /// Id.
    pub id: i32,
    /// Serial number.
    pub serial: String,
    /// Width.
    pub width: f32,
    /// Length.
    pub length: f32,
    /// Electrical centre offset.
    pub origin: [f32; 3],
    /// 12×12 calibration matrix, row-major.
    pub calibration: Vec<f32>,
    /// Four corners.
    pub corners: [[f32; 3]; 4],
    /// Plate type.
    pub plate_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channels: Vec<String>,
}

/// A device description (3.0+).
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceDesc {
    /// Id.
    pub id: i32,
    /// Name.
    pub name: String,
    /// Serial number.
    pub serial: String,
    /// Device type.
    pub device_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channels: Vec<String>,
}

/// A camera description.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraDesc {
    /// Name ("Prime 13 #28108").
    pub name: String,
    /// Position, metres.
    pub position: [f32; 3],
    /// Orientation x, y, z, w.
    pub orientation: [f32; 4],
}

/// One marker of an asset description (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetMarkerDesc {
    /// Name.
    pub name: String,
    /// Id.
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Size, metres.
    pub size: f32,
    /// Params (bit 0 = active).
    pub params: u16,
}

/// An asset (trained markerset) description (4.1+).
#[derive(Clone, Debug, PartialEq)]
pub struct AssetDesc {
    /// Name.
    pub name: String,
    /// Asset type (1 = trained markerset).
    pub asset_type: i32,
    /// Id.
    pub id: i32,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyDesc>,
    /// Markers.
    pub markers: Vec<AssetMarkerDesc>,
}

/// One data description of MODELDEF.
#[derive(Clone, Debug, PartialEq)]
pub enum DataDescription {
    /// Type 0.
    MarkerSet(MarkerSetDesc),
    /// Type 1.
    RigidBody(RigidBodyDesc),
    /// Type 2.
    Skeleton(SkeletonDesc),
    /// Type 3.
    ForcePlate(ForcePlateDesc),
    /// Type 4.
    Device(DeviceDesc),
    /// Type 5.
    Camera(CameraDesc),
    /// Type 6 (4.1+).
    Asset(AssetDesc),
    /// A type this parser does not know, skipped thanks to its 4.1+ size field.
    Unknown {
        /// The type.
        kind: i32,
        /// Its raw body.
        body: Vec<u8>,
    },
}

impl DataDescription {
    /// The wire type number.
    pub fn kind(&self) -> i32 {
        match self {
            DataDescription::MarkerSet(_) => 0,
            DataDescription::RigidBody(_) => 1,
            DataDescription::Skeleton(_) => 2,
            DataDescription::ForcePlate(_) => 3,
            DataDescription::Device(_) => 4,
            DataDescription::Camera(_) => 5,
            DataDescription::Asset(_) => 6,
            DataDescription::Unknown { kind, .. } => *kind,
        }
    }
}

/// MODELDEF: the data descriptions, in wire order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelDefs {
    /// The descriptions.
    pub descriptions: Vec<DataDescription>,
}

impl ModelDefs {
    /// The rigid-body descriptions.
    pub fn rigid_bodies(&self) -> impl Iterator<Item = &RigidBodyDesc> {
        self.descriptions.iter().filter_map(|d| match d {
            DataDescription::RigidBody(rb) => Some(rb),
            _ => None,
        })
    }

    /// The rigid-body streaming ids with their names.
    pub fn rigid_body_names(&self) -> Vec<(i32, String)> {
        self.rigid_bodies()
            .map(|rb| (rb.id, rb.name.clone()))
            .collect()
    }
}
