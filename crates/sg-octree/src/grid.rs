//! 2D navigation grids projected from a 3D occupancy map, in ROS `nav_msgs/OccupancyGrid`
//! conventions, with ground removal, inflation and `map_server` (PGM + YAML) files.
//!
//! # Frames
//!
//! The grid lives in a *grid frame* whose z axis is "up": `grid_from_world` maps map (world)
//! points into it. ROS maps are z-up, so the default is the identity; sg-slam's world frame is
//! the first camera's frame (y down, z forward), for which [`GridProjection::with_up`] with
//! `up = -y` builds the rotation. Heights are grid-frame z (or, after a ground-plane fit, the
//! signed distance above the fitted floor).
//!
//! # Cells
//!
//! `cells` is row-major, `width` cells per row; cell `(cx, cy)` covers grid-frame
//! `[origin.x + cx * res, origin.x + (cx + 1) * res) x [origin.y + cy * res, ...)`, row 0 at
//! `origin.y` (the bottom of a `map_server` image). Values: [`UNKNOWN`] (-1), [`FREE`] (0),
//! [`OCCUPIED`] (100).
//!
//! # Projection
//!
//! Every known voxel of the map (pruned leaves are split into voxels) is classified:
//! * *ground* (by [`GroundRemoval`]): its cell is free (the floor is drivable);
//! * occupied with height in `[min_height, max_height]`: its cell is occupied;
//! * free with height in `[min_height, max_height]`: its cell is free;
//! * anything else is ignored. Occupied wins over free within a cell.
//!
//! Then occupied cells are inflated by `inflation_radius` (every cell whose centre lies within
//! the radius of an occupied cell's centre becomes occupied).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point2, Point3, SymmetricEigen, Translation3, UnitQuaternion, Vector3};

use crate::error::{OctreeError, Result};
use crate::map::OccupancyMap;
use crate::tree::Occupancy;

/// Cell value of unknown space.
pub const UNKNOWN: i8 = -1;
/// Cell value of free space.
pub const FREE: i8 = 0;
/// Cell value of occupied (or inflated) space.
pub const OCCUPIED: i8 = 100;

/// How the floor is told apart from obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroundRemoval {
    /// No ground class: voxels below `min_height` are simply ignored.
    None,
    /// Occupied voxels whose centre lies below `height` (grid-frame z) are floor.
    BelowHeight {
        /// Floor height limit, metres.
        height: f64,
    },
    /// Fit a plane to the lowest occupied voxels (seeded RANSAC, then least squares on the
    /// inliers) for floors that are tilted in the grid frame; voxels within
    /// `distance_threshold` of it are floor, and heights are measured above it.
    PlaneFit(PlaneFit),
}

/// Parameters of the ground-plane fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Only occupied voxels below this grid-frame height are floor candidates.
    pub candidate_max_height: f64,
    /// Inlier distance to the plane, metres.
    pub distance_threshold: f64,
    /// Largest accepted angle between the plane normal and grid-frame up, degrees.
    pub max_tilt_deg: f64,
    /// RANSAC iterations.
    pub iterations: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for PlaneFit {
    fn default() -> Self {
        Self {
            candidate_max_height: 0.3,
            distance_threshold: 0.04,
            max_tilt_deg: 25.0,
            iterations: 200,
            seed: 0,
        }
    }
}

/// A fitted floor plane in the grid frame: `normal . p + offset = height above the floor`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPlane {
    /// Unit normal, pointing up (positive grid-frame z component).
    pub normal: Vector3<f64>,
    /// Offset: `normal . p + offset` is the signed height of `p` above the plane.
    pub offset: f64,
    /// Number of inlier voxels.
    pub inliers: usize,
}

