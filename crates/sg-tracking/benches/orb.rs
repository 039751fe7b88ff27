//! ORB extraction: this crate's ORB-SLAM2-style extractor next to OpenCV's own `cv::ORB`
//! (1000 features, 8 levels, scale 1.2, Harris score, FAST threshold 20, the settings of
//! `../shared/tools/anchor-opencv-frontend.py`) on the same 10 fr1_xyz frames (every 20th from
//! the first, grey by OpenCV's conversion), with OpenCV's thread pool (which both use: ours
//! runs its resizing, FAST and blurring through OpenCV) set to the same count for both, one
//! group per count: `orb_fr1_xyz_1_thread`, `orb_fr1_xyz_2_thread`.
//! Times are the process's CPU time (`common/cpu_time.rs`), all threads summed.
#![allow(missing_docs)] // criterion_group! generates undocumented items

#[path = "common/cpu_time.rs"]
mod cpu_time;

use criterion::{criterion_group, criterion_main, Criterion};
use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use sg_tracking::{FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

fn load_frames(count: usize) -> Vec<(Mat, GrayImage)> {
    let seq = sg_testdata::require("data/tum/fr1_xyz");
    let mut paths: Vec<_> = std::fs::read_dir(seq.join("rgb"))
        .expect("rgb folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    paths.sort();
    paths
        .iter()
        .step_by(20)
        .take(count)
        .map(|p| {
            let bgr =
                opencv::imgcodecs::imread(&p.to_string_lossy(), opencv::imgcodecs::IMREAD_COLOR)
                    .expect("readable frame");
            let mut grey = Mat::default();
            opencv::imgproc::cvt_color_def(&bgr, &mut grey, opencv::imgproc::COLOR_BGR2GRAY)
                .expect("grey");
            let data = grey.data_bytes().expect("continuous").to_vec();
            let image =
                GrayImage::new(grey.cols() as u32, grey.rows() as u32, data).expect("image");
            (grey, image)
        })
        .collect()
}

fn orb(c: &mut Criterion<cpu_time::ProcessCpuTime>) {
    let frames = load_frames(10);
    let mut ours = OrbExtractor::new(OrbSettings::default()).expect("extractor");
    let mut opencv_orb = opencv::features2d::ORB::create(
        1000,
        1.2,
        8,
        31,
        0,
        2,
        opencv::features2d::ORB_ScoreType::HARRIS_SCORE,
        31,
        20,
    )
    .expect("cv::ORB");
    let default_threads = opencv::core::get_num_threads().expect("threads");
    println!(
        "orb: same {} frames and settings for both (1000 features, 8 levels, 1.2, FAST 20), \
         OpenCV's pool at the group's thread count for both, process CPU time",
        frames.len()
    );
    for threads in [1, 2] {
        opencv::core::set_num_threads(threads).expect("setNumThreads");
        let mut group = c.benchmark_group(format!("orb_fr1_xyz_{threads}_thread"));
        group.sample_size(30);
        let mut k = 0;
        group.bench_function("sg_tracking_orb_slam2_style", |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                ours.extract(&frames[k].1).expect("extract").len()
            })
        });
        group.bench_function("opencv_orb", |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                let mut keypoints = Vector::new();
                let mut descriptors = Mat::default();
                opencv_orb
                    .detect_and_compute(
                        &frames[k].0,
                        &opencv::core::no_array(),
                        &mut keypoints,
                        &mut descriptors,
                        false,
                    )
                    .expect("detect");
                keypoints.len()
            })
        });
        group.finish();
    }
    opencv::core::set_num_threads(default_threads).expect("setNumThreads");
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(cpu_time::ProcessCpuTime);
    targets = orb
}
criterion_main!(benches);
