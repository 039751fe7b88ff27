//! Voxel-grid downsampling with the semantics of `pcl::VoxelGrid`.

use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{PointCloudError, Result};

/// What [`VoxelGrid::filter`] does when the grid over the cloud's bounds would have more than
/// `i32::MAX` voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OverflowPolicy {
    /// PCL's behaviour: warn (through `tracing`) and return the input cloud unchanged.
    #[default]
    PassThrough,
    /// Return [`PointCloudError::VoxelIndexOverflow`].
    Error,
}

/// Voxel-grid filter: every occupied voxel is replaced by the centroid of its points, colours
/// averaged per channel (truncated to an integer, as PCL does).
///
/// This reproduces `pcl::VoxelGrid<PointT>::applyFilter` (PCL 1.13, `downsample_all_data`):
///
/// - non-finite points are skipped;
/// - with `inv = 1 / leaf` (in `f32`) and `min`, `max` the bounds of the finite points, the
///   overflow guard computes `d_k = trunc((max_k - min_k) * inv_k) + 1` and refuses grids with
///   `dx * dy * dz > i32::MAX` ([`OverflowPolicy`]);
/// - voxel coordinates are `floor(p_k * inv_k) - floor(min_k * inv_k)` (all in `f32`), the
///   linear index `i + j * div_x + k * div_x * div_y` with PCL's `i32`/`u32` wrapping arithmetic;
/// - voxels with fewer than `min_points_per_voxel` points are dropped;
/// - the output is ordered by increasing linear voxel index, as PCL's is.
///
/// Centroids are accumulated in `f64` (PCL sums in `f32`), so they agree with PCL's to `f32`
/// rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelGrid {
    leaf: [f32; 3],
    min_points_per_voxel: u32,
    overflow: OverflowPolicy,
}

impl VoxelGrid {
    /// A cubic grid with edge `leaf` metres (finite and positive).
    pub fn new(leaf: f32) -> Result<Self> {
        Self::with_leaf_sizes([leaf; 3])
    }

