//! Euclidean cluster extraction with the semantics of `pcl::EuclideanClusterExtraction`.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{PointCloudError, Result};
use crate::search::NeighborIndex;

/// Euclidean clustering (PCL 1.13 `extractEuclideanClusters`): two points are connected when
/// their distance is strictly below `tolerance` (FLANN's `d^2 < r^2` in `f32`); a cluster is a
/// connected component. Components with fewer than `min_size` or more than `max_size` points
/// are dropped whole (PCL does not split a too-large component).
///
/// Clusters are returned largest first (ties: by smallest index), each as increasing point
/// indices, the order PCL's `extract` produces up to ties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EuclideanClustering {
    tolerance: f32,
    min_size: usize,
    max_size: usize,
}

impl EuclideanClustering {
    /// A clustering with distance `tolerance` (metres, finite and positive) and cluster sizes in
    /// `[min_size, max_size]` (`min_size <= max_size`). SG-SLAM: 0.02 m, 1000, 30000.
    pub fn new(tolerance: f32, min_size: usize, max_size: usize) -> Result<Self> {
        if !(tolerance.is_finite() && tolerance > 0.0) {
            return Err(PointCloudError::InvalidParameter {
                name: "tolerance",
                reason: format!("must be finite and positive, got {tolerance}"),
            });
        }
        if min_size > max_size {
            return Err(PointCloudError::InvalidParameter {
                name: "min_size",
                reason: format!("min_size {min_size} exceeds max_size {max_size}"),
            });
        }
        Ok(Self {
            tolerance,
            min_size,
            max_size,
        })
    }

    /// The distance tolerance.
    pub fn tolerance(&self) -> f32 {
        self.tolerance
    }

    /// Clusters of `cloud` as index lists. An empty cloud gives no cluster.
    ///
    /// # Errors
    /// [`PointCloudError::NonFinitePoint`] for NaN or infinite coordinates.
    pub fn extract(&self, cloud: &PointCloud) -> Result<Vec<Vec<usize>>> {
        let n = cloud.len();
        if n == 0 {
            return Ok(Vec::new());
        }
        let index = NeighborIndex::new(cloud)?;
        let points = cloud.points();
        let r2 = self.tolerance * self.tolerance;
        let parent: Vec<AtomicU32> = (0..n as u32).map(AtomicU32::new).collect();
        (0..n)
            .into_par_iter()
            .with_min_len(512)
            .for_each_init(Vec::new, |buf, i| {
                index.within_into(&points[i], r2, buf);
                for &j in buf.iter() {
                    if j > i {
                        unite(&parent, i as u32, j as u32);
                    }
                }
            });
        // Group by root.
        let roots: Vec<u32> = (0..n as u32).map(|i| find(&parent, i)).collect();
        let mut sizes = vec![0u32; n];
        for &r in &roots {
            sizes[r as usize] += 1;
        }
        let mut slot = vec![u32::MAX; n];
        let mut clusters: Vec<Vec<usize>> = Vec::new();
        for (i, &r) in roots.iter().enumerate() {
            let size = sizes[r as usize] as usize;
            if size < self.min_size || size > self.max_size {
                continue;
            }
            let s = &mut slot[r as usize];
            if *s == u32::MAX {
                *s = clusters.len() as u32;
                clusters.push(Vec::with_capacity(size));
            }
            clusters[*s as usize].push(i);
        }
        // Stable sort keeps the first-index order among equal sizes.
        clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
        Ok(clusters)
    }

    /// Clusters of the sub-cloud `indices` of `cloud` (PCL's `setIndices`), as indices into
    /// `cloud`. Fails when an index is out of bounds.
    pub fn extract_indices(
        &self,
        cloud: &PointCloud,
        indices: &[usize],
    ) -> Result<Vec<Vec<usize>>> {
        let sub = cloud.select(indices)?;
        Ok(self
            .extract(&sub)?
            .into_iter()
            .map(|c| {
                let mut c: Vec<usize> = c.into_iter().map(|i| indices[i]).collect();
                c.sort_unstable();
                c
            })
            .collect())
    }

