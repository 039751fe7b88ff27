//! Reading and writing the maps of a run directory: the 2D grid in the ROS `map_server` format
//! (`map.yaml` + `map.pgm`, read and written by sg-octree's [`OccupancyGrid2D`], exactly as
//! `sg-slam` writes them) and the semantic objects (`objects.json`, read by sg-semantic's
//! [`ObjectDatabase`]).
//!
//! # map.yaml
//!
//! The standard `map_server` keys: `image` (relative to the YAML file), `resolution`,
//! `origin: [x, y, yaw]` (grid-frame position of the lower-left pixel's outer corner; yaw must be
//! 0), `negate`, `occupied_thresh`, `free_thresh`, read with the trinary interpretation (a `mode`
//! other than `trinary` is refused). One optional key that `map_server` ignores:
//! `grid_from_world: [tx, ty, tz, qx, qy, qz, qw]`, the world-to-grid transform (grid z is height)
//! that places 3D objects on the grid; [`write_map_with_frame`] writes it. Without it the caller
//! chooses a [`GridPlane`] (sg-slam's grids are [`GridPlane::XZ`]).
//!
//! # objects.json
//!
//! The file of [`ObjectDatabase::to_json`]. Only confirmed objects (seen in at least the file's
//! `confirmation_observations` keyframes) are navigation goals; the others are counted.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sg_octree::{OccupancyGrid2D, OctreeError};
use sg_semantic::{DatabaseConfig, ObjectDatabase, SemanticError};

use crate::nav::NavGoalObject;

/// Errors reading or writing maps and objects.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// sg-octree could not read or write the map (the message names the file).
    #[error(transparent)]
    Octree(#[from] OctreeError),
    /// sg-semantic could not read `objects.json` (the message names the file).
    #[error(transparent)]
    Semantic(#[from] SemanticError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A key of the YAML file that sg-octree does not read is invalid.
    #[error("{path}: invalid map YAML: {message}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The keys of a map YAML beyond those sg-octree reads.
#[derive(Debug, Clone, PartialEq, Deserialize)]
struct ExtraKeys {
    #[serde(default)]
    mode: Option<String>,
    #[serde(default)]
    grid_from_world: Option<Vec<f64>>,
}

/// Reads a map_server map; its `grid_from_world` is set from the optional key (identity
/// without it).
pub fn read_map(yaml_path: &Path) -> Result<OccupancyGrid2D, MapError> {
    read_map_with_frame(yaml_path).map(|(grid, _)| grid)
}

/// Reads a map_server map and its optional `grid_from_world` key (see the [module docs](self)):
/// the grid (with that transform, or the identity) and the transform when the key is present.
pub fn read_map_with_frame(
    yaml_path: &Path,
) -> Result<(OccupancyGrid2D, Option<nalgebra::Isometry3<f64>>), MapError> {
    let text = std::fs::read_to_string(yaml_path).map_err(|source| MapError::Io {
        path: yaml_path.to_path_buf(),
        source,
    })?;
    let yaml_error = |message: String| MapError::Yaml {
        path: yaml_path.to_path_buf(),
        message,
    };
    let mut options = serde_saphyr::Options::default();
    // A one-line message (with the line and column) rather than a source snippet.
    options.with_snippet = false;
    let extra: ExtraKeys = serde_saphyr::from_str_with_options(&text, options)
        .map_err(|e| yaml_error(e.to_string()))?;
    if let Some(mode) = extra.mode.as_deref().filter(|m| *m != "trinary") {
        return Err(yaml_error(format!(
            "mode \"{mode}\" is not supported (only trinary)"
        )));
    }
    let frame = match &extra.grid_from_world {
        None => None,
        Some(v) if v.len() == 7 && v.iter().all(|x| x.is_finite()) => {
            let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
            if q.norm() < 1e-9 {
                return Err(yaml_error("grid_from_world has a zero quaternion".into()));
            }
            Some(nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(v[0], v[1], v[2]),
                nalgebra::UnitQuaternion::from_quaternion(q),
            ))
        }
        Some(v) => {
            return Err(yaml_error(format!(
                "grid_from_world {v:?} must be 7 finite numbers [tx, ty, tz, qx, qy, qz, qw]"
            )))
        }
    };
    let mut grid = OccupancyGrid2D::read_map_server(yaml_path)?;
    if let Some(frame) = frame {
        grid.grid_from_world = frame;
    }
    Ok((grid, frame))
}

/// Writes `grid` as `<dir>/<stem>.pgm` and `<dir>/<stem>.yaml` with sg-octree's map_server
/// writer (what `sg-slam` writes). Returns the YAML path.
pub fn write_map(grid: &OccupancyGrid2D, dir: &Path, stem: &str) -> Result<PathBuf, MapError> {
    Ok(grid.write_map_server(dir.join(stem))?)
}

/// [`write_map`], plus the grid's `grid_from_world` as the optional YAML key.
pub fn write_map_with_frame(
    grid: &OccupancyGrid2D,
    dir: &Path,
    stem: &str,
) -> Result<PathBuf, MapError> {
    let yaml = write_map(grid, dir, stem)?;
    let t = grid.grid_from_world.translation.vector;
    let q = grid.grid_from_world.rotation.coords; // (x, y, z, w)
    let line = format!(
        "grid_from_world: [{:?}, {:?}, {:?}, {:?}, {:?}, {:?}, {:?}]\n",
        t.x, t.y, t.z, q.x, q.y, q.z, q.w
    );
    let io = |source| MapError::Io {
        path: yaml.clone(),
        source,
    };
    let mut text = std::fs::read_to_string(&yaml).map_err(io)?;
    text.push_str(&line);
    std::fs::write(&yaml, text).map_err(|source| MapError::Io {
        path: yaml.clone(),
        source,
    })?;
    Ok(yaml)
}

/// How 3D world points (object centres) map into the grid's 2D frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum GridPlane {
    /// Grid `(x, y)` = world `(x, z)`: the world is a camera frame (y down), as in sg-slam, and
    /// height is `-y` (the rotation part of sg-octree's `GridProjection::with_up(-y)`).
    #[default]
    XZ,
    /// Grid `(x, y)` = world `(x, y)`: z is up, as in ROS.
    XY,
    /// A full `grid_from_world` transform (grid z is height): centres are transformed, sizes
    /// become the axis-aligned extent of the rotated box.
    Transform(nalgebra::Isometry3<f64>),
}

