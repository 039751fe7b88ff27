//! Statistical outlier removal with the semantics of `pcl::StatisticalOutlierRemoval`.

use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{PointCloudError, Result};
use crate::search::NeighborIndex;

/// Statistical outlier removal (PCL 1.13 `StatisticalOutlierRemoval::applyFilterIndices`):
///
/// 1. for every point `i`, `d_i` = mean of the Euclidean distances to its `mean_k` nearest
///    neighbours, excluding the point itself (PCL searches `mean_k + 1` neighbours and drops
///    the first; the sum of `sqrt(d^2)` runs in `f64`, nearest first, and `d_i` is stored as
///    `f32`);
/// 2. `mean` and the sample standard deviation `std` of all `d_i` in `f64`, with PCL's formula
///    `var = (sum(d^2) - sum(d)^2 / n) / (n - 1)` where each `d^2` is an `f32` product;
/// 3. a point is kept when `d_i <= mean + std_mul * std`.
///
/// SG-SLAM uses `mean_k = 50, std_mul = 2.0` for the map cloud and `50, 1.0` for objects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatisticalOutlierRemoval {
    mean_k: usize,
    std_mul: f64,
}

/// The full outcome of [`StatisticalOutlierRemoval::classify`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutlierClassification {
    /// Indices of the kept points, increasing.
    pub inliers: Vec<usize>,
    /// Indices of the removed points, increasing.
    pub outliers: Vec<usize>,
    /// Mean neighbour distance of every point (metres).
    pub mean_distances: Vec<f32>,
    /// The threshold `mean + std_mul * std` (metres).
    pub threshold: f64,
}

impl StatisticalOutlierRemoval {
    /// `mean_k >= 1` neighbours, a finite `std_mul` (negative values are allowed, as in PCL).
    pub fn new(mean_k: usize, std_mul: f64) -> Result<Self> {
        if mean_k == 0 {
            return Err(PointCloudError::InvalidParameter {
                name: "mean_k",
                reason: "must be at least 1".into(),
            });
        }
        if !std_mul.is_finite() {
            return Err(PointCloudError::InvalidParameter {
                name: "std_mul",
                reason: format!("must be finite, got {std_mul}"),
            });
        }
        Ok(Self { mean_k, std_mul })
    }

    /// Neighbours per point.
    pub fn mean_k(&self) -> usize {
        self.mean_k
    }

    /// Standard-deviation multiplier.
    pub fn std_mul(&self) -> f64 {
        self.std_mul
    }

    /// Classifies every point.
    ///
    /// # Errors
    /// An empty cloud gives an empty classification (threshold NaN). Otherwise
    /// [`PointCloudError::NotEnoughPoints`] when the cloud has `mean_k` points or fewer (PCL
    /// reads past its neighbour buffer there) and [`PointCloudError::NonFinitePoint`] for NaN or
    /// infinite coordinates.
    pub fn classify(&self, cloud: &PointCloud) -> Result<OutlierClassification> {
        let n = cloud.len();
        if n == 0 {
            return Ok(OutlierClassification {
                inliers: Vec::new(),
                outliers: Vec::new(),
                mean_distances: Vec::new(),
                threshold: f64::NAN,
            });
        }
        if n <= self.mean_k {
            return Err(PointCloudError::NotEnoughPoints {
                k: self.mean_k,
                len: n,
            });
        }
        let index = NeighborIndex::new(cloud)?;
        let k = self.mean_k;
        let mean_distances: Vec<f32> = cloud
            .points()
            .par_iter()
            .with_min_len(256)
            .map(|p| {
                // Nearest first; the first is the point itself (distance 0).
                let neighbours = index.nearest(p, k + 1);
                let sum: f64 = neighbours
                    .iter()
                    .skip(1)
                    .map(|&(d2, _)| f64::from(d2).sqrt())
                    .sum();
                (sum / k as f64) as f32
            })
            .collect();
        let mut sum = 0f64;
        let mut sq_sum = 0f64;
        for &d in &mean_distances {
            sum += f64::from(d);
            sq_sum += f64::from(d * d);
        }
        let count = n as f64;
        let mean = sum / count;
        let variance = (sq_sum - sum * sum / count) / (count - 1.0);
        let threshold = mean + self.std_mul * variance.sqrt();
        let (mut inliers, mut outliers) = (Vec::with_capacity(n), Vec::new());
        for (i, &d) in mean_distances.iter().enumerate() {
            if f64::from(d) > threshold {
                outliers.push(i);
            } else {
                inliers.push(i);
            }
        }
        Ok(OutlierClassification {
            inliers,
            outliers,
            mean_distances,
            threshold,
        })
    }

