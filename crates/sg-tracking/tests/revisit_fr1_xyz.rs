//! Coming back to a mapped place, on the real TUM fr1/xyz (shared data): the first 160 frames
//! played twice in a row (the camera jumps from the last pose back to the first at the seam),
//! and a kidnap (frames 0..200, then 60..160 again). The second visit must be tracked on the
//! map already made: back on it within 3 frames of the jump, no new map segment, each pass
//! within 0.012 m ATE (each pass aligned on its own, against the motion-capture ground truth),
//! the relocalised poses within 2 cm of the truth. Local mapping runs synchronously, so every
//! run is the same.

use std::sync::Arc;

use nalgebra::Isometry3;
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RgbdCameraSettings;
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::{
    DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings, TrackingState,
};

#[path = "common/fr1.rs"]
mod fr1;

/// What a played list of frames gave.
struct Played {
    /// Per played frame: the source index, the state after it, whether it started a segment.
    frames: Vec<(usize, TrackingState, bool)>,
    /// The tracked trajectory (played timestamps).
    trajectory: Vec<(f64, Isometry3<f64>)>,
}

/// Plays the passes (lists of source frame indices) one after the other; pass `k`'s
/// timestamps are shifted by `k * shift` seconds so that time always runs forward.
fn play(passes: &[Vec<usize>], images: &[(GrayImage, DepthImage, f64)], shift: f64) -> Played {
    let settings = TrackerSettings {
        local_mapping: LocalMappingMode::Synchronous,
        ..TrackerSettings::default()
    };
    let mut tracker =
        Tracker::new(settings, &RgbdCameraSettings::tum_freiburg1()).expect("tracker");
    tracker.enable_relocalisation(
        Arc::new(Vocabulary::bundled().expect("vocabulary")),
        RelocalisationSettings::default(),
    );
    let mut frames = Vec::new();
    for (k, pass) in passes.iter().enumerate() {
        for &index in pass {
            let (grey, depth, t) = &images[index];
            let report = tracker
                .track_rgbd(grey, depth, t + k as f64 * shift)
                .expect("tracking runs");
            frames.push((index, report.state, report.new_segment));
        }
    }
    Played {
        frames,
        trajectory: tracker.camera_trajectory(),
    }
}

/// ATE of the part of `trajectory` within `[start, end]` (played time) against the ground
/// truth shifted by `shift`, aligned on its own.
fn pass_ate(
    groundtruth: &Trajectory,
    trajectory: &[(f64, Isometry3<f64>)],
    (start, end): (f64, f64),
    shift: f64,
) -> f64 {
    let estimate = Trajectory::new(
        trajectory
            .iter()
            .filter(|(t, _)| *t >= start && *t <= end)
            .map(|(t, p)| StampedPose::new(t - shift, *p))
            .collect(),
    );
    evaluate(groundtruth, &estimate, &EvaluationOptions::default())
        .expect("evaluates")
        .ape_translation
        .rmse
}

/// Played frames from the first of `pass_start` on until one is tracked again.
fn frames_to_recover(played: &Played, pass_start: usize) -> usize {
    played.frames[pass_start..]
        .iter()
        .position(|(_, state, _)| *state == TrackingState::Ok)
        .unwrap_or(usize::MAX)
}

#[test]
fn a_second_pass_over_fr1_xyz_is_tracked_on_the_first_pass_map() {
    let sequence = fr1::open();
    let count = 160.min(sequence.len());
    let images: Vec<_> = (0..count).map(|i| fr1::images(&sequence, i)).collect();
    let duration = images[count - 1].2 - images[0].2;
    let shift = duration + 0.5;
    let pass: Vec<usize> = (0..count).collect();
    let played = play(&[pass.clone(), pass], &images, shift);
    let segments = played.frames.iter().filter(|f| f.2).count();
    assert_eq!(segments, 1, "only the first frame starts a map segment");
    let recovered = frames_to_recover(&played, count);
    assert!(
        recovered <= 3,
        "back on the map {recovered} frames after the seam"
    );
    let groundtruth = sequence.groundtruth().expect("ground truth");
    let t0 = images[0].2;
    for k in 0..2 {
        let s = k as f64 * shift;
        let ate = pass_ate(
            groundtruth,
            &played.trajectory,
            (t0 + s - 0.01, t0 + s + duration + 0.01),
            s,
        );
        assert!(ate <= 0.012, "pass {}: ATE {ate:.4} m", k + 1);
    }
}

#[test]
fn a_kidnap_back_into_the_map_is_relocalised_within_three_frames() {
    let sequence = fr1::open();
    let count = 200.min(sequence.len());
    let images: Vec<_> = (0..count).map(|i| fr1::images(&sequence, i)).collect();
    let duration = images[count - 1].2 - images[0].2;
    // The replayed frames 60..160 get timestamps after the end of the first pass.
    let shift = duration + 0.5;
    let played = play(&[(0..count).collect(), (60..160).collect()], &images, shift);
    let segments = played.frames.iter().filter(|f| f.2).count();
    assert_eq!(segments, 1, "the kidnap starts no new map segment");
    let recovered = frames_to_recover(&played, count);
    assert!(
        recovered <= 3,
        "relocalised {recovered} frames after the kidnap"
    );
    // The relocalised poses against the truth, aligned on the first pass.
    let groundtruth = sequence.groundtruth().expect("ground truth");
    let first: Vec<StampedPose> = played
        .trajectory
        .iter()
        .filter(|(t, _)| *t <= images[count - 1].2 + 0.01)
        .map(|(t, p)| StampedPose::new(*t, *p))
        .collect();
    let evaluation = evaluate(
        groundtruth,
        &Trajectory::new(first),
        &EvaluationOptions::default(),
    )
    .expect("evaluates");
    let alignment = evaluation.alignment;
    let t_kidnap = images[60].2 + shift;
    let mut checked = 0;
    for (t, pose) in played
        .trajectory
        .iter()
        .filter(|(t, _)| *t >= t_kidnap && *t <= t_kidnap + 0.2)
    {
        let truth = groundtruth
            .nearest(t - shift, 0.02)
            .expect("ground truth near the frame");
        let aligned = alignment.transform_pose(pose);
        let error = (aligned.translation.vector - truth.pose.translation.vector).norm();
        assert!(error <= 0.02, "pose {error:.4} m from the truth at t = {t}");
        checked += 1;
    }
    assert!(checked >= 3, "{checked} relocalised poses checked");
}
