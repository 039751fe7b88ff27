//! OpenCV DNN backend (cargo feature `opencv`): darknet and ONNX YOLO models.
//!
//! Two model families, each with its exact pre- and post-processing:
//!
//! - [`ModelKind::YoloV3Darknet`] (`model.cfg` + `model.weights`, e.g. the default
//!   `mobilenetv2-yolov3-nano-voc`): plain resize to the cfg's input size (320x320), RGB, scale
//!   1/255, no letterbox. OpenCV's YOLO layers decode the heads and give rows
//!   `[cx, cy, w, h, obj, class scores * obj]` normalised to 0..1; score = the best class score,
//!   one detection per row, default threshold 0.25; NMS per class, IoU 0.45.
//! - [`ModelKind::Yolox`] (`model.onnx`, e.g. `yolox-nano-coco`): letterbox into 416x416 at the
//!   top-left with `r = min(416/h, 416/w)`, pad value 114, BGR, raw 0..255 values. Output
//!   `[1, N, 5 + classes]`, cells of strides 8, 16, 32 in that order, decoded here as
//!   `xy = (xy + cell) * stride`, `wh = exp(wh) * stride`, score = obj * class (every class above
//!   the threshold counts, as in YOLOX's class-aware NMS), default threshold 0.3, NMS per class
//!   IoU 0.45, boxes divided by `r`.
//!
//! # Threads
//!
//! OpenCV's thread count is process-wide state. The detector sets it to
//! [`DnnConfig::threads`] (default [`DEFAULT_THREADS`] = 2, this machine's core count) before
//! every forward pass, on the calling thread, so it holds whichever thread runs the detector.
//!
//! ```no_run
//! use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
//! use sg_detect::{DetectionInput, Detector};
//!
//! let mut detector = OpenCvDetector::load(
//!     std::path::Path::new("../shared/models/mobilenetv2-yolov3-nano-voc"),
//!     &DnnConfig::default(),
//! )?;
//! let image = sg_detect::load_rgb_image(std::path::Path::new("photo.jpg"))?;
//! for d in detector.detect(&DetectionInput::new(0, 0.0, &image))? {
//!     println!("{} {:.2} {:?}", d.label, d.score, d.bbox);
//! }
//! # Ok::<(), sg_detect::DetectError>(())
//! ```

use std::path::{Path, PathBuf};

use image::RgbImage;
use opencv::core::{self, Mat, Rect, Scalar, Size, Vec3b, Vector, CV_32F, CV_8UC3};
use opencv::dnn;
use opencv::imgproc;
use opencv::prelude::*;

use crate::darknet_cfg::DarknetCfg;
use crate::detection::non_maximum_suppression;
use crate::{BoundingBox, ClassTable, DetectError, Detection, DetectionInput, Detector};

/// Default OpenCV thread count of a detector.
pub const DEFAULT_THREADS: i32 = 2;
/// Default NMS IoU threshold.
pub const DEFAULT_NMS_IOU: f32 = 0.45;
/// Default score threshold of darknet YOLOv3 models.
pub const DEFAULT_YOLOV3_SCORE_THRESHOLD: f32 = 0.25;
/// Default score threshold of YOLOX models.
pub const DEFAULT_YOLOX_SCORE_THRESHOLD: f32 = 0.3;
/// Default YOLOX input size (square).
pub const DEFAULT_YOLOX_INPUT_SIZE: u32 = 416;
/// Letterbox padding value of YOLOX.
pub const YOLOX_PAD_VALUE: f64 = 114.0;
/// Strides of YOLOX's three output levels, in output order.
pub const YOLOX_STRIDES: [u32; 3] = [8, 16, 32];

/// Which pre/post-processing a model needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// Darknet YOLOv3-style model (`.cfg` + `.weights`) decoded by OpenCV's YOLO layers.
    YoloV3Darknet,
    /// YOLOX ONNX model with raw (undecoded) box outputs.
    Yolox,
}