    /// The clusters as clouds (colours kept), largest first.
    pub fn extract_clouds(&self, cloud: &PointCloud) -> Result<Vec<PointCloud>> {
        self.extract(cloud)?
            .iter()
            .map(|c| cloud.select(c))
            .collect()
    }
}

/// Root of `i` with path halving (benign races: every write stores an ancestor).
fn find(parent: &[AtomicU32], mut i: u32) -> u32 {
    loop {
        let p = parent[i as usize].load(Ordering::Relaxed);
        if p == i {
            return i;
        }
        let gp = parent[p as usize].load(Ordering::Relaxed);
        if gp != p {
            let _ = parent[i as usize].compare_exchange_weak(
                p,
                gp,
                Ordering::Relaxed,
                Ordering::Relaxed,
            );
        }
        i = gp;
    }
}

/// Lock-free union: links the larger root under the smaller one with a CAS, retrying on races.
fn unite(parent: &[AtomicU32], a: u32, b: u32) {
    let (mut a, mut b) = (a, b);
    loop {
        a = find(parent, a);
        b = find(parent, b);
        if a == b {
            return;
        }
        let (hi, lo) = if a > b { (a, b) } else { (b, a) };
        if parent[hi as usize]
            .compare_exchange(hi, lo, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_split_at_the_tolerance_and_sizes_filter_whole_components() {
        // Chain A: 5 points 0.01 apart; chain B: 3 points 0.01 apart, 1 m away; a singleton.
        let mut pts: Vec<[f32; 3]> = (0..5).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
        pts.extend((0..3).map(|i| [1.0 + i as f32 * 0.01, 0.0, 0.0]));
        pts.push([0.0, 3.0, 0.0]);
        let cloud = PointCloud::from_points(pts);
        let all = EuclideanClustering::new(0.015, 1, 100)
            .expect("valid")
            .extract(&cloud)
            .expect("finite");
        assert_eq!(all, vec![vec![0, 1, 2, 3, 4], vec![5, 6, 7], vec![8]]);
        let mid = EuclideanClustering::new(0.015, 2, 4)
            .expect("valid")
            .extract(&cloud)
            .expect("finite");
        assert_eq!(mid, vec![vec![5, 6, 7]]); // the 5-chain is too large and dropped whole
        let subset = EuclideanClustering::new(0.015, 1, 100)
            .expect("valid")
            .extract_indices(&cloud, &[8, 7, 6, 1, 0])
            .expect("in bounds");
        assert_eq!(subset, vec![vec![6, 7], vec![0, 1], vec![8]]);
        let tight = EuclideanClustering::new(0.005, 1, 100)
            .expect("valid")
            .extract(&cloud)
            .expect("finite");
        assert_eq!(tight.len(), 9);
        // Exactly at the tolerance is not connected (strict inequality, as FLANN).
        let two = PointCloud::from_points(vec![[0.0; 3], [0.5, 0.0, 0.0]]);
        assert_eq!(
            EuclideanClustering::new(0.5, 1, 10)
                .expect("valid")
                .extract(&two)
                .expect("ok")
                .len(),
            2
        );
    }

    #[test]
    fn bad_input() {
        assert!(EuclideanClustering::new(0.0, 1, 10).is_err());
        assert!(EuclideanClustering::new(f32::NAN, 1, 10).is_err());
        assert!(EuclideanClustering::new(0.1, 11, 10).is_err());
        let c = EuclideanClustering::new(0.1, 1, 10).expect("valid");
        assert!(c.extract(&PointCloud::new()).expect("ok").is_empty());
        assert!(c
            .extract(&PointCloud::from_points(vec![[f32::INFINITY, 0.0, 0.0]]))
            .is_err());
    }
}