    /// A grid with per-axis leaf sizes (each finite and positive).
    pub fn with_leaf_sizes(leaf: [f32; 3]) -> Result<Self> {
        if let Some(bad) = leaf.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(PointCloudError::InvalidParameter {
                name: "leaf",
                reason: format!("leaf sizes must be finite and positive, got {bad}"),
            });
        }
        let inv = leaf.map(|l| 1.0 / l);
        if inv.iter().any(|i| !i.is_finite()) {
            return Err(PointCloudError::InvalidParameter {
                name: "leaf",
                reason: format!("leaf sizes {leaf:?} are too small: 1/leaf overflows f32"),
            });
        }
        Ok(Self {
            leaf,
            min_points_per_voxel: 0,
            overflow: OverflowPolicy::PassThrough,
        })
    }

    /// Keeps only voxels with at least `n` points (PCL's `setMinimumPointsNumberPerVoxel`;
    /// 0 and 1 both keep every occupied voxel).
    pub fn min_points_per_voxel(mut self, n: u32) -> Self {
        self.min_points_per_voxel = n;
        self
    }

    /// Chooses what happens when the grid would overflow `i32` indices.
    pub fn on_overflow(mut self, policy: OverflowPolicy) -> Self {
        self.overflow = policy;
        self
    }

    /// The leaf sizes.
    pub fn leaf(&self) -> [f32; 3] {
        self.leaf
    }

    /// Downsamples `cloud`. An empty cloud, or one without finite points, gives an empty cloud.
    pub fn filter(&self, cloud: &PointCloud) -> Result<PointCloud> {
        let points = cloud.points();
        let inv = self.leaf.map(|l| 1.0f32 / l);
        let Some(bounds) = cloud.bounds() else {
            return Ok(PointCloud::with_capacity(0, cloud.has_colors()));
        };
        let (min_p, max_p) = (bounds.min, bounds.max);
        // PCL's guard, in f32 then truncated to i64 (saturating here instead of UB).
        let d = [0, 1, 2].map(|k| (((max_p[k] - min_p[k]) * inv[k]) as i64).saturating_add(1));
        let voxels = d[0].saturating_mul(d[1]).saturating_mul(d[2]);
        if voxels > i64::from(i32::MAX) {
            return match self.overflow {
                OverflowPolicy::PassThrough => {
                    tracing::warn!(voxels, "voxel grid: leaf too small for the cloud, integer indices would overflow; returning the input unchanged (PCL behaviour)");
                    Ok(cloud.clone())
                }
                OverflowPolicy::Error => Err(PointCloudError::VoxelIndexOverflow { voxels }),
            };
        }
        let min_b = [0, 1, 2].map(|k| (min_p[k] * inv[k]).floor() as i32);
        let max_b = [0, 1, 2].map(|k| (max_p[k] * inv[k]).floor() as i32);
        let div = [0, 1, 2].map(|k| max_b[k].wrapping_sub(min_b[k]).wrapping_add(1));
        let mul = [1i32, div[0], div[0].wrapping_mul(div[1])];
        let min_bf = min_b.map(|m| m as f32);

        let key_of = |p: &[f32; 3]| -> u32 {
            let ijk = [0, 1, 2].map(|k| ((p[k] * inv[k]).floor() - min_bf[k]) as i32);
            ijk[0]
                .wrapping_mul(mul[0])
                .wrapping_add(ijk[1].wrapping_mul(mul[1]))
                .wrapping_add(ijk[2].wrapping_mul(mul[2])) as u32
        };
        let finite = |p: &[f32; 3]| p[0].is_finite() && p[1].is_finite() && p[2].is_finite();
        let (mut keys, mut ids): (Vec<u32>, Vec<u32>) = if cloud.first_non_finite().is_none() {
            (
                points.par_iter().with_min_len(4096).map(key_of).collect(),
                (0..points.len() as u32).collect(),
            )
        } else {
            points
                .iter()
                .enumerate()
                .filter(|(_, p)| finite(p))
                .map(|(i, p)| (key_of(p), i as u32))
                .unzip()
        };
        radix_sort_pairs(&mut keys, &mut ids);

        let colors = cloud.colors();
        let min_count = self.min_points_per_voxel.max(1) as usize;
        let mut out = PointCloud::with_capacity(keys.len() / 2, colors.is_some());
        let mut start = 0;
        while start < keys.len() {
            let key = keys[start];
            let mut end = start + 1;
            while end < keys.len() && keys[end] == key {
                end += 1;
            }
            let n = end - start;
            if n >= min_count {
                let mut sum = [0f64; 3];
                let mut csum = [0u32; 3];
                for &id in &ids[start..end] {
                    let p = points[id as usize];
                    sum[0] += f64::from(p[0]);
                    sum[1] += f64::from(p[1]);
                    sum[2] += f64::from(p[2]);
                    if let Some(c) = colors {
                        let c = c[id as usize];
                        csum[0] += u32::from(c[0]);
                        csum[1] += u32::from(c[1]);
                        csum[2] += u32::from(c[2]);
                    }
                }
                let nf = n as f64;
                let centroid = [
                    (sum[0] / nf) as f32,
                    (sum[1] / nf) as f32,
                    (sum[2] / nf) as f32,
                ];
                // PCL: float sums divided by the count, truncated (exact for < 2^24 / 255 points).
                let color = csum.map(|s| (s as f32 / n as f32) as u8);
                out.push_colored(centroid, color);
            }
            start = end;
        }
        Ok(out)
    }
}

