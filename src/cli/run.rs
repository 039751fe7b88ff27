//! `sg-slam run --dataset DIR --out DIR [--config FILE] [--frames N]`: tracks a TUM-layout
//! RGB-D sequence with sg-tracking and writes `CameraTrajectory.txt` (every tracked frame) and
//! `KeyFrameTrajectory.txt` (TUM format, full precision), `frames.csv` (per-frame state,
//! counts and stage times) and `run_summary.json`. It prints per-stage timing (median and 90th
//! percentile), the fraction of frames tracked and, when the sequence has `groundtruth.txt`,
//! the ATE computed by `sg_geometry::trajectory::evaluate` (the evaluator of `sg-slam eval`).
//!
//! Camera settings come from `--config` (an ORB-SLAM2 `TUM1.yaml`-style file, whose
//! `ORBextractor.*` keys also set the extractor), else from the sequence's own `camera.yaml`
//! (sg-sim writes one), else from the sequence name (`freiburg1`/`fr1`, `fr2`, `fr3`, `bonn`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Args;
use sg_dataset::{settings_for_sequence_name, write_tum_trajectory, TumSequence};
use sg_geometry::trajectory::{evaluate, EvaluationOptions, Trajectory};
use sg_geometry::{OrbSettings as SettingsFile, RgbdCameraSettings};
use sg_tracking::{
    DepthImage, FrameReport, GrayImage, OrbSettings, Tracker, TrackerSettings, TrackingState,
};

/// Arguments of `sg-slam run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// TUM-layout sequence folder (rgb.txt, depth.txt, rgb/, depth/, optional groundtruth.txt).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// ORB-SLAM2-style settings file (camera, depth factor, ORBextractor.*).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Process only the first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
}

/// Reads camera and extractor settings from an ORB-SLAM2 settings file.
pub fn settings_from_file(path: &Path) -> anyhow::Result<(RgbdCameraSettings, OrbSettings)> {
    let file = SettingsFile::from_file(path)
        .with_context(|| format!("reading settings {}", path.display()))?;
    let camera = RgbdCameraSettings::from_orb_settings(&file)
        .with_context(|| format!("camera settings in {}", path.display()))?;
    let mut orb = OrbSettings::default();
    let count = |key: &str| -> anyhow::Result<Option<f64>> {
        file.get_f64(key)
            .with_context(|| format!("{}: {key}", path.display()))
    };
    let as_count = |key: &str, v: f64| -> anyhow::Result<usize> {
        if v >= 1.0 && v.fract() == 0.0 && v <= 1e6 {
            Ok(v as usize)
        } else {
            bail!(
                "{}: {key} must be a positive integer, got {v}",
                path.display()
            )
        }
    };
    let as_threshold = |key: &str, v: f64| -> anyhow::Result<u8> {
        if (1.0..=255.0).contains(&v) && v.fract() == 0.0 {
            Ok(v as u8)
        } else {
            bail!(
                "{}: {key} must be an integer in 1..=255, got {v}",
                path.display()
            )
        }
    };
    if let Some(v) = count("ORBextractor.nFeatures")? {
        orb.features = as_count("ORBextractor.nFeatures", v)?;
    }
    if let Some(v) = count("ORBextractor.nLevels")? {
        orb.levels = as_count("ORBextractor.nLevels", v)?;
    }
    if let Some(v) = count("ORBextractor.scaleFactor")? {
        orb.scale_factor = v;
    }
    if let Some(v) = count("ORBextractor.iniThFAST")? {
        orb.initial_fast_threshold = as_threshold("ORBextractor.iniThFAST", v)?;
    }
    if let Some(v) = count("ORBextractor.minThFAST")? {
        orb.min_fast_threshold = as_threshold("ORBextractor.minThFAST", v)?;
    }
    orb.validate()
        .with_context(|| format!("ORBextractor settings in {}", path.display()))?;
    Ok((camera, orb))
}

