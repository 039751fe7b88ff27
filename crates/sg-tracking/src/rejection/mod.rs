//! SG-SLAM dynamic-feature rejection (SG-SLAM.md §2) between ORB extraction and matching.
//!
//! [`DynamicFeatureRejector`] owns the previous grey image and the previous frame's dynamic
//! boxes. For each frame:
//!
//! 1. pyramidal Lucas-Kanade ([`lk`], Bouguet's scheme as OpenCV's `calcOpticalFlowPyrLK`
//!    runs it, checked against it) from the current keypoints into the previous grey image,
//!    after extraction or alongside it ([`RejectorSettings::overlap_flow`]): window 21x21, `maxLevel` 2 (three pyramid levels: the full image and
//!    two halvings, the "3 levels" of the spec), 30 iterations, epsilon 0.01; the LK status is
//!    used (failed tracks are invalid pairs). By default ([`RejectorSettings::lk_guess`],
//!    [`FlowGuess::Sampled`]) every 8th keypoint is tracked so first, an affine map of the
//!    image fitted to those tracks, and the other keypoints tracked from where it puts them on
//!    the full-resolution level only, those lost or ending more than 2 px from the guess again
//!    with all levels from zero ([`track_guided`]): the same flow for nearly every keypoint
//!    in about half the Gauss-Newton steps;
//! 2. border check: the tracked point must lie at least [`RejectorSettings::border`] pixels
//!    inside the image (so the appearance patch fits);
//! 3. appearance check: the mean absolute difference of the mean-removed
//!    `(2r+1)x(2r+1)` patches around the keypoint (current image) and around the tracked point
//!    (previous image, bilinear) must not exceed [`RejectorSettings::max_patch_mad`] grey levels;
//! 4. with a depth image ([`DynamicFeatureRejector::reject_rgbd`], fused mode): each dynamic
//!    box (and, for one frame, a box the detector missed) is segmented by depth
//!    ([`segment`]: static support planes from the ring around the box, the person's layer
//!    chosen by the head window, occluders in front of it, region growing off both, limbs
//!    reaching forward out of the occluder band joined to the region; the other
//!    dynamic boxes are left out of each box's ring): keypoints on the object or on its
//!    outline (FAST's radius) are rejected whatever their epipolar distance, background
//!    keypoints inside the box (and keypoints there without depth) get the plain test
//!    `d < eps_std`; flow pairs whose LK window straddles an object in the current image or
//!    in the previous one (the previous frame's segmentation is kept) are no evidence: not
//!    used for `F`, and the keypoint is not rejected for lacking a flow; neither is a keypoint
//!    without flow in the box of a static class (a chair);
//! 5. [`sg_geometry::classify_dynamic_features_layered`] on undistorted coordinates, with the
//!    regions of the frame's detections weighted by sg-detect's [`ClassTable`] and the previous
//!    frame's dynamic boxes excluded from the fit. Without depth (or with segmentation off) this
//!    is exactly the fused rule of SG-SLAM.md §2 on whole boxes;
//! 6. forward-backward check of the keypoints the epipolar test rejected off the objects
//!    ([`RejectorSettings::max_forward_backward_error`]): tracked back from the previous
//!    image, a flow that does not return to its keypoint (repeated texture, an occluding edge)
//!    is no evidence, and the keypoint is kept (unknown).
//!
//! Why step 4: on sg-sim's walking presets about two thirds of the keypoints on people move
//! less than 1 px between consecutive frames against the ground-truth static-world prediction
//! (people pause, turn, or move along the epipolar lines), so `d · 5 < 1` keeps half of them,
//! while only a quarter of the keypoints inside a person box are on the person. Measured with
//! `examples/rejection_diagnose.rs` (walking_xyz, 150 frames): precision / recall of the
//! rejected keypoints against the person masks 0.52 / 0.43 with the box rule, 0.90 / 0.97 with
//! the segmentation (keypoints within FAST's 3 px radius of a mask, silhouette corners, are
//! scored apart: see [`runner::MaskScore`]).
//!
//! The output are keep flags for [`Features::retain_flagged`](crate::Features::retain_flagged)
//! and [`RejectionStats`]. [`draw_rejection`] draws static (green) and rejected (red)
//! keypoints, unknown ones (yellow) and the boxes (blue: dynamic, grey: others).
//!
//! In [`RejectionMode::Off`] nothing is computed and every keypoint is kept (plain ORB-SLAM2).
//! The first frame (no previous image) keeps every keypoint and counts a fallback.
//!
//! [`runner::run_sequence_with_rejection`] loops a sequence through extraction, rejection and
//! [`Tracker::track_features`](crate::Tracker::track_features) with a
//! [`DetectionWorker`](sg_detect::DetectionWorker).
//!
//! # Status
//!
//! See `examples/ablation.rs` (the thesis's Table 3-8 on the sg-sim presets) and
//! `examples/augmented_fr1.rs`; the measured numbers are in the project's closing notes.

pub mod carry;
pub mod degrade;
pub mod lk;
pub mod runner;
pub mod segment;

use std::time::{Duration, Instant};

use nalgebra::Point2;
use opencv::core::Point2f;
use sg_detect::{ClassTable, Detection};
use sg_geometry::{
    classify_dynamic_features_layered, BoundingBox, ClassifierSettings, ClassifierStats,
    FeatureLabel, FlowPair, PinholeCamera, PointLayer, RejectionMode, WeightedRegion,
};
use thiserror::Error;

use crate::{DepthImage, Features, GrayImage, KeyPoint, Tracker, TrackingError};

use segment::{dilate, iou, ForegroundModel};

pub use degrade::{DegradeSettings, DegradedDetector};
pub use runner::{
    run_sequence_with_rejection, FrameSource, MaskScore, RunOutput, RunSettings, SequenceStats,
    SourceFrame,
};
pub use segment::SegmentationSettings;

/// Errors of the rejection stage and its runner.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RejectionError {
    /// An OpenCV call failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// Tracking failed.
    #[error(transparent)]
    Tracking(#[from] TrackingError),
    /// The detector could not be started.
    #[error("detector: {0}")]
    Detect(#[from] sg_detect::DetectError),
    /// A frame of the sequence could not be loaded.
    #[error("frame {index}: {reason}")]
    Source {
        /// Frame index.
        index: usize,
        /// What went wrong.
        reason: String,
    },
    /// A setting is out of range.
    #[error("invalid rejection setting {name}: {reason}")]
    InvalidParameter {
        /// Setting name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Where each keypoint was tracked to in the previous image (raw pixels), `None` when failed.
type TrackedPoints = Vec<Option<Point2<f64>>>;

/// OpenCV's LK output for the current keypoints: position in the previous image and status,
/// with the LK's work (Gauss-Newton steps per level summed over the tracks) and whether the
/// tracks started from a motion guess.
#[derive(Debug, Default, Clone)]
struct RawFlow {
    tracked: Vec<Point2f>,
    status: Vec<u8>,
    steps: [usize; lk::STEP_LEVELS],
    guessed: bool,
    /// Distance of each found track from its guess, pixels (with a guess).
    guess_errors: Vec<f32>,
    /// Tracks done again from zero with all levels ([`MAX_GUESS_DEVIATION`]).
    retracked: usize,
}

/// Where the LK of a frame starts ([`RejectorSettings::lk_guess`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FlowGuess {
    /// Every keypoint starts at its own position (zero flow, OpenCV's default).
    Zero,
    /// One translation for all keypoints: the median flow of the previous frame's static
    /// tracks.
    Translation,
    /// An affine map of the image fitted robustly to the previous frame's static tracks
    /// ([`FlowMotion::fit`]).
    Affine,
    /// Per keypoint, the median flow of the previous frame's static tracks within
    /// [`LOCAL_FLOW_RADIUS`] of it ([`LocalFlow`]: neighbours share the depth, so the parallax
    /// an affine map misses is kept); the affine map where there are none. Used only when the
    /// affine map is usable.
    Local,
    /// From this frame itself: every [`SAMPLE_STRIDE`]-th keypoint is tracked first from the
    /// zero flow with all levels, an affine map fitted to those tracks ([`FlowMotion::fit`]),
    /// and the other keypoints start from where it puts them (with
    /// [`RejectorSettings::lk_guess_max_level`] levels). No smoothness of the motion between
    /// frames assumed; a map that is not usable leaves the other keypoints at the zero flow.
    /// The default (with `lk_guess_max_level` 0).
    #[default]
    Sampled,
}

/// With [`RejectorSettings::lk_guess_max_level`] below `lk_max_level`, a guessed track that
/// is lost or ends farther than this from its guess (pixels) is tracked again from zero with
/// all levels.
pub const MAX_GUESS_DEVIATION: f32 = 2.0;

/// One keypoint in this many is tracked first with [`FlowGuess::Sampled`].
pub const SAMPLE_STRIDE: usize = 8;

impl std::str::FromStr for FlowGuess {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "zero" | "none" => Ok(Self::Zero),
            "translation" => Ok(Self::Translation),
            "affine" => Ok(Self::Affine),
            "local" => Ok(Self::Local),
            "sampled" => Ok(Self::Sampled),
            other => Err(format!(
                "unknown flow guess {other:?} (zero, translation, affine, local, sampled)"
            )),
        }
    }
}

impl std::fmt::Display for FlowGuess {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Zero => "zero",
            Self::Translation => "translation",
            Self::Affine => "affine",
            Self::Local => "local",
            Self::Sampled => "sampled",
        })
    }
}

/// A 2D motion of the image between two frames, fitted to flow pairs (current pixel ->
/// previous pixel, raw): `previous = A · current + t`. The rejection stage fits it to the
/// tracks it kept as static and uses it to guess where the next frame's keypoints lie in this
/// frame (at 30 fps the camera's motion, and so the static flow field, changes little from one
/// frame to the next).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowMotion {
    /// Rows `[a11 a12 t1]`, `[a21 a22 t2]` (a translation has `A = I`).
    pub matrix: [[f64; 3]; 2],
    /// Pairs within the final inlier threshold.
    pub inliers: usize,
    /// Pairs the fit was given.
    pub pairs: usize,
    /// RMS residual of the inliers, pixels.
    pub rms: f64,
}

/// A flow pair `(current, previous)`, raw pixels (for [`LocalFlow`], its entries are
/// `(position, flow)`).
pub type PixelPair = ([f64; 2], [f64; 2]);

/// Radius of the neighbourhood of [`LocalFlow`], pixels.
pub const LOCAL_FLOW_RADIUS: f64 = 8.0;

/// Flow pairs (current pixel -> previous pixel, raw) bucketed on a grid for the median flow
/// around a pixel ([`FlowGuess::Local`]).
#[derive(Debug, Clone)]
pub struct LocalFlow {
    radius: f64,
    origin: [f64; 2],
    columns: usize,
    rows: usize,
    /// Start of each cell's entries in `entries` (one more than the cells).
    starts: Vec<usize>,
    /// (position, flow), by cell.
    entries: Vec<PixelPair>,
}

