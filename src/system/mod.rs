//! The SG-SLAM system: tracking on the caller's thread, detection on a
//! [`DetectionWorker`] thread, and a mapping thread fed with keyframes through a bounded
//! crossbeam channel.
//!
//! Per frame `k`, [`System::track`] submits the colour image to the detector (unless
//! [`System::submit_detection`] did so ahead of time, see below), extracts ORB features while
//! it runs, collects the detections **of frame `k`** (never another frame's: a late, failed or
//! dropped result gives no boxes and is counted), runs SG-SLAM's dynamic-feature rejection
//! ([`DynamicFeatureRejector`]: LK flow into the previous image, border and appearance checks,
//! `F` by RANSAC, the epipolar test with the class weights of the detector's class table, in
//! the [`RejectionMode`] of the settings), removes the rejected keypoints with
//! [`Features::retain_flagged`](sg_tracking::Features::retain_flagged) and tracks the rest
//! with [`Tracker::track_features`]: rejected keypoints never reach matching, pose
//! optimisation, map points or keyframes.
//!
//! Pipelining: [`run_sequence`] loads frames on a loader thread and submits frame `k + L`
//! (`L` = `Detection.lookahead`, default 1) to the detector before tracking frame `k`, so the
//! detector works on the next frame while this one is tracked; with a detector slower than
//! tracking the throughput is the detector's, not the sum of both.
//!
//! For every new keyframe a [`KeyframeMessage`] (frame id, colour, depth, `world_from_camera`,
//! detections) goes to the mapping thread, which builds a cloud (dynamic boxes masked, valid
//! depth range, pixel stride), filters it (voxel grid + SOR), appends it to the global cloud,
//! inserts it into the [`OcTree`] from the camera centre, and runs the semantic
//! [`ObjectMapper`]. [`System::shutdown`] closes the channel, waits until the mapping thread
//! has drained it, and writes every output into the run directory ([`OUTPUT_FILES`]).
//! [`run_sequence`] stops reading frames as soon as [`RunOptions::stop`] is set (Ctrl-C in
//! `sg-slam run`) and still writes every output.
//!
//! Loop closing (`LoopClosing.enabled`, on by default): the tracker closes loops and then runs
//! a global BA in the background; each change of keyframe poses ([`MapCorrection`]) is sent
//! to the mapping thread after the keyframes it concerns. The mapping thread keeps every
//! keyframe's filtered cloud in its camera frame, re-places them at the corrected poses and,
//! once the keyframes stop moving (at shutdown, after waiting for a running global BA),
//! rebuilds the octree and the global cloud from them. Each object moves half-way between the
//! motions of the first and the last keyframe that saw it (its extent cells with it).

mod input_checks;
pub mod map_file;
mod masks;
pub mod outputs;
mod report;
mod settings;
mod validate;

use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use crossbeam_channel::{bounded, Receiver, Sender};
use masks::DynamicMasks;
pub use masks::MaskTotals;
use nalgebra::{Isometry3, Point3, Vector3};
use sg_detect::{
    ClassTable, Detection, DetectionStatus, DetectionWorker, Detector, FrameDetections, RgbImage,
    WorkerConfig,
};
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RejectionMode;
use sg_octree::{GridProjection, GroundRemoval, OcTree, OccupancyGrid2D};
use sg_pointcloud::{
    DepthProjector, FrameOptions, PixelBox, PointCloud, StatisticalOutlierRemoval, VoxelGrid,
};
use sg_semantic::{Keyframe, MapperConfig, ObjectMapper, SemanticObject};
use sg_tracking::loop_closing::{
    CorrectionCause, KeyFrameCorrection, LoopClosingSettings, MapCorrection,
};
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::rejection::MaskScore;
use sg_tracking::KeyFrameId;
use sg_tracking::{
    DepthImage, DynamicFeatureRejector, FrameReport, GrayImage, RejectionStats, Tracker,
    TrackerSettings, TrackingState,
};

pub use input_checks::InputChecks;
pub use map_file::SystemMap;
pub use outputs::{IncompleteOutputs, OutputDir, OutputLog, OutputsReport};
pub use report::write_report;
pub use settings::{
    orb_settings_from_file, DetectionSettings, DetectorChoice, MappingSettings, OutputSettings,
    SystemSettings, TrackingSettings, CAMERA_KEYS, SG_SLAM_KEYS,
};

/// Files [`System::shutdown`] writes into the run directory.
pub const OUTPUT_FILES: [&str; 10] = [
    "CameraTrajectory.txt",
    "KeyFrameTrajectory.txt",
    "objects.json",
    "octomap.bt",
    "cloud.ply",
    "map.pgm",
    "map.yaml",
    "frames.csv",
    "report.html",
    "summary.json",
];

/// One keyframe for the mapping thread.
#[derive(Debug, Clone)]
pub struct KeyframeMessage {
    /// Frame id (index in the sequence).
    pub frame_id: u64,
    /// Timestamp of the frame, seconds.
    pub timestamp: f64,
    /// Colour image.
    pub rgb: Arc<RgbImage>,
    /// Raw depth, row-major, `width * height`.
    pub depth: Vec<u16>,
    /// Pose of the keyframe when it was created.
    pub world_from_camera: Isometry3<f64>,
    /// Detections of the frame.
    pub detections: Vec<Detection>,
    /// The tracker's id of the keyframe (what loop corrections refer to).
    pub keyframe_id: Option<KeyFrameId>,
}

/// What the mapping thread receives.
#[derive(Debug, Clone)]
enum MappingMessage {
    /// A new keyframe.
    Keyframe(Box<KeyframeMessage>),
    /// Keyframes moved (a closed loop, a global BA): keyframe clouds, octree and objects
    /// move with them.
    Correction(Arc<MapCorrection>),
    /// Live map updates go to this subscriber from now on.
    Subscribe(MapSubscriber),
    /// Keyframes the tracker culled, each with the live keyframe that stands for it (its
    /// nearest live spanning-tree ancestor): their clouds are merged into that keyframe's.
    Culled(Vec<(KeyFrameId, KeyFrameId)>),
}

/// A keyframe's cloud as the mapping thread made it: dynamic boxes masked, valid depth range,
/// voxel grid and SOR, in the world frame at the keyframe's pose when it was created.
#[derive(Debug, Clone)]
pub struct KeyframeCloud {
    /// Frame id (index in the sequence) of the keyframe.
    pub frame_id: u64,
    /// Timestamp of the keyframe, seconds.
    pub timestamp: f64,
    /// Pose of the keyframe when its cloud was placed.
    pub world_from_camera: Isometry3<f64>,
    /// The points, world frame.
    pub cloud: PointCloud,
}

/// The maps as they stand after some keyframes: what [`System::shutdown`] writes at the end,
/// taken while the run goes on.
#[derive(Debug, Clone)]
pub struct MapSnapshot {
    /// Keyframes the mapping thread had processed.
    pub keyframes: u64,
    /// Timestamp of the last of them, seconds.
    pub timestamp: f64,
    /// The global cloud (one point per voxel), world frame.
    pub cloud: PointCloud,
    /// The occupancy octree.
    pub octree: OcTree,
    /// The 2D grid projected from the octree (`None` when it cannot be made yet, e.g. an
    /// empty map).
    pub grid: Option<OccupancyGrid2D>,
    /// The confirmed semantic objects.
    pub objects: Vec<SemanticObject>,
    /// Map corrections (loops, global BAs) applied so far; the cloud and the octree are
    /// rebuilt at their corrected places before a snapshot is taken.
    pub corrections: usize,
}

/// What the mapping thread publishes to a subscriber ([`System::subscribe_map_updates`]).
#[derive(Debug, Clone)]
pub enum MapUpdate {
    /// A new keyframe's cloud, as soon as it is made.
    KeyframeCloud(Arc<KeyframeCloud>),
    /// The maps, every `snapshot_every` keyframes.
    Snapshot(Arc<MapSnapshot>),
}

/// The mapping thread's end of a subscription.
#[derive(Debug, Clone)]
struct MapSubscriber {
    sender: Sender<MapUpdate>,
    snapshot_every: u64,
    /// Updates dropped because the subscriber's queue was full.
    dropped: u64,
}

impl MapSubscriber {
    /// Sends without ever blocking the mapping thread: a full queue drops the update (counted
    /// and logged); a subscriber gone ends the subscription (`false`).
    fn send(&mut self, update: MapUpdate) -> bool {
        match self.sender.try_send(update) {
            Ok(()) => true,
            Err(crossbeam_channel::TrySendError::Full(_)) => {
                self.dropped += 1;
                if self.dropped.is_power_of_two() {
                    tracing::warn!(
                        "map updates: the subscriber is behind, {} updates dropped so far",
                        self.dropped
                    );
                }
                true
            }
            Err(crossbeam_channel::TrySendError::Disconnected(_)) => false,
        }
    }
}

/// Per-frame record kept by the tracking loop (one line of `frames.csv`).
#[derive(Debug, Clone)]
pub struct FrameRecord {
    /// Frame id given to [`System::track`] (the index in the sequence).
    pub frame_id: u64,
    /// The tracker's report (its `times.total` spans the whole of [`System::track`]).
    pub report: FrameReport,
    /// The rejection stage's statistics (keypoints before / after, F inliers, dynamic count,
    /// fallbacks, LK and classifier times).
    pub rejection: RejectionStats,
    /// How the frame's detections came about.
    pub detection_status: DetectionStatus,
    /// Detections of the frame.
    pub detections: usize,
    /// Time the detector spent on the frame (on its own thread).
    pub detector_time: Duration,
    /// Time the tracking thread waited for the frame's detections.
    pub detection_wait: Duration,
    /// Time the tracking thread waited for the frame to be loaded (set by [`run_sequence`]).
    pub load_wait: Duration,
    /// The frame whose boxes the rejection used (`None` when it had none: no detector, or
    /// the detections failed, timed out or were dropped).
    pub boxes_of_frame: Option<u64>,
    /// The rejection scored against the frame's ground-truth dynamic mask
    /// ([`System::track_with_mask`]; `None` without a mask).
    pub mask_score: Option<MaskScore>,
}

impl FrameRecord {
    /// Keypoints removed as dynamic.
    pub fn features_rejected(&self) -> usize {
        self.rejection.dynamic
    }
}

