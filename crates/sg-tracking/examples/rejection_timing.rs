//! Per-step timing of the rejection stage on consecutive fr1_xyz frames (LK call, flow checks
//! and undistortion, classification, total), medians over the sequence's first frames.
//!
//! ```text
//! cargo run --release -p sg-tracking --example rejection_timing -- [frames] [--no-forward-backward]
//! ```
//!
//! `--no-forward-backward` turns the forward-backward LK check off
//! ([`RejectorSettings::max_forward_backward_error`] infinite): the cost of the backward call.

use std::time::Duration;

use sg_dataset::TumSequence;
use sg_detect::ClassTable;
use sg_geometry::{RejectionMode, RgbdCameraSettings};
use sg_tracking::rejection::{DynamicFeatureRejector, RejectorSettings};
use sg_tracking::{DepthImage, FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

fn median(mut v: Vec<Duration>) -> f64 {
    v.sort();
    v.get(v.len() / 2).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let forward_backward = !std::env::args().any(|a| a == "--no-forward-backward");
    let camera = RgbdCameraSettings::tum_freiburg1();
    let sequence =
        TumSequence::open_with_settings(sg_testdata::require("data/tum/fr1_xyz"), &camera)?;
    let mut extractor = OrbExtractor::new(OrbSettings::default())?;
    let mut settings = RejectorSettings::default();
    settings.classifier.mode = RejectionMode::Fused;
    if !forward_backward {
        settings.max_forward_backward_error = f64::INFINITY;
    }
    let mut rejector = DynamicFeatureRejector::new(settings, camera.camera)?;
    let classes = ClassTable::voc();
    let (mut lk, mut flow, mut classify, mut total) = (vec![], vec![], vec![], vec![]);
    for index in 0..frames.min(sequence.len()) {
        let frame = sequence.load_frame(index)?;
        let (w, h) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true)?;
        let depth = DepthImage::new(w, h, frame.depth.raw.into_raw())?;
        let features = extractor.extract(&grey)?;
        let outcome = rejector.reject_rgbd(
            &grey,
            &depth,
            camera.depth_map_factor,
            &features.keypoints,
            &[],
            &classes,
        )?;
        if index > 0 {
            lk.push(outcome.stats.lk_time);
            flow.push(outcome.stats.flow_time);
            classify.push(outcome.stats.classify_time);
            total.push(outcome.stats.time);
        }
    }
    println!(
        "forward-backward check {}: median ms: LK calls {:.2}, flow incl. checks {:.2}, classify {:.2}, stage total {:.2}",
        if forward_backward { "on" } else { "off" },
        median(lk),
        median(flow),
        median(classify),
        median(total)
    );
    Ok(())
}
