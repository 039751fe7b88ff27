//! [`run_sequence_with_rejection`]: a whole sequence through extraction, dynamic-feature
//! rejection and tracking, with the detector on a [`DetectionWorker`] thread.
//!
//! Per frame `k`: the colour image is submitted to the worker (tagged with `k`), ORB features
//! are extracted meanwhile, then the worker's result **for frame `k`** is collected
//! ([`DetectionWorker::detections_for`] never returns another frame's boxes; a late, failed or
//! dropped result gives no boxes and is counted), the rejector labels the keypoints, rejected
//! ones are removed with [`Features::retain_flagged`](crate::Features::retain_flagged), and
//! [`Tracker::track_features`] tracks the rest.
//!
//! Wiring into `sg-slam run` (for the lead): `--mode off|s|g|sg` parses with
//! `RejectionMode::from_str`; `--detector annotations` is
//! `Some(Box::new(AnnotationDetector::open(&seq.join("annotations.json"))?))`, `model` an
//! `OpenCvDetector`, `none` is `None`; the sequence is a [`sg_dataset::TumSequence`] (it
//! implements [`FrameSource`]); print [`SequenceStats`] in the run summary.

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use sg_detect::{ClassTable, DetectionStatus, DetectionWorker, Detector, WorkerConfig};
use sg_geometry::{FeatureLabel, PointLayer, RejectionMode, RgbdCameraSettings};

use super::{
    DynamicFeatureRejector, RejectionError, RejectionResult, RejectionStats, RejectorSettings,
};
use crate::{DepthImage, FrameReport, GrayImage, Tracker, TrackerSettings, TrackingState};

/// One RGB-D frame of a [`FrameSource`].
#[derive(Debug, Clone)]
pub struct SourceFrame {
    /// Timestamp (s).
    pub timestamp: f64,
    /// Colour image (shared with the detection thread).
    pub rgb: Arc<image::RgbImage>,
    /// Depth image, raw units.
    pub depth: DepthImage,
    /// Ground-truth dynamic mask (255 = dynamic), for scoring only; `None` when unknown.
    pub dynamic_mask: Option<image::GrayImage>,
}

/// A sequence of RGB-D frames.
pub trait FrameSource {
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Loads frame `index`.
    fn frame(&mut self, index: usize) -> RejectionResult<SourceFrame>;
}

impl FrameSource for sg_dataset::TumSequence {
    fn len(&self) -> usize {
        sg_dataset::TumSequence::len(self)
    }

    fn frame(&mut self, index: usize) -> RejectionResult<SourceFrame> {
        let frame = self.load_frame(index).map_err(|e| RejectionError::Source {
            index,
            reason: e.to_string(),
        })?;
        let depth = DepthImage::new(
            frame.depth.raw.width(),
            frame.depth.raw.height(),
            frame.depth.raw.into_raw(),
        )?;
        Ok(SourceFrame {
            timestamp: frame.timestamp,
            rgb: Arc::new(frame.rgb),
            depth,
            dynamic_mask: None,
        })
    }
}

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct RunSettings {
    /// Tracker settings.
    pub tracker: TrackerSettings,
    /// Camera.
    pub camera: RgbdCameraSettings,
    /// Rejector settings (its mode is replaced by the `mode` argument).
    pub rejector: RejectorSettings,
    /// Detection worker settings.
    pub worker: WorkerConfig,
    /// Diagnosis only: the ground-truth dynamic mask decides instead of the rejector (keypoints
    /// on the mask or within [`SILHOUETTE_RADIUS`] of it are removed, every other one kept), so
    /// the run shows the ATE a perfect rejection would reach on the sequence. The rejector still
    /// runs (its time is reported); frames without a mask keep the rejector's decision.
    pub oracle: bool,
    /// Feeds the frames at the pace of their timestamps (frame `k` is not handed to tracking
    /// before `t_k - t_0` has passed since the first), as a camera would and as ORB-SLAM2's
    /// TUM example does. Local mapping then has the time between frames that it has on a
    /// robot; without it a fast tracker outruns the mapper, which changes when keyframes can be
    /// inserted. `false` runs as fast as the frames can be tracked.
    pub real_time: bool,
}