/// Times of the mapping stages, summed over keyframes.
#[derive(Debug, Clone, Copy, Default)]
pub struct MappingTimes {
    /// Depth to cloud.
    pub cloud: Duration,
    /// Voxel grid + SOR.
    pub filter: Duration,
    /// OcTree insertion.
    pub octree: Duration,
    /// Semantic mapper.
    pub semantic: Duration,
    /// Loop corrections (re-placing the keyframe clouds, rebuilding the octree, moving the
    /// objects).
    pub loop_correction: Duration,
    /// Merging the clouds of culled keyframes into their live keyframes' (kept for loop
    /// corrections).
    pub culled_merge: Duration,
}

struct MappingOutput {
    cloud: PointCloud,
    tree: OcTree,
    objects: Vec<SemanticObject>,
    objects_json: String,
    keyframes: u64,
    times: MappingTimes,
    per_keyframe_ms: Vec<f64>,
    cpu_s: Option<f64>,
    loop_corrections: usize,
    global_ba_corrections: usize,
}

/// Median and 90th percentile (nearest rank) of a stage, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
}

impl Percentiles {
    /// Of a list of values (NaN for an empty list).
    pub fn of(mut values: Vec<f64>) -> Self {
        if values.is_empty() {
            return Self {
                median: f64::NAN,
                p90: f64::NAN,
            };
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let median = if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        };
        let k = ((0.9 * n as f64).ceil() as usize).clamp(1, n);
        Self {
            median,
            p90: values[k - 1],
        }
    }
}

/// Totals of the rejection stage over a run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RejectionTotals {
    /// The mode (`off`, `s`, `g`, `sg`).
    pub mode: String,
    /// Keypoints before rejection, summed.
    pub keypoints_before: usize,
    /// Keypoints after rejection, summed.
    pub keypoints_after: usize,
    /// Keypoints rejected as dynamic, summed.
    pub dynamic: usize,
    /// Mean `F` inliers of the frames where `F` was fitted.
    pub mean_fundamental_inliers: f64,
    /// Frames without a previous image (everything kept).
    pub no_previous_frame: usize,
    /// Frames where `F` could not be fitted (semantic-only fallback).
    pub fit_fallbacks: usize,
    /// Frames where everything was kept for too few survivors.
    pub survivor_fallbacks: usize,
    /// Frames whose detections were not `Ok` (failed, timed out, dropped...).
    pub detector_failures: usize,
    /// Per-frame time of the rejection stage, ms.
    pub time_ms: Option<Percentiles>,
    /// The rejected keypoints scored against the sequence's ground-truth dynamic masks
    /// (`masks.txt`, as sg-sim writes them), over the frames that have one.
    pub against_masks: Option<MaskTotals>,
}

/// Counters of the detection thread over a run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DetectionTotals {
    /// The detector's name (`none` without one).
    pub detector: String,
    /// Frames queued.
    pub submitted: u64,
    /// Frames answered in time.
    pub completed: u64,
    /// Frames the detector failed on.
    pub failed: u64,
    /// Frames whose result missed its deadline.
    pub timed_out: u64,
    /// Frames not queued (queue full).
    pub dropped: u64,
    /// Frames skipped by the worker (nobody waited any more).
    pub skipped: u64,
    /// Time of the detector per frame it ran on, ms.
    pub detector_ms: Option<Percentiles>,
}

/// One memory sample of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MemorySample {
    /// Frames tracked when sampled.
    pub frame: usize,
    /// Resident set size (`VmRSS`), MiB.
    pub rss_mib: f64,
    /// Keyframes in the tracker's map.
    pub keyframes: usize,
}

/// The result of a run, also written as `summary.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// Frames given to [`System::track`].
    pub frames: usize,
    /// True when the run was stopped before the end of its input (Ctrl-C).
    pub stopped_early: bool,
    /// Frames of the input that could not be loaded (skipped).
    pub unreadable_frames: usize,
    /// Frames tracked (`Ok`).
    pub tracked: usize,
    /// Frames lost.
    pub lost: usize,
    /// Keyframes sent to the mapping thread (every keyframe the tracker created).
    pub keyframes: u64,
    /// Keyframes in the tracker's map at the end (after keyframe culling; the lines of
    /// `KeyFrameTrajectory.txt`).
    pub map_keyframes: usize,
    /// ATE RMSE against ground truth (SE(3) alignment), metres.
    pub ate_rmse: Option<f64>,
    /// Confirmed semantic objects.
    pub objects: usize,
    /// Points in the global cloud.
    pub cloud_points: usize,
    /// Leaves of the octree.
    pub octree_leaves: usize,
    /// Loops closed by the tracker (each also corrected the cloud and the octree).
    pub loops_closed: usize,
    /// Global bundle adjustments written back (after loops; each also corrected the cloud
    /// and the octree).
    pub global_bundle_adjustments: usize,
    /// Total time of the mapping thread's map corrections (loops and global BAs), ms.
    pub loop_correction_ms: f64,
    /// Median time of [`System::track`] per frame (ORB, detection wait, rejection, tracking), ms.
    pub tracking_median_ms: f64,
    /// Per-stage time per frame, ms (tracking thread).
    pub stage_ms: BTreeMap<String, Percentiles>,
    /// Mean mapping time per keyframe, ms.
    pub mapping_mean_ms: f64,
    /// Mean time per keyframe of each mapping-thread stage (`cloud`, `voxel+SOR`, `octree`,
    /// `semantic`), ms.
    pub mapping_stage_ms: BTreeMap<String, f64>,
    /// Wall time from the first frame to the end of shutdown, s.
    pub wall_s: f64,
    /// Wall time from the first frame to the last tracked frame, s.
    pub tracking_wall_s: f64,
    /// Frames per second over `tracking_wall_s` (input read as fast as the system goes).
    pub fps: f64,
    /// Keypoints removed as dynamic, total.
    pub features_rejected: usize,
    /// The rejection stage.
    pub rejection: RejectionTotals,
    /// The detection thread.
    pub detection: DetectionTotals,
    /// CPU time per thread (unlike wall time, it does not grow when other processes compete
    /// for the cores).
    pub cpu: CpuTimes,
    /// Peak resident set size of the process (`VmHWM`), MiB.
    pub peak_rss_mib: Option<f64>,
    /// Resident set size sampled every 100 frames.
    pub memory: Vec<MemorySample>,
    /// Keys of the settings file no section knows.
    pub unknown_settings_keys: Vec<String>,
    /// Where the outputs are.
    pub out_dir: PathBuf,
    /// Map file loaded and saved, localisation-only mode.
    pub map_file: MapFileSummary,
    /// Suspicious input found (truncated images, out-of-range depth, detector warnings).
    pub input_checks: InputChecks,
    /// The outputs written and those that could not be (`summary.json` itself is written
    /// last, so its own entry is only in the summary a caller gets back).
    pub outputs: OutputsReport,
}

/// The map file side of a run (`--load-map`, `--save-map`, `--localization-only`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MapFileSummary {
    /// True when tracking ran in localisation-only mode (the loaded map unchanged).
    pub localization_only: bool,
    /// The map file loaded.
    pub loaded: Option<PathBuf>,
    /// Its size, bytes.
    pub loaded_bytes: Option<u64>,
    /// Time to read and decode it, ms.
    pub load_ms: Option<f64>,
    /// The map file written at shutdown.
    pub saved: Option<PathBuf>,
    /// Its size, bytes.
    pub saved_bytes: Option<u64>,
    /// Time to encode and write it, ms.
    pub save_ms: Option<f64>,
}

/// `VmRSS` and `VmHWM` of this process in MiB (Linux `/proc/self/status`; `None` elsewhere).
pub fn memory_mib() -> Option<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        let kib: f64 = line
            .trim_start_matches(name)
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()?;
        Some(kib / 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// CPU time (user + system) of the calling thread, seconds (`/proc/thread-self/schedstat`;
/// `None` where that is unavailable).
pub fn thread_cpu_seconds() -> Option<f64> {
    schedstat_seconds(Path::new("/proc/thread-self/schedstat"))
}

/// CPU time of the whole process (every thread, also those that ended), seconds, from
/// `/proc/self/stat` (`utime + stime` at the usual 100 ticks per second).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after_name = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// CPU seconds of the live threads of this process, summed by thread name (trailing digits
/// removed, so rayon's `rayon-worker-3` style names group together).
fn live_threads_cpu_seconds() -> BTreeMap<String, f64> {
    let mut by_name = BTreeMap::new();
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return by_name;
    };
    for entry in tasks.flatten() {
        let comm = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
        let name = comm
            .trim_end()
            .trim_end_matches(|c: char| c.is_ascii_digit() || c == '-' || c == '_')
            .to_string();
        if let Some(s) = schedstat_seconds(&entry.path().join("schedstat")) {
            *by_name.entry(name).or_insert(0.0) += s;
        }
    }
    by_name
}

fn schedstat_seconds(path: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// CPU time of a run per thread, milliseconds per frame.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct CpuTimes {
    /// Whole process (all threads, OpenCV's workers included) over the run, seconds.
    pub process_s: Option<f64>,
    /// Whole process per frame, ms.
    pub process_ms_per_frame: Option<f64>,
    /// The tracking thread (the caller of [`System::track`]) per frame, ms.
    pub tracking_ms_per_frame: Option<f64>,
    /// The detection threads (the worker and the OpenCV threads it started) per frame, ms.
    pub detection_ms_per_frame: Option<f64>,
    /// The mapping thread per frame, ms (work it hands to rayon is in `threads`).
    pub mapping_ms_per_frame: Option<f64>,
    /// Every thread alive at shutdown (the mapping thread itself has ended by then), by name,
    /// ms per frame since the thread started. Unnamed threads inherit the name of the thread
    /// that created them, so OpenCV's and rayon's worker threads count under the thread that
    /// first used them (`sg-detect`: the CNN; `sg-mapping`: rayon work of the mapping thread;
    /// the process name: the tracking thread and its OpenCV calls).
    pub threads_ms_per_frame: BTreeMap<String, f64>,
}

