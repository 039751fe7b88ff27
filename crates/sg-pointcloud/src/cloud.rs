//! The point cloud container and axis-aligned boxes.

use nalgebra::{Isometry3, Point3};

use crate::error::{PointCloudError, Result};

/// An axis-aligned box in 3D, `min <= p <= max` per axis (both faces inclusive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest corner (metres).
    pub min: [f32; 3],
    /// Largest corner (metres).
    pub max: [f32; 3],
}

impl Aabb {
    /// A box from two opposite corners in any order.
    pub fn new(a: [f32; 3], b: [f32; 3]) -> Self {
        Self {
            min: [a[0].min(b[0]), a[1].min(b[1]), a[2].min(b[2])],
            max: [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])],
        }
    }

    /// A box from its centre and full edge lengths.
    pub fn from_center_size(center: [f32; 3], size: [f32; 3]) -> Self {
        let h = [size[0] * 0.5, size[1] * 0.5, size[2] * 0.5];
        Self::new(
            [center[0] - h[0], center[1] - h[1], center[2] - h[2]],
            [center[0] + h[0], center[1] + h[1], center[2] + h[2]],
        )
    }

    /// Centre of the box.
    pub fn center(&self) -> [f32; 3] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }

    /// Edge lengths along x, y, z (the object "length, width, height" of SG-SLAM).
    pub fn size(&self) -> [f32; 3] {
        [
            self.max[0] - self.min[0],
            self.max[1] - self.min[1],
            self.max[2] - self.min[2],
        ]
    }

    /// Volume in cubic metres.
    pub fn volume(&self) -> f32 {
        let s = self.size();
        s[0] * s[1] * s[2]
    }

    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: &[f32; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Self) -> Self {
        Self {
            min: [0, 1, 2].map(|k| self.min[k].min(other.min[k])),
            max: [0, 1, 2].map(|k| self.max[k].max(other.max[k])),
        }
    }
}