impl RunSettings {
    /// Defaults for a camera.
    pub fn new(camera: RgbdCameraSettings) -> Self {
        Self {
            tracker: TrackerSettings::default(),
            camera,
            rejector: RejectorSettings::default(),
            worker: WorkerConfig::default(),
            oracle: false,
            real_time: false,
        }
    }
}

/// Radius of FAST's test circle (pixels): a keypoint off the mask but within this distance of
/// a mask pixel is a silhouette corner (its FAST test, and so the corner itself, involves the
/// moving object's outline); [`MaskScore`] counts such keypoints apart.
pub const SILHOUETTE_RADIUS: i64 = 3;

/// Where the pixel `(x, y)` (rounded) lies against `mask` (`> 127` = dynamic): `(on, near)`,
/// `near` = off the mask but within [`SILHOUETTE_RADIUS`] of a mask pixel. Non-finite
/// coordinates are neither.
pub fn mask_membership(mask: &image::GrayImage, x: f64, y: f64) -> (bool, bool) {
    if !(x.is_finite() && y.is_finite()) {
        return (false, false);
    }
    let on = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && mask
                .get_pixel_checked(x as u32, y as u32)
                .is_some_and(|p| p.0[0] > 127)
    };
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    let r = SILHOUETTE_RADIUS;
    let on_mask = on(cx, cy);
    let near_mask = !on_mask
        && (-r..=r)
            .any(|dy| (-r..=r).any(|dx| dx * dx + dy * dy <= r * r + 1 && on(cx + dx, cy + dy)));
    (on_mask, near_mask)
}

/// Dynamic-keypoint precision and recall against ground-truth masks.
///
/// A keypoint is dynamic when its pixel is on the mask. Keypoints off the mask but within
/// [`SILHOUETTE_RADIUS`] of it (silhouette corners, which move with the object's outline) are
/// neither positives nor negatives: they are counted in `silhouette` and
/// `silhouette_rejected`, and [`precision_counting_silhouettes`](Self::precision_counting_silhouettes)
/// gives the precision with them counted as static.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MaskScore {
    /// Rejected keypoints on the mask.
    pub true_positives: usize,
    /// Rejected keypoints off the mask.
    pub false_positives: usize,
    /// Of the false positives: those the depth segmentation put on a dynamic object
    /// ([`PointLayer::OnObject`]); the others were rejected by the epipolar test.
    pub false_positives_on_object: usize,
    /// Kept keypoints on the mask.
    pub false_negatives: usize,
    /// Of the false negatives: those labelled unknown (flow failed outside every region).
    pub false_negatives_unknown: usize,
    /// Silhouette keypoints (off the mask, within [`SILHOUETTE_RADIUS`] of it).
    pub silhouette: usize,
    /// Of which rejected.
    pub silhouette_rejected: usize,
}