/// How a 3D map becomes a 2D grid (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridProjection {
    /// Maps world (map-frame) points into the grid frame, whose z is up.
    pub grid_from_world: Isometry3<f64>,
    /// Lowest height of the obstacle band, metres.
    pub min_height: f64,
    /// Highest height of the obstacle band, metres (e.g. the robot's height).
    pub max_height: f64,
    /// Floor handling.
    pub ground: GroundRemoval,
    /// Inflation radius, metres (0 for none).
    pub inflation_radius: f64,
    /// Cell size; `None` uses the map's resolution.
    pub resolution: Option<f64>,
}

impl Default for GridProjection {
    /// z-up, band 0.1 m to 2.0 m, floor below 0.1 m, no inflation, the map's resolution.
    fn default() -> Self {
        Self {
            grid_from_world: Isometry3::identity(),
            min_height: 0.1,
            max_height: 2.0,
            ground: GroundRemoval::BelowHeight { height: 0.1 },
            inflation_radius: 0.0,
            resolution: None,
        }
    }
}

impl GridProjection {
    /// The default projection with a grid frame whose up axis is `up` (given in the world
    /// frame; e.g. `-Vector3::y()` for a camera frame with y down) and whose origin is the
    /// world point `floor_point` (so that heights are measured from it).
    pub fn with_up(up: Vector3<f64>, floor_point: Point3<f64>) -> Result<Self> {
        let norm = up.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(OctreeError::InvalidParameter(format!(
                "up direction {up:?} has no length"
            )));
        }
        let up = up / norm;
        let rotation = UnitQuaternion::rotation_between(&up, &Vector3::z()).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let shift = -(rotation * floor_point.coords);
        Ok(Self {
            grid_from_world: Isometry3::from_parts(Translation3::from(shift), rotation),
            ..Self::default()
        })
    }
}

/// A 2D occupancy grid in ROS `nav_msgs/OccupancyGrid` conventions (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid2D {
    /// Cell size, metres.
    pub resolution: f64,
    /// Grid-frame (x, y) of the lower-left corner of cell (0, 0).
    pub origin: Point2<f64>,
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Row-major cells: -1 unknown, 0 free, 100 occupied.
    pub cells: Vec<i8>,
    /// World (map frame) to grid frame.
    pub grid_from_world: Isometry3<f64>,
}

