//! Fast motion on real data: the shared TUM fr1/xyz played at three times its speed (every 3rd
//! frame of its first 480, which hold its fastest stretch: up to 4.8 degrees and 5.5 cm between
//! the frames kept). The tracker gets the optical flow of the rejection stage (mode `g`, no
//! detector), as in the system, and its flow prior ([`TrackerSettings::flow_prior`]) must keep
//! every frame tracked within the bound for 3x, ATE <= 0.015 m against the motion-capture
//! ground truth. With the constant-velocity model alone the same frames lose 5 frames and
//! reach an ATE of 0.22 m. Local mapping runs synchronously, so the run is deterministic.

use std::sync::Arc;

use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::{
    DynamicFeatureRejector, LocalMappingMode, RejectorSettings, Tracker, TrackerSettings,
    TrackingState,
};

#[path = "common/fr1.rs"]
mod fr1;

#[test]
fn fr1_xyz_at_three_times_its_speed_is_tracked_on_every_frame() {
    let sequence = fr1::open();
    let camera = RgbdCameraSettings::tum_freiburg1();
    let settings = TrackerSettings {
        local_mapping: LocalMappingMode::Synchronous,
        ..TrackerSettings::default()
    };
    assert!(
        settings.flow_prior.is_some(),
        "the flow prior is on by default"
    );
    let mut tracker = Tracker::new(settings, &camera).expect("tracker");
    tracker.enable_relocalisation(
        Arc::new(Vocabulary::bundled().expect("vocabulary")),
        RelocalisationSettings::default(),
    );
    let mut rejector_settings = RejectorSettings::default();
    rejector_settings.classifier.mode = RejectionMode::Geometric;
    let mut rejector =
        DynamicFeatureRejector::new(rejector_settings, camera.camera).expect("rejector");
    let classes = sg_detect::ClassTable::voc();
    let mut lost = Vec::new();
    let mut with_prior = 0;
    let indices: Vec<usize> = (0..480.min(sequence.len())).step_by(3).collect();
    for &index in &indices {
        let (grey, depth, timestamp) = fr1::images(&sequence, index);
        let mut features = tracker.extract(&grey).expect("features");
        let outcome = rejector
            .reject_rgbd(
                &grey,
                &depth,
                camera.depth_map_factor,
                &features.keypoints,
                &[],
                &classes,
            )
            .expect("rejection");
        let flow = outcome.kept_previous_points();
        features.retain_flagged(&outcome.keep);
        let report = tracker
            .track_features_with_flow(features, &depth, timestamp, Some(&flow))
            .expect("tracking runs");
        if report.state != TrackingState::Ok {
            lost.push(index);
        }
        with_prior += usize::from(report.search.flow_prior.is_some());
    }
    assert!(lost.is_empty(), "frames lost: {lost:?}");
    // Every frame after the first has flow; a few fits may be refused.
    assert!(
        with_prior * 10 >= indices.len() * 9,
        "flow prior on {with_prior} of {} frames",
        indices.len()
    );
    let rmse = fr1::ate(&sequence, tracker.camera_trajectory());
    assert!(rmse <= 0.015, "ATE {rmse:.4} m at 3x");
}
