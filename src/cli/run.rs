//! `sg-slam run --dataset DIR --out DIR [--config FILE] [--mode off|s|g|sg]
//! [--detector model|annotations|none|auto] [--frames N] [--debug-images DIR --debug-every N]
//! [--save-map FILE] [--load-map FILE [--localization-only]]`:
//! runs the whole SG-SLAM system ([`sg_slam::system`]: tracking with dynamic-feature rejection,
//! the detection thread, the mapping thread) on a TUM-layout RGB-D sequence and writes every
//! output into `--out` (see [`OUTPUT_FILES`]: trajectories, `objects.json`, `octomap.bt`,
//! `cloud.ply`, `map.pgm`/`map.yaml`, `frames.csv` with per-frame rejection statistics and stage
//! times, `report.html`, `summary.json`). It shows a progress bar, prints per-stage timing
//! (median and 90th percentile), the frames tracked, the rejection totals, fps and peak memory
//! and, when the sequence has `groundtruth.txt`, the ATE computed by
//! `sg_geometry::trajectory::evaluate` (the evaluator of `sg-slam eval`).
//!
//! Ctrl-C or SIGTERM stops reading frames; the frames read so far are tracked and mapped and
//! every output is written (a second signal exits at once, saying which outputs were written).
//!
//! Before the first frame the settings are range-checked, `--out` is created and locked
//! against other runs and the `--save-map` target is checked. Each output is written on its
//! own (a failure loses only that file) and the map file after the others. Exit status (see
//! [`exit_status`]): 0 for a complete run with every output written, 1 for an error (bad
//! settings, input or output folder; nothing tracked or written), 2 for bad command-line
//! arguments, [`EXIT_STOPPED`] for a run cut short by a signal (its outputs written),
//! [`EXIT_NOTHING_TRACKED`] for a run that tracked no frame, [`EXIT_OUTPUTS_INCOMPLETE`] when
//! some output could not be written (the message lists what was and was not), 130 for a second
//! signal.
//!
//! Settings come from `--config` (an ORB-SLAM2 `TUM1.yaml`-style file with optional sg-slam
//! sections, see `sg_slam::system::SystemSettings`), else from the sequence's own
//! `camera.yaml` (sg-sim writes one), else from the sequence name (`freiburg1`/`fr1`, `fr2`,
//! `fr3`, `bonn`) with default sg-slam settings. `--mode`, `--detector` and the other flags
//! override the file.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use sg_dataset::settings_for_sequence_name;
use sg_geometry::RejectionMode;
use sg_slam::system::{
    self, DetectorChoice, IncompleteOutputs, OutputLog, RunOptions, RunSummary, SystemSettings,
    OUTPUT_FILES,
};

/// Exit status of a run stopped early by Ctrl-C or SIGTERM (its outputs written).
pub const EXIT_STOPPED: u8 = 3;
/// Exit status of a run that tracked no frame (outputs written, but empty).
pub const EXIT_NOTHING_TRACKED: u8 = 4;
/// Exit status of a run some of whose outputs could not be written (the others were).
pub const EXIT_OUTPUTS_INCOMPLETE: u8 = 5;
/// Longest `--detect-timeout-ms` (one hour, as `Detection.timeoutMs`).
const MAX_DETECT_TIMEOUT_MS: u64 = 3_600_000;

