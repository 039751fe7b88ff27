//! Cross-checks against PCL 1.13 itself (through `pcl-sys`) on identical inputs: a real TUM
//! fr1_xyz frame, a synthetic noisy cloud with outliers, an empty cloud.

use std::collections::BTreeSet;

use pcl_sys::{Cloud, PcdMode};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use sg_geometry::PinholeCamera;
use sg_pointcloud::{
    read_pcd, read_ply, write_pcd, write_ply, DepthImage, DepthProjector, EuclideanClustering,
    FrameOptions, PcdEncoding, PlyEncoding, PointCloud, RgbImage, StatisticalOutlierRemoval,
    VoxelGrid,
};

/// The first fr1_xyz depth frame (1305031102.160407) with the nearest colour frame
/// (1305031102.175304), back-projected with the fr1 intrinsics, depth factor 5000, default
/// range 0.5-5.0 m.
fn fr1_cloud() -> PointCloud {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let depth = image::open(dir.join("depth/1305031102.160407.png"))
        .expect("depth PNG decodes")
        .into_luma16();
    let rgb = image::open(dir.join("rgb/1305031102.175304.jpg"))
        .expect("colour JPEG decodes")
        .into_rgb8();
    let projector =
        DepthProjector::new(PinholeCamera::tum_freiburg1(), 5000.0).expect("valid camera");
    let cloud = projector
        .project(
            DepthImage {
                data: depth.as_raw(),
                width: depth.width(),
                height: depth.height(),
            },
            Some(RgbImage {
                data: rgb.as_raw(),
                width: rgb.width(),
                height: rgb.height(),
            }),
            &FrameOptions::new(),
        )
        .expect("sizes match");
    assert!(
        cloud.len() > 200_000,
        "a real frame has most pixels valid, got {}",
        cloud.len()
    );
    cloud
}

/// Three noisy planes and a noisy sphere (sigma 5 mm) plus 3% uniform outliers in a 4 m box,
/// coloured by surface, seeded.
fn synthetic_cloud(seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0f32, 0.005).expect("valid sigma");
    let mut cloud = PointCloud::new_colored();
    for _ in 0..12_000 {
        let (a, b): (f32, f32) = (rng.random(), rng.random());
        let n = noise.sample(&mut rng);
        cloud.push_colored([a * 2.0, b * 1.5, 2.0 + n], [200, 30, 30]); // wall
        let n = noise.sample(&mut rng);
        cloud.push_colored([a * 2.0, 1.5 + n, b * 2.0 + 0.5], [30, 200, 30]); // floor
    }
    for _ in 0..6_000 {
        let (a, b): (f32, f32) = (rng.random(), rng.random());
        let n = noise.sample(&mut rng);
        cloud.push_colored([-1.0 + n, a * 1.5, b * 2.0], [30, 30, 200]); // side wall
        let (theta, z): (f32, f32) = (
            rng.random::<f32>() * std::f32::consts::TAU,
            rng.random::<f32>() * 2.0 - 1.0,
        );
        let r = (1.0 - z * z).sqrt() * 0.3 + noise.sample(&mut rng);
        cloud.push_colored(
            [1.0 + r * theta.cos(), 0.8 + r * theta.sin(), 1.2 + z * 0.3],
            [rng.random(), rng.random(), 90],
        );
    }
    let outliers = cloud.len() * 3 / 100;
    for _ in 0..outliers {
        cloud.push_colored(
            [
                rng.random::<f32>() * 4.0 - 1.5,
                rng.random::<f32>() * 4.0 - 1.5,
                rng.random::<f32>() * 4.0,
            ],
            [255, 255, 0],
        );
    }
    cloud
}

fn to_pcl(cloud: &PointCloud) -> Cloud {
    Cloud::new(cloud.points(), cloud.colors()).expect("PCL cloud")
}

