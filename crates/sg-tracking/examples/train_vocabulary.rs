//! Trains the project's ORB vocabulary (k = 10, L = 4, seeded) and writes it as a `.sgvoc` file.
//!
//! Training images, all the project has: every 8th frame of the shared TUM fr1/xyz sequence and
//! every 24th frame of the sg-sim `static` and `walking_halfsphere` presets (seed 0, replaying
//! the shared fr3 ground truth when present). ORB: the tracker's default extractor (1000
//! features, 8 levels, 1.2). The same inputs give the same bytes.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --release -p sg-tracking --example train_vocabulary -- \
//!     [--out crates/sg-tracking/data/orb_k10_l4.sgvoc] [--k 10] [--levels 4]
//! ```

use std::time::Instant;

use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_tracking::place::{Vocabulary, VocabularyParams};
use sg_tracking::{Descriptor, FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let out = value("--out").unwrap_or_else(|| "crates/sg-tracking/data/orb_k10_l4.sgvoc".into());
    let params = VocabularyParams {
        k: value("--k").and_then(|v| v.parse().ok()).unwrap_or(10),
        levels: value("--levels").and_then(|v| v.parse().ok()).unwrap_or(4),
        ..VocabularyParams::default()
    };
    let mut extractor = OrbExtractor::new(OrbSettings::default()).expect("ORB settings");
    let mut images: Vec<Vec<Descriptor>> = Vec::new();
    let t = Instant::now();

    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let sequence = TumSequence::open_with_settings(dir, &RgbdCameraSettings::tum_freiburg1())
        .expect("fr1_xyz opens");
    for index in (0..sequence.len()).step_by(8) {
        let frame = sequence.load_frame(index).expect("frame loads");
        let grey = GrayImage::from_interleaved_rgb(
            frame.rgb.width(),
            frame.rgb.height(),
            frame.rgb.as_raw(),
            true,
        )
        .expect("grey");
        images.push(extractor.extract(&grey).expect("ORB").descriptors);
    }
    let tum_images = images.len();
    for preset in [Preset::Static, Preset::WalkingHalfsphere] {
        let options = SimOptions::new(preset).with_shared_dir(&sg_testdata::shared_dir());
        let sim = Simulation::new(options).expect("simulation");
        for index in (0..sim.len()).step_by(24) {
            let frame = sim.frame(index);
            let grey = GrayImage::from_interleaved_rgb(
                frame.rgb.width(),
                frame.rgb.height(),
                frame.rgb.as_raw(),
                true,
            )
            .expect("grey");
            images.push(extractor.extract(&grey).expect("ORB").descriptors);
        }
    }
    let descriptors: usize = images.iter().map(Vec::len).sum();
    println!(
        "{} images ({tum_images} fr1_xyz, {} sg-sim), {descriptors} descriptors, extracted in {:.1} s",
        images.len(),
        images.len() - tum_images,
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let vocabulary = Vocabulary::train(&images, &params).expect("training");
    println!(
        "k {} L {}: {} words, {} nodes, trained in {:.1} s",
        vocabulary.k(),
        vocabulary.levels(),
        vocabulary.word_count(),
        vocabulary.node_count(),
        t.elapsed().as_secs_f64()
    );
    vocabulary
        .save(std::path::Path::new(&out))
        .expect("vocabulary written");
    println!("wrote {out}");
}
