//! Issue check "fr1_xyz augmented with moving people": the real fr1_xyz sequence with
//! sg-sim's walking people composited in (`sg_sim::augment`, 2 actors, seeded), tracked with
//! rejection `off` and `sg` (the sequence's annotations degraded to a realistic detector:
//! 10% of person boxes missed, 5 px jitter), next to `off` on the clean sequence. Prints ATE
//! RMSE and the median per-frame time of each run (`off` and `sg` on the same sequence in one
//! process: the rejection stage's cost).
//!
//! ```text
//! cargo run --release -p sg-tracking --example augmented_fr1 -- [--out DIR] [--seed 3] [--runs 1] [--actors 2] [--synchronous] [--oracle] [--clean-sg] [--lk-guess KIND] [--dump DIR]
//! ```

use std::path::PathBuf;
use std::time::Duration;

use sg_dataset::TumSequence;
use sg_detect::{AnnotationDetector, ClassTable, Detector, WorkerConfig};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_sim::augment::{augment, AugmentOptions};
use sg_tracking::rejection::{
    run_sequence_with_rejection, DegradeSettings, DegradedDetector, FrameSource, RejectionResult,
    RunOutput, RunSettings, SourceFrame,
};

/// The augmented sequence with its dynamic masks (`masks.txt`: `timestamp masks/<file>.png`,
/// 255 where a composited person is the nearest surface), for precision / recall and the
/// oracle run.
struct MaskedSequence {
    sequence: TumSequence,
    masks: Vec<(f64, PathBuf)>,
}

impl MaskedSequence {
    fn open(
        dir: &std::path::Path,
        camera: &RgbdCameraSettings,
    ) -> Result<Self, Box<dyn std::error::Error>> {
        let sequence = TumSequence::open_with_settings(dir, camera)?;
        let list = std::fs::read_to_string(dir.join("masks.txt"))?;
        let mut masks = Vec::new();
        for line in list
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        {
            let mut fields = line.split_whitespace();
            if let (Some(t), Some(file)) = (fields.next(), fields.next()) {
                masks.push((t.parse::<f64>()?, dir.join(file)));
            }
        }
        masks.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(Self { sequence, masks })
    }
}

impl FrameSource for MaskedSequence {
    fn len(&self) -> usize {
        FrameSource::len(&self.sequence)
    }

    fn frame(&mut self, index: usize) -> RejectionResult<SourceFrame> {
        let mut frame = self.sequence.frame(index)?;
        let i = self.masks.partition_point(|m| m.0 < frame.timestamp - 1e-4);
        frame.dynamic_mask = self
            .masks
            .get(i)
            .filter(|m| (m.0 - frame.timestamp).abs() < 1e-4)
            .and_then(|m| image::open(&m.1).ok())
            .map(|m| m.to_luma8());
        Ok(frame)
    }
}

fn ate(groundtruth: &Trajectory, output: &RunOutput) -> f64 {
    output.ate(groundtruth).unwrap_or(f64::NAN)
}

/// Writes one CSV row per frame: tracking state, keypoints, inliers, keyframe, rejection counts.
fn write_frames(path: &std::path::Path, output: &RunOutput) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::from(
        "frame,timestamp,state,keypoints,inliers,keyframe,kept,dynamic,f_inliers,regions,segmented,held,on_object,fit_fallback,survivor_fallback,detections,tp,fp,fp_on_object,fn\n",
    );
    for f in &output.frames {
        let r = &f.rejection;
        let m = f.mask.unwrap_or_default();
        let _ = writeln!(
            text,
            "{},{:.6},{:?},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            f.report.frame_id,
            f.report.timestamp,
            f.report.state,
            f.report.keypoints,
            f.report.inliers,
            u8::from(f.report.keyframe),
            r.keypoints_after,
            r.dynamic,
            r.fundamental_inliers,
            r.regions,
            r.segmented_regions,
            r.held_regions,
            r.on_object,
            u8::from(r.fit_fallback),
            u8::from(r.survivor_fallback),
            f.detections,
            m.true_positives,
            m.false_positives,
            m.false_positives_on_object,
            m.false_negatives,
        );
    }
    std::fs::write(path, text)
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
    // `--lk-guess zero|sampled|...`: the LK's initial flow (`RejectorSettings::lk_guess`).
    if let Some(kind) = value("--lk-guess") {
        settings.rejector.lk_guess = kind.parse().map_err(|e| format!("--lk-guess: {e}"))?;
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
        let mut augmented = MaskedSequence::open(&out, &camera)?;
        let truth = augmented
            .sequence
            .groundtruth()
            .ok_or("no ground truth")?
            .clone();
        let d = detector(&augmented.sequence)?;
        let off =
            run_sequence_with_rejection(&mut augmented, &settings, Some(d), RejectionMode::Off)?;
        let d = detector(&augmented.sequence)?;
        let sg =
            run_sequence_with_rejection(&mut augmented, &settings, Some(d), RejectionMode::Fused)?;
        let kept: Vec<usize> = sg
            .frames
            .iter()
            .map(|f| f.rejection.keypoints_after)
            .collect();
        eprintln!(
            "  sg: kept {}/{} keypoints, fewest in a frame {}, frames under 500 kept {}, fit fallbacks {}, survivor fallbacks {}, detector failures {}, precision / recall against the masks {}, false positives on a segmented object {}",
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
            sg.stats.mask.map_or(0, |m| m.false_positives_on_object),
        );
        // `--clean-sg`: `sg` on the clean sequence without a detector (the geometric test alone,
        // nothing dynamic in view): what the rejection costs a static scene.
        if args.iter().any(|a| a == "--clean-sg") {
            let mut clean = TumSequence::open_with_settings(&clean_dir, &camera)?;
            let clean_sg =
                run_sequence_with_rejection(&mut clean, &settings, None, RejectionMode::Fused)?;
            println!(
                "run {run}: clean sg (no detector) ATE {:.4} m, kept {}/{}",
                ate(&clean_truth, &clean_sg),
                clean_sg.stats.keypoints_after,
                clean_sg.stats.keypoints_before
            );
        }
        // `--oracle`: `sg` with the masks deciding which keypoints go (the rejection's ceiling).
        if args.iter().any(|a| a == "--oracle") {
            let mut oracle_settings = settings.clone();
            oracle_settings.oracle = true;
            let d = detector(&augmented.sequence)?;
            let oracle = run_sequence_with_rejection(
                &mut augmented,
                &oracle_settings,
                Some(d),
                RejectionMode::Fused,
            )?;
            println!(
                "run {run}: oracle ATE {:.4} m, kept {}/{}",
                ate(&truth, &oracle),
                oracle.stats.keypoints_after,
                oracle.stats.keypoints_before
            );
            if let Some(dir) = value("--dump").map(PathBuf::from) {
                std::fs::create_dir_all(&dir)?;
                sg_dataset::write_tum_trajectory(
                    dir.join(format!("oracle_{run}.txt")),
                    &oracle.camera_trajectory(),
                    None,
                )?;
                write_frames(&dir.join(format!("oracle_{run}_frames.csv")), &oracle)?;
            }
        }
        if let Some(dir) = value("--dump").map(PathBuf::from) {
            std::fs::create_dir_all(&dir)?;
            for (name, output) in [("clean_off", &clean_off), ("off", &off), ("sg", &sg)] {
                sg_dataset::write_tum_trajectory(
                    dir.join(format!("{name}_{run}.txt")),
                    &output.camera_trajectory(),
                    None,
                )?;
                write_frames(&dir.join(format!("{name}_{run}_frames.csv")), output)?;
            }
        }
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