/// Median and 90th percentile (nearest rank) of durations, in milliseconds.
fn median_p90(values: &mut [f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    values.sort_by(f64::total_cmp);
    let rank = |q: f64| {
        let k = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
        values[k - 1]
    };
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    (median, rank(0.9))
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// CPU time used so far by all threads of this process (OpenCV may run worker threads), in
/// nanoseconds, summed from `/proc/self/task/*/schedstat`; `None` where that is unavailable.
/// Unlike wall-clock time it does not grow when other processes compete for the cores.
fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        let text = std::fs::read_to_string(path).ok()?;
        total += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

/// Runs the subcommand.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let sequence_camera_file = args.dataset.join("camera.yaml");
    let config = args.config.clone().or_else(|| {
        sequence_camera_file
            .is_file()
            .then_some(sequence_camera_file)
    });
    let (camera, orb) = match &config {
        Some(path) => settings_from_file(path)?,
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
                    "cannot tell the camera of sequence `{name}` from its name; pass --config \
                     with an ORB-SLAM2 settings file (e.g. TUM1.yaml)"
                )
            })?;
            (camera, OrbSettings::default())
        }
    };
    let sequence = TumSequence::open_with_settings(&args.dataset, &camera)
        .with_context(|| format!("opening sequence {}", args.dataset.display()))?;
    if sequence.is_empty() {
        bail!(
            "sequence {} has no associated RGB-D frames (empty or unmatched rgb.txt / depth.txt)",
            args.dataset.display()
        );
    }
    let total = args
        .frames
        .map_or(sequence.len(), |n| n.min(sequence.len()));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output folder {}", args.out.display()))?;

    let settings = TrackerSettings {
        orb,
        max_frames_between_keyframes: camera.fps.round().max(1.0) as u64,
        ..TrackerSettings::default()
    };
    let mut tracker = Tracker::new(settings, &camera).context("creating the tracker")?;
    tracing::info!(
        "tracking {} of {} frames of {}",
        total,
        sequence.len(),
        sequence.name()
    );

    let mut reports: Vec<FrameReport> = Vec::with_capacity(total);
    let mut load_ms: Vec<f64> = Vec::with_capacity(total);
    let mut tracking_cpu_ms: Vec<f64> = Vec::with_capacity(total);
    let mut unreadable = 0usize;
    let mut csv = String::from(
        "index,timestamp,state,keypoints,keypoints_with_depth,inliers,keyframe,new_segment,\
         load_ms,orb_ms,matching_ms,pose_ms,local_map_ms,keyframe_ms,tracking_ms\n",
    );
    let wall = Instant::now();
    for index in 0..total {
        let t0 = Instant::now();
        let frame = match sequence.load_frame(index) {
            Ok(frame) => frame,
            Err(e) => {
                tracing::warn!("frame {index}: {e}; counted as not tracked");
                unreadable += 1;
                continue;
            }
        };
        let rgb = &frame.rgb;
        let grey = GrayImage::from_interleaved_rgb(
            rgb.width(),
            rgb.height(),
            rgb.as_raw(),
            camera.rgb_order,
        )
        .with_context(|| format!("frame {index}"))?;
        let depth = DepthImage::new(
            frame.depth.width(),
            frame.depth.height(),
            frame.depth.raw.as_raw().clone(),
        )
        .with_context(|| format!("frame {index}"))?;
        let load = t0.elapsed();
        let cpu_before = process_cpu_ns();
        let report = tracker
            .track_rgbd(&grey, &depth, frame.timestamp)
            .with_context(|| format!("tracking frame {index} (t = {})", frame.timestamp))?;
        if let (Some(a), Some(b)) = (cpu_before, process_cpu_ns()) {
            tracking_cpu_ms.push(b.saturating_sub(a) as f64 * 1e-6);
        }
        let t = report.times;
        let _ = writeln!(
            csv,
            "{index},{},{:?},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
            frame.timestamp,
            report.state,
            report.keypoints,
            report.keypoints_with_depth,
            report.inliers,
            u8::from(report.keyframe),
            u8::from(report.new_segment),
            ms(load),
            ms(t.orb),
            ms(t.matching),
            ms(t.pose),
            ms(t.local_map),
            ms(t.keyframe),
            ms(t.total),
        );
        if report.state != TrackingState::Ok && index > 0 {
            tracing::debug!("frame {index}: {:?}", report.state);
        }
        if (index + 1) % 100 == 0 {
            tracing::info!("{} / {total} frames", index + 1);
        }
        load_ms.push(ms(load));
        reports.push(report);
    }
    let elapsed = wall.elapsed();

    // Trajectories.
    let camera_trajectory = Trajectory::new(
        tracker
            .camera_trajectory()
            .into_iter()
            .map(|(t, pose)| sg_geometry::trajectory::StampedPose::new(t, pose))
            .collect(),
    );
    let keyframe_trajectory = Trajectory::new(
        tracker
            .keyframe_trajectory()
            .into_iter()
            .map(|(t, pose)| sg_geometry::trajectory::StampedPose::new(t, pose))
            .collect(),
    );
    let camera_path = args.out.join("CameraTrajectory.txt");
    let keyframe_path = args.out.join("KeyFrameTrajectory.txt");
    write_tum_trajectory(&camera_path, &camera_trajectory, None)
        .with_context(|| format!("writing {}", camera_path.display()))?;
    write_tum_trajectory(&keyframe_path, &keyframe_trajectory, None)
        .with_context(|| format!("writing {}", keyframe_path.display()))?;
    let csv_path = args.out.join("frames.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("writing {}", csv_path.display()))?;

    // Report.
    let tracked = reports
        .iter()
        .filter(|r| r.state == TrackingState::Ok)
        .count();
    let lost = reports
        .iter()
        .filter(|r| r.state == TrackingState::Lost)
        .count();
    let segments = reports.iter().filter(|r| r.new_segment).count();
    let keyframes = tracker.map().read().keyframe_count();
    let fraction = tracked as f64 / total.max(1) as f64;
    let stage = |f: &dyn Fn(&FrameReport) -> Duration| -> (f64, f64) {
        let mut v: Vec<f64> = reports.iter().map(|r| ms(f(r))).collect();
        median_p90(&mut v)
    };
    let stages: Vec<(&str, (f64, f64))> = vec![
        ("load", median_p90(&mut load_ms.clone())),
        ("orb", stage(&|r| r.times.orb)),
        ("matching", stage(&|r| r.times.matching)),
        ("pose", stage(&|r| r.times.pose)),
        ("local map", stage(&|r| r.times.local_map)),
        ("keyframe", stage(&|r| r.times.keyframe)),
        ("tracking total", stage(&|r| r.times.total)),
    ];
    let cpu = median_p90(&mut tracking_cpu_ms.clone());
    println!("sequence: {} ({} frames processed)", sequence.name(), total);
    println!("stage timing (ms per frame, wall clock):");
    println!("  {:<16} {:>9} {:>9}", "stage", "median", "p90");
    for (name, (median, p90)) in &stages {
        println!("  {name:<16} {median:>9.2} {p90:>9.2}");
    }
    if !tracking_cpu_ms.is_empty() {
        println!(
            "  {:<16} {:>9.2} {:>9.2}   (CPU time of all threads; wall clock grows with machine load)",
            "tracking CPU", cpu.0, cpu.1
        );
    }
    println!(
        "frames tracked: {tracked} / {total} ({:.2}%), lost {lost}, unreadable {unreadable}, \
         map segments {segments}, keyframes {keyframes}, wall time {:.1} s",
        100.0 * fraction,
        elapsed.as_secs_f64()
    );
    let mut ate_rmse = None;
    if let Some(groundtruth) = sequence.groundtruth() {
        match evaluate(
            groundtruth,
            &camera_trajectory,
            &EvaluationOptions::default(),
        ) {
            Ok(evaluation) => {
                let ape = evaluation.ape_translation;
                println!(
                    "ATE (SE(3)-aligned, {} pairs): rmse {:.6} m, mean {:.6} m, median {:.6} m, max {:.6} m",
                    evaluation.pairs.len(),
                    ape.rmse,
                    ape.mean,
                    ape.median,
                    ape.max
                );
                ate_rmse = Some(ape.rmse);
            }
            Err(e) => println!("ATE: not computed ({e})"),
        }
    }
    let summary = serde_json::json!({
        "sequence": sequence.name(),
        "frames": total,
        "tracked": tracked,
        "lost": lost,
        "unreadable": unreadable,
        "tracked_fraction": fraction,
        "map_segments": segments,
        "keyframes": keyframes,
        "ate_rmse_m": ate_rmse,
        "tracking_cpu_ms": {"median": cpu.0, "p90": cpu.1},
        "timing_ms": stages
            .iter()
            .map(|(name, (median, p90))| (name.to_string(), serde_json::json!({"median": median, "p90": p90})))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
    });
    let summary_path = args.out.join("run_summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    println!(
        "wrote {}, {}, {}, {}",
        camera_path.display(),
        keyframe_path.display(),
        csv_path.display(),
        summary_path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_use_nearest_rank() {
        let mut v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(median_p90(&mut v), (5.5, 9.0));
        let mut one = vec![3.0];
        assert_eq!(median_p90(&mut one), (3.0, 3.0));
        assert!(median_p90(&mut []).0.is_nan());
    }

    fn args(dataset: PathBuf, out: PathBuf) -> RunArgs {
        RunArgs {
            dataset,
            out,
            config: None,
            frames: None,
        }
    }

    #[test]
    fn empty_or_missing_sequences_are_clear_errors() {
        let dir = sg_testdata::scratch_dir("run-empty").join("fr1_empty");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("rgb.txt"), "# color images\n").unwrap();
        std::fs::write(dir.join("depth.txt"), "# depth maps\n").unwrap();
        let err = run(args(dir.clone(), dir.join("out"))).unwrap_err();
        assert!(format!("{err:#}").contains("fr1_empty"), "{err:#}");

        let missing = dir.join("does_not_exist_fr1");
        let err = run(args(missing.clone(), dir.join("out2"))).unwrap_err();
        assert!(format!("{err:#}").contains("does_not_exist_fr1"), "{err:#}");

        // A name that says nothing about the camera, and no camera.yaml: asks for --config.
        let unnamed = dir.join("unnamed");
        std::fs::create_dir_all(&unnamed).unwrap();
        let err = run(args(unnamed, dir.join("out3"))).unwrap_err();
        assert!(format!("{err:#}").contains("--config"), "{err:#}");
    }

    #[test]
    fn settings_file_errors_name_the_file() {
        let dir = sg_testdata::scratch_dir("run-settings");
        let path = dir.join("TUM1.yaml");
        std::fs::write(
            &path,
            "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nORBextractor.nFeatures: -5\n",
        )
        .unwrap();
        let err = settings_from_file(&path).unwrap_err();
        assert!(format!("{err:#}").contains("nFeatures"), "{err:#}");
        std::fs::write(&path, "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nORBextractor.nFeatures: 1500\n").unwrap();
        let (camera, orb) = settings_from_file(&path).unwrap();
        assert_eq!(orb.features, 1500);
        assert!((camera.camera.fx - 517.3).abs() < 1e-12);
    }
}