impl LocalFlow {
    /// The pairs (`(current, previous)`; non-finite ones left out) on cells of `radius`
    /// pixels (at least 1).
    pub fn new(pairs: &[PixelPair], radius: f64) -> Self {
        let radius = if radius.is_finite() {
            radius.max(1.0)
        } else {
            1.0
        };
        let finite: Vec<PixelPair> = pairs
            .iter()
            .filter(|(c, p)| c.iter().chain(p).all(|v| v.is_finite()))
            .map(|(c, p)| (*c, [p[0] - c[0], p[1] - c[1]]))
            .collect();
        let origin = finite.iter().fold([f64::INFINITY; 2], |m, (c, _)| {
            [m[0].min(c[0]), m[1].min(c[1])]
        });
        let far = finite.iter().fold([f64::NEG_INFINITY; 2], |m, (c, _)| {
            [m[0].max(c[0]), m[1].max(c[1])]
        });
        let (columns, rows) = if finite.is_empty() {
            (0, 0)
        } else {
            (
                ((far[0] - origin[0]) / radius) as usize + 1,
                ((far[1] - origin[1]) / radius) as usize + 1,
            )
        };
        let mut field = Self {
            radius,
            origin,
            columns,
            rows,
            starts: vec![0; columns * rows + 1],
            entries: Vec::with_capacity(finite.len()),
        };
        let mut cells: Vec<(usize, PixelPair)> = finite
            .into_iter()
            .map(|e| (field.cell(&e.0).unwrap_or(0), e))
            .collect();
        cells.sort_by_key(|(cell, _)| *cell);
        for (cell, _) in &cells {
            field.starts[cell + 1] += 1;
        }
        for k in 1..field.starts.len() {
            field.starts[k] += field.starts[k - 1];
        }
        field.entries = cells.into_iter().map(|(_, e)| e).collect();
        field
    }

    /// The cell of `p`, `None` outside the grid.
    fn cell(&self, p: &[f64; 2]) -> Option<usize> {
        let x = ((p[0] - self.origin[0]) / self.radius).floor();
        let y = ((p[1] - self.origin[1]) / self.radius).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.columns && (y as usize) < self.rows)
            .then(|| y as usize * self.columns + x as usize)
    }

    /// Per-axis median flow of the pairs within the radius of `p`, `None` when there are none.
    pub fn median_flow(&self, p: &[f64; 2]) -> Option<[f64; 2]> {
        if self.columns == 0 || !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let x = ((p[0] - self.origin[0]) / self.radius).floor();
        let y = ((p[1] - self.origin[1]) / self.radius).floor();
        let mut near: Vec<[f64; 2]> = Vec::new();
        for cy in (y - 1.0).max(0.0) as i64..=(y + 1.0).min(self.rows as f64 - 1.0) as i64 {
            for cx in (x - 1.0).max(0.0) as i64..=(x + 1.0).min(self.columns as f64 - 1.0) as i64 {
                let cell = cy as usize * self.columns + cx as usize;
                for (q, flow) in &self.entries[self.starts[cell]..self.starts[cell + 1]] {
                    if (q[0] - p[0]).hypot(q[1] - p[1]) <= self.radius {
                        near.push(*flow);
                    }
                }
            }
        }
        if near.is_empty() {
            return None;
        }
        let mut axis = |a: usize| {
            near.sort_by(|u, v| u[a].total_cmp(&v[a]));
            near[near.len() / 2][a]
        };
        Some([axis(0), axis(1)])
    }
}

/// What the LK of a frame starts from: the previous frame's motion, and with
/// [`FlowGuess::Local`] its static flow around each keypoint.
#[derive(Debug, Clone)]
pub struct FlowGuide {
    /// The global motion (used where there is no local flow).
    pub motion: FlowMotion,
    /// The local flow ([`FlowGuess::Local`]).
    pub local: Option<LocalFlow>,
}

impl FlowGuide {
    /// The guide of `kind` from `pairs` (`(current, previous)` raw pixels, the tracks kept as
    /// static); `None` when the motion is not usable ([`FlowMotion::fit`]).
    /// [`FlowGuess::Sampled`] needs no guide from the previous frame: `None`.
    pub fn fit(pairs: &[PixelPair], kind: FlowGuess) -> Option<Self> {
        if kind == FlowGuess::Sampled {
            return None;
        }
        let motion = FlowMotion::fit(pairs, kind)?;
        let local = (kind == FlowGuess::Local).then(|| LocalFlow::new(pairs, LOCAL_FLOW_RADIUS));
        Some(Self { motion, local })
    }

    /// Where `current` (raw pixels) is guessed to lie in the other image.
    pub fn predict(&self, current: &[f64; 2]) -> [f64; 2] {
        match self.local.as_ref().and_then(|l| l.median_flow(current)) {
            Some(flow) => [current[0] + flow[0], current[1] + flow[1]],
            None => self.motion.predict(current),
        }
    }
}

/// Fewest inliers of a [`FlowMotion`] for it to be used as a guess.
pub const MIN_MOTION_INLIERS: usize = 50;
/// Smallest inlier fraction of a [`FlowMotion`] for it to be used as a guess.
pub const MIN_MOTION_INLIER_FRACTION: f64 = 0.5;
/// Largest RMS inlier residual of a [`FlowMotion`] for it to be used as a guess, pixels: at the
/// top level (a quarter resolution) the guess is then within about half a pixel for most
/// points, inside LK's basin.
pub const MAX_MOTION_RMS: f64 = 2.0;

impl FlowMotion {
    /// Robust fit of `kind` to `pairs` (`(current, previous)` raw pixels); `None` for
    /// [`FlowGuess::Zero`], with fewer than [`MIN_MOTION_INLIERS`] pairs, or when the fit does
    /// not pass [`usable`](Self::usable).
    ///
    /// Translation: the per-axis median flow. Affine: from that translation, three rounds of
    /// least squares on the pairs whose residual is within `max(0.5 px, 3 · 1.4826 · MAD)` of
    /// the current model (the median absolute residual; no random sampling, so nothing to
    /// seed). Inliers and RMS are those of the final threshold.
    pub fn fit(pairs: &[PixelPair], kind: FlowGuess) -> Option<Self> {
        if kind == FlowGuess::Zero || pairs.len() < MIN_MOTION_INLIERS {
            return None;
        }
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let dx = median(pairs.iter().map(|(c, p)| p[0] - c[0]).collect());
        let dy = median(pairs.iter().map(|(c, p)| p[1] - c[1]).collect());
        let mut motion = Self {
            matrix: [[1.0, 0.0, dx], [0.0, 1.0, dy]],
            inliers: 0,
            pairs: pairs.len(),
            rms: f64::INFINITY,
        };
        let rounds = if kind == FlowGuess::Translation { 0 } else { 3 };
        let mut threshold = motion.threshold(pairs);
        for _ in 0..rounds {
            // Normal equations of [x y 1] (centred on the inliers' mean) for both rows.
            let inliers: Vec<&PixelPair> = pairs
                .iter()
                .filter(|(c, p)| motion.residual(c, p) <= threshold)
                .collect();
            if inliers.len() < MIN_MOTION_INLIERS {
                break;
            }
            let count = inliers.len() as f64;
            let mean = inliers.iter().fold([0.0, 0.0], |m, (c, _)| {
                [m[0] + c[0] / count, m[1] + c[1] / count]
            });
            let mut normal = nalgebra::Matrix3::<f64>::zeros();
            let mut right = [nalgebra::Vector3::<f64>::zeros(); 2];
            for (c, p) in &inliers {
                let row = nalgebra::Vector3::new(c[0] - mean[0], c[1] - mean[1], 1.0);
                normal += row * row.transpose();
                right[0] += row * p[0];
                right[1] += row * p[1];
            }
            let Some(inverse) = normal.try_inverse() else {
                break;
            };
            let mut matrix = [[0.0; 3]; 2];
            for (out, r) in matrix.iter_mut().zip(&right) {
                let a = inverse * r;
                // Back from the centred coordinates.
                *out = [a[0], a[1], a[2] - a[0] * mean[0] - a[1] * mean[1]];
            }
            if matrix.iter().flatten().any(|v| !v.is_finite()) {
                break;
            }
            motion.matrix = matrix;
            threshold = motion.threshold(pairs);
        }
        let residuals: Vec<f64> = pairs
            .iter()
            .map(|(c, p)| motion.residual(c, p))
            .filter(|r| *r <= threshold)
            .collect();
        motion.inliers = residuals.len();
        motion.rms = if residuals.is_empty() {
            f64::INFINITY
        } else {
            (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt()
        };
        motion.usable().then_some(motion)
    }

    /// At least [`MIN_MOTION_INLIERS`] inliers, [`MIN_MOTION_INLIER_FRACTION`] of the pairs,
    /// an RMS residual of at most [`MAX_MOTION_RMS`] and finite coefficients.
    pub fn usable(&self) -> bool {
        self.inliers >= MIN_MOTION_INLIERS
            && self.inliers as f64 >= MIN_MOTION_INLIER_FRACTION * self.pairs as f64
            && self.rms <= MAX_MOTION_RMS
            && self.matrix.iter().flatten().all(|v| v.is_finite())
    }

    /// Where `current` (raw pixels) lies in the other image by this motion.
    pub fn predict(&self, current: &[f64; 2]) -> [f64; 2] {
        let [a, b] = &self.matrix;
        [
            a[0] * current[0] + a[1] * current[1] + a[2],
            b[0] * current[0] + b[1] * current[1] + b[2],
        ]
    }

    fn residual(&self, current: &[f64; 2], previous: &[f64; 2]) -> f64 {
        let q = self.predict(current);
        ((q[0] - previous[0]).powi(2) + (q[1] - previous[1]).powi(2)).sqrt()
    }

    /// Inlier threshold of the current model: `max(0.5, 3 · 1.4826 · median residual)`.
    /// (`pairs` is not empty: [`fit`](Self::fit) checked.)
    fn threshold(&self, pairs: &[PixelPair]) -> f64 {
        let mut r: Vec<f64> = pairs.iter().map(|(c, p)| self.residual(c, p)).collect();
        r.sort_by(f64::total_cmp);
        (3.0 * 1.4826 * r[r.len() / 2]).max(0.5)
    }
}

/// The LK pyramid of a grey image ([`lk::LkPyramid`]).
type FlowPyramid = lk::LkPyramid;

/// The optical flow of one frame computed while its features were extracted
/// ([`DynamicFeatureRejector::extract_with_flow`]); hand it to
/// [`DynamicFeatureRejector::reject_rgbd_with_flow`] with the same frame.
#[derive(Debug)]
pub struct FrameFlow {
    pyramid: FlowPyramid,
    raw: Option<RawFlow>,
    lk_time: Duration,
    lk_wait: Duration,
}

/// Short alias for results of this module.
pub type RejectionResult<T> = std::result::Result<T, RejectionError>;

/// Settings of [`DynamicFeatureRejector`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejectorSettings {
    /// The classifier (mode, `eps_std`, fallbacks, RANSAC).
    pub classifier: ClassifierSettings,
    /// LK window side (21).
    pub lk_window: i32,
    /// LK `maxLevel` (2 = three pyramid levels).
    pub lk_max_level: i32,
    /// LK iterations (30).
    pub lk_iterations: i32,
    /// LK epsilon (0.01).
    pub lk_epsilon: f64,
    /// Threads of the LK after extraction (2: the calling thread and one more; the points are
    /// handed out in chunks as threads become free, so a core busy with local mapping takes
    /// fewer; the tracks do not depend on it). 1: the calling thread only.
    pub lk_threads: usize,
    /// Minimum distance of a tracked point to the image border, pixels (>= patch radius + 1).
    pub border: f64,
    /// Half side `r` of the appearance patch (3: 7x7).
    pub patch_radius: i32,
    /// Largest mean absolute difference of the mean-removed patches, grey levels (25).
    pub max_patch_mad: f64,
    /// Largest forward-backward error of a track, pixels (1.0): a keypoint the epipolar test
    /// would reject (off every segmented object and outside unsegmented dynamic boxes) is
    /// tracked back from its partner into the current image (same LK settings); when it does
    /// not land within this distance of the keypoint its flow is no evidence and it is kept
    /// (unknown). Infinite: no backward tracking.
    pub max_forward_backward_error: f64,
    /// Detections below this score are not dynamic regions (0.2, SG-SLAM.md §3).
    pub min_region_score: f32,
    /// Compute the LK flow on a second thread while the features are extracted
    /// ([`DynamicFeatureRejector::extract_with_flow`]) instead of after extraction (false):
    /// the same outcome, a different schedule. Off by default: on the 2-core machine the
    /// second core is the local-mapping thread's, and with [`lk`]'s kernel (3.8 ms a frame)
    /// the serial schedule is the faster one (walking_xyz, 300 frames: frame median 14.9 ms
    /// serial, 20.3 ms overlapped; `examples/ablation.rs --overlap-flow`).
    pub overlap_flow: bool,
    /// Depth segmentation of dynamic boxes in the fused mode
    /// ([`DynamicFeatureRejector::reject_rgbd`] only).
    pub segmentation: SegmentationSettings,
    /// Where the LK of each keypoint starts ([`FlowGuess`], [`track_guided`]): the zero flow;
    /// the position the motion of the previous frame's static tracks predicts in the previous
    /// image (`Translation`, `Affine`, `Local`; [`FlowMotion`]); or (`Sampled`) the position an
    /// affine map fitted to every [`SAMPLE_STRIDE`]-th keypoint of this frame, tracked first
    /// from zero, predicts. A motion is used only when it passes [`FlowMotion::usable`];
    /// otherwise (first frame, after a fallback frame or a reset for the previous-frame
    /// guesses, fewer than `SAMPLE_STRIDE · MIN_MOTION_INLIERS` keypoints for `Sampled`, too
    /// few or too scattered tracks) the frame starts from zero, and so does a keypoint whose
    /// prediction leaves the image ([`RejectionStats::lk_guessed`] says which frames had a
    /// guess). The forward-backward check always starts from zero. In the overlapped schedule
    /// ([`overlap_flow`](Self::overlap_flow)) `Sampled` tracks after the last extraction batch
    /// (only the pyramid overlaps extraction), so that the flow is the serial one.
    ///
    /// Measured (README, *Speed*): the previous frame's flow predicts sg-sim's jittery camera
    /// badly (median guess error 4 px, no fewer Gauss-Newton steps); the frame's own sample
    /// predicts it to 0.3 px, and with the coarse levels skipped
    /// ([`lk_guess_max_level`](Self::lk_guess_max_level) 0) the LK takes about half the steps.
    pub lk_guess: FlowGuess,
    /// LK `maxLevel` of a frame whose LK starts from a guess (0, the default: the full-resolution
    /// level only; 2 = [`lk_max_level`]: the guess
    /// only moves the start, as OpenCV's `OPTFLOW_USE_INITIAL_FLOW`; 1 or 0 skip the coarse
    /// levels, which a good guess makes unnecessary for most tracks). Below `lk_max_level`, a
    /// guessed track that is lost or ends farther than [`MAX_GUESS_DEVIATION`] from its guess
    /// (a moving object, a depth edge) is tracked again from zero with all levels
    /// ([`RejectionStats::lk_retracked`]). At most `lk_max_level`.
    ///
    /// [`lk_max_level`]: Self::lk_max_level
    pub lk_guess_max_level: i32,
}

