//! System settings: one ORB-SLAM2-style `%YAML:1.0` file. The camera and `ORBextractor.*` keys
//! are those of ORB-SLAM2 / SG-SLAM (a user's `TUM1.yaml` works unchanged); sg-slam's own keys
//! are flat, dotted keys in the same file, each with the default below:
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `Rejection.mode` | `sg` | dynamic-feature rejection: `off` (plain ORB-SLAM2), `s` (semantic), `g` (geometric), `sg` (fused) |
//! | `Rejection.epsStd` | 1.0 | standard epipolar threshold, pixels |
//! | `Rejection.lkWindow` / `Rejection.lkMaxLevel` | 21 / 2 | LK window side and top pyramid level (2 = 3 levels) |
//! | `Rejection.maxPatchMad` | 25 | appearance check: largest mean absolute patch difference, grey levels |
//! | `Rejection.fallbackRatio` | 0.1 | keep everything when fewer than this fraction of `nFeatures` survive |
//! | `Rejection.holdFrames` | 1 | frames a person region is carried forward (moved with its flow) when the detector misses it |
//! | `Rejection.overlapFlow` | 0 | 1: compute the LK flow on a second thread during ORB extraction (same result; slower on 2 cores while local mapping runs) |
//! | `Detection.detector` | `auto` | `model` (CNN), `annotations` (the sequence's `annotations.json`), `none`; `auto`: annotations when the sequence has them, else the model |
//! | `Detection.model` | (search path) | model directory or name for `model` |
//! | `Detection.scoreThreshold` | (model's) | detector score threshold |
//! | `Detection.threads` | 2 | OpenCV threads of the CNN |
//! | `Detection.timeoutMs` | 10000 | longest wait for a frame's detections; later: the frame is tracked without boxes (counted) |
//! | `Detection.lookahead` | 1 | frames submitted to the detector ahead of the one being tracked (pipelining) |
//! | `Mapping.stride` | 4 | pixel stride of the per-keyframe clouds |
//! | `Mapping.minDepth` / `Mapping.maxDepth` | 0.5 / 5.0 | valid depth range, metres |
//! | `Mapping.voxelLeaf` | 0.02 | voxel grid leaf of keyframe and global clouds, metres |
//! | `Mapping.sorMeanK` / `Mapping.sorStdMul` | 20 / 1.0 | statistical outlier removal |
//! | `Mapping.queue` | 8 | keyframes that may wait for the mapping thread |
//! | `Octree.resolution` | 0.05 | OcTree voxel size, metres |
//! | `Octree.maxRange` | 5.0 | scan insertion max range, metres (<= 0: none) |
//! | `Grid.minHeight` / `Grid.maxHeight` | 0.1 / 1.8 | obstacle band above the floor, metres |
//! | `Semantic.enabled` | 1 | run the semantic object mapper on keyframes |
//! | `Tracking.weakInliers` | 100 | a frame tracked on fewer pose inliers wants a keyframe whatever its reference keyframe tracks (`TrackerSettings::weak_tracking_inliers`; 0: ORB-SLAM2's keyframe rule) |
//! | `Tracking.maxDepth` | 10.0 | depth beyond this, metres, and the saturated raw value 65535 are no measurement (counted in `summary.json`) |
//! | `Mapping.synchronous` | 0 | 1: local mapping on the tracking thread after each keyframe (slower; every run of the same input gives the same trajectory) |
//! | `LoopClosing.enabled` | 1 | close loops (ORB-SLAM2's loop closing for RGB-D, then a global BA in the background); each correction also re-places the dense cloud, rebuilds the octree and moves the objects |
//! | `Output.debugImages` | (none) | folder for rejection debug images (relative: inside the run folder) |
//! | `Output.debugEvery` | 10 | write a debug image every N frames |
//!
//! Keys outside these sections and outside ORB-SLAM2's (`Camera.*`, `ORBextractor.*`,
//! `Viewer.*`, `DepthMapFactor`, `ThDepth`) are reported by [`SystemSettings::unknown_keys`].
//!
//! Every number is checked against its allowed range when the file is read (the table
//! `RANGES` of `src/system/validate.rs`: e.g. `Mapping.voxelLeaf` 0.001..10 m,
//! `Detection.timeoutMs` 0..3600000, `Detection.lookahead` 0..64, flags 0 or 1), and the pairs
//! `Mapping.minDepth < Mapping.maxDepth` and `Grid.minHeight < Grid.maxHeight` must agree;
//! the error names the file, the line, the key and the range. A key given twice is an error.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use anyhow::{bail, Context};

