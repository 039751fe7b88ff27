//! The rejection stage on consecutive fr1_xyz frames (1000 ORB keypoints of this crate's
//! extractor, depth, one synthetic "person" box in the image centre so the fused rule and the
//! depth segmentation run), next to OpenCV's `calcOpticalFlowPyrLK` alone with the same points
//! and parameters (21x21, `maxLevel` 2, 30 iterations, eps 0.01), and our LK
//! ([`sg_tracking::rejection::lk`], what the stage runs) alone on the same input, from the zero
//! flow and with the stage's sampled guess ([`sg_tracking::rejection::track_guided`]).
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use sg_detect::{BoundingBox, ClassTable, Detection};
use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_tracking::rejection::lk::{self, LkPyramid, LkSettings};
use sg_tracking::rejection::{track_guided, DynamicFeatureRejector, FlowGuess, RejectorSettings};
use sg_tracking::{DepthImage, FeatureExtractor, GrayImage, KeyPoint, OrbExtractor, OrbSettings};

/// An OpenCV view of a grey image (no copy).
fn grey_mat(image: &GrayImage) -> opencv::boxed_ref::BoxedRef<'_, Mat> {
    Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.data())
        .expect("mat")
}

struct Pair {
    previous: GrayImage,
    current: GrayImage,
    depth: DepthImage,
    keypoints: Vec<KeyPoint>,
    /// The keypoints as our LK takes them.
    points: Vec<[f32; 2]>,
}

fn grey(path: &std::path::Path) -> GrayImage {
    let rgb = image::open(path).expect("readable frame").to_rgb8();
    let (w, h) = rgb.dimensions();
    GrayImage::from_interleaved_rgb(w, h, rgb.as_raw(), true).expect("grey")
}

fn load_pairs(count: usize) -> Vec<Pair> {
    let seq = sg_testdata::require("data/tum/fr1_xyz");
    let sorted = |dir: &str| {
        let mut paths: Vec<_> = std::fs::read_dir(seq.join(dir))
            .expect("folder")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        paths.sort();
        paths
    };
    let rgb = sorted("rgb");
    let depth = sorted("depth");
    let mut extractor = OrbExtractor::new(OrbSettings::default()).expect("extractor");
    (0..count)
        .map(|i| {
            let k = 40 * i + 1;
            let current = grey(&rgb[k]);
            let d = image::open(&depth[k]).expect("depth").to_luma16();
            let (w, h) = d.dimensions();
            let keypoints = extractor.extract(&current).expect("extract").keypoints;
            Pair {
                previous: grey(&rgb[k - 1]),
                points: keypoints.iter().map(|k| [k.x as f32, k.y as f32]).collect(),
                keypoints,
                current,
                depth: DepthImage::new(w, h, d.into_raw()).expect("depth image"),
            }
        })
        .collect()
}

