//! sg-pointcloud side by side with PCL 1.13 (through pcl-sys) on identical inputs.
//!
//! Input: 300,000 points uniform in a 2 m cube (seed 42); the voxel grid runs on it, SOR
//! (k = 50, 2.0) and clustering (0.02 m, sizes 1..300000) on the voxel grid's 1 cm result.
//! Plus depth-to-cloud for one 640x480 TUM fr1_xyz frame.
//!
//! `cargo bench -p sg-pointcloud --bench vs_pcl`
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use pcl_sys::Cloud;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::PinholeCamera;
use sg_pointcloud::{
    DepthImage, DepthProjector, EuclideanClustering, FrameOptions, PointCloud, RgbImage,
    StatisticalOutlierRemoval, VoxelGrid,
};

fn uniform_cloud(n: usize, side: f32, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    PointCloud::from_points(
        (0..n)
            .map(|_| {
                [
                    rng.random::<f32>() * side,
                    rng.random::<f32>() * side,
                    rng.random::<f32>() * side,
                ]
            })
            .collect(),
    )
}

fn bench_filters(c: &mut Criterion) {
    let cloud = uniform_cloud(300_000, 2.0, 42);
    let pcl_cloud = Cloud::new(cloud.points(), None).expect("PCL cloud");
    let grid = VoxelGrid::new(0.01).expect("valid leaf");
    let voxelised = grid.filter(&cloud).expect("ok");
    println!(
        "voxel grid 0.01 m: {} -> {} points",
        cloud.len(),
        voxelised.len()
    );

    let mut group = c.benchmark_group("voxel_grid_0.01");
    group.throughput(Throughput::Elements(cloud.len() as u64));
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4));
    group.bench_function(BenchmarkId::new("sg-pointcloud", cloud.len()), |b| {
        b.iter(|| grid.filter(&cloud).expect("ok"))
    });
    group.bench_function(BenchmarkId::new("pcl", cloud.len()), |b| {
        b.iter(|| pcl_cloud.voxel_grid([0.01; 3], 0).expect("ok"))
    });
    group.finish();

    let pcl_voxelised = Cloud::new(voxelised.points(), None).expect("PCL cloud");
    let sor = StatisticalOutlierRemoval::new(50, 2.0).expect("valid");
    let mut group = c.benchmark_group("sor_k50");
    group.throughput(Throughput::Elements(voxelised.len() as u64));
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(15));
    group.bench_function(BenchmarkId::new("sg-pointcloud", voxelised.len()), |b| {
        b.iter(|| sor.inlier_indices(&voxelised).expect("ok"))
    });
    group.bench_function(BenchmarkId::new("pcl", voxelised.len()), |b| {
        b.iter(|| {
            pcl_voxelised
                .statistical_outlier_removal(50, 2.0)
                .expect("ok")
        })
    });
    group.finish();

    let clustering = EuclideanClustering::new(0.02, 1, 300_000).expect("valid");
    let mut group = c.benchmark_group("euclidean_clusters_0.02");
    group.throughput(Throughput::Elements(voxelised.len() as u64));
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    group.bench_function(BenchmarkId::new("sg-pointcloud", voxelised.len()), |b| {
        b.iter(|| clustering.extract(&voxelised).expect("ok"))
    });
    group.bench_function(BenchmarkId::new("pcl", voxelised.len()), |b| {
        b.iter(|| {
            pcl_voxelised
                .euclidean_clusters(0.02, 1, 300_000)
                .expect("ok")
        })
    });
    group.finish();
}

fn bench_depth(c: &mut Criterion) {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let depth = image::open(dir.join("depth/1305031102.160407.png"))
        .expect("depth PNG")
        .into_luma16();
    let rgb = image::open(dir.join("rgb/1305031102.175304.jpg"))
        .expect("colour JPEG")
        .into_rgb8();
    let projector = DepthProjector::new(PinholeCamera::tum_freiburg1(), 5000.0).expect("valid");
    let depth_view = DepthImage {
        data: depth.as_raw(),
        width: depth.width(),
        height: depth.height(),
    };
    let rgb_view = RgbImage {
        data: rgb.as_raw(),
        width: rgb.width(),
        height: rgb.height(),
    };
    let options = FrameOptions::new();
    let mut group = c.benchmark_group("depth_to_cloud_640x480");
    group.throughput(Throughput::Elements(640 * 480));
    group.bench_function("coloured", |b| {
        b.iter(|| {
            projector
                .project(depth_view, Some(rgb_view), &options)
                .expect("ok")
        })
    });
    group.bench_function("xyz", |b| {
        b.iter(|| projector.project(depth_view, None, &options).expect("ok"))
    });
    group.finish();
}

criterion_group!(benches, bench_filters, bench_depth);
criterion_main!(benches);