impl OccupancyGrid2D {
    /// An all-unknown grid.
    pub fn new(resolution: f64, origin: Point2<f64>, width: usize, height: usize) -> Result<Self> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(OctreeError::InvalidParameter(format!(
                "grid resolution must be > 0, got {resolution}"
            )));
        }
        Ok(Self {
            resolution,
            origin,
            width,
            height,
            cells: vec![UNKNOWN; width * height],
            grid_from_world: Isometry3::identity(),
        })
    }

    /// Index of cell `(cx, cy)` in `cells`, `None` outside the grid.
    #[inline]
    pub fn index(&self, cx: usize, cy: usize) -> Option<usize> {
        (cx < self.width && cy < self.height).then(|| cy * self.width + cx)
    }

    /// Value of cell `(cx, cy)`, `None` outside the grid.
    pub fn get(&self, cx: usize, cy: usize) -> Option<i8> {
        self.index(cx, cy).map(|i| self.cells[i])
    }

    /// Sets cell `(cx, cy)`; false outside the grid.
    pub fn set(&mut self, cx: usize, cy: usize, value: i8) -> bool {
        match self.index(cx, cy) {
            Some(i) => {
                self.cells[i] = value;
                true
            }
            None => false,
        }
    }

    /// The cell containing grid-frame `(x, y)`, `None` outside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = ((x - self.origin.x) / self.resolution).floor();
        let fy = ((y - self.origin.y) / self.resolution).floor();
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64) {
            return None;
        }
        Some((fx as usize, fy as usize))
    }

    /// The cell under a world (map-frame) point.
    pub fn cell_of_world(&self, p: Point3<f64>) -> Option<(usize, usize)> {
        let g = self.grid_from_world * p;
        self.cell_of(g.x, g.y)
    }

    /// Grid-frame centre of cell `(cx, cy)`.
    pub fn cell_center(&self, cx: usize, cy: usize) -> Point2<f64> {
        Point2::new(
            self.origin.x + (cx as f64 + 0.5) * self.resolution,
            self.origin.y + (cy as f64 + 0.5) * self.resolution,
        )
    }

    /// World (map-frame) point at the centre of cell `(cx, cy)`, at grid-frame height `z`.
    pub fn cell_center_world(&self, cx: usize, cy: usize, z: f64) -> Point3<f64> {
        let c = self.cell_center(cx, cy);
        self.grid_from_world
            .inverse_transform_point(&Point3::new(c.x, c.y, z))
    }

    /// Whether the cell is known free (false outside the grid).
    pub fn is_free(&self, cx: usize, cy: usize) -> bool {
        self.get(cx, cy) == Some(FREE)
    }

    /// Whether the cell is occupied (false outside the grid).
    pub fn is_occupied(&self, cx: usize, cy: usize) -> bool {
        self.get(cx, cy).is_some_and(|v| v >= OCCUPIED)
    }

    /// Whether the cell is unknown (true outside the grid).
    pub fn is_unknown(&self, cx: usize, cy: usize) -> bool {
        self.get(cx, cy).is_none_or(|v| v < 0)
    }

    /// Number of cells with the given value.
    pub fn count(&self, value: i8) -> usize {
        self.cells.iter().filter(|&&v| v == value).count()
    }

    /// Marks every cell whose centre is within `radius` of an occupied cell's centre occupied.
    pub fn inflate(&mut self, radius: f64) {
        if radius.is_nan() || radius <= 0.0 {
            return;
        }
        let r = (radius / self.resolution).floor() as i64;
        let r2 = (radius / self.resolution).powi(2);
        let offsets: Vec<(i64, i64)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= r2 + 1e-9)
            .collect();
        let source = self.cells.clone();
        let (w, h) = (self.width as i64, self.height as i64);
        for cy in 0..h {
            for cx in 0..w {
                if source[(cy * w + cx) as usize] < OCCUPIED {
                    continue;
                }
                for &(dx, dy) in &offsets {
                    let (x, y) = (cx + dx, cy + dy);
                    if x >= 0 && y >= 0 && x < w && y < h {
                        self.cells[(y * w + x) as usize] = OCCUPIED;
                    }
                }
            }
        }
    }

    /// Projects a 3D map to a grid (see the [module docs](self)); also returns the fitted
    /// ground plane with [`GroundRemoval::PlaneFit`].
    pub fn from_map(
        map: &dyn OccupancyMap,
        projection: &GridProjection,
    ) -> Result<(Self, Option<GroundPlane>)> {
        let p = projection;
        let voxel = map.resolution();
        let resolution = p.resolution.unwrap_or(voxel);
        let band_ok = p.max_height >= p.min_height; // false for NaN
        if !(resolution.is_finite() && resolution > 0.0 && band_ok) {
            return Err(OctreeError::InvalidParameter(format!(
                "grid resolution {resolution} must be > 0 and max_height {} >= min_height {}",
                p.max_height, p.min_height
            )));
        }
        // Every known voxel in the grid frame with its state (pruned leaves split into voxels).
        let for_each_voxel = |f: &mut dyn FnMut(Point3<f64>, bool)| {
            map.for_each_leaf(&mut |leaf| {
                let occupied = leaf.occupancy == Occupancy::Occupied;
                let n = ((leaf.size / voxel).round() as usize).max(1);
                let first = leaf.center.coords - Vector3::repeat((leaf.size - voxel) / 2.0);
                for k in 0..n {
                    for j in 0..n {
                        for i in 0..n {
                            let w = first + Vector3::new(i as f64, j as f64, k as f64) * voxel;
                            f(p.grid_from_world * Point3::from(w), occupied);
                        }
                    }
                }
            })
        };

        let plane = match p.ground {
            GroundRemoval::PlaneFit(fit) => {
                let mut candidates = Vec::new();
                for_each_voxel(&mut |g, occupied| {
                    if occupied && g.z < fit.candidate_max_height {
                        candidates.push(g);
                    }
                });
                Some(fit_ground_plane(&candidates, &fit)?)
            }
            _ => None,
        };
        let height_of = |g: &Point3<f64>| match &plane {
            Some(pl) => pl.normal.dot(&g.coords) + pl.offset,
            None => g.z,
        };
        // 0 ignored, 1 free, 2 occupied.
        let classify = |g: &Point3<f64>, occupied: bool| -> u8 {
            let h = height_of(g);
            let ground = match (p.ground, &plane) {
                (GroundRemoval::BelowHeight { height }, _) => occupied && g.z < height,
                (GroundRemoval::PlaneFit(fit), Some(_)) => {
                    occupied && h.abs() <= fit.distance_threshold
                }
                _ => false,
            };
            if ground {
                1
            } else if h >= p.min_height && h <= p.max_height {
                if occupied {
                    2
                } else {
                    1
                }
            } else {
                0
            }
        };
        // Pass 1: extent of the classified voxels; pass 2: mark the cells.
        let mut lo = Point2::new(f64::MAX, f64::MAX);
        let mut hi = Point2::new(f64::MIN, f64::MIN);
        let mut any = false;
        for_each_voxel(&mut |g, occupied| {
            if classify(&g, occupied) > 0 {
                any = true;
                lo = Point2::new(lo.x.min(g.x), lo.y.min(g.y));
                hi = Point2::new(hi.x.max(g.x), hi.y.max(g.y));
            }
        });
        let mut grid = if any {
            let origin = Point2::new(
                (lo.x / resolution).floor() * resolution,
                (lo.y / resolution).floor() * resolution,
            );
            let width = ((hi.x - origin.x) / resolution).floor() as usize + 1;
            let height = ((hi.y - origin.y) / resolution).floor() as usize + 1;
            Self::new(resolution, origin, width, height)?
        } else {
            Self::new(resolution, Point2::origin(), 0, 0)?
        };
        grid.grid_from_world = p.grid_from_world;
        for_each_voxel(&mut |g, occupied| {
            let c = classify(&g, occupied);
            if c == 0 {
                return;
            }
            if let Some((cx, cy)) = grid.cell_of(g.x, g.y) {
                let i = cy * grid.width + cx;
                if c == 2 {
                    grid.cells[i] = OCCUPIED;
                } else if grid.cells[i] != OCCUPIED {
                    grid.cells[i] = FREE;
                }
            }
        });
        grid.inflate(p.inflation_radius);
        Ok((grid, plane))
    }

    // ---- map_server files ----------------------------------------------------------------

    /// The PGM image `map_saver` writes: 8-bit binary (P5), top row = highest `cy`; free 254,
    /// occupied 0, unknown 205.
    pub fn to_pgm_bytes(&self) -> Vec<u8> {
        let mut out = format!(
            "P5\n# CREATOR: sg-octree {:.3} m/pix\n{} {}\n255\n",
            self.resolution, self.width, self.height
        )
        .into_bytes();
        out.reserve(self.width * self.height);
        for row in (0..self.height).rev() {
            for &v in &self.cells[row * self.width..(row + 1) * self.width] {
                out.push(match v {
                    0..=25 => 254,
                    65..=100 => 0,
                    _ => 205,
                });
            }
        }
        out
    }

    /// The YAML `map_server` reads, naming `image` (relative to the YAML file).
    pub fn to_yaml(&self, image: &str) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            "image: {image}\nresolution: {:.6}\norigin: [{:.6}, {:.6}, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            self.resolution, self.origin.x, self.origin.y
        );
        s
    }

    /// Writes `<stem>.pgm` and `<stem>.yaml` (map_server format); returns the YAML path.
    pub fn write_map_server(&self, stem: impl AsRef<Path>) -> Result<PathBuf> {
        let stem = stem.as_ref();
        let pgm = stem.with_extension("pgm");
        let yaml = stem.with_extension("yaml");
        let image = pgm
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        std::fs::write(&pgm, self.to_pgm_bytes()).map_err(|source| OctreeError::Io {
            path: pgm.clone(),
            source,
        })?;
        std::fs::write(&yaml, self.to_yaml(&image)).map_err(|source| OctreeError::Io {
            path: yaml.clone(),
            source,
        })?;
        Ok(yaml)
    }

    /// Reads a map_server YAML + PGM pair (trinary interpretation: occupancy `(255 - v) / 255`
    /// above `occupied_thresh` is occupied, below `free_thresh` free, else unknown; `negate`
    /// honoured). The yaw of `origin` must be 0.
    pub fn read_map_server(yaml_path: impl AsRef<Path>) -> Result<Self> {
        let yaml_path = yaml_path.as_ref();
        let name = yaml_path.display().to_string();
        let fmt = |message: String| OctreeError::Format {
            source_name: name.clone(),
            message,
        };
        let text = std::fs::read_to_string(yaml_path).map_err(|source| OctreeError::Io {
            path: yaml_path.to_path_buf(),
            source,
        })?;
        let (mut image, mut resolution, mut origin) = (None, None, None);
        let (mut negate, mut occ_t, mut free_t) = (false, 0.65, 0.196);
        for (n, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let Some((key, value)) = line.split_once(':') else {
                return Err(fmt(format!(
                    "line {}: expected \"key: value\", found {line:?}",
                    n + 1
                )));
            };
            let value = value.trim();
            let num = |v: &str| {
                v.parse::<f64>()
                    .map_err(|_| fmt(format!("line {}: {key}: {v:?} is not a number", n + 1)))
            };
            match key.trim() {
                "image" => image = Some(value.trim_matches('"').to_string()),
                "resolution" => resolution = Some(num(value)?),
                "origin" => {
                    let inner = value.trim_start_matches('[').trim_end_matches(']');
                    let v: Vec<f64> = inner
                        .split(',')
                        .map(|s| num(s.trim()))
                        .collect::<Result<_>>()?;
                    if v.len() != 3 {
                        return Err(fmt(format!("line {}: origin needs [x, y, yaw]", n + 1)));
                    }
                    if v[2] != 0.0 {
                        return Err(fmt(format!(
                            "line {}: rotated maps (yaw {}) are not supported",
                            n + 1,
                            v[2]
                        )));
                    }
                    origin = Some(Point2::new(v[0], v[1]));
                }
                "negate" => negate = num(value)? != 0.0,
                "occupied_thresh" => occ_t = num(value)?,
                "free_thresh" => free_t = num(value)?,
                _ => {}
            }
        }
        let image = image.ok_or_else(|| fmt("no \"image\" key".into()))?;
        let resolution = resolution.ok_or_else(|| fmt("no \"resolution\" key".into()))?;
        let origin = origin.ok_or_else(|| fmt("no \"origin\" key".into()))?;
        let pgm_path = yaml_path.parent().unwrap_or(Path::new(".")).join(&image);
        let bytes = std::fs::read(&pgm_path).map_err(|source| OctreeError::Io {
            path: pgm_path.clone(),
            source,
        })?;
        let (width, height, pixels) = parse_pgm(&bytes, &pgm_path.display().to_string())?;
        let mut grid = Self::new(resolution, origin, width, height)?;
        for row in 0..height {
            for col in 0..width {
                let v = f64::from(pixels[row * width + col]);
                let occ = if negate {
                    v / 255.0
                } else {
                    (255.0 - v) / 255.0
                };
                let cell = if occ > occ_t {
                    OCCUPIED
                } else if occ < free_t {
                    FREE
                } else {
                    UNKNOWN
                };
                grid.cells[(height - 1 - row) * width + col] = cell;
            }
        }
        Ok(grid)
    }
}