/// Arguments of `sg-slam run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// TUM-layout sequence folder (rgb.txt, depth.txt, rgb/, depth/, optional groundtruth.txt,
    /// annotations.json).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// ORB-SLAM2-style settings file (camera, depth factor, ORBextractor.*, sg-slam sections).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Dynamic-feature rejection: off (plain ORB-SLAM2), s (semantic), g (geometric), sg (both).
    /// Default: the settings file's `Rejection.mode`, else sg.
    #[arg(long, value_name = "off|s|g|sg")]
    pub mode: Option<RejectionMode>,
    /// Detector: model (CNN), annotations (the sequence's annotations.json), none, or auto
    /// (annotations when the sequence has them, else the model). Default: the settings file's
    /// `Detection.detector`, else auto.
    #[arg(long, value_name = "model|annotations|none|auto")]
    pub detector: Option<DetectorChoice>,
    /// Model directory or name for `--detector model`.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Longest wait for a frame's detections, ms; a frame whose boxes come later is tracked
    /// without them (counted in the summary). Default: `Detection.timeoutMs`, else 10000.
    #[arg(long, value_name = "MS")]
    pub detect_timeout_ms: Option<u64>,
    /// Process only the first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Write rejection debug images (static keypoints green, rejected red, unknown yellow,
    /// boxes blue) into this folder.
    #[arg(long, value_name = "DIR")]
    pub debug_images: Option<PathBuf>,
    /// Write a debug image every N frames.
    #[arg(long, value_name = "N")]
    pub debug_every: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// At the end, write the whole map (keyframes, map points, covisibility, octree, objects,
    /// dense cloud) to FILE (the versioned binary format of `sg_tracking::persist`).
    #[arg(long, value_name = "FILE")]
    pub save_map: Option<PathBuf>,
    /// Start from a map FILE written by `--save-map` (the first frame is localised in it).
    #[arg(long, value_name = "FILE")]
    pub load_map: Option<PathBuf>,
    /// Track against the loaded map without changing it: no keyframes, no map points, no local
    /// mapping (needs --load-map).
    #[arg(long, requires = "load_map")]
    pub localization_only: bool,
    /// Local mapping on the tracking thread after each keyframe (the settings key
    /// `Mapping.synchronous`): slower, but every run of the same input gives the same
    /// trajectory.
    #[arg(long)]
    pub synchronous: bool,
}

/// The settings of a run: `--config`, else the sequence's `camera.yaml`, else the camera of
/// the sequence's name; then the command-line overrides.
pub fn settings_for(args: &RunArgs) -> anyhow::Result<SystemSettings> {
    let sequence_camera_file = args.dataset.join("camera.yaml");
    let config = args.config.clone().or_else(|| {
        sequence_camera_file
            .is_file()
            .then_some(sequence_camera_file)
    });
    let mut settings = match &config {
        Some(path) => SystemSettings::from_file(path)?,
        None => {
            let name = args
                .dataset
                .canonicalize()
                .unwrap_or_else(|_| args.dataset.clone())
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let camera = settings_for_sequence_name(&name).with_context(|| {
                format!(
                    "cannot tell the camera of sequence `{name}` ({}) from its name; pass \
                     --config with an ORB-SLAM2 settings file (e.g. TUM1.yaml)",
                    args.dataset.display()
                )
            })?;
            SystemSettings::new(camera)
        }
    };
    if let Some(mode) = args.mode {
        settings.set_mode(mode);
    }
    if let Some(detector) = args.detector {
        settings.detection.detector = detector;
    }
    if args.synchronous {
        settings.mapping.synchronous_local_mapping = true;
    }
    if let Some(model) = &args.model {
        settings.detection.model = Some(model.clone());
    }
    if let Some(ms) = args.detect_timeout_ms {
        anyhow::ensure!(
            ms <= MAX_DETECT_TIMEOUT_MS,
            "--detect-timeout-ms must be from 0 to {MAX_DETECT_TIMEOUT_MS} (one hour), got {ms}"
        );
        settings.detection.timeout = std::time::Duration::from_millis(ms);
    }
    if let Some(dir) = &args.debug_images {
        // Relative to the working directory, as every other path of the command line.
        settings.output.debug_images = Some(if dir.is_relative() {
            std::env::current_dir()?.join(dir)
        } else {
            dir.clone()
        });
    }
    if let Some(n) = args.debug_every {
        anyhow::ensure!(n >= 1, "--debug-every must be at least 1");
        settings.output.debug_every = n;
    }
    Ok(settings)
}

/// Runs `sg-slam run`; `stop` is the flag a Ctrl-C handler sets.
#[cfg(test)]
pub fn run_with_stop(args: RunArgs, stop: Arc<AtomicBool>) -> anyhow::Result<RunSummary> {
    run_with_stop_and_log(args, stop, OutputLog::new())
}