use super::validate;
use sg_geometry::{OrbSettings as SettingsFile, RejectionMode, RgbdCameraSettings};
use sg_tracking::{OrbSettings, RejectorSettings};

/// Settings of the mapping thread.
#[derive(Debug, Clone, PartialEq)]
pub struct MappingSettings {
    /// Pixel stride of the keyframe clouds.
    pub stride: u32,
    /// Valid depth range, metres.
    pub min_depth: f64,
    /// Valid depth range, metres.
    pub max_depth: f64,
    /// Voxel leaf, metres.
    pub voxel_leaf: f32,
    /// SOR neighbours.
    pub sor_mean_k: usize,
    /// SOR standard-deviation multiplier.
    pub sor_std_mul: f64,
    /// Bounded keyframe queue capacity.
    pub queue: usize,
    /// OcTree resolution, metres.
    pub octree_resolution: f64,
    /// OcTree max insertion range (`None`: unlimited).
    pub octree_max_range: Option<f64>,
    /// 2D grid obstacle band above the floor, metres.
    pub grid_min_height: f64,
    /// 2D grid obstacle band above the floor, metres.
    pub grid_max_height: f64,
    /// Run the semantic mapper.
    pub semantic: bool,
    /// Close loops (then a global BA in the background); each correction re-places every
    /// keyframe's cloud, rebuilds the octree and moves the objects.
    pub loop_closing: bool,
    /// Run local mapping (keyframe insertion, local BA, culling) on the tracking thread
    /// right after each keyframe instead of on its own thread: slower, but every run of the
    /// same input gives the same trajectory (for tests and comparisons).
    pub synchronous_local_mapping: bool,
}

/// Settings of the tracker that the settings file can change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingSettings {
    /// [`sg_tracking::TrackerSettings::weak_tracking_inliers`] (100; 0: ORB-SLAM2's keyframe
    /// rule).
    pub weak_tracking_inliers: usize,
    /// Depth beyond this (metres), and the saturated raw value 65535, is no measurement for
    /// tracking and mapping (10 m).
    pub max_depth: f64,
}

impl Default for TrackingSettings {
    fn default() -> Self {
        Self {
            weak_tracking_inliers: sg_tracking::TrackerSettings::default().weak_tracking_inliers,
            max_depth: 10.0,
        }
    }
}

impl Default for MappingSettings {
    fn default() -> Self {
        Self {
            stride: 4,
            min_depth: 0.5,
            max_depth: 5.0,
            voxel_leaf: 0.02,
            sor_mean_k: 20,
            sor_std_mul: 1.0,
            queue: 8,
            octree_resolution: 0.05,
            octree_max_range: Some(5.0),
            grid_min_height: 0.1,
            grid_max_height: 1.8,
            semantic: true,
            loop_closing: true,
            synchronous_local_mapping: false,
        }
    }
}

/// Which detector feeds the detection thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DetectorChoice {
    /// Annotations when the sequence has `annotations.json`, else the model.
    #[default]
    Auto,
    /// The CNN detector (OpenCV DNN).
    Model,
    /// The sequence's `annotations.json` (as sg-sim writes it).
    Annotations,
    /// No detector: no boxes (`s` rejects nothing, `sg` works as `g`).
    None,
}

impl FromStr for DetectorChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "model" | "cnn" => Ok(Self::Model),
            "annotations" | "annotation" => Ok(Self::Annotations),
            "none" | "off" => Ok(Self::None),
            other => Err(format!(
                "unknown detector `{other}` (expected model, annotations, none or auto)"
            )),
        }
    }
}

impl std::fmt::Display for DetectorChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Model => "model",
            Self::Annotations => "annotations",
            Self::None => "none",
        })
    }
}

/// Settings of the detection thread.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionSettings {
    /// Which detector.
    pub detector: DetectorChoice,
    /// Model directory or name (`None`: the default model on the search path).
    pub model: Option<PathBuf>,
    /// Score threshold (`None`: the model's default).
    pub score_threshold: Option<f32>,
    /// OpenCV threads of the CNN.
    pub threads: i32,
    /// Longest wait for a frame's detections after it was submitted.
    pub timeout: Duration,
    /// Frames submitted ahead of the frame being tracked.
    pub lookahead: usize,
}