/// Stable LSD radix sort of `(key, value)` pairs by key: at most two passes of up to 16-bit
/// digits sized to the largest key, both histograms counted in one sweep.
fn radix_sort_pairs(keys: &mut Vec<u32>, values: &mut Vec<u32>) {
    let n = keys.len();
    if n < 256 {
        let mut pairs: Vec<(u32, u32)> = keys.iter().copied().zip(values.iter().copied()).collect();
        pairs.sort_by_key(|p| p.0);
        for (i, (k, v)) in pairs.into_iter().enumerate() {
            keys[i] = k;
            values[i] = v;
        }
        return;
    }
    let max_key = keys.iter().copied().max().unwrap_or(0);
    let bits = 32 - max_key.leading_zeros();
    if bits == 0 {
        return;
    }
    let digit = bits.div_ceil(2).max(1);
    let passes = if bits <= 16 { 1 } else { 2 };
    let digit = if passes == 1 { bits } else { digit };
    let buckets = 1usize << digit;
    let mask = (buckets - 1) as u32;
    let mut counts = vec![0u32; buckets * passes];
    for &k in keys.iter() {
        counts[(k & mask) as usize] += 1;
        if passes == 2 {
            counts[buckets + ((k >> digit) & mask) as usize] += 1;
        }
    }
    let mut keys_tmp = vec![0u32; n];
    let mut values_tmp = vec![0u32; n];
    for pass in 0..passes {
        let shift = digit * pass as u32;
        let hist = &mut counts[pass * buckets..(pass + 1) * buckets];
        if hist.contains(&(n as u32)) {
            continue;
        }
        let mut offset = 0u32;
        for c in hist.iter_mut() {
            let count = *c;
            *c = offset;
            offset += count;
        }
        for i in 0..n {
            let b = ((keys[i] >> shift) & mask) as usize;
            let dst = hist[b] as usize;
            hist[b] += 1;
            keys_tmp[dst] = keys[i];
            values_tmp[dst] = values[i];
        }
        std::mem::swap(keys, &mut keys_tmp);
        std::mem::swap(values, &mut values_tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_and_colours_per_voxel() {
        let cloud = PointCloud::from_points_and_colors(
            vec![
                [0.01, 0.01, 0.01],
                [0.03, 0.05, 0.07],
                [0.15, 0.0, 0.0],
                [f32::NAN, 0.0, 0.0],
                [0.19, 0.09, 0.0],
            ],
            vec![
                [10, 20, 30],
                [11, 21, 31],
                [0, 0, 0],
                [255, 255, 255],
                [255, 255, 255],
            ],
        )
        .expect("same lengths");
        let out = VoxelGrid::new(0.1)
            .expect("valid")
            .filter(&cloud)
            .expect("ok");
        assert_eq!(out.len(), 2);
        let p = out.point(0);
        assert!(
            (p[0] - 0.02).abs() < 1e-7 && (p[1] - 0.03).abs() < 1e-7 && (p[2] - 0.04).abs() < 1e-7
        );
        assert_eq!(out.color(0), Some([10, 20, 30]));
        assert_eq!(out.color(1), Some([127, 127, 127]));
        let q = out.point(1);
        assert!((q[0] - 0.17).abs() < 1e-7 && (q[1] - 0.045).abs() < 1e-7);
        let strict = VoxelGrid::new(0.1)
            .expect("valid")
            .min_points_per_voxel(3)
            .filter(&cloud)
            .expect("ok");
        assert!(strict.is_empty());
    }

    #[test]
    fn bad_leaf_overflow_and_empty() {
        assert!(VoxelGrid::new(0.0).is_err());
        assert!(VoxelGrid::new(-0.1).is_err());
        assert!(VoxelGrid::new(f32::NAN).is_err());
        assert!(VoxelGrid::new(1e-40).is_err());
        let grid = VoxelGrid::new(0.01).expect("valid");
        assert!(grid.filter(&PointCloud::new()).expect("ok").is_empty());
        assert!(grid
            .filter(&PointCloud::from_points(vec![[f32::NAN; 3]]))
            .expect("ok")
            .is_empty());
        // 2000 m cube at 1 cm: 2e5^3 voxels, far beyond i32.
        let big =
            PointCloud::from_points(vec![[0.0; 3], [1000.0, 1000.0, 1000.0], [0.001, 0.0, 0.0]]);
        assert_eq!(grid.filter(&big).expect("pass-through"), big);
        assert!(matches!(
            grid.on_overflow(OverflowPolicy::Error).filter(&big),
            Err(PointCloudError::VoxelIndexOverflow { .. })
        ));
    }

    #[test]
    fn radix_sort_matches_std_sort() {
        let mut state = 12345u64;
        let mut keys = Vec::new();
        for _ in 0..5000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            keys.push(if keys.len() % 2 == 0 {
                (state >> 40) as u32 % 700
            } else {
                (state >> 32) as u32
            });
        }
        let mut values: Vec<u32> = (0..keys.len() as u32).collect();
        let mut expected: Vec<(u32, u32)> =
            keys.iter().copied().zip(values.iter().copied()).collect();
        expected.sort_by_key(|p| p.0); // stable
        radix_sort_pairs(&mut keys, &mut values);
        let got: Vec<(u32, u32)> = keys.into_iter().zip(values).collect();
        assert_eq!(got, expected);
    }
}
