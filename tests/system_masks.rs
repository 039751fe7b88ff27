//! `sg-slam run` on a sequence with ground-truth dynamic masks (`masks.txt`, as sg-sim writes
//! them) scores the rejected keypoints against them: per frame in frames.csv, summed in
//! summary.json; and frames.csv says which frame's boxes each frame used.

use std::path::Path;

use sg_detect::AnnotationDetector;
use sg_geometry::RejectionMode;
use sg_sim::Preset;
use sg_slam::system::{self, SystemSettings};

#[path = "common/sim_sequence.rs"]
mod sim_sequence;

const FRAMES: usize = 30;

/// Runs the sequence in `mode` with the annotation detector; returns summary.json and the
/// rows of frames.csv as (header, rows).
fn run(sequence: &Path, mode: RejectionMode) -> (serde_json::Value, Vec<String>, Vec<Vec<String>>) {
    let out = sg_testdata::scratch_dir(&format!("system-masks-{mode}"));
    let mut settings = SystemSettings::from_file(&sequence.join("camera.yaml")).expect("camera");
    settings.rejection.classifier.mode = mode;
    settings.mapping.synchronous_local_mapping = true;
    let detector = AnnotationDetector::open(&sequence.join("annotations.json")).expect("boxes");
    system::run_sequence(
        sequence,
        &out,
        system::RunOptions {
            settings: Some(settings),
            detector: Some(Box::new(detector)),
            ..system::RunOptions::default()
        },
    )
    .expect("run");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json written"),
    )
    .expect("summary.json");
    let csv = std::fs::read_to_string(out.join("frames.csv")).expect("frames.csv");
    let mut lines = csv.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (summary, header, rows)
}

fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<String> {
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("frames.csv has no column {name}"));
    rows.iter().map(|r| r[i].clone()).collect()
}

fn sum(header: &[String], rows: &[Vec<String>], name: &str) -> u64 {
    column(header, rows, name)
        .iter()
        .map(|v| v.parse::<u64>().expect("a count in every row"))
        .sum()
}

#[test]
fn the_rejection_is_scored_against_the_masks_and_the_boxes_are_the_frames_own() {
    let sequence = sim_sequence::sim_sequence("system-masks", Preset::WalkingXyz, FRAMES, 5);
    let (off, header, rows) = run(sequence, RejectionMode::Off);
    let scored = &off["rejection"]["against_masks"];
    assert_eq!(scored["frames"].as_u64(), Some(FRAMES as u64));
    // Mode off rejects nothing: no positives, and every keypoint on a person is missed.
    assert_eq!(scored["true_positives"].as_u64(), Some(0));
    assert_eq!(scored["false_positives"].as_u64(), Some(0));
    assert!(scored["false_negatives"].as_u64().expect("false negatives") > 0);
    assert_eq!(scored["recall"].as_f64(), Some(0.0));

    let (sg, header_sg, rows_sg) = run(sequence, RejectionMode::Fused);
    let scored = &sg["rejection"]["against_masks"];
    let (tp, fp, fn_) = (
        sum(&header_sg, &rows_sg, "mask_tp"),
        sum(&header_sg, &rows_sg, "mask_fp"),
        sum(&header_sg, &rows_sg, "mask_fn"),
    );
    assert_eq!(scored["true_positives"].as_u64(), Some(tp));
    assert_eq!(scored["false_positives"].as_u64(), Some(fp));
    assert_eq!(scored["false_negatives"].as_u64(), Some(fn_));
    assert!(tp > 0, "sg rejects keypoints on the people");
    let precision = scored["precision"].as_f64().expect("precision");
    assert!((precision - tp as f64 / (tp + fp) as f64).abs() < 1e-12);
    // The same keypoints lie on the masks in both runs (the rejection does not move them).
    assert_eq!(
        tp + fn_,
        sum(&header, &rows, "mask_fn"),
        "keypoints on the masks: sg's tp + fn against off's fn"
    );
    // The annotation detector answers every frame with that frame's boxes.
    let index = column(&header_sg, &rows_sg, "index");
    assert_eq!(column(&header_sg, &rows_sg, "boxes_of_frame"), index);
}