impl MaskScore {
    /// `tp / (tp + fp)`, 1 when nothing was rejected.
    pub fn precision(&self) -> f64 {
        let d = self.true_positives + self.false_positives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as f64 / d as f64
        }
    }

    /// `tp / (tp + fp + silhouette_rejected)`: the precision if silhouette corners counted as
    /// static.
    pub fn precision_counting_silhouettes(&self) -> f64 {
        let d = self.true_positives + self.false_positives + self.silhouette_rejected;
        if d == 0 {
            1.0
        } else {
            self.true_positives as f64 / d as f64
        }
    }

    /// Adds the label of one keypoint at pixel `(x, y)` (rounded) against `mask`
    /// (`> 127` = dynamic); `layer` is the keypoint's segmentation layer (`None` when the
    /// segmentation did not run).
    pub fn add(
        &mut self,
        mask: &image::GrayImage,
        x: f64,
        y: f64,
        kept: bool,
        label: FeatureLabel,
        layer: Option<PointLayer>,
    ) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let (on_mask, near_mask) = mask_membership(mask, x, y);
        match (on_mask, near_mask, kept) {
            (true, _, false) => self.true_positives += 1,
            (true, _, true) => {
                self.false_negatives += 1;
                if label == FeatureLabel::Unknown {
                    self.false_negatives_unknown += 1;
                }
            }
            (false, true, kept) => {
                self.silhouette += 1;
                self.silhouette_rejected += usize::from(!kept);
            }
            (false, false, false) => {
                self.false_positives += 1;
                if layer == Some(PointLayer::OnObject) {
                    self.false_positives_on_object += 1;
                }
            }
            (false, false, true) => {}
        }
    }

    /// Adds `other`'s counts.
    pub fn merge(&mut self, other: &MaskScore) {
        self.true_positives += other.true_positives;
        self.false_positives += other.false_positives;
        self.false_positives_on_object += other.false_positives_on_object;
        self.false_negatives += other.false_negatives;
        self.false_negatives_unknown += other.false_negatives_unknown;
        self.silhouette += other.silhouette;
        self.silhouette_rejected += other.silhouette_rejected;
    }

    /// `tp / (tp + fn)`, 1 when no keypoint was on a mask.
    pub fn recall(&self) -> f64 {
        let d = self.true_positives + self.false_negatives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as f64 / d as f64
        }
    }
}

/// Statistics of a whole run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SequenceStats {
    /// Frames processed.
    pub frames: usize,
    /// Frames tracked (`Ok`).
    pub tracked: usize,
    /// Sum of keypoints before rejection.
    pub keypoints_before: usize,
    /// Sum of keypoints after rejection.
    pub keypoints_after: usize,
    /// Sum of rejected keypoints.
    pub dynamic: usize,
    /// Frames without a previous image (everything kept).
    pub no_previous_frame: usize,
    /// Frames with the semantic-only fallback (`F` not fitted).
    pub fit_fallbacks: usize,
    /// Frames where everything was kept for too few survivors.
    pub survivor_fallbacks: usize,
    /// Frames whose detections were not `Ok` (failed, timed out, dropped...).
    pub detector_failures: usize,
    /// Median time of the rejection stage per frame.
    pub median_rejection_time: Duration,
    /// Median time of extraction + rejection + tracking per frame.
    pub median_frame_time: Duration,
    /// Median time of feature extraction per frame (with the overlapped flow's wait).
    pub median_extraction_time: Duration,
    /// Median time of tracking per frame (matching, pose optimisation, keyframe decision).
    pub median_tracking_time: Duration,
    /// Dynamic-keypoint score against the masks (frames with a previous image and a mask).
    pub mask: Option<MaskScore>,
}

/// Per-frame record of a run.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    /// The tracker's report.
    pub report: FrameReport,
    /// The rejection statistics.
    pub rejection: RejectionStats,
    /// How the frame's detections came about.
    pub detection_status: DetectionStatus,
    /// Number of detections used.
    pub detections: usize,
    /// The frame's keypoints scored against its dynamic mask (`None` without a mask or
    /// before a previous frame existed).
    pub mask: Option<MaskScore>,
    /// Wall time of the whole frame (grey conversion, extraction, detections, rejection,
    /// tracking).
    pub frame_time: Duration,
    /// Of which: feature extraction.
    pub extraction_time: Duration,
    /// Of which: waiting for the frame's detections.
    pub detection_wait: Duration,
    /// Of which: tracking the kept features ([`Tracker::track_features`]).
    pub tracking_time: Duration,
}

