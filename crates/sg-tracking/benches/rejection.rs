//! The rejection stage on consecutive fr1_xyz frames (1000 ORB keypoints of this crate's
//! extractor, depth, one synthetic "person" box in the image centre so the fused rule and the
//! depth segmentation run); then `lk_alone_1_thread` and `lk_alone_2_thread`: our LK
//! ([`sg_tracking::rejection::lk`], what the stage runs) and OpenCV's `calcOpticalFlowPyrLK` on
//! the same input, the same work and the same thread count (`common/lk_peer.rs`, shared with
//! `examples/lk_versus_opencv.rs`), and ours with the stage's sampled guess
//! ([`sg_tracking::rejection::track_guided`]). Times are the process's CPU time
//! (`common/cpu_time.rs`), all threads summed.
#![allow(missing_docs)] // criterion_group! generates undocumented items

#[path = "common/cpu_time.rs"]
mod cpu_time;
#[path = "common/lk_peer.rs"]
mod lk_peer;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use opencv::core::{Mat, Size, Vector};
use sg_detect::{BoundingBox, ClassTable, Detection};
use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_tracking::rejection::lk::{LkPyramid, LkSettings};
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
                keypoints,
                current,
                depth: DepthImage::new(w, h, d.into_raw()).expect("depth image"),
            }
        })
        .collect()
}

fn rejection(c: &mut Criterion<cpu_time::ProcessCpuTime>) {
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
    group.finish();
    lk_alone(c);
    let mut group = c.benchmark_group("rejection_fr1_xyz");
    group.sample_size(30);
    let lk_settings = LkSettings::default();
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
    // Ours with the stage's sampled guess and the coarse levels skipped (one thread), on the
    // input and work of `lk_alone` (the current frame's pyramid rebuilt, the previous one kept).
    let sampled = RejectorSettings {
        lk_guess: FlowGuess::Sampled,
        lk_guess_max_level: 0,
        ..RejectorSettings::default()
    };
    let lk_pairs = lk_peer::load_pairs();
    group.bench_function("sg_lk_sampled_guess", |b| {
        b.iter(|| {
            k = (k + 1) % lk_pairs.len();
            let p = &lk_pairs[k];
            spare.rebuild(&p.current, &lk_settings);
            track_guided(&sampled, &spare, &p.sg_previous, &p.points, None, 1)
                .tracks
                .len()
        })
    });
    group.finish();
}

/// Our LK against OpenCV's on the same input, work and thread count ([`lk_peer`]): one group
/// per thread count, so a filter on `lk_alone` runs them all.
fn lk_alone(c: &mut Criterion<cpu_time::ProcessCpuTime>) {
    let pairs = lk_peer::load_pairs();
    let mut scratch = lk_peer::Scratch::new(&pairs);
    println!("lk_alone: {}; process CPU time", lk_peer::describe());
    let default_threads = opencv::core::get_num_threads().expect("threads").max(1) as usize;
    for threads in [1usize, 2] {
        let mut group = c.benchmark_group(format!("lk_alone_{threads}_thread"));
        group.sample_size(30);
        let mut k = 0;
        lk_peer::set_opencv_threads(threads);
        group.bench_function("opencv", |b| {
            b.iter(|| {
                k = (k + 1) % pairs.len();
                lk_peer::opencv_step(&pairs[k], &mut scratch)
            })
        });
        group.bench_function("sg", |b| {
            b.iter(|| {
                k = (k + 1) % pairs.len();
                lk_peer::sg_step(&pairs[k], &mut scratch, threads).len()
            })
        });
        group.finish();
    }
    lk_peer::set_opencv_threads(default_threads);
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(cpu_time::ProcessCpuTime);
    targets = rejection
}
criterion_main!(benches);
