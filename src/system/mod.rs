//! The SG-SLAM system: tracking on the caller's thread, detection on a
//! [`DetectionWorker`](sg_detect::DetectionWorker) thread, and a mapping thread fed with keyframes
//! through a bounded crossbeam channel.
//!
//! Per frame, [`System::track`] submits the colour image to the detector, extracts ORB features
//! while it runs, drops keypoints inside boxes of dynamic classes (interim dynamic-feature
//! rejection, see below), and tracks. For every new keyframe a [`KeyframeMessage`] (frame id,
//! colour, depth, `world_from_camera`, detections) goes to the mapping thread, which builds a
//! cloud (dynamic boxes masked, valid depth range, pixel stride), filters it (voxel grid + SOR),
//! appends it to the global cloud, inserts it into the [`OcTree`] from the camera centre, and runs
//! the semantic [`ObjectMapper`]. [`System::shutdown`] closes the channel, waits until the mapping
//! thread has drained it, and writes every output into the run directory
//! ([`OUTPUT_FILES`]).
//!
//! Dynamic-feature rejection hook: SG-SLAM's geometric + semantic classifier (issue 9) is not in
//! sg-tracking yet; the system uses the extract / `track_features` split of the tracker and
//! filters between the two (see `reject_dynamic`). Today that filter removes the keypoints
//! inside boxes of classes flagged dynamic in the detector's class table (SG-SLAM's semantic
//! test alone); the epipolar test plugs in at the same place.

mod report;
mod settings;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use crossbeam_channel::{bounded, Receiver, Sender};
use nalgebra::{Isometry3, Point3, Vector3};
use sg_dataset::write_tum_trajectory;
use sg_detect::{ClassTable, Detection, DetectionWorker, Detector, RgbImage, WorkerConfig};
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_octree::{GridProjection, GroundRemoval, OcTree, OccupancyGrid2D};
use sg_pointcloud::{
    DepthProjector, FrameOptions, PixelBox, PlyEncoding, PointCloud, StatisticalOutlierRemoval,
    VoxelGrid,
};
use sg_semantic::{Keyframe, MapperConfig, ObjectMapper, SemanticObject};
use sg_tracking::{DepthImage, FrameReport, GrayImage, Tracker, TrackerSettings, TrackingState};

pub use report::write_report;
pub use settings::{MappingSettings, SystemSettings};

/// Files [`System::shutdown`] writes into the run directory.
pub const OUTPUT_FILES: [&str; 9] = [
    "CameraTrajectory.txt",
    "KeyFrameTrajectory.txt",
    "objects.json",
    "octomap.bt",
    "cloud.ply",
    "map.pgm",
    "map.yaml",
    "report.html",
    "summary.json",
];

/// One keyframe for the mapping thread.
#[derive(Debug, Clone)]
pub struct KeyframeMessage {
    /// Frame id (index in the sequence).
    pub frame_id: u64,
    /// Colour image.
    pub rgb: Arc<RgbImage>,
    /// Raw depth, row-major, `width * height`.
    pub depth: Vec<u16>,
    /// Pose of the keyframe when it was created.
    pub world_from_camera: Isometry3<f64>,
    /// Detections of the frame.
    pub detections: Vec<Detection>,
}

/// Per-frame record kept by the tracking loop.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    /// The tracker's report.
    pub report: FrameReport,
    /// Keypoints extracted.
    pub features_extracted: usize,
    /// Keypoints removed as dynamic.
    pub features_rejected: usize,
    /// Time waiting for the detector.
    pub detection_wait: Duration,
    /// Time of the rejection filter.
    pub rejection: Duration,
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
}

struct MappingOutput {
    cloud: PointCloud,
    tree: OcTree,
    objects: Vec<SemanticObject>,
    objects_json: String,
    keyframes: u64,
    times: MappingTimes,
    per_keyframe_ms: Vec<f64>,
}