/// Output of [`run_sequence_with_rejection`].
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// Camera trajectory `(timestamp, world_from_camera)` of the tracked frames.
    pub trajectory: Vec<(f64, Isometry3<f64>)>,
    /// One record per frame.
    pub frames: Vec<FrameRecord>,
    /// Totals.
    pub stats: SequenceStats,
}

impl RunOutput {
    /// ATE RMSE (metres, SE(3)-aligned, `sg_geometry::trajectory::evaluate` with default
    /// options) of the run's trajectory against `groundtruth`; the evaluator's error (no
    /// associated poses, degenerate alignment) when it cannot be computed.
    pub fn ate(
        &self,
        groundtruth: &sg_geometry::trajectory::Trajectory,
    ) -> sg_geometry::Result<f64> {
        use sg_geometry::trajectory::{evaluate, EvaluationOptions};
        evaluate(
            groundtruth,
            &self.camera_trajectory(),
            &EvaluationOptions::default(),
        )
        .map(|e| e.ape_translation.rmse)
    }

    /// [`trajectory`](Self::trajectory) as a [`Trajectory`](sg_geometry::trajectory::Trajectory)
    /// (for evaluation or `sg_dataset::write_tum_trajectory`).
    pub fn camera_trajectory(&self) -> sg_geometry::trajectory::Trajectory {
        use sg_geometry::trajectory::{StampedPose, Trajectory};
        Trajectory::new(
            self.trajectory
                .iter()
                .map(|(t, p)| StampedPose::new(*t, *p))
                .collect(),
        )
    }
}

fn median(mut values: Vec<Duration>) -> Duration {
    if values.is_empty() {
        return Duration::ZERO;
    }
    values.sort();
    values[values.len() / 2]
}

