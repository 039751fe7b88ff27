//! Map files: save a [`Map`] (with named sections of other crates, such as the octree and the
//! object database of the whole system) and load it back, bit for bit.
//!
//! # Format (version 1)
//!
//! All integers little-endian.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `SGSLAMAP` |
//! | 8 | 4 | format version (`u32`, [`FORMAT_VERSION`]) |
//! | 12 | 8 | payload length in bytes (`u64`) |
//! | 20 | 4 | CRC-32 (IEEE 802.3, as zlib) of the payload (`u32`) |
//! | 24 | n | payload: a [`postcard`](https://docs.rs/postcard) encoding of [`MapArchive`] |
//!
//! The payload is [`MapArchive`]: the calibration every keyframe shares
//! ([`CalibrationSnapshot`], `None` for an empty map), the map ([`MapSnapshot`]: keyframes with
//! pose, undistorted keypoints, descriptors, depth and virtual-right coordinate per keypoint,
//! map-point slots, covisibility weights and spanning tree; map points with position,
//! descriptor, normal, distance range, observations and statistics; id counters, segment
//! origins, erased keyframes and fused points) and named byte sections of other crates
//! (the system stores `octree.ot`, liboctomap's full `.ot` encoding, and `objects.json`, the
//! object database's JSON). postcard writes integers as LEB128 varints, floats as their 4 or 8
//! IEEE-754 bytes, sequences and strings with a varint length, `Option` as a 0/1 tag.
//!
//! Reading checks, in this order: at least a header ([`PersistError::Truncated`]), the magic
//! ([`PersistError::BadMagic`]), the version ([`PersistError::UnsupportedVersion`]), the length
//! against the bytes present ([`PersistError::Truncated`] / [`PersistError::TrailingBytes`]),
//! the checksum ([`PersistError::Checksum`]), the decoding ([`PersistError::Decode`]) and the
//! map's consistency ([`PersistError::Invalid`], see [`MapSnapshot::into_map`]).
//!
//! The keypoint grid of each keyframe is not stored: it is rebuilt from the keypoints (the same
//! grid). Saving, loading and saving again gives the same bytes.

mod localize;
mod snapshot;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use localize::{localize_frame, MapLocalization, MapLocalizerSettings};
pub use snapshot::{
    pose_from_snapshot, pose_to_snapshot, CalibrationSnapshot, KeyFrameSnapshot, KeyPointSnapshot,
    MapPointSnapshot, MapSnapshot, PoseSnapshot,
};

use crate::data::{Map, RgbdCalibration};

/// The first 8 bytes of a map file.
pub const MAGIC: [u8; 8] = *b"SGSLAMAP";
/// The format version this code writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Size of the fixed header before the payload.
pub const HEADER_LEN: usize = 24;

/// What can go wrong reading or writing a map file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PersistError {
    /// Reading or writing the file failed.
    #[error("map file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Fewer bytes than the header or the header's payload length says.
    #[error("map file {source_name} is truncated: {got} bytes, expected {expected}")]
    Truncated {
        /// File name (or other label).
        source_name: String,
        /// Bytes present.
        got: u64,
        /// Bytes the header needs.
        expected: u64,
    },
    /// The file does not start with [`MAGIC`].
    #[error(
        "{source_name} is not an sg-slam map file (magic {found:02x?}, expected \"SGSLAMAP\")"
    )]
    BadMagic {
        /// File name.
        source_name: String,
        /// The first bytes found.
        found: Vec<u8>,
    },
    /// A format version this code does not read.
    #[error(
        "map file {source_name} has format version {found}; this sg-slam reads version {supported} \
         only (rebuild the map with `sg-slam run --save-map`)"
    )]
    UnsupportedVersion {
        /// File name.
        source_name: String,
        /// Version in the file.
        found: u32,
        /// Version supported.
        supported: u32,
    },
    /// More bytes than the header's payload length.
    #[error("map file {source_name} has {extra} bytes after the payload (corrupt length?)")]
    TrailingBytes {
        /// File name.
        source_name: String,
        /// Extra bytes.
        extra: u64,
    },
    /// The payload's CRC-32 does not match the header.
    #[error(
        "map file {source_name} is corrupt: payload CRC-32 {computed:08x}, header says {stored:08x}"
    )]
    Checksum {
        /// File name.
        source_name: String,
        /// CRC in the header.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The payload does not decode.
    #[error("map file {source_name}: payload does not decode: {reason}")]
    Decode {
        /// File name.
        source_name: String,
        /// The decoder's message.
        reason: String,
    },
    /// The payload decodes but is not a consistent map.
    #[error("map file content is inconsistent: {0}")]
    Invalid(String),
    /// The map cannot be saved (keyframes with different calibrations).
    #[error("cannot save the map: {0}")]
    Unsavable(String),
}

impl PersistError {
    pub(crate) fn invalid(reason: String) -> Self {
        Self::Invalid(reason)
    }
}

/// The payload of a map file (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapArchive {
    /// Calibration shared by every keyframe (`None` for a map without keyframes).
    pub calibration: Option<CalibrationSnapshot>,
    /// The map.
    pub map: MapSnapshot,
    /// Named sections of other crates, in name order.
    pub sections: Vec<(String, Vec<u8>)>,
}