impl Default for DetectionSettings {
    fn default() -> Self {
        Self {
            detector: DetectorChoice::Auto,
            model: None,
            score_threshold: None,
            threads: 2,
            timeout: Duration::from_secs(10),
            lookahead: 1,
        }
    }
}

/// Optional outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSettings {
    /// Folder for rejection debug images (relative paths are inside the run folder).
    pub debug_images: Option<PathBuf>,
    /// Write a debug image every N frames (>= 1).
    pub debug_every: usize,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            debug_images: None,
            debug_every: 10,
        }
    }
}

/// Everything a [`System`](super::System) needs.
#[derive(Debug, Clone)]
pub struct SystemSettings {
    /// Camera, depth factor, bf, fps.
    pub camera: RgbdCameraSettings,
    /// ORB extractor.
    pub orb: OrbSettings,
    /// Dynamic-feature rejector (its `classifier.mode` is the rejection mode;
    /// `classifier.feature_budget` is set from `orb.features` by the system).
    pub rejection: RejectorSettings,
    /// Detection thread.
    pub detection: DetectionSettings,
    /// Tracker keyframe decision.
    pub tracking: TrackingSettings,
    /// Mapping thread.
    pub mapping: MappingSettings,
    /// Optional outputs.
    pub output: OutputSettings,
    /// Keys of the file that no section knows.
    pub unknown_keys: Vec<String>,
    /// The settings file these settings were read from (`None`: built in code).
    pub source: Option<PathBuf>,
}

/// Reads the `ORBextractor.*` keys of an ORB-SLAM2 settings file (missing keys keep
/// ORB-SLAM2's defaults); errors name the file and key.
pub fn orb_settings_from_file(file: &SettingsFile, path: &Path) -> anyhow::Result<OrbSettings> {
    let mut orb = OrbSettings::default();
    let get = |key: &str| checked(file, path, key);
    // The ranges of `validate::RANGES` hold: the conversions cannot overflow.
    if let Some(v) = get("ORBextractor.nFeatures")? {
        orb.features = v as usize;
    }
    if let Some(v) = get("ORBextractor.nLevels")? {
        orb.levels = v as usize;
    }
    if let Some(v) = get("ORBextractor.scaleFactor")? {
        orb.scale_factor = v;
    }
    if let Some(v) = get("ORBextractor.iniThFAST")? {
        orb.initial_fast_threshold = v as u8;
    }
    if let Some(v) = get("ORBextractor.minThFAST")? {
        orb.min_fast_threshold = v as u8;
    }
    if orb.min_fast_threshold > orb.initial_fast_threshold {
        bail!(
            "{}: ORBextractor.minThFAST ({}) must be at most ORBextractor.iniThFAST ({})",
            path.display(),
            orb.min_fast_threshold,
            orb.initial_fast_threshold
        );
    }
    orb.validate()
        .with_context(|| format!("ORBextractor settings in {}", path.display()))?;
    Ok(orb)
}

/// `key` of `file` as a number: `None` when absent; an error naming the file, the line, the
/// key and the allowed range ([`validate::RANGES`]) when it is not a number or out of range.
fn checked(file: &SettingsFile, path: &Path, key: &str) -> anyhow::Result<Option<f64>> {
    let Some(v) = file
        .get_f64(key)
        .with_context(|| format!("{}: {key}", path.display()))?
    else {
        return Ok(None);
    };
    let line = file.get(key).map_or(0, |v| v.line);
    let source = format!("{} line {line}", path.display());
    validate::check_key(&source, key, v).map(Some)
}

/// The sg-slam keys [`SystemSettings::from_file`] reads.
pub const SG_SLAM_KEYS: [&str; 34] = [
    "Rejection.mode",
    "Rejection.epsStd",
    "Rejection.lkWindow",
    "Rejection.lkMaxLevel",
    "Rejection.maxPatchMad",
    "Rejection.fallbackRatio",
    "Rejection.overlapFlow",
    "Rejection.holdFrames",
    "Detection.detector",
    "Detection.model",
    "Detection.scoreThreshold",
    "Detection.threads",
    "Detection.timeoutMs",
    "Detection.lookahead",
    "Mapping.stride",
    "Mapping.minDepth",
    "Mapping.maxDepth",
    "Mapping.voxelLeaf",
    "Mapping.sorMeanK",
    "Mapping.sorStdMul",
    "Mapping.queue",
    "Mapping.synchronous",
    "Tracking.weakInliers",
    "Tracking.maxDepth",
    "Octree.resolution",
    "Octree.maxRange",
    "Grid.minHeight",
    "Grid.maxHeight",
    "Semantic.enabled",
    "LoopClosing.enabled",
    "Output.debugImages",
    "Output.debugEvery",
    // Camera and depth keys that ORB-SLAM2 reads without a section.
    "DepthMapFactor",
    "ThDepth",
];