/// Settings of an [`OpenCvDetector`].
#[derive(Debug, Clone)]
pub struct DnnConfig {
    /// Model family; `None` picks it from the files (`.cfg` + `.weights` -> darknet, else `.onnx`
    /// -> YOLOX).
    pub kind: Option<ModelKind>,
    /// Score threshold; `None` uses the model family's default (0.25 darknet, 0.3 YOLOX).
    pub score_threshold: Option<f32>,
    /// NMS IoU threshold (per class).
    pub nms_iou: f32,
    /// OpenCV thread count set before every forward pass (>= 1).
    pub threads: i32,
    /// YOLOX input size (ignored for darknet, whose size comes from the cfg).
    pub yolox_input_size: u32,
    /// Class table replacing the one found with the model (must have the model's class count).
    pub classes: Option<ClassTable>,
}

impl Default for DnnConfig {
    fn default() -> Self {
        Self {
            kind: None,
            score_threshold: None,
            nms_iou: DEFAULT_NMS_IOU,
            threads: DEFAULT_THREADS,
            yolox_input_size: DEFAULT_YOLOX_INPUT_SIZE,
            classes: None,
        }
    }
}

/// The model files of a directory.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelFiles {
    /// Darknet cfg and weights.
    Darknet {
        /// The `.cfg` file.
        cfg: PathBuf,
        /// The `.weights` file.
        weights: PathBuf,
    },
    /// An ONNX file.
    Onnx(PathBuf),
}

fn single_with_extension(
    dir: &Path,
    ext: &str,
    preferred: &str,
) -> Result<Option<PathBuf>, DetectError> {
    let preferred_path = dir.join(preferred);
    if preferred_path.is_file() {
        return Ok(Some(preferred_path));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| DetectError::io(dir, e))?;
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()) == Some(ext))
        .collect();
    found.sort();
    match found.len() {
        0 => Ok(None),
        1 => Ok(found.pop()),
        _ => Err(DetectError::model(
            dir,
            format!("several .{ext} files and no {preferred}; keep one or name it {preferred}"),
        )),
    }
}

impl ModelFiles {
    /// Finds the model files of `dir` (`model.cfg`/`model.weights`/`model.onnx` preferred,
    /// otherwise the only file with that extension).
    pub fn in_dir(dir: &Path, kind: Option<ModelKind>) -> Result<Self, DetectError> {
        if !dir.is_dir() {
            return Err(DetectError::ModelNotFound {
                name: dir.display().to_string(),
                searched: vec![dir.to_path_buf()],
            });
        }
        let cfg = single_with_extension(dir, "cfg", "model.cfg")?;
        let weights = single_with_extension(dir, "weights", "model.weights")?;
        let onnx = single_with_extension(dir, "onnx", "model.onnx")?;
        let darknet = match (cfg, weights) {
            (Some(cfg), Some(weights)) => Some(ModelFiles::Darknet { cfg, weights }),
            (Some(_), None) => {
                return Err(DetectError::model(
                    dir,
                    "has a .cfg file but no .weights file",
                ))
            }
            (None, Some(_)) => {
                return Err(DetectError::model(
                    dir,
                    "has a .weights file but no .cfg file",
                ))
            }
            (None, None) => None,
        };
        let onnx = onnx.map(ModelFiles::Onnx);
        match kind {
            Some(ModelKind::YoloV3Darknet) => {
                darknet.ok_or_else(|| DetectError::model(dir, "no darknet .cfg + .weights files"))
            }
            Some(ModelKind::Yolox) => onnx.ok_or_else(|| DetectError::model(dir, "no .onnx file")),
            None => darknet.or(onnx).ok_or_else(|| {
                DetectError::model(dir, "no model files (.cfg + .weights, or .onnx)")
            }),
        }
    }
}

fn cv(context: impl Into<String>) -> impl FnOnce(opencv::Error) -> DetectError {
    let context = context.into();
    move |source| DetectError::OpenCv { context, source }
}

fn path_str(path: &Path) -> Result<&str, DetectError> {
    path.to_str().ok_or_else(|| {
        DetectError::model(path, "path is not valid UTF-8 (OpenCV needs UTF-8 paths)")
    })
}

/// A YOLO detector running in OpenCV's DNN module (see the [module docs](self)).
pub struct OpenCvDetector {
    net: dnn::Net,
    kind: ModelKind,
    output_names: Vector<String>,
    input_width: i32,
    input_height: i32,
    classes: ClassTable,
    score_threshold: f32,
    nms_iou: f32,
    threads: i32,
    model_dir: PathBuf,
    outputs: Vector<Mat>,
    /// NaN or infinite values in the outputs of the test forward pass of [`Self::load`].
    non_finite_test_outputs: usize,
}

