//! Safe owners of the shim's handles.

use std::ffi::{CStr, CString};
use std::path::Path;
use std::ptr;

use crate::ffi;
use crate::{PcdMode, PclError};

fn last_error() -> PclError {
    // SAFETY: the shim returns a pointer to a thread-local NUL-terminated string that stays
    // valid until the next failing call on this thread; we copy it at once.
    let message = unsafe { CStr::from_ptr(ffi::sgpcl_last_error()) };
    PclError::Failed(message.to_string_lossy().into_owned())
}

fn path_to_c(path: &Path) -> Result<CString, PclError> {
    CString::new(path.to_string_lossy().as_bytes())
        .map_err(|_| PclError::InvalidArgument(format!("path {} has a NUL byte", path.display())))
}

/// A `pcl::PointCloud<PointXYZ>` or, with colour, `pcl::PointCloud<PointXYZRGB>` owned by PCL.
/// The cloud is unorganised (`height = 1`); `is_dense` is false when any point is not finite.
pub struct Cloud {
    raw: ptr::NonNull<ffi::SgpclCloud>,
}

// SAFETY: the handle owns its PCL cloud exclusively; PCL clouds have no thread affinity and
// every method takes `&self` for read-only use or consumes nothing shared.
unsafe impl Send for Cloud {}
// SAFETY: all `&self` methods only read the cloud (PCL filters read their input).
unsafe impl Sync for Cloud {}

impl Drop for Cloud {
    fn drop(&mut self) {
        // SAFETY: `raw` came from the shim and is freed exactly once here.
        unsafe { ffi::sgpcl_cloud_free(self.raw.as_ptr()) }
    }
}

impl Cloud {
    fn from_raw(raw: *mut ffi::SgpclCloud) -> Result<Self, PclError> {
        ptr::NonNull::new(raw)
            .map(|raw| Self { raw })
            .ok_or_else(last_error)
    }

