//! The map file of the whole system (`sg-slam run --save-map FILE`, `--load-map FILE`): the
//! tracking map of [`sg_tracking::persist`] (keyframes, map points, covisibility, spanning
//! tree) with three sections of the mapping thread:
//!
//! | section | content |
//! |---|---|
//! | [`OCTREE_SECTION`] `octree.ot` | the octree, liboctomap's full `.ot` encoding (log-odds of every node, exact) |
//! | [`OBJECTS_SECTION`] `objects.json` | the semantic object database, its `objects.json` text |
//! | [`CLOUD_SECTION`] `cloud.ply` | the dense global cloud, binary little-endian PLY (exact `f32`) |
//!
//! The container (magic, version, length, CRC-32, postcard payload) is documented in
//! [`sg_tracking::persist`].

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use sg_octree::{OcTree, OccupancyParams};
use sg_pointcloud::{PlyEncoding, PointCloud};
use sg_semantic::{DatabaseConfig, ObjectDatabase};
use sg_tracking::persist;
use sg_tracking::Map;

/// Section name of the octree.
pub const OCTREE_SECTION: &str = "octree.ot";
/// Section name of the object database.
pub const OBJECTS_SECTION: &str = "objects.json";
/// Section name of the dense cloud.
pub const CLOUD_SECTION: &str = "cloud.ply";

/// Everything a system map file holds, decoded.
#[derive(Debug)]
pub struct SystemMap {
    /// The tracking map.
    pub map: Map,
    /// The octree (absent in a file written without one).
    pub octree: Option<OcTree>,
    /// The object database.
    pub objects: Option<ObjectDatabase>,
    /// The dense cloud.
    pub cloud: Option<PointCloud>,
    /// File size, bytes.
    pub file_bytes: u64,
    /// Time to read and decode the file.
    pub load_time: Duration,
}

/// The sections of the mapping thread's products.
pub fn sections(
    octree: &OcTree,
    objects_json: &str,
    cloud: &PointCloud,
) -> anyhow::Result<BTreeMap<String, Vec<u8>>> {
    let mut ply = Vec::new();
    sg_pointcloud::io::write_ply_to(&mut ply, cloud, PlyEncoding::BinaryLittleEndian)
        .context("encoding the dense cloud")?;
    Ok(BTreeMap::from([
        (OCTREE_SECTION.to_string(), octree.to_ot_bytes()),
        (
            OBJECTS_SECTION.to_string(),
            objects_json.as_bytes().to_vec(),
        ),
        (CLOUD_SECTION.to_string(), ply),
    ]))
}

/// Writes the system map file (temporary file, then rename; nothing is left under a
/// temporary name when it fails); returns its size in bytes.
pub fn save(
    path: &Path,
    map: &Map,
    octree: &OcTree,
    objects_json: &str,
    cloud: &PointCloud,
) -> anyhow::Result<u64> {
    let sections = sections(octree, objects_json, cloud)?;
    let bytes = persist::encode(map, &sections)
        .with_context(|| format!("encoding the map {}", path.display()))?;
    super::outputs::write_atomically(path, &bytes)
        .with_context(|| format!("saving the map {}", path.display()))?;
    Ok(bytes.len() as u64)
}

/// Reads a system map file. The octree gets `octree_params` (a `.ot` file carries no sensor
/// model) and the object database `objects_config`'s costs and gates.
pub fn load(
    path: &Path,
    octree_params: OccupancyParams,
    objects_config: DatabaseConfig,
) -> anyhow::Result<SystemMap> {
    let start = Instant::now();
    let file_bytes = std::fs::metadata(path)
        .with_context(|| format!("map file {}", path.display()))?
        .len();
    let file = persist::load(path)?;
    let name = path.display().to_string();
    let section = |key: &str| file.sections.get(key);
    let octree = section(OCTREE_SECTION)
        .map(|b| OcTree::from_ot_bytes(b, &format!("{name} [{OCTREE_SECTION}]"), octree_params))
        .transpose()
        .with_context(|| format!("map file {name}: the octree section"))?;
    let objects = section(OBJECTS_SECTION)
        .map(|b| {
            let text = std::str::from_utf8(b)
                .map_err(|e| anyhow!("map file {name}: objects section is not UTF-8: {e}"))?;
            ObjectDatabase::from_json(
                text,
                objects_config,
                Path::new(&format!("{name} [{OBJECTS_SECTION}]")),
            )
            .map_err(anyhow::Error::from)
        })
        .transpose()?;
    let cloud = section(CLOUD_SECTION)
        .map(|b| sg_pointcloud::io::read_ply_bytes(b, &format!("{name} [{CLOUD_SECTION}]")))
        .transpose()
        .with_context(|| format!("map file {name}: the cloud section"))?;
    Ok(SystemMap {
        map: file.map,
        octree,
        objects,
        cloud,
        file_bytes,
        load_time: start.elapsed(),
    })
}
