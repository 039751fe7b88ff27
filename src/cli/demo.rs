//! `sg-slam demo`: the whole system on built-in synthetic data. Renders an sg-sim `walking_xyz`
//! sequence (people dressed in real photographs walking, exact ground truth, annotation boxes),
//! prints the shipped CNN's person recall against the simulator's truth, runs
//! [`sg_slam::system`] with that CNN (or, with `--detector annotations`, the simulator's boxes
//! as a perfect detector), prints ATE against ground truth and the rejected keypoints' precision
//! and recall against the simulator's masks, objects found against the simulator's objects,
//! timing, and where every output is.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use sg_detect::{AnnotationDetector, Detector};
use sg_sim::{Preset, SimOptions, Simulation};
use sg_slam::system::{self, DetectorChoice, SystemSettings, OUTPUT_FILES};

/// Arguments of `sg-slam demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder: the sequence goes to `<out>/sequence`, the run to `<out>/run`.
    #[arg(long, default_value = "sg-slam-demo")]
    pub out: PathBuf,
    /// Frames of the synthetic walking_xyz sequence.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Shared data directory (real fr3 trajectory replayed when present). Default:
    /// $SG_SHARED_DIR, else ../shared.
    #[arg(long)]
    pub shared_dir: Option<PathBuf>,
    /// Detector of the run: `model` (the shipped CNN, what a user runs) or `annotations` (the
    /// simulator's boxes: a perfect detector). Default: model when it is found (built with the
    /// `opencv-dnn` feature and the model in `$SG_SHARED_DIR/models`), else annotations.
    #[arg(long, value_name = "model|annotations")]
    pub detector: Option<DetectorChoice>,
}

/// Runs the demo.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let sequence_dir = args.out.join("sequence");
    let run_dir = args.out.join("run");
    let shared = args
        .shared_dir
        .clone()
        .or_else(|| std::env::var_os("SG_SHARED_DIR").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("../shared"));
    let options = SimOptions {
        frames: Some(args.frames),
        seed: args.seed,
        // The demo's own output folder: a rerun replaces the previous sequence.
        overwrite: true,
        ..SimOptions::new(Preset::WalkingXyz)
    }
    .with_shared_dir(&shared);
    let started = std::time::Instant::now();
    let simulation = Simulation::new(options)?;
    println!(
        "rendering {} frames of walking_xyz to {}",
        simulation.len(),
        sequence_dir.display()
    );
    let bar = indicatif::ProgressBar::new(simulation.len() as u64);
    simulation
        .write_with_progress(&sequence_dir, &|done| bar.set_position(done as u64))
        .with_context(|| format!("writing {}", sequence_dir.display()))?;
    bar.finish_and_clear();
    let render_s = started.elapsed().as_secs_f64();

    print_detector_recall(&sequence_dir);

    let choice = match args.detector {
        Some(choice) => choice,
        None => match default_model() {
            Ok(()) => DetectorChoice::Model,
            Err(e) => {
                println!("no CNN to run ({e:#}); the run uses the simulator's boxes instead");
                DetectorChoice::Annotations
            }
        },
    };
    let (settings, detector): (Option<SystemSettings>, Option<Box<dyn Detector>>) = match choice {
        DetectorChoice::Model => {
            let camera = sequence_dir.join("camera.yaml");
            let mut settings = SystemSettings::from_file(&camera)
                .with_context(|| format!("reading {}", camera.display()))?;
            settings.detection.detector = DetectorChoice::Model;
            (Some(settings), None)
        }
        DetectorChoice::Annotations => (
            None,
            Some(Box::new(AnnotationDetector::open(
                &sequence_dir.join("annotations.json"),
            )?)),
        ),
        other => anyhow::bail!("--detector {other}: the demo runs `model` or `annotations`"),
    };
    println!("running SG-SLAM with --detector {choice} (tracking, detection, mapping threads)");
    let bar = indicatif::ProgressBar::new(args.frames as u64);
    let progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = Arc::clone(&stop);
    ctrlc::set_handler(move || {
        if handler_stop.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("Ctrl-C: stopping and writing every output (Ctrl-C again to abort)");
    })
    .context("installing the Ctrl-C handler")?;
    let summary = system::run_sequence(
        &sequence_dir,
        &run_dir,
        system::RunOptions {
            settings,
            detector,
            progress: Some(&progress),
            stop: Some(stop),
            ..system::RunOptions::default()
        },
    )?;
    bar.finish_and_clear();

    println!(
        "frames tracked: {} / {}, keyframes {}",
        summary.tracked, summary.frames, summary.keyframes
    );
    match summary.ate_rmse {
        Some(ate) => println!("ATE RMSE against ground truth: {ate:.4} m"),
        None => println!("ATE: not computed"),
    }
    if let Some(m) = &summary.rejection.against_masks {
        println!(
            "rejected keypoints against the simulator's person masks: precision {:.3}, recall {:.3} \
             ({} frames)",
            m.precision, m.recall, m.frames
        );
    }
    let database = sg_semantic::ObjectDatabase::load(
        &run_dir.join("objects.json"),
        sg_semantic::DatabaseConfig::default(),
    )?;
    let confirmed: Vec<_> = database.confirmed().cloned().collect();
    let gt_text = std::fs::read_to_string(sequence_dir.join("objects.json"))?;
    let gt = system::groundtruth_object_list(&serde_json::from_str(&gt_text)?);
    let m = system::match_objects(&confirmed, &gt, 0.5);
    println!(
        "objects: {} mapped, {} of {} ground-truth objects found (same class, centre within 0.5 m, \
         mean centre error {:.3} m), {} false",
        m.mapped, m.found, m.groundtruth, m.mean_centre_error, m.false_objects
    );
    println!(
        "timing: render {:.1} s, SLAM {:.1} s wall ({:.1} fps), tracking median {:.1} ms/frame, \
         mapping mean {:.1} ms/keyframe; rejection {}: {} of {} keypoints rejected as dynamic",
        render_s,
        summary.wall_s,
        summary.fps,
        summary.tracking_median_ms,
        summary.mapping_mean_ms,
        summary.rejection.mode,
        summary.features_rejected,
        summary.rejection.keypoints_before
    );
    println!("outputs in {}:", run_dir.display());
    for name in OUTPUT_FILES {
        println!("  {}", run_dir.join(name).display());
    }
    println!(
        "open {} in a browser for the plots",
        run_dir.join("report.html").display()
    );
    Ok(())
}