impl Default for RejectorSettings {
    fn default() -> Self {
        Self {
            classifier: ClassifierSettings::default(),
            lk_window: 21,
            lk_max_level: 2,
            lk_iterations: 30,
            lk_epsilon: 0.01,
            lk_threads: 2,
            border: 5.0,
            patch_radius: 3,
            max_patch_mad: 25.0,
            max_forward_backward_error: 1.0,
            min_region_score: 0.2,
            overlap_flow: false,
            segmentation: SegmentationSettings::default(),
            lk_guess: FlowGuess::Sampled,
            lk_guess_max_level: 0,
        }
    }
}

/// Per-frame statistics of the rejection stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RejectionStats {
    /// Keypoints before rejection.
    pub keypoints_before: usize,
    /// Keypoints kept.
    pub keypoints_after: usize,
    /// Tracks the LK status marked as failed.
    pub lk_failed: usize,
    /// Keypoints the epipolar test rejected whose flow did not come back to them
    /// (forward-backward check): kept, unknown.
    pub forward_backward_failed: usize,
    /// Tracks dropped by the border check.
    pub border_rejected: usize,
    /// Tracks dropped by the appearance check.
    pub appearance_rejected: usize,
    /// Dynamic regions of the frame (after the score threshold).
    pub regions: usize,
    /// Dynamic boxes segmented by depth (fused mode with depth), held ones included.
    pub segmented_regions: usize,
    /// Of which: boxes of the previous frame held because the detector missed them.
    pub held_regions: usize,
    /// Keypoints on a segmented dynamic object (the outline corners included).
    pub on_object: usize,
    /// Of which: corners off the object within
    /// [`SegmentationSettings::outline_radius`] of it.
    pub on_outline: usize,
    /// Flow pairs off the object whose LK window overlaps a segmented object (the flow's
    /// brightness-constancy assumption does not hold): treated as failed flow.
    pub window_overlap: usize,
    /// Inliers of the fundamental matrix (0 when none was fitted).
    pub fundamental_inliers: usize,
    /// Keypoints rejected.
    pub dynamic: usize,
    /// No previous image: everything kept.
    pub no_previous_frame: bool,
    /// `F` could not be fitted: semantic-only fallback for the frame.
    pub fit_fallback: bool,
    /// Too few survivors: everything kept for the frame.
    pub survivor_fallback: bool,
    /// The classifier's own counters (default when the classifier did not run).
    pub classifier: ClassifierStats,
    /// Time of the stage on the calling thread (flow, checks, classification; with
    /// [`DynamicFeatureRejector::extract_with_flow`] the wait for the overlapped flow instead
    /// of the flow itself).
    pub time: Duration,
    /// Of which: LK flow and the border/appearance checks.
    pub flow_time: Duration,
    /// The LK pyramid and the OpenCV LK calls (on the flow thread when overlapped with
    /// extraction: then not part of [`time`](Self::time)).
    pub lk_time: Duration,
    /// Time the caller of [`DynamicFeatureRejector::extract_with_flow`] waited for the flow
    /// thread after extraction had finished (what the overlapped LK added to the frame).
    pub lk_wait: Duration,
    /// The flow was computed alongside extraction ([`DynamicFeatureRejector::extract_with_flow`]).
    pub lk_overlapped: bool,
    /// Of which: the classifier (F by RANSAC, labels) and the forward-backward check.
    pub classify_time: Duration,
    /// Of which: the depth segmentation of the dynamic boxes (support planes, layer, region).
    pub segment_time: Duration,
    /// The forward LK started from the previous frame's motion ([`RejectorSettings::lk_guess`]).
    pub lk_guessed: bool,
    /// Inliers of the motion fitted to this frame's static tracks, the next frame's guess (0
    /// when none was fitted or it was not usable).
    pub motion_inliers: usize,
    /// Median distance of the forward LK's found tracks from their guesses, pixels (`None`
    /// without a guess).
    pub lk_guess_error: Option<f32>,
    /// Tracks of the forward LK.
    pub lk_tracks: usize,
    /// Of which: guessed tracks done again from zero with all levels
    /// ([`MAX_GUESS_DEVIATION`]; their steps count both runs).
    pub lk_retracked: usize,
    /// Gauss-Newton steps of the forward LK per pyramid level (level 0 first), summed over
    /// the tracks.
    pub lk_steps: [usize; lk::STEP_LEVELS],
}

impl RejectionStats {
    /// True when a fallback kept more than the full rule would have.
    pub fn any_fallback(&self) -> bool {
        self.no_previous_frame || self.fit_fallback || self.survivor_fallback
    }
}

/// The result of one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RejectionOutcome {
    /// One flag per input keypoint: true = keep (pass to `Features::retain_flagged`).
    pub keep: Vec<bool>,
    /// The classifier's labels (all `Static` when it did not run).
    pub labels: Vec<FeatureLabel>,
    /// Epipolar distance of each keypoint's flow partner in undistorted pixels (`None` when
    /// the flow failed or no `F` was fitted).
    pub distances: Vec<Option<f64>>,
    /// Where each keypoint was tracked to in the previous image, raw pixels (`None` when the
    /// flow failed its status, border or appearance check, or did not run).
    pub previous_points: Vec<Option<Point2<f64>>>,
    /// Depth-segmentation layer of each keypoint (empty when the segmentation did not run).
    pub layers: Vec<PointLayer>,
    /// The frame's dynamic regions in raw pixels (for drawing).
    pub regions: Vec<WeightedRegion>,
    /// Statistics.
    pub stats: RejectionStats,
}

impl RejectionOutcome {
    /// The previous-image positions of the kept keypoints, index-aligned with the features
    /// after `Features::retain_flagged(&self.keep)`: the flow
    /// [`Tracker::track_features_with_flow`] takes.
    pub fn kept_previous_points(&self) -> Vec<Option<Point2<f64>>> {
        self.previous_points
            .iter()
            .zip(&self.keep)
            .filter(|(_, keep)| **keep)
            .map(|(p, _)| *p)
            .collect()
    }

    /// Every one of `n` keypoints kept, nothing computed (mode off, first frame).
    fn keep_all(n: usize) -> Self {
        Self {
            keep: vec![true; n],
            labels: vec![FeatureLabel::Static; n],
            distances: vec![None; n],
            previous_points: vec![None; n],
            ..Self::default()
        }
    }
}

