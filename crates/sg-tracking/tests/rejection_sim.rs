//! Dynamic-feature rejection on a short sg-sim walking sequence with exact ground truth
//! (camera poses and per-pixel dynamic masks), the annotation detector degraded to a realistic
//! one (10% of person boxes missed, 5 px edge jitter, seeded).

use std::time::Duration;

use sg_detect::{Detector, WorkerConfig};
use sg_geometry::RejectionMode;
use sg_sim::Preset;
use sg_tracking::rejection::{run_sequence_with_rejection, RunOutput, RunSettings};

#[path = "common/sim_source.rs"]
mod sim_source;
use sim_source::SimSource;

fn settings(source: &SimSource) -> RunSettings {
    let mut settings = RunSettings::new(source.camera);
    // Generous deadline: the test machine is shared; frame k still only gets frame k's boxes.
    settings.worker = WorkerConfig {
        timeout: Duration::from_secs(10),
        ..WorkerConfig::default()
    };
    settings
}

struct Runs {
    ate_off: f64,
    ate_sg: f64,
    sg: RunOutput,
}

fn run_walking_xyz() -> Runs {
    let mut source = SimSource::render(Preset::WalkingXyz, 150, 3);
    let run_settings = settings(&source);
    let detector = source_detector(&source);
    let off = run_sequence_with_rejection(
        &mut source,
        &run_settings,
        Some(detector),
        RejectionMode::Off,
    )
    .expect("off runs");
    let detector = source_detector(&source);
    let sg = run_sequence_with_rejection(
        &mut source,
        &run_settings,
        Some(detector),
        RejectionMode::Fused,
    )
    .expect("sg runs");
    let ate_off = source.ate(&off);
    let ate_sg = source.ate(&sg);
    let mask = sg.stats.mask.unwrap_or_default();
    println!(
        "walking_xyz 150 frames: ATE off {ate_off:.4} m, sg {ate_sg:.4} m; tracked off {}/{} sg {}/{}; \
         precision {:.3} recall {:.3} ({:?}); median rejection {:?}, frame off {:?} sg {:?}",
        off.stats.tracked,
        off.stats.frames,
        sg.stats.tracked,
        sg.stats.frames,
        mask.precision(),
        mask.recall(),
        mask,
        sg.stats.median_rejection_time,
        off.stats.median_frame_time,
        sg.stats.median_frame_time,
    );
    Runs {
        ate_off,
        ate_sg,
        sg,
    }
}

/// Both tests share one rendering and one pair of runs.
fn runs() -> &'static Runs {
    static RUNS: std::sync::OnceLock<Runs> = std::sync::OnceLock::new();
    RUNS.get_or_init(run_walking_xyz)
}

/// walking_xyz, 150 frames: `sg` tracks every frame to an ATE within the thesis's S+G result
/// on the real sequence (0.0152 m) with margin. With local bundle adjustment `off` also stays
/// at a few millimetres over these 5 s (measured 0.0041 m), so the "sg much better than off"
/// comparison is made on the full-length presets by `examples/ablation.rs`.
#[test]
fn sg_tracks_walking_xyz() {
    let runs = runs();
    assert!(
        runs.sg.stats.tracked >= 150,
        "sg tracked {}",
        runs.sg.stats.tracked
    );
    assert!(
        runs.ate_sg <= 0.01,
        "sg ATE {} (off {})",
        runs.ate_sg,
        runs.ate_off
    );
}

/// The keypoint check: rejected keypoints vs the rendered person masks, precision and
/// recall >= 0.9 (silhouette corners within FAST's radius of a mask counted apart, see
/// `MaskScore`). Measured 0.918 / 0.972 on these 150 frames (support planes and head window in
/// the segmentation; 0.901 / 0.971 before); on the full 864 frames
/// (`examples/ablation.rs --frames 0`) 0.877 / 0.960 (0.856 / 0.964 before), so the issue's
/// check is not yet met on full-length sequences: this test guards the first 5 s against
/// regressions.
#[test]
fn sg_keypoints_match_person_masks() {
    let mask = runs().sg.stats.mask.expect("masks scored");
    assert!(
        mask.precision() >= 0.9,
        "precision {} ({mask:?})",
        mask.precision()
    );
    assert!(mask.recall() >= 0.9, "recall {} ({mask:?})", mask.recall());
}