// SAFETY: a `cv::dnn::Net` and the `Mat`s it owns are plain heap objects without thread
// affinity; OpenCV documents that a Net must not be used by two threads at once, which `&mut
// self` on every use guarantees. Moving the owner to another thread is therefore sound.
unsafe impl Send for OpenCvDetector {}

impl std::fmt::Debug for OpenCvDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenCvDetector")
            .field("kind", &self.kind)
            .field("model_dir", &self.model_dir)
            .field("input", &(self.input_width, self.input_height))
            .field("classes", &self.classes.len())
            .field("score_threshold", &self.score_threshold)
            .field("nms_iou", &self.nms_iou)
            .field("threads", &self.threads)
            .finish()
    }
}

impl OpenCvDetector {
    /// Loads the model of directory `dir` and checks it with one forward pass on a blank image.
    ///
    /// Errors: [`DetectError::ModelNotFound`] when `dir` is missing, [`DetectError::InvalidModel`]
    /// for incomplete, truncated or unexpected models (naming the file), and
    /// [`DetectError::InvalidConfig`] for bad thresholds or a class table of the wrong size.
    pub fn load(dir: &Path, config: &DnnConfig) -> Result<Self, DetectError> {
        if !(config.nms_iou.is_finite() && (0.0..=1.0).contains(&config.nms_iou)) {
            return Err(DetectError::config(
                None,
                format!("NMS IoU must be in [0, 1], got {}", config.nms_iou),
            ));
        }
        if let Some(t) = config.score_threshold {
            if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
                return Err(DetectError::config(
                    None,
                    format!("score threshold must be in [0, 1], got {t}"),
                ));
            }
        }
        if config.threads < 1 {
            return Err(DetectError::config(
                None,
                format!("thread count must be >= 1, got {}", config.threads),
            ));
        }
        let files = ModelFiles::in_dir(dir, config.kind)?;
        core::set_num_threads(config.threads).map_err(cv("setting the thread count"))?;
        let (mut net, kind, input_width, input_height, class_count, model_file) = match &files {
            ModelFiles::Darknet { cfg, weights } => {
                let parsed = DarknetCfg::from_file(cfg)?;
                parsed.check_weights_file(weights)?;
                let classes = parsed.classes(cfg)?;
                let net = dnn::read_net_from_darknet(path_str(cfg)?, path_str(weights)?)
                    .map_err(|e| DetectError::model(cfg, format!("OpenCV cannot load it: {e}")))?;
                let w = i32::try_from(parsed.width)
                    .map_err(|_| DetectError::model(cfg, "input width too large"))?;
                let h = i32::try_from(parsed.height)
                    .map_err(|_| DetectError::model(cfg, "input height too large"))?;
                (
                    net,
                    ModelKind::YoloV3Darknet,
                    w,
                    h,
                    Some(classes),
                    weights.clone(),
                )
            }
            ModelFiles::Onnx(onnx) => {
                let net = dnn::read_net_from_onnx(path_str(onnx)?)
                    .map_err(|e| DetectError::model(onnx, format!("OpenCV cannot load it: {e}")))?;
                let size = i32::try_from(config.yolox_input_size)
                    .map_err(|_| DetectError::config(None, "YOLOX input size too large"))?;
                if size <= 0 || config.yolox_input_size % 32 != 0 {
                    return Err(DetectError::config(
                        None,
                        format!("YOLOX input size must be a positive multiple of 32, got {size}"),
                    ));
                }
                (net, ModelKind::Yolox, size, size, None, onnx.clone())
            }
        };
        if net.empty().map_err(cv("checking the network"))? {
            return Err(DetectError::model(
                &model_file,
                "OpenCV loaded an empty network",
            ));
        }
        net.set_preferable_backend(dnn::DNN_BACKEND_OPENCV)
            .map_err(cv("selecting the OpenCV backend"))?;
        net.set_preferable_target(dnn::DNN_TARGET_CPU)
            .map_err(cv("selecting the CPU target"))?;
        let output_names = net
            .get_unconnected_out_layers_names()
            .map_err(cv("listing output layers"))?;
        let default_threshold = match kind {
            ModelKind::YoloV3Darknet => DEFAULT_YOLOV3_SCORE_THRESHOLD,
            ModelKind::Yolox => DEFAULT_YOLOX_SCORE_THRESHOLD,
        };
        let mut detector = Self {
            net,
            kind,
            output_names,
            input_width,
            input_height,
            classes: ClassTable::voc(),
            score_threshold: config.score_threshold.unwrap_or(default_threshold),
            nms_iou: config.nms_iou,
            threads: config.threads,
            model_dir: dir.to_path_buf(),
            outputs: Vector::new(),
            non_finite_test_outputs: 0,
        };
        // One forward pass on a blank image validates the outputs and gives the class count.
        let blank = RgbImage::from_pixel(
            input_width.unsigned_abs(),
            input_height.unsigned_abs(),
            image::Rgb([128, 128, 128]),
        );
        detector.forward(&blank).map_err(|e| {
            DetectError::model(
                &model_file,
                format!("a test forward pass on a blank image failed: {e}"),
            )
        })?;
        let output_classes = detector.check_outputs(&model_file)?;
        detector.non_finite_test_outputs = detector.non_finite_output_values();
        if detector.non_finite_test_outputs > 0 {
            tracing::warn!(
                "{}: {}",
                model_file.display(),
                detector.warnings().join("; ")
            );
        }
        if let Some(declared) = class_count {
            if declared != output_classes {
                return Err(DetectError::model(
                    &model_file,
                    format!(
                        "cfg declares {declared} classes but the network outputs {output_classes}"
                    ),
                ));
            }
        }
        detector.classes = match &config.classes {
            Some(table) => table.clone(),
            None => default_classes(dir, output_classes)?,
        };
        if detector.classes.len() != output_classes {
            return Err(DetectError::config(
                None,
                format!(
                    "class table has {} classes but the model {} outputs {output_classes}",
                    detector.classes.len(),
                    model_file.display()
                ),
            ));
        }
        tracing::info!(
            model = %dir.display(),
            kind = ?kind,
            classes = output_classes,
            threads = config.threads,
            "OpenCV DNN detector loaded"
        );
        Ok(detector)
    }

    /// The model family.
    pub fn kind(&self) -> ModelKind {
        self.kind
    }

    /// Network input size `(width, height)`.
    pub fn input_size(&self) -> (i32, i32) {
        (self.input_width, self.input_height)
    }

    /// Score threshold in use.
    pub fn score_threshold(&self) -> f32 {
        self.score_threshold
    }

    /// Sets the score threshold (clamped to [0, 1]; NaN is ignored).
    pub fn set_score_threshold(&mut self, threshold: f32) {
        if !threshold.is_nan() {
            self.score_threshold = threshold.clamp(0.0, 1.0);
        }
    }

    /// NMS IoU threshold in use.
    pub fn nms_iou(&self) -> f32 {
        self.nms_iou
    }

    /// OpenCV thread count set before each forward pass.
    pub fn threads(&self) -> i32 {
        self.threads
    }

    /// Replaces the class table (same class count as the model).
    pub fn set_classes(&mut self, classes: ClassTable) -> Result<(), DetectError> {
        if classes.len() != self.classes.len() {
            return Err(DetectError::config(
                None,
                format!(
                    "class table has {} classes, the model {}",
                    classes.len(),
                    self.classes.len()
                ),
            ));
        }
        self.classes = classes;
        Ok(())
    }

    /// Runs pre-processing and the forward pass; the raw outputs stay in `self.outputs`.
    /// Returns the letterbox scale (1 for darknet's plain resize).
    fn forward(&mut self, image: &RgbImage) -> Result<f64, DetectError> {
        let (width, height) = image.dimensions();
        if width == 0 || height == 0 {
            return Err(DetectError::image(None, "image has no pixels"));
        }
        let rows =
            i32::try_from(height).map_err(|_| DetectError::image(None, "image too large"))?;
        let cols = i32::try_from(width).map_err(|_| DetectError::image(None, "image too large"))?;
        if core::get_num_threads().map_err(cv("reading the thread count"))? != self.threads {
            core::set_num_threads(self.threads).map_err(cv("setting the thread count"))?;
        }
        let source = Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, image.as_raw())
            .map_err(cv("wrapping the image"))?;
        let (blob, scale) = match self.kind {
            ModelKind::YoloV3Darknet => {
                // The image is RGB already: no channel swap.
                let blob = dnn::blob_from_image(
                    &source,
                    1.0 / 255.0,
                    Size::new(self.input_width, self.input_height),
                    Scalar::default(),
                    false,
                    false,
                    CV_32F,
                )
                .map_err(cv("building the input blob"))?;
                (blob, 1.0)
            }
            ModelKind::Yolox => {
                let size = self.input_width;
                let r = (f64::from(size) / f64::from(rows)).min(f64::from(size) / f64::from(cols));
                let new_w = ((f64::from(cols) * r) as i32).clamp(1, size);
                let new_h = ((f64::from(rows) * r) as i32).clamp(1, size);
                let mut resized = Mat::default();
                imgproc::resize(
                    &source,
                    &mut resized,
                    Size::new(new_w, new_h),
                    0.0,
                    0.0,
                    imgproc::INTER_LINEAR,
                )
                .map_err(cv("resizing for the letterbox"))?;
                let mut padded = Mat::new_rows_cols_with_default(
                    size,
                    size,
                    CV_8UC3,
                    Scalar::all(YOLOX_PAD_VALUE),
                )
                .map_err(cv("allocating the letterbox"))?;
                {
                    let mut top_left = padded
                        .roi_mut(Rect::new(0, 0, new_w, new_h))
                        .map_err(cv("letterbox region"))?;
                    resized
                        .copy_to(&mut top_left)
                        .map_err(cv("filling the letterbox"))?;
                }
                // YOLOX expects BGR: swap the RGB input.
                let blob = dnn::blob_from_image(
                    &padded,
                    1.0,
                    Size::new(size, size),
                    Scalar::default(),
                    true,
                    false,
                    CV_32F,
                )
                .map_err(cv("building the input blob"))?;
                (blob, r)
            }
        };
        self.net
            .set_input(&blob, "", 1.0, Scalar::default())
            .map_err(cv("setting the network input"))?;
        self.net
            .forward(&mut self.outputs, &self.output_names)
            .map_err(cv("forward pass"))?;
        Ok(scale)
    }

    /// NaN or infinite values in the outputs of the last forward pass.
    fn non_finite_output_values(&self) -> usize {
        self.outputs
            .iter()
            .map(|output| {
                output
                    .data_typed::<f32>()
                    .map_or(0, |values| values.iter().filter(|v| !v.is_finite()).count())
            })
            .sum()
    }

    /// NaN or infinite values the network gave on the blank test image of [`Self::load`]
    /// (a damaged weights file; such a network detects nothing).
    pub fn non_finite_test_outputs(&self) -> usize {
        self.non_finite_test_outputs
    }

    /// Checks the shape of the outputs of the last forward pass; returns the class count.
    fn check_outputs(&self, model_file: &Path) -> Result<usize, DetectError> {
        if self.outputs.is_empty() {
            return Err(DetectError::model(model_file, "the network has no outputs"));
        }
        let mut classes = None;
        for (index, output) in self.outputs.iter().enumerate() {
            let (rows, cols) = output_rows_cols(&output).map_err(|reason| {
                DetectError::model(model_file, format!("output {index}: {reason}"))
            })?;
            if cols <= 5 {
                return Err(DetectError::model(
                    model_file,
                    format!(
                        "output {index} has rows of {cols} values; a YOLO model gives 5 + classes"
                    ),
                ));
            }
            if classes.replace(cols - 5).is_some_and(|c| c != cols - 5) {
                return Err(DetectError::model(
                    model_file,
                    "outputs disagree on the class count",
                ));
            }
            if self.kind == ModelKind::Yolox {
                let expected: usize = YOLOX_STRIDES
                    .iter()
                    .map(|s| {
                        let cells = self.input_width as usize / *s as usize;
                        cells * cells
                    })
                    .sum();
                if rows != expected {
                    return Err(DetectError::model(
                        model_file,
                        format!(
                            "YOLOX output has {rows} rows, expected {expected} for a {}x{} input \
                             (strides 8, 16, 32): wrong input size or not a YOLOX model",
                            self.input_width, self.input_width
                        ),
                    ));
                }
            }
        }
        classes.ok_or_else(|| DetectError::model(model_file, "the network has no outputs"))
    }

    /// Decodes the outputs of the last forward pass into candidate detections (before NMS).
    fn decode(
        &self,
        image_width: u32,
        image_height: u32,
        scale: f64,
    ) -> Result<Vec<Detection>, DetectError> {
        let mut candidates = Vec::new();
        for output in self.outputs.iter() {
            let (rows, cols) = output_rows_cols(&output).map_err(|reason| {
                DetectError::model(&self.model_dir, format!("output: {reason}"))
            })?;
            let data = output
                .data_typed::<f32>()
                .map_err(cv("reading the outputs"))?;
            let class_count = cols - 5;
            if class_count != self.classes.len() || data.len() != rows * cols {
                return Err(DetectError::model(
                    &self.model_dir,
                    "output shape changed between frames",
                ));
            }
            match self.kind {
                ModelKind::YoloV3Darknet => {
                    let (w, h) = (f64::from(image_width), f64::from(image_height));
                    for row in data.chunks_exact(cols) {
                        let scores = &row[5..];
                        let Some((class_id, &score)) =
                            scores.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))
                        else {
                            continue;
                        };
                        if score.is_nan() || score <= self.score_threshold {
                            continue;
                        }
                        let bbox = BoundingBox::from_center(
                            f64::from(row[0]) * w,
                            f64::from(row[1]) * h,
                            f64::from(row[2]) * w,
                            f64::from(row[3]) * h,
                        );
                        self.push_candidate(&mut candidates, class_id, score, bbox);
                    }
                }
                ModelKind::Yolox => {
                    let mut index = 0usize;
                    let mut rows_iter = data.chunks_exact(cols);
                    for stride in YOLOX_STRIDES {
                        let cells = (self.input_width as u32 / stride) as usize;
                        let s = f64::from(stride);
                        for cy in 0..cells {
                            for cx in 0..cells {
                                let Some(row) = rows_iter.next() else {
                                    return Err(DetectError::model(
                                        &self.model_dir,
                                        "YOLOX output too short",
                                    ));
                                };
                                index += 1;
                                let objectness = row[4];
                                if objectness.is_nan() || objectness <= self.score_threshold {
                                    // score = obj * class <= obj: nothing above the threshold.
                                    continue;
                                }
                                let centre_x = (f64::from(row[0]) + cx as f64) * s / scale;
                                let centre_y = (f64::from(row[1]) + cy as f64) * s / scale;
                                let bw = f64::from(row[2]).exp() * s / scale;
                                let bh = f64::from(row[3]).exp() * s / scale;
                                let bbox = BoundingBox::from_center(centre_x, centre_y, bw, bh);
                                for (class_id, &class_score) in row[5..].iter().enumerate() {
                                    let score = objectness * class_score;
                                    if score > self.score_threshold {
                                        self.push_candidate(&mut candidates, class_id, score, bbox);
                                    }
                                }
                            }
                        }
                    }
                    debug_assert_eq!(index, rows);
                }
            }
        }
        Ok(candidates)
    }

    fn push_candidate(
        &self,
        candidates: &mut Vec<Detection>,
        class_id: usize,
        score: f32,
        bbox: BoundingBox,
    ) {
        if !bbox.is_finite() {
            return;
        }
        let label = self.classes.name(class_id).unwrap_or("unknown");
        candidates.push(Detection::new(class_id, label, score, bbox));
    }

    /// Forward pass and decoding without NMS: every candidate above the score threshold.
    pub fn detect_candidates(&mut self, image: &RgbImage) -> Result<Vec<Detection>, DetectError> {
        let scale = self.forward(image)?;
        self.decode(image.width(), image.height(), scale)
    }
}