/// The SG-SLAM rejection stage with its state (see the [module docs](self)).
#[derive(Debug)]
pub struct DynamicFeatureRejector {
    settings: RejectorSettings,
    camera: PinholeCamera,
    previous_grey: Option<GrayImage>,
    /// LK pyramid of `previous_grey` (built when it was the current frame).
    previous_pyramid: Option<FlowPyramid>,
    /// The pyramid before the previous one, its buffers reused for the next frame's.
    spare_pyramid: Option<FlowPyramid>,
    previous_dynamic_boxes: Vec<BoundingBox>,
    /// Dynamic regions of recent frames with the frames since they were last detected.
    held_dynamic: Vec<(WeightedRegion, u32)>,
    /// The depth segmentation of the previous frame's dynamic objects.
    previous_models: Vec<ForegroundModel>,
    /// Motion of the previous frame's static tracks, the guess of this frame's LK.
    previous_motion: Option<FlowGuide>,
}

impl DynamicFeatureRejector {
    /// A rejector for images of `camera`; errors on out-of-range settings.
    pub fn new(settings: RejectorSettings, camera: PinholeCamera) -> RejectionResult<Self> {
        let check = |ok: bool, name: &'static str, reason: &str| {
            if ok {
                Ok(())
            } else {
                Err(RejectionError::InvalidParameter {
                    name,
                    reason: reason.to_string(),
                })
            }
        };
        check(
            settings.lk_window >= 3 && settings.lk_window % 2 == 1,
            "lk_window",
            "must be odd and >= 3",
        )?;
        check(settings.lk_max_level >= 0, "lk_max_level", "must be >= 0")?;
        check(
            (0..=settings.lk_max_level).contains(&settings.lk_guess_max_level),
            "lk_guess_max_level",
            "must be in 0..=lk_max_level",
        )?;
        check(settings.lk_iterations >= 1, "lk_iterations", "must be >= 1")?;
        check(settings.lk_threads >= 1, "lk_threads", "must be >= 1")?;
        check(
            settings.lk_epsilon.is_finite() && settings.lk_epsilon > 0.0,
            "lk_epsilon",
            "must be finite and > 0",
        )?;
        check(settings.patch_radius >= 0, "patch_radius", "must be >= 0")?;
        check(
            settings.border.is_finite() && settings.border > f64::from(settings.patch_radius),
            "border",
            "must be finite and larger than patch_radius",
        )?;
        check(
            settings.max_patch_mad.is_finite() && settings.max_patch_mad >= 0.0,
            "max_patch_mad",
            "must be finite and >= 0",
        )?;
        check(
            settings.max_forward_backward_error > 0.0,
            "max_forward_backward_error",
            "must be > 0 (infinite: no check)",
        )?;
        Ok(Self {
            settings,
            camera,
            previous_grey: None,
            previous_pyramid: None,
            spare_pyramid: None,
            previous_dynamic_boxes: Vec::new(),
            held_dynamic: Vec::new(),
            previous_models: Vec::new(),
            previous_motion: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &RejectorSettings {
        &self.settings
    }

    /// The rejection mode.
    pub fn mode(&self) -> RejectionMode {
        self.settings.classifier.mode
    }

    /// Forgets the previous frame (e.g. after a sequence cut).
    pub fn reset(&mut self) {
        self.previous_grey = None;
        self.previous_pyramid = None;
        self.previous_dynamic_boxes.clear();
        self.held_dynamic.clear();
        self.previous_models.clear();
        self.previous_motion = None;
    }

    /// Rejects the dynamic keypoints of `grey` (raw pixel keypoints) given the frame's own
    /// detections and the detector's class table; then remembers `grey` and the frame's
    /// dynamic boxes for the next frame. Never panics; errors only when OpenCV fails.
    pub fn reject(
        &mut self,
        grey: &GrayImage,
        keypoints: &[KeyPoint],
        detections: &[Detection],
        classes: &ClassTable,
    ) -> RejectionResult<RejectionOutcome> {
        self.reject_impl(grey, None, keypoints, detections, classes, None)
    }

    /// [`reject`](Self::reject) with the frame's depth image (raw units, `metres = raw /
    /// depth_factor`): in the fused mode the dynamic boxes are segmented by depth
    /// ([`segment`]) so that keypoints on the object are rejected whatever their epipolar
    /// distance and background keypoints inside the box get the plain geometric test
    /// ([`sg_geometry::classify_dynamic_features_layered`]). A depth image of another size than
    /// `grey` is not used (the plain rule applies). Never panics.
    pub fn reject_rgbd(
        &mut self,
        grey: &GrayImage,
        depth: &DepthImage,
        depth_factor: f64,
        keypoints: &[KeyPoint],
        detections: &[Detection],
        classes: &ClassTable,
    ) -> RejectionResult<RejectionOutcome> {
        let depth = (depth.width() == grey.width()
            && depth.height() == grey.height()
            && depth_factor.is_finite()
            && depth_factor > 0.0)
            .then_some((depth, depth_factor));
        self.reject_impl(grey, depth, keypoints, detections, classes, None)
    }

    /// [`reject_rgbd`](Self::reject_rgbd) with the flow that
    /// [`extract_with_flow`](Self::extract_with_flow) computed for the same `grey` and
    /// `keypoints` (a flow of another size or for another number of keypoints is recomputed,
    /// so the outcome is always that of `reject_rgbd`). Never panics.
    #[allow(clippy::too_many_arguments)]
    pub fn reject_rgbd_with_flow(
        &mut self,
        grey: &GrayImage,
        depth: &DepthImage,
        depth_factor: f64,
        keypoints: &[KeyPoint],
        detections: &[Detection],
        classes: &ClassTable,
        flow: Option<FrameFlow>,
    ) -> RejectionResult<RejectionOutcome> {
        let depth = (depth.width() == grey.width()
            && depth.height() == grey.height()
            && depth_factor.is_finite()
            && depth_factor > 0.0)
            .then_some((depth, depth_factor));
        self.reject_impl(grey, depth, keypoints, detections, classes, flow)
    }

    /// Extracts `grey`'s features with `tracker` while a second thread builds the LK pyramid
    /// and tracks each batch of keypoints into the previous image as soon as the extractor
    /// hands it over ([`Tracker::extract_streaming`]: ORB gives one batch per pyramid level,
    /// before describing it). The LK work is the same as in [`reject`](Self::reject) (same
    /// pyramids, per-point results do not depend on the batch), so
    /// [`reject_rgbd_with_flow`](Self::reject_rgbd_with_flow) with the returned flow gives
    /// exactly the outcome of [`reject_rgbd`](Self::reject_rgbd); only the frame's wall time
    /// changes. Mode `off`, or [`RejectorSettings::overlap_flow`] false, extracts alone and
    /// returns no flow (the rejection computes it). If the flow thread fails, the flow is
    /// `None` (logged) and the rejection computes it itself.
    pub fn extract_with_flow(
        &mut self,
        tracker: &mut Tracker,
        grey: &GrayImage,
    ) -> RejectionResult<(Features, Option<FrameFlow>)> {
        if self.mode() == RejectionMode::Off || !self.settings.overlap_flow {
            return Ok((tracker.extract(grey)?, None));
        }
        let previous = self
            .previous_pyramid
            .take()
            .filter(|p| p.width() == grey.width() && p.height() == grey.height());
        let spare = self.spare_pyramid.take();
        let settings = self.settings;
        let motion = self.previous_motion.clone();
        let (extracted, joined, lk_wait) = std::thread::scope(|scope| {
            let (sender, receiver) = crossbeam_channel::unbounded::<Vec<[f32; 2]>>();
            let worker = scope.spawn(move || {
                let start = Instant::now();
                let pyramid = flow_pyramid(&settings, grey, spare);
                let raw = previous.as_ref().map(|prev| {
                    let mut raw = RawFlow::default();
                    if settings.lk_guess == FlowGuess::Sampled {
                        // The sample is drawn from all keypoints: tracked once they are all
                        // in, so that the flow is the serial schedule's.
                        let all: Vec<[f32; 2]> = receiver.iter().flatten().collect();
                        lk_batch(
                            &settings,
                            &pyramid,
                            prev,
                            &all,
                            None,
                            &mut raw,
                            settings.lk_threads,
                        );
                    } else {
                        for batch in receiver.iter() {
                            lk_batch(
                                &settings,
                                &pyramid,
                                prev,
                                &batch,
                                motion.as_ref(),
                                &mut raw,
                                1,
                            );
                        }
                    }
                    raw
                });
                (pyramid, raw, start.elapsed(), previous)
            });
            let extracted = tracker.extract_streaming(grey, &mut |positions| {
                // A send fails only when the flow thread panicked (reported below).
                let _ = sender.send(positions.iter().map(|p| [p.x as f32, p.y as f32]).collect());
            });
            drop(sender);
            let wait = Instant::now();
            let joined = worker.join();
            (extracted, joined, wait.elapsed())
        });
        let features = extracted?;
        let flow = match joined {
            Ok((pyramid, raw, lk_time, previous)) => {
                self.previous_pyramid = previous;
                Some(FrameFlow {
                    pyramid,
                    raw,
                    lk_time,
                    lk_wait,
                })
            }
            Err(_) => {
                tracing::warn!(
                    "the optical-flow thread panicked; computing the flow after extraction"
                );
                None
            }
        };
        Ok((features, flow))
    }

    fn reject_impl(
        &mut self,
        grey: &GrayImage,
        depth: Option<(&DepthImage, f64)>,
        keypoints: &[KeyPoint],
        detections: &[Detection],
        classes: &ClassTable,
        flow: Option<FrameFlow>,
    ) -> RejectionResult<RejectionOutcome> {
        let start = Instant::now();
        let n = keypoints.len();
        let mode = self.settings.classifier.mode;
        let (regions, dynamic_flags, mut dynamic_boxes) = self.regions(detections, classes, mode);
        let mut stats = RejectionStats {
            keypoints_before: n,
            regions: regions.len(),
            ..Default::default()
        };
        let same_size = self
            .previous_grey
            .as_ref()
            .is_some_and(|p| p.width() == grey.width() && p.height() == grey.height())
            && self
                .previous_pyramid
                .as_ref()
                .is_some_and(|p| p.width() == grey.width() && p.height() == grey.height());
        // The current frame's pyramid: from the overlapped flow, else built here (it is the
        // next frame's previous pyramid).
        let (flow_pyramid_given, mut raw_given) = match flow {
            Some(f) if f.pyramid.width() == grey.width() && f.pyramid.height() == grey.height() => {
                stats.lk_time = f.lk_time;
                stats.lk_wait = f.lk_wait;
                let raw = f
                    .raw
                    .filter(|r| r.tracked.len() == n && r.status.len() == n);
                stats.lk_overlapped = raw.is_some();
                (Some(f.pyramid), raw)
            }
            _ => (None, None),
        };
        let current_pyramid = match (mode, flow_pyramid_given) {
            (RejectionMode::Off, _) => None,
            (_, Some(p)) => Some(p),
            (_, None) => {
                let lk_start = Instant::now();
                let p = flow_pyramid(&self.settings, grey, self.spare_pyramid.take());
                stats.lk_time += lk_start.elapsed();
                Some(p)
            }
        };
        let mut outcome = if mode == RejectionMode::Off || n == 0 {
            self.previous_models.clear();
            self.previous_motion = None;
            RejectionOutcome::keep_all(n)
        } else if !same_size {
            stats.no_previous_frame = true;
            self.previous_models.clear();
            self.previous_motion = None;
            RejectionOutcome::keep_all(n)
        } else {
            let flow_start = Instant::now();
            let mut raw = match (raw_given.take(), &current_pyramid, &self.previous_pyramid) {
                (Some(raw), _, _) => Some(raw),
                (None, Some(current), Some(previous)) => {
                    let lk_start = Instant::now();
                    let mut raw = RawFlow::default();
                    let positions: Vec<[f32; 2]> =
                        keypoints.iter().map(|k| [k.x as f32, k.y as f32]).collect();
                    lk_batch(
                        &self.settings,
                        current,
                        previous,
                        &positions,
                        self.previous_motion.as_ref(),
                        &mut raw,
                        self.settings.lk_threads,
                    );
                    stats.lk_time += lk_start.elapsed();
                    Some(raw)
                }
                _ => None,
            };
            if let Some(raw) = &mut raw {
                if !raw.guess_errors.is_empty() {
                    let middle = raw.guess_errors.len() / 2;
                    raw.guess_errors
                        .select_nth_unstable_by(middle, f32::total_cmp);
                    stats.lk_guess_error = Some(raw.guess_errors[middle]);
                }
                stats.lk_guessed = raw.guessed;
                stats.lk_retracked = raw.retracked;
                stats.lk_tracks = raw.tracked.len();
                stats.lk_steps = raw.steps;
            }
            let previous = self.previous_grey.as_ref().map(|p| p as &GrayImage);
            let (mut pairs, previous_points) = match (previous, raw) {
                (Some(previous), Some(raw)) => {
                    self.flow_pairs(grey, previous, keypoints, &raw, &mut stats)
                }
                _ => (Vec::new(), vec![None; n]),
            };
            let undistorted_regions: Vec<WeightedRegion> = regions
                .iter()
                .map(|r| WeightedRegion {
                    bbox: undistort_box(&self.camera, &r.bbox),
                    weight: r.weight,
                })
                .collect();
            let undistorted_previous: Vec<BoundingBox> = self
                .previous_dynamic_boxes
                .iter()
                .map(|b| undistort_box(&self.camera, b))
                .collect();
            stats.flow_time = flow_start.elapsed();
            let segment_start = Instant::now();
            let layers = match depth {
                Some((depth, factor))
                    if mode == RejectionMode::Fused && self.settings.segmentation.enabled =>
                {
                    let (mut layers, held_boxes, unreliable) = self.layers(
                        keypoints,
                        &previous_points,
                        &regions,
                        &dynamic_flags,
                        depth,
                        factor,
                        &mut stats,
                    );
                    // Flow whose window straddles an object (in either image) is no evidence
                    // either way: not used for F, and the keypoint is not rejected for lacking
                    // a flow (it is off every object; the classifier's rule for failed flow
                    // inside a region would reject it).
                    for ((pair, bad), layer) in pairs.iter_mut().zip(&unreliable).zip(&mut layers) {
                        if *bad {
                            if pair.valid {
                                pair.valid = false;
                                stats.window_overlap += 1;
                            }
                            *layer = PointLayer::OffObject { weight: None };
                        }
                    }
                    // Likewise a keypoint without flow in the region of a static class (a chair's
                    // box, outside every dynamic box): its weight scales epipolar evidence, and
                    // there is none.
                    for (i, layer) in layers.iter_mut().enumerate() {
                        let p = Point2::new(keypoints[i].x, keypoints[i].y);
                        if *layer == PointLayer::Box
                            && !pairs[i].valid
                            && !regions
                                .iter()
                                .zip(&dynamic_flags)
                                .any(|(r, &dynamic)| dynamic && r.bbox.contains(&p))
                        {
                            *layer = PointLayer::OffObject { weight: None };
                        }
                    }
                    dynamic_boxes.extend(held_boxes);
                    layers
                }
                _ => {
                    self.previous_models.clear();
                    Vec::new()
                }
            };
            stats.segment_time = segment_start.elapsed();
            let classify_start = Instant::now();
            let classification = classify_dynamic_features_layered(
                &pairs,
                &undistorted_regions,
                &undistorted_previous,
                &layers,
                &self.settings.classifier,
            );
            stats.classify_time = classify_start.elapsed();
            stats.fundamental_inliers = if classification.fundamental.is_some() {
                classification.stats.fit_inliers
            } else {
                0
            };
            stats.fit_fallback = matches!(mode, RejectionMode::Geometric | RejectionMode::Fused)
                && classification.stats.fit_failure.is_some();
            stats.survivor_fallback = classification.stats.kept_all_too_few_survivors;
            stats.classifier = classification.stats.clone();
            let mut labels = classification.labels;
            // Forward-backward check of the keypoints the epipolar test rejects (off every
            // object and not in an unsegmented dynamic box, where a missing flow would reject
            // them anyway): tracked back from the previous image, a flow that does not return
            // to its keypoint locked onto a repeated texture or an occluding edge and is no
            // evidence of motion (the keypoint is kept, unknown).
            if let (Some(current), Some(previous)) = (&current_pyramid, &self.previous_pyramid) {
                let fb_start = Instant::now();
                let in_dynamic_box = |i: usize| {
                    let p = Point2::new(keypoints[i].x, keypoints[i].y);
                    regions
                        .iter()
                        .zip(&dynamic_flags)
                        .any(|(r, &dynamic)| dynamic && r.bbox.contains(&p))
                };
                let candidates: Vec<usize> = (0..n)
                    .filter(|&i| {
                        labels[i] == FeatureLabel::Dynamic
                            && pairs[i].valid
                            && match layers.get(i) {
                                Some(PointLayer::OnObject) => false,
                                Some(PointLayer::OffObject { .. }) => true,
                                Some(PointLayer::Box) | None => !in_dynamic_box(i),
                            }
                    })
                    .collect();
                let returned = backward_check(
                    &self.settings,
                    current,
                    previous,
                    &candidates
                        .iter()
                        .filter_map(|&i| {
                            let p = previous_points[i]?;
                            let k = &keypoints[i];
                            Some((
                                Point2f::new(p.x as f32, p.y as f32),
                                Point2f::new(k.x as f32, k.y as f32),
                            ))
                        })
                        .collect::<Vec<_>>(),
                );
                let with_partner: Vec<usize> = candidates
                    .into_iter()
                    .filter(|&i| previous_points[i].is_some())
                    .collect();
                for (&i, ok) in with_partner.iter().zip(returned) {
                    if !ok {
                        labels[i] = FeatureLabel::Unknown;
                        stats.forward_backward_failed += 1;
                    }
                }
                stats.classify_time += fb_start.elapsed();
            }
            // The motion of the tracks kept as static (flow valid, not straddling an object):
            // the next frame's guess.
            let static_pairs: Vec<PixelPair> = (0..n)
                .filter(|&i| labels[i] == FeatureLabel::Static && pairs[i].valid)
                .filter_map(|i| {
                    let p = previous_points[i]?;
                    Some(([keypoints[i].x, keypoints[i].y], [p.x, p.y]))
                })
                .collect();
            self.previous_motion = FlowGuide::fit(&static_pairs, self.settings.lk_guess);
            stats.motion_inliers = self
                .previous_motion
                .as_ref()
                .map_or(0, |m| m.motion.inliers);
            RejectionOutcome {
                keep: labels.iter().map(|l| *l != FeatureLabel::Dynamic).collect(),
                labels,
                distances: classification.distances,
                previous_points,
                layers,
                regions: Vec::new(),
                stats: RejectionStats::default(),
            }
        };
        outcome.regions = regions;
        stats.keypoints_before = n;
        stats.keypoints_after = outcome.keep.iter().filter(|&&k| k).count();
        stats.dynamic = n - stats.keypoints_after;
        if mode != RejectionMode::Off {
            self.previous_grey = Some(grey.clone());
            self.spare_pyramid = std::mem::replace(&mut self.previous_pyramid, current_pyramid);
        }
        self.previous_dynamic_boxes = dynamic_boxes;
        stats.time = start.elapsed() + stats.lk_wait;
        outcome.stats = stats;
        Ok(outcome)
    }

    /// The per-keypoint layers of the depth segmentation of the dynamic regions (current and
    /// held), the held boxes used, and per keypoint whether its flow window overlaps an
    /// object it is not on; updates the held list for the next frame.
    #[allow(clippy::too_many_arguments)]
    fn layers(
        &mut self,
        keypoints: &[KeyPoint],
        previous_points: &[Option<Point2<f64>>],
        regions: &[WeightedRegion],
        dynamic_flags: &[bool],
        depth: &DepthImage,
        depth_factor: f64,
        stats: &mut RejectionStats,
    ) -> (Vec<PointLayer>, Vec<BoundingBox>, Vec<bool>) {
        let seg = self.settings.segmentation;
        let window_radius = f64::from(self.settings.lk_window / 2);
        let current: Vec<WeightedRegion> = regions
            .iter()
            .zip(dynamic_flags)
            .filter(|(_, &d)| d)
            .map(|(r, _)| *r)
            .collect();
        // Previous dynamic regions the detector missed in this frame, moved with their
        // object's flow.
        let held: Vec<(WeightedRegion, u32)> = self
            .held_dynamic
            .iter()
            .filter(|(_, age)| *age < seg.hold_frames)
            .map(|(r, age)| {
                let bbox = carry::carried_box(
                    &r.bbox,
                    keypoints,
                    previous_points,
                    &self.previous_models,
                    f64::from(seg.stride),
                );
                (WeightedRegion { bbox, ..*r }, age + 1)
            })
            .filter(|(r, _)| {
                !current
                    .iter()
                    .any(|c| iou(&dilate(&c.bbox, seg.margin), &dilate(&r.bbox, seg.margin)) > 0.3)
            })
            .collect();
        let mut models = Vec::new();
        // Every dynamic box (current and held, dilated): the support-plane ring of one object
        // leaves the others out.
        let all_boxes: Vec<BoundingBox> = current
            .iter()
            .map(|r| dilate(&r.bbox, seg.margin))
            .chain(held.iter().map(|(r, _)| dilate(&r.bbox, seg.margin)))
            .collect();
        let estimate = |index: usize| {
            let others: Vec<BoundingBox> = all_boxes
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != index)
                .map(|(_, b)| *b)
                .collect();
            ForegroundModel::estimate_excluding(
                &all_boxes[index],
                &others,
                depth,
                depth_factor,
                &seg,
            )
        };
        // Current regions that were segmented: their off-object points get the plain test.
        let mut segmented: Vec<BoundingBox> = Vec::new();
        for (index, r) in current.iter().enumerate() {
            if let Some(m) = estimate(index) {
                models.push(m);
                segmented.push(r.bbox);
            }
        }
        let mut held_boxes = Vec::new();
        for (index, (r, _)) in held.iter().enumerate() {
            if let Some(m) = estimate(current.len() + index) {
                models.push(m);
                held_boxes.push(r.bbox);
                stats.held_regions += 1;
            }
        }
        stats.segmented_regions = models.len();
        // Unsegmented regions keep their weights (chairs, dynamic boxes without depth).
        let others: Vec<WeightedRegion> = regions
            .iter()
            .filter(|r| !segmented.iter().any(|b| b == &r.bbox))
            .copied()
            .collect();
        // The LK window of the keypoint overlaps an object in the current image, or that of its
        // partner an object of the previous image (a background point the object uncovered).
        let unreliable: Vec<bool> = keypoints
            .iter()
            .enumerate()
            .map(|(i, k)| {
                models
                    .iter()
                    .any(|m| m.overlaps_window(k.x, k.y, window_radius))
                    || previous_points.get(i).copied().flatten().is_some_and(|p| {
                        self.previous_models
                            .iter()
                            .any(|m| m.overlaps_window(p.x, p.y, window_radius))
                    })
            })
            .collect();
        let layers: Vec<PointLayer> = keypoints
            .iter()
            .map(|k| {
                let z = depth
                    .get(k.x.round() as i64, k.y.round() as i64)
                    .filter(|&raw| raw > 0)
                    .map(|raw| f64::from(raw) / depth_factor);
                // Without depth a keypoint in a segmented box is not known to be on the object
                // (depth holes lie at the object's outline): it gets the off-object test.
                if z.is_some_and(|z| models.iter().any(|m| m.contains(k.x, k.y, z))) {
                    stats.on_object += 1;
                    return PointLayer::OnObject;
                }
                // A corner on the object's outline: FAST's circle around it reaches the object,
                // so the corner moves with the object's silhouette.
                let r = seg.outline_radius;
                if r > 0.0 {
                    let d = (r / std::f64::consts::SQRT_2).round();
                    let on_outline = [
                        (r, 0.0),
                        (-r, 0.0),
                        (0.0, r),
                        (0.0, -r),
                        (d, d),
                        (-d, d),
                        (d, -d),
                        (-d, -d),
                    ]
                    .iter()
                    .any(|&(dx, dy)| {
                        let (x, y) = (k.x + dx, k.y + dy);
                        depth
                            .get(x.round() as i64, y.round() as i64)
                            .filter(|&raw| raw > 0)
                            .map(|raw| f64::from(raw) / depth_factor)
                            .is_some_and(|zz| models.iter().any(|m| m.contains(x, y, zz)))
                    });
                    if on_outline {
                        stats.on_object += 1;
                        stats.on_outline += 1;
                        return PointLayer::OnObject;
                    }
                }
                let p = Point2::new(k.x, k.y);
                if segmented.iter().any(|b| b.contains(&p)) {
                    let weight = others
                        .iter()
                        .filter(|r| r.bbox.contains(&p))
                        .map(|r| r.weight)
                        .fold(None, |acc: Option<f64>, w| {
                            Some(acc.map_or(w, |a| a.max(w)))
                        });
                    PointLayer::OffObject { weight }
                } else {
                    PointLayer::Box
                }
            })
            .collect();
        self.held_dynamic = current
            .iter()
            .map(|r| (*r, 0))
            .chain(
                held.into_iter()
                    .filter(|(r, _)| held_boxes.contains(&r.bbox)),
            )
            .collect();
        let unreliable = unreliable
            .into_iter()
            .zip(&layers)
            .map(|(overlap, layer)| overlap && *layer != PointLayer::OnObject)
            .collect();
        self.previous_models = models;
        (layers, held_boxes, unreliable)
    }

    /// Weighted regions (classes that are dynamic or have a weight above 1; only dynamic ones
    /// in the semantic mode) with a flag per region telling whether its class is dynamic, and
    /// the dynamic boxes to exclude in the next frame, raw pixels.
    fn regions(
        &self,
        detections: &[Detection],
        classes: &ClassTable,
        mode: RejectionMode,
    ) -> (Vec<WeightedRegion>, Vec<bool>, Vec<BoundingBox>) {
        let mut regions = Vec::new();
        let mut dynamic_flags = Vec::new();
        let mut dynamic_boxes = Vec::new();
        for d in detections {
            if !d.bbox.is_finite() || d.score < self.settings.min_region_score {
                continue;
            }
            let bbox = BoundingBox::from_xywh(d.bbox.x, d.bbox.y, d.bbox.width, d.bbox.height);
            let dynamic = classes.is_dynamic(d.class_id);
            let weight = classes.dynamic_weight(d.class_id);
            if dynamic {
                dynamic_boxes.push(bbox);
            }
            let is_region = match mode {
                RejectionMode::Semantic => dynamic,
                _ => dynamic || weight > 1.0,
            };
            if is_region && weight.is_finite() && weight > 0.0 {
                regions.push(WeightedRegion { bbox, weight });
                dynamic_flags.push(dynamic);
            }
        }
        (regions, dynamic_flags, dynamic_boxes)
    }

    /// The LK result of the current keypoints into the previous image, with status, border
    /// and appearance checks; pairs in undistorted pixels.
    fn flow_pairs(
        &self,
        grey: &GrayImage,
        previous: &GrayImage,
        keypoints: &[KeyPoint],
        raw: &RawFlow,
        stats: &mut RejectionStats,
    ) -> (Vec<FlowPair>, TrackedPoints) {
        let tracked = &raw.tracked;
        let status = &raw.status;
        let width = f64::from(grey.width());
        let height = f64::from(grey.height());
        let border = self.settings.border;
        let mut pairs = Vec::with_capacity(keypoints.len());
        let mut previous_points = Vec::with_capacity(keypoints.len());
        for (i, k) in keypoints.iter().enumerate() {
            let current = Point2::new(k.x, k.y);
            let (prev, ok) = match (tracked.get(i), status.get(i)) {
                (Some(p), Some(s)) => (Point2::new(f64::from(p.x), f64::from(p.y)), *s != 0),
                _ => (Point2::new(f64::NAN, f64::NAN), false),
            };
            let mut valid = ok && prev.x.is_finite() && prev.y.is_finite();
            if !valid {
                stats.lk_failed += 1;
            } else if prev.x < border
                || prev.y < border
                || prev.x > width - 1.0 - border
                || prev.y > height - 1.0 - border
                || current.x < border
                || current.y < border
                || current.x > width - 1.0 - border
                || current.y > height - 1.0 - border
            {
                valid = false;
                stats.border_rejected += 1;
            } else if patch_mad(grey, &current, previous, &prev, self.settings.patch_radius)
                .is_none_or(|mad| mad > self.settings.max_patch_mad)
            {
                valid = false;
                stats.appearance_rejected += 1;
            }
            previous_points.push(valid.then_some(prev));
            pairs.push(FlowPair {
                current: self.camera.undistort_pixel(&current),
                previous: if valid {
                    self.camera.undistort_pixel(&prev)
                } else {
                    prev
                },
                valid,
            });
        }
        (pairs, previous_points)
    }
}

/// The LK parameters of `settings` ([`lk::LkSettings`], OpenCV's minimum eigenvalue 1e-4).
fn lk_settings(settings: &RejectorSettings) -> lk::LkSettings {
    lk::LkSettings {
        window: settings.lk_window.max(3) as usize,
        max_level: settings.lk_max_level.max(0) as usize,
        iterations: settings.lk_iterations.max(1) as usize,
        epsilon: settings.lk_epsilon as f32,
        min_eigen_threshold: 1e-4,
    }
}

/// The LK pyramid of `grey` (window and levels of `settings`), in `spare`'s buffers if given.
fn flow_pyramid(
    settings: &RejectorSettings,
    grey: &GrayImage,
    spare: Option<FlowPyramid>,
) -> FlowPyramid {
    let settings = lk_settings(settings);
    match spare {
        Some(mut pyramid) => {
            pyramid.rebuild(grey, &settings);
            pyramid
        }
        None => lk::LkPyramid::build(grey, &settings),
    }
}

/// The result of [`track_guided`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GuidedTracks {
    /// One track per point, in order.
    pub tracks: Vec<lk::LkTrack>,
    /// The guess each track started from (NaN: from the point itself), empty without a guess.
    pub guesses: Vec<[f32; 2]>,
    /// A guess was used (a guide given, or a usable map from the sample).
    pub guessed: bool,
    /// Guessed tracks done again from zero with all levels ([`MAX_GUESS_DEVIATION`]).
    pub retracked: usize,
}

