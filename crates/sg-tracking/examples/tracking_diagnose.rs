//! Per-frame diagnosis of the tracker against ground truth: which stage gave the pose, how far
//! the motion model's prediction was from the true motion, how many matches each search stage
//! found, and the frame's relative pose error. Runs the tracker alone (synchronous local
//! mapping, relocalisation on), so every run of the same input is identical. With `--flow` the
//! rejection stage runs in mode `g` (no detector) and its optical flow goes to the tracker
//! ([`Tracker::track_features_with_flow`]), as in the system; `--no-flow-prior` turns the
//! prior off.
//!
//! ```text
//! cargo run --release -p sg-tracking --example tracking_diagnose -- \
//!     [--dataset ../shared/data/tum/fr1_xyz] [--every K] [--frames N] [--csv out.csv] \
//!     [--worst 15] [--flow] [--no-flow-prior] [--passes P]
//! ```
//!
//! `--every K` plays every K-th frame (the sequence at K times its speed); `--passes P` plays
//! the selected frames P times in a row (a revisit: the camera jumps back to the first pose,
//! timestamps run on). Prints the ATE (of the first pass), the lost frames, the frames per
//! first stage, the live keyframes after each pass and the frames with the largest relative
//! error.

use std::io::Write;
use std::sync::Arc;

use nalgebra::Isometry3;
use sg_dataset::TumSequence;
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RejectionMode;

#[path = "../tests/common/fr1.rs"]
mod fr1;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::{
    DynamicFeatureRejector, FirstStage, FrameReport, LocalMappingMode, RejectorSettings, Tracker,
    TrackerSettings, TrackingState,
};

/// Rotation angle (degrees) and translation norm (metres) of `a^-1 b`.
fn difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.rotation.angle().to_degrees(), d.translation.vector.norm())
}

