//! The SG-SLAM ablation (thesis Table 3-8) on sg-sim presets: ATE RMSE per mode (`off`, `s`,
//! `g`, `sg`) with the annotation detector degraded to a realistic one (10% of person boxes
//! missed, 5 px edge jitter, seeded), dynamic-keypoint precision/recall against the rendered
//! person masks, and the rejection stage's median time per frame.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --release -p sg-tracking --example ablation -- \
//!     [--frames 300 (0 = full length)] [--seed 3] [--modes off,s,g,sg] [--runs 1] [--sg-runs 5]
//!     [--presets walking_xyz,walking_static,...] [--synchronous] [--real-time] [--weak-inliers N] [--min-new-points N] [--dump-trajectories DIR] [--oracle] [--rejection-only [--dump FRAME]]
//!     [--overlap-flow] [--lk-threads N] [--lk-guess zero,affine,affine/1,translation]
//!     [--crowd fr3|light]
//! ```
//!
//! `--crowd` sets how close the walkers come ([`sg_sim::Crowd`]; `fr3`, the default, as in the
//! real walking sequences; `light`, sg-sim's farther walkers before 2026-12-13).
//!
//! `--lk-guess` sets [`RejectorSettings::lk_guess`] (zero, translation, affine, local,
//! sampled; without the flag the settings' default), `KIND/N` also
//! [`RejectorSettings::lk_guess_max_level`] to `N` (2 when not given); a list runs each of the
//! rejecting modes once per entry in the same process, interleaved run by run (columns
//! `sg`, `sg:affine`, `sg:affine/1`, ...; the first entry of the list gets the plain label),
//! and each run prints the LK's mean Gauss-Newton steps per track and level and the frames
//! with a guess.
//!
//! `--overlap-flow` computes the LK flow alongside extraction instead of after it
//! ([`RejectorSettings::overlap_flow`]): the frame time of both schedules side by side.
//! `--lk-threads N` sets [`RejectorSettings::lk_threads`] (default 2).
//!
//! `--synchronous` runs local mapping on the tracking thread (runs repeat exactly).
//! `--real-time` feeds the frames at the pace of their timestamps, as a camera would
//! ([`RunSettings::real_time`]): local mapping gets the time between frames it gets on a robot.
//!
//! `--oracle` adds a column where the ground-truth masks decide which keypoints are removed
//! (on a person or within FAST's radius of one): the ATE a perfect rejection reaches, the floor
//! under every mode on the same sequence and tracker.
//!
//! `--rejection-only` runs only extraction and the rejection stage in mode `sg` (no tracking,
//! the detector called in frame order on this thread) and prints the keypoint precision/recall
//! with the false positives split by segmentation layer, and the median segmentation time: the
//! quick loop for work on the segmentation.

use std::time::Duration;

use sg_detect::{DetectionInput, WorkerConfig};
use sg_geometry::{PointLayer, RejectionMode};
use sg_sim::Preset;
use sg_tracking::rejection::runner::mask_membership;
use sg_tracking::rejection::{
    run_sequence_with_rejection, DynamicFeatureRejector, FlowGuess, FrameSource, MaskScore,
    RejectorSettings, RunSettings,
};
use sg_tracking::{GrayImage, Tracker, TrackerSettings};

#[path = "../tests/common/sim_source.rs"]
mod sim_source;
use sim_source::SimSource;

/// One column of the table: label, mode, oracle, LK guess and its `maxLevel`.
type Column = (String, RejectionMode, bool, (FlowGuess, i32));

/// Sets one segmentation setting from a command-line value.
type SetSegmentation = fn(&mut sg_tracking::rejection::SegmentationSettings, f64);

fn median(mut v: Vec<Duration>) -> Duration {
    if v.is_empty() {
        return Duration::ZERO;
    }
    v.sort();
    v[v.len() / 2]
}

