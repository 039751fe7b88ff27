//! Runs the tracker with local mapping over TUM fr1/xyz (or any TUM-layout sequence) several
//! times and prints, per run, the frames tracked, the ATE RMSE against the ground truth (the
//! project's evo-exact evaluator), the keyframe count and the median tracking time per frame,
//! and per-keyframe local-mapping figures (local BA time, size, iterations); then the worst/best
//! ATE ratio over the runs.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --release -p sg-tracking --example fr1_stability -- \
//!     [--runs 5] [--mode thread|sync|off] [--dataset ../shared/data/tum/fr1_xyz] [--fr3]
//! ```

use std::time::Duration;

use sg_dataset::TumSequence;
use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
use sg_geometry::RgbdCameraSettings;
use sg_tracking::{
    DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings, TrackingState,
};

/// CPU time of the calling thread and its time waiting for a CPU, from
/// `/proc/thread-self/schedstat` (nanoseconds; zero where unavailable).
fn thread_schedstat() -> (u64, u64) {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    let mut fields = text
        .split_whitespace()
        .map(|f| f.parse::<u64>().unwrap_or(0));
    (fields.next().unwrap_or(0), fields.next().unwrap_or(0))
}

fn median(mut v: Vec<Duration>) -> Duration {
    if v.is_empty() {
        return Duration::ZERO;
    }
    v.sort_unstable();
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let runs: usize = value("--runs").and_then(|v| v.parse().ok()).unwrap_or(5);
    let mode = match value("--mode").as_deref() {
        Some("sync") => LocalMappingMode::Synchronous,
        Some("off") => LocalMappingMode::Off,
        _ => LocalMappingMode::Thread,
    };
    let dataset = value("--dataset").map_or_else(
        || sg_testdata::require("data/tum/fr1_xyz"),
        std::path::PathBuf::from,
    );
    let camera_settings = if args.iter().any(|a| a == "--fr3") {
        RgbdCameraSettings::tum_freiburg3()
    } else if dataset.join("camera.yaml").exists() {
        RgbdCameraSettings::from_file(dataset.join("camera.yaml")).expect("camera.yaml")
    } else {
        RgbdCameraSettings::tum_freiburg1()
    };
    let sequence =
        TumSequence::open_with_settings(&dataset, &camera_settings).expect("sequence opens");
    // Decode once; every run replays the same images.
    let mut frames = Vec::with_capacity(sequence.len());
    for index in 0..sequence.len() {
        let frame = sequence.load_frame(index).expect("frame loads");
        let grey = GrayImage::from_interleaved_rgb(
            frame.rgb.width(),
            frame.rgb.height(),
            frame.rgb.as_raw(),
            true,
        )
        .expect("grey");
        let depth = DepthImage::new(
            frame.depth.width(),
            frame.depth.height(),
            frame.depth.raw.as_raw().clone(),
        )
        .expect("depth");
        frames.push((grey, depth, frame.timestamp));
    }
    let groundtruth = sequence.groundtruth().expect("ground truth");
    println!(
        "{}: {} frames, mode {mode:?}, {runs} runs",
        dataset.display(),
        frames.len()
    );
    let mut ates = Vec::new();
    for run in 0..runs {
        let settings = TrackerSettings {
            local_mapping: mode,
            ..TrackerSettings::default()
        };
        let mut tracker = Tracker::new(settings, &camera_settings).expect("tracker");
        let mut tracked = 0;
        let mut times = Vec::new();
        let mut keyframe_times = Vec::new();
        let mut cpu_times = Vec::new();
        let mut wait_times = Vec::new();
        for (grey, depth, t) in &frames {
            let (cpu0, wait0) = thread_schedstat();
            let report = tracker.track_rgbd(grey, depth, *t).expect("tracking runs");
            let (cpu1, wait1) = thread_schedstat();
            cpu_times.push(Duration::from_nanos(cpu1.saturating_sub(cpu0)));
            wait_times.push(Duration::from_nanos(wait1.saturating_sub(wait0)));
            if report.state == TrackingState::Ok {
                tracked += 1;
            }
            times.push(report.times.total);
            if report.keyframe {
                keyframe_times.push(report.times.total);
            }
        }
        let estimate = Trajectory::new(
            tracker
                .camera_trajectory()
                .into_iter()
                .map(|(t, p)| StampedPose::new(t, p))
                .collect(),
        );
        let ate = evaluate(groundtruth, &estimate, &EvaluationOptions::default())
            .expect("evaluation")
            .ape_translation
            .rmse;
        let reports = tracker.mapping_reports();
        let ba: Vec<_> = reports.iter().filter(|r| r.ba_keyframes > 0).collect();
        let ba_times: Vec<Duration> = ba.iter().map(|r| r.ba_time).collect();
        let mapping_times: Vec<Duration> = reports.iter().map(|r| r.total_time).collect();
        let mean = |f: &dyn Fn(&&sg_tracking::KeyFrameMappingReport) -> usize| {
            if ba.is_empty() {
                0.0
            } else {
                ba.iter().map(f).sum::<usize>() as f64 / ba.len() as f64
            }
        };
        println!(
            "  tracking thread per frame: CPU median {:.2} ms, waiting for a CPU median {:.2} ms \
             (load average {})",
            median(cpu_times).as_secs_f64() * 1e3,
            median(wait_times).as_secs_f64() * 1e3,
            std::fs::read_to_string("/proc/loadavg")
                .unwrap_or_default()
                .trim()
        );
        let step = |f: &dyn Fn(&sg_tracking::KeyFrameMappingReport) -> Duration| {
            median(reports.iter().map(f).collect()).as_secs_f64() * 1e3
        };
        println!(
            "  mapping step medians: triangulation {:.2} ms, fusion {:.2} ms, BA {:.2} ms, culling {:.2} ms",
            step(&|r| r.triangulation_time),
            step(&|r| r.fusion_time),
            step(&|r| r.ba_time),
            step(&|r| r.culling_time)
        );
        let map = tracker.map();
        let map = map.read();
        println!(
            "run {run}: tracked {tracked}/{} ATE {ate:.6} m, keyframes {} (+{} culled), points {}, \
             tracking median {:.2} ms (keyframe frames {:.2} ms), mapping median {:.2} ms per KF, \
             local BA {} runs ({} aborted) median {:.2} ms max {:.2} ms, mean {:.1} free KFs {:.0} points \
             {:.0} obs {:.1} iterations; triangulated {}, fused {}+{}, culled points {}",
            frames.len(),
            map.keyframe_count(),
            map.erased_keyframe_count(),
            map.map_point_count(),
            median(times).as_secs_f64() * 1e3,
            median(keyframe_times).as_secs_f64() * 1e3,
            median(mapping_times).as_secs_f64() * 1e3,
            ba.len(),
            ba.iter().filter(|r| r.ba_aborted).count(),
            median(ba_times.clone()).as_secs_f64() * 1e3,
            ba_times.iter().max().copied().unwrap_or_default().as_secs_f64() * 1e3,
            mean(&|r| r.ba_keyframes),
            mean(&|r| r.ba_points),
            mean(&|r| r.ba_observations),
            mean(&|r| r.ba_iterations) ,
            reports.iter().map(|r| r.triangulated).sum::<usize>(),
            reports.iter().map(|r| r.fused_observations).sum::<usize>(),
            reports.iter().map(|r| r.fused_points).sum::<usize>(),
            reports.iter().map(|r| r.culled_points).sum::<usize>(),
        );
        ates.push(ate);
    }
    let best = ates.iter().copied().fold(f64::INFINITY, f64::min);
    let worst = ates.iter().copied().fold(0.0, f64::max);
    println!(
        "ATE over {runs} runs: {:?}; best {best:.6}, worst {worst:.6}, worst/best {:.3}",
        ates.iter().map(|a| format!("{a:.6}")).collect::<Vec<_>>(),
        worst / best
    );
}