struct Row {
    report: FrameReport,
    /// True `T_cw(current) * T_cw(previous)^-1` (camera motion in the current frame).
    true_motion: Option<Isometry3<f64>>,
    /// Predicted motion of the motion model, same convention.
    predicted_motion: Option<Isometry3<f64>>,
    /// Estimated motion, same convention.
    estimated_motion: Option<Isometry3<f64>>,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let dataset = value("--dataset").map_or_else(
        || sg_testdata::require("data/tum/fr1_xyz"),
        std::path::PathBuf::from,
    );
    let every: usize = value("--every").and_then(|v| v.parse().ok()).unwrap_or(1);
    let limit: usize = value("--frames")
        .and_then(|v| v.parse().ok())
        .unwrap_or(usize::MAX);
    let worst: usize = value("--worst").and_then(|v| v.parse().ok()).unwrap_or(15);
    let passes: usize = value("--passes").and_then(|v| v.parse().ok()).unwrap_or(1);
    let camera = if dataset.join("camera.yaml").exists() {
        RgbdCameraSettings::from_file(dataset.join("camera.yaml")).expect("camera.yaml")
    } else {
        RgbdCameraSettings::tum_freiburg1()
    };
    let sequence = TumSequence::open_with_settings(&dataset, &camera).expect("sequence opens");
    let groundtruth = sequence.groundtruth().expect("ground truth").clone();
    let with_flow = args.iter().any(|a| a == "--flow");
    let defaults = TrackerSettings::default();
    let settings = TrackerSettings {
        local_mapping: LocalMappingMode::Synchronous,
        flow_prior: defaults
            .flow_prior
            .filter(|_| !args.iter().any(|a| a == "--no-flow-prior")),
        ..defaults
    };
    let mut rejector = with_flow.then(|| {
        let mut s = RejectorSettings::default();
        s.classifier.mode = RejectionMode::Geometric;
        DynamicFeatureRejector::new(s, camera.camera).expect("rejector")
    });
    let classes = sg_detect::ClassTable::voc();
    let mut tracker = Tracker::new(settings, &camera).expect("tracker");
    tracker.enable_relocalisation(
        Arc::new(Vocabulary::bundled().expect("vocabulary")),
        RelocalisationSettings::default(),
    );
    let mut rows: Vec<Row> = Vec::new();
    let mut previous: Option<(Isometry3<f64>, Option<Isometry3<f64>>)> = None;
    let indices: Vec<usize> = (0..sequence.len())
        .step_by(every.max(1))
        .take(limit)
        .collect();
    let first_t = sequence.frame_pairs()[indices[0]].rgb.timestamp;
    let last_t = sequence.frame_pairs()[*indices.last().expect("frames")]
        .rgb
        .timestamp;
    let shift = last_t - first_t + 0.5;
    let mut keyframes_after_pass = Vec::new();
    let schedule = (0..passes).flat_map(|k| indices.iter().map(move |&i| (k, i)));
    let mut last_pass = 0;
    for (pass, index) in schedule {
        if pass != last_pass {
            keyframes_after_pass.push(tracker.map().read().keyframe_count());
            last_pass = pass;
        }
        let (grey, depth, source_t) = fr1::images(&sequence, index);
        let timestamp = source_t + pass as f64 * shift;
        let report = match rejector.as_mut() {
            Some(rejector) => {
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
                tracker
                    .track_features_with_flow(features, &depth, timestamp, Some(&flow))
                    .expect("tracking runs")
            }
            None => tracker
                .track_rgbd(&grey, &depth, timestamp)
                .expect("tracking runs"),
        };
        let truth = groundtruth
            .nearest(source_t, 0.02)
            .map(|p| p.pose.inverse());
        let estimate = report.world_from_camera.map(|p| p.inverse());
        let (true_motion, predicted_motion, estimated_motion) = match (&previous, truth) {
            (Some((prev_truth, prev_estimate)), Some(truth)) => (
                Some(truth * prev_truth.inverse()),
                report
                    .search
                    .motion_prior
                    .zip(*prev_estimate)
                    .map(|(prior, prev)| prior * prev.inverse()),
                estimate
                    .zip(*prev_estimate)
                    .map(|(cur, prev)| cur * prev.inverse()),
            ),
            _ => (None, None, None),
        };
        if let Some(truth) = truth {
            previous = Some((truth, estimate));
        }
        rows.push(Row {
            report,
            true_motion,
            predicted_motion,
            estimated_motion,
        });
    }
    keyframes_after_pass.push(tracker.map().read().keyframe_count());
    let estimate = Trajectory::new(
        tracker
            .camera_trajectory()
            .into_iter()
            .filter(|(t, _)| *t <= last_t + 0.01)
            .map(|(t, p)| StampedPose::new(t, p))
            .collect(),
    );
    let ate = evaluate(&groundtruth, &estimate, &EvaluationOptions::default())
        .map(|e| e.ape_translation.rmse)
        .unwrap_or(f64::NAN);
    let lost = rows
        .iter()
        .filter(|r| r.report.state != TrackingState::Ok)
        .count();
    let stage_count = |s: FirstStage| {
        rows.iter()
            .filter(|r| r.report.search.first_stage == s)
            .count()
    };
    let with_prior = rows
        .iter()
        .filter(|r| r.report.search.flow_prior.is_some())
        .count();
    println!(
        "{} every {every}: {} frames, lost {lost}, ATE {ate:.4} m; flow prior on {with_prior}; \
         first stage: motion {}, reference {}, relocalisation {}, none {}",
        dataset.display(),
        rows.len(),
        stage_count(FirstStage::MotionModel),
        stage_count(FirstStage::ReferenceKeyframe),
        stage_count(FirstStage::Relocalisation),
        stage_count(FirstStage::None),
    );
    if let Some(path) = value("--csv") {
        let mut out = std::fs::File::create(&path).expect("csv");
        writeln!(
            out,
            "frame,timestamp,state,stage,motion_matches,motion_inliers,reference_matches,\
             local_map_matches,inliers,keyframe,reference_tracked,tracked_close,untracked_close,\
             true_deg,true_m,prior_err_deg,prior_err_m,est_err_deg,est_err_m"
        )
        .expect("csv");
        for r in &rows {
            let s = &r.report.search;
            let e = s.keyframe_evidence.unwrap_or_default();
            let (td, tm) = r.true_motion.map_or((f64::NAN, f64::NAN), |m| {
                (m.rotation.angle().to_degrees(), m.translation.vector.norm())
            });
            let err = |m: Option<Isometry3<f64>>| {
                m.zip(r.true_motion)
                    .map_or((f64::NAN, f64::NAN), |(m, t)| difference(&t, &m))
            };
            let (pd, pm) = err(r.predicted_motion);
            let (ed, em) = err(r.estimated_motion);
            writeln!(
                out,
                "{},{:.6},{:?},{:?},{},{},{},{},{},{},{},{},{},{td:.3},{tm:.4},{pd:.3},{pm:.4},{ed:.3},{em:.4}",
                r.report.frame_id,
                r.report.timestamp,
                r.report.state,
                s.first_stage,
                s.motion_matches,
                s.motion_inliers,
                s.reference_matches,
                s.local_map_matches,
                r.report.inliers,
                u8::from(r.report.keyframe),
                e.reference_tracked,
                e.tracked_close,
                e.untracked_close,
            )
            .expect("csv");
        }
    }
    let mut by_error: Vec<&Row> = rows
        .iter()
        .filter(|r| r.estimated_motion.is_some())
        .collect();
    by_error.sort_by(|a, b| {
        let e = |r: &Row| {
            difference(
                &r.true_motion.expect("truth"),
                &r.estimated_motion.expect("e"),
            )
            .1
        };
        e(b).total_cmp(&e(a))
    });
    let mut fit_times: Vec<f64> = rows
        .iter()
        .filter(|r| r.report.search.flow_prior.is_some())
        .map(|r| r.report.times.flow_prior.as_secs_f64() * 1e3)
        .collect();
    fit_times.sort_by(f64::total_cmp);
    if let Some(median) = fit_times.get(fit_times.len() / 2) {
        println!("flow prior fit: median {median:.3} ms per frame");
    }
    println!("live keyframes after each pass: {keyframes_after_pass:?}");
    println!("frames with the largest relative error (rotation deg / translation cm):");
    for r in by_error.iter().take(worst) {
        let t = r.true_motion.expect("truth");
        let (ed, em) = difference(&t, &r.estimated_motion.expect("estimate"));
        let prior = r
            .predicted_motion
            .map(|p| difference(&t, &p))
            .map_or("-".to_string(), |(d, m)| format!("{d:.2}/{:.1}", m * 100.0));
        let s = &r.report.search;
        println!(
            "  frame {:4} {:?}: true motion {:.2}/{:.1}, error {ed:.2}/{:.1}, prior error {prior}, \
             matches motion {} ({} inliers) reference {} local {} -> inliers {}",
            r.report.frame_id,
            s.first_stage,
            t.rotation.angle().to_degrees(),
            t.translation.vector.norm() * 100.0,
            em * 100.0,
            s.motion_matches,
            s.motion_inliers,
            s.reference_matches,
            s.local_map_matches,
            r.report.inliers
        );
    }
}