/// Extraction and rejection (mode `sg`) of every frame of `source`, scored against its masks:
/// prints precision/recall, the false positives by layer and the median segmentation time.
fn rejection_only(
    preset: Preset,
    source: &SimSource,
    seed: u64,
    segmentation: sg_tracking::rejection::SegmentationSettings,
    dump: Option<usize>,
) {
    let mut detector = source.detector(seed);
    let classes = detector.classes().clone();
    let mut tracker =
        Tracker::new(TrackerSettings::default(), &source.camera).expect("tracker builds");
    let mut settings = RejectorSettings::default();
    settings.classifier.mode = RejectionMode::Fused;
    settings.segmentation = segmentation;
    let mut rejector =
        DynamicFeatureRejector::new(settings, source.camera.camera).expect("rejector builds");
    let mut score = MaskScore::default();
    // False positives (off mask and off the silhouette) by layer: on object, off object (with
    // and without depth), box (unsegmented region or no depth; with and without depth), outside
    // every region.
    let mut false_positives = [0usize; 6];
    let mut segment_times = Vec::new();
    let mut stage_times = Vec::new();
    for (index, frame) in source.frames.iter().enumerate() {
        let (w, h) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true).expect("grey");
        let features = tracker.extract(&grey).expect("extract");
        let detections = detector
            .detect(&DetectionInput::new(
                index as u64,
                frame.timestamp,
                &frame.rgb,
            ))
            .unwrap_or_default();
        let outcome = rejector
            .reject_rgbd(
                &grey,
                &frame.depth,
                source.camera.depth_map_factor,
                &features.keypoints,
                &detections,
                &classes,
            )
            .expect("reject");
        if outcome.stats.no_previous_frame {
            continue;
        }
        if dump == Some(index) {
            // Keypoints by layer: on object red, off object blue, box magenta, others by label
            // (green kept, yellow unknown kept, orange rejected); mask pixels darkened.
            let mut image =
                sg_tracking::rejection::draw_rejection(&frame.rgb, &features.keypoints, &outcome);
            if let Some(mask) = &frame.dynamic_mask {
                for (x, y, p) in image.enumerate_pixels_mut() {
                    if mask.get_pixel(x, y).0[0] > 127 {
                        p.0 = [p.0[0] / 2, p.0[1] / 2, p.0[2] / 2];
                    }
                }
            }
            // The segmentation of each dynamic region: object pixels tinted red, support-plane
            // pixels blue.
            let boxes: Vec<sg_geometry::BoundingBox> = outcome
                .regions
                .iter()
                .filter(|r| r.weight >= 5.0)
                .map(|r| sg_tracking::rejection::segment::dilate(&r.bbox, segmentation.margin))
                .collect();
            for (bi, b) in boxes.iter().enumerate() {
                let others: Vec<_> = boxes
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != bi)
                    .map(|(_, o)| *o)
                    .collect();
                let Some(model) =
                    sg_tracking::rejection::segment::ForegroundModel::estimate_excluding(
                        b,
                        &others,
                        &frame.depth,
                        source.camera.depth_map_factor,
                        &segmentation,
                    )
                else {
                    continue;
                };
                eprintln!(
                    "box {b:?}: depth {:.3}, planes {:?}",
                    model.depth, model.planes
                );
                for (x, y, p) in image.enumerate_pixels_mut() {
                    let Some(z) = frame
                        .depth
                        .get(i64::from(x), i64::from(y))
                        .filter(|&d| d > 0)
                        .map(|d| f64::from(d) / source.camera.depth_map_factor)
                    else {
                        continue;
                    };
                    let (u, v) = (f64::from(x), f64::from(y));
                    let near_box = u >= b.x_min - segmentation.plane_ring
                        && u <= b.x_max + segmentation.plane_ring
                        && v >= b.y_min - segmentation.plane_ring
                        && v <= b.y_max + segmentation.plane_ring;
                    if model.contains(u, v, z) {
                        p.0 = [255, p.0[1] / 2, p.0[2] / 2];
                    } else if near_box && model.on_support_plane(u, v, z) {
                        p.0 = [p.0[0] / 2, p.0[1] / 2, 255];
                    }
                }
            }
            for (i, k) in features.keypoints.iter().enumerate() {
                let colour = match (outcome.layers.get(i), outcome.keep[i]) {
                    (Some(PointLayer::OnObject), _) => [255, 0, 0],
                    (Some(PointLayer::OffObject { .. }), true) => [0, 120, 255],
                    (Some(PointLayer::OffObject { .. }), false) => [255, 0, 255],
                    (_, false) => [255, 140, 0],
                    (_, true) => [0, 230, 0],
                };
                let (x, y) = (k.x.round() as i64, k.y.round() as i64);
                for d in -2i64..=2 {
                    for (xx, yy) in [(x + d, y), (x, y + d)] {
                        if xx >= 0 && yy >= 0 && (xx as u32) < w && (yy as u32) < h {
                            image.put_pixel(xx as u32, yy as u32, image::Rgb(colour));
                        }
                    }
                }
            }
            let path = format!("/tmp/rejection-{}-{index}.png", preset.name());
            image.save(&path).expect("save the dump");
            eprintln!("wrote {path}");
        }
        segment_times.push(outcome.stats.segment_time);
        stage_times.push(outcome.stats.time);
        let Some(mask) = &frame.dynamic_mask else {
            continue;
        };
        for (i, k) in features.keypoints.iter().enumerate() {
            score.add(
                mask,
                k.x,
                k.y,
                outcome.keep[i],
                outcome.labels[i],
                outcome.layers.get(i).copied(),
            );
            let (on, near) = mask_membership(mask, k.x, k.y);
            if !on && !near && !outcome.keep[i] {
                let in_region = outcome
                    .regions
                    .iter()
                    .any(|r| r.bbox.contains(&nalgebra::Point2::new(k.x, k.y)));
                let has_depth = frame
                    .depth
                    .get(k.x.round() as i64, k.y.round() as i64)
                    .is_some_and(|d| d > 0);
                let slot = match outcome.layers.get(i) {
                    Some(PointLayer::OnObject) => 0,
                    Some(PointLayer::OffObject { .. }) if has_depth => 1,
                    Some(PointLayer::OffObject { .. }) => 2,
                    _ if in_region && has_depth => 3,
                    _ if in_region => 4,
                    _ => 5,
                };
                false_positives[slot] += 1;
            }
        }
    }
    println!(
        "{:<19} sg rejection only: precision {:.3} recall {:.3} (tp {} fp {} fn {}; fp by layer [on object, off object (depth, none), box (depth, none), outside] {:?}); median segmentation {:.3} ms, stage {:.2} ms",
        preset.name(),
        score.precision(),
        score.recall(),
        score.true_positives,
        score.false_positives,
        score.false_negatives,
        false_positives,
        median(segment_times).as_secs_f64() * 1e3,
        median(stage_times).as_secs_f64() * 1e3,
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let frames: usize = value("--frames")
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let seed: u64 = value("--seed").and_then(|v| v.parse().ok()).unwrap_or(3);
    let presets: Vec<Preset> = match value("--presets") {
        Some(list) => list
            .split(',')
            .filter_map(|n| Preset::ALL.iter().copied().find(|p| p.name() == n))
            .collect(),
        None => Preset::ALL.to_vec(),
    };
    let modes: Vec<RejectionMode> = match value("--modes") {
        Some(list) => list.split(',').filter_map(|m| m.parse().ok()).collect(),
        None => vec![
            RejectionMode::Off,
            RejectionMode::Semantic,
            RejectionMode::Geometric,
            RejectionMode::Fused,
        ],
    };
    let oracle = args.iter().any(|a| a == "--oracle");
    // Segmentation overrides (for measurements; the defaults are the one setting). Comma lists:
    // `--rejection-only` runs every combination on the same rendering, the other modes the first.
    let list = |name: &str| -> Vec<f64> {
        value(name)
            .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
            .unwrap_or_default()
    };
    let mut segmentations = vec![sg_tracking::rejection::SegmentationSettings::default()];
    let overrides: [(&str, SetSegmentation); 4] = [
        ("--plane-ring", |s, v| s.plane_ring = v),
        ("--plane-tolerance", |s, v| s.plane_tolerance = v),
        ("--depth-tolerance", |s, v| s.depth_tolerance = v),
        ("--max-depth-step", |s, v| s.max_depth_step = v),
    ];
    for (name, set) in overrides {
        let values = list(name);
        if values.is_empty() {
            continue;
        }
        segmentations = segmentations
            .iter()
            .flat_map(|s| {
                values.iter().map(move |&v| {
                    let mut s = *s;
                    set(&mut s, v);
                    s
                })
            })
            .collect();
    }
    let segmentation = segmentations[0];
    // (kind, maxLevel with a guess, label).
    let guesses: Vec<(FlowGuess, i32, String)> = match value("--lk-guess") {
        Some(list) => list
            .split(',')
            .map(|entry| {
                let (kind, level) = entry.split_once('/').unwrap_or((entry, "2"));
                let kind: FlowGuess = kind.parse().unwrap_or_else(|e| panic!("--lk-guess: {e}"));
                let level: i32 = level
                    .parse()
                    .unwrap_or_else(|e| panic!("--lk-guess {entry}: {e}"));
                (kind, level, entry.to_string())
            })
            .collect(),
        None => {
            let d = RejectorSettings::default();
            vec![(d.lk_guess, d.lk_guess_max_level, "default".to_string())]
        }
    };
    // (label, mode, oracle, guess): the oracle column runs `sg` with the masks deciding.
    let mut columns: Vec<Column> = Vec::new();
    for m in &modes {
        for (g, (kind, level, name)) in guesses.iter().enumerate() {
            if *m == RejectionMode::Off && g > 0 {
                continue;
            }
            let label = if g == 0 {
                m.to_string()
            } else {
                format!("{m}:{name}")
            };
            columns.push((label, *m, false, (*kind, *level)));
        }
    }
    if oracle {
        columns.push((
            "oracle".to_string(),
            RejectionMode::Fused,
            true,
            (guesses[0].0, guesses[0].1),
        ));
    }
    let runs: usize = value("--runs")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
        .max(1);
    // `--sg-runs N`: the sg column is run N times (the stability check), the others `--runs`.
    let sg_runs: usize = value("--sg-runs")
        .and_then(|v| v.parse().ok())
        .unwrap_or(runs);
    // `--crowd fr3|light`: how close the walkers come (sg_sim::Crowd, default fr3).
    let crowd: sg_sim::Crowd = match value("--crowd") {
        Some(name) => match name.parse() {
            Ok(crowd) => crowd,
            Err(e) => {
                eprintln!("--crowd: {e}");
                std::process::exit(2);
            }
        },
        None => sg_sim::Crowd::default(),
    };
    println!("frames {frames}, sim seed {seed}, crowd {crowd}, detector: annotations degraded (miss 10% persons, jitter 5 px, seed {seed})");
    let mut table = Vec::new();
    for preset in presets {
        let render_start = std::time::Instant::now();
        let mut source = SimSource::render_crowd(preset, frames, seed, crowd);
        eprintln!(
            "{}: rendered {} frames in {:.1?}",
            preset.name(),
            source.len(),
            render_start.elapsed()
        );
        if args.iter().any(|a| a == "--rejection-only") {
            for s in &segmentations {
                eprintln!("{s:?}");
                rejection_only(
                    preset,
                    &source,
                    seed,
                    *s,
                    value("--dump").and_then(|v| v.parse().ok()),
                );
            }
            continue;
        }
        let mut settings = RunSettings::new(source.camera);
        settings.rejector.segmentation = segmentation;
        settings.rejector.overlap_flow = args.iter().any(|a| a == "--overlap-flow");
        // `--synchronous`: local mapping on the tracking thread after each keyframe, so every
        // run of a column is the same (the spread between runs is then the rejection's, not
        // the threads' timing).
        if args.iter().any(|a| a == "--synchronous") {
            settings.tracker.local_mapping = sg_tracking::LocalMappingMode::Synchronous;
        }
        // `--weak-inliers N`: TrackerSettings::weak_tracking_inliers (0 = ORB-SLAM2's rule).
        if let Some(n) = value("--weak-inliers").and_then(|v| v.parse().ok()) {
            settings.tracker.weak_tracking_inliers = n;
        }
        // `--min-new-points N`: TrackerSettings::min_new_points (100).
        if let Some(n) = value("--min-new-points").and_then(|v| v.parse().ok()) {
            settings.tracker.min_new_points = n;
        }
        // `--real-time`: frames at the pace of their timestamps (30 Hz), as from a camera.
        settings.real_time = args.iter().any(|a| a == "--real-time");
        if let Some(threads) = value("--lk-threads").and_then(|v| v.parse().ok()) {
            settings.rejector.lk_threads = threads;
        }
        settings.worker = WorkerConfig {
            timeout: Duration::from_secs(10),
            ..WorkerConfig::default()
        };
        let mut row = Vec::new();
        let jobs: Vec<(usize, Column)> = (0..runs.max(sg_runs))
            .flat_map(|r| columns.iter().map(move |c| (r, c.clone())))
            .filter(|(r, c)| *r < runs || (c.1 == RejectionMode::Fused && !c.2 && *r < sg_runs))
            .collect();
        for (run, (label, mode, oracle, guess)) in jobs {
            settings.oracle = oracle;
            settings.rejector.lk_guess = guess.0;
            settings.rejector.lk_guess_max_level = guess.1;
            let detector = source.detector(seed);
            let output =
                match run_sequence_with_rejection(&mut source, &settings, Some(detector), mode) {
                    Ok(o) => o,
                    Err(e) => {
                        println!("{} {label}: error {e}", preset.name());
                        continue;
                    }
                };
            let ate = source.ate(&output);
            // `--dump-trajectories DIR`: the run's trajectory and the ground truth in TUM format
            // (`<preset>-<label>-<run>.txt`, `<preset>-groundtruth.txt`), and one CSV row per
            // frame (keyframe, inliers, kept keypoints), to take a bad run apart.
            if let Some(dir) = value("--dump-trajectories").map(std::path::PathBuf::from) {
                std::fs::create_dir_all(&dir).expect("dump directory");
                let name = format!("{}-{}-{run}", preset.name(), label.replace([':', '/'], "_"));
                sg_dataset::write_tum_trajectory(
                    dir.join(format!("{name}.txt")),
                    &output.camera_trajectory(),
                    None,
                )
                .expect("trajectory write");
                sg_dataset::write_tum_trajectory(
                    dir.join(format!("{}-groundtruth.txt", preset.name())),
                    &source.groundtruth,
                    None,
                )
                .expect("ground truth write");
                let mut rows = String::from("frame,keyframe,inliers,kept,dynamic,frame_ms\n");
                for f in &output.frames {
                    rows.push_str(&format!(
                        "{},{},{},{},{},{:.3}\n",
                        f.report.frame_id,
                        u8::from(f.report.keyframe),
                        f.report.inliers,
                        f.rejection.keypoints_after,
                        f.rejection.dynamic,
                        f.frame_time.as_secs_f64() * 1e3
                    ));
                }
                std::fs::write(dir.join(format!("{name}.csv")), rows).expect("frames write");
            }
            let mask = output.stats.mask.unwrap_or_default();
            let flow = median(
                output
                    .frames
                    .iter()
                    .map(|f| f.rejection.flow_time)
                    .collect(),
            );
            let lk = median(output.frames.iter().map(|f| f.rejection.lk_time).collect());
            let sum = |f: fn(&sg_tracking::RejectionStats) -> usize| -> usize {
                output.frames.iter().map(|r| f(&r.rejection)).sum()
            };
            eprintln!(
                "    lk failed {} border {} appearance {} unknown-on-mask {} of FN {}; median LK call {:.2} ms",
                sum(|r| r.lk_failed),
                sum(|r| r.border_rejected),
                sum(|r| r.appearance_rejected),
                mask.false_negatives_unknown,
                mask.false_negatives,
                lk.as_secs_f64() * 1e3
            );
            if mode != RejectionMode::Off {
                let tracks = sum(|r| r.lk_tracks).max(1) as f64;
                let steps: Vec<String> = (0..3)
                    .map(|l| {
                        let s: usize = output.frames.iter().map(|f| f.rejection.lk_steps[l]).sum();
                        format!("L{l} {:.2}", s as f64 / tracks)
                    })
                    .collect();
                let all: usize = output
                    .frames
                    .iter()
                    .map(|f| f.rejection.lk_steps.iter().sum::<usize>())
                    .sum();
                println!(
                    "{:<19} {label:<6} run {run} LK guess {}/{}: frames guessed {}/{} (median over frames of the median guess error {:.3} px), Gauss-Newton steps per track {} (all {:.2}), tracked again {}",
                    preset.name(),
                    guess.0,
                    guess.1,
                    output.frames.iter().filter(|f| f.rejection.lk_guessed).count(),
                    output.frames.len(),
                    {
                        let mut e: Vec<f32> = output
                            .frames
                            .iter()
                            .filter_map(|f| f.rejection.lk_guess_error)
                            .collect();
                        e.sort_by(f32::total_cmp);
                        e.get(e.len() / 2).copied().unwrap_or(f32::NAN)
                    },
                    steps.join(", "),
                    all as f64 / tracks,
                    sum(|r| r.lk_retracked)
                );
            }
            let classify = median(
                output
                    .frames
                    .iter()
                    .map(|f| f.rejection.classify_time)
                    .collect(),
            );
            println!(
                "{:<19} {:<6} run {run} ATE {:.4} m  tracked {}/{}  kept {}/{}  precision {:.3} recall {:.3} (silhouette {}/{} rejected; precision counting them {:.3})  fallbacks fit {} survivors {}  det-fail {}  median: rejection {:.2} ms (flow {:.2}, classify {:.2}), frame {:.2} ms (extraction {:.2}, tracking {:.2})",
                preset.name(), label, ate, output.stats.tracked, output.stats.frames,
                output.stats.keypoints_after, output.stats.keypoints_before,
                mask.precision(), mask.recall(), mask.silhouette_rejected, mask.silhouette,
                mask.precision_counting_silhouettes(), output.stats.fit_fallbacks, output.stats.survivor_fallbacks,
                output.stats.detector_failures,
                output.stats.median_rejection_time.as_secs_f64() * 1e3,
                flow.as_secs_f64() * 1e3, classify.as_secs_f64() * 1e3,
                output.stats.median_frame_time.as_secs_f64() * 1e3,
                output.stats.median_extraction_time.as_secs_f64() * 1e3,
                output.stats.median_tracking_time.as_secs_f64() * 1e3
            );
            // Where the frame's time goes, per frame then the median: the frame less the
            // rejection stage, less extraction, detection wait and tracking.
            let mut rest: Vec<f64> = output
                .frames
                .iter()
                .map(|f| {
                    (f.frame_time.as_secs_f64()
                        - f.rejection.time.as_secs_f64()
                        - f.extraction_time.as_secs_f64()
                        - f.detection_wait.as_secs_f64()
                        - f.tracking_time.as_secs_f64())
                        * 1e3
                })
                .collect();
            let mut without_stage: Vec<f64> = output
                .frames
                .iter()
                .map(|f| (f.frame_time.as_secs_f64() - f.rejection.time.as_secs_f64()) * 1e3)
                .collect();
            let mut waits: Vec<f64> = output
                .frames
                .iter()
                .map(|f| f.detection_wait.as_secs_f64() * 1e3)
                .collect();
            let med = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
            };
            println!(
                "    per-frame medians: frame less the stage {:.2} ms, detection wait {:.2} ms, rest (grey, scoring, retain) {:.2} ms",
                med(&mut without_stage),
                med(&mut waits),
                med(&mut rest)
            );
            row.push((label, ate));
        }
        table.push((preset, row));
    }
    let names: Vec<String> = columns.iter().map(|c| c.0.clone()).collect();
    println!(
        "\nATE RMSE (m), sg-sim, {frames} frames, median of {runs} run(s), sg of {sg_runs} [worst/median]\n| preset | {} |\n|---|{}",
        names.join(" | "),
        "---|".repeat(columns.len())
    );
    for (preset, row) in table {
        let cells: Vec<String> = columns
            .iter()
            .map(|(m, _, _, _)| {
                let mut ates: Vec<f64> = row
                    .iter()
                    .filter(|(mm, _)| mm == m)
                    .map(|(_, a)| *a)
                    .collect();
                ates.sort_by(f64::total_cmp);
                if ates.is_empty() {
                    return "-".to_string();
                }
                let median = ates[ates.len() / 2];
                let worst = ates[ates.len() - 1];
                if ates.len() > 1 {
                    format!("{median:.4} [{:.2}]", worst / median)
                } else {
                    format!("{median:.4}")
                }
            })
            .collect();
        println!("| {} | {} |", preset.name(), cells.join(" | "));
    }
}