impl GridPlane {
    /// The grid-frame `(x, y)` of a world point.
    pub fn project(self, v: [f64; 3]) -> [f64; 2] {
        match self {
            GridPlane::XZ => [v[0], v[2]],
            GridPlane::XY => [v[0], v[1]],
            GridPlane::Transform(grid_from_world) => {
                let p = grid_from_world * nalgebra::Point3::new(v[0], v[1], v[2]);
                [p.x, p.y]
            }
        }
    }

    /// The grid-frame `(x, y)` extent of an axis-aligned world box of size `size`.
    pub fn project_size(self, size: [f64; 3]) -> [f64; 2] {
        match self {
            GridPlane::XZ => [size[0].abs(), size[2].abs()],
            GridPlane::XY => [size[0].abs(), size[1].abs()],
            GridPlane::Transform(grid_from_world) => {
                let r = grid_from_world.rotation.to_rotation_matrix();
                let m = r.matrix();
                let s = nalgebra::Vector3::new(size[0].abs(), size[1].abs(), size[2].abs());
                let extent = m.abs() * s;
                [extent.x, extent.y]
            }
        }
    }
}

/// The objects of a run directory as navigation goals.
#[derive(Debug, Clone, PartialEq)]
pub struct RunObjects {
    /// The confirmed objects, projected to the grid plane.
    pub goals: Vec<NavGoalObject>,
    /// Objects in the file that are not confirmed (not goals).
    pub unconfirmed: usize,
}

/// The confirmed objects of `database`, projected with `plane` (see the [module docs](self)).
pub fn goals_from_database(database: &ObjectDatabase, plane: GridPlane) -> RunObjects {
    let goals: Vec<NavGoalObject> = database
        .confirmed()
        .map(|o| NavGoalObject {
            id: o.id,
            class: o.class.clone(),
            centre_xy: plane.project(o.centre),
            size_xy: plane.project_size(o.size),
        })
        .collect();
    RunObjects {
        unconfirmed: database.len() - goals.len(),
        goals,
    }
}

/// Reads `objects.json` with [`ObjectDatabase::load`] (see [`goals_from_database`]).
pub fn read_objects(path: &Path, plane: GridPlane) -> Result<RunObjects, MapError> {
    let database = ObjectDatabase::load(path, DatabaseConfig::default())?;
    Ok(goals_from_database(&database, plane))
}

/// A known object for [`database_with_objects`]: class, world centre and world size.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownObject {
    /// Class name.
    pub class: String,
    /// Centre of the axis-aligned box, world frame, metres.
    pub centre: [f64; 3],
    /// Edge lengths along world x, y, z, metres.
    pub size: [f64; 3],
}

/// An [`ObjectDatabase`] (default settings) holding `objects` as confirmed objects, ids from 0
/// in order, built the way the system builds it: every object observed in as many keyframes as
/// confirmation needs, through [`ObjectDatabase::integrate`]. For demo and test run
/// directories (`database.save(run_dir.join("objects.json"))`).
pub fn database_with_objects(objects: &[KnownObject]) -> ObjectDatabase {
    let mut database = ObjectDatabase::new(DatabaseConfig::default());
    let observations: Vec<sg_semantic::ObjectObservation> = objects
        .iter()
        .map(|o| sg_semantic::ObjectObservation {
            class: o.class.clone(),
            score: 0.9,
            centre: nalgebra::Point3::from(o.centre),
            size: nalgebra::Vector3::from(o.size),
            n_points: 1000,
            similarity: 1.0,
            second_similarity: 0.0,
            stride: 1,
        })
        .collect();
    let keyframes = u64::from(database.config().confirmation_observations.max(1));
    for keyframe in 0..keyframes {
        database.integrate(keyframe, &observations);
    }
    database
}
