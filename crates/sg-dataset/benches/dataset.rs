//! Frame-pair load + decode on the real fr1_xyz sequence (640x480 JPEG + 16-bit PNG), and
//! trajectory evaluation (association, SE(3) Umeyama, APE, RPE) on the largest shared evo case
//! (fr3/walking_halfsphere: 3584 ground-truth poses, 1017 associated pairs).
//!
//! `cargo bench -p sg-dataset --bench dataset`. Peers on the same inputs (see the crate
//! README): OpenCV's `imread` for decoding, evo's Python API for evaluation.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use sg_dataset::{read_tum_trajectory, TumSequence};
use sg_geometry::trajectory::{associate, evaluate, EvaluationOptions};

fn frame_loading(c: &mut Criterion) {
    let sequence = TumSequence::open(sg_testdata::require("data/tum/fr1_xyz")).expect("fr1_xyz");
    let frames: Vec<usize> = (0..sequence.len()).step_by(sequence.len() / 40).collect();
    let mut group = c.benchmark_group("fr1_xyz");
    group.sample_size(20);
    group.throughput(Throughput::Elements(1));
    let mut next = 0;
    group.bench_function("load_frame_pair (rgb jpeg + depth png)", |b| {
        b.iter(|| {
            let index = frames[next % frames.len()];
            next += 1;
            black_box(sequence.load_frame(index).expect("frame"))
        })
    });
    let pairs = sequence.frame_pairs();
    let mut next = 0;
    group.bench_function("decode rgb jpeg only", |b| {
        b.iter(|| {
            let pair = &pairs[frames[next % frames.len()]];
            next += 1;
            black_box(sg_dataset::sequence::load_rgb(&pair.rgb).expect("rgb"))
        })
    });
    let mut next = 0;
    group.bench_function("decode depth png only", |b| {
        b.iter(|| {
            let pair = &pairs[frames[next % frames.len()]];
            next += 1;
            black_box(sg_dataset::sequence::load_depth(&pair.depth).expect("depth"))
        })
    });
    group.finish();
}

fn evaluation(c: &mut Criterion) {
    let root = sg_testdata::require("data/trajectories");
    let groundtruth_path = root.join("groundtruth/fr3_walking_halfsphere.txt");
    let estimate_path = root.join("estimates/fr3_walking_halfsphere-dynaslam.txt");
    let groundtruth = read_tum_trajectory(&groundtruth_path).expect("ground truth");
    let estimate = read_tum_trajectory(&estimate_path).expect("estimate");
    let options = EvaluationOptions::default();
    let mut group = c.benchmark_group("fr3_walking_halfsphere");
    group.sample_size(30);
    group.bench_function("evaluate (associate + se3 umeyama + ape + rpe)", |b| {
        b.iter(|| black_box(evaluate(&groundtruth, &estimate, &options).expect("evaluate")))
    });
    group.bench_function("associate only", |b| {
        b.iter(|| black_box(associate(&groundtruth, &estimate, 0.01)))
    });
    group.bench_function("read both TUM files + evaluate", |b| {
        b.iter(|| {
            let groundtruth = read_tum_trajectory(&groundtruth_path).expect("ground truth");
            let estimate = read_tum_trajectory(&estimate_path).expect("estimate");
            black_box(evaluate(&groundtruth, &estimate, &options).expect("evaluate"))
        })
    });
    group.finish();
}

criterion_group!(benches, frame_loading, evaluation);
criterion_main!(benches);
