//! F by RANSAC on 1000 pairs with 30% outliers: sg-geometry next to OpenCV's
//! `findFundamentalMat(FM_RANSAC)` on the same data, same threshold (1 px) and confidence (0.99).
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{criterion_group, criterion_main, Criterion};
use opencv::core::{Mat, Point2d, Vector};
use sg_geometry::synthetic::{TwoViewScene, TwoViewSceneSettings};
use sg_geometry::{estimate_fundamental_ransac, FundamentalRansac, PinholeCamera};

fn side_by_side(c: &mut Criterion) {
    // Single-threaded OpenCV so the comparison is one core against one core.
    opencv::core::set_num_threads(1).expect("set OpenCV threads");
    let camera = PinholeCamera::tum_freiburg3();
    let scene = TwoViewScene::generate(
        &camera,
        &TwoViewSceneSettings {
            num_points: 1000,
            outlier_ratio: 0.3,
            noise_px: 0.3,
            seed: 77,
            ..Default::default()
        },
    );
    let cur: Vector<Point2d> = scene
        .current
        .iter()
        .map(|p| Point2d::new(p.x, p.y))
        .collect();
    let prev: Vector<Point2d> = scene
        .previous
        .iter()
        .map(|p| Point2d::new(p.x, p.y))
        .collect();
    let settings = FundamentalRansac {
        threshold_px: 1.0,
        confidence: 0.99,
        seed: 3,
        ..Default::default()
    };
    let mut group = c.benchmark_group("fundamental_1000_pairs_30pct_outliers");
    group.bench_function("sg-geometry", |b| {
        b.iter(|| {
            estimate_fundamental_ransac(&scene.current, &scene.previous, &settings).expect("ours")
        })
    });
    group.bench_function("opencv-4.6", |b| {
        b.iter(|| {
            let mut mask = Mat::default();
            opencv::calib3d::find_fundamental_mat(
                &cur,
                &prev,
                opencv::calib3d::FM_RANSAC,
                1.0,
                0.99,
                1000,
                &mut mask,
            )
            .expect("OpenCV")
        })
    });
    group.finish();
}

criterion_group!(benches, side_by_side);
criterion_main!(benches);
