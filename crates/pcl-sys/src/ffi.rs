//! Raw declarations of the C ABI in `cpp/sgpcl.cpp`.

use std::os::raw::{c_char, c_int, c_uint};

#[repr(C)]
pub struct SgpclCloud {
    _private: [u8; 0],
}

#[repr(C)]
pub struct SgpclIndices {
    _private: [u8; 0],
}

#[repr(C)]
pub struct SgpclClusters {
    _private: [u8; 0],
}

extern "C" {
    pub fn sgpcl_last_error() -> *const c_char;
    pub fn sgpcl_cloud_new(xyz: *const f32, rgb: *const u8, n: usize) -> *mut SgpclCloud;
    pub fn sgpcl_cloud_free(cloud: *mut SgpclCloud);
    pub fn sgpcl_cloud_size(cloud: *const SgpclCloud) -> usize;
    pub fn sgpcl_cloud_has_rgb(cloud: *const SgpclCloud) -> c_int;
    pub fn sgpcl_cloud_copy(cloud: *const SgpclCloud, xyz_out: *mut f32, rgb_out: *mut u8);
    pub fn sgpcl_voxel_grid(
        cloud: *const SgpclCloud,
        lx: f32,
        ly: f32,
        lz: f32,
        min_points_per_voxel: c_uint,
        out: *mut *mut SgpclCloud,
    ) -> c_int;
    pub fn sgpcl_statistical_outlier_removal(
        cloud: *const SgpclCloud,
        mean_k: c_int,
        std_mul: f64,
        out: *mut *mut SgpclIndices,
    ) -> c_int;
    pub fn sgpcl_euclidean_clusters(
        cloud: *const SgpclCloud,
        tolerance: f64,
        min_size: c_uint,
        max_size: c_uint,
        out: *mut *mut SgpclClusters,
    ) -> c_int;
    pub fn sgpcl_indices_size(indices: *const SgpclIndices) -> usize;
    pub fn sgpcl_indices_copy(indices: *const SgpclIndices, out: *mut i32);
    pub fn sgpcl_indices_free(indices: *mut SgpclIndices);
    pub fn sgpcl_clusters_count(clusters: *const SgpclClusters) -> usize;
    pub fn sgpcl_cluster_size(clusters: *const SgpclClusters, i: usize) -> usize;
    pub fn sgpcl_cluster_copy(clusters: *const SgpclClusters, i: usize, out: *mut i32);
    pub fn sgpcl_clusters_free(clusters: *mut SgpclClusters);
    pub fn sgpcl_load_pcd(path: *const c_char, out: *mut *mut SgpclCloud) -> c_int;
    pub fn sgpcl_save_pcd(path: *const c_char, cloud: *const SgpclCloud, mode: c_int) -> c_int;
}
