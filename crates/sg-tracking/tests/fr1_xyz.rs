//! End-to-end tracking on the real TUM fr1/xyz sequence (shared data), evaluated against its
//! motion-capture ground truth with the project's evo-exact evaluator, plus robustness cases
//! built from the same frames (black frames, wrong settings).

use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RgbdCameraSettings;
use sg_tracking::{
    DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings, TrackingError, TrackingState,
};

#[path = "common/fr1.rs"]
mod fr1;
use fr1::{images, open};

/// The whole sequence with the default settings (local mapping on its own thread): every
/// frame tracked and ATE RMSE at most 0.012 m (the local-mapping issue's bound; ORB-SLAM2-class
/// systems reach about 0.010 m here). Run-to-run spread with the thread is measured by
/// `examples/fr1_stability.rs`, not here.
#[test]
fn tracks_fr1_xyz_within_issue_bounds() {
    let sequence = open();
    // 798 RGB frames; associate.py-style pairing (max 0.02 s) leaves 792 RGB-D pairs.
    assert!(sequence.len() >= 790, "{} pairs", sequence.len());
    let mut tracker = Tracker::new(
        TrackerSettings::default(),
        &RgbdCameraSettings::tum_freiburg1(),
    )
    .unwrap();
    assert_eq!(tracker.mapping_mode(), LocalMappingMode::Thread);
    let mut tracked = 0;
    for index in 0..sequence.len() {
        let (grey, depth, t) = images(&sequence, index);
        let report = tracker.track_rgbd(&grey, &depth, t).expect("tracking runs");
        if report.state == TrackingState::Ok {
            tracked += 1;
        }
    }
    let estimate = Trajectory::new(
        tracker
            .camera_trajectory()
            .into_iter()
            .map(|(t, p)| StampedPose::new(t, p))
            .collect(),
    );
    let groundtruth = sequence.groundtruth().expect("fr1_xyz has ground truth");
    let evaluation = evaluate(groundtruth, &estimate, &EvaluationOptions::default()).unwrap();
    let rmse = evaluation.ape_translation.rmse;
    let reports = tracker.mapping_reports();
    println!(
        "fr1_xyz: tracked {tracked}/{}, ATE RMSE {rmse:.4} m over {} pairs, {} keyframes ({} culled), {} local BAs",
        sequence.len(),
        evaluation.pairs.len(),
        tracker.map().read().keyframe_count(),
        tracker.map().read().erased_keyframe_count(),
        reports.iter().filter(|r| r.ba_keyframes > 0).count()
    );
    assert_eq!(tracked, sequence.len(), "every frame tracked");
    // Every tracked frame is in the trajectory (also those whose reference keyframe was culled);
    // the evaluator pairs those with a ground-truth pose within 0.01 s.
    assert_eq!(
        estimate.len(),
        sequence.len(),
        "every frame in the trajectory"
    );
    assert!(rmse <= 0.012, "ATE RMSE {rmse}");
    // Local mapping really ran: keyframes processed, BAs run, keyframes culled.
    assert!(reports.iter().filter(|r| r.ba_keyframes > 0).count() >= 10);
    assert!(tracker.map().read().erased_keyframe_count() > 0);
    assert!(!tracker.keyframe_trajectory().is_empty());
}

/// Synchronous local mapping is deterministic: two runs over the first 150 frames give the
/// same trajectory bit for bit, and it is close to the ground truth.
#[test]
fn synchronous_mapping_is_deterministic() {
    let sequence = open();
    let frames: Vec<_> = (0..150).map(|i| images(&sequence, i)).collect();
    let run = || {
        let settings = TrackerSettings {
            local_mapping: LocalMappingMode::Synchronous,
            ..TrackerSettings::default()
        };
        let mut tracker = Tracker::new(settings, &RgbdCameraSettings::tum_freiburg1()).unwrap();
        for (grey, depth, t) in &frames {
            let report = tracker.track_rgbd(grey, depth, *t).unwrap();
            assert_eq!(report.state, TrackingState::Ok);
        }
        assert!(tracker.mapping_reports().iter().any(|r| r.ba_keyframes > 0));
        tracker.camera_trajectory()
    };
    let first = run();
    let second = run();
    assert_eq!(first.len(), 150);
    assert_eq!(first, second);
    let estimate = Trajectory::new(
        first
            .into_iter()
            .map(|(t, p)| StampedPose::new(t, p))
            .collect(),
    );
    let groundtruth = sequence.groundtruth().expect("ground truth");
    let rmse = evaluate(groundtruth, &estimate, &EvaluationOptions::default())
        .unwrap()
        .ape_translation
        .rmse;
    println!("fr1_xyz first 150 frames, synchronous mapping: ATE RMSE {rmse:.4} m");
    assert!(rmse <= 0.012, "ATE RMSE {rmse}");
}