/// [`run_with_stop`] sharing `log`, the outputs written so far.
fn run_with_stop_and_log(
    args: RunArgs,
    stop: Arc<AtomicBool>,
    log: OutputLog,
) -> anyhow::Result<RunSummary> {
    // A ROS 1 bag (TUM topic names) instead of a folder: see `sg-slam ros1 run-bag`.
    if super::ros1::is_bag(&args.dataset) {
        let out = args.out.clone();
        let summary = super::ros1::run_bag(args, &Default::default(), stop)?;
        print_summary(&summary, &out);
        return Ok(summary);
    }
    if !args.dataset.exists() {
        anyhow::bail!("sequence folder {} does not exist", args.dataset.display());
    }
    if !args.dataset.is_dir() {
        anyhow::bail!(
            "--dataset {} is a file, not a sequence folder (or a ROS 1 .bag)",
            args.dataset.display()
        );
    }
    let settings = settings_for(&args)?;
    let mode = settings.mode();
    tracing::info!(
        mode = %mode,
        detector = %settings.detection.detector,
        "running SG-SLAM on {}",
        args.dataset.display()
    );
    let bar = if args.no_progress {
        indicatif::ProgressBar::hidden()
    } else {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}  {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    };
    let last = AtomicUsize::new(0);
    let progress = |done: usize, total: usize| {
        if last.swap(done, Ordering::Relaxed) == 0 {
            bar.set_length(total as u64);
        }
        bar.set_position(done as u64);
    };
    let summary = system::run_sequence(
        &args.dataset,
        &args.out,
        RunOptions {
            settings: Some(settings),
            frames: args.frames,
            stop: Some(stop),
            progress: Some(&progress),
            load_map: args.load_map.clone(),
            save_map: args.save_map.clone(),
            localization_only: args.localization_only,
            output_log: Some(log),
            ..RunOptions::default()
        },
    );
    bar.finish_and_clear();
    match &summary {
        Ok(summary) => print_summary(summary, &args.out),
        Err(e) => {
            if let Some(incomplete) = e.downcast_ref::<IncompleteOutputs>() {
                print_summary(&incomplete.summary, &args.out);
            }
        }
    }
    summary
}

fn print_summary(s: &RunSummary, out: &Path) {
    let m = &s.map_file;
    if let (Some(path), Some(bytes), Some(ms)) = (&m.loaded, m.loaded_bytes, m.load_ms) {
        println!(
            "map loaded from {} ({bytes} bytes, {ms:.1} ms){}",
            path.display(),
            if m.localization_only {
                "; localisation only: the map is unchanged"
            } else {
                ""
            }
        );
    }
    if s.stopped_early {
        println!(
            "stopped early (Ctrl-C or SIGTERM) after {} frames",
            s.frames
        );
    }
    let checks = &s.input_checks;
    for path in &checks.truncated_images {
        println!("skipped a truncated image: {}", path.display());
    }
    if checks.frames_with_invalid_depth > 0 {
        println!(
            "{} frames had depth beyond Tracking.maxDepth or saturated ({} pixels treated as no \
             measurement)",
            checks.frames_with_invalid_depth, checks.invalid_depth_pixels
        );
    }
    for warning in &checks.detector_warnings {
        println!("detector warning: {warning}");
    }
    if s.frames == 0 {
        println!("stage timing: none (no frame was tracked)");
    } else {
        println!("stage timing (ms per frame, wall clock, tracking thread):");
        println!("  {:<22} {:>9} {:>9}", "stage", "median", "p90");
        for (name, p) in &s.stage_ms {
            println!("  {name:<22} {:>9.2} {:>9.2}", p.median, p.p90);
        }
    }
    if let Some(p) = &s.detection.detector_ms {
        println!(
            "  {:<22} {:>9.2} {:>9.2}   (detection thread, in parallel)",
            "detector", p.median, p.p90
        );
    }
    println!(
        "  {:<22} {:>9.2}             (mapping thread, mean per keyframe)",
        "mapping", s.mapping_mean_ms
    );
    println!(
        "frames tracked: {} / {} ({:.2}%), lost {}, unreadable {}, keyframes {}; {:.1} fps over {:.1} s \
         (30 fps = real time); wall time with shutdown {:.1} s",
        s.tracked,
        s.frames,
        100.0 * s.tracked as f64 / s.frames.max(1) as f64,
        s.lost,
        s.unreadable_frames,
        s.keyframes,
        s.fps,
        s.tracking_wall_s,
        s.wall_s
    );
    let c = &s.cpu;
    let show = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.1}"));
    println!(
        "CPU time per frame (ms; independent of other load on the machine): process {} \
         (all threads), tracking thread {}, detection thread {}, mapping thread {}",
        show(c.process_ms_per_frame),
        show(c.tracking_ms_per_frame),
        show(c.detection_ms_per_frame),
        show(c.mapping_ms_per_frame),
    );
    let threads: Vec<String> = c
        .threads_ms_per_frame
        .iter()
        .map(|(name, ms)| format!("{name} {ms:.1}"))
        .collect();
    println!(
        "  threads alive at shutdown (ms per frame): {}",
        threads.join(", ")
    );
    let r = &s.rejection;
    println!(
        "rejection {}: keypoints {} -> {} ({} dynamic), mean F inliers {:.1}, fallbacks: {} F not \
         fitted, {} too few survivors; detector {}: {} frames, {} failed, {} timed out, {} dropped",
        r.mode,
        r.keypoints_before,
        r.keypoints_after,
        r.dynamic,
        r.mean_fundamental_inliers,
        r.fit_fallbacks,
        r.survivor_fallbacks,
        s.detection.detector,
        s.detection.completed,
        s.detection.failed,
        s.detection.timed_out,
        s.detection.dropped,
    );
    println!(
        "maps: {} objects, {} cloud points, {} octree leaves, {} loops closed, {} global BAs \
         ({:.0} ms of map correction); peak memory {}",
        s.objects,
        s.cloud_points,
        s.octree_leaves,
        s.loops_closed,
        s.global_bundle_adjustments,
        s.loop_correction_ms,
        s.peak_rss_mib
            .map_or("n/a".to_string(), |m| format!("{m:.0} MiB"))
    );
    match s.ate_rmse {
        Some(ate) => println!("ATE (SE(3)-aligned) rmse {ate:.6} m"),
        None => println!("ATE: not computed (no groundtruth.txt or too few matching poses)"),
    }
    println!("outputs in {}:", out.display());
    for name in OUTPUT_FILES {
        if s.outputs.failed.iter().any(|f| f.file == name) {
            println!("  {} NOT WRITTEN", out.join(name).display());
        } else {
            println!("  {}", out.join(name).display());
        }
    }
    if let (Some(path), Some(bytes), Some(ms)) = (&m.saved, m.saved_bytes, m.save_ms) {
        println!(
            "map saved to {} ({bytes} bytes, {ms:.1} ms)",
            path.display()
        );
    }
}