/// The ORB-SLAM2 camera keys sg-slam reads (`Camera1.*` of ORB-SLAM3 too).
pub const CAMERA_KEYS: [&str; 16] = [
    "Camera.fx",
    "Camera.fy",
    "Camera.cx",
    "Camera.cy",
    "Camera.k1",
    "Camera.k2",
    "Camera.p1",
    "Camera.p2",
    "Camera.k3",
    "Camera.width",
    "Camera.height",
    "Camera.fps",
    "Camera.bf",
    "Camera.RGB",
    "ThDepth",
    "DepthMapFactor",
];

const SG_SLAM_SECTIONS: [&str; 9] = [
    "LoopClosing.",
    "Tracking.",
    "Rejection.",
    "Detection.",
    "Mapping.",
    "Octree.",
    "Grid.",
    "Semantic.",
    "Output.",
];

const ORB_SLAM_SECTIONS: [&str; 5] = ["Camera.", "Camera1.", "ORBextractor.", "Viewer.", "File."];

impl SystemSettings {
    /// Defaults for a camera.
    pub fn new(camera: RgbdCameraSettings) -> Self {
        Self {
            camera,
            orb: OrbSettings::default(),
            rejection: RejectorSettings::default(),
            detection: DetectionSettings::default(),
            tracking: TrackingSettings::default(),
            mapping: MappingSettings::default(),
            output: OutputSettings::default(),
            unknown_keys: Vec::new(),
            source: None,
        }
    }

    /// The rejection mode.
    pub fn mode(&self) -> RejectionMode {
        self.rejection.classifier.mode
    }

    /// Sets the rejection mode.
    pub fn set_mode(&mut self, mode: RejectionMode) {
        self.rejection.classifier.mode = mode;
    }

    /// Keys of the settings file no section knows (empty for built settings).
    pub fn unknown_keys(&self) -> &[String] {
        &self.unknown_keys
    }

    /// Reads an ORB-SLAM2 settings file with optional sg-slam sections.
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let file = SettingsFile::from_file(path)
            .with_context(|| format!("reading settings {}", path.display()))?;
        // The camera keys' ranges first (sg-geometry reads them with fewer limits).
        for key in CAMERA_KEYS {
            checked(&file, path, key)?;
        }
        let camera = RgbdCameraSettings::from_orb_settings(&file)
            .with_context(|| format!("camera settings in {}", path.display()))?;
        let mut settings = Self::new(camera);
        settings.source = Some(path.to_path_buf());
        settings.orb = orb_settings_from_file(&file, path)?;
        let get = |key: &str| checked(&file, path, key);
        let text = |key: &str| file.get(key).map(|v| (v.text.clone(), v.line));

        let r = &mut settings.rejection;
        if let Some((mode, line)) = text("Rejection.mode") {
            r.classifier.mode = mode.parse().map_err(|e| {
                anyhow::anyhow!("{} line {line}: Rejection.mode: {e}", path.display())
            })?;
        }
        if let Some(v) = get("Rejection.epsStd")? {
            r.classifier.eps_std = v;
        }
        if let Some(v) = get("Rejection.lkWindow")? {
            r.lk_window = v as i32;
        }
        if let Some(v) = get("Rejection.lkMaxLevel")? {
            r.lk_max_level = v as i32;
        }
        if let Some(v) = get("Rejection.maxPatchMad")? {
            r.max_patch_mad = v;
        }
        if let Some(v) = get("Rejection.fallbackRatio")? {
            r.classifier.fallback_ratio = v;
        }
        if let Some(v) = get("Rejection.overlapFlow")? {
            r.overlap_flow = v != 0.0;
        }
        if let Some(v) = get("Rejection.holdFrames")? {
            r.segmentation.hold_frames = v as u32;
        }