/// The rejection stage's LK of `points` (current image, raw pixels) into the previous image
/// with `settings`' [`lk_guess`](RejectorSettings::lk_guess): from the positions `motion`
/// predicts when given (a prediction outside the image: from the point itself), or with
/// [`FlowGuess::Sampled`] from the affine map of a sample tracked first; with
/// [`lk_guess_max_level`](RejectorSettings::lk_guess_max_level) levels, tracks lost or
/// ending farther than [`MAX_GUESS_DEVIATION`] from their guess redone from zero. On
/// `threads` threads ([`lk::track_parallel_from`]; the sample and the redone tracks, small
/// calls, on the calling thread); the result does not depend on them.
pub fn track_guided(
    settings: &RejectorSettings,
    current: &lk::LkPyramid,
    previous: &lk::LkPyramid,
    points: &[[f32; 2]],
    motion: Option<&FlowGuide>,
    threads: usize,
) -> GuidedTracks {
    let mut out = GuidedTracks::default();
    let lk_settings = lk_settings(settings);
    let mut guessed_at = Vec::new();
    let sampled;
    let motion = if settings.lk_guess == FlowGuess::Sampled && points.len() >= SAMPLE_STRIDE {
        // The sample first, from zero with all levels; its tracks are final.
        let sample: Vec<[f32; 2]> = points.iter().step_by(SAMPLE_STRIDE).copied().collect();
        // On this thread: a second thread per small call costs more than it saves on a busy
        // machine (the scope waits until the helper has been scheduled).
        let sample_tracks = lk::track(&lk_settings, current, previous, &sample);
        let pairs: Vec<PixelPair> = sample
            .iter()
            .zip(&sample_tracks)
            .filter(|(_, t)| t.found)
            .map(|(p, t)| {
                (
                    [f64::from(p[0]), f64::from(p[1])],
                    [f64::from(t.position[0]), f64::from(t.position[1])],
                )
            })
            .collect();
        sampled = Some((sample_tracks, FlowGuide::fit(&pairs, FlowGuess::Affine)));
        sampled.as_ref().and_then(|(_, guide)| guide.as_ref())
    } else {
        sampled = None;
        motion
    };
    let tracks = match motion {
        Some(motion) => {
            let (width, height) = (
                f64::from(previous.width()) - 1.0,
                f64::from(previous.height()) - 1.0,
            );
            let in_sample = |k: usize| sampled.is_some() && k % SAMPLE_STRIDE == 0;
            let guesses: Vec<[f32; 2]> = points
                .iter()
                .enumerate()
                .filter(|(k, _)| !in_sample(*k))
                .map(|(_, p)| {
                    let q = motion.predict(&[f64::from(p[0]), f64::from(p[1])]);
                    if q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= width && q[1] <= height {
                        [q[0] as f32, q[1] as f32]
                    } else {
                        [f32::NAN, f32::NAN]
                    }
                })
                .collect();
            let rest: Vec<[f32; 2]> = points
                .iter()
                .enumerate()
                .filter(|(k, _)| !in_sample(*k))
                .map(|(_, p)| *p)
                .collect();
            out.guessed = true;
            guessed_at.clone_from(&guesses);
            let guessed_settings = lk::LkSettings {
                max_level: lk_settings
                    .max_level
                    .min(settings.lk_guess_max_level.max(0) as usize),
                ..lk_settings
            };
            let mut rest_tracks = lk::track_parallel_from(
                &guessed_settings,
                current,
                previous,
                &rest,
                &guesses,
                threads,
            );
            // With levels skipped, a track that was lost or ended far from its guess (the
            // guess was poor: a moving object, a depth edge) is tracked again from zero with
            // all levels.
            if guessed_settings.max_level < lk_settings.max_level {
                let redo: Vec<usize> = rest_tracks
                    .iter()
                    .zip(&guesses)
                    .enumerate()
                    .filter(|(_, (t, g))| {
                        g[0].is_finite()
                            && (!t.found
                                || (t.position[0] - g[0]).hypot(t.position[1] - g[1])
                                    > MAX_GUESS_DEVIATION)
                    })
                    .map(|(k, _)| k)
                    .collect();
                let again: Vec<[f32; 2]> = redo.iter().map(|&k| rest[k]).collect();
                let tracked_again = lk::track(&lk_settings, current, previous, &again);
                out.retracked += redo.len();
                for (k, t) in redo.into_iter().zip(tracked_again) {
                    let before = rest_tracks[k].steps;
                    rest_tracks[k] = t;
                    for (s, b) in rest_tracks[k].steps.iter_mut().zip(before) {
                        *s = s.saturating_add(b);
                    }
                }
            }
            match &sampled {
                // Back in the order of `points` (the sample's guesses: none).
                Some((sample_tracks, _)) => {
                    let (mut from_sample, mut from_rest) =
                        (sample_tracks.iter(), rest_tracks.iter().zip(&guesses));
                    let mut tracks = Vec::with_capacity(points.len());
                    guessed_at.clear();
                    for k in 0..points.len() {
                        let next = if k % SAMPLE_STRIDE == 0 {
                            from_sample.next().map(|t| (*t, [f32::NAN; 2]))
                        } else {
                            from_rest.next().map(|(t, g)| (*t, *g))
                        };
                        if let Some((t, g)) = next {
                            tracks.push(t);
                            guessed_at.push(g);
                        }
                    }
                    tracks
                }
                None => rest_tracks,
            }
        }
        None => match sampled {
            // No usable map: the rest from zero, then back in order.
            Some((sample_tracks, _)) => {
                let rest: Vec<[f32; 2]> = points
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| k % SAMPLE_STRIDE != 0)
                    .map(|(_, p)| *p)
                    .collect();
                let rest_tracks =
                    lk::track_parallel(&lk_settings, current, previous, &rest, threads);
                let (mut from_sample, mut from_rest) =
                    (sample_tracks.into_iter(), rest_tracks.into_iter());
                (0..points.len())
                    .filter_map(|k| {
                        if k % SAMPLE_STRIDE == 0 {
                            from_sample.next()
                        } else {
                            from_rest.next()
                        }
                    })
                    .collect()
            }
            None => lk::track_parallel(&lk_settings, current, previous, points, threads),
        },
    };
    out.tracks = tracks;
    out.guesses = guessed_at;
    out
}