/// Parses an 8-bit binary PGM (P5): (width, height, pixels top row first).
fn parse_pgm(bytes: &[u8], name: &str) -> Result<(usize, usize, Vec<u8>)> {
    let fmt = |message: String| OctreeError::Format {
        source_name: name.to_string(),
        message,
    };
    let mut pos = 0;
    let mut fields = Vec::new();
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if pos < bytes.len() && bytes[pos] == b'#' {
            while pos < bytes.len() && bytes[pos] != b'\n' {
                pos += 1;
            }
            continue;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(fmt("truncated PGM header".into()));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // the single whitespace after maxval
    if fields[0] != "P5" {
        return Err(fmt(format!("not a binary PGM: magic {:?}", fields[0])));
    }
    let parse = |s: &str, what: &str| {
        s.parse::<usize>()
            .map_err(|_| fmt(format!("PGM {what} {s:?} is not a number")))
    };
    let (w, h, maxval) = (
        parse(&fields[1], "width")?,
        parse(&fields[2], "height")?,
        parse(&fields[3], "maxval")?,
    );
    if maxval != 255 {
        return Err(fmt(format!("PGM maxval {maxval} unsupported (need 255)")));
    }
    let Some(n) = w.checked_mul(h) else {
        return Err(fmt(format!("PGM size {w} x {h} is too large")));
    };
    if bytes.len().saturating_sub(pos) < n {
        return Err(fmt(format!(
            "truncated PGM: {} pixel bytes for {w} x {h}",
            bytes.len().saturating_sub(pos)
        )));
    }
    let pixels = bytes
        .get(pos..pos + n)
        .ok_or_else(|| fmt("truncated PGM: no pixel data".into()))?;
    Ok((w, h, pixels.to_vec()))
}

/// SplitMix64, for the seeded plane sampling.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn fit_ground_plane(candidates: &[Point3<f64>], fit: &PlaneFit) -> Result<GroundPlane> {
    let no_plane =
        |why: String| OctreeError::InvalidParameter(format!("ground plane fit failed: {why}"));
    if candidates.len() < 3 {
        return Err(no_plane(format!(
            "{} occupied voxels below {} m (need 3)",
            candidates.len(),
            fit.candidate_max_height
        )));
    }
    let cos_tilt = fit.max_tilt_deg.to_radians().cos();
    let mut rng = SplitMix(fit.seed);
    let mut best: Option<(Vector3<f64>, f64, usize)> = None;
    for _ in 0..fit.iterations.max(1) {
        let (a, b, c) = (
            candidates[rng.below(candidates.len())],
            candidates[rng.below(candidates.len())],
            candidates[rng.below(candidates.len())],
        );
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len < 1e-12 {
            continue;
        }
        let mut n = n / len;
        if n.z < 0.0 {
            n = -n;
        }
        if n.z < cos_tilt {
            continue;
        }
        let d = -n.dot(&a.coords);
        let inliers = candidates
            .iter()
            .filter(|p| (n.dot(&p.coords) + d).abs() <= fit.distance_threshold)
            .count();
        if best.is_none_or(|(_, _, k)| inliers > k) {
            best = Some((n, d, inliers));
        }
    }
    let Some((n, d, _)) = best else {
        return Err(no_plane(format!(
            "no plane within {} deg of up among {} candidates",
            fit.max_tilt_deg,
            candidates.len()
        )));
    };
    // Least-squares refinement on the inliers: normal = smallest-eigenvalue eigenvector.
    let inliers: Vec<&Point3<f64>> = candidates
        .iter()
        .filter(|p| (n.dot(&p.coords) + d).abs() <= fit.distance_threshold)
        .collect();
    let mean = inliers.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / inliers.len() as f64;
    let cov = inliers.iter().fold(nalgebra::Matrix3::zeros(), |s, p| {
        let q = p.coords - mean;
        s + q * q.transpose()
    });
    let eig = SymmetricEigen::new(cov);
    let imin = eig.eigenvalues.imin();
    let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
    if normal.z < 0.0 {
        normal = -normal;
    }
    let (normal, offset) = if normal.z >= cos_tilt {
        (normal, -normal.dot(&mean))
    } else {
        (n, d)
    };
    let count = candidates
        .iter()
        .filter(|p| (normal.dot(&p.coords) + offset).abs() <= fit.distance_threshold)
        .count();
    Ok(GroundPlane {
        normal,
        offset,
        inliers: count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::OcTree;

    /// Occupied voxels on a floor (z = 0 layer, optionally tilted about x by `tilt`), a
    /// 0.4 x 0.3 x 0.5 m box at (1.0, 0.5), free space above the floor; z-up world.
    fn scene(tilt: f64) -> OcTree {
        let mut tree = OcTree::new(0.05).expect("tree");
        let hit = tree.log_odds_params().hit;
        let miss = tree.log_odds_params().miss;
        let res = 0.05;
        for i in -30..30 {
            for j in -30..30 {
                let (x, y) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
                let floor_z = y * tilt.tan();
                tree.update_node(Point3::new(x, y, floor_z), true);
                // Free column above the floor up to 1 m.
                for k in 2..20 {
                    let p = Point3::new(x, y, floor_z + f64::from(k) * res);
                    let key = tree.keys().coord_to_key(p.x, p.y, p.z).expect("key");
                    tree.update_key(key, miss);
                }
            }
        }
        for i in 0..8 {
            for j in 0..6 {
                for k in 2..10 {
                    let p = Point3::new(
                        0.8 + (f64::from(i) + 0.5) * res,
                        0.35 + (f64::from(j) + 0.5) * res,
                        (f64::from(k) + 0.5) * res,
                    );
                    let key = tree.keys().coord_to_key(p.x, p.y, p.z).expect("key");
                    tree.update_key(key, hit);
                    tree.update_key(key, hit);
                }
            }
        }
        tree
    }

    fn box_cell(grid: &OccupancyGrid2D, x: f64, y: f64) -> i8 {
        let (cx, cy) = grid.cell_of(x, y).expect("inside");
        grid.get(cx, cy).expect("cell")
    }

    #[test]
    fn box_is_an_obstacle_and_the_floor_is_free() {
        let tree = scene(0.0);
        let (grid, _) = OccupancyGrid2D::from_map(&tree, &GridProjection::default()).expect("grid");
        // The box covers 8 x 6 cells; everything else seen is free.
        assert_eq!(grid.count(OCCUPIED), 48);
        assert_eq!(box_cell(&grid, 1.0, 0.5), OCCUPIED);
        assert_eq!(box_cell(&grid, -1.0, -1.0), FREE);
        assert_eq!(grid.count(FREE) + 48, 60 * 60);
        assert_eq!((grid.width, grid.height), (60, 60));
        assert!((grid.origin.x + 1.5).abs() < 1e-9 && (grid.origin.y + 1.5).abs() < 1e-9);
    }

    #[test]
    fn tilted_floor_needs_the_plane_fit() {
        let tilt = 6f64.to_radians();
        let tree = scene(tilt);
        // By height, the far, raised part of the floor shows up as obstacles.
        let (by_height, _) =
            OccupancyGrid2D::from_map(&tree, &GridProjection::default()).expect("grid");
        assert!(
            by_height.count(OCCUPIED) > 100,
            "{}",
            by_height.count(OCCUPIED)
        );
        let projection = GridProjection {
            ground: GroundRemoval::PlaneFit(PlaneFit::default()),
            ..Default::default()
        };
        let (fitted, plane) = OccupancyGrid2D::from_map(&tree, &projection).expect("grid");
        let plane = plane.expect("plane");
        let truth = Vector3::new(0.0, -tilt.sin(), tilt.cos());
        assert!(
            plane.normal.angle(&truth) < 1f64.to_radians(),
            "normal {:?}",
            plane.normal
        );
        assert_eq!(box_cell(&fitted, 1.0, 0.5), OCCUPIED);
        assert_eq!(box_cell(&fitted, -1.0, 1.4), FREE);
        // Only the box's 8 x 6 cells remain obstacles.
        assert_eq!(fitted.count(OCCUPIED), 48);
    }

    #[test]
    fn camera_frame_with_y_down_gives_the_same_grid() {
        let tree = scene(0.0);
        // The same scene in a y-down frame: world (x, y, z) -> camera (x, -z, y).
        let mut cam = OcTree::new(0.05).expect("tree");
        for leaf in tree.leaves() {
            let n = (leaf.size / 0.05).round() as i32;
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        let c = leaf.center.coords - Vector3::repeat((leaf.size - 0.05) / 2.0)
                            + Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * 0.05;
                        let p = Point3::new(c.x, -c.z, c.y);
                        let key = cam.keys().coord_to_key(p.x, p.y, p.z).expect("key");
                        cam.set_key_log_odds(key, leaf.log_odds);
                    }
                }
            }
        }
        let projection =
            GridProjection::with_up(-Vector3::y(), Point3::origin()).expect("projection");
        let (a, _) = OccupancyGrid2D::from_map(&tree, &GridProjection::default()).expect("grid");
        let (b, _) = OccupancyGrid2D::from_map(&cam, &projection).expect("grid");
        assert_eq!((a.width, a.height), (b.width, b.height));
        assert_eq!(a.cells, b.cells);
        // World <-> cell helpers agree with the frame change.
        let (cx, cy) = b
            .cell_of_world(Point3::new(1.01, -0.3, 0.51))
            .expect("cell");
        assert!(b.is_occupied(cx, cy));
        let back = b.cell_center_world(cx, cy, 0.3);
        assert!(
            (back.x - 1.025).abs() < 1e-9
                && (back.y + 0.3).abs() < 1e-9
                && (back.z - 0.525).abs() < 1e-9
        );
    }

    #[test]
    fn inflation_stamps_a_disc() {
        let mut grid = OccupancyGrid2D::new(0.05, Point2::origin(), 41, 41).expect("grid");
        grid.set(20, 20, OCCUPIED);
        grid.inflate(0.25);
        // Integer points with i^2 + j^2 <= 5^2: 81.
        assert_eq!(grid.count(OCCUPIED), 81);
        assert!(grid.is_occupied(25, 20) && !grid.is_occupied(25, 21) && grid.is_occupied(24, 23));
        assert!(grid.is_unknown(0, 0) && grid.is_unknown(1000, 0));
    }

    #[test]
    fn map_server_files_round_trip() {
        let tree = scene(0.0);
        let (mut grid, _) =
            OccupancyGrid2D::from_map(&tree, &GridProjection::default()).expect("grid");
        grid.set(0, 0, UNKNOWN);
        let dir = sg_testdata::scratch_dir("sg-octree-grid");
        let yaml = grid.write_map_server(dir.join("map")).expect("write");
        let text = std::fs::read_to_string(&yaml).expect("yaml");
        assert!(text.starts_with(
            "image: map.pgm\nresolution: 0.050000\norigin: [-1.500000, -1.500000, 0.000000]\n"
        ));
        let pgm = grid.to_pgm_bytes();
        let header = format!(
            "P5\n# CREATOR: sg-octree 0.050 m/pix\n{} {}\n255\n",
            grid.width, grid.height
        );
        assert!(pgm.starts_with(header.as_bytes()));
        // Cell (0, 0) is the first pixel of the last image row.
        assert_eq!(pgm[header.len() + (grid.height - 1) * grid.width], 205);
        let back = OccupancyGrid2D::read_map_server(&yaml).expect("read");
        assert_eq!(back.cells, grid.cells);
        assert_eq!(
            (back.width, back.height, back.origin),
            (grid.width, grid.height, grid.origin)
        );
        std::fs::write(dir.join("map.pgm"), &pgm[..pgm.len() - 5]).expect("truncate");
        let e = OccupancyGrid2D::read_map_server(&yaml).expect_err("truncated");
        assert!(e.to_string().contains("truncated PGM"), "{e}");
    }
}
