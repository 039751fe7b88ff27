//! The OpenCV DNN backend against OpenCV 4.6's own output for the default model
//! (`../shared/data/images/reference_detections.json`), the YOLOX model against it, and bad
//! inputs.
#![cfg(feature = "opencv")]
#![allow(clippy::unwrap_used)] // test helpers, like the tests, may unwrap

use std::path::{Path, PathBuf};

use sg_detect::opencv_dnn::{DnnConfig, ModelKind, OpenCvDetector};
use sg_detect::{load_rgb_image, DetectError, Detection, DetectionInput, Detector, ErrorKind};

fn default_model() -> PathBuf {
    sg_testdata::require("models/mobilenetv2-yolov3-nano-voc")
}

fn yolox_model() -> PathBuf {
    sg_testdata::require("models/yolox-nano-coco")
}

fn images_dir() -> PathBuf {
    sg_testdata::require("data/images")
}

fn detect_file(detector: &mut OpenCvDetector, path: &Path) -> Vec<Detection> {
    let image = load_rgb_image(path).unwrap();
    detector
        .detect(&DetectionInput::new(0, 0.0, &image))
        .unwrap()
}

struct Reference {
    class: String,
    score: f64,
    corners: [f64; 4],
}

fn corners(x: f64, y: f64, w: f64, h: f64) -> [f64; 4] {
    [x, y, x + w, y + h]
}