/// [`track_guided`], appending the tracks, their steps and guess errors to `out`.
fn lk_batch(
    settings: &RejectorSettings,
    current: &FlowPyramid,
    previous: &FlowPyramid,
    points: &[[f32; 2]],
    motion: Option<&FlowGuide>,
    out: &mut RawFlow,
    threads: usize,
) {
    let guided = track_guided(settings, current, previous, points, motion, threads);
    out.guessed |= guided.guessed;
    out.retracked += guided.retracked;
    for (k, track) in guided.tracks.iter().enumerate() {
        if let Some(g) = guided
            .guesses
            .get(k)
            .filter(|g| g[0].is_finite() && track.found)
        {
            out.guess_errors
                .push((g[0] - track.position[0]).hypot(g[1] - track.position[1]));
        }
        out.tracked
            .push(Point2f::new(track.position[0], track.position[1]));
        out.status.push(u8::from(track.found));
        for (sum, s) in out.steps.iter_mut().zip(track.steps) {
            *sum += usize::from(s);
        }
    }
}

/// For each `(tracked, keypoint)` pair: the tracked point (previous image) tracked back into
/// the current image with the same LK settings lands within
/// [`RejectorSettings::max_forward_backward_error`] of the keypoint (all true when the check is
/// off).
fn backward_check(
    settings: &RejectorSettings,
    current: &FlowPyramid,
    previous: &FlowPyramid,
    pairs: &[(Point2f, Point2f)],
) -> Vec<bool> {
    if pairs.is_empty() || !settings.max_forward_backward_error.is_finite() {
        return vec![true; pairs.len()];
    }
    let from: Vec<[f32; 2]> = pairs.iter().map(|p| [p.0.x, p.0.y]).collect();
    let back = lk::track(&lk_settings(settings), previous, current, &from);
    let limit = settings.max_forward_backward_error * settings.max_forward_backward_error;
    pairs
        .iter()
        .zip(back)
        .map(|((_, keypoint), b)| {
            let (dx, dy) = (
                f64::from(b.position[0] - keypoint.x),
                f64::from(b.position[1] - keypoint.y),
            );
            b.found && dx * dx + dy * dy <= limit
        })
        .collect()
}