/// `(rows, values per row)` of a 2-D `[rows, cols]` or 3-D `[1, rows, cols]` float output.
fn output_rows_cols(output: &Mat) -> Result<(usize, usize), String> {
    if output.typ() != CV_32F {
        return Err(format!("type {} is not 32-bit float", output.typ()));
    }
    let dims = output.mat_size();
    let dims: Vec<i32> = dims.iter().copied().collect();
    let (rows, cols) = match dims.as_slice() {
        [rows, cols] => (*rows, *cols),
        [1, rows, cols] => (*rows, *cols),
        other => return Err(format!("unexpected output shape {other:?}")),
    };
    let rows = usize::try_from(rows).map_err(|_| "negative size".to_string())?;
    let cols = usize::try_from(cols).map_err(|_| "negative size".to_string())?;
    Ok((rows, cols))
}

/// The class table of a model directory: `classes.txt` (or `*.names`) when present, else VOC
/// for 20 classes and COCO for 80.
fn default_classes(dir: &Path, class_count: usize) -> Result<ClassTable, DetectError> {
    for name in ["classes.txt", "classes.names", "voc.names", "coco.names"] {
        let path = dir.join(name);
        if path.is_file() {
            let table = ClassTable::from_names_file(&path)?;
            if table.len() != class_count {
                return Err(DetectError::model(
                    &path,
                    format!(
                        "lists {} classes but the model outputs {class_count}",
                        table.len()
                    ),
                ));
            }
            return Ok(table);
        }
    }
    match class_count {
        20 => Ok(ClassTable::voc()),
        80 => Ok(ClassTable::coco()),
        n => Err(DetectError::model(
            dir,
            format!("the model outputs {n} classes; put their names in classes.txt (one per line)"),
        )),
    }
}

