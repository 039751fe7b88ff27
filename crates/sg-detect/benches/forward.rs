#![allow(missing_docs)] // criterion_group! generates an undocumented public function.
//! Forward pass + decode (+ NMS) per 640x480 frame for both shared models, at 1 and 2 OpenCV
//! threads. Input: the first RGB frame of the real TUM fr1/xyz sequence (640x480), so the
//! pre-processing (resize / letterbox, blob) is timed too.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p sg-detect --features opencv --bench forward`.
//! Criterion reports the median in the `time: [low median high]` line.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
use sg_detect::{load_rgb_image, DetectionInput, Detector};

fn first_tum_frame() -> sg_detect::RgbImage {
    let seq = sg_testdata::require("data/tum/fr1_xyz");
    let list = std::fs::read_to_string(seq.join("rgb.txt")).expect("rgb.txt");
    let first = list
        .lines()
        .find(|l| !l.starts_with('#') && !l.trim().is_empty())
        .and_then(|l| l.split_whitespace().nth(1))
        .expect("an rgb.txt entry");
    let image = load_rgb_image(&seq.join(first)).expect("the first TUM frame");
    assert_eq!(image.dimensions(), (640, 480));
    image
}

fn bench_forward(c: &mut Criterion) {
    let frame = first_tum_frame();
    let mut group = c.benchmark_group("detect_640x480");
    group.sample_size(30);
    group.warm_up_time(Duration::from_secs(2));
    group.measurement_time(Duration::from_secs(8));
    group.throughput(Throughput::Elements(1));
    for model in ["mobilenetv2-yolov3-nano-voc", "yolox-nano-coco"] {
        let dir = sg_testdata::require(format!("models/{model}"));
        for threads in [1, 2] {
            let config = DnnConfig {
                threads,
                ..DnnConfig::default()
            };
            let mut detector = OpenCvDetector::load(&dir, &config).expect("model loads");
            let id = BenchmarkId::new(model, format!("threads={threads}"));
            group.bench_function(id, |b| {
                b.iter(|| {
                    let found = detector
                        .detect(&DetectionInput::new(0, 0.0, &frame))
                        .expect("detection runs");
                    criterion::black_box(found)
                })
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default();
    targets = bench_forward
}
criterion_main!(benches);