/// Bilinear grey value at `(x, y)`, `None` outside the image.
#[cfg(test)]
fn bilinear(image: &GrayImage, x: f64, y: f64) -> Option<f64> {
    let w = image.width() as usize;
    let h = image.height() as usize;
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let x0 = (x.floor() as usize).min(w.saturating_sub(2));
    let y0 = (y.floor() as usize).min(h.saturating_sub(2));
    let fx = x - x0 as f64;
    let fy = y - y0 as f64;
    let d = image.data();
    let at = |xx: usize, yy: usize| f64::from(*d.get(yy * w + xx).unwrap_or(&0));
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    Some(
        (1.0 - fy) * ((1.0 - fx) * at(x0, y0) + fx * at(x1, y0))
            + fy * ((1.0 - fx) * at(x0, y1) + fx * at(x1, y1)),
    )
}

/// Mean absolute difference of the mean-removed patches of radius `r` around `a` in `image_a`
/// and `b` in `image_b` (bilinear); `None` when a patch leaves an image.
fn patch_mad(
    image_a: &GrayImage,
    a: &Point2<f64>,
    image_b: &GrayImage,
    b: &Point2<f64>,
    r: i32,
) -> Option<f64> {
    let side = (2 * r + 1) as usize;
    let mut pa = [0.0f64; 81];
    let mut pb = [0.0f64; 81];
    let (pa, pb) = if side * side <= 81 {
        (&mut pa[..side * side], &mut pb[..side * side])
    } else {
        return patch_mad_general(image_a, a, image_b, b, r);
    };
    sample_patch(image_a, a, r, pa)?;
    sample_patch(image_b, b, r, pb)?;
    Some(mad_of(pa, pb))
}

/// [`patch_mad`] for patches larger than 9x9.
fn patch_mad_general(
    image_a: &GrayImage,
    a: &Point2<f64>,
    image_b: &GrayImage,
    b: &Point2<f64>,
    r: i32,
) -> Option<f64> {
    let side = (2 * r + 1) as usize;
    let mut pa = vec![0.0; side * side];
    let mut pb = vec![0.0; side * side];
    sample_patch(image_a, a, r, &mut pa)?;
    sample_patch(image_b, b, r, &mut pb)?;
    Some(mad_of(&pa, &pb))
}

/// Bilinear samples of the `(2r+1)^2` patch around `centre` into `out` (row-major). All
/// samples share the centre's sub-pixel offset, so the weights are computed once; the result
/// equals a per-sample bilinear lookup (tested). `None` when the patch leaves the image.
fn sample_patch(image: &GrayImage, centre: &Point2<f64>, r: i32, out: &mut [f64]) -> Option<()> {
    let w = image.width() as i64;
    let h = image.height() as i64;
    let (x, y) = (centre.x, centre.y);
    let r64 = i64::from(r);
    if !(x.is_finite() && y.is_finite()) {
        return None;
    }
    let (x_lo, x_hi) = (x - f64::from(r), x + f64::from(r));
    let (y_lo, y_hi) = (y - f64::from(r), y + f64::from(r));
    if !(x_lo >= 0.0 && y_lo >= 0.0 && x_hi <= (w - 1) as f64 && y_hi <= (h - 1) as f64) {
        return None;
    }
    if w < 2 || h < 2 {
        return None;
    }
    let x0 = x.floor() as i64;
    let y0 = y.floor() as i64;
    let fx = x - x0 as f64;
    let fy = y - y0 as f64;
    let d = image.data();
    // Fast path, the patch and its right and lower neighbours inside the image (every patch
    // the border check lets through): whole rows, no clamping, the same arithmetic.
    if x0 - r64 >= 0 && y0 - r64 >= 0 && x0 + r64 < w - 1 && y0 + r64 < h - 1 {
        let side = (2 * r64 + 1) as usize;
        let (gx, gy) = (fx, fy);
        for (row_out, dy) in out.chunks_exact_mut(side).zip(-r64..=r64) {
            let start = ((y0 + dy) * w + x0 - r64) as usize;
            let upper = &d[start..start + side + 1];
            let lower = &d[start + w as usize..start + w as usize + side + 1];
            for (i, value) in row_out.iter_mut().enumerate() {
                *value = (1.0 - gy)
                    * ((1.0 - gx) * f64::from(upper[i]) + gx * f64::from(upper[i + 1]))
                    + gy * ((1.0 - gx) * f64::from(lower[i]) + gx * f64::from(lower[i + 1]));
            }
        }
        return Some(());
    }
    let at = |xx: i64, yy: i64| f64::from(d[(yy * w + xx) as usize]);
    let mut k = 0;
    for dy in -r64..=r64 {
        for dx in -r64..=r64 {
            // Same clamping as `bilinear` at the last row/column.
            let xs = (x0 + dx).min(w - 2);
            let ys = (y0 + dy).min(h - 2);
            let (gx, gy) = if x0 + dx > w - 2 || y0 + dy > h - 2 {
                (x + dx as f64 - xs as f64, y + dy as f64 - ys as f64)
            } else {
                (fx, fy)
            };
            out[k] = (1.0 - gy) * ((1.0 - gx) * at(xs, ys) + gx * at(xs + 1, ys))
                + gy * ((1.0 - gx) * at(xs, ys + 1) + gx * at(xs + 1, ys + 1));
            k += 1;
        }
    }
    Some(())
}

