//! Issue check "fr1_xyz augmented with moving people": the real fr1_xyz sequence with
//! sg-sim's walking people composited in (`sg_sim::augment`, 2 actors, seeded), tracked with
//! rejection `off` and `sg` (the sequence's annotations degraded to a realistic detector:
//! 10% of person boxes missed, 5 px jitter), next to `off` on the clean sequence. Prints ATE
//! RMSE and the median per-frame time of each run (`off` and `sg` on the same sequence in one
//! process: the rejection stage's cost).
//!
//! ```text
//! cargo run --release -p sg-tracking --example augmented_fr1 -- [--out DIR] [--seed 3] [--runs 1] [--actors 2] [--synchronous]
//! ```

use std::path::PathBuf;
use std::time::Duration;

use sg_dataset::TumSequence;
use sg_detect::{AnnotationDetector, ClassTable, Detector, WorkerConfig};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_sim::augment::{augment, AugmentOptions};
use sg_tracking::rejection::{
    run_sequence_with_rejection, DegradeSettings, DegradedDetector, RunOutput, RunSettings,
};

fn ate(groundtruth: &Trajectory, output: &RunOutput) -> f64 {
    output.ate(groundtruth).unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let seed: u64 = value("--seed").and_then(|s| s.parse().ok()).unwrap_or(3);
    let runs: usize = value("--runs").and_then(|s| s.parse().ok()).unwrap_or(1);
    let actors: usize = value("--actors").and_then(|s| s.parse().ok()).unwrap_or(2);
    let clean_dir = sg_testdata::require("data/tum/fr1_xyz");
    let out = value("--out").map(PathBuf::from).unwrap_or_else(|| {
        std::env::temp_dir().join(format!("sg-fr1_xyz-augmented-{actors}-{seed}"))
    });
    let camera = RgbdCameraSettings::tum_freiburg1();
    if !out.join("annotations.json").exists() {
        let started = std::time::Instant::now();
        let summary = augment(
            &clean_dir,
            &out,
            &AugmentOptions {
                actors,
                seed,
                settings: Some(camera),
                ..AugmentOptions::default()
            },
        )?;
        eprintln!("augmented in {:.1?}: {summary:?}", started.elapsed());
    }
    let mut settings = RunSettings::new(camera);
    // `--synchronous`: local mapping on the tracking thread after each keyframe (every run the
    // same), to tell the threads' timing from the rejection in the run-to-run spread.
    if args.iter().any(|a| a == "--synchronous") {
        settings.tracker.local_mapping = sg_tracking::LocalMappingMode::Synchronous;
    }
    // Segmentation overrides, for measurements (the defaults are the one setting).
    let number = |name: &str| value(name).and_then(|v| v.parse::<f64>().ok());
    let segmentation = &mut settings.rejector.segmentation;
    if let Some(v) = number("--limb-reach") {
        segmentation.limb_reach = v;
    }
    if let Some(v) = number("--max-limb-fraction") {
        segmentation.max_limb_fraction = v;
    }
    if let Some(v) = number("--max-gap-cells") {
        segmentation.max_gap_cells = v as u32;
    }
    if let Some(v) = number("--seed-side-margin") {
        segmentation.seed_side_margin = v;
    }
    if let Some(v) = number("--seed-front") {
        segmentation.seed_front = v;
    }
    settings.worker = WorkerConfig {
        timeout: Duration::from_secs(10),
        ..WorkerConfig::default()
    };
    let detector =
        |sequence: &TumSequence| -> Result<Box<dyn Detector>, Box<dyn std::error::Error>> {
            let annotations = sequence.annotations()?.ok_or("no annotations.json")?;
            Ok(Box::new(DegradedDetector::new(
                AnnotationDetector::new(annotations, ClassTable::voc())?,
                DegradeSettings {
                    seed,
                    ..DegradeSettings::default()
                },
            )))
        };
    for run in 0..runs {
        let mut clean = TumSequence::open_with_settings(&clean_dir, &camera)?;
        let clean_truth = clean.groundtruth().ok_or("no ground truth")?.clone();
        let clean_off =
            run_sequence_with_rejection(&mut clean, &settings, None, RejectionMode::Off)?;
        let mut augmented = TumSequence::open_with_settings(&out, &camera)?;
        let truth = augmented.groundtruth().ok_or("no ground truth")?.clone();
        let d = detector(&augmented)?;
        let off =
            run_sequence_with_rejection(&mut augmented, &settings, Some(d), RejectionMode::Off)?;
        let d = detector(&augmented)?;
        let sg =
            run_sequence_with_rejection(&mut augmented, &settings, Some(d), RejectionMode::Fused)?;
        let kept: Vec<usize> = sg
            .frames
            .iter()
            .map(|f| f.rejection.keypoints_after)
            .collect();
        eprintln!(
            "  sg: kept {}/{} keypoints, fewest in a frame {}, frames under 500 kept {}, fit fallbacks {}, survivor fallbacks {}, detector failures {}, precision / recall against the masks {}",
            sg.stats.keypoints_after,
            sg.stats.keypoints_before,
            kept.iter().min().copied().unwrap_or(0),
            kept.iter().filter(|k| **k < 500).count(),
            sg.stats.fit_fallbacks,
            sg.stats.survivor_fallbacks,
            sg.stats.detector_failures,
            sg.stats
                .mask
                .as_ref()
                .map_or("none".to_string(), |m| format!("{:.3} / {:.3}", m.precision(), m.recall())),
        );
        let (a_clean, a_off, a_sg) = (
            ate(&clean_truth, &clean_off),
            ate(&truth, &off),
            ate(&truth, &sg),
        );
        println!(
            "run {run}: ATE clean-off {a_clean:.4} m | augmented off {a_off:.4} m, sg {a_sg:.4} m (sg/clean {:.2}, off/clean {:.2}); tracked clean {}/{} off {}/{} sg {}/{}; median frame off {:.2} ms, sg {:.2} ms (+{:.2} ms), median rejection stage {:.2} ms",
            a_sg / a_clean,
            a_off / a_clean,
            clean_off.stats.tracked,
            clean_off.stats.frames,
            off.stats.tracked,
            off.stats.frames,
            sg.stats.tracked,
            sg.stats.frames,
            off.stats.median_frame_time.as_secs_f64() * 1e3,
            sg.stats.median_frame_time.as_secs_f64() * 1e3,
            (sg.stats.median_frame_time.as_secs_f64() - off.stats.median_frame_time.as_secs_f64()) * 1e3,
            sg.stats.median_rejection_time.as_secs_f64() * 1e3,
        );
    }
    Ok(())
}