fn source_detector(source: &SimSource) -> Box<dyn Detector> {
    source.detector(11)
}

/// The LK flow computed alongside ORB extraction (`RejectorSettings::overlap_flow`) gives exactly the rejection of the flow computed after it: same pyramids, same
/// per-point LK, only the batches and the thread differ.
#[test]
fn overlapped_flow_rejects_exactly_as_serial_flow() {
    let mut source = SimSource::render(Preset::WalkingXyz, 30, 5);
    let mut run = |overlap: bool| {
        let mut run_settings = settings(&source);
        run_settings.rejector.overlap_flow = overlap;
        let detector = source_detector(&source);
        run_sequence_with_rejection(
            &mut source,
            &run_settings,
            Some(detector),
            RejectionMode::Fused,
        )
        .expect("sg runs")
    };
    let serial = run(false);
    let overlapped = run(true);
    assert_eq!(serial.frames.len(), overlapped.frames.len());
    let mut overlapped_frames = 0;
    for (i, (a, b)) in serial.frames.iter().zip(&overlapped.frames).enumerate() {
        let (a, b) = (&a.rejection, &b.rejection);
        assert!(!a.lk_overlapped, "frame {i}: serial run overlapped");
        overlapped_frames += usize::from(b.lk_overlapped);
        let key = |s: &sg_tracking::RejectionStats| {
            (
                s.keypoints_before,
                s.keypoints_after,
                s.dynamic,
                s.lk_failed,
                s.border_rejected,
                s.appearance_rejected,
                s.window_overlap,
                s.on_object,
                s.fundamental_inliers,
                s.no_previous_frame,
            )
        };
        assert_eq!(key(a), key(b), "frame {i}");
    }
    // Every frame but the first has a previous image, so its flow ran on the flow thread.
    assert_eq!(overlapped_frames, serial.frames.len() - 1);
}

/// `RunSettings::real_time` hands frame k to tracking no earlier than `t_k - t_0` after the
/// first, as a camera would: the run cannot end before the sequence's duration, and the
/// rejection (decided per frame, not by the clock) is the same as in a free-running run.
#[test]
fn real_time_runs_at_the_pace_of_the_timestamps() {
    // 30 frames, 0.97 s at 30 Hz: a free-running debug build tracks them in about 0.65 s.
    let mut source = SimSource::render(Preset::WalkingStatic, 30, 5);
    let stamps = source.groundtruth.timestamps();
    let (first, last) = (stamps[0], stamps[stamps.len() - 1]);
    let duration = Duration::from_secs_f64(last - first);
    assert!(duration >= Duration::from_millis(900), "{duration:?}");
    let mut run = |real_time: bool| {
        let mut run_settings = settings(&source);
        run_settings.real_time = real_time;
        let detector = source_detector(&source);
        let start = std::time::Instant::now();
        let output = run_sequence_with_rejection(
            &mut source,
            &run_settings,
            Some(detector),
            RejectionMode::Fused,
        )
        .expect("sg runs");
        (output, start.elapsed())
    };
    let (paced, paced_time) = run(true);
    let (free, _) = run(false);
    assert!(paced_time >= duration, "{paced_time:?} < {duration:?}");
    assert_eq!(paced.frames.len(), free.frames.len());
    for (a, b) in paced.frames.iter().zip(&free.frames) {
        assert_eq!(a.rejection.keypoints_after, b.rejection.keypoints_after);
        assert_eq!(a.rejection.dynamic, b.rejection.dynamic);
    }
}
