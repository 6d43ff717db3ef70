//! Bitstream versions: [`Version`] (major.minor, which versions are decoded), the version bytes
//! as text, and [`FrameLayout`], the distinct frame layouts and the versions each covers.

use super::WireError;
use std::fmt;
use std::str::FromStr;

/// A NatNet bitstream version (major.minor; build and revision do not change layouts).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    /// Major number.
    pub major: u8,
    /// Minor number.
    pub minor: u8,
}

impl Version {
    /// `major.minor`.
    pub const fn new(major: u8, minor: u8) -> Self {
        Version { major, minor }
    }

    /// From the four version bytes of CONNECT or SERVERINFO (major, minor, build, revision).
    pub const fn from_bytes(bytes: [u8; 4]) -> Self {
        Version::new(bytes[0], bytes[1])
    }

    /// True when this version is `major.minor` or later.
    pub fn at_least(self, major: u8, minor: u8) -> bool {
        self >= Version::new(major, minor)
    }

    /// Refuses versions whose layouts are not known: below 2.0, 2.12 to 2.255, 3.2 to 3.255, and
    /// 5.0 and later. 4.4+ is decoded with the 4.2/4.3 layout (unverified: no source described
    /// it; a change would show as an end-tag or size mismatch).
    pub fn check_supported(self) -> Result<(), WireError> {
        let reason = match (self.major, self.minor) {
            (0 | 1, _) => {
                "NatNet 1.x and unnamed versions are not decoded (layouts before 2.0 are not documented here)"
            }
            (2, m) if m > 11 => {
                "NatNet 2.x ends at 2.11 (Motive 1.10); this version does not exist"
            }
            (3, m) if m > 1 => "NatNet 3.x has only 3.0 and 3.1; this version does not exist",
            (m, _) if m > 4 => "bitstreams after 4.x are not known",
            _ => return Ok(()),
        };
        Err(WireError::UnsupportedVersion {
            version: self,
            reason,
        })
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

impl FromStr for Version {
    type Err = String;

    /// Parses "M.m" or "M.m.b.r" (build and revision are ignored).
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.trim().split('.').collect();
        if !(2..=4).contains(&parts.len()) {
            return Err(format!(
                "`{s}` is not a version: write major.minor, e.g. 3.0 or 4.1"
            ));
        }
        let mut numbers = parts.iter().map(|p| p.parse::<u8>());
        match (numbers.next(), numbers.next()) {
            (Some(Ok(major)), Some(Ok(minor))) if numbers.all(|n| n.is_ok()) => {
                Ok(Version::new(major, minor))
            }
            _ => Err(format!(
                "`{s}` is not a version: write major.minor with numbers 0-255, e.g. 3.0 or 4.1"
            )),
        }
    }
}

/// Four version bytes as "a.b.c.d".
pub fn version_string(bytes: [u8; 4]) -> String {
    let [a, b, c, d] = bytes;
    format!("{a}.{b}.{c}.{d}")
}

/// The distinct frame layouts; each covers a range of bitstream versions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameLayout {
    /// 2.0: per-body marker arrays, mean error; no skeletons.
    V2_0,
    /// 2.1-2.2: skeletons.
    V2_1,
    /// 2.3-2.5: labeled markers (no params, no timestamp).
    V2_3,
    /// 2.6: params (bodies, labeled markers, frame) and an f32 timestamp.
    V2_6,
    /// 2.7-2.8: f64 timestamp.
    V2_7,
    /// 2.9-2.10: force plates.
    V2_9,
    /// 2.11: devices.
    V2_11,
    /// 3.0-4.0: no per-body markers, residuals, camera tick stamps.
    V3_0,
    /// 4.1 and later: section sizes, assets, precision timestamp.
    V4_1,
}

impl FrameLayout {
    /// The order [`infer_frame`](super::infer_frame) tries layouts in: newest first, because a
    /// modern Motive is the likely sender and its size fields make a false fit of an older stream
    /// very unlikely.
    pub const INFERENCE_ORDER: [FrameLayout; 9] = [
        FrameLayout::V4_1,
        FrameLayout::V3_0,
        FrameLayout::V2_11,
        FrameLayout::V2_9,
        FrameLayout::V2_7,
        FrameLayout::V2_6,
        FrameLayout::V2_3,
        FrameLayout::V2_1,
        FrameLayout::V2_0,
    ];

    /// The layout of a version's frames.
    pub fn of(version: Version) -> Result<FrameLayout, WireError> {
        version.check_supported()?;
        let v = |major, minor| version.at_least(major, minor);
        Ok(if v(4, 1) {
            FrameLayout::V4_1
        } else if v(3, 0) {
            FrameLayout::V3_0
        } else if v(2, 11) {
            FrameLayout::V2_11
        } else if v(2, 9) {
            FrameLayout::V2_9
        } else if v(2, 7) {
            FrameLayout::V2_7
        } else if v(2, 6) {
            FrameLayout::V2_6
        } else if v(2, 3) {
            FrameLayout::V2_3
        } else if v(2, 1) {
            FrameLayout::V2_1
        } else {
            FrameLayout::V2_0
        })
    }

    /// The oldest version with this layout (used to decode with it).
    pub fn version(self) -> Version {
        match self {
            FrameLayout::V2_0 => Version::new(2, 0),
            FrameLayout::V2_1 => Version::new(2, 1),
            FrameLayout::V2_3 => Version::new(2, 3),
            FrameLayout::V2_6 => Version::new(2, 6),
            FrameLayout::V2_7 => Version::new(2, 7),
            FrameLayout::V2_9 => Version::new(2, 9),
            FrameLayout::V2_11 => Version::new(2, 11),
            FrameLayout::V3_0 => Version::new(3, 0),
            FrameLayout::V4_1 => Version::new(4, 1),
        }
    }

    /// The versions sharing this layout, for messages ("3.0-4.0").
    pub fn versions(self) -> &'static str {
        match self {
            FrameLayout::V2_0 => "2.0",
            FrameLayout::V2_1 => "2.1-2.2",
            FrameLayout::V2_3 => "2.3-2.5",
            FrameLayout::V2_6 => "2.6",
            FrameLayout::V2_7 => "2.7-2.8",
            FrameLayout::V2_9 => "2.9-2.10",
            FrameLayout::V2_11 => "2.11",
            FrameLayout::V3_0 => "3.0-4.0",
            FrameLayout::V4_1 => "4.1+",
        }
    }
}

impl fmt::Display for FrameLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.versions())
    }
}