/// An unorganised point cloud: positions as `f32` metres and, optionally, one RGB colour per
/// point. Colours are either present for every point or for none.
///
/// The container accepts any coordinates (a PCD written by PCL may hold NaN points). The
/// filters document what they do with non-finite points: [`VoxelGrid`](crate::VoxelGrid)
/// skips them like PCL; outlier removal and clustering return
/// [`PointCloudError::NonFinitePoint`]. [`remove_non_finite`](Self::remove_non_finite) drops
/// them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    points: Vec<[f32; 3]>,
    colors: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    /// An empty cloud without colour.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty cloud with colour.
    pub fn new_colored() -> Self {
        Self {
            points: Vec::new(),
            colors: Some(Vec::new()),
        }
    }

    /// An empty cloud with room for `capacity` points, coloured or not.
    pub fn with_capacity(capacity: usize, colored: bool) -> Self {
        Self {
            points: Vec::with_capacity(capacity),
            colors: colored.then(|| Vec::with_capacity(capacity)),
        }
    }

    /// A cloud without colour.
    pub fn from_points(points: Vec<[f32; 3]>) -> Self {
        Self {
            points,
            colors: None,
        }
    }

    /// A coloured cloud; fails when the lengths differ.
    pub fn from_points_and_colors(points: Vec<[f32; 3]>, colors: Vec<[u8; 3]>) -> Result<Self> {
        if points.len() != colors.len() {
            return Err(PointCloudError::ColorMismatch(format!(
                "{} colours for {} points",
                colors.len(),
                points.len()
            )));
        }
        Ok(Self {
            points,
            colors: Some(colors),
        })
    }

    /// A cloud from points and optional colours; fails when the lengths differ.
    pub fn from_parts(points: Vec<[f32; 3]>, colors: Option<Vec<[u8; 3]>>) -> Result<Self> {
        match colors {
            Some(colors) => Self::from_points_and_colors(points, colors),
            None => Ok(Self::from_points(points)),
        }
    }

    /// Splits into points and colours.
    pub fn into_parts(self) -> (Vec<[f32; 3]>, Option<Vec<[u8; 3]>>) {
        (self.points, self.colors)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there is no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The positions.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }

    /// Mutable positions (the count cannot change through this).
    pub fn points_mut(&mut self) -> &mut [[f32; 3]] {
        &mut self.points
    }

    /// The colours, `None` for a cloud without colour.
    pub fn colors(&self) -> Option<&[[u8; 3]]> {
        self.colors.as_deref()
    }

    /// True when the cloud carries colour.
    pub fn has_colors(&self) -> bool {
        self.colors.is_some()
    }

    /// Drops the colours.
    pub fn strip_colors(&mut self) {
        self.colors = None;
    }

    /// Point `i` (panics when out of bounds, like slice indexing).
    pub fn point(&self, i: usize) -> [f32; 3] {
        self.points[i]
    }

    /// Colour of point `i`, `None` without colour or out of bounds.
    pub fn color(&self, i: usize) -> Option<[u8; 3]> {
        self.colors.as_ref().and_then(|c| c.get(i).copied())
    }

    /// Appends a point; a coloured cloud gets black (use [`push_colored`](Self::push_colored)).
    pub fn push(&mut self, point: [f32; 3]) {
        self.points.push(point);
        if let Some(colors) = &mut self.colors {
            colors.push([0, 0, 0]);
        }
    }

    /// Appends a coloured point; a cloud without colour ignores the colour.
    pub fn push_colored(&mut self, point: [f32; 3], color: [u8; 3]) {
        self.points.push(point);
        if let Some(colors) = &mut self.colors {
            colors.push(color);
        }
    }

    /// Appends another cloud. When only one of the two has colour the result keeps colour only
    /// if `self` has it, and the points of `other` get black.
    pub fn extend_from(&mut self, other: &PointCloud) {
        self.points.extend_from_slice(&other.points);
        if let Some(colors) = &mut self.colors {
            match &other.colors {
                Some(oc) => colors.extend_from_slice(oc),
                None => colors.resize(self.points.len(), [0, 0, 0]),
            }
        }
    }

    /// The sub-cloud of the given indices, in that order (PCL's `ExtractIndices` /
    /// `copyPointCloud(cloud, indices, out)`). Fails when an index is out of bounds.
    pub fn select(&self, indices: &[usize]) -> Result<PointCloud> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.points.len()) {
            return Err(PointCloudError::InvalidParameter {
                name: "indices",
                reason: format!("index {bad} out of bounds for {} points", self.points.len()),
            });
        }
        Ok(PointCloud {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            colors: self
                .colors
                .as_ref()
                .map(|c| indices.iter().map(|&i| c[i]).collect()),
        })
    }

    /// Keeps the points for which `keep(index, point)` is true.
    pub fn retain(&mut self, mut keep: impl FnMut(usize, &[f32; 3]) -> bool) {
        let mask: Vec<bool> = self
            .points
            .iter()
            .enumerate()
            .map(|(i, p)| keep(i, p))
            .collect();
        let mut it = mask.iter();
        self.points.retain(|_| *it.next().unwrap_or(&false));
        if let Some(colors) = &mut self.colors {
            let mut it = mask.iter();
            colors.retain(|_| *it.next().unwrap_or(&false));
        }
    }

    /// Drops points with a NaN or infinite coordinate; returns how many were dropped.
    pub fn remove_non_finite(&mut self) -> usize {
        let before = self.len();
        self.retain(|_, p| p.iter().all(|c| c.is_finite()));
        before - self.len()
    }

    /// Index of the first non-finite point, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.points
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
    }

    /// Applies a rigid transform in place (computed in `f64`, stored as `f32`).
    pub fn transform(&mut self, transform: &Isometry3<f64>) {
        let m = transform.to_homogeneous();
        for p in &mut self.points {
            let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            *p = [
                (m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)] * z + m[(0, 3)]) as f32,
                (m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)] * z + m[(1, 3)]) as f32,
                (m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)] * z + m[(2, 3)]) as f32,
            ];
        }
    }

    /// A transformed copy.
    pub fn transformed(&self, transform: &Isometry3<f64>) -> PointCloud {
        let mut out = self.clone();
        out.transform(transform);
        out
    }

    /// The axis-aligned bounds of the finite points (PCL's `getMinMax3D`), `None` when there is
    /// no finite point.
    pub fn bounds(&self) -> Option<Aabb> {
        bounds_of(self.points.iter())
    }

    /// Bounds of the points at `indices` (finite ones only); `None` when none is finite or an
    /// index is out of bounds.
    pub fn bounds_of_indices(&self, indices: &[usize]) -> Option<Aabb> {
        if indices.iter().any(|&i| i >= self.points.len()) {
            return None;
        }
        bounds_of(indices.iter().map(|&i| &self.points[i]))
    }

    /// Mean of the finite points (`f64` accumulation), `None` when there is none.
    pub fn centroid(&self) -> Option<Point3<f64>> {
        let mut sum = [0f64; 3];
        let mut n = 0usize;
        for p in self
            .points
            .iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
        {
            for k in 0..3 {
                sum[k] += f64::from(p[k]);
            }
            n += 1;
        }
        (n > 0).then(|| Point3::new(sum[0] / n as f64, sum[1] / n as f64, sum[2] / n as f64))
    }

    /// Indices of the points inside `region` (PCL's `CropBox` with the box faces inclusive).
    pub fn crop_indices(&self, region: &Aabb) -> Vec<usize> {
        self.points
            .iter()
            .enumerate()
            .filter(|(_, p)| region.contains(p))
            .map(|(i, _)| i)
            .collect()
    }

    /// The points inside `region`, colours kept.
    pub fn crop(&self, region: &Aabb) -> PointCloud {
        let indices = self.crop_indices(region);
        PointCloud {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            colors: self
                .colors
                .as_ref()
                .map(|c| indices.iter().map(|&i| c[i]).collect()),
        }
    }
}