/// A loaded map file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFile {
    /// The calibration of the map's keyframes (`None` for an empty map).
    pub calibration: Option<Arc<RgbdCalibration>>,
    /// The map.
    pub map: Map,
    /// Sections of other crates by name.
    pub sections: BTreeMap<String, Vec<u8>>,
}

/// The map file bytes of `map` with `sections`.
///
/// # Errors
/// [`PersistError::Unsavable`] when keyframes have different calibrations.
pub fn encode(map: &Map, sections: &BTreeMap<String, Vec<u8>>) -> Result<Vec<u8>, PersistError> {
    let mut calibration: Option<&RgbdCalibration> = None;
    for kf in map.keyframes() {
        match calibration {
            None => calibration = Some(&kf.calibration),
            Some(c) if *c != *kf.calibration => {
                return Err(PersistError::Unsavable(format!(
                    "keyframe {} has another calibration than the first keyframe",
                    kf.id.0
                )))
            }
            Some(_) => {}
        }
    }
    let archive = MapArchive {
        calibration: calibration.map(CalibrationSnapshot::from_calibration),
        map: MapSnapshot::from_map(map),
        sections: sections
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    };
    Ok(encode_archive(&archive))
}

/// The file bytes of an archive: header, then the postcard payload.
pub fn encode_archive(archive: &MapArchive) -> Vec<u8> {
    // Plain structs of numbers, vectors and strings: postcard's serialiser into a growing
    // vector has no failure case for them.
    let payload = postcard::to_allocvec(archive).unwrap_or_default();
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// Checks the header and checksum of map file bytes and decodes the archive; `source_name`
/// labels errors.
pub fn decode_archive(bytes: &[u8], source_name: &str) -> Result<MapArchive, PersistError> {
    let name = || source_name.to_string();
    if bytes.len() < HEADER_LEN {
        // A short file that does not even start like a map file is reported as such.
        let prefix = bytes.len().min(MAGIC.len());
        if bytes[..prefix] != MAGIC[..prefix] {
            return Err(PersistError::BadMagic {
                source_name: name(),
                found: bytes[..prefix].to_vec(),
            });
        }
        return Err(PersistError::Truncated {
            source_name: name(),
            got: bytes.len() as u64,
            expected: HEADER_LEN as u64,
        });
    }
    if bytes[..8] != MAGIC {
        return Err(PersistError::BadMagic {
            source_name: name(),
            found: bytes[..8].to_vec(),
        });
    }
    let u32_at = |o: usize| {
        let mut b = [0u8; 4];
        b.copy_from_slice(&bytes[o..o + 4]);
        u32::from_le_bytes(b)
    };
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(PersistError::UnsupportedVersion {
            source_name: name(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[12..20]);
    let payload_len = u64::from_le_bytes(len);
    let stored = u32_at(20);
    let available = (bytes.len() - HEADER_LEN) as u64;
    if available < payload_len {
        return Err(PersistError::Truncated {
            source_name: name(),
            got: bytes.len() as u64,
            expected: (HEADER_LEN as u64).saturating_add(payload_len),
        });
    }
    if available > payload_len {
        return Err(PersistError::TrailingBytes {
            source_name: name(),
            extra: available - payload_len,
        });
    }
    let payload = &bytes[HEADER_LEN..];
    let computed = crc32fast::hash(payload);
    if computed != stored {
        return Err(PersistError::Checksum {
            source_name: name(),
            stored,
            computed,
        });
    }
    let (archive, rest) =
        postcard::take_from_bytes::<MapArchive>(payload).map_err(|e| PersistError::Decode {
            source_name: name(),
            reason: e.to_string(),
        })?;
    if !rest.is_empty() {
        return Err(PersistError::Decode {
            source_name: name(),
            reason: format!("{} bytes left after the archive", rest.len()),
        });
    }
    Ok(archive)
}

/// Decodes map file bytes into a live map (see the [module docs](self) for the checks).
pub fn decode(bytes: &[u8], source_name: &str) -> Result<MapFile, PersistError> {
    let archive = decode_archive(bytes, source_name)?;
    let calibration = archive
        .calibration
        .as_ref()
        .map(|c| c.to_calibration().map(Arc::new))
        .transpose()?;
    let map = archive.map.into_map(calibration.clone())?;
    let mut sections = BTreeMap::new();
    for (name, bytes) in archive.sections {
        if sections.insert(name.clone(), bytes).is_some() {
            return Err(PersistError::invalid(format!("section {name:?} twice")));
        }
    }
    Ok(MapFile {
        calibration,
        map,
        sections,
    })
}

/// Writes a map file (see [`encode`]); the file is written to a temporary name beside `path`
/// and renamed, so an interrupted save never leaves a half-written map under `path`.
pub fn save(
    path: &Path,
    map: &Map,
    sections: &BTreeMap<String, Vec<u8>>,
) -> Result<u64, PersistError> {
    let bytes = encode(map, sections)?;
    write_atomically(path, &bytes)?;
    Ok(bytes.len() as u64)
}

/// Writes `bytes` to `path` through a temporary file in the same folder.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), PersistError> {
    let io = |source| PersistError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a map file (see [`decode`]).
pub fn load(path: &Path) -> Result<MapFile, PersistError> {
    let bytes = std::fs::read(path).map_err(|source| PersistError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes, &path.display().to_string())
}
