//! The native backend: liboctomap 1.9 behind the [`OccupancyMap`] trait (cargo feature
//! `liboctomap`, through `octomap-sys`; needs Debian's `liboctomap-dev`).
//!
//! ```
//! use nalgebra::Point3;
//! use sg_octree::{liboctomap::LibOctomap, OcTree, OccupancyMap};
//!
//! fn build(map: &mut dyn OccupancyMap) {
//!     map.insert_scan(&[Point3::new(1.0, 0.0, 0.0)], Point3::origin(), None);
//! }
//! let mut native = LibOctomap::new(0.05).unwrap();
//! let mut rust = OcTree::new(0.05).unwrap();
//! build(&mut native);
//! build(&mut rust);
//! let p = Point3::new(1.0, 0.0, 0.0);
//! assert_eq!(native.occupancy(p), rust.occupancy(p));
//! ```

use nalgebra::{Point3, Vector3};

use crate::error::{OctreeError, Result};
use crate::insert::{RayCast, ScanStats};
use crate::key::{KeyConverter, OcTreeKey};
use crate::map::OccupancyMap;
use crate::params::{probability, OccupancyParams};
use crate::tree::{Leaf, Occupancy};

/// A liboctomap `octomap::OcTree` implementing [`OccupancyMap`].
#[derive(Debug)]
pub struct LibOctomap {
    tree: octomap_sys::OcTree,
    conv: KeyConverter,
    threshold: f32,
}

impl LibOctomap {
    /// An empty liboctomap tree with liboctomap's default parameters.
    pub fn new(resolution: f64) -> Result<Self> {
        Self::with_params(resolution, OccupancyParams::default())
    }

    /// An empty liboctomap tree with the given parameters.
    pub fn with_params(resolution: f64, params: OccupancyParams) -> Result<Self> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(OctreeError::InvalidParameter(format!(
                "resolution must be finite and > 0, got {resolution}"
            )));
        }
        params.validate()?;
        let mut tree = octomap_sys::OcTree::new(resolution)
            .map_err(|e| OctreeError::InvalidParameter(format!("liboctomap: {e}")))?;
        tree.set_params(
            params.prob_hit,
            params.prob_miss,
            params.clamping_min,
            params.clamping_max,
            params.occupancy_threshold,
        );
        let threshold = tree.log_odds_params().threshold;
        Ok(Self {
            tree,
            conv: KeyConverter::new(resolution),
            threshold,
        })
    }

    /// The wrapped liboctomap tree (for its file IO and other calls).
    pub fn inner(&mut self) -> &mut octomap_sys::OcTree {
        &mut self.tree
    }
}

impl OccupancyMap for LibOctomap {
    fn resolution(&self) -> f64 {
        self.conv.resolution()
    }

    fn insert_scan(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let flat: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let origin = [sensor_origin.x, sensor_origin.y, sensor_origin.z];
        let ok =
            self.tree
                .insert_point_cloud(&flat, origin, max_range.unwrap_or(-1.0), false, false);
        // liboctomap reports no per-scan counts; only the number of points is known.
        ScanStats {
            points: points.len(),
            rays: if ok { points.len() } else { 0 },
            ..Default::default()
        }
    }

    fn occupancy(&self, point: Point3<f64>) -> Occupancy {
        match self.tree.search(point.x, point.y, point.z) {
            None => Occupancy::Unknown,
            Some(l) if l >= self.threshold => Occupancy::Occupied,
            Some(_) => Occupancy::Free,
        }
    }

    fn probability(&self, point: Point3<f64>) -> Option<f64> {
        self.tree
            .search(point.x, point.y, point.z)
            .map(|l| probability(f64::from(l)))
    }

    fn for_each_leaf(&self, f: &mut dyn FnMut(&Leaf)) {
        for l in self.tree.leaves() {
            let key = OcTreeKey::from_center_key(l.key, l.depth);
            let [x, y, z] = self.conv.key_to_coord(key, l.depth);
            let leaf = Leaf {
                key,
                depth: l.depth,
                center: Point3::new(x, y, z),
                size: self.conv.node_size(l.depth),
                log_odds: l.log_odds,
                occupancy: if l.log_odds >= self.threshold {
                    Occupancy::Occupied
                } else {
                    Occupancy::Free
                },
                color: None,
            };
            f(&leaf);
        }
    }

    fn cast_ray(
        &self,
        origin: Point3<f64>,
        direction: Vector3<f64>,
        ignore_unknown: bool,
        max_range: Option<f64>,
    ) -> RayCast {
        let o = [origin.x as f32, origin.y as f32, origin.z as f32];
        let d = [direction.x as f32, direction.y as f32, direction.z as f32];
        let (hit, end) = self
            .tree
            .cast_ray(o, d, ignore_unknown, max_range.unwrap_or(-1.0));
        let end_point = Point3::new(f64::from(end[0]), f64::from(end[1]), f64::from(end[2]));
        if hit {
            return RayCast::Hit(end_point);
        }
        // liboctomap only says "no hit"; recover why from where the ray stopped.
        if self
            .conv
            .coord_to_key(end_point.x, end_point.y, end_point.z)
            .is_none()
        {
            return RayCast::OutOfBounds;
        }
        if let Some(r) = max_range.filter(|r| *r > 0.0) {
            if (end_point - origin).norm() > r {
                return RayCast::MaxRange(end_point);
            }
        }
        if self
            .tree
            .search(end_point.x, end_point.y, end_point.z)
            .is_none()
            && !ignore_unknown
        {
            RayCast::Unknown(end_point)
        } else {
            RayCast::OutOfBounds
        }
    }

    fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        if self.tree.size() == 0 {
            return None;
        }
        let (min, max) = self.tree.metric_bounds();
        Some((Point3::from(min), Point3::from(max)))
    }
}