fn bounds_of<'a>(points: impl Iterator<Item = &'a [f32; 3]>) -> Option<Aabb> {
    let mut min = [f32::MAX; 3];
    let mut max = [f32::MIN; 3];
    let mut any = false;
    for p in points.filter(|p| p.iter().all(|c| c.is_finite())) {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
        any = true;
    }
    any.then_some(Aabb { min, max })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_crop_and_bounds_keep_colours_aligned() {
        let cloud = PointCloud::from_points_and_colors(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 2.0, 3.0],
                [f32::NAN, 0.0, 0.0],
                [-1.0, 0.5, 2.0],
            ],
            vec![[1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4]],
        )
        .expect("same lengths");
        let b = cloud.bounds().expect("finite points exist");
        assert_eq!(b.min, [-1.0, 0.0, 0.0]);
        assert_eq!(b.max, [1.0, 2.0, 3.0]);
        assert_eq!(b.size(), [2.0, 2.0, 3.0]);
        let crop = cloud.crop(&Aabb::new([-1.0, 0.0, 1.0], [1.0, 2.0, 3.0]));
        assert_eq!(crop.points(), &[[1.0, 2.0, 3.0], [-1.0, 0.5, 2.0]]);
        assert_eq!(crop.colors(), Some(&[[2, 2, 2], [4, 4, 4]][..]));
        let sel = cloud.select(&[3, 0]).expect("in bounds");
        assert_eq!(sel.colors(), Some(&[[4, 4, 4], [1, 1, 1]][..]));
        assert!(cloud.select(&[4]).is_err());
        let mut c = cloud.clone();
        assert_eq!(c.remove_non_finite(), 1);
        assert_eq!(c.colors().map(<[_]>::len), Some(3));
        assert!(PointCloud::from_points_and_colors(vec![[0.0; 3]], vec![]).is_err());
        assert_eq!(PointCloud::new().bounds(), None);
    }
}