fn assert_voxel_grid_matches(cloud: &PointCloud, leaf: [f32; 3], what: &str) {
    let ours = VoxelGrid::with_leaf_sizes(leaf)
        .expect("valid leaf")
        .filter(cloud)
        .expect("no overflow");
    let pcl = to_pcl(cloud).voxel_grid(leaf, 0).expect("PCL voxel grid");
    let (pcl_points, pcl_colors) = pcl.to_vecs();
    assert_eq!(ours.len(), pcl_points.len(), "{what}: point count");
    let mut worst = 0f32;
    for (a, b) in ours.points().iter().zip(&pcl_points) {
        for k in 0..3 {
            worst = worst.max((a[k] - b[k]).abs());
        }
    }
    assert!(worst <= 1e-5, "{what}: centroids differ by up to {worst} m");
    assert_eq!(
        ours.colors().map(<[_]>::to_vec),
        pcl_colors,
        "{what}: averaged colours"
    );
}

#[test]
fn voxel_grid_matches_pcl() {
    let fr1 = fr1_cloud();
    for leaf in [[0.01; 3], [0.05; 3], [0.02, 0.013, 0.031]] {
        assert_voxel_grid_matches(&fr1, leaf, &format!("fr1 leaf {leaf:?}"));
    }
    let synthetic = synthetic_cloud(1);
    for leaf in [[0.01; 3], [0.1; 3]] {
        assert_voxel_grid_matches(&synthetic, leaf, &format!("synthetic leaf {leaf:?}"));
    }
    let mut plain = synthetic.clone();
    plain.strip_colors();
    assert_voxel_grid_matches(&plain, [0.03; 3], "synthetic without colour");
    assert_voxel_grid_matches(&PointCloud::new(), [0.01; 3], "empty");
    // NaN points are skipped by both.
    let mut with_nan = synthetic.clone();
    with_nan.push_colored([f32::NAN, 0.0, 1.0], [1, 2, 3]);
    with_nan.push_colored([0.0, f32::INFINITY, 1.0], [1, 2, 3]);
    assert_voxel_grid_matches(&with_nan, [0.02; 3], "synthetic with NaN points");
}

#[test]
fn voxel_grid_overflow_guard_matches_pcl() {
    // A 2 km span at 1 mm: PCL warns and returns the input unchanged; so do we.
    let mut cloud = synthetic_cloud(2);
    cloud.push_colored([2000.0, 2000.0, 2000.0], [0, 0, 0]);
    let ours = VoxelGrid::new(0.001)
        .expect("valid")
        .filter(&cloud)
        .expect("pass-through");
    let (pcl_points, _) = to_pcl(&cloud)
        .voxel_grid([0.001; 3], 0)
        .expect("PCL")
        .to_vecs();
    assert_eq!(ours.len(), cloud.len());
    assert_eq!(pcl_points.len(), cloud.len());
    assert_eq!(ours.points(), &pcl_points[..]);
}

fn assert_sor_matches(cloud: &PointCloud, k: usize, std_mul: f64, what: &str) {
    let ours = StatisticalOutlierRemoval::new(k, std_mul)
        .expect("valid")
        .inlier_indices(cloud)
        .expect("enough points");
    let pcl = to_pcl(cloud)
        .statistical_outlier_removal(k as i32, std_mul)
        .expect("PCL SOR");
    let pcl: Vec<usize> = pcl.into_iter().map(|i| i as usize).collect();
    assert!(
        ours.len() < cloud.len() || cloud.is_empty(),
        "{what}: something is removed"
    );
    assert_eq!(ours, pcl, "{what}: kept indices");
}

#[test]
fn statistical_outlier_removal_matches_pcl() {
    let fr1 = fr1_cloud();
    let fr1_voxel = VoxelGrid::new(0.01)
        .expect("valid")
        .filter(&fr1)
        .expect("ok");
    assert_sor_matches(
        &fr1_voxel,
        50,
        2.0,
        "fr1 voxelised 1 cm, k 50, 2.0 (SG-SLAM map)",
    );
    let strided = fr1
        .select(&(0..fr1.len()).step_by(3).collect::<Vec<_>>())
        .expect("in bounds");
    assert_sor_matches(
        &strided,
        50,
        1.0,
        "fr1 every 3rd point, k 50, 1.0 (SG-SLAM objects)",
    );
    let synthetic = synthetic_cloud(3);
    assert_sor_matches(&synthetic, 50, 1.0, "synthetic k 50, 1.0");
    assert_sor_matches(&synthetic, 8, 2.0, "synthetic k 8, 2.0");
    assert_eq!(
        StatisticalOutlierRemoval::new(50, 1.0)
            .expect("valid")
            .inlier_indices(&PointCloud::new())
            .expect("ok"),
        Vec::<usize>::new()
    );
    assert!(to_pcl(&PointCloud::new())
        .statistical_outlier_removal(50, 1.0)
        .expect("PCL")
        .is_empty());
}