/// The result of a run, also written as `summary.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// Frames given to [`System::track`].
    pub frames: usize,
    /// Frames tracked (`Ok`).
    pub tracked: usize,
    /// Keyframes mapped.
    pub keyframes: u64,
    /// ATE RMSE against ground truth (SE(3) alignment), metres.
    pub ate_rmse: Option<f64>,
    /// Confirmed semantic objects.
    pub objects: usize,
    /// Points in the global cloud.
    pub cloud_points: usize,
    /// Leaves of the octree.
    pub octree_leaves: usize,
    /// Median tracking time per frame (ORB + rejection + tracking), ms.
    pub tracking_median_ms: f64,
    /// Mean mapping time per keyframe, ms.
    pub mapping_mean_ms: f64,
    /// Wall time from the first frame to the end of shutdown, s.
    pub wall_s: f64,
    /// Keypoints removed as dynamic, total.
    pub features_rejected: usize,
    /// Where the outputs are.
    pub out_dir: PathBuf,
}

/// The running system (see the [module docs](self)).
pub struct System {
    settings: SystemSettings,
    tracker: Tracker,
    detector: DetectionWorker,
    classes: ClassTable,
    sender: Option<Sender<KeyframeMessage>>,
    mapping: Option<JoinHandle<anyhow::Result<MappingOutput>>>,
    records: Vec<FrameRecord>,
    started: Option<Instant>,
}

