//! The shared TUM fr1/xyz sequence for the tracking tests and examples (`#[path]`-included):
//! opening it, a frame as grey + depth images, and the ATE of a tracked trajectory.

#![allow(dead_code)]

use sg_dataset::TumSequence;
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RgbdCameraSettings;
use sg_tracking::{DepthImage, GrayImage};

/// Opens ../shared/data/tum/fr1_xyz with the Freiburg 1 camera.
pub fn open() -> TumSequence {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    TumSequence::open_with_settings(dir, &RgbdCameraSettings::tum_freiburg1())
        .expect("fr1_xyz opens")
}

/// Frame `index` as the tracker's grey and depth images, with its timestamp.
pub fn images(sequence: &TumSequence, index: usize) -> (GrayImage, DepthImage, f64) {
    let frame = sequence.load_frame(index).expect("frame loads");
    let grey = GrayImage::from_interleaved_rgb(
        frame.rgb.width(),
        frame.rgb.height(),
        frame.rgb.as_raw(),
        true,
    )
    .expect("grey");
    let depth = DepthImage::new(
        frame.depth.width(),
        frame.depth.height(),
        frame.depth.raw.as_raw().clone(),
    )
    .expect("depth");
    (grey, depth, frame.timestamp)
}

/// ATE RMSE (SE(3)-aligned translation, as `evo_ape tum -a`) of `trajectory` against the
/// sequence's ground truth.
pub fn ate(sequence: &TumSequence, trajectory: Vec<(f64, nalgebra::Isometry3<f64>)>) -> f64 {
    let estimate = Trajectory::new(
        trajectory
            .into_iter()
            .map(|(t, p)| StampedPose::new(t, p))
            .collect(),
    );
    let groundtruth = sequence.groundtruth().expect("fr1_xyz has ground truth");
    evaluate(groundtruth, &estimate, &EvaluationOptions::default())
        .expect("evaluates")
        .ape_translation
        .rmse
}