fn partition(clusters: &[Vec<usize>]) -> BTreeSet<Vec<usize>> {
    clusters
        .iter()
        .map(|c| {
            let mut c = c.clone();
            c.sort_unstable();
            c
        })
        .collect()
}

fn assert_clusters_match(
    cloud: &PointCloud,
    tolerance: f32,
    min: usize,
    max: usize,
    what: &str,
) -> usize {
    let ours = EuclideanClustering::new(tolerance, min, max)
        .expect("valid")
        .extract(cloud)
        .expect("finite");
    let pcl = to_pcl(cloud)
        .euclidean_clusters(f64::from(tolerance), min as u32, max as u32)
        .expect("PCL clustering");
    let pcl: Vec<Vec<usize>> = pcl
        .into_iter()
        .map(|c| c.into_iter().map(|i| i as usize).collect())
        .collect();
    assert_eq!(ours.len(), pcl.len(), "{what}: cluster count");
    assert_eq!(partition(&ours), partition(&pcl), "{what}: partition");
    let sizes: Vec<usize> = ours.iter().map(Vec::len).collect();
    assert!(
        sizes.windows(2).all(|w| w[0] >= w[1]),
        "{what}: largest first"
    );
    ours.len()
}

#[test]
fn euclidean_clustering_matches_pcl() {
    let fr1 = fr1_cloud();
    let fr1_voxel = VoxelGrid::new(0.01)
        .expect("valid")
        .filter(&fr1)
        .expect("ok");
    let n = assert_clusters_match(
        &fr1_voxel,
        0.02,
        100,
        30_000,
        "fr1 voxelised, 2 cm, 100..30000",
    );
    assert!(n >= 2, "the desk scene has several objects, got {n}");
    // A max size below the largest component drops it whole, as PCL does.
    assert_clusters_match(&fr1_voxel, 0.02, 1, 2_000, "fr1 voxelised, max 2000");
    let strided = fr1
        .select(&(0..fr1.len()).step_by(4).collect::<Vec<_>>())
        .expect("in bounds");
    assert_clusters_match(&strided, 0.015, 50, 100_000, "fr1 every 4th point, 1.5 cm");
    let synthetic = synthetic_cloud(4);
    assert_clusters_match(
        &synthetic,
        0.03,
        1,
        usize::MAX >> 33,
        "synthetic 3 cm, all sizes",
    );
    assert_clusters_match(&synthetic, 0.05, 500, 20_000, "synthetic 5 cm, 500..20000");
    assert_eq!(
        assert_clusters_match(&PointCloud::new(), 0.02, 1, 100, "empty"),
        0
    );
}

fn assert_same_bits(
    a: &PointCloud,
    b_points: &[[f32; 3]],
    b_colors: Option<&[[u8; 3]]>,
    what: &str,
) {
    assert_eq!(a.len(), b_points.len(), "{what}: count");
    for (p, q) in a.points().iter().zip(b_points) {
        assert!(
            (0..3).all(|k| p[k].to_bits() == q[k].to_bits()),
            "{what}: {p:?} vs {q:?}"
        );
    }
    assert_eq!(
        a.has_colors(),
        b_colors.is_some(),
        "{what}: colour presence"
    );
    if let (Some(ac), Some(bc)) = (a.colors(), b_colors) {
        let bad = ac.iter().zip(bc).position(|(x, y)| x != y);
        assert!(
            bad.is_none(),
            "{what}: colour {bad:?} differs: {:?} vs {:?}",
            bad.map(|i| ac[i]),
            bad.map(|i| bc[i])
        );
    }
}

