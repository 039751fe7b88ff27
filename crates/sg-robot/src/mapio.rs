//! Reading and writing maps in the ROS `map_server` format (a PGM image plus a YAML file) and
//! reading the semantic objects of a run directory (`objects.json`).
//!
//! # map.yaml
//!
//! Keys as in `map_server`: `image` (path relative to the YAML file), `resolution` (m/cell),
//! `origin: [x, y, yaw]` (world pose of the lower-left pixel's corner; only `yaw = 0` is
//! supported), `negate` (0/1), `occupied_thresh`, `free_thresh` and optionally `mode`
//! (`trinary`, the default, `scale` or `raw`). With `p = (255 - v) / 255` (or `v / 255` when
//! `negate`), trinary gives 100 for `p > occupied_thresh`, 0 for `p < free_thresh` and -1 between;
//! `scale` gives `99 (p - free) / (occupied - free)` between; `raw` stores `v` itself. The image's
//! top row is the grid's last row (row 0 is at the origin).
//!
//! Writing follows `map_saver`: free 254, occupied 0, unknown 205, thresholds 0.65 and 0.196.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::grid::{GridError, OccupancyGrid};
use crate::nav::NavGoalObject;

/// Errors reading or writing maps and objects.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The YAML file is not valid.
    #[error("{path}: invalid map YAML: {message}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The PGM image is not valid.
    #[error("{path}: invalid PGM: {message}")]
    Pgm {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The objects file is not valid.
    #[error("{path}: invalid objects file: {message}")]
    Objects {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The grid built from the files is invalid.
    #[error("{path}: {source}")]
    Grid {
        /// The file.
        path: PathBuf,
        /// The grid error.
        source: GridError,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> MapError + '_ {
    move |source| MapError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A decoded greyscale PGM image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PgmImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Largest value.
    pub max_value: u16,
    /// Row-major values, top row first.
    pub pixels: Vec<u16>,
}

/// Parses a PGM (binary `P5` with 8- or 16-bit samples, or ASCII `P2`).
pub fn parse_pgm(bytes: &[u8]) -> Result<PgmImage, String> {
    let mut pos = 0usize;
    let mut token = || -> Result<String, String> {
        // Skip whitespace and comments.
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                break;
            }
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() && bytes[pos] != b'#' {
            pos += 1;
        }
        if start == pos {
            return Err("unexpected end of header".into());
        }
        Ok(String::from_utf8_lossy(&bytes[start..pos]).into_owned())
    };
    let magic = token()?;
    let number = |t: String, what: &str| -> Result<usize, String> {
        t.parse::<usize>()
            .map_err(|_| format!("{what} \"{t}\" is not a number"))
    };
    let width = number(token()?, "width")?;
    let height = number(token()?, "height")?;
    let max_value = number(token()?, "maxval")?;
    if max_value == 0 || max_value > 65535 {
        return Err(format!("maxval {max_value} outside 1..=65535"));
    }
    let count = width
        .checked_mul(height)
        .ok_or_else(|| "image too large".to_string())?;
    let pixels = match magic.as_str() {
        "P5" => {
            // Exactly one whitespace byte separates the header from the raster.
            let data_start = pos + 1;
            let bytes_per = if max_value < 256 { 1 } else { 2 };
            let need = count * bytes_per;
            let data = bytes.get(data_start..).unwrap_or(&[]);
            if data.len() < need {
                return Err(format!(
                    "raster truncated: {} bytes, need {need} for {width}x{height}",
                    data.len()
                ));
            }
            if bytes_per == 1 {
                data[..need].iter().map(|&b| u16::from(b)).collect()
            } else {
                data[..need]
                    .chunks_exact(2)
                    .map(|c| u16::from_be_bytes([c[0], c[1]]))
                    .collect()
            }
        }
        "P2" => {
            let mut pixels = Vec::with_capacity(count);
            for k in 0..count {
                let t =
                    token().map_err(|_| format!("raster truncated at sample {k} of {count}"))?;
                let v = number(t, "sample")?;
                pixels.push(v.min(max_value) as u16);
            }
            pixels
        }
        other => return Err(format!("magic \"{other}\" is not P5 or P2")),
    };
    Ok(PgmImage {
        width,
        height,
        max_value: max_value as u16,
        pixels,
    })
}

/// The fields of a map_server YAML file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MapMetadata {
    /// Image path, relative to the YAML file.
    pub image: String,
    /// Metres per cell.
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left pixel's corner.
    pub origin: Vec<f64>,
    /// 1 when white means occupied.
    #[serde(default)]
    pub negate: i64,
    /// Occupancy probability above which a cell is occupied.
    #[serde(default = "default_occupied")]
    pub occupied_thresh: f64,
    /// Occupancy probability below which a cell is free.
    #[serde(default = "default_free")]
    pub free_thresh: f64,
    /// `trinary` (default), `scale` or `raw`.
    #[serde(default)]
    pub mode: Option<String>,
    /// Optional (not map_server's): `[tx, ty, tz, qx, qy, qz, qw]`, the world-to-grid transform
    /// of the map (grid z is height), so that 3D objects can be placed on the grid.
    #[serde(default)]
    pub grid_from_world: Option<Vec<f64>>,
}

