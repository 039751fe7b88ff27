//! The shipped detector's person recall on sg-sim's presets, scored against the simulator's own
//! annotations (see `sg_sim::recall`): every `--stride`-th frame of `--frames` frames per
//! preset and seed.
//!
//! `cargo run --release -p sg-sim --example detector_recall -- [--frames 150] [--stride 5]
//! [--seeds 11,12] [--presets walking_xyz,...] [--ideal-sensor] [--exposure S] [--dump DIR]`
//!
//! `--ideal-sensor`: no motion blur, gain changes or depth noise (the presets' default sensor
//! is a Kinect, see `sg_sim::sensor`).
//!
//! Needs the model `mobilenetv2-yolov3-nano-voc` in `$SG_SHARED_DIR/models` (default
//! `../shared`); the real fr3 camera paths are replayed when `$SG_SHARED_DIR/data` is there.

use std::path::PathBuf;

use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
use sg_detect::{DetectionInput, Detector};
use sg_sim::recall::{RecallCounts, RecallCriteria, ScoredBox};
use sg_sim::{Preset, Sensor, SimOptions, Simulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let frames: usize = value("--frames").map_or(Ok(150), |v| v.parse())?;
    let stride: usize = value("--stride").map_or(Ok(5), |v| v.parse())?;
    let seeds: Vec<u64> = value("--seeds")
        .unwrap_or_else(|| "11".into())
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let presets: Vec<Preset> = value("--presets")
        .unwrap_or_else(|| {
            "walking_xyz,walking_static,walking_rpy,walking_halfsphere,sitting_static".into()
        })
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let dump = value("--dump").map(PathBuf::from);
    let ideal = args.iter().any(|a| a == "--ideal-sensor");
    let exposure: Option<f64> = value("--exposure").map(|v| v.parse()).transpose()?;
    let shared =
        PathBuf::from(std::env::var("SG_SHARED_DIR").unwrap_or_else(|_| "../shared".into()));
    let model = shared.join("models/mobilenetv2-yolov3-nano-voc");
    let mut detector = OpenCvDetector::load(&model, &DnnConfig::default())?;
    let criteria = RecallCriteria::default();
    println!("| preset | seeds | frames | people | recall | other class | false persons / frame |");
    println!("|---|---|---|---|---|---|---|");
    let mut all = RecallCounts::default();
    for preset in presets {
        let mut counts = RecallCounts::default();
        for &seed in &seeds {
            let options = SimOptions {
                frames: Some(frames),
                seed,
                ..SimOptions::new(preset)
            }
            .with_shared_dir(&shared);
            let options = if ideal {
                SimOptions {
                    sensor: Sensor::ideal(),
                    ..options
                }
            } else {
                options
            };
            let mut options = options;
            if let Some(e) = exposure {
                options.sensor.exposure = e;
            }
            let sim = Simulation::new(options)?;
            for index in (0..sim.len()).step_by(stride.max(1)) {
                let frame = sim.frame(index);
                let found = detector.detect(&DetectionInput::new(
                    index as u64,
                    frame.timestamp,
                    &frame.rgb,
                ))?;
                let boxes: Vec<ScoredBox> = found
                    .iter()
                    .map(|d| ScoredBox {
                        class: d.label.clone(),
                        score: f64::from(d.score),
                        rect: [d.bbox.x, d.bbox.y, d.bbox.right(), d.bbox.bottom()],
                    })
                    .collect();
                let mut one = RecallCounts::default();
                one.add_frame(
                    &frame.detections,
                    &frame.visible_detections(),
                    &boxes,
                    frame.rgb.dimensions(),
                    &criteria,
                );
                if let Some(dir) = &dump {
                    std::fs::create_dir_all(dir)?;
                    let name = format!("{}_s{seed}_{index:04}", preset.name());
                    frame.rgb.save(dir.join(format!("{name}.png")))?;
                    let mut line = format!(
                        "{name}: people {} found {} other {} false {} |",
                        one.people, one.found, one.mislabelled, one.false_persons
                    );
                    for d in &found {
                        line += &format!(
                            " {} {:.2} [{:.0} {:.0} {:.0} {:.0}]",
                            d.label, d.score, d.bbox.x, d.bbox.y, d.bbox.width, d.bbox.height
                        );
                    }
                    line += " | truth";
                    for d in frame.detections.iter().filter(|d| d.class == "person") {
                        line += &format!(
                            " [{:.0} {:.0} {:.0} {:.0} v{:.2}]",
                            d.x,
                            d.y,
                            d.w,
                            d.h,
                            d.visible_fraction.unwrap_or(0.0)
                        );
                    }
                    println!("{line}");
                }
                counts.merge(&one);
            }
        }
        all.merge(&counts);
        println!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} |",
            preset.name(),
            seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(","),
            counts.frames,
            counts.people,
            counts.recall(),
            counts.mislabelled_share(),
            counts.false_per_frame()
        );
    }
    println!(
        "| all | | {} | {} | {:.3} | {:.3} | {:.3} |",
        all.frames,
        all.people,
        all.recall(),
        all.mislabelled_share(),
        all.false_per_frame()
    );
    Ok(())
}
