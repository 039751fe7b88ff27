//! The SG-SLAM ablation (thesis Table 3-8) on sg-sim presets: ATE RMSE per mode (`off`, `s`,
//! `g`, `sg`) with the annotation detector degraded to a realistic one (10% of person boxes
//! missed, 5 px edge jitter, seeded), dynamic-keypoint precision/recall against the rendered
//! person masks, and the rejection stage's median time per frame.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --release -p sg-tracking --example ablation -- \
//!     [--frames 300 (0 = full length)] [--seed 3] [--modes off,s,g,sg] [--runs 1] [--presets walking_xyz,walking_static,...] [--oracle]
//! ```
//!
//! `--oracle` adds a column where the ground-truth masks decide which keypoints are removed
//! (on a person or within FAST's radius of one): the ATE a perfect rejection reaches, the floor
//! under every mode on the same sequence and tracker.

use std::time::Duration;

use sg_detect::WorkerConfig;
use sg_geometry::RejectionMode;
use sg_sim::Preset;
use sg_tracking::rejection::{run_sequence_with_rejection, FrameSource, RunSettings};

#[path = "../tests/common/sim_source.rs"]
mod sim_source;
use sim_source::SimSource;

fn median(mut v: Vec<Duration>) -> Duration {
    if v.is_empty() {
        return Duration::ZERO;
    }
    v.sort();
    v[v.len() / 2]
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
    // (label, mode, oracle): the oracle column runs `sg` with the masks deciding.
    let mut columns: Vec<(String, RejectionMode, bool)> =
        modes.iter().map(|m| (m.to_string(), *m, false)).collect();
    if oracle {
        columns.push(("oracle".to_string(), RejectionMode::Fused, true));
    }
    let runs: usize = value("--runs")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
        .max(1);
    println!("frames {frames}, sim seed {seed}, detector: annotations degraded (miss 10% persons, jitter 5 px, seed {seed})");
    let mut table = Vec::new();
    for preset in presets {
        let render_start = std::time::Instant::now();
        let mut source = SimSource::render(preset, frames, seed);
        eprintln!(
            "{}: rendered {} frames in {:.1?}",
            preset.name(),
            source.len(),
            render_start.elapsed()
        );
        let mut settings = RunSettings::new(source.camera);
        settings.worker = WorkerConfig {
            timeout: Duration::from_secs(10),
            ..WorkerConfig::default()
        };
        let mut row = Vec::new();
        for (run, (label, mode, oracle)) in
            (0..runs).flat_map(|r| columns.iter().map(move |c| (r, c.clone())))
        {
            settings.oracle = oracle;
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
            let classify = median(
                output
                    .frames
                    .iter()
                    .map(|f| f.rejection.classify_time)
                    .collect(),
            );
            println!(
                "{:<19} {:<6} run {run} ATE {:.4} m  tracked {}/{}  kept {}/{}  precision {:.3} recall {:.3} (silhouette {}/{} rejected; precision counting them {:.3})  fallbacks fit {} survivors {}  det-fail {}  median: rejection {:.2} ms (flow {:.2}, classify {:.2}), frame {:.2} ms",
                preset.name(), label, ate, output.stats.tracked, output.stats.frames,
                output.stats.keypoints_after, output.stats.keypoints_before,
                mask.precision(), mask.recall(), mask.silhouette_rejected, mask.silhouette,
                mask.precision_counting_silhouettes(), output.stats.fit_fallbacks, output.stats.survivor_fallbacks,
                output.stats.detector_failures,
                output.stats.median_rejection_time.as_secs_f64() * 1e3,
                flow.as_secs_f64() * 1e3, classify.as_secs_f64() * 1e3,
                output.stats.median_frame_time.as_secs_f64() * 1e3
            );
            row.push((label, ate));
        }
        table.push((preset, row));
    }
    let names: Vec<String> = columns.iter().map(|c| c.0.clone()).collect();
    println!(
        "\nATE RMSE (m), sg-sim, {frames} frames, median of {runs} run(s) [worst/median]\n| preset | {} |\n|---|{}",
        names.join(" | "),
        "---|".repeat(columns.len())
    );
    for (preset, row) in table {
        let cells: Vec<String> = columns
            .iter()
            .map(|(m, _, _)| {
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
