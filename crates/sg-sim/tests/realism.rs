//! The look of sg-sim's people and rooms: the shipped detector finds the people (scored against
//! the simulator's own annotations), missing photo sources fall back to procedural textures,
//! and existing sequences are not overwritten unless asked.

use std::path::PathBuf;

use sg_detect::opencv_dnn::{DnnConfig, OpenCvDetector};
use sg_detect::{DetectionInput, Detector};
use sg_sim::recall::{RecallCounts, RecallCriteria, ScoredBox};
use sg_sim::{PhotoSources, Preset, SimError, SimOptions, Simulation};

fn shared_dir() -> PathBuf {
    let dir = std::env::var_os("SG_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| sg_testdata::workspace_root().join("../shared"));
    assert!(
        dir.join("data/images").is_dir() && dir.join("models").is_dir(),
        "shared data missing at {} (set SG_SHARED_DIR)",
        dir.display()
    );
    dir
}

/// Scores the shipped model on `frames` of a preset.
fn recall(preset: Preset, seed: u64, frames: &[usize]) -> RecallCounts {
    let shared = shared_dir();
    let model = shared.join("models/mobilenetv2-yolov3-nano-voc");
    let mut detector = OpenCvDetector::load(&model, &DnnConfig::default()).expect("model");
    let options = SimOptions {
        frames: Some(frames.iter().max().copied().unwrap_or(0) + 1),
        seed,
        ..SimOptions::new(preset)
    }
    .with_shared_dir(&shared);
    let sim = Simulation::new(options).expect("sim");
    assert!(
        sim.missing_photos().is_empty(),
        "{:?}",
        sim.missing_photos()
    );
    let mut counts = RecallCounts::default();
    for &index in frames {
        let frame = sim.frame(index);
        let found = detector
            .detect(&DetectionInput::new(
                index as u64,
                frame.timestamp,
                &frame.rgb,
            ))
            .expect("detect");
        let boxes: Vec<ScoredBox> = found
            .iter()
            .map(|d| ScoredBox {
                class: d.label.clone(),
                score: f64::from(d.score),
                rect: [d.bbox.x, d.bbox.y, d.bbox.right(), d.bbox.bottom()],
            })
            .collect();
        counts.add_frame(
            &frame.detections,
            &frame.visible_detections(),
            &boxes,
            frame.rgb.dimensions(),
            &RecallCriteria::default(),
        );
    }
    counts
}

/// On a handful of frames of a walking and the sitting preset (seeds the look was not tuned
/// on), the shipped model at its default threshold finds most clearly visible people and
/// hallucinates few. The full table (recall 0.87-1.0 on every preset) is the `detector_recall`
/// example's; this lower bound leaves room for a small sample.
#[test]
fn shipped_detector_finds_the_simulated_people() {
    let mut all = RecallCounts::default();
    let walking = recall(Preset::WalkingStatic, 101, &[0, 40, 80, 120, 160, 200]);
    let sitting = recall(Preset::SittingStatic, 102, &[0, 60, 120]);
    for (name, c) in [("walking_static", &walking), ("sitting_static", &sitting)] {
        eprintln!(
            "{name}: {} people, recall {:.2}, other class {:.2}, false/frame {:.2}",
            c.people,
            c.recall(),
            c.mislabelled_share(),
            c.false_per_frame()
        );
        all.merge(c);
    }
    assert!(all.people >= 8, "only {} people scored", all.people);
    assert!(all.recall() >= 0.7, "recall {:.2}", all.recall());
    assert!(
        all.mislabelled_share() <= 0.15,
        "{:.2}",
        all.mislabelled_share()
    );
    assert!(
        all.false_per_frame() <= 0.25,
        "{:.2}",
        all.false_per_frame()
    );
}

/// A photo source that does not exist: the simulation still builds (procedural textures) and
/// names the missing files; the output stays deterministic.
#[test]
fn missing_photos_fall_back_to_procedural_textures() {
    let build = || {
        let options = SimOptions {
            frames: Some(1),
            seed: 5,
            photos: PhotoSources {
                shared_dir: Some(PathBuf::from("/nonexistent-sg-sim-shared")),
                opencv_samples: Some(PathBuf::from("/nonexistent-sg-sim-opencv")),
                skimage_data: None,
            },
            ..SimOptions::new(Preset::WalkingXyz)
        };
        Simulation::new(options).expect("procedural fallback")
    };
    let (a, b) = (build(), build());
    assert!(!a.missing_photos().is_empty());
    assert!(a
        .missing_photos()
        .iter()
        .any(|p| p.ends_with("data/images/yf_person.jpg")));
    // Each missing file is named once.
    let mut names = a.missing_photos().to_vec();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), a.missing_photos().len());
    assert_eq!(a.frame(0).rgb, b.frame(0).rgb);
}

/// Writing into a folder that already holds a sequence is refused unless asked.
#[test]
fn existing_sequence_is_not_overwritten_unless_asked() {
    let dir = sg_testdata::scratch_dir("sg-sim-overwrite");
    let options = SimOptions {
        frames: Some(1),
        photos: PhotoSources::none(),
        ..SimOptions::new(Preset::Static)
    };
    Simulation::new(options.clone())
        .expect("sim")
        .write(&dir)
        .expect("first write");
    let before = std::fs::read(dir.join("rgb.txt")).expect("rgb.txt");
    match Simulation::new(options.clone()).expect("sim").write(&dir) {
        Err(SimError::OutputDir { .. }) => {}
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(std::fs::read(dir.join("rgb.txt")).expect("rgb.txt"), before);
    let again = SimOptions {
        overwrite: true,
        ..options
    };
    Simulation::new(again)
        .expect("sim")
        .write(&dir)
        .expect("overwrite");
}