    /// Copies points (and colours, which give a `PointXYZRGB` cloud with alpha 255) into PCL.
    pub fn new(points: &[[f32; 3]], colors: Option<&[[u8; 3]]>) -> Result<Self, PclError> {
        if let Some(colors) = colors {
            if colors.len() != points.len() {
                return Err(PclError::InvalidArgument(format!(
                    "{} colours for {} points",
                    colors.len(),
                    points.len()
                )));
            }
        }
        let rgb = colors.map_or(ptr::null(), |c| c.as_ptr().cast::<u8>());
        // SAFETY: `points` holds 3 * len floats, `rgb` is null or 3 * len bytes.
        let raw = unsafe { ffi::sgpcl_cloud_new(points.as_ptr().cast::<f32>(), rgb, points.len()) };
        Self::from_raw(raw)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::sgpcl_cloud_size(self.raw.as_ptr()) }
    }

    /// True when the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True for a `PointXYZRGB` cloud.
    pub fn has_colors(&self) -> bool {
        // SAFETY: valid handle.
        unsafe { ffi::sgpcl_cloud_has_rgb(self.raw.as_ptr()) != 0 }
    }

    /// Copies the points (and colours, `None` for a `PointXYZ` cloud) out of PCL.
    pub fn to_vecs(&self) -> (Vec<[f32; 3]>, Option<Vec<[u8; 3]>>) {
        let n = self.len();
        let mut points = vec![[0f32; 3]; n];
        let mut colors = self.has_colors().then(|| vec![[0u8; 3]; n]);
        let rgb = colors
            .as_mut()
            .map_or(ptr::null_mut(), |c| c.as_mut_ptr().cast::<u8>());
        // SAFETY: both buffers have room for `n` points as the shim writes them.
        unsafe { ffi::sgpcl_cloud_copy(self.raw.as_ptr(), points.as_mut_ptr().cast::<f32>(), rgb) };
        (points, colors)
    }

    /// `pcl::VoxelGrid` with leaf sizes `leaf` and `setMinimumPointsNumberPerVoxel`.
    pub fn voxel_grid(&self, leaf: [f32; 3], min_points_per_voxel: u32) -> Result<Cloud, PclError> {
        let mut out = ptr::null_mut();
        // SAFETY: valid handle and out-pointer.
        let rc = unsafe {
            ffi::sgpcl_voxel_grid(
                self.raw.as_ptr(),
                leaf[0],
                leaf[1],
                leaf[2],
                min_points_per_voxel,
                &mut out,
            )
        };
        if rc != 0 {
            return Err(last_error());
        }
        Self::from_raw(out)
    }

    /// `pcl::StatisticalOutlierRemoval` (`setMeanK`, `setStddevMulThresh`): the kept indices.
    pub fn statistical_outlier_removal(
        &self,
        mean_k: i32,
        std_mul: f64,
    ) -> Result<Vec<i32>, PclError> {
        let mut out = ptr::null_mut();
        // SAFETY: valid handle and out-pointer.
        let rc = unsafe {
            ffi::sgpcl_statistical_outlier_removal(self.raw.as_ptr(), mean_k, std_mul, &mut out)
        };
        if rc != 0 || out.is_null() {
            return Err(last_error());
        }
        // SAFETY: `out` is a valid indices handle; it is freed once after copying.
        unsafe {
            let mut indices = vec![0i32; ffi::sgpcl_indices_size(out)];
            ffi::sgpcl_indices_copy(out, indices.as_mut_ptr());
            ffi::sgpcl_indices_free(out);
            Ok(indices)
        }
    }

    /// `pcl::EuclideanClusterExtraction` with a `pcl::search::KdTree`: the clusters in PCL's
    /// order (largest first), each with sorted indices.
    pub fn euclidean_clusters(
        &self,
        tolerance: f64,
        min_size: u32,
        max_size: u32,
    ) -> Result<Vec<Vec<i32>>, PclError> {
        let mut out = ptr::null_mut();
        // SAFETY: valid handle and out-pointer.
        let rc = unsafe {
            ffi::sgpcl_euclidean_clusters(
                self.raw.as_ptr(),
                tolerance,
                min_size,
                max_size,
                &mut out,
            )
        };
        if rc != 0 || out.is_null() {
            return Err(last_error());
        }
        // SAFETY: `out` is a valid clusters handle; it is freed once after copying.
        unsafe {
            let count = ffi::sgpcl_clusters_count(out);
            let mut clusters = Vec::with_capacity(count);
            for i in 0..count {
                let mut cluster = vec![0i32; ffi::sgpcl_cluster_size(out, i)];
                ffi::sgpcl_cluster_copy(out, i, cluster.as_mut_ptr());
                clusters.push(cluster);
            }
            ffi::sgpcl_clusters_free(out);
            Ok(clusters)
        }
    }

    /// `pcl::io::loadPCDFile`: a `PointXYZRGB` cloud when the file has an `rgb`/`rgba` field.
    pub fn load_pcd(path: &Path) -> Result<Cloud, PclError> {
        let c_path = path_to_c(path)?;
        let mut out = ptr::null_mut();
        // SAFETY: NUL-terminated path and valid out-pointer.
        let rc = unsafe { ffi::sgpcl_load_pcd(c_path.as_ptr(), &mut out) };
        if rc != 0 {
            return Err(last_error());
        }
        Self::from_raw(out)
    }

    /// `pcl::PCDWriter` in the given mode.
    pub fn save_pcd(&self, path: &Path, mode: PcdMode) -> Result<(), PclError> {
        let c_path = path_to_c(path)?;
        let mode = match mode {
            PcdMode::Ascii => 0,
            PcdMode::Binary => 1,
            PcdMode::BinaryCompressed => 2,
        };
        // SAFETY: valid handle and NUL-terminated path.
        let rc = unsafe { ffi::sgpcl_save_pcd(c_path.as_ptr(), self.raw.as_ptr(), mode) };
        if rc != 0 {
            return Err(last_error());
        }
        Ok(())
    }
}