fn rejection(c: &mut Criterion) {
    let pairs = load_pairs(8);
    let camera = RgbdCameraSettings::tum_freiburg1();
    let classes = ClassTable::voc();
    let person = classes.id_of("person").expect("VOC has person");
    let detections = vec![Detection::new(
        person,
        "person",
        0.9,
        BoundingBox::new(220.0, 120.0, 200.0, 300.0),
    )];
    let mut group = c.benchmark_group("rejection_fr1_xyz");
    group.sample_size(30);
    let mut k = 0;
    for (name, mode) in [
        ("stage_sg_rgbd", RejectionMode::Fused),
        ("stage_g", RejectionMode::Geometric),
    ] {
        group.bench_function(name, |b| {
            b.iter_batched(
                || {
                    k = (k + 1) % pairs.len();
                    let mut settings = RejectorSettings::default();
                    settings.classifier.mode = mode;
                    let mut rejector =
                        DynamicFeatureRejector::new(settings, camera.camera).expect("rejector");
                    let p = &pairs[k];
                    // Prime with the previous image (no flow on a first frame).
                    rejector
                        .reject(&p.previous, &[], &detections, &classes)
                        .expect("prime");
                    (rejector, k)
                },
                |(mut rejector, k)| {
                    let p = &pairs[k];
                    rejector
                        .reject_rgbd(
                            &p.current,
                            &p.depth,
                            camera.depth_map_factor,
                            &p.keypoints,
                            &detections,
                            &classes,
                        )
                        .expect("reject")
                        .stats
                        .dynamic
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.bench_function("opencv_lk_alone", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            let p = &pairs[k];
            let current = grey_mat(&p.current);
            let previous = grey_mat(&p.previous);
            let points: Vector<Point2f> = p
                .keypoints
                .iter()
                .map(|k| Point2f::new(k.x as f32, k.y as f32))
                .collect();
            let mut tracked: Vector<Point2f> = Vector::new();
            let mut status: Vector<u8> = Vector::new();
            let mut errors: Vector<f32> = Vector::new();
            let criteria = TermCriteria::new(
                TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
                30,
                0.01,
            )
            .expect("criteria");
            opencv::video::calc_optical_flow_pyr_lk(
                &current,
                &previous,
                &points,
                &mut tracked,
                &mut status,
                &mut errors,
                Size::new(21, 21),
                2,
                criteria,
                0,
                1e-4,
            )
            .expect("lk");
            tracked.len()
        })
    });
    // Ours on the same points (both pyramids built in the call, as OpenCV's call above does).
    let lk_settings = LkSettings::default();
    group.bench_function("sg_lk_alone", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            let p = &pairs[k];
            let current = LkPyramid::build(&p.current, &lk_settings);
            let previous = LkPyramid::build(&p.previous, &lk_settings);
            lk::track(&lk_settings, &current, &previous, &p.points).len()
        })
    });
    // The depth segmentation of one person-sized box on real depth (support planes, layer,
    // region growing): what the fused mode adds per dynamic box.
    let segmentation = sg_tracking::rejection::SegmentationSettings::default();
    let person_box = sg_geometry::BoundingBox::new(220.0, 120.0, 420.0, 420.0);
    group.bench_function("segmentation_one_box", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            sg_tracking::rejection::segment::ForegroundModel::estimate(
                &person_box,
                &pairs[k].depth,
                camera.depth_map_factor,
                &segmentation,
            )
            .map_or(0, |m| m.planes.len())
        })
    });
    // The pyramid alone: ours rebuilt in place (what the stage does each frame), against
    // OpenCV's buildOpticalFlowPyramid with derivatives (the same window, levels and borders).
    let mut spare = LkPyramid::build(&pairs[0].current, &lk_settings);
    group.bench_function("sg_pyramid_rebuild", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            spare.rebuild(&pairs[k].current, &lk_settings);
            spare.levels()
        })
    });
    group.bench_function("opencv_build_optical_flow_pyramid", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            let p = &pairs[k];
            let current = grey_mat(&p.current);
            let mut pyramid: Vector<Mat> = Vector::new();
            opencv::video::build_optical_flow_pyramid(
                &current,
                &mut pyramid,
                Size::new(21, 21),
                2,
                true,
                opencv::core::BORDER_REFLECT_101,
                opencv::core::BORDER_CONSTANT,
                true,
            )
            .expect("pyramid")
        })
    });
    // The same with the stage's sampled guess and the coarse levels skipped (one thread).
    let sampled = RejectorSettings {
        lk_guess: FlowGuess::Sampled,
        lk_guess_max_level: 0,
        ..RejectorSettings::default()
    };
    group.bench_function("sg_lk_sampled_guess", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            let p = &pairs[k];
            let current = LkPyramid::build(&p.current, &lk_settings);
            let previous = LkPyramid::build(&p.previous, &lk_settings);
            track_guided(&sampled, &current, &previous, &p.points, None, 1)
                .tracks
                .len()
        })
    });
    group.finish();
}

criterion_group!(benches, rejection);
criterion_main!(benches);
