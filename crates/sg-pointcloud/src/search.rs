//! Neighbour search over a cloud (a kiddo immutable k-d tree).
//!
//! Squared distances are `((dx*dx) + dy*dy) + dz*dz` in `f32`, the same operation order as
//! FLANN's L2 (and so PCL's `KdTreeFLANN`), which keeps radius and k-NN results bit-identical
//! to PCL's at their boundaries. Leaves hold 128 points (measured faster than 32 for the k = 50
//! searches of outlier removal and the radius searches of clustering).

use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;

use crate::cloud::PointCloud;
use crate::error::{PointCloudError, Result};

/// A k-d tree over the points of one cloud; items are point indices.
pub struct NeighborIndex<'a> {
    points: &'a [[f32; 3]],
    tree: Option<ImmutableKdTree<f32, u32, 3, 128>>,
}

impl<'a> NeighborIndex<'a> {
    /// Builds the index. Fails on a non-finite point or more than `u32::MAX` points.
    pub fn new(cloud: &'a PointCloud) -> Result<Self> {
        let points = cloud.points();
        if let Some(index) = cloud.first_non_finite() {
            return Err(PointCloudError::NonFinitePoint {
                index,
                point: points[index],
            });
        }
        if points.len() > u32::MAX as usize {
            return Err(PointCloudError::InvalidParameter {
                name: "cloud",
                reason: format!("{} points exceed the u32 index range", points.len()),
            });
        }
        let tree = (!points.is_empty()).then(|| ImmutableKdTree::new_from_slice(points));
        Ok(Self { points, tree })
    }

    /// The indexed points.
    pub fn points(&self) -> &'a [[f32; 3]] {
        self.points
    }

    /// The `k` nearest points to `query` as `(squared distance, index)`, nearest first (the
    /// query point itself is included when it is in the cloud). `k` is clamped to the cloud size.
    pub fn nearest(&self, query: &[f32; 3], k: usize) -> Vec<(f32, usize)> {
        let k = k.min(self.points.len());
        let (Some(k), Some(tree)) = (NonZero::new(k), &self.tree) else {
            return Vec::new();
        };
        tree.nearest_n::<SquaredEuclidean>(query, k)
            .into_iter()
            .map(|n| (n.distance, n.item as usize))
            .collect()
    }

    /// Indices of the points strictly closer than `radius` to `query` (FLANN's radius search
    /// condition `d^2 < r^2`), in no particular order.
    pub fn within(&self, query: &[f32; 3], radius: f32) -> Vec<usize> {
        let mut out = Vec::new();
        self.within_into(query, radius * radius, &mut out);
        out
    }

    pub(crate) fn within_into(&self, query: &[f32; 3], radius_squared: f32, out: &mut Vec<usize>) {
        out.clear();
        let Some(tree) = &self.tree else { return };
        out.extend(
            tree.within_unsorted_exclusive::<SquaredEuclidean>(query, radius_squared, false)
                .into_iter()
                .filter(|n| n.distance < radius_squared)
                .map(|n| n.item as usize),
        );
    }
}

/// FLANN's squared distance (see the module docs).
#[cfg(test)]
pub(crate) fn squared_distance(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brute_force_agreement() {
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let pts: Vec<[f32; 3]> = (0..2000).map(|_| [next(), next(), next()]).collect();
        let cloud = PointCloud::from_points(pts.clone());
        let index = NeighborIndex::new(&cloud).expect("finite");
        for q in pts.iter().take(50) {
            let mut brute: Vec<(f32, usize)> = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (squared_distance(q, p), i))
                .collect();
            brute.sort_by(|a, b| a.0.total_cmp(&b.0));
            let knn = index.nearest(q, 10);
            let d: Vec<f32> = knn.iter().map(|x| x.0).collect();
            let e: Vec<f32> = brute.iter().take(10).map(|x| x.0).collect();
            assert_eq!(d, e);
            let mut within = index.within(q, 0.1);
            within.sort_unstable();
            let mut expect: Vec<usize> = brute
                .iter()
                .filter(|x| x.0 < 0.1f32 * 0.1)
                .map(|x| x.1)
                .collect();
            expect.sort_unstable();
            assert_eq!(within, expect);
        }
        assert!(NeighborIndex::new(&PointCloud::from_points(vec![[f32::NAN, 0.0, 0.0]])).is_err());
    }
}