/// Runs `source` through extraction, rejection in `mode` and tracking (see the
/// [module docs](self)). `detector = None` runs without detections (then `s` rejects nothing
/// and `sg` degrades to `g`). Errors on bad settings, a frame that cannot be loaded or a
/// frame whose size does not match the camera; a failing detector is not an error (its frames
/// count in [`SequenceStats::detector_failures`]).
pub fn run_sequence_with_rejection<S: FrameSource + ?Sized>(
    source: &mut S,
    settings: &RunSettings,
    detector: Option<Box<dyn Detector>>,
    mode: RejectionMode,
) -> RejectionResult<RunOutput> {
    let mut tracker = Tracker::new(settings.tracker.clone(), &settings.camera)?;
    let mut rejector_settings = settings.rejector;
    rejector_settings.classifier.mode = mode;
    let mut rejector =
        DynamicFeatureRejector::new(rejector_settings, tracker.calibration().camera)?;
    let (classes, mut worker) = match detector {
        Some(d) => {
            let classes = d.classes().clone();
            (
                classes,
                Some(DetectionWorker::spawn(d, settings.worker.clone())?),
            )
        }
        None => (ClassTable::voc(), None),
    };
    let mut frames = Vec::with_capacity(source.len());
    let mut stats = SequenceStats::default();
    let mut rejection_times = Vec::new();
    let mut frame_times = Vec::new();
    let mut extraction_times = Vec::new();
    let mut tracking_times = Vec::new();
    let mut score = MaskScore::default();
    let mut clock: Option<(Instant, f64)> = None;
    for index in 0..source.len() {
        let frame = source.frame(index)?;
        let frame_id = index as u64;
        if settings.real_time {
            let (run_start, first_stamp) = *clock.get_or_insert((Instant::now(), frame.timestamp));
            // A timestamp before the first, or one that is not finite, is due at once.
            if let Ok(due) = Duration::try_from_secs_f64(frame.timestamp - first_stamp) {
                if let Some(due) = run_start.checked_add(due) {
                    std::thread::sleep(due.saturating_duration_since(Instant::now()));
                }
            }
        }
        if let Some(w) = worker.as_mut() {
            w.submit(frame_id, frame.timestamp, Arc::clone(&frame.rgb));
        }
        let start = Instant::now();
        let (width, height) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(width, height, frame.rgb.as_raw(), true)?;
        // Overlapped with extraction when `RejectorSettings::overlap_flow` says so.
        let (mut features, flow) = rejector.extract_with_flow(&mut tracker, &grey)?;
        let extraction_time = start.elapsed();
        extraction_times.push(extraction_time);
        let detection_start = Instant::now();
        let found = match worker.as_mut() {
            Some(w) => w.detections_for(frame_id),
            None => sg_detect::FrameDetections {
                frame_id,
                detections: Vec::new(),
                status: DetectionStatus::NotSubmitted,
                detector_time: Duration::ZERO,
            },
        };
        let detection_wait = detection_start.elapsed();
        if worker.is_some() && !found.is_ok() {
            stats.detector_failures += 1;
        }
        let mut outcome = rejector.reject_rgbd_with_flow(
            &grey,
            &frame.depth,
            settings.camera.depth_map_factor,
            &features.keypoints,
            &found.detections,
            &classes,
            flow,
        )?;
        if let (true, Some(mask)) = (settings.oracle, &frame.dynamic_mask) {
            for (k, keep) in features.keypoints.iter().zip(outcome.keep.iter_mut()) {
                let (on, near) = mask_membership(mask, k.x, k.y);
                *keep = !(on || near);
            }
            outcome.stats.keypoints_after = outcome.keep.iter().filter(|k| **k).count();
            outcome.stats.dynamic = outcome.stats.keypoints_before - outcome.stats.keypoints_after;
        }
        let mut frame_score = None;
        if let (Some(mask), false) = (&frame.dynamic_mask, outcome.stats.no_previous_frame) {
            if mode != RejectionMode::Off || index > 0 {
                let mut this = MaskScore::default();
                for (i, ((k, keep), label)) in features
                    .keypoints
                    .iter()
                    .zip(&outcome.keep)
                    .zip(&outcome.labels)
                    .enumerate()
                {
                    this.add(
                        mask,
                        k.x,
                        k.y,
                        *keep,
                        *label,
                        outcome.layers.get(i).copied(),
                    );
                }
                score.merge(&this);
                frame_score = Some(this);
            }
        }
        let flow = outcome.kept_previous_points();
        features.retain_flagged(&outcome.keep);
        let tracking_start = Instant::now();
        let report = tracker.track_features_with_flow(
            features,
            &frame.depth,
            frame.timestamp,
            Some(&flow),
        )?;
        let tracking_time = tracking_start.elapsed();
        tracking_times.push(tracking_time);
        let frame_time = start.elapsed();
        frame_times.push(frame_time);
        rejection_times.push(outcome.stats.time);
        let r = &outcome.stats;
        stats.frames += 1;
        stats.tracked += usize::from(report.state == TrackingState::Ok);
        stats.keypoints_before += r.keypoints_before;
        stats.keypoints_after += r.keypoints_after;
        stats.dynamic += r.dynamic;
        stats.no_previous_frame += usize::from(r.no_previous_frame);
        stats.fit_fallbacks += usize::from(r.fit_fallback);
        stats.survivor_fallbacks += usize::from(r.survivor_fallback);
        frames.push(FrameRecord {
            report,
            rejection: outcome.stats,
            detection_status: found.status,
            detections: found.detections.len(),
            mask: frame_score,
            frame_time,
            extraction_time,
            detection_wait,
            tracking_time,
        });
    }
    if let Some(w) = worker {
        w.shutdown();
    }
    stats.median_rejection_time = median(rejection_times);
    stats.median_frame_time = median(frame_times);
    stats.median_extraction_time = median(extraction_times);
    stats.median_tracking_time = median(tracking_times);
    stats.mask = frames.iter().any(|f| f.mask.is_some()).then_some(score);
    Ok(RunOutput {
        trajectory: tracker.camera_trajectory(),
        frames,
        stats,
    })
}