/// Mean absolute difference of two mean-removed sample sets of equal length.
fn mad_of(pa: &[f64], pb: &[f64]) -> f64 {
    let count = pa.len() as f64;
    let mean_a = pa.iter().sum::<f64>() / count;
    let mean_b = pb.iter().sum::<f64>() / count;
    pa.iter()
        .zip(pb)
        .map(|(x, y)| ((x - mean_a) - (y - mean_b)).abs())
        .sum::<f64>()
        / count
}

/// The bounding rectangle of the undistorted corners and edge midpoints of a raw-pixel box.
fn undistort_box(camera: &PinholeCamera, bbox: &BoundingBox) -> BoundingBox {
    if camera.distortion == Default::default() {
        return *bbox;
    }
    let xs = [bbox.x_min, 0.5 * (bbox.x_min + bbox.x_max), bbox.x_max];
    let ys = [bbox.y_min, 0.5 * (bbox.y_min + bbox.y_max), bbox.y_max];
    let mut out = BoundingBox::new(f64::INFINITY, f64::INFINITY, -f64::INFINITY, -f64::INFINITY);
    for x in xs {
        for y in ys {
            if x == xs[1] && y == ys[1] {
                continue;
            }
            let p = camera.undistort_pixel(&Point2::new(x, y));
            out.x_min = out.x_min.min(p.x);
            out.y_min = out.y_min.min(p.y);
            out.x_max = out.x_max.max(p.x);
            out.y_max = out.y_max.max(p.y);
        }
    }
    if out.is_finite() {
        out
    } else {
        *bbox
    }
}

/// Draws a debug image: keypoints static (green), rejected (red), unknown (yellow) as small
/// crosses, and the frame's regions (blue outline). `keypoints` and `outcome` must come from
/// the same [`DynamicFeatureRejector::reject`] call (extra entries are ignored).
pub fn draw_rejection(
    rgb: &image::RgbImage,
    keypoints: &[KeyPoint],
    outcome: &RejectionOutcome,
) -> image::RgbImage {
    let mut out = rgb.clone();
    let (w, h) = out.dimensions();
    let put = |out: &mut image::RgbImage, x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
            out.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    for region in &outcome.regions {
        let b = &region.bbox;
        if !b.is_finite() {
            continue;
        }
        let (x0, y0) = (b.x_min.round() as i64, b.y_min.round() as i64);
        let (x1, y1) = (b.x_max.round() as i64, b.y_max.round() as i64);
        for x in x0.max(-1)..=x1.min(i64::from(w)) {
            put(&mut out, x, y0, [0, 80, 255]);
            put(&mut out, x, y1, [0, 80, 255]);
        }
        for y in y0.max(-1)..=y1.min(i64::from(h)) {
            put(&mut out, x0, y, [0, 80, 255]);
            put(&mut out, x1, y, [0, 80, 255]);
        }
    }
    for (k, label) in keypoints.iter().zip(&outcome.labels) {
        if !(k.x.is_finite() && k.y.is_finite()) {
            continue;
        }
        let colour = match label {
            FeatureLabel::Static => [0, 220, 0],
            FeatureLabel::Dynamic => [255, 0, 0],
            FeatureLabel::Unknown => [255, 220, 0],
        };
        let (x, y) = (k.x.round() as i64, k.y.round() as i64);
        for d in -2..=2 {
            put(&mut out, x + d, y, colour);
            put(&mut out, x, y + d, colour);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pairs on a grid moved by `matrix`, every `outlier_every`-th one moved 15-35 px off it
    /// instead, and a deterministic sub-pixel noise of up to `noise` px on the rest.
    fn motion_pairs(matrix: [[f64; 3]; 2], outlier_every: usize, noise: f64) -> Vec<PixelPair> {
        (0..400)
            .map(|k| {
                let c = [20.0 + (k % 20) as f64 * 30.0, 15.0 + (k / 20) as f64 * 22.0];
                let [a, b] = matrix;
                let mut p = [
                    a[0] * c[0] + a[1] * c[1] + a[2],
                    b[0] * c[0] + b[1] * c[1] + b[2],
                ];
                if k % outlier_every == 0 {
                    p[0] += 15.0 + (k % 7) as f64 * 3.0;
                    p[1] -= 10.0 + (k % 5) as f64 * 5.0;
                } else {
                    p[0] += noise * ((k * 7 % 11) as f64 / 5.0 - 1.0);
                    p[1] += noise * ((k * 5 % 13) as f64 / 6.0 - 1.0);
                }
                (c, p)
            })
            .collect()
    }

    #[test]
    fn flow_motion_recovers_an_affine_map_despite_outliers() {
        // A small rotation, zoom and shift, as a camera moving at 30 fps gives.
        let truth = [[1.004, -0.012, 3.5], [0.011, 0.997, -2.25]];
        let pairs = motion_pairs(truth, 4, 0.0);
        let motion = FlowMotion::fit(&pairs, FlowGuess::Affine).expect("usable");
        for (row, expected) in motion.matrix.iter().zip(&truth) {
            for (a, b) in row.iter().zip(expected) {
                assert!((a - b).abs() < 1e-9, "{:?} vs {truth:?}", motion.matrix);
            }
        }
        assert_eq!(motion.inliers, 300);
        assert!(motion.rms < 1e-9);
        // With noise: the prediction within the noise of the truth.
        let noisy = FlowMotion::fit(&motion_pairs(truth, 4, 0.3), FlowGuess::Affine).unwrap();
        for c in [[0.0, 0.0], [320.0, 240.0], [639.0, 479.0]] {
            let (q, e) = (
                noisy.predict(&c),
                FlowMotion {
                    matrix: truth,
                    ..noisy
                }
                .predict(&c),
            );
            assert!(
                (q[0] - e[0]).hypot(q[1] - e[1]) < 0.3,
                "{c:?}: {q:?} vs {e:?}"
            );
        }
        // The translation: the median flow.
        let shift = [[1.0, 0.0, -4.0], [0.0, 1.0, 1.5]];
        let translation =
            FlowMotion::fit(&motion_pairs(shift, 3, 0.0), FlowGuess::Translation).expect("usable");
        assert_eq!(translation.matrix, shift);
    }

    use super::lk::tests::shifted as textured;

    #[test]
    fn guided_lk_gives_the_zero_guess_tracks_with_less_work() {
        let settings = RejectorSettings {
            lk_guess: FlowGuess::Affine,
            lk_guess_max_level: 0,
            ..RejectorSettings::default()
        };
        let lk = lk_settings(&settings);
        let current = lk::LkPyramid::build(&textured(240, 180, 0.0, 0.0), &lk);
        let previous = lk::LkPyramid::build(&textured(240, 180, -4.6, 2.3), &lk);
        // Enough points for a sample of MIN_MOTION_INLIERS.
        let points: Vec<[f32; 2]> = (0..480)
            .map(|i| [20.0 + (i % 24) as f32 * 8.3, 20.0 + (i / 24) as f32 * 7.0])
            .collect();
        let run = |settings: &RejectorSettings, guide: Option<&FlowGuide>| {
            let mut raw = RawFlow::default();
            lk_batch(settings, &current, &previous, &points, guide, &mut raw, 2);
            raw
        };
        let zero = run(
            &RejectorSettings {
                lk_guess: FlowGuess::Zero,
                ..settings
            },
            None,
        );
        assert!(!zero.guessed);
        let close = |a: &RawFlow, tolerance: f32| {
            a.status == zero.status
                && a.tracked
                    .iter()
                    .zip(&zero.tracked)
                    .all(|(p, q)| (p.x - q.x).hypot(p.y - q.y) < tolerance)
        };
        let work = |raw: &RawFlow| raw.steps.iter().sum::<usize>();
        assert!(zero.status.iter().all(|&s| s == 1));
        // From this frame's sample: the same tracks with the coarse levels skipped.
        let sampled = run(
            &RejectorSettings {
                lk_guess: FlowGuess::Sampled,
                ..settings
            },
            None,
        );
        assert!(sampled.guessed);
        assert_eq!(sampled.retracked, 0);
        assert!(close(&sampled, 0.02));
        assert!(
            work(&sampled) < work(&zero) * 3 / 4,
            "{} vs {}",
            work(&sampled),
            work(&zero)
        );
        // A guide from the previous frame 6 px off: every track ends far from its guess and is tracked again from
        // zero with all levels, giving exactly the zero-guess tracks.
        let wrong = FlowGuide {
            motion: FlowMotion {
                matrix: [[1.0, 0.0, -4.6 + 6.0], [0.0, 1.0, 2.3]],
                inliers: 480,
                pairs: 480,
                rms: 0.0,
            },
            local: None,
        };
        let misled = run(&settings, Some(&wrong));
        assert_eq!(misled.retracked, points.len());
        assert!(close(&misled, 1e-6));
    }

    #[test]
    fn flow_motion_falls_back_when_unreliable() {
        let truth = [[1.0, 0.0, 2.0], [0.0, 1.0, -1.0]];
        assert!(FlowMotion::fit(&motion_pairs(truth, 4, 0.0), FlowGuess::Zero).is_none());
        // Too few pairs.
        let pairs = motion_pairs(truth, 4, 0.0);
        assert!(FlowMotion::fit(&pairs[..MIN_MOTION_INLIERS - 1], FlowGuess::Affine).is_none());
        // Every pair moved off the map by a different 15-35 px: no consistent motion.
        assert!(FlowMotion::fit(&motion_pairs(truth, 1, 0.0), FlowGuess::Affine).is_none());
        // Flow scattered by 4 px: the residual is too large for a guess.
        assert!(FlowMotion::fit(&motion_pairs(truth, 1000, 4.0), FlowGuess::Affine).is_none());
    }

    #[test]
    fn patch_sampling_equals_per_sample_bilinear() {
        let (w, h) = (40u32, 30u32);
        let data: Vec<u8> = (0..w * h).map(|i| ((i * 37 + i / 7) % 251) as u8).collect();
        let image = GrayImage::new(w, h, data).unwrap();
        let r = 3;
        let mut out = [0.0; 49];
        for &(x, y) in &[
            (3.0, 3.0),
            (10.25, 7.75),
            (36.0, 26.0),
            (35.5, 26.0),
            (20.123, 15.987),
        ] {
            sample_patch(&image, &Point2::new(x, y), r, &mut out).unwrap();
            let mut k = 0;
            for dy in -r..=r {
                for dx in -r..=r {
                    let expected = bilinear(&image, x + f64::from(dx), y + f64::from(dy)).unwrap();
                    assert!(
                        (out[k] - expected).abs() < 1e-9,
                        "({x}, {y}) + ({dx}, {dy})"
                    );
                    k += 1;
                }
            }
        }
        // Leaving the image: no patch.
        assert!(sample_patch(&image, &Point2::new(2.9, 10.0), r, &mut out).is_none());
        assert!(sample_patch(&image, &Point2::new(36.1, 10.0), r, &mut out).is_none());
        assert!(sample_patch(&image, &Point2::new(f64::NAN, 10.0), r, &mut out).is_none());
    }
}