fn default_occupied() -> f64 {
    0.65
}

fn default_free() -> f64 {
    0.196
}

/// Reads a map_server map: the YAML file and the image it names.
pub fn read_map(yaml_path: &Path) -> Result<OccupancyGrid, MapError> {
    read_map_with_frame(yaml_path).map(|(grid, _)| grid)
}

/// Reads a map_server map and its optional `grid_from_world` key (see [`MapMetadata`]).
pub fn read_map_with_frame(
    yaml_path: &Path,
) -> Result<(OccupancyGrid, Option<nalgebra::Isometry3<f64>>), MapError> {
    let text = std::fs::read_to_string(yaml_path).map_err(io_error(yaml_path))?;
    let yaml_error = |message: String| MapError::Yaml {
        path: yaml_path.to_path_buf(),
        message,
    };
    let meta: MapMetadata = serde_yaml::from_str(&text).map_err(|e| yaml_error(e.to_string()))?;
    if meta.origin.len() < 2 || meta.origin.iter().any(|v| !v.is_finite()) {
        return Err(yaml_error(format!(
            "origin {:?} must be [x, y, yaw] with finite values",
            meta.origin
        )));
    }
    if meta.origin.get(2).is_some_and(|yaw| yaw.abs() > 1e-9) {
        return Err(yaml_error(format!(
            "origin yaw {} is not supported (only axis-aligned maps)",
            meta.origin[2]
        )));
    }
    if meta.free_thresh.partial_cmp(&meta.occupied_thresh) != Some(std::cmp::Ordering::Less) {
        return Err(yaml_error(format!(
            "free_thresh {} must be below occupied_thresh {}",
            meta.free_thresh, meta.occupied_thresh
        )));
    }
    let image_path = yaml_path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&meta.image);
    let bytes = std::fs::read(&image_path).map_err(io_error(&image_path))?;
    let image = parse_pgm(&bytes).map_err(|message| MapError::Pgm {
        path: image_path.clone(),
        message,
    })?;
    let frame = match &meta.grid_from_world {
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
    let mode = meta.mode.as_deref().unwrap_or("trinary");
    if !matches!(mode, "trinary" | "scale" | "raw") {
        return Err(yaml_error(format!("unknown mode \"{mode}\"")));
    }
    let max = f64::from(image.max_value);
    let mut cells = vec![-1i8; image.width * image.height];
    for row in 0..image.height {
        let grid_row = image.height - 1 - row;
        for col in 0..image.width {
            let v = image.pixels[row * image.width + col];
            let value = if mode == "raw" {
                v.min(100) as i8
            } else {
                let p = if meta.negate != 0 {
                    f64::from(v) / max
                } else {
                    (max - f64::from(v)) / max
                };
                if p > meta.occupied_thresh {
                    100
                } else if p < meta.free_thresh {
                    0
                } else if mode == "scale" {
                    (99.0 * (p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh))
                        .round() as i8
                } else {
                    -1
                }
            };
            cells[grid_row * image.width + col] = value;
        }
    }
    let grid = OccupancyGrid::new(
        meta.resolution,
        [meta.origin[0], meta.origin[1]],
        image.width,
        image.height,
        cells,
    )
    .map_err(|source| MapError::Grid {
        path: yaml_path.to_path_buf(),
        source,
    })?;
    Ok((grid, frame))
}