    /// Indices of the kept points, increasing.
    pub fn inlier_indices(&self, cloud: &PointCloud) -> Result<Vec<usize>> {
        Ok(self.classify(cloud)?.inliers)
    }

    /// The cloud of the kept points (colours kept).
    pub fn filter(&self, cloud: &PointCloud) -> Result<PointCloud> {
        cloud.select(&self.inlier_indices(cloud)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isolated_point_is_removed_and_statistics_follow_the_definition() {
        // A 5x5 grid with 0.1 m spacing plus one far point.
        let mut pts = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                pts.push([i as f32 * 0.1, j as f32 * 0.1, 0.0]);
            }
        }
        pts.push([5.0, 5.0, 5.0]);
        let cloud = PointCloud::from_points(pts.clone());
        let sor = StatisticalOutlierRemoval::new(4, 1.0).expect("valid");
        let c = sor.classify(&cloud).expect("enough points");
        assert_eq!(c.outliers, vec![25]);
        // Corner (0,0): neighbours at 0.1, 0.1, sqrt(0.02), 0.2 (or equal alternatives).
        let corner = (0.1 + 0.1 + 0.02f64.sqrt() + 0.2) / 4.0;
        assert!((f64::from(c.mean_distances[0]) - corner).abs() < 1e-6);
        // Brute-force check of every mean distance and of the threshold.
        let mut ds = Vec::new();
        for p in &pts {
            let mut d: Vec<f64> = pts
                .iter()
                .map(|q| {
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)) as f64
                })
                .map(f64::sqrt)
                .collect();
            d.sort_by(f64::total_cmp);
            ds.push(d[1..5].iter().sum::<f64>() / 4.0);
        }
        for (a, b) in ds.iter().zip(&c.mean_distances) {
            assert!((a - f64::from(*b)).abs() < 1e-6);
        }
        let mean = ds.iter().sum::<f64>() / ds.len() as f64;
        let std =
            (ds.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (ds.len() - 1) as f64).sqrt();
        assert!((c.threshold - (mean + std)).abs() < 1e-6);
    }

    #[test]
    fn bad_parameters() {
        assert!(StatisticalOutlierRemoval::new(0, 1.0).is_err());
        assert!(StatisticalOutlierRemoval::new(3, f64::NAN).is_err());
        let sor = StatisticalOutlierRemoval::new(3, 1.0).expect("valid");
        assert!(sor
            .filter(&PointCloud::new())
            .expect("empty is fine")
            .is_empty());
        let three = PointCloud::from_points(vec![[0.0; 3], [1.0; 3], [2.0; 3]]);
        assert!(matches!(
            sor.filter(&three),
            Err(PointCloudError::NotEnoughPoints { k: 3, len: 3 })
        ));
        let nan = PointCloud::from_points(vec![
            [0.0; 3],
            [1.0; 3],
            [2.0; 3],
            [f32::NAN, 0.0, 0.0],
            [3.0; 3],
        ]);
        assert!(matches!(
            sor.filter(&nan),
            Err(PointCloudError::NonFinitePoint { index: 3, .. })
        ));
    }
}