/// The detector of a run: `(detector, name)`, `None` for [`DetectorChoice::None`].
/// [`DetectorChoice::Annotations`] reads `<sequence_dir>/annotations.json`;
/// [`DetectorChoice::Auto`] does so when that file exists and loads the model otherwise.
pub fn open_detector(
    settings: &DetectionSettings,
    sequence_dir: &Path,
) -> anyhow::Result<Option<Box<dyn Detector>>> {
    let annotations = sequence_dir.join("annotations.json");
    let choice = match settings.detector {
        DetectorChoice::Auto if annotations.is_file() => DetectorChoice::Annotations,
        DetectorChoice::Auto => DetectorChoice::Model,
        c => c,
    };
    match choice {
        DetectorChoice::None => Ok(None),
        DetectorChoice::Annotations => {
            let detector =
                sg_detect::AnnotationDetector::open(&annotations).with_context(|| {
                    format!(
                        "--detector annotations needs {} (sg-sim writes it)",
                        annotations.display()
                    )
                })?;
            let detector = match settings.score_threshold {
                Some(t) => detector.with_score_threshold(t),
                None => detector,
            };
            Ok(Some(Box::new(detector)))
        }
        _ => open_model(settings).map(Some),
    }
}

#[cfg(feature = "opencv-dnn")]
fn open_model(settings: &DetectionSettings) -> anyhow::Result<Box<dyn Detector>> {
    use sg_detect::locate::{ModelSearch, DEFAULT_MODEL_NAME};
    use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
    let dir = ModelSearch::new(DEFAULT_MODEL_NAME)
        .with_explicit(settings.model.as_ref())
        .find()?;
    let config = DnnConfig {
        score_threshold: settings.score_threshold,
        threads: settings.threads,
        ..DnnConfig::default()
    };
    tracing::info!(model = %dir.display(), threads = settings.threads, "loading the detector");
    Ok(Box::new(OpenCvDetector::load(&dir, &config)?))
}

#[cfg(not(feature = "opencv-dnn"))]
fn open_model(_settings: &DetectionSettings) -> anyhow::Result<Box<dyn Detector>> {
    anyhow::bail!(
        "this sg-slam was built without the `opencv-dnn` feature: no CNN detector; use \
         --detector annotations or none"
    )
}

/// The running system (see the [module docs](self)).
pub struct System {
    settings: SystemSettings,
    tracker: Tracker,
    rejector: DynamicFeatureRejector,
    detector: Option<DetectionWorker>,
    detector_name: String,
    classes: ClassTable,
    last_submitted: Option<u64>,
    sender: Option<Sender<MappingMessage>>,
    /// Map corrections forwarded to the mapping thread so far.
    corrections_forwarded: usize,
    /// Keyframes sent to the mapping thread that were live in the tracker's map at the last
    /// look (with loop closing: the mapping thread keeps their clouds).
    mapped_keyframes: Vec<KeyFrameId>,
    mapping: Option<JoinHandle<anyhow::Result<MappingOutput>>>,
    records: Vec<FrameRecord>,
    memory: Vec<MemorySample>,
    started: Option<Instant>,
    cpu_at_start: Option<f64>,
    tracking_cpu_s: f64,
    last_tracked: Option<Instant>,
    stopped_early: bool,
    unreadable_frames: usize,
    save_map: Option<PathBuf>,
    map_file: MapFileSummary,
    /// The run directory, locked (see [`OutputDir`]); prepared at [`System::shutdown`] when
    /// not set before.
    out: Option<OutputDir>,
    input_checks: InputChecks,
    /// Raw depth values above this are no measurement (`Tracking.maxDepth`).
    max_raw_depth: u16,
}

impl System {
    /// Starts the detection thread (when `detector` is given) and the mapping thread.
    pub fn new(
        settings: SystemSettings,
        detector: Option<Box<dyn Detector>>,
    ) -> anyhow::Result<Self> {
        Self::with_map(settings, detector, None)
    }

    /// [`System::new`] continuing from a loaded map ([`map_file::load`]): the tracker starts
    /// on its keyframes and map points (and localises its first frame in it), the mapping
    /// thread on its octree, object database and cloud.
    pub fn with_map(
        mut settings: SystemSettings,
        detector: Option<Box<dyn Detector>>,
        map: Option<SystemMap>,
    ) -> anyhow::Result<Self> {
        let classes = detector
            .as_ref()
            .map_or_else(ClassTable::voc, |d| d.classes().clone());
        let tracker_settings = TrackerSettings {
            orb: settings.orb,
            max_frames_between_keyframes: settings.camera.fps.round().max(1.0) as u64,
            weak_tracking_inliers: settings.tracking.weak_tracking_inliers,
            local_mapping: if settings.mapping.synchronous_local_mapping {
                sg_tracking::LocalMappingMode::Synchronous
            } else {
                sg_tracking::LocalMappingMode::Thread
            },
            ..TrackerSettings::default()
        };
        let mut tracker = Tracker::new(tracker_settings, &settings.camera).with_context(|| {
            let d = &settings.camera.camera.distortion;
            format!(
                "creating the tracker for the camera of {} (distortion Camera.k1 {}, Camera.k2 \
                 {}, Camera.p1 {}, Camera.p2 {}, Camera.k3 {})",
                settings.source_name(),
                d.k1,
                d.k2,
                d.p1,
                d.p2,
                d.k3
            )
        })?;
        let mut map_summary = MapFileSummary::default();
        let initial = match map {
            Some(loaded) => {
                map_summary.loaded_bytes = Some(loaded.file_bytes);
                map_summary.load_ms = Some(loaded.load_time.as_secs_f64() * 1e3);
                tracker
                    .load_map(loaded.map)
                    .context("the loaded map does not fit this run's camera and ORB settings")?;
                Some(InitialMapping {
                    octree: loaded.octree,
                    objects: loaded.objects,
                    cloud: loaded.cloud,
                })
            }
            None => None,
        };
        // A lost frame is relocalised against the map (keyframe database over the project's
        // bundled ORB vocabulary) before a new map segment is considered.
        let vocabulary = Vocabulary::bundled().context("loading the bundled ORB vocabulary")?;
        tracker.enable_relocalisation(Arc::new(vocabulary), RelocalisationSettings::default());
        if settings.mapping.loop_closing {
            tracker
                .enable_loop_closing(LoopClosingSettings::default())
                .context("enabling loop closing")?;
        }
        settings.rejection.classifier.feature_budget = settings.orb.features;
        let rejector =
            DynamicFeatureRejector::new(settings.rejection, tracker.calibration().camera)
                .context("creating the dynamic-feature rejector")?;
        if detector.is_none() && settings.mode() == RejectionMode::Semantic {
            tracing::warn!("rejection mode `s` without a detector rejects nothing");
        }
        let detector_name = detector.as_ref().map_or("none".to_string(), |d| d.name());
        let mut input_checks = InputChecks::default();
        if let Some(d) = &detector {
            input_checks.detector_warnings = d.warnings();
        }
        for warning in &input_checks.detector_warnings {
            tracing::warn!("detector {detector_name}: {warning}");
        }
        let max_raw_depth = input_checks::max_raw_depth(
            settings.tracking.max_depth,
            settings.camera.depth_map_factor,
        );
        let detector = match detector {
            Some(d) => {
                let config = WorkerConfig {
                    timeout: settings.detection.timeout,
                    queue_capacity: settings.detection.lookahead + 2,
                    ..WorkerConfig::default()
                };
                Some(DetectionWorker::spawn(d, config).context("detection thread")?)
            }
            None => None,
        };
        if let Some(dir) = &settings.output.debug_images {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating the debug image folder {}", dir.display()))?;
        }
        let (sender, receiver) = bounded(settings.mapping.queue.max(1));
        let mapping_settings = settings.clone();
        let mapping_classes = classes.clone();
        let mapping = std::thread::Builder::new()
            .name("sg-mapping".into())
            .spawn(move || mapping_thread(receiver, mapping_settings, mapping_classes, initial))
            .context("starting the mapping thread")?;
        Ok(Self {
            settings,
            tracker,
            rejector,
            detector,
            detector_name,
            classes,
            last_submitted: None,
            sender: Some(sender),
            corrections_forwarded: 0,
            mapped_keyframes: Vec::new(),
            mapping: Some(mapping),
            records: Vec::new(),
            memory: Vec::new(),
            started: None,
            cpu_at_start: process_cpu_seconds(),
            tracking_cpu_s: 0.0,
            last_tracked: None,
            stopped_early: false,
            unreadable_frames: 0,
            save_map: None,
            map_file: map_summary,
            out: None,
            input_checks,
            max_raw_depth,
        })
    }

    /// Localisation-only mode (see [`Tracker::set_localization_only`]): no keyframes, so the
    /// tracking map, octree, objects and cloud stay as loaded.
    pub fn set_localization_only(&mut self, on: bool) {
        self.tracker.set_localization_only(on);
        self.map_file.localization_only = on;
    }

    /// Writes the whole map ([`map_file`]) to `path` at [`System::shutdown`].
    pub fn set_save_map(&mut self, path: Option<PathBuf>) {
        self.save_map = path;
    }

    /// Uses `out` (prepared and locked before the first frame) for the outputs of
    /// [`System::shutdown`].
    pub fn set_output_dir(&mut self, out: OutputDir) {
        self.out = Some(out);
    }

    /// Records the file a loaded map came from (for the summary).
    pub fn set_loaded_map_path(&mut self, path: &Path) {
        self.map_file.loaded = Some(path.to_path_buf());
    }

    /// Tells the mapping thread which of the keyframes it has were culled since the last look
    /// (so that it keeps one cloud per live keyframe, not one per keyframe ever made).
    fn forward_culled(&mut self) -> anyhow::Result<()> {
        if !self.settings.mapping.loop_closing || self.mapped_keyframes.is_empty() {
            return Ok(());
        }
        let mut culled = Vec::new();
        {
            let shared = self.tracker.map();
            let map = shared.read();
            self.mapped_keyframes.retain(|&id| {
                if map.keyframe(id).is_some() {
                    return true;
                }
                if let Some(live) = map.resolve_keyframe(id) {
                    culled.push((id, live));
                }
                false
            });
        }
        if !culled.is_empty() {
            self.send_to_mapping(MappingMessage::Culled(culled))?;
        }
        Ok(())
    }