/// The exit status of a finished `sg-slam run` (see the [module docs](self)).
pub fn exit_status(result: &anyhow::Result<RunSummary>) -> u8 {
    match result {
        Err(e) if e.downcast_ref::<IncompleteOutputs>().is_some() => EXIT_OUTPUTS_INCOMPLETE,
        Err(_) => 1,
        Ok(s) if s.tracked == 0 => EXIT_NOTHING_TRACKED,
        Ok(s) if s.stopped_early => EXIT_STOPPED,
        Ok(_) => 0,
    }
}

/// Runs the subcommand with a handler for Ctrl-C and SIGTERM (also SIGHUP): the first one
/// stops reading frames (every output is still written), a second one exits at once, saying
/// which outputs were written. Returns the exit status ([`exit_status`]); errors are printed.
pub fn run(args: RunArgs) -> u8 {
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = Arc::clone(&stop);
    let log = OutputLog::new();
    let handler_log = log.clone();
    let out = args.out.clone();
    let installed = ctrlc::set_handler(move || {
        if handler_stop.swap(true, Ordering::SeqCst) {
            let written = handler_log.written();
            if written.is_empty() {
                eprintln!("second signal: exiting now; no output was written");
            } else {
                eprintln!(
                    "second signal: exiting now; written into {}: {}; the rest is not",
                    out.display(),
                    written.join(", ")
                );
            }
            std::process::exit(130);
        }
        eprintln!(
            "signal received: stopping after the current frame and writing every output \
             (a second Ctrl-C or SIGTERM exits at once)"
        );
    })
    .context("installing the Ctrl-C / SIGTERM handler");
    if let Err(e) = installed {
        super::print_error(&e);
        return 1;
    }
    let result = run_with_stop_and_log(args, stop, log);
    let status = exit_status(&result);
    match &result {
        Err(e) => super::print_error(e),
        Ok(s) if s.tracked == 0 => eprintln!(
            "Error: no frame was tracked ({} frames read, {} unreadable, {} lost); the outputs \
             are empty",
            s.frames, s.unreadable_frames, s.lost
        ),
        Ok(s) if s.stopped_early => eprintln!(
            "stopped early after {} frames: the outputs hold those frames only (exit status \
             {EXIT_STOPPED})",
            s.frames
        ),
        Ok(_) => {}
    }
    status
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
    }

    fn parse(extra: &[&str]) -> Result<RunArgs, clap::Error> {
        let mut argv = vec!["sg-slam-run", "--dataset", "seq", "--out", "out"];
        argv.extend_from_slice(extra);
        Cli::try_parse_from(argv).map(|c| c.run)
    }

    #[test]
    fn mode_and_detector_flags_parse() {
        let cases = [
            ("off", RejectionMode::Off),
            ("s", RejectionMode::Semantic),
            ("g", RejectionMode::Geometric),
            ("sg", RejectionMode::Fused),
            ("SG", RejectionMode::Fused),
        ];
        for (text, mode) in cases {
            let args = parse(&["--mode", text]).expect("parses");
            assert_eq!(args.mode, Some(mode), "{text}");
        }
        for (text, choice) in [
            ("model", DetectorChoice::Model),
            ("annotations", DetectorChoice::Annotations),
            ("none", DetectorChoice::None),
            ("auto", DetectorChoice::Auto),
        ] {
            let args = parse(&["--detector", text]).expect("parses");
            assert_eq!(args.detector, Some(choice), "{text}");
        }
        let args = parse(&[]).expect("parses");
        assert_eq!((args.mode, args.detector), (None, None));

        let err = parse(&["--mode", "sgx"]).expect_err("bad mode").to_string();
        assert!(
            err.contains("sgx") && err.contains("off, s, g or sg"),
            "{err}"
        );
        let err = parse(&["--detector", "yolo"])
            .expect_err("bad detector")
            .to_string();
        assert!(err.contains("yolo") && err.contains("annotations"), "{err}");
    }

    #[test]
    fn flags_override_the_settings_file() {
        let dir = sg_testdata::scratch_dir("run-flags").join("seq");
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(
            dir.join("camera.yaml"),
            "%YAML:1.0\nCamera.fx: 500\nCamera.fy: 500\nCamera.cx: 320\nCamera.cy: 240\n\
             Rejection.mode: g\nDetection.detector: annotations\nORBextractor.nFeatures: 800\n",
        )
        .expect("write");
        let argv = |extra: &[&str]| {
            let mut v = vec![
                "sg-slam-run",
                "--dataset",
                dir.to_str().expect("utf-8 path"),
                "--out",
                "out",
            ];
            v.extend_from_slice(extra);
            Cli::try_parse_from(v).expect("parses").run
        };
        let s = settings_for(&argv(&[])).expect("settings");
        assert_eq!(s.mode(), RejectionMode::Geometric);
        assert_eq!(s.detection.detector, DetectorChoice::Annotations);
        assert_eq!(s.orb.features, 800);
        let s = settings_for(&argv(&[
            "--mode",
            "off",
            "--detector",
            "none",
            "--detect-timeout-ms",
            "40",
            "--debug-every",
            "3",
        ]))
        .expect("settings");
        assert_eq!(s.mode(), RejectionMode::Off);
        assert_eq!(s.detection.detector, DetectorChoice::None);
        assert_eq!(s.detection.timeout, std::time::Duration::from_millis(40));
        assert_eq!(s.output.debug_every, 3);
        assert_eq!(s.orb.features, 800);
    }

    fn args(dataset: PathBuf, out: PathBuf) -> RunArgs {
        RunArgs {
            dataset,
            out,
            config: None,
            mode: None,
            detector: Some(DetectorChoice::None),
            model: None,
            detect_timeout_ms: None,
            frames: None,
            debug_images: None,
            debug_every: None,
            no_progress: true,
            save_map: None,
            load_map: None,
            localization_only: false,
            synchronous: false,
        }
    }

    #[test]
    fn empty_or_missing_sequences_are_clear_errors() {
        let stop = || Arc::new(AtomicBool::new(false));
        let dir = sg_testdata::scratch_dir("run-empty").join("fr1_empty");
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("rgb.txt"), "# color images\n").expect("write");
        std::fs::write(dir.join("depth.txt"), "# depth maps\n").expect("write");
        let err = run_with_stop(args(dir.clone(), dir.join("out")), stop()).expect_err("empty");
        assert!(format!("{err:#}").contains("fr1_empty"), "{err:#}");

        let missing = dir.join("does_not_exist_fr1");
        let err =
            run_with_stop(args(missing.clone(), dir.join("out2")), stop()).expect_err("missing");
        assert!(format!("{err:#}").contains("does_not_exist_fr1"), "{err:#}");

        // A name that says nothing about the camera, and no camera.yaml: asks for --config.
        let unnamed = dir.join("unnamed");
        std::fs::create_dir_all(&unnamed).expect("dir");
        let err = run_with_stop(args(unnamed, dir.join("out3")), stop()).expect_err("unnamed");
        assert!(format!("{err:#}").contains("--config"), "{err:#}");
    }
}
