//! Relocalisation on the real TUM fr1/xyz sequence (shared data) with the project's vocabulary
//! (`data/orb_k10_l4.sgvoc`, built by `examples/train_vocabulary.rs`): 30 consecutive frames are
//! blanked (black image, no depth) in the middle of a 300-frame subsequence (frames 0..300,
//! blank 150..180, the camera moves about 0.2 m meanwhile). Tracking must resume within 5 frames
//! after the images return, without a new map segment, and the ATE against the motion-capture
//! ground truth (the project's evo-exact evaluator) must stay within 1.2x of the uninterrupted
//! run over the same frames. Local mapping runs synchronously so the runs are deterministic.

use std::sync::Arc;

use sg_dataset::TumSequence;
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RgbdCameraSettings;
use sg_tracking::place::{PnpSolver, RelocalisationSettings, Vocabulary};
use sg_tracking::{
    DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings, TrackingState,
};

#[path = "common/fr1.rs"]
mod fr1;
use fr1::images;

const FRAMES: usize = 300;
const BLANK: std::ops::Range<usize> = 150..180;

fn vocabulary() -> Arc<Vocabulary> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/orb_k10_l4.sgvoc");
    Arc::new(Vocabulary::load(&path).expect("the project's vocabulary loads"))
}

struct Run {
    states: Vec<TrackingState>,
    relocalised: Vec<usize>,
    segments: usize,
    rmse: f64,
}

fn run(
    sequence: &TumSequence,
    frames: &[(GrayImage, DepthImage, f64)],
    blank: bool,
    relocalisation: Option<RelocalisationSettings>,
) -> Run {
    let settings = TrackerSettings {
        local_mapping: LocalMappingMode::Synchronous,
        ..TrackerSettings::default()
    };
    let mut tracker =
        Tracker::new(settings, &RgbdCameraSettings::tum_freiburg1()).expect("tracker");
    if let Some(r) = relocalisation {
        tracker.enable_relocalisation(vocabulary(), r);
    }
    let black = GrayImage::new(640, 480, vec![0; 640 * 480]).expect("black image");
    let no_depth = DepthImage::new(640, 480, vec![0; 640 * 480]).expect("empty depth");
    let mut states = Vec::new();
    let mut relocalised = Vec::new();
    for (index, (grey, depth, t)) in frames.iter().enumerate() {
        let report = if blank && BLANK.contains(&index) {
            tracker
                .track_rgbd(&black, &no_depth, *t)
                .expect("tracking runs")
        } else {
            tracker.track_rgbd(grey, depth, *t).expect("tracking runs")
        };
        if report.relocalised.is_some() {
            relocalised.push(index);
        }
        states.push(report.state);
    }
    let estimate = Trajectory::new(
        tracker
            .camera_trajectory()
            .into_iter()
            .map(|(t, p)| StampedPose::new(t, p))
            .collect(),
    );
    let groundtruth = sequence.groundtruth().expect("fr1_xyz has ground truth");
    let rmse = evaluate(groundtruth, &estimate, &EvaluationOptions::default())
        .expect("evaluation")
        .ape_translation
        .rmse;
    let segments = tracker.map().read().origins().len();
    Run {
        states,
        relocalised,
        segments,
        rmse,
    }
}

#[test]
fn relocalises_after_30_blank_frames_on_fr1_xyz() {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let sequence = TumSequence::open_with_settings(dir, &RgbdCameraSettings::tum_freiburg1())
        .expect("fr1_xyz opens");
    let frames: Vec<_> = (0..FRAMES).map(|i| images(&sequence, i)).collect();
    let reloc = RelocalisationSettings::default();
    let reference = run(&sequence, &frames, false, Some(reloc));
    assert!(reference.states.iter().all(|s| *s == TrackingState::Ok));
    let blanked = run(&sequence, &frames, true, Some(reloc));
    let resumed = blanked.states[BLANK.end..]
        .iter()
        .position(|s| *s == TrackingState::Ok);
    println!(
        "fr1_xyz 0..{FRAMES}, blank {BLANK:?}: uninterrupted ATE {:.4} m, blanked ATE {:.4} m \
         (ratio {:.3}), resumed {resumed:?} frames after the gap, relocalised at {:?}, {} segment(s)",
        reference.rmse,
        blanked.rmse,
        blanked.rmse / reference.rmse,
        blanked.relocalised,
        blanked.segments
    );
    assert!(blanked.states[..BLANK.start]
        .iter()
        .all(|s| *s == TrackingState::Ok));
    assert!(blanked.states[BLANK]
        .iter()
        .all(|s| *s == TrackingState::Lost));
    assert!(resumed.is_some_and(|k| k < 5), "{:?}", blanked.states);
    assert_eq!(blanked.segments, 1, "no new map segment");
    assert!(
        blanked.relocalised.first().is_some_and(|&f| f >= BLANK.end),
        "recovered by relocalisation: {:?}",
        blanked.relocalised
    );
    let tail_ok = blanked.states[BLANK.end + 5..]
        .iter()
        .filter(|s| **s == TrackingState::Ok)
        .count();
    assert_eq!(tail_ok, FRAMES - BLANK.end - 5, "{:?}", blanked.states);
    assert!(
        blanked.rmse <= 1.2 * reference.rmse,
        "ATE {} vs uninterrupted {}",
        blanked.rmse,
        reference.rmse
    );
}

/// The OpenCV EPnP-RANSAC peer recovers the same gap.
#[test]
fn opencv_epnp_peer_relocalises_too() {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let sequence = TumSequence::open_with_settings(dir, &RgbdCameraSettings::tum_freiburg1())
        .expect("fr1_xyz opens");
    let frames: Vec<_> = (0..FRAMES).map(|i| images(&sequence, i)).collect();
    let reloc = RelocalisationSettings {
        solver: PnpSolver::OpenCvEpnp,
        ..RelocalisationSettings::default()
    };
    let blanked = run(&sequence, &frames, true, Some(reloc));
    let resumed = blanked.states[BLANK.end..]
        .iter()
        .position(|s| *s == TrackingState::Ok);
    println!(
        "OpenCV EPnP peer: blanked ATE {:.4} m, resumed {resumed:?}, relocalised at {:?}, {} segment(s)",
        blanked.rmse, blanked.relocalised, blanked.segments
    );
    assert!(resumed.is_some_and(|k| k < 5), "{:?}", blanked.states);
    assert_eq!(blanked.segments, 1);
}

/// The vocabulary compiled into the crate is the committed file, byte for byte.
#[test]
fn bundled_vocabulary_is_the_committed_file() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/orb_k10_l4.sgvoc");
    let file = std::fs::read(&path).expect("the vocabulary file reads");
    let bundled = Vocabulary::bundled().expect("the bundled vocabulary parses");
    assert_eq!(bundled.to_bytes(), file);
    assert_eq!((bundled.k(), bundled.levels()), (10, 4));
}