/// Black frames in the middle: they are reported `Lost` (no panic), and tracking is `Ok` again
/// within a few frames once images return.
#[test]
fn black_frames_are_lost_then_tracking_recovers() {
    let sequence = open();
    let mut tracker = Tracker::new(
        TrackerSettings::default(),
        &RgbdCameraSettings::tum_freiburg1(),
    )
    .unwrap();
    let black = GrayImage::new(640, 480, vec![0; 640 * 480]).unwrap();
    let no_depth = DepthImage::new(640, 480, vec![0; 640 * 480]).unwrap();
    let mut states = Vec::new();
    for index in 0..70 {
        let (grey, depth, t) = images(&sequence, index);
        let report = if (30..40).contains(&index) {
            tracker.track_rgbd(&black, &no_depth, t).unwrap()
        } else {
            tracker.track_rgbd(&grey, &depth, t).unwrap()
        };
        states.push(report.state);
    }
    assert!(
        states[..30].iter().all(|s| *s == TrackingState::Ok),
        "{states:?}"
    );
    assert!(
        states[30..40].iter().all(|s| *s == TrackingState::Lost),
        "{states:?}"
    );
    let recovered = states[40..].iter().position(|s| *s == TrackingState::Ok);
    assert!(recovered.is_some_and(|k| k <= 5), "{states:?}");
    assert!(
        states[50..].iter().all(|s| *s == TrackingState::Ok),
        "{states:?}"
    );
    // Only tracked frames enter the trajectory.
    let tracked = states.iter().filter(|s| **s == TrackingState::Ok).count();
    assert_eq!(tracker.camera_trajectory().len(), tracked);
}

/// Only black frames: never initialised, no panic, empty trajectory.
#[test]
fn a_sequence_of_black_frames_never_initialises() {
    let mut tracker = Tracker::new(
        TrackerSettings::default(),
        &RgbdCameraSettings::tum_freiburg1(),
    )
    .unwrap();
    let black = GrayImage::new(640, 480, vec![0; 640 * 480]).unwrap();
    let depth = DepthImage::new(640, 480, vec![0; 640 * 480]).unwrap();
    for k in 0..5 {
        let r = tracker.track_rgbd(&black, &depth, f64::from(k)).unwrap();
        assert_eq!(r.state, TrackingState::NotInitialized);
        assert_eq!(r.keypoints, 0);
    }
    assert!(tracker.camera_trajectory().is_empty());
}

/// Settings whose image size disagrees with the frames give a clear error; a wrong depth
/// factor or wrong focal length does not panic.
#[test]
fn wrong_settings_give_errors_or_lost_not_panics() {
    let sequence = open();
    let mut small = RgbdCameraSettings::tum_freiburg1();
    small.camera.width = 320;
    small.camera.height = 240;
    let mut tracker = Tracker::new(TrackerSettings::default(), &small).unwrap();
    let (grey, depth, t) = images(&sequence, 0);
    let err = tracker.track_rgbd(&grey, &depth, t).unwrap_err();
    assert!(matches!(err, TrackingError::InvalidImage { .. }), "{err}");
    assert!(err.to_string().contains("640x480"), "{err}");

    let mut zero_factor = RgbdCameraSettings::tum_freiburg1();
    zero_factor.depth_map_factor = 0.0;
    assert!(Tracker::new(TrackerSettings::default(), &zero_factor).is_err());

    // Depth factor 1 (metres read as 5000x too far) and a focal length off by 2x: run 40 frames.
    let mut far = RgbdCameraSettings::tum_freiburg1();
    far.depth_map_factor = 1.0;
    let mut wrong_f = RgbdCameraSettings::tum_freiburg1();
    wrong_f.camera.fx *= 2.0;
    wrong_f.camera.fy *= 2.0;
    for settings in [far, wrong_f] {
        let mut tracker = Tracker::new(TrackerSettings::default(), &settings).unwrap();
        for index in 0..40 {
            let (grey, depth, t) = images(&sequence, index);
            let r = tracker
                .track_rgbd(&grey, &depth, t)
                .expect("no error on valid images");
            if let Some(pose) = r.world_from_camera {
                assert!(pose.translation.vector.iter().all(|v| v.is_finite()));
            }
        }
    }
}