/// Writes `grid` as `<dir>/<stem>.pgm` and `<dir>/<stem>.yaml` (map_saver conventions).
/// Returns the YAML path.
pub fn write_map(grid: &OccupancyGrid, dir: &Path, stem: &str) -> Result<PathBuf, MapError> {
    let pgm_path = dir.join(format!("{stem}.pgm"));
    let yaml_path = dir.join(format!("{stem}.yaml"));
    let mut bytes = format!("P5\n# sg-robot\n{} {}\n255\n", grid.width, grid.height).into_bytes();
    for row in (0..grid.height).rev() {
        for col in 0..grid.width {
            let v = grid.cells[row * grid.width + col];
            bytes.push(match v {
                v if v < 0 => 205,
                v if v >= 65 => 0,
                v if v <= 19 => 254,
                _ => 205,
            });
        }
    }
    std::fs::write(&pgm_path, bytes).map_err(io_error(&pgm_path))?;
    let yaml = format!(
        "image: {stem}.pgm\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        grid.resolution, grid.origin[0], grid.origin[1]
    );
    std::fs::write(&yaml_path, yaml).map_err(io_error(&yaml_path))?;
    Ok(yaml_path)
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

fn vec3(value: &serde_json::Value) -> Option<[f64; 3]> {
    match value {
        serde_json::Value::Array(items) if items.len() == 3 => {
            let mut out = [0.0; 3];
            for (o, item) in out.iter_mut().zip(items) {
                *o = item.as_f64()?;
            }
            Some(out)
        }
        serde_json::Value::Object(map) => Some([
            map.get("x")?.as_f64()?,
            map.get("y")?.as_f64()?,
            map.get("z")?.as_f64()?,
        ]),
        _ => None,
    }
}

/// Parses `objects.json` text: a list of objects, or an object with an `objects` list. Each object
/// needs `id` (non-negative integer), `class` (or `class_name`/`label`), `centre` (or `center`)
/// and `size` as `[x, y, z]` or `{x, y, z}`; other fields are ignored. 3D centres and sizes are
/// projected with `plane`.
pub fn parse_objects(text: &str, plane: GridPlane) -> Result<Vec<NavGoalObject>, String> {
    let root: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let list = match &root {
        serde_json::Value::Array(items) => items,
        serde_json::Value::Object(map) => match map.get("objects") {
            Some(serde_json::Value::Array(items)) => items,
            _ => return Err("expected a list of objects or {\"objects\": [...]}".into()),
        },
        _ => return Err("expected a list of objects or {\"objects\": [...]}".into()),
    };
    let mut objects = Vec::with_capacity(list.len());
    for (k, item) in list.iter().enumerate() {
        let id = item
            .get("id")
            .and_then(|v| v.as_u64())
            .ok_or_else(|| format!("object {k}: missing or invalid \"id\""))?;
        let class = ["class", "class_name", "label"]
            .iter()
            .find_map(|key| item.get(*key).and_then(|v| v.as_str()))
            .ok_or_else(|| format!("object {k} (id {id}): missing \"class\""))?;
        let centre = ["centre", "center"]
            .iter()
            .find_map(|key| item.get(*key).and_then(vec3))
            .ok_or_else(|| {
                format!("object {k} (id {id}): missing or invalid \"centre\" [x, y, z]")
            })?;
        let size = item.get("size").and_then(vec3).ok_or_else(|| {
            format!("object {k} (id {id}): missing or invalid \"size\" [x, y, z]")
        })?;
        if centre.iter().chain(size.iter()).any(|v| !v.is_finite()) {
            return Err(format!("object {k} (id {id}): non-finite centre or size"));
        }
        let size_xy = plane.project_size(size);
        objects.push(NavGoalObject {
            id,
            class: class.to_string(),
            centre_xy: plane.project(centre),
            size_xy,
        });
    }
    Ok(objects)
}

/// Reads `objects.json` (see [`parse_objects`]).
pub fn read_objects(path: &Path, plane: GridPlane) -> Result<Vec<NavGoalObject>, MapError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    parse_objects(&text, plane).map_err(|message| MapError::Objects {
        path: path.to_path_buf(),
        message,
    })
}