#[test]
fn pcd_interoperates_with_pcl() {
    let dir = sg_testdata::scratch_dir("sg-pointcloud-pcd");
    let fr1 = fr1_cloud();
    let mut plain = synthetic_cloud(5);
    plain.strip_colors();
    for (cloud, name) in [
        (&fr1, "fr1"),
        (&plain, "plain"),
        (&PointCloud::new_colored(), "empty"),
    ] {
        for (enc, tag) in [
            (PcdEncoding::Ascii, "ascii"),
            (PcdEncoding::Binary, "binary"),
        ] {
            // Ours -> PCL, exact.
            let path = dir.join(format!("ours-{name}-{tag}.pcd"));
            write_pcd(&path, cloud, enc).expect("written");
            let (points, colors) = Cloud::load_pcd(&path)
                .expect("PCL reads our file")
                .to_vecs();
            assert_same_bits(
                cloud,
                &points,
                colors.as_deref(),
                &format!("PCL reading our {name} {tag}"),
            );
        }
        let pcl = to_pcl(cloud);
        for (mode, tag) in [
            (PcdMode::Binary, "binary"),
            (PcdMode::BinaryCompressed, "compressed"),
            (PcdMode::Ascii, "ascii"),
        ] {
            // PCL -> ours: binary modes exact; PCL's ascii prints 8 significant digits.
            let path = dir.join(format!("pcl-{name}-{tag}.pcd"));
            pcl.save_pcd(&path, mode).expect("PCL writes");
            let back = read_pcd(&path).expect("we read PCL's file");
            if mode == PcdMode::Ascii {
                assert_eq!(back.len(), cloud.len());
                assert!(back.colors() == cloud.colors(), "{name} {tag}: colours");
                for (p, q) in back.points().iter().zip(cloud.points()) {
                    assert!(
                        (0..3).all(|k| (p[k] - q[k]).abs() <= 1e-7 * q[k].abs().max(1.0)),
                        "{p:?} vs {q:?}"
                    );
                }
            } else {
                assert_same_bits(
                    &back,
                    cloud.points(),
                    cloud.colors(),
                    &format!("our reading of PCL's {name} {tag}"),
                );
            }
            // Truncated copies of PCL's file are errors, never panics.
            if !cloud.is_empty() {
                let bytes = std::fs::read(&path).expect("readable");
                for cut in [bytes.len() / 3, bytes.len() - 5] {
                    let err = sg_pointcloud::io::read_pcd_bytes(&bytes[..cut], "cut.pcd");
                    assert!(err.is_err(), "{name} {tag} cut at {cut} must fail");
                }
            }
        }
    }
}

#[test]
fn ply_round_trip_is_exact() {
    let dir = sg_testdata::scratch_dir("sg-pointcloud-ply");
    let fr1 = fr1_cloud();
    let mut special = synthetic_cloud(6);
    special.push_colored([f32::NAN, f32::MIN_POSITIVE, -0.0], [0, 0, 0]);
    special.push_colored([f32::MAX, 1e-45, -1e30], [255, 255, 255]);
    let mut plain = special.clone();
    plain.strip_colors();
    for (cloud, name) in [
        (&fr1, "fr1"),
        (&special, "special"),
        (&plain, "plain"),
        (&PointCloud::new(), "empty"),
    ] {
        for (enc, tag) in [
            (PlyEncoding::Ascii, "ascii"),
            (PlyEncoding::BinaryLittleEndian, "binary"),
        ] {
            let path = dir.join(format!("{name}-{tag}.ply"));
            write_ply(&path, cloud, enc).expect("written");
            let back = read_ply(&path).expect("read back");
            assert_same_bits(
                &back,
                cloud.points(),
                cloud.colors(),
                &format!("{name} {tag}"),
            );
            if !cloud.is_empty() {
                let bytes = std::fs::read(&path).expect("readable");
                assert!(
                    sg_pointcloud::io::read_ply_bytes(&bytes[..bytes.len() - 4], "cut.ply")
                        .is_err(),
                    "{name} {tag} truncated"
                );
            }
        }
    }
}
