//! The [`OccupancyMap`] trait: what a 3D occupancy map offers the rest of sg-slam.
//!
//! # For users
//!
//! Code that builds or queries a map (the semantic-mapping thread, the navigation grid, the
//! robot) takes `impl OccupancyMap` (or `&mut dyn OccupancyMap`), so the pure-Rust [`OcTree`]
//! and a native backend are interchangeable:
//!
//! ```
//! use nalgebra::{Point3, Vector3};
//! use sg_octree::{OcTree, Occupancy, OccupancyMap, RayCast};
//!
//! fn wall_distance(map: &dyn OccupancyMap) -> Option<f64> {
//!     match map.cast_ray(Point3::origin(), Vector3::x(), true, Some(10.0)) {
//!         RayCast::Hit(p) => Some(p.x),
//!         _ => None,
//!     }
//! }
//!
//! let mut tree = OcTree::new(0.05).unwrap();
//! let wall: Vec<Point3<f32>> = (0..20).map(|i| Point3::new(2.0, -0.5 + 0.05 * i as f32, 0.01)).collect();
//! tree.insert_scan(&wall, Point3::new(0.01, 0.01, 0.01), None);
//! assert_eq!(tree.occupancy(Point3::new(2.01, 0.0, 0.01)), Occupancy::Occupied);
//! assert!((wall_distance(&tree).unwrap() - 2.025).abs() < 1e-6);
//! ```
//!
//! # For implementors
//!
//! Scans are `f32` points with the sensor origin in the map frame; queries are `f64`. Unknown
//! space must be reported as [`Occupancy::Unknown`], never as free.

use nalgebra::{Point3, Vector3};

use crate::insert::{RayCast, ScanStats};
use crate::tree::{Leaf, OcTree, Occupancy};

/// A 3D occupancy map built from range scans.
pub trait OccupancyMap {
    /// Size of the smallest cell, metres.
    fn resolution(&self) -> f64;

    /// Integrates one scan (points in the map frame) taken from `sensor_origin`; rays longer
    /// than `max_range` (metres, `None` = unlimited) are cut and mark no end point.
    fn insert_scan(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats;

    /// Occupancy of the cell containing `point`.
    fn occupancy(&self, point: Point3<f64>) -> Occupancy;

    /// Occupancy probability of the cell containing `point`, `None` if unknown.
    fn probability(&self, point: Point3<f64>) -> Option<f64>;

    /// Calls `f` for every leaf (known cell) of the map.
    fn for_each_leaf(&self, f: &mut dyn FnMut(&Leaf));

    /// Casts a ray until it meets an occupied cell (see [`OcTree::cast_ray`]).
    fn cast_ray(
        &self,
        origin: Point3<f64>,
        direction: Vector3<f64>,
        ignore_unknown: bool,
        max_range: Option<f64>,
    ) -> RayCast;

    /// Axis-aligned bounds `(min, max)` of the known cells, `None` when the map is empty.
    fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)>;
}

impl OccupancyMap for OcTree {
    fn resolution(&self) -> f64 {
        OcTree::resolution(self)
    }

    fn insert_scan(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        OcTree::insert_scan(self, points, sensor_origin, max_range)
    }

    fn occupancy(&self, point: Point3<f64>) -> Occupancy {
        OcTree::occupancy(self, point)
    }

    fn probability(&self, point: Point3<f64>) -> Option<f64> {
        self.search(point)
            .map(|l| crate::params::probability(f64::from(l)))
    }

    fn for_each_leaf(&self, f: &mut dyn FnMut(&Leaf)) {
        for leaf in self.leaves() {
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
        OcTree::cast_ray(self, origin, direction, ignore_unknown, max_range)
    }

    fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        OcTree::bounds(self)
    }
}

impl<M: OccupancyMap + ?Sized> OccupancyMap for &mut M {
    fn resolution(&self) -> f64 {
        (**self).resolution()
    }
    fn insert_scan(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        (**self).insert_scan(points, sensor_origin, max_range)
    }
    fn occupancy(&self, point: Point3<f64>) -> Occupancy {
        (**self).occupancy(point)
    }
    fn probability(&self, point: Point3<f64>) -> Option<f64> {
        (**self).probability(point)
    }
    fn for_each_leaf(&self, f: &mut dyn FnMut(&Leaf)) {
        (**self).for_each_leaf(f)
    }
    fn cast_ray(
        &self,
        origin: Point3<f64>,
        direction: Vector3<f64>,
        ignore_unknown: bool,
        max_range: Option<f64>,
    ) -> RayCast {
        (**self).cast_ray(origin, direction, ignore_unknown, max_range)
    }
    fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        (**self).bounds()
    }
}