impl Detector for OpenCvDetector {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        let candidates = self.detect_candidates(input.image)?;
        Ok(non_maximum_suppression(
            candidates,
            f64::from(self.nms_iou),
            true,
        ))
    }

    fn classes(&self) -> &ClassTable {
        &self.classes
    }

    fn name(&self) -> String {
        let model = self
            .model_dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.model_dir.display().to_string());
        format!("opencv-dnn:{model}")
    }

    fn warnings(&self) -> Vec<String> {
        if self.non_finite_test_outputs == 0 {
            return Vec::new();
        }
        vec![format!(
            "the network gives {} NaN or infinite output values on a blank test image: the \
             weights are damaged (NaN or infinite numbers) and it will detect nothing",
            self.non_finite_test_outputs
        )]
    }
}

/// Decodes PNG/JPEG bytes with OpenCV's `imdecode` (as `cv2.imread` does: EXIF orientation
/// applied, native bit depth kept so that 16-bit files can be rejected) and converts to RGB
/// following the policy of [`image_io`](crate::image_io).
pub(crate) fn decode_with_opencv(
    bytes: &[u8],
    source: Option<&Path>,
) -> Result<RgbImage, DetectError> {
    use opencv::imgcodecs;
    let buffer = Vector::<u8>::from_slice(bytes);
    let decoded = imgcodecs::imdecode(
        &buffer,
        imgcodecs::IMREAD_ANYDEPTH | imgcodecs::IMREAD_ANYCOLOR,
    )
    .map_err(cv("decoding the image"))?;
    if decoded.empty() {
        return Err(DetectError::image(
            source,
            "cannot decode (corrupted or truncated?)",
        ));
    }
    let depth = decoded.depth();
    if depth != core::CV_8U {
        let what = match depth {
            core::CV_16U | core::CV_16S => "16-bit",
            core::CV_32F | core::CV_64F => "floating-point",
            _ => "non-8-bit",
        };
        return Err(DetectError::image(
            source,
            format!(
                "unsupported pixel format: {what} with {} channel(s); detectors need an 8-bit \
                 colour (or grey) image; 16-bit and float images (depth maps?) are rejected",
                decoded.channels()
            ),
        ));
    }
    let code = match decoded.channels() {
        1 => imgproc::COLOR_GRAY2RGB,
        3 => imgproc::COLOR_BGR2RGB,
        4 => imgproc::COLOR_BGRA2RGB,
        n => {
            return Err(DetectError::image(
                source,
                format!("unsupported channel count {n}"),
            ))
        }
    };
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&decoded, &mut rgb, code).map_err(cv("converting to RGB"))?;
    let (cols, rows) = (rgb.cols(), rgb.rows());
    if cols <= 0 || rows <= 0 {
        return Err(DetectError::image(
            source,
            format!("image has no pixels ({cols}x{rows})"),
        ));
    }
    let data = rgb
        .data_bytes()
        .map_err(cv("reading the decoded pixels"))?
        .to_vec();
    RgbImage::from_raw(cols.unsigned_abs(), rows.unsigned_abs(), data)
        .ok_or_else(|| DetectError::image(source, "decoded buffer has an unexpected size"))
}