        let d = &mut settings.detection;
        if let Some((choice, line)) = text("Detection.detector") {
            d.detector = choice.parse().map_err(|e| {
                anyhow::anyhow!("{} line {line}: Detection.detector: {e}", path.display())
            })?;
        }
        if let Some((model, _)) = text("Detection.model") {
            d.model = Some(PathBuf::from(model));
        }
        if let Some(v) = get("Detection.scoreThreshold")? {
            d.score_threshold = Some(v as f32);
        }
        if let Some(v) = get("Detection.threads")? {
            d.threads = v as i32;
        }
        if let Some(v) = get("Detection.timeoutMs")? {
            d.timeout = Duration::from_secs_f64(v / 1e3);
        }
        if let Some(v) = get("Detection.lookahead")? {
            d.lookahead = v as usize;
        }

        let m = &mut settings.mapping;
        if let Some(v) = get("Mapping.stride")? {
            m.stride = v as u32;
        }
        if let Some(v) = get("Mapping.minDepth")? {
            m.min_depth = v;
        }
        if let Some(v) = get("Mapping.maxDepth")? {
            m.max_depth = v;
        }
        if let Some(v) = get("Mapping.voxelLeaf")? {
            m.voxel_leaf = v as f32;
        }
        if let Some(v) = get("Mapping.sorMeanK")? {
            m.sor_mean_k = v as usize;
        }
        if let Some(v) = get("Mapping.sorStdMul")? {
            m.sor_std_mul = v;
        }
        if let Some(v) = get("Mapping.queue")? {
            m.queue = v as usize;
        }
        if let Some(v) = get("Octree.resolution")? {
            m.octree_resolution = v;
        }
        if let Some(v) = get("Octree.maxRange")? {
            m.octree_max_range = (v > 0.0).then_some(v);
        }
        if let Some(v) = get("Grid.minHeight")? {
            m.grid_min_height = v;
        }
        if let Some(v) = get("Grid.maxHeight")? {
            m.grid_max_height = v;
        }
        if let Some(v) = get("Semantic.enabled")? {
            m.semantic = v != 0.0;
        }
        if let Some(v) = get("LoopClosing.enabled")? {
            m.loop_closing = v != 0.0;
        }
        if let Some(v) = get("Mapping.synchronous")? {
            m.synchronous_local_mapping = v != 0.0;
        }
        if let Some(v) = get("Tracking.weakInliers")? {
            settings.tracking.weak_tracking_inliers = v as usize;
        }
        if let Some(v) = get("Tracking.maxDepth")? {
            settings.tracking.max_depth = v;
        }

        let o = &mut settings.output;
        if let Some((dir, _)) = text("Output.debugImages") {
            o.debug_images = Some(PathBuf::from(dir));
        }
        if let Some(v) = get("Output.debugEvery")? {
            o.debug_every = v as usize;
        }