impl System {
    /// Starts the detection and mapping threads.
    pub fn new(settings: SystemSettings, detector: Box<dyn Detector>) -> anyhow::Result<Self> {
        let classes = detector.classes().clone();
        let tracker_settings = TrackerSettings {
            orb: settings.orb.clone(),
            max_frames_between_keyframes: settings.camera.fps.round().max(1.0) as u64,
            ..TrackerSettings::default()
        };
        let tracker =
            Tracker::new(tracker_settings, &settings.camera).context("creating the tracker")?;
        let config = WorkerConfig {
            timeout: Duration::from_secs(10),
            ..WorkerConfig::default()
        };
        let detector = DetectionWorker::spawn(detector, config).context("detection thread")?;
        let (sender, receiver) = bounded(settings.mapping.queue.max(1));
        let mapping_settings = settings.clone();
        let mapping_classes = classes.clone();
        let mapping = std::thread::Builder::new()
            .name("sg-mapping".into())
            .spawn(move || mapping_thread(receiver, mapping_settings, mapping_classes))
            .context("starting the mapping thread")?;
        Ok(Self {
            settings,
            tracker,
            detector,
            classes,
            sender: Some(sender),
            mapping: Some(mapping),
            records: Vec::new(),
            started: None,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &SystemSettings {
        &self.settings
    }

    /// Frame records so far.
    pub fn records(&self) -> &[FrameRecord] {
        &self.records
    }

    /// Tracks one registered RGB-D frame (`depth` raw, `width * height`).
    pub fn track(
        &mut self,
        frame_id: u64,
        timestamp: f64,
        rgb: Arc<RgbImage>,
        depth: Vec<u16>,
    ) -> anyhow::Result<&FrameRecord> {
        self.started.get_or_insert_with(Instant::now);
        let start = Instant::now();
        let (w, h) = rgb.dimensions();
        self.detector.submit(frame_id, timestamp, rgb.clone());
        let grey =
            GrayImage::from_interleaved_rgb(w, h, rgb.as_raw(), self.settings.camera.rgb_order)
                .with_context(|| format!("frame {frame_id}"))?;
        let depth_image =
            DepthImage::new(w, h, depth.clone()).with_context(|| format!("frame {frame_id}"))?;
        let mut features = self
            .tracker
            .extract(&grey)
            .with_context(|| format!("frame {frame_id}"))?;
        let orb = start.elapsed();
        let wait_start = Instant::now();
        let detections = self.detector.detections_for(frame_id).detections;
        let detection_wait = wait_start.elapsed();
        let rejection_start = Instant::now();
        let extracted = features.len();
        if self.settings.mask_dynamic_boxes {
            reject_dynamic(&mut features, &detections, &self.classes);
        }
        let rejected = extracted - features.len();
        let rejection = rejection_start.elapsed();
        let mut report = self
            .tracker
            .track_features(features, &depth_image, timestamp)
            .with_context(|| format!("tracking frame {frame_id} (t = {timestamp})"))?;
        report.times.orb = orb;
        report.times.total = start.elapsed();
        if report.keyframe {
            if let Some(world_from_camera) = report.world_from_camera {
                let message = KeyframeMessage {
                    frame_id,
                    rgb,
                    depth,
                    world_from_camera,
                    detections,
                };
                if let Some(sender) = &self.sender {
                    // Blocks when the mapping thread is `queue` keyframes behind (back-pressure).
                    sender
                        .send(message)
                        .map_err(|_| anyhow!("the mapping thread stopped"))?;
                }
            }
        }
        self.records.push(FrameRecord {
            report,
            features_extracted: extracted,
            features_rejected: rejected,
            detection_wait,
            rejection,
        });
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
        std::fs::create_dir_all(out_dir)
            .with_context(|| format!("creating {}", out_dir.display()))?;
        drop(self.sender.take());
        let output = self
            .mapping
            .take()
            .ok_or_else(|| anyhow!("mapping thread already joined"))?
            .join()
            .map_err(|_| anyhow!("the mapping thread panicked"))??;
        self.detector.shutdown();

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
        let path = |name: &str| out_dir.join(name);
        write_tum_trajectory(path("CameraTrajectory.txt"), &camera_trajectory, None)
            .context("writing CameraTrajectory.txt")?;
        write_tum_trajectory(path("KeyFrameTrajectory.txt"), &keyframe_trajectory, None)
            .context("writing KeyFrameTrajectory.txt")?;
        std::fs::write(path("objects.json"), &output.objects_json)
            .context("writing objects.json")?;
        output
            .tree
            .write_bt(path("octomap.bt"))
            .context("writing octomap.bt")?;
        sg_pointcloud::write_ply(
            path("cloud.ply"),
            &output.cloud,
            PlyEncoding::BinaryLittleEndian,
        )
        .context("writing cloud.ply")?;
        let grid = occupancy_grid(&output.tree, &output.cloud, &self.settings.mapping)?;
        grid.write_map_server(path("map"))
            .context("writing map.pgm / map.yaml")?;

        let evaluation = groundtruth.and_then(|gt| {
            match evaluate(gt, &camera_trajectory, &EvaluationOptions::default()) {
                Ok(e) => Some(e),
                Err(e) => {
                    tracing::warn!("ATE not computed: {e}");
                    None
                }
            }
        });
        let mut tracking_ms: Vec<f64> = self
            .records
            .iter()
            .map(|r| r.report.times.total.as_secs_f64() * 1e3)
            .collect();
        tracking_ms.sort_by(f64::total_cmp);
        let median = tracking_ms
            .get(tracking_ms.len() / 2)
            .copied()
            .unwrap_or(f64::NAN);
        let mapping_mean_ms = if output.per_keyframe_ms.is_empty() {
            0.0
        } else {
            output.per_keyframe_ms.iter().sum::<f64>() / output.per_keyframe_ms.len() as f64
        };
        let summary = RunSummary {
            frames: self.records.len(),
            tracked: self
                .records
                .iter()
                .filter(|r| r.report.state == TrackingState::Ok)
                .count(),
            keyframes: output.keyframes,
            ate_rmse: evaluation.as_ref().map(|e| e.ape_translation.rmse),
            objects: output.objects.len(),
            cloud_points: output.cloud.len(),
            octree_leaves: output.tree.num_leaves(),
            tracking_median_ms: median,
            mapping_mean_ms,
            wall_s: self.started.map_or(0.0, |s| s.elapsed().as_secs_f64()),
            features_rejected: self.records.iter().map(|r| r.features_rejected).sum(),
            out_dir: out_dir.to_path_buf(),
        };
        write_report(
            &path("report.html"),
            &report::ReportInput {
                summary: &summary,
                records: &self.records,
                evaluation: evaluation.as_ref(),
                camera_trajectory: &camera_trajectory,
                mapping_times: &output.times,
                objects: &output.objects,
                groundtruth_objects,
            },
        )?;
        std::fs::write(
            path("summary.json"),
            serde_json::to_string_pretty(&summary)?,
        )
        .context("writing summary.json")?;
        Ok(summary)
    }
}

/// Removes keypoints inside boxes of dynamic classes (the semantic half of SG-SLAM's
/// rejection; the hook where the full classifier goes).
fn reject_dynamic(
    features: &mut sg_tracking::Features,
    detections: &[Detection],
    classes: &ClassTable,
) {
    let boxes: Vec<_> = detections
        .iter()
        .filter(|d| classes.is_dynamic(d.class_id))
        .map(|d| d.bbox)
        .collect();
    if boxes.is_empty() {
        return;
    }
    let keep: Vec<bool> = features
        .keypoints
        .iter()
        .map(|k| !boxes.iter().any(|b| b.contains(k.x, k.y)))
        .collect();
    let mut i = 0;
    features.keypoints.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    let mut j = 0;
    features.descriptors.retain(|_| {
        j += 1;
        keep[j - 1]
    });
}

fn mapping_thread(
    receiver: Receiver<KeyframeMessage>,
    settings: SystemSettings,
    classes: ClassTable,
) -> anyhow::Result<MappingOutput> {
    let m = &settings.mapping;
    let camera = settings.camera.camera;
    let depth_factor = settings.camera.depth_map_factor;
    let projector = DepthProjector::new(camera, depth_factor)?
        .with_stride(m.stride)?
        .with_depth_range(m.min_depth, m.max_depth)?;
    let voxel = VoxelGrid::new(m.voxel_leaf)?;
    let sor = StatisticalOutlierRemoval::new(m.sor_mean_k, m.sor_std_mul)?;
    let mut tree = OcTree::new(m.octree_resolution)?;
    let mut mapper = ObjectMapper::new(
        camera,
        depth_factor,
        classes.clone(),
        MapperConfig::default(),
    )?;
    let mut cloud = PointCloud::new_colored();
    let mut times = MappingTimes::default();
    let mut per_keyframe_ms = Vec::new();
    let mut keyframes = 0u64;
    let mut since_compaction = 0usize;
    for message in receiver {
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
        local.transform(&message.world_from_camera);
        times.filter += t.elapsed();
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
        per_keyframe_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let cloud = voxel.filter(&cloud)?;
    let objects = mapper.database().confirmed().cloned().collect();
    Ok(MappingOutput {
        cloud,
        tree,
        objects,
        objects_json: mapper.database().to_json(),
        keyframes,
        times,
        per_keyframe_ms,
    })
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

/// Runs the whole system on a TUM-layout sequence (optionally only its first `frames`) and
/// writes every output into `out_dir`. Settings: `settings`, else the sequence's `camera.yaml`
/// (sg-sim writes one). Ground truth (`groundtruth.txt`) and ground-truth objects
/// (`objects.json`) of the sequence are used for the ATE and the report when present.
/// `progress` is called with the number of frames done.
pub fn run_sequence(
    sequence_dir: &Path,
    out_dir: &Path,
    settings: Option<SystemSettings>,
    detector: Box<dyn Detector>,
    frames: Option<usize>,
    progress: &dyn Fn(usize, usize),
) -> anyhow::Result<RunSummary> {
    let settings = match settings {
        Some(s) => s,
        None => SystemSettings::from_file(&sequence_dir.join("camera.yaml"))?,
    };
    let sequence = sg_dataset::TumSequence::open_with_settings(sequence_dir, &settings.camera)
        .with_context(|| format!("opening sequence {}", sequence_dir.display()))?;
    if sequence.is_empty() {
        anyhow::bail!("sequence {} has no RGB-D frames", sequence_dir.display());
    }
    let total = frames.map_or(sequence.len(), |n| n.min(sequence.len()));
    let groundtruth_objects = std::fs::read_to_string(sequence_dir.join("objects.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let mut system = System::new(settings, detector)?;
    for index in 0..total {
        let frame = sequence
            .load_frame(index)
            .with_context(|| format!("loading frame {index} of {}", sequence_dir.display()))?;
        let depth = frame.depth.raw.into_raw();
        system.track(index as u64, frame.timestamp, Arc::new(frame.rgb), depth)?;
        progress(index + 1, total);
    }
    system.shutdown(
        out_dir,
        sequence.groundtruth(),
        groundtruth_objects.as_ref(),
    )
}
