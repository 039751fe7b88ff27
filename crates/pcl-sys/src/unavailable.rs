//! The API without libpcl: every constructor fails with [`PclError::Unavailable`].

use std::convert::Infallible;
use std::path::Path;

use crate::{PcdMode, PclError};

/// Stand-in for the PCL cloud when the `pcl` feature is off: it cannot be constructed, every
/// constructor returns [`PclError::Unavailable`].
pub struct Cloud {
    never: Infallible,
}

impl Cloud {
    /// Always [`PclError::Unavailable`].
    pub fn new(_points: &[[f32; 3]], _colors: Option<&[[u8; 3]]>) -> Result<Self, PclError> {
        Err(PclError::Unavailable)
    }

    /// Always [`PclError::Unavailable`].
    pub fn load_pcd(_path: &Path) -> Result<Cloud, PclError> {
        Err(PclError::Unavailable)
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn len(&self) -> usize {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn is_empty(&self) -> bool {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn has_colors(&self) -> bool {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn to_vecs(&self) -> (Vec<[f32; 3]>, Option<Vec<[u8; 3]>>) {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn voxel_grid(
        &self,
        _leaf: [f32; 3],
        _min_points_per_voxel: u32,
    ) -> Result<Cloud, PclError> {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn statistical_outlier_removal(
        &self,
        _mean_k: i32,
        _std_mul: f64,
    ) -> Result<Vec<i32>, PclError> {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn euclidean_clusters(
        &self,
        _tolerance: f64,
        _min_size: u32,
        _max_size: u32,
    ) -> Result<Vec<Vec<i32>>, PclError> {
        match self.never {}
    }

    /// Unreachable: no `Cloud` exists without the feature.
    pub fn save_pcd(&self, _path: &Path, _mode: PcdMode) -> Result<(), PclError> {
        match self.never {}
    }
}