    /// Sends `message` to the mapping thread (blocking when its queue is full); when that
    /// thread has stopped, the error says why.
    fn send_to_mapping(&mut self, message: MappingMessage) -> anyhow::Result<()> {
        let sent = self.sender.as_ref().map(|s| s.send(message).is_ok());
        if sent == Some(false) {
            return Err(self.mapping_stopped());
        }
        Ok(())
    }

    /// The error of a mapping thread that stopped early (it drops its receiver only when it
    /// returns): its own error or panic.
    fn mapping_stopped(&mut self) -> anyhow::Error {
        let stopped = anyhow!("the mapping thread stopped");
        match self.mapping.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e.context("the mapping thread stopped"),
            Some(Err(_)) => stopped.context("it panicked"),
            _ => stopped,
        }
    }

    /// Sends the tracker's new map corrections to the mapping thread.
    fn forward_corrections(&mut self) -> anyhow::Result<()> {
        let new: Vec<Arc<MapCorrection>> = self
            .tracker
            .map_corrections()
            .iter()
            .skip(self.corrections_forwarded)
            .map(|c| Arc::new(c.clone()))
            .collect();
        for correction in new {
            self.send_to_mapping(MappingMessage::Correction(correction))?;
            self.corrections_forwarded += 1;
        }
        Ok(())
    }

    /// Subscribes `sender` to the mapping thread's live outputs: every new keyframe's cloud
    /// (dynamic boxes masked, world frame) and, every `snapshot_every` keyframes (0: never), a
    /// [`MapSnapshot`] of the global cloud, the octree, the 2D grid and the confirmed
    /// objects. The updates of keyframes tracked after this call reach the channel. The
    /// mapping thread never waits for the subscriber: with a bounded channel (e.g.
    /// `crossbeam_channel::bounded(64)`) a subscriber that falls behind loses the newest
    /// updates (counted and logged), so it cannot slow down mapping or tracking. A later call
    /// replaces the subscription; dropping the receiver ends it. The final maps are those of
    /// [`System::shutdown`].
    pub fn subscribe_map_updates(
        &mut self,
        sender: Sender<MapUpdate>,
        snapshot_every: u64,
    ) -> anyhow::Result<()> {
        self.sender
            .as_ref()
            .ok_or_else(|| anyhow!("the mapping thread stopped"))?
            .send(MappingMessage::Subscribe(MapSubscriber {
                sender,
                snapshot_every,
                dropped: 0,
            }))
            .map_err(|_| anyhow!("the mapping thread stopped"))
    }

    /// The tracker (its map, loop closures, trajectory so far).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The settings in use.
    pub fn settings(&self) -> &SystemSettings {
        &self.settings
    }

    /// Frame records so far.
    pub fn records(&self) -> &[FrameRecord] {
        &self.records
    }

    /// Marks the run as stopped before the end of its input (reported in the summary).
    pub fn mark_stopped_early(&mut self) {
        self.stopped_early = true;
    }

    /// Submits frame `frame_id` to the detector ahead of [`System::track`] (pipelining); ids
    /// must increase. Without a detector this does nothing.
    pub fn submit_detection(&mut self, frame_id: u64, timestamp: f64, rgb: Arc<RgbImage>) {
        self.started.get_or_insert_with(Instant::now);
        if let Some(worker) = self.detector.as_mut() {
            if self.last_submitted.is_none_or(|last| frame_id > last) {
                worker.submit(frame_id, timestamp, rgb);
                self.last_submitted = Some(frame_id);
            }
        }
    }

    /// Tracks one registered RGB-D frame (`depth` raw, `width * height`).
    pub fn track(
        &mut self,
        frame_id: u64,
        timestamp: f64,
        rgb: Arc<RgbImage>,
        depth: Vec<u16>,
    ) -> anyhow::Result<&FrameRecord> {
        self.track_with_mask(frame_id, timestamp, rgb, depth, None)
    }

    /// [`track`](Self::track) with the frame's ground-truth dynamic mask (`> 127` where a
    /// moving object is the nearest surface, as sg-sim writes `masks/`): the rejected
    /// keypoints are scored against it ([`FrameRecord::mask_score`]). The mask is for scoring
    /// only and does not change what is tracked; one of another size than the frame is
    /// ignored.
    pub fn track_with_mask(
        &mut self,
        frame_id: u64,
        timestamp: f64,
        rgb: Arc<RgbImage>,
        mut depth: Vec<u16>,
        mask: Option<&image::GrayImage>,
    ) -> anyhow::Result<&FrameRecord> {
        self.started.get_or_insert_with(Instant::now);
        self.input_checks.check_depth(
            frame_id,
            &mut depth,
            self.max_raw_depth,
            self.settings.tracking.max_depth,
        );
        let start = Instant::now();
        let cpu_start = thread_cpu_seconds();
        let (w, h) = rgb.dimensions();
        self.submit_detection(frame_id, timestamp, rgb.clone());
        let grey =
            GrayImage::from_interleaved_rgb(w, h, rgb.as_raw(), self.settings.camera.rgb_order)
                .with_context(|| format!("frame {frame_id}"))?;
        let depth_image =
            DepthImage::new(w, h, depth.clone()).with_context(|| format!("frame {frame_id}"))?;
        // With `Rejection.overlapFlow` the LK of the keypoints into the previous image runs on
        // a second thread while they are described (same outcome as flow after extraction).
        let (mut features, flow) = self
            .rejector
            .extract_with_flow(&mut self.tracker, &grey)
            .with_context(|| format!("frame {frame_id}"))?;
        let orb = start.elapsed();
        let wait_start = Instant::now();
        let found = match self.detector.as_mut() {
            Some(worker) => worker.detections_for(frame_id),
            None => FrameDetections {
                frame_id,
                detections: Vec::new(),
                status: DetectionStatus::NotSubmitted,
                detector_time: Duration::ZERO,
            },
        };
        let detection_wait = wait_start.elapsed();
        let outcome = self
            .rejector
            .reject_rgbd_with_flow(
                &grey,
                &depth_image,
                self.settings.camera.depth_map_factor,
                &features.keypoints,
                &found.detections,
                &self.classes,
                flow,
            )
            .with_context(|| format!("dynamic-feature rejection of frame {frame_id}"))?;
        if let Some(dir) = &self.settings.output.debug_images {
            if frame_id % self.settings.output.debug_every.max(1) as u64 == 0 {
                let path = dir.join(format!("rejection_{frame_id:06}.png"));
                let image =
                    sg_tracking::rejection::draw_rejection(&rgb, &features.keypoints, &outcome);
                if let Err(e) = image.save(&path) {
                    tracing::warn!("debug image {}: {e}", path.display());
                }
            }
        }
        let mask_score = mask.filter(|m| m.dimensions() == (w, h)).map(|mask| {
            let mut score = MaskScore::default();
            for (i, k) in features.keypoints.iter().enumerate() {
                score.add(
                    mask,
                    k.x,
                    k.y,
                    outcome.keep[i],
                    outcome
                        .labels
                        .get(i)
                        .copied()
                        .unwrap_or(sg_geometry::FeatureLabel::Static),
                    outcome.layers.get(i).copied(),
                );
            }
            score
        });
        let flow = outcome.kept_previous_points();
        features.retain_flagged(&outcome.keep);
        let mut report = self
            .tracker
            .track_features_with_flow(features, &depth_image, timestamp, Some(&flow))
            .with_context(|| format!("tracking frame {frame_id} (t = {timestamp})"))?;
        // The wait for the overlapped flow is the rejection stage's (in its `time`).
        report.times.orb = orb.saturating_sub(outcome.stats.lk_wait);
        report.times.total = start.elapsed();
        if let (Some(a), Some(b)) = (cpu_start, thread_cpu_seconds()) {
            self.tracking_cpu_s += (b - a).max(0.0);
        }
        let detections = found.detections.len();
        let boxes_of_frame = (found.status == DetectionStatus::Ok).then_some(found.frame_id);
        if report.keyframe {
            if let Some(world_from_camera) = report.world_from_camera {
                let message = KeyframeMessage {
                    frame_id,
                    timestamp,
                    rgb,
                    depth,
                    world_from_camera,
                    detections: found.detections,
                    keyframe_id: report.keyframe_id,
                };
                let keyframe_id = message.keyframe_id;
                // Blocks when the mapping thread is `queue` keyframes behind (back-pressure).
                self.send_to_mapping(MappingMessage::Keyframe(Box::new(message)))?;
                if let Some(id) = keyframe_id.filter(|_| self.settings.mapping.loop_closing) {
                    self.mapped_keyframes.push(id);
                    // Every 10 keyframes: a look under the map's read lock.
                    if self.mapped_keyframes.len() % 10 == 0 {
                        self.forward_culled()?;
                    }
                }
            }
        }
        // Loops closed (or global BAs written back) while tracking this frame: after the
        // keyframes they correct.
        self.forward_corrections()?;
        self.records.push(FrameRecord {
            frame_id,
            report,
            rejection: outcome.stats,
            detection_status: found.status,
            detections,
            detector_time: found.detector_time,
            detection_wait,
            load_wait: Duration::ZERO,
            boxes_of_frame,
            mask_score,
        });
        self.last_tracked = Some(Instant::now());
        if self.records.len() % 100 == 1 {
            if let Some((rss, _)) = memory_mib() {
                self.memory.push(MemorySample {
                    frame: self.records.len(),
                    rss_mib: rss,
                    keyframes: self.tracker.map().read().keyframe_count(),
                });
            }
        }
        self.records
            .last()
            .ok_or_else(|| anyhow!("no frame record"))
    }

    /// Drains the mapping queue, stops the threads and writes every output into `out_dir`.
    /// `groundtruth` (when given) is used for the ATE and the report's plots;
    /// `groundtruth_objects` (the simulator's `objects.json` content) for the object table.
    pub fn shutdown(
        mut self,
        out_dir: &Path,
        groundtruth: Option<&Trajectory>,
        groundtruth_objects: Option<&serde_json::Value>,
    ) -> anyhow::Result<RunSummary> {
        let out = match self.out.take() {
            Some(out) if out.path() == out_dir => out,
            _ => OutputDir::prepare(out_dir)?,
        };
        // The last keyframes are checked for loops and a global BA still running is waited
        // for, so that the trajectory and the maps get every correction.
        self.tracker.finish_loop_closing();
        self.forward_corrections()?;
        drop(self.sender.take());
        let output = self
            .mapping
            .take()
            .ok_or_else(|| anyhow!("mapping thread already joined"))?
            .join()
            .map_err(|_| anyhow!("the mapping thread panicked"))??;
        let threads = live_threads_cpu_seconds();
        let detection_cpu_s = self
            .detector
            .as_ref()
            .and_then(|_| threads.get("sg-detect").copied());
        let worker_stats = self.detector.take().map(|d| d.shutdown());
        let frames_done = self.records.len().max(1) as f64;
        let per_frame = |s: Option<f64>| s.map(|s| s * 1e3 / frames_done);
        let process_s = match (self.cpu_at_start, process_cpu_seconds()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        let cpu = CpuTimes {
            process_s,
            process_ms_per_frame: per_frame(process_s),
            tracking_ms_per_frame: per_frame(Some(self.tracking_cpu_s)),
            detection_ms_per_frame: per_frame(detection_cpu_s),
            mapping_ms_per_frame: per_frame(output.cpu_s),
            threads_ms_per_frame: threads
                .iter()
                .map(|(name, s)| (name.clone(), s * 1e3 / frames_done))
                .collect(),
        };

        let to_trajectory = |poses: Vec<(f64, Isometry3<f64>)>| {
            Trajectory::new(
                poses
                    .into_iter()
                    .map(|(t, pose)| StampedPose::new(t, pose))
                    .collect(),
            )
        };
        let camera_trajectory = to_trajectory(self.tracker.camera_trajectory());
        let keyframe_trajectory = to_trajectory(self.tracker.keyframe_trajectory());
        let mut outputs = OutputsReport::default();
        out.write_map_files(
            outputs::MapFiles {
                camera_trajectory: &camera_trajectory,
                keyframe_trajectory: &keyframe_trajectory,
                objects_json: &output.objects_json,
                tree: &output.tree,
                cloud: &output.cloud,
                grid: occupancy_grid(&output.tree, &output.cloud, &self.settings.mapping),
                frames_csv: frames_csv(&self.records),
            },
            &mut outputs,
        );

        let evaluation = groundtruth.and_then(|gt| {
            match evaluate(gt, &camera_trajectory, &EvaluationOptions::default()) {
                Ok(e) => Some(e),
                Err(e) => {
                    tracing::warn!("ATE not computed: {e}");
                    None
                }
            }
        });
        let records = &self.records;
        let stage = |f: &dyn Fn(&FrameRecord) -> Duration| {
            Percentiles::of(records.iter().map(|r| f(r).as_secs_f64() * 1e3).collect())
        };
        let mut stage_ms = BTreeMap::new();
        for (name, p) in [
            ("load wait", stage(&|r| r.load_wait)),
            ("orb", stage(&|r| r.report.times.orb)),
            ("detection wait", stage(&|r| r.detection_wait)),
            ("rejection", stage(&|r| r.rejection.time)),
            ("rejection: lk", stage(&|r| r.rejection.lk_time)),
            ("rejection: lk wait", stage(&|r| r.rejection.lk_wait)),
            ("rejection: classify", stage(&|r| r.rejection.classify_time)),
            ("matching", stage(&|r| r.report.times.matching)),
            ("pose", stage(&|r| r.report.times.pose)),
            ("local map", stage(&|r| r.report.times.local_map)),
            ("keyframe", stage(&|r| r.report.times.keyframe)),
            ("tracking total", stage(&|r| r.report.times.total)),
        ] {
            stage_ms.insert(name.to_string(), p);
        }
        let mapping_mean_ms = if output.per_keyframe_ms.is_empty() {
            0.0
        } else {
            output.per_keyframe_ms.iter().sum::<f64>() / output.per_keyframe_ms.len() as f64
        };
        let fitted: Vec<usize> = records
            .iter()
            .filter(|r| r.rejection.fundamental_inliers > 0)
            .map(|r| r.rejection.fundamental_inliers)
            .collect();
        let rejection = RejectionTotals {
            mode: self.settings.mode().to_string(),
            keypoints_before: records.iter().map(|r| r.rejection.keypoints_before).sum(),
            keypoints_after: records.iter().map(|r| r.rejection.keypoints_after).sum(),
            dynamic: records.iter().map(|r| r.rejection.dynamic).sum(),
            mean_fundamental_inliers: if fitted.is_empty() {
                0.0
            } else {
                fitted.iter().sum::<usize>() as f64 / fitted.len() as f64
            },
            no_previous_frame: records
                .iter()
                .filter(|r| r.rejection.no_previous_frame)
                .count(),
            fit_fallbacks: records.iter().filter(|r| r.rejection.fit_fallback).count(),
            survivor_fallbacks: records
                .iter()
                .filter(|r| r.rejection.survivor_fallback)
                .count(),
            detector_failures: if worker_stats.is_some() {
                records
                    .iter()
                    .filter(|r| r.detection_status != DetectionStatus::Ok)
                    .count()
            } else {
                0
            },
            time_ms: (!records.is_empty()).then(|| stage(&|r| r.rejection.time)),
            against_masks: MaskTotals::of(records),
        };
        let ran: Vec<f64> = records
            .iter()
            .filter(|r| r.detection_status == DetectionStatus::Ok)
            .map(|r| r.detector_time.as_secs_f64() * 1e3)
            .collect();
        let w = worker_stats.unwrap_or_default();
        let detection = DetectionTotals {
            detector: self.detector_name.clone(),
            submitted: w.submitted,
            completed: w.completed,
            failed: w.failed,
            timed_out: w.timed_out,
            dropped: w.dropped,
            skipped: w.skipped,
            detector_ms: (!ran.is_empty()).then(|| Percentiles::of(ran)),
        };
        let tracking_wall_s = match (self.started, self.last_tracked) {
            (Some(s), Some(l)) => l.duration_since(s).as_secs_f64(),
            _ => 0.0,
        };
        let mut summary = RunSummary {
            frames: records.len(),
            stopped_early: self.stopped_early,
            unreadable_frames: self.unreadable_frames,
            tracked: records
                .iter()
                .filter(|r| r.report.state == TrackingState::Ok)
                .count(),
            lost: records
                .iter()
                .filter(|r| r.report.state == TrackingState::Lost)
                .count(),
            keyframes: output.keyframes,
            map_keyframes: keyframe_trajectory.len(),
            ate_rmse: evaluation.as_ref().map(|e| e.ape_translation.rmse),
            objects: output.objects.len(),
            cloud_points: output.cloud.len(),
            octree_leaves: output.tree.num_leaves(),
            loops_closed: output.loop_corrections,
            global_bundle_adjustments: output.global_ba_corrections,
            loop_correction_ms: output.times.loop_correction.as_secs_f64() * 1e3,
            tracking_median_ms: stage_ms
                .get("tracking total")
                .map_or(f64::NAN, |p| p.median),
            stage_ms,
            mapping_mean_ms,
            mapping_stage_ms: [
                ("cloud", output.times.cloud),
                ("voxel+SOR", output.times.filter),
                ("octree", output.times.octree),
                ("semantic", output.times.semantic),
            ]
            .into_iter()
            .map(|(name, total)| {
                let per_keyframe = total.as_secs_f64() * 1e3 / output.keyframes.max(1) as f64;
                (name.to_string(), per_keyframe)
            })
            .collect(),
            wall_s: 0.0,
            tracking_wall_s,
            fps: if tracking_wall_s > 0.0 {
                records.len() as f64 / tracking_wall_s
            } else {
                0.0
            },
            features_rejected: rejection.dynamic,
            rejection,
            detection,
            cpu,
            peak_rss_mib: memory_mib().map(|m| m.1),
            memory: self.memory.clone(),
            unknown_settings_keys: self.settings.unknown_keys.clone(),
            out_dir: out_dir.to_path_buf(),
            map_file: self.map_file.clone(),
            input_checks: self.input_checks.clone(),
            outputs: OutputsReport::default(),
        };
        summary.wall_s = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        let html = report::render_report(&report::ReportInput {
            summary: &summary,
            records: &self.records,
            evaluation: evaluation.as_ref(),
            camera_trajectory: &camera_trajectory,
            mapping_times: &output.times,
            objects: &output.objects,
            groundtruth_objects,
        });
        out.write_recorded(&mut outputs, "report.html", Ok(html.into_bytes()));
        // The map file after the run's outputs: a failure to save it loses nothing else.
        if let Some(map_path) = self.save_map.clone() {
            let t = Instant::now();
            let saved = map_file::save(
                &map_path,
                &self.tracker.map().read(),
                &output.tree,
                &output.objects_json,
                &output.cloud,
            );
            let name = map_path.display().to_string();
            match saved {
                Ok(bytes) => {
                    self.map_file.saved = Some(map_path);
                    self.map_file.saved_bytes = Some(bytes);
                    self.map_file.save_ms = Some(t.elapsed().as_secs_f64() * 1e3);
                    out.log_written(&name);
                    outputs.record(&name, Ok(()));
                }
                Err(e) => outputs.record(&name, Err(e)),
            }
            summary.map_file = self.map_file.clone();
        }
        summary.wall_s = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        summary.peak_rss_mib = memory_mib().map(|m| m.1);
        summary.outputs = outputs.clone();
        let json = serde_json::to_string_pretty(&summary).map_err(anyhow::Error::from);
        out.write_recorded(&mut outputs, "summary.json", json.map(String::into_bytes));
        summary.outputs = outputs;
        if summary.outputs.complete() {
            Ok(summary)
        } else {
            Err(IncompleteOutputs {
                summary: Box::new(summary),
            }
            .into())
        }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `frames.csv`: one line per frame with the tracker's state and counts, the rejection stage's
/// statistics and the stage times (ms).
fn frames_csv(records: &[FrameRecord]) -> String {
    let mut csv = String::from(
        "index,timestamp,state,keypoints_before,keypoints_after,dynamic,lk_failed,border_rejected,\
         appearance_rejected,regions,f_inliers,no_previous_frame,fit_fallback,survivor_fallback,\
         detections,detection_status,keypoints_with_depth,inliers,keyframe,new_segment,\
         load_wait_ms,orb_ms,detection_wait_ms,detector_ms,rejection_ms,lk_ms,lk_wait_ms,\
         classify_ms,matching_ms,pose_ms,local_map_ms,keyframe_ms,tracking_ms,boxes_of_frame,\
         mask_tp,mask_fp,mask_fn\n",
    );
    for r in records {
        let (t, j) = (&r.report.times, &r.rejection);
        let mask = |count: fn(&MaskScore) -> usize| {
            r.mask_score
                .as_ref()
                .map_or(String::new(), |m| count(m).to_string())
        };
        let status = match &r.detection_status {
            DetectionStatus::Ok => "ok",
            DetectionStatus::Failed { .. } => "failed",
            DetectionStatus::Panicked(_) => "panicked",
            DetectionStatus::TimedOut => "timed_out",
            DetectionStatus::Dropped => "dropped",
            DetectionStatus::Superseded => "superseded",
            DetectionStatus::NotSubmitted => "none",
        };
        let _ = writeln!(
            csv,
            "{},{},{:?},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{},{},{}",
            r.frame_id,
            r.report.timestamp,
            r.report.state,
            j.keypoints_before,
            j.keypoints_after,
            j.dynamic,
            j.lk_failed,
            j.border_rejected,
            j.appearance_rejected,
            j.regions,
            j.fundamental_inliers,
            u8::from(j.no_previous_frame),
            u8::from(j.fit_fallback),
            u8::from(j.survivor_fallback),
            r.detections,
            status,
            r.report.keypoints_with_depth,
            r.report.inliers,
            u8::from(r.report.keyframe),
            u8::from(r.report.new_segment),
            ms(r.load_wait),
            ms(t.orb),
            ms(r.detection_wait),
            ms(r.detector_time),
            ms(j.time),
            ms(j.lk_time),
            ms(j.lk_wait),
            ms(j.classify_time),
            ms(t.matching),
            ms(t.pose),
            ms(t.local_map),
            ms(t.keyframe),
            ms(t.total),
            r.boxes_of_frame.map_or(String::new(), |f| f.to_string()),
            mask(|m| m.true_positives),
            mask(|m| m.false_positives),
            mask(|m| m.false_negatives),
        );
    }
    csv
}

/// What the mapping thread continues from (a loaded map).
struct InitialMapping {
    octree: Option<OcTree>,
    objects: Option<sg_semantic::ObjectDatabase>,
    cloud: Option<PointCloud>,
}

fn mapping_thread(
    receiver: Receiver<MappingMessage>,
    settings: SystemSettings,
    classes: ClassTable,
    initial: Option<InitialMapping>,
) -> anyhow::Result<MappingOutput> {
    let (initial_octree, initial_objects, initial_cloud) = match initial {
        Some(i) => (i.octree, i.objects, i.cloud),
        None => (None, None, None),
    };
    let m = &settings.mapping;
    let camera = settings.camera.camera;
    let depth_factor = settings.camera.depth_map_factor;
    let projector = DepthProjector::new(camera, depth_factor)?
        .with_stride(m.stride)?
        .with_depth_range(m.min_depth, m.max_depth)?;
    let voxel = VoxelGrid::new(m.voxel_leaf)?;
    let sor = StatisticalOutlierRemoval::new(m.sor_mean_k, m.sor_std_mul)?;
    let mut tree = match initial_octree {
        Some(tree) => tree,
        None => OcTree::new(m.octree_resolution)?,
    };
    let mut mapper = ObjectMapper::new(
        camera,
        depth_factor,
        classes.clone(),
        MapperConfig::default(),
    )?;
    let objects_loaded = initial_objects.is_some();
    if let Some(objects) = initial_objects {
        mapper = mapper.with_database(objects);
    }
    let mut cloud = initial_cloud.unwrap_or_else(PointCloud::new_colored);
    let mut times = MappingTimes::default();
    let mut per_keyframe_ms = Vec::new();
    let mut keyframes = 0u64;
    let mut since_compaction = 0usize;
    // With loop closing, every keyframe's filtered cloud is kept in its camera frame so that a
    // loop can re-place it; what a loaded map brought is the base the rebuild starts from.
    let mut placed: Vec<PlacedKeyframe> = Vec::new();
    let base = m.loop_closing.then(|| (tree.clone(), cloud.clone()));
    let mut loop_corrections = 0usize;
    // Keyframes moved since the octree and the cloud were built: rebuild at the end.
    let mut stale = false;
    let mut global_ba_corrections = 0usize;
    let mut subscriber: Option<MapSubscriber> = None;
    for message in receiver {
        let message = match message {
            MappingMessage::Keyframe(message) => message,
            MappingMessage::Subscribe(s) => {
                subscriber = Some(s);
                continue;
            }
            MappingMessage::Culled(culled) => {
                if base.is_some() {
                    let t = Instant::now();
                    let merged = merge_culled(&mut placed, &culled, &voxel)?;
                    times.culled_merge += t.elapsed();
                    tracing::debug!("{merged} culled keyframe clouds merged into live keyframes");
                }
                continue;
            }
            MappingMessage::Correction(correction) => {
                if base.is_none() {
                    continue;
                }
                let t = Instant::now();
                let motions = replace_keyframes(&mut placed, &correction.corrections);
                let moved = motions.iter().filter(|m| m.is_some()).count();
                // Objects (of this run: a loaded map's objects refer to keyframes of another
                // run) move with the keyframes that saw them.
                let objects_moved = if m.semantic && !objects_loaded {
                    mapper.correct_objects(|o| object_motion(&motions, o))
                } else {
                    0
                };
                // The octree and the global cloud are rebuilt once, when the keyframes stop
                // moving (at the end of the run): a loop is soon followed by its global BA.
                stale = true;
                times.loop_correction += t.elapsed();
                match correction.cause {
                    CorrectionCause::Loop { .. } => loop_corrections += 1,
                    CorrectionCause::GlobalBundleAdjustment => global_ba_corrections += 1,
                }
                tracing::info!(
                    "{:?}: {moved} of {} keyframe clouds re-placed, {objects_moved} objects moved",
                    correction.cause,
                    placed.len(),
                );
                continue;
            }
        };
        let start = Instant::now();
        let (w, h) = message.rgb.dimensions();
        let depth = sg_pointcloud::DepthImage {
            data: &message.depth,
            width: w,
            height: h,
        };
        let rgb = sg_pointcloud::RgbImage {
            data: message.rgb.as_raw(),
            width: w,
            height: h,
        };
        let dynamic_boxes = message
            .detections
            .iter()
            .filter(|d| classes.is_dynamic(d.class_id))
            .map(|d| PixelBox::new(d.bbox.x, d.bbox.y, d.bbox.right(), d.bbox.bottom()));
        let t = Instant::now();
        let local = projector.project(
            depth,
            Some(rgb),
            &FrameOptions::new().exclude(dynamic_boxes),
        )?;
        times.cloud += t.elapsed();
        let t = Instant::now();
        let mut local = voxel.filter(&local)?;
        if local.len() > m.sor_mean_k {
            local = sor.filter(&local)?;
        }
        if base.is_some() {
            placed.push(PlacedKeyframe {
                keyframe_id: message.keyframe_id,
                world_from_camera: message.world_from_camera,
                camera_cloud: local.clone(),
            });
        }
        local.transform(&message.world_from_camera);
        times.filter += t.elapsed();
        if !stale {
            let t = Instant::now();
            let points: Vec<Point3<f32>> = local
                .points()
                .iter()
                .map(|p| Point3::new(p[0], p[1], p[2]))
                .collect();
            let origin = message.world_from_camera.translation.vector.cast::<f32>();
            tree.insert_scan(&points, Point3::from(origin), m.octree_max_range);
            times.octree += t.elapsed();
            cloud.extend_from(&local);
            since_compaction += local.len();
            // Keep the global cloud at one point per voxel: compact once it has doubled.
            if since_compaction > cloud.len() / 2 && cloud.len() > 200_000 {
                cloud = voxel.filter(&cloud)?;
                since_compaction = 0;
            }
        }
        if m.semantic {
            let t = Instant::now();
            let keyframe = Keyframe {
                id: keyframes,
                rgb: Some(rgb),
                depth,
                world_from_camera: message.world_from_camera,
                detections: &message.detections,
            };
            if let Err(e) = mapper.process_keyframe(&keyframe) {
                tracing::warn!("semantic mapping of frame {}: {e}", message.frame_id);
            }
            times.semantic += t.elapsed();
        }
        keyframes += 1;
        if let Some(s) = subscriber.as_mut() {
            let mut alive = s.send(MapUpdate::KeyframeCloud(Arc::new(KeyframeCloud {
                frame_id: message.frame_id,
                timestamp: message.timestamp,
                world_from_camera: message.world_from_camera,
                cloud: local,
            })));
            if alive && s.snapshot_every > 0 && keyframes % s.snapshot_every == 0 {
                if let (true, Some((base_tree, base_cloud))) = (stale, &base) {
                    // Moved keyframes are re-placed before the maps are shown; keyframes that
                    // follow go on into the rebuilt maps as usual.
                    let t = Instant::now();
                    (tree, cloud) =
                        rebuild_maps(&placed, base_tree, base_cloud, &voxel, m.octree_max_range)?;
                    since_compaction = 0;
                    stale = false;
                    times.loop_correction += t.elapsed();
                }
                let snapshot_cloud = voxel.filter(&cloud)?;
                let grid = match occupancy_grid(&tree, &snapshot_cloud, m) {
                    Ok(grid) => Some(grid),
                    Err(e) => {
                        tracing::debug!("map snapshot at keyframe {keyframes}: no grid ({e})");
                        None
                    }
                };
                alive = s.send(MapUpdate::Snapshot(Arc::new(MapSnapshot {
                    keyframes,
                    timestamp: message.timestamp,
                    octree: tree.clone(),
                    grid,
                    objects: mapper.database().confirmed().cloned().collect(),
                    corrections: loop_corrections + global_ba_corrections,
                    cloud: snapshot_cloud,
                })));
            }
            if !alive {
                tracing::info!("map updates: the subscriber went away");
                subscriber = None;
            }
        }
        per_keyframe_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    if let (true, Some((base_tree, base_cloud))) = (stale, &base) {
        let t = Instant::now();
        let (new_tree, new_cloud) =
            rebuild_maps(&placed, base_tree, base_cloud, &voxel, m.octree_max_range)?;
        tree = new_tree;
        cloud = new_cloud;
        times.loop_correction += t.elapsed();
        tracing::info!(
            "octree and cloud rebuilt from {} corrected keyframe clouds in {:.0} ms",
            placed.len(),
            t.elapsed().as_secs_f64() * 1e3
        );
    }
    // A run without keyframes (localisation only) keeps a loaded cloud as it is.
    let cloud = if keyframes > 0 {
        voxel.filter(&cloud)?
    } else {
        cloud
    };
    let objects = mapper.database().confirmed().cloned().collect();
    Ok(MappingOutput {
        cloud,
        tree,
        objects,
        objects_json: mapper.database().to_json(),
        keyframes,
        times,
        per_keyframe_ms,
        cpu_s: thread_cpu_seconds(),
        loop_corrections,
        global_ba_corrections,
    })
}

/// A keyframe's filtered cloud in its camera frame and where it is placed in the world.
struct PlacedKeyframe {
    keyframe_id: Option<KeyFrameId>,
    world_from_camera: Isometry3<f64>,
    /// Empty once the keyframe was culled and its points merged into a live keyframe's.
    camera_cloud: PointCloud,
}

/// Merges the cloud of each culled keyframe into that of the live keyframe standing for it
/// (in the live keyframe's camera frame, at their current placements; voxel grid after), so
/// the kept clouds follow the map's live keyframes instead of every keyframe ever made. The
/// culled entry stays, with an empty cloud, so that indices (the semantic mapper's keyframe
/// numbers) and its pose for object motions are kept. A culled keyframe whose live keyframe
/// this thread does not have (a loaded map's) keeps its cloud. Returns how many were merged.
fn merge_culled(
    placed: &mut [PlacedKeyframe],
    culled: &[(KeyFrameId, KeyFrameId)],
    voxel: &VoxelGrid,
) -> anyhow::Result<usize> {
    let index: BTreeMap<KeyFrameId, usize> = placed
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.keyframe_id.map(|id| (id, i)))
        .collect();
    let mut merged = 0;
    for (culled_id, live_id) in culled {
        let (Some(&c), Some(&l)) = (index.get(culled_id), index.get(live_id)) else {
            continue;
        };
        if c == l || placed[c].camera_cloud.is_empty() {
            continue;
        }
        let live_from_culled = placed[l].world_from_camera.inverse() * placed[c].world_from_camera;
        let moved = placed[c].camera_cloud.transformed(&live_from_culled);
        let mut cloud = std::mem::replace(&mut placed[l].camera_cloud, PointCloud::new_colored());
        cloud.extend_from(&moved);
        placed[l].camera_cloud = voxel.filter(&cloud)?;
        placed[c].camera_cloud = PointCloud::new_colored();
        merged += 1;
    }
    Ok(merged)
}

/// Re-places every keyframe after a correction: a keyframe still in the tracker's map takes its
/// corrected pose (which also carries every bundle-adjustment refinement since it was
/// created); one the tracker culled since moves with the nearest corrected keyframe (in
/// creation order). Returns each keyframe's world-to-world motion (`None`: did not move).
fn replace_keyframes(
    placed: &mut [PlacedKeyframe],
    corrections: &[KeyFrameCorrection],
) -> Vec<Option<Isometry3<f64>>> {
    let corrections: BTreeMap<KeyFrameId, _> =
        corrections.iter().map(|c| (c.keyframe, c)).collect();
    let mut motions = Vec::with_capacity(placed.len());
    for keyframe in placed.iter_mut() {
        motions.push(None);
        let Some(id) = keyframe.keyframe_id else {
            continue;
        };
        let new_pose = match corrections.get(&id) {
            Some(c) => c.world_from_camera_after,
            None => {
                let before = corrections
                    .range(..id)
                    .next_back()
                    .map(|(k, c)| (id.0 - k.0, c));
                let after = corrections.range(id..).next().map(|(k, c)| (k.0 - id.0, c));
                let nearest = match (before, after) {
                    (Some(b), Some(a)) => Some(if b.0 <= a.0 { b.1 } else { a.1 }),
                    (b, a) => b.or(a).map(|x| x.1),
                };
                let Some(c) = nearest else { continue };
                c.world_from_camera_after
                    * c.world_from_camera_before.inverse()
                    * keyframe.world_from_camera
            }
        };
        if (new_pose.translation.vector - keyframe.world_from_camera.translation.vector).norm()
            > 1e-9
            || new_pose
                .rotation
                .angle_to(&keyframe.world_from_camera.rotation)
                > 1e-12
        {
            if let Some(last) = motions.last_mut() {
                *last = Some(new_pose * keyframe.world_from_camera.inverse());
            }
        }
        keyframe.world_from_camera = new_pose;
    }
    motions
}

/// The motion of an object after a correction: half-way between those of the first and the
/// last keyframe that saw it (an object fused over many keyframes cannot be split back into
/// their measurements; one seen over a short stretch moves with it exactly). Keyframe ids of
/// the semantic mapper are indices into `motions`.
fn object_motion(
    motions: &[Option<Isometry3<f64>>],
    object: &SemanticObject,
) -> Option<Isometry3<f64>> {
    let at = |k: u64| {
        usize::try_from(k)
            .ok()
            .and_then(|i| motions.get(i))
            .map(|m| m.unwrap_or_else(Isometry3::identity))
    };
    let (first, last) = (at(object.first_keyframe)?, at(object.last_keyframe)?);
    let motion = first.lerp_slerp(&last, 0.5);
    (motion.translation.vector.norm() > 1e-12 || motion.rotation.angle() > 1e-12).then_some(motion)
}

/// The octree and the global cloud rebuilt from the keyframe clouds at their current places
/// (on top of what a loaded map brought).
fn rebuild_maps(
    placed: &[PlacedKeyframe],
    base_tree: &OcTree,
    base_cloud: &PointCloud,
    voxel: &VoxelGrid,
    max_range: Option<f64>,
) -> anyhow::Result<(OcTree, PointCloud)> {
    let mut tree = base_tree.clone();
    let mut cloud = base_cloud.clone();
    for keyframe in placed {
        let world = keyframe
            .camera_cloud
            .transformed(&keyframe.world_from_camera);
        let points: Vec<Point3<f32>> = world
            .points()
            .iter()
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect();
        let origin = keyframe.world_from_camera.translation.vector.cast::<f32>();
        tree.insert_scan(&points, Point3::from(origin), max_range);
        cloud.extend_from(&world);
    }
    Ok((tree, voxel.filter(&cloud)?))
}

/// The 2D grid: up is the first camera's -y; the floor height is the 2nd percentile of the
/// cloud's heights (the lowest surfaces seen).
fn occupancy_grid(
    tree: &OcTree,
    cloud: &PointCloud,
    m: &MappingSettings,
) -> anyhow::Result<OccupancyGrid2D> {
    let mut heights: Vec<f32> = cloud.points().iter().map(|p| -p[1]).collect();
    heights.sort_by(f32::total_cmp);
    let floor = heights.get(heights.len() / 50).copied().unwrap_or(0.0) as f64;
    let mut projection = GridProjection::with_up(-Vector3::y(), Point3::new(0.0, -floor, 0.0))?;
    projection.min_height = m.grid_min_height;
    projection.max_height = m.grid_max_height;
    projection.ground = GroundRemoval::BelowHeight {
        height: m.grid_min_height,
    };
    let (grid, _) = OccupancyGrid2D::from_map(tree, &projection)?;
    Ok(grid)
}

/// `(class, centre)` of every object of a sg-sim `objects.json` value (others are skipped).
pub fn groundtruth_object_list(value: &serde_json::Value) -> Vec<(String, [f64; 3])> {
    let Some(objects) = value.get("objects").and_then(|o| o.as_array()) else {
        return Vec::new();
    };
    objects
        .iter()
        .filter_map(|o| {
            let class = o.get("class")?.as_str()?.to_string();
            let c = o.get("centre")?.as_array()?;
            let centre = [
                c.first()?.as_f64()?,
                c.get(1)?.as_f64()?,
                c.get(2)?.as_f64()?,
            ];
            Some((class, centre))
        })
        .collect()
}

/// Objects against ground truth: each ground-truth object is found when a mapped object of its
/// class has its centre within `radius`; each mapped object is matched to at most one
/// ground-truth object (greedy by distance).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ObjectMatch {
    /// Ground-truth objects.
    pub groundtruth: usize,
    /// Mapped (confirmed) objects.
    pub mapped: usize,
    /// Ground-truth objects with a mapped object of the same class within the radius.
    pub found: usize,
    /// Mapped objects with no ground-truth object.
    pub false_objects: usize,
    /// Mean centre distance of the found pairs, metres.
    pub mean_centre_error: f64,
}

/// Compares mapped objects with ground-truth `(class, centre)` pairs.
pub fn match_objects(
    mapped: &[SemanticObject],
    groundtruth: &[(String, [f64; 3])],
    radius: f64,
) -> ObjectMatch {
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, o) in mapped.iter().enumerate() {
        for (j, (class, c)) in groundtruth.iter().enumerate() {
            if &o.class == class {
                let d = ((o.centre[0] - c[0]).powi(2)
                    + (o.centre[1] - c[1]).powi(2)
                    + (o.centre[2] - c[2]).powi(2))
                .sqrt();
                if d <= radius {
                    candidates.push((d, i, j));
                }
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_mapped, mut used_gt) =
        (vec![false; mapped.len()], vec![false; groundtruth.len()]);
    let (mut found, mut sum) = (0, 0.0);
    for (d, i, j) in candidates {
        if !used_mapped[i] && !used_gt[j] {
            used_mapped[i] = true;
            used_gt[j] = true;
            found += 1;
            sum += d;
        }
    }
    ObjectMatch {
        groundtruth: groundtruth.len(),
        mapped: mapped.len(),
        found,
        false_objects: used_mapped.iter().filter(|u| !**u).count(),
        mean_centre_error: if found > 0 {
            sum / found as f64
        } else {
            f64::NAN
        },
    }
}

/// Options of [`run_sequence`].
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Settings; `None`: the sequence's `camera.yaml` (sg-sim writes one).
    pub settings: Option<SystemSettings>,
    /// Detector; `None`: opened from the settings' [`DetectionSettings`] by [`open_detector`].
    pub detector: Option<Box<dyn Detector>>,
    /// Process only the first N frames.
    pub frames: Option<usize>,
    /// When set (by a Ctrl-C handler, say), no further frame is read and the run shuts down,
    /// writing every output.
    pub stop: Option<Arc<AtomicBool>>,
    /// Called with (frames done, frames to do) after every frame.
    pub progress: Option<&'a dyn Fn(usize, usize)>,
    /// Start from this map file ([`map_file`]).
    pub load_map: Option<PathBuf>,
    /// Write the whole map to this file at the end.
    pub save_map: Option<PathBuf>,
    /// Track against the loaded map without changing it (needs `load_map`).
    pub localization_only: bool,
    /// Live map updates to this channel, with a snapshot every this many keyframes
    /// ([`System::subscribe_map_updates`]).
    pub map_updates: Option<(Sender<MapUpdate>, u64)>,
    /// Shared with the caller: the outputs written so far.
    pub output_log: Option<OutputLog>,
}

struct LoadedFrame {
    index: usize,
    timestamp: f64,
    rgb: Arc<RgbImage>,
    depth: Vec<u16>,
    mask: Option<image::GrayImage>,
}

/// Runs the whole system on a TUM-layout sequence (optionally only its first frames) and
/// writes every output into `out_dir`. Before the first frame the settings are validated
/// ([`SystemSettings::validate`]), `out_dir` is created and locked ([`OutputDir::prepare`]),
/// the `save_map` target is checked ([`outputs::check_map_target`]) and the first frame's
/// image size is compared with the settings' `Camera.width` x `Camera.height`. Frames are
/// decoded on a loader thread and submitted to the detector `Detection.lookahead` frames ahead
/// (see the [module docs](self)); a frame that cannot be loaded is skipped, logged and counted
/// (a truncated JPEG by name in `input_checks`). Ground truth (`groundtruth.txt`) and
/// ground-truth objects (`objects.json`) of the sequence are used for the ATE and the report
/// when present. A relative `Output.debugImages` folder is placed inside `out_dir`. When some
/// output cannot be written the others still are and the error is [`IncompleteOutputs`].
pub fn run_sequence(
    sequence_dir: &Path,
    out_dir: &Path,
    options: RunOptions<'_>,
) -> anyhow::Result<RunSummary> {
    let mut settings = match options.settings {
        Some(s) => s,
        None => SystemSettings::from_file(&sequence_dir.join("camera.yaml"))?,
    };
    settings.validate()?;
    // The places the results go to first: a run that could not write them does not start.
    let mut out = OutputDir::prepare(out_dir)?;
    if let Some(log) = &options.output_log {
        out.set_log(log.clone());
    }
    if let Some(path) = &options.save_map {
        outputs::check_map_target(path)?;
    }
    if let Some(dir) = &settings.output.debug_images {
        if dir.is_relative() {
            settings.output.debug_images = Some(out_dir.join(dir));
        }
    }
    let sequence = sg_dataset::TumSequence::open_with_settings(sequence_dir, &settings.camera)
        .with_context(|| format!("opening sequence {}", sequence_dir.display()))?;
    if sequence.is_empty() {
        anyhow::bail!(
            "sequence {} has no associated RGB-D frames (empty or unmatched rgb.txt / depth.txt)",
            sequence_dir.display()
        );
    }
    input_checks::check_first_frame_size(&sequence, &settings)?;
    let total = options
        .frames
        .map_or(sequence.len(), |n| n.min(sequence.len()));
    let groundtruth_objects = std::fs::read_to_string(sequence_dir.join("objects.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let detector = match options.detector {
        Some(d) => Some(d),
        None => open_detector(&settings.detection, sequence_dir)?,
    };
    let lookahead = settings.detection.lookahead;
    let stop = options
        .stop
        .unwrap_or_else(|| Arc::new(AtomicBool::new(false)));
    if options.localization_only && options.load_map.is_none() {
        anyhow::bail!("localisation-only mode needs a map to localise in (--load-map FILE)");
    }
    let loaded = match &options.load_map {
        Some(path) => Some(map_file::load(
            path,
            sg_octree::OccupancyParams::default(),
            sg_semantic::MapperConfig::default().database,
        )?),
        None => None,
    };
    let mut system = System::with_map(settings, detector, loaded)?;
    system.set_output_dir(out);
    if let Some(path) = &options.load_map {
        system.set_loaded_map_path(path);
    }
    system.set_localization_only(options.localization_only);
    system.set_save_map(options.save_map.clone());
    if let Some((sender, snapshot_every)) = options.map_updates.clone() {
        system.subscribe_map_updates(sender, snapshot_every)?;
    }

    let (frame_sender, frames) =
        bounded::<Result<LoadedFrame, (usize, sg_dataset::DatasetError)>>(lookahead + 2);
    let loader_sequence = sequence.clone();
    let masks = DynamicMasks::open(sequence_dir);
    let loader_stop = Arc::clone(&stop);
    let loader = std::thread::Builder::new()
        .name("sg-loader".into())
        .spawn(move || {
            for index in 0..total {
                if loader_stop.load(Ordering::Relaxed) {
                    break;
                }
                let item = loader_sequence
                    .load_frame(index)
                    .map(|frame| LoadedFrame {
                        index,
                        mask: masks.load(frame.timestamp),
                        timestamp: frame.timestamp,
                        rgb: Arc::new(frame.rgb),
                        depth: frame.depth.raw.into_raw(),
                    })
                    .map_err(|e| (index, e));
                if frame_sender.send(item).is_err() {
                    break;
                }
            }
        })
        .context("starting the frame loader thread")?;

    let mut pending: VecDeque<LoadedFrame> = VecDeque::new();
    let mut input_done = false;
    let mut done = 0usize;
    let mut result = Ok(());
    loop {
        if stop.load(Ordering::Relaxed) {
            if done < total {
                tracing::info!("stop requested after {done} of {total} frames");
                system.mark_stopped_early();
            }
            break;
        }
        let wait = Instant::now();
        while !input_done && pending.len() <= lookahead {
            match frames.recv() {
                Ok(Ok(frame)) => {
                    system.submit_detection(frame.index as u64, frame.timestamp, frame.rgb.clone());
                    pending.push_back(frame);
                }
                Ok(Err((index, e))) => {
                    if let sg_dataset::DatasetError::TruncatedImage { path, .. } = &e {
                        system.input_checks.truncated_images.push(path.clone());
                    }
                    tracing::warn!("{}: frame {index}: {e}; skipped", sequence_dir.display());
                    system.unreadable_frames += 1;
                    done += 1;
                }
                Err(_) => input_done = true,
            }
            if stop.load(Ordering::Relaxed) {
                break;
            }
        }
        let load_wait = wait.elapsed();
        let Some(frame) = pending.pop_front() else {
            break;
        };
        if let Err(e) = system.track_with_mask(
            frame.index as u64,
            frame.timestamp,
            frame.rgb,
            frame.depth,
            frame.mask.as_ref(),
        ) {
            result = Err(e);
            break;
        }
        if let Some(record) = system.records.last_mut() {
            record.load_wait = load_wait;
        }
        done += 1;
        tracing::debug!(frame = frame.index, done, total, "tracked");
        if let Some(progress) = options.progress {
            progress(done, total);
        }
    }
    // Unblocks the loader if it waits on a full channel.
    drop(frames);
    if loader.join().is_err() {
        tracing::warn!("the frame loader thread panicked");
    }
    result?;
    system.shutdown(
        out_dir,
        sequence.groundtruth(),
        groundtruth_objects.as_ref(),
    )
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use sg_pointcloud::{PointCloud, VoxelGrid};
    use sg_tracking::KeyFrameId;

    use super::{merge_culled, PlacedKeyframe};

    fn placed(id: u64, world_from_camera: Isometry3<f64>, points: &[[f32; 3]]) -> PlacedKeyframe {
        let colors = vec![[10, 20, 30]; points.len()];
        PlacedKeyframe {
            keyframe_id: Some(KeyFrameId(id)),
            world_from_camera,
            camera_cloud: PointCloud::from_points_and_colors(points.to_vec(), colors)
                .expect("cloud"),
        }
    }

    fn world_points(p: &PlacedKeyframe) -> Vec<[f64; 3]> {
        let mut v: Vec<[f64; 3]> = p
            .camera_cloud
            .transformed(&p.world_from_camera)
            .points()
            .iter()
            .map(|q| [f64::from(q[0]), f64::from(q[1]), f64::from(q[2])])
            .collect();
        v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        v
    }

    #[test]
    fn culled_keyframe_clouds_move_into_their_live_keyframe_at_the_same_world_places() {
        let live_pose = Isometry3::from_parts(
            Translation3::new(0.5, -0.2, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.4),
        );
        let culled_pose = Isometry3::from_parts(
            Translation3::new(0.8, 0.1, 1.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -0.2),
        );
        let mut keyframes = vec![
            placed(1, live_pose, &[[0.0, 0.0, 2.0], [0.5, 0.1, 2.5]]),
            placed(2, culled_pose, &[[0.2, -0.3, 1.5], [-0.4, 0.2, 3.0]]),
            placed(3, culled_pose, &[[1.0, 1.0, 1.0]]),
        ];
        let mut expected = world_points(&keyframes[0]);
        expected.extend(world_points(&keyframes[1]));
        expected.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let kept = world_points(&keyframes[2]);
        // Keyframe 2 culled into 1; keyframe 3 into one this thread does not have (kept).
        let voxel = VoxelGrid::new(0.001).expect("voxel");
        let merged = merge_culled(
            &mut keyframes,
            &[
                (KeyFrameId(2), KeyFrameId(1)),
                (KeyFrameId(3), KeyFrameId(9)),
            ],
            &voxel,
        )
        .expect("merge");
        assert_eq!(merged, 1);
        assert!(keyframes[1].camera_cloud.is_empty());
        assert_eq!(keyframes.len(), 3, "entries (indices) are kept");
        let got = world_points(&keyframes[0]);
        assert_eq!(got.len(), expected.len());
        for (g, e) in got.iter().zip(&expected) {
            for k in 0..3 {
                // The voxel grid leaves single points where they are (f32 round trips).
                assert!((g[k] - e[k]).abs() < 1e-5, "{g:?} vs {e:?}");
            }
        }
        assert!(keyframes[0].camera_cloud.has_colors());
        assert_eq!(world_points(&keyframes[2]), kept);
    }
}
