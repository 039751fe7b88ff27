//! RANSAC fundamental-matrix estimation and the SG-SLAM classifier over input sizes.
//! The side-by-side comparison with OpenCV is `benches/fundamental_vs_opencv.rs` in the root
//! package.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use sg_geometry::synthetic::{TwoViewScene, TwoViewSceneSettings};
use sg_geometry::{
    classify_dynamic_features, estimate_fundamental_ransac, BoundingBox, ClassifierSettings,
    FlowPair, FundamentalRansac, PinholeCamera, WeightedRegion,
};

fn ransac(c: &mut Criterion) {
    let camera = PinholeCamera::tum_freiburg3();
    let mut group = c.benchmark_group("fundamental_ransac_30pct_outliers");
    for n in [100usize, 300, 1000, 3000] {
        let scene = TwoViewScene::generate(
            &camera,
            &TwoViewSceneSettings {
                num_points: n,
                outlier_ratio: 0.3,
                noise_px: 0.3,
                seed: 5,
                ..Default::default()
            },
        );
        let settings = FundamentalRansac {
            threshold_px: 1.0,
            confidence: 0.99,
            seed: 1,
            ..Default::default()
        };
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &scene, |b, s| {
            b.iter(|| estimate_fundamental_ransac(&s.current, &s.previous, &settings))
        });
    }
    group.finish();
}

fn classifier(c: &mut Criterion) {
    let camera = PinholeCamera::tum_freiburg3();
    let scene = TwoViewScene::generate(
        &camera,
        &TwoViewSceneSettings {
            num_points: 1000,
            outlier_ratio: 0.2,
            noise_px: 0.1,
            seed: 9,
            ..Default::default()
        },
    );
    let pairs: Vec<FlowPair> = scene
        .current
        .iter()
        .zip(&scene.previous)
        .map(|(c, p)| FlowPair {
            current: *c,
            previous: *p,
            valid: true,
        })
        .collect();
    let person = WeightedRegion {
        bbox: BoundingBox::from_xywh(200.0, 80.0, 220.0, 380.0),
        weight: 5.0,
    };
    let settings = ClassifierSettings::default();
    c.bench_function("classify_1000_keypoints_fused", |b| {
        b.iter(|| classify_dynamic_features(&pairs, &[person], &[person.bbox], &settings))
    });
}

criterion_group!(benches, ransac, classifier);
criterion_main!(benches);