fn max_corner_distance(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

#[test]
fn default_model_reproduces_opencv_reference_detections() {
    let text = std::fs::read_to_string(images_dir().join("reference_detections.json")).unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    // The reference's own processing must be the one the default configuration applies.
    let meta = &reference["meta"];
    assert_eq!(meta["score_threshold"].as_f64(), Some(0.25));
    assert_eq!(meta["nms_iou"].as_f64(), Some(0.45));
    assert_eq!(meta["nms"].as_str(), Some("per class"));

    let mut detector = OpenCvDetector::load(&default_model(), &DnnConfig::default()).unwrap();
    assert_eq!(detector.kind(), ModelKind::YoloV3Darknet);
    assert_eq!(detector.input_size(), (320, 320));
    assert!((detector.score_threshold() - 0.25).abs() < 1e-6);

    let images = reference["images"].as_object().unwrap();
    assert_eq!(images.len(), 3);
    let mut problems = Vec::new();
    for (name, expected) in images {
        let path = images_dir().join(name);
        let image = load_rgb_image(&path).unwrap();
        assert_eq!(
            u64::from(image.width()),
            expected["width"].as_u64().unwrap()
        );
        assert_eq!(
            u64::from(image.height()),
            expected["height"].as_u64().unwrap()
        );
        let ours = detector
            .detect(&DetectionInput::new(0, 0.0, &image))
            .unwrap();
        let wanted: Vec<Reference> = expected["detections"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| Reference {
                class: d["class"].as_str().unwrap().to_string(),
                score: d["score"].as_f64().unwrap(),
                corners: corners(
                    d["x"].as_f64().unwrap(),
                    d["y"].as_f64().unwrap(),
                    d["w"].as_f64().unwrap(),
                    d["h"].as_f64().unwrap(),
                ),
            })
            .collect();
        if ours.len() != wanted.len() {
            problems.push(format!(
                "{name}: {} detections, reference has {}: {ours:#?}",
                ours.len(),
                wanted.len()
            ));
            continue;
        }
        // One-to-one matching: each reference box takes the nearest unused box of its class.
        let mut used = vec![false; ours.len()];
        for r in &wanted {
            let best = ours
                .iter()
                .enumerate()
                .filter(|(i, d)| !used[*i] && d.label == r.class)
                .map(|(i, d)| {
                    let c = corners(d.bbox.x, d.bbox.y, d.bbox.width, d.bbox.height);
                    (i, max_corner_distance(&c, &r.corners))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((i, distance)) = best else {
                problems.push(format!(
                    "{name}: no {} left for reference {:?}",
                    r.class, r.corners
                ));
                continue;
            };
            used[i] = true;
            let score_error = (f64::from(ours[i].score) - r.score).abs();
            if distance > 2.0 || score_error > 0.01 {
                problems.push(format!(
                    "{name}: {} reference score {} corners {:?}; ours score {} box {:?} \
                     (corner error {distance:.2} px, score error {score_error:.4})",
                    r.class, r.score, r.corners, ours[i].score, ours[i].bbox
                ));
            }
        }
    }
    assert!(problems.is_empty(), "mismatches:\n{}", problems.join("\n"));
}

#[test]
fn yolox_finds_the_obvious_objects_the_voc_model_finds() {
    let mut yolox = OpenCvDetector::load(&yolox_model(), &DnnConfig::default()).unwrap();
    assert_eq!(yolox.kind(), ModelKind::Yolox);
    assert_eq!(yolox.classes().len(), 80);
    assert!((yolox.score_threshold() - 0.3).abs() < 1e-6);
    let mut voc = OpenCvDetector::load(&default_model(), &DnnConfig::default()).unwrap();
    let path = images_dir().join("yf_person.jpg");
    let from_yolox = detect_file(&mut yolox, &path);
    let from_voc = detect_file(&mut voc, &path);
    // The three confident VOC detections (person, horse, dog, all > 0.97) must be found by an
    // independent model trained on another dataset, with the same VOC label and a box that
    // overlaps it by IoU > 0.5 (PASCAL VOC's criterion of a correct detection).
    for v in from_voc.iter().filter(|d| d.score > 0.9) {
        let best = from_yolox
            .iter()
            .filter(|d| d.label == v.label)
            .map(|d| d.bbox.iou(&v.bbox))
            .fold(0.0, f64::max);
        assert!(
            best > 0.5,
            "{} {:?}: best YOLOX IoU {best:.2}; YOLOX gave {from_yolox:#?}",
            v.label,
            v.bbox
        );
    }
    // Class ids index the COCO table while labels speak VOC.
    for d in &from_yolox {
        assert_eq!(yolox.classes().name(d.class_id), Some(d.label.as_str()));
    }
}

#[test]
fn thresholds_are_honoured() {
    let config = DnnConfig {
        score_threshold: Some(0.6),
        ..DnnConfig::default()
    };
    let mut detector = OpenCvDetector::load(&default_model(), &config).unwrap();
    let found = detect_file(&mut detector, &images_dir().join("v2_000181.jpg"));
    // Reference at 0.25 has 5 of its 8 boxes above 0.6 (0.9567, 0.9036, 0.9019, 0.8121, 0.6604).
    assert_eq!(found.len(), 5, "{found:#?}");
    assert!(found.iter().all(|d| d.score > 0.6));
    let candidates = detector
        .detect_candidates(&load_rgb_image(&images_dir().join("v2_000181.jpg")).unwrap())
        .unwrap();
    assert!(candidates.len() >= found.len());
    let bad = DnnConfig {
        nms_iou: 1.5,
        ..DnnConfig::default()
    };
    assert_eq!(
        OpenCvDetector::load(&default_model(), &bad)
            .unwrap_err()
            .kind(),
        ErrorKind::InvalidConfig
    );
}

fn copy_model_with(dir: &Path, weights: &[u8]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::copy(default_model().join("model.cfg"), dir.join("model.cfg")).unwrap();
    std::fs::write(dir.join("model.weights"), weights).unwrap();
}

#[test]
fn bad_models_give_clear_errors() {
    let scratch = sg_testdata::scratch_dir("sg-detect-bad-models");
    // Missing directory.
    let err = OpenCvDetector::load(&scratch.join("missing"), &DnnConfig::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::ModelNotFound);
    assert!(err.to_string().contains("missing"), "{err}");
    // Empty directory.
    std::fs::create_dir_all(scratch.join("empty")).unwrap();
    let err = OpenCvDetector::load(&scratch.join("empty"), &DnnConfig::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidModel);
    // Truncated weights.
    let weights = std::fs::read(default_model().join("model.weights")).unwrap();
    let truncated = scratch.join("truncated");
    copy_model_with(&truncated, &weights[..weights.len() * 2 / 3]);
    let err = OpenCvDetector::load(&truncated, &DnnConfig::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidModel);
    let text = err.to_string();
    assert!(
        text.contains("truncated") && text.contains("model.weights"),
        "{text}"
    );
    // Weights missing.
    let no_weights = scratch.join("no-weights");
    std::fs::create_dir_all(&no_weights).unwrap();
    std::fs::copy(
        default_model().join("model.cfg"),
        no_weights.join("model.cfg"),
    )
    .unwrap();
    let err = OpenCvDetector::load(&no_weights, &DnnConfig::default()).unwrap_err();
    assert!(err.to_string().contains("no .weights"), "{err}");
    // Truncated ONNX.
    let onnx = std::fs::read(yolox_model().join("model.onnx")).unwrap();
    let cut_onnx = scratch.join("cut-onnx");
    std::fs::create_dir_all(&cut_onnx).unwrap();
    std::fs::write(cut_onnx.join("model.onnx"), &onnx[..onnx.len() / 2]).unwrap();
    let err = OpenCvDetector::load(&cut_onnx, &DnnConfig::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidModel, "{err}");
    assert!(err.to_string().contains("model.onnx"), "{err}");
    // A class file that disagrees with the model.
    let wrong_classes = scratch.join("wrong-classes");
    copy_model_with(&wrong_classes, &weights);
    std::fs::write(wrong_classes.join("classes.txt"), "person\nchair\n").unwrap();
    let err = OpenCvDetector::load(&wrong_classes, &DnnConfig::default()).unwrap_err();
    assert!(
        err.to_string().contains("classes.txt") && err.to_string().contains("20"),
        "{err}"
    );
}

#[test]
fn bad_images_give_clear_errors_and_grey_is_converted() {
    let scratch = sg_testdata::scratch_dir("sg-detect-bad-images");
    let photo = images_dir().join("yf_person.jpg");
    let bytes = std::fs::read(&photo).unwrap();
    // Corrupted: the JPEG cut in the middle of its entropy-coded data.
    let cut = scratch.join("cut.jpg");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    match load_rgb_image(&cut) {
        Err(err) => {
            assert_eq!(err.kind(), ErrorKind::InvalidInput);
            assert!(err.to_string().contains("cut.jpg"), "{err}");
        }
        Ok(_) => panic!("a truncated JPEG must not decode silently"),
    }
    // Garbage bytes with an image extension.
    let garbage = scratch.join("garbage.png");
    std::fs::write(&garbage, [0x42u8; 1000]).unwrap();
    assert_eq!(
        load_rgb_image(&garbage).unwrap_err().kind(),
        ErrorKind::InvalidInput
    );
    // 16-bit (a depth map) is rejected.
    let depth = sg_testdata::require("data/tum/fr1_xyz/depth");
    let first_depth = std::fs::read_dir(&depth)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .min()
        .unwrap();
    let err: DetectError = load_rgb_image(&first_depth).unwrap_err();
    assert!(err.to_string().contains("16-bit"), "{err}");
    // Grey is converted and still detects the person.
    let grey = image::open(&photo).unwrap().to_luma8();
    let grey_path = scratch.join("grey.png");
    grey.save(&grey_path).unwrap();
    let rgb = load_rgb_image(&grey_path).unwrap();
    assert!(rgb.pixels().all(|p| p[0] == p[1] && p[1] == p[2]));
    let mut detector = OpenCvDetector::load(&default_model(), &DnnConfig::default()).unwrap();
    let found = detector.detect(&DetectionInput::new(0, 0.0, &rgb)).unwrap();
    assert!(
        found.iter().any(|d| d.label == "person" && d.score > 0.5),
        "{found:#?}"
    );
}

#[test]
fn the_opencv_detector_runs_in_the_worker_thread_with_identical_results() {
    use std::sync::Arc;
    let mut direct = OpenCvDetector::load(&default_model(), &DnnConfig::default()).unwrap();
    let threaded = OpenCvDetector::load(&default_model(), &DnnConfig::default()).unwrap();
    let config = sg_detect::WorkerConfig {
        queue_capacity: 4,
        timeout: std::time::Duration::from_secs(20),
        ..sg_detect::WorkerConfig::default()
    };
    let mut worker = sg_detect::DetectionWorker::spawn(threaded, config).unwrap();
    let names = ["v2_000139.jpg", "v2_000181.jpg", "yf_person.jpg"];
    let images: Vec<Arc<sg_detect::RgbImage>> = names
        .iter()
        .map(|n| Arc::new(load_rgb_image(&images_dir().join(n)).unwrap()))
        .collect();
    for (k, image) in images.iter().enumerate() {
        assert!(worker.submit(k as u64, 0.0, image.clone()));
    }
    for (k, image) in images.iter().enumerate() {
        let result = worker.detections_for(k as u64);
        assert!(result.is_ok(), "{:?}", result.status);
        let expected = direct
            .detect(&DetectionInput::new(k as u64, 0.0, image))
            .unwrap();
        assert_eq!(result.detections, expected, "{}", names[k]);
    }
    assert_eq!(worker.shutdown().completed, 3);
}
