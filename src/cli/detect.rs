//! `sg-slam detect`: runs the object detector on image files.
//!
//! ```text
//! sg-slam detect [--model DIR] [--threshold T] [--json FILE] [--draw FILE] IMAGE...
//! ```
//!
//! Prints the detections of every image; `--json` writes
//! `{"IMAGE_FILE_NAME": {"width": W, "height": H, "detections": [{"class", "score", "x", "y", "w", "h"}]}}`
//! (boxes in source-image pixels, top-left corner and size); `--draw` writes the image with its
//! boxes (to FILE for one image; for several, FILE is a directory that receives each image under
//! its own file name).
//!
//! The model is found through `--model DIR` or the default search path (see
//! `sg_detect::locate`): `$SG_MODEL_DIR`, `../shared/models/<name>` beside the working directory
//! or the executable's workspace, then `~/.local/share/sg-slam/models/<name>`. 8-bit grey images
//! are converted to RGB; 16-bit or float images are rejected (see `sg_detect::image_io`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use sg_detect::{DetectionInput, Detector};

/// Arguments of `sg-slam detect`.
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Model directory (darknet `.cfg` + `.weights`, or YOLOX `.onnx`), or a model name to look
    /// up in the default search path. Default: mobilenetv2-yolov3-nano-voc.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Score threshold in [0, 1] (default: the model's, 0.25 darknet / 0.3 YOLOX).
    #[arg(long, value_name = "T")]
    pub threshold: Option<f32>,
    /// NMS IoU threshold (per class).
    #[arg(long, value_name = "IOU", default_value_t = 0.45)]
    pub nms_iou: f32,
    /// OpenCV thread count.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub threads: i32,
    /// YAML file of class overrides (dynamic flags and weights), see sg_detect::classes.
    #[arg(long, value_name = "YAML")]
    pub classes: Option<PathBuf>,
    /// Write all detections as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write the image(s) with boxes drawn (FILE for one image, a directory for several).
    #[arg(long, value_name = "FILE")]
    pub draw: Option<PathBuf>,
    /// Images to run on (PNG or JPEG).
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
}

/// Runs `sg-slam detect`.
pub fn run(args: DetectArgs) -> anyhow::Result<()> {
    let mut detector = open_detector(&args)?;
    if let Some(yaml) = &args.classes {
        let mut table = detector.classes().clone();
        table.apply_yaml_file(yaml)?;
        set_classes(&mut detector, table)?;
    }
    let mut names = std::collections::BTreeSet::new();
    for image in &args.images {
        let name = file_name(image)?;
        if !names.insert(name.clone()) {
            bail!(
                "two images share the file name `{name}`: the JSON output keys images by file name"
            );
        }
    }
    let draw_dir = match (&args.draw, args.images.len()) {
        (Some(dir), n) if n > 1 => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the --draw directory {}", dir.display()))?;
            Some(dir.clone())
        }
        _ => None,
    };

    let mut report = serde_json::Map::new();
    let mut failures = Vec::new();
    for (index, path) in args.images.iter().enumerate() {
        let name = file_name(path)?;
        let image = match sg_detect::load_rgb_image(path) {
            Ok(image) => image,
            Err(e) => {
                eprintln!("error: {e}");
                failures.push(path.display().to_string());
                continue;
            }
        };
        let detections = detector
            .detect(&DetectionInput::new(index as u64, 0.0, &image))
            .with_context(|| format!("detection failed on {}", path.display()))?;
        println!(
            "{name} ({}x{}): {} detection{}",
            image.width(),
            image.height(),
            detections.len(),
            if detections.len() == 1 { "" } else { "s" }
        );
        for d in &detections {
            println!(
                "  {:<12} {:.3}  x {:7.1}  y {:7.1}  w {:7.1}  h {:7.1}",
                d.label, d.score, d.bbox.x, d.bbox.y, d.bbox.width, d.bbox.height
            );
        }
        let entries: Vec<serde_json::Value> = detections
            .iter()
            .map(|d| {
                serde_json::json!({
                    "class": d.label,
                    "score": d.score,
                    "x": d.bbox.x,
                    "y": d.bbox.y,
                    "w": d.bbox.width,
                    "h": d.bbox.height,
                })
            })
            .collect();
        report.insert(
            name.clone(),
            serde_json::json!({"width": image.width(), "height": image.height(), "detections": entries}),
        );
        if let Some(target) = &args.draw {
            let out = match &draw_dir {
                Some(dir) => dir.join(&name),
                None => target.clone(),
            };
            let mut drawn = image.clone();
            sg_detect::draw::draw_detections(&mut drawn, &detections);
            drawn
                .save(&out)
                .with_context(|| format!("cannot write the drawn image {}", out.display()))?;
        }
    }
    if let Some(json_path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::Value::Object(report))?;
        std::fs::write(json_path, text + "\n")
            .with_context(|| format!("cannot write {}", json_path.display()))?;
    }
    if !failures.is_empty() {
        bail!(
            "{} of {} images could not be read: {}",
            failures.len(),
            args.images.len(),
            failures.join(", ")
        );
    }
    Ok(())
}

fn file_name(path: &Path) -> anyhow::Result<String> {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .with_context(|| format!("{} is not a file path", path.display()))
}

#[cfg(feature = "opencv-dnn")]
type CliDetector = sg_detect::opencv_dnn::OpenCvDetector;

#[cfg(feature = "opencv-dnn")]
fn open_detector(args: &DetectArgs) -> anyhow::Result<CliDetector> {
    use sg_detect::locate::{ModelSearch, DEFAULT_MODEL_NAME};
    use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
    let dir = ModelSearch::new(DEFAULT_MODEL_NAME)
        .with_explicit(args.model.as_ref())
        .find()?;
    let config = DnnConfig {
        score_threshold: args.threshold,
        nms_iou: args.nms_iou,
        threads: args.threads,
        ..DnnConfig::default()
    };
    tracing::info!(model = %dir.display(), threads = args.threads, "loading the detector");
    Ok(OpenCvDetector::load(&dir, &config)?)
}

#[cfg(feature = "opencv-dnn")]
fn set_classes(detector: &mut CliDetector, table: sg_detect::ClassTable) -> anyhow::Result<()> {
    Ok(detector.set_classes(table)?)
}

#[cfg(not(feature = "opencv-dnn"))]
type CliDetector = Box<dyn Detector>;

#[cfg(not(feature = "opencv-dnn"))]
fn open_detector(_args: &DetectArgs) -> anyhow::Result<CliDetector> {
    bail!(
        "this sg-slam was built without the `opencv` feature: no CNN detector backend is available"
    )
}

#[cfg(not(feature = "opencv-dnn"))]
fn set_classes(_detector: &mut CliDetector, _table: sg_detect::ClassTable) -> anyhow::Result<()> {
    Ok(())
}