/// Whether the shipped model can be found (the demo's default detector).
#[cfg(feature = "opencv-dnn")]
fn default_model() -> anyhow::Result<()> {
    use sg_detect::locate::{ModelSearch, DEFAULT_MODEL_NAME};
    ModelSearch::new(DEFAULT_MODEL_NAME).find()?;
    Ok(())
}

#[cfg(not(feature = "opencv-dnn"))]
fn default_model() -> anyhow::Result<()> {
    anyhow::bail!("built without the opencv-dnn feature")
}

/// Runs the shipped CNN on every 5th frame of the rendered sequence and prints its person
/// recall against the simulator's annotations (see `sg_sim::recall`).
#[cfg(feature = "opencv-dnn")]
fn print_detector_recall(sequence_dir: &std::path::Path) {
    match detector_recall(sequence_dir) {
        Ok((counts, model)) => println!(
            "detector {model} on every 5th frame: person recall {:.3} ({} of {} people with \
             visible fraction >= 0.6 and box >= 150 px, IoU >= 0.5), {:.3} labelled as another \
             class, {:.3} false persons per frame",
            counts.recall(),
            counts.found,
            counts.people,
            counts.mislabelled_share(),
            counts.false_per_frame()
        ),
        Err(e) => println!("detector recall: not measured ({e:#})"),
    }
}

#[cfg(not(feature = "opencv-dnn"))]
fn print_detector_recall(_sequence_dir: &std::path::Path) {
    println!("detector recall: not measured (built without the opencv-dnn feature)");
}

#[cfg(feature = "opencv-dnn")]
fn detector_recall(
    sequence_dir: &std::path::Path,
) -> anyhow::Result<(sg_sim::recall::RecallCounts, String)> {
    use sg_detect::locate::{ModelSearch, DEFAULT_MODEL_NAME};
    use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
    use sg_detect::{DetectionInput, Detector};
    use sg_sim::recall::{RecallCounts, RecallCriteria, ScoredBox};
    let dir = ModelSearch::new(DEFAULT_MODEL_NAME).find()?;
    let mut detector = OpenCvDetector::load(&dir, &DnnConfig::default())?;
    let truth = sg_dataset::Annotations::read(sequence_dir.join("annotations.json"))?;
    let list = std::fs::read_to_string(sequence_dir.join("rgb.txt"))?;
    let mut counts = RecallCounts::default();
    let frames = list
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    for (index, line) in frames.enumerate().step_by(5) {
        let mut fields = line.split_whitespace();
        let (Some(t), Some(file)) = (fields.next(), fields.next()) else {
            continue;
        };
        let timestamp: f64 = t.parse()?;
        let image = sg_detect::load_rgb_image(&sequence_dir.join(file))?;
        let found = detector.detect(&DetectionInput::new(index as u64, timestamp, &image))?;
        let boxes: Vec<ScoredBox> = found
            .iter()
            .map(|d| ScoredBox {
                class: d.label.clone(),
                score: f64::from(d.score),
                rect: [d.bbox.x, d.bbox.y, d.bbox.right(), d.bbox.bottom()],
            })
            .collect();
        counts.add_frame(
            truth.detections_at(timestamp),
            &[],
            &boxes,
            image.dimensions(),
            &RecallCriteria::default(),
        );
    }
    Ok((counts, DEFAULT_MODEL_NAME.to_string()))
}
