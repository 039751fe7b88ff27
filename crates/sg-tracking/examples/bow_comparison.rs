//! Measures the project's vocabulary ([`sg_tracking::place::Vocabulary`]) against the `abow`
//! crate on the same data: both trained (k = 10, L = 4) on the ORB descriptors of every 8th
//! frame of TUM fr1/xyz; a database of the frames 4, 12, 20, ... (not trained on); each training
//! frame queried against it. Reported: training time, transform time per image, brute-force
//! query time over the database (abow's vectors are dense), and recall@1 (the best-scoring database image is a temporal neighbour, 4 frames away).
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --profile test -p sg-tracking --features bow-comparison \
//!     --example bow_comparison
//! ```

use std::time::{Duration, Instant};

use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::place::{Vocabulary, VocabularyParams};
use sg_tracking::{Descriptor, FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

fn main() {
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let sequence = TumSequence::open_with_settings(dir, &RgbdCameraSettings::tum_freiburg1())
        .expect("fr1_xyz opens");
    let mut extractor = OrbExtractor::new(OrbSettings::default()).expect("ORB");
    let mut extract = |index: usize| -> Vec<Descriptor> {
        let frame = sequence.load_frame(index).expect("frame");
        let grey = GrayImage::from_interleaved_rgb(
            frame.rgb.width(),
            frame.rgb.height(),
            frame.rgb.as_raw(),
            true,
        )
        .expect("grey");
        extractor.extract(&grey).expect("ORB").descriptors
    };
    let train_ids: Vec<usize> = (0..sequence.len()).step_by(8).collect();
    let db_ids: Vec<usize> = (4..sequence.len()).step_by(8).collect();
    let train: Vec<Vec<Descriptor>> = train_ids.iter().map(|&i| extract(i)).collect();
    let db: Vec<Vec<Descriptor>> = db_ids.iter().map(|&i| extract(i)).collect();
    let flat: Vec<[u8; 32]> = train.iter().flatten().map(|d| d.0).collect();
    println!(
        "{} training images ({} descriptors), {} database images",
        train.len(),
        flat.len(),
        db.len()
    );

    // Ours.
    let t = Instant::now();
    let ours = Vocabulary::train(&train, &VocabularyParams::default()).expect("train");
    let ours_train = t.elapsed();
    let t = Instant::now();
    let db_ours: Vec<_> = db.iter().map(|d| ours.transform(d).0).collect();
    let ours_transform = t.elapsed() / db.len() as u32;
    // abow.
    let t = Instant::now();
    let theirs = abow::Vocabulary::create(&flat, 10, 4);
    let abow_train = t.elapsed();
    let t = Instant::now();
    let db_abow: Vec<_> = db
        .iter()
        .map(|d| {
            let raw: Vec<[u8; 32]> = d.iter().map(|x| x.0).collect();
            theirs.transform(&raw).expect("abow transform")
        })
        .collect();
    let abow_transform = t.elapsed() / db.len() as u32;

    let neighbour = |q: usize, best: usize| db_ids[best].abs_diff(train_ids[q]) <= 4;
    let (mut ours_hits, mut abow_hits) = (0, 0);
    let (mut ours_query, mut abow_query) = (Duration::ZERO, Duration::ZERO);
    for (q, d) in train.iter().enumerate() {
        let t = Instant::now();
        let bow = ours.transform(d).0;
        let best = (0..db.len())
            .max_by(|&a, &b| bow.score(&db_ours[a]).total_cmp(&bow.score(&db_ours[b])))
            .unwrap_or(0);
        ours_query += t.elapsed();
        ours_hits += usize::from(neighbour(q, best));
        let t = Instant::now();
        let raw: Vec<[u8; 32]> = d.iter().map(|x| x.0).collect();
        let bow = theirs.transform(&raw).expect("abow transform");
        let best = (0..db.len())
            .max_by(|&a, &b| bow.l1(&db_abow[a]).total_cmp(&bow.l1(&db_abow[b])))
            .unwrap_or(0);
        abow_query += t.elapsed();
        abow_hits += usize::from(neighbour(q, best));
    }
    let n = train.len() as u32;
    println!("| | train | transform / image | brute-force query / image | recall@1 |");
    println!("|---|---|---|---|---|");
    println!(
        "| sg-tracking place | {:.2} s | {:.2} ms | {:.2} ms | {}/{} |",
        ours_train.as_secs_f64(),
        ours_transform.as_secs_f64() * 1e3,
        (ours_query / n).as_secs_f64() * 1e3,
        ours_hits,
        train.len()
    );
    println!(
        "| abow 0.4.2 | {:.2} s | {:.2} ms | {:.2} ms | {}/{} |",
        abow_train.as_secs_f64(),
        abow_transform.as_secs_f64() * 1e3,
        (abow_query / n).as_secs_f64() * 1e3,
        abow_hits,
        train.len()
    );
    println!(
        "words: ours {}, abow: dense vectors of {} entries",
        ours.word_count(),
        db_abow.first().map_or(0, |b| b.0.len())
    );
}