        for (key, _) in file.iter() {
            let ours = SG_SLAM_SECTIONS.iter().any(|p| key.starts_with(p));
            let known = SG_SLAM_KEYS.contains(&key)
                || (!ours && ORB_SLAM_SECTIONS.iter().any(|p| key.starts_with(p)));
            if !known {
                settings.unknown_keys.push(key.to_string());
            }
        }
        settings.unknown_keys.sort();
        for key in &settings.unknown_keys {
            tracing::warn!("{}: unknown key `{key}` (ignored)", path.display());
        }
        settings.validate()?;
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum1_style_file_with_sg_sections_and_unknown_keys() {
        let dir = std::env::temp_dir().join(format!("sg-slam-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("TUM1.yaml");
        std::fs::write(
            &path,
            "%YAML:1.0\nCamera.fx: 517.306408\nCamera.fy: 516.469215\nCamera.cx: 318.643040\n\
             Camera.cy: 255.313989\nCamera.k1: 0.262383\nCamera.k2: -0.953104\nCamera.p1: -0.005358\n\
             Camera.p2: 0.002628\nCamera.k3: 1.163314\nCamera.width: 640\nCamera.height: 480\n\
             Camera.fps: 30.0\nCamera.bf: 40.0\nCamera.RGB: 1\nThDepth: 40.0\nDepthMapFactor: 5000.0\n\
             ORBextractor.nFeatures: 1000\nORBextractor.scaleFactor: 1.2\nORBextractor.nLevels: 8\n\
             ORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\nViewer.PointSize: 2\n\
             Mapping.stride: 2\nOctree.resolution: 0.1\nMapping.strid: 3\nFoo: 1\n\
             Rejection.mode: g\nDetection.detector: none\nDetection.timeoutMs: 50\n\
             Output.debugImages: debug\nOutput.debugEvery: 5\nRejection.maskDynamicBoxes: 1\n\
             Tracking.weakInliers: 0\nTracking.weakInlier: 3\n",
        )
        .expect("write");
        let s = SystemSettings::from_file(&path).expect("reads");
        assert_eq!(s.orb.features, 1000);
        assert_eq!(s.mapping.stride, 2);
        assert_eq!(s.mapping.octree_resolution, 0.1);
        assert_eq!(s.mapping.voxel_leaf, MappingSettings::default().voxel_leaf);
        assert_eq!(s.mode(), RejectionMode::Geometric);
        assert_eq!(s.detection.detector, DetectorChoice::None);
        assert_eq!(s.detection.timeout, Duration::from_millis(50));
        assert_eq!(s.output.debug_images.as_deref(), Some(Path::new("debug")));
        assert_eq!(s.output.debug_every, 5);
        assert_eq!(s.tracking.weak_tracking_inliers, 0);
        assert_eq!(
            SystemSettings::new(s.camera).tracking.weak_tracking_inliers,
            100
        );
        assert_eq!(
            s.unknown_keys(),
            [
                "Foo",
                "Mapping.strid",
                "Rejection.maskDynamicBoxes",
                "Tracking.weakInlier"
            ]
        );
        std::fs::write(&path, "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nMapping.stride: 0\n").expect("write");
        let err = SystemSettings::from_file(&path).expect_err("stride 0");
        assert!(format!("{err:#}").contains("Mapping.stride"), "{err:#}");
        for bad in ["-1", "2.5", "nan"] {
            std::fs::write(&path, format!("%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nTracking.weakInliers: {bad}\n")).expect("write");
            let err = SystemSettings::from_file(&path).expect_err("bad weakInliers");
            assert!(
                format!("{err:#}").contains("Tracking.weakInliers"),
                "{bad}: {err:#}"
            );
        }
        std::fs::write(&path, "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nRejection.mode: sgx\n").expect("write");
        let err = format!(
            "{:#}",
            SystemSettings::from_file(&path).expect_err("bad mode")
        );
        assert!(err.contains("line 6") && err.contains("sgx"), "{err}");
    }

    #[test]
    fn orb_keys_are_read_and_checked_once() {
        let dir = std::env::temp_dir().join(format!("sg-slam-orb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("TUM1.yaml");
        let head =
            "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\n";
        std::fs::write(&path, format!("{head}ORBextractor.nFeatures: -5\n")).expect("write");
        let err = SystemSettings::from_file(&path).expect_err("negative nFeatures");
        assert!(format!("{err:#}").contains("nFeatures"), "{err:#}");
        std::fs::write(&path, format!("{head}ORBextractor.minThFAST: 300\n")).expect("write");
        let err = SystemSettings::from_file(&path).expect_err("threshold > 255");
        assert!(format!("{err:#}").contains("minThFAST"), "{err:#}");
        std::fs::write(
            &path,
            format!("{head}ORBextractor.nFeatures: 1500\nORBextractor.nLevels: 4\nORBextractor.iniThFAST: 12\n"),
        )
        .expect("write");
        let s = SystemSettings::from_file(&path).expect("reads");
        assert_eq!(s.orb.features, 1500);
        assert_eq!(s.orb.levels, 4);
        assert_eq!(s.orb.initial_fast_threshold, 12);
        assert_eq!(
            s.orb.min_fast_threshold,
            OrbSettings::default().min_fast_threshold
        );
        assert!((s.camera.camera.fx - 517.3).abs() < 1e-12);
        assert!(s.unknown_keys().is_empty());
    }

    #[test]
    fn detector_choice_parses() {
        assert_eq!("model".parse(), Ok(DetectorChoice::Model));
        assert_eq!("Annotations".parse(), Ok(DetectorChoice::Annotations));
        assert_eq!("none".parse(), Ok(DetectorChoice::None));
        assert!("yolo".parse::<DetectorChoice>().is_err());
        for c in [
            DetectorChoice::Auto,
            DetectorChoice::Model,
            DetectorChoice::Annotations,
            DetectorChoice::None,
        ] {
            assert_eq!(c.to_string().parse(), Ok(c));
        }
    }
}
