//! Bad input to the rejection stage: no previous frame, empty keypoints, a changed image size,
//! non-finite detections, a failing detector. None of it may panic; each case has a defined,
//! counted outcome.

use std::sync::Arc;

use sg_detect::{
    BoundingBox, ClassTable, DetectError, Detection, DetectionInput, Detector, ErrorKind,
};
use sg_geometry::{PinholeCamera, RejectionMode, RgbdCameraSettings};
use sg_tracking::rejection::{
    run_sequence_with_rejection, FrameSource, RejectionResult, RunSettings, SourceFrame,
};
use sg_tracking::{DepthImage, DynamicFeatureRejector, GrayImage, KeyPoint, RejectorSettings};

fn textured(width: u32, height: u32, shift: u32) -> GrayImage {
    let data = (0..height)
        .flat_map(|y| {
            (0..width).map(move |x| {
                let u = x + shift;
                ((u * 37 + y * 91) % 251) as u8 ^ (((u / 7) * (y / 5)) % 256) as u8
            })
        })
        .collect();
    GrayImage::new(width, height, data).expect("valid size")
}

fn keypoints(n: usize, width: u32, height: u32) -> Vec<KeyPoint> {
    (0..n)
        .map(|i| KeyPoint {
            x: 20.0 + (i * 13 % (width as usize - 40)) as f64,
            y: 20.0 + (i * 29 % (height as usize - 40)) as f64,
            angle: 0.0,
            octave: 0,
            response: 1.0,
        })
        .collect()
}

fn camera() -> PinholeCamera {
    PinholeCamera::tum_freiburg1()
}

#[test]
fn first_frame_keeps_everything_and_counts_it() {
    let mut rejector = DynamicFeatureRejector::new(RejectorSettings::default(), camera()).unwrap();
    let grey = textured(640, 480, 0);
    let kps = keypoints(100, 640, 480);
    let out = rejector
        .reject(&grey, &kps, &[], &ClassTable::voc())
        .unwrap();
    assert_eq!(out.keep, vec![true; 100]);
    assert!(out.stats.no_previous_frame);
    assert_eq!(out.stats.keypoints_after, 100);
    // The second frame has a previous image: no longer the first-frame fallback.
    let second = rejector
        .reject(&textured(640, 480, 2), &kps, &[], &ClassTable::voc())
        .unwrap();
    assert!(!second.stats.no_previous_frame);
    assert_eq!(second.keep.len(), 100);
}

#[test]
fn empty_keypoints_nan_boxes_and_size_change_do_not_panic() {
    let mut rejector = DynamicFeatureRejector::new(RejectorSettings::default(), camera()).unwrap();
    let table = ClassTable::voc();
    let person = table.id_of("person").unwrap();
    let bad = vec![
        Detection::new(
            person,
            "person",
            0.9,
            BoundingBox::new(f64::NAN, 0.0, 10.0, 10.0),
        ),
        Detection::new(
            person,
            "person",
            0.9,
            BoundingBox::new(0.0, 0.0, f64::INFINITY, 10.0),
        ),
        Detection::new(9999, "unknown", 0.9, BoundingBox::new(0.0, 0.0, 10.0, 10.0)),
    ];
    let grey = textured(640, 480, 0);
    let out = rejector.reject(&grey, &[], &bad, &table).unwrap();
    assert!(out.keep.is_empty());
    assert_eq!(
        out.stats.regions, 0,
        "non-finite and unknown boxes are not regions"
    );
    let out = rejector
        .reject(&textured(640, 480, 1), &[], &[], &table)
        .unwrap();
    assert!(out.keep.is_empty());
    // Keypoints outside the image and with NaN coordinates.
    let mut kps = keypoints(50, 640, 480);
    kps.push(KeyPoint {
        x: f64::NAN,
        y: 3.0,
        angle: 0.0,
        octave: 0,
        response: 0.0,
    });
    kps.push(KeyPoint {
        x: -50.0,
        y: 1e9,
        angle: 0.0,
        octave: 0,
        response: 0.0,
    });
    let out = rejector
        .reject(&textured(640, 480, 2), &kps, &bad, &table)
        .unwrap();
    assert_eq!(out.keep.len(), 52);
    // A different image size: treated as "no previous frame", not an error.
    let out = rejector
        .reject(
            &textured(320, 240, 0),
            &keypoints(10, 320, 240),
            &[],
            &table,
        )
        .unwrap();
    assert!(out.stats.no_previous_frame);
    assert_eq!(out.keep, vec![true; 10]);
}

#[test]
fn invalid_settings_are_errors() {
    let mut settings = RejectorSettings {
        lk_window: 20,
        ..RejectorSettings::default()
    };
    assert!(DynamicFeatureRejector::new(settings, camera()).is_err());
    settings.lk_window = 21;
    settings.max_patch_mad = f64::NAN;
    assert!(DynamicFeatureRejector::new(settings, camera()).is_err());
}

/// Always fails.
struct Failing(ClassTable);

impl Detector for Failing {
    fn detect(&mut self, _input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        Err(DetectError::custom(ErrorKind::Other, "model crashed"))
    }
    fn classes(&self) -> &ClassTable {
        &self.0
    }
}

/// Five frames of a moving texture.
struct Moving;

impl FrameSource for Moving {
    fn len(&self) -> usize {
        5
    }
    fn frame(&mut self, index: usize) -> RejectionResult<SourceFrame> {
        let grey = textured(640, 480, index as u32 * 2);
        let rgb = image::RgbImage::from_fn(640, 480, |x, y| {
            let v = grey.data()[(y * 640 + x) as usize];
            image::Rgb([v, v, v])
        });
        Ok(SourceFrame {
            timestamp: index as f64 / 30.0,
            rgb: Arc::new(rgb),
            depth: DepthImage::new(640, 480, vec![5000; 640 * 480]).expect("valid size"),
            dynamic_mask: None,
        })
    }
}

#[test]
fn failing_detector_is_counted_not_fatal() {
    let settings = RunSettings::new(RgbdCameraSettings::tum_freiburg1());
    for mode in [RejectionMode::Semantic, RejectionMode::Fused] {
        let output = run_sequence_with_rejection(
            &mut Moving,
            &settings,
            Some(Box::new(Failing(ClassTable::voc()))),
            mode,
        )
        .expect("a failing detector does not stop the run");
        assert_eq!(output.stats.frames, 5);
        assert_eq!(output.stats.detector_failures, 5);
        assert_eq!(output.frames.len(), 5);
        assert!(output.frames.iter().all(|f| f.detections == 0));
    }
    let output =
        run_sequence_with_rejection(&mut Moving, &settings, None, RejectionMode::Fused).unwrap();
    assert_eq!(output.stats.detector_failures, 0);
    assert_eq!(output.stats.no_previous_frame, 1);
}
