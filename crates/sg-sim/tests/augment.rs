//! Augmenting the real fr1/xyz sequence with people (needs the shared data).

use sg_dataset::{Annotations, TumSequence};
use sg_sim::{augment, AugmentOptions};

#[test]
fn people_are_composited_by_depth_test_into_fr1_xyz() {
    let source = sg_testdata::require("data/tum/fr1_xyz");
    let out = sg_testdata::scratch_dir("sg-sim-augment");
    let options = AugmentOptions {
        actors: 2,
        seed: 9,
        frames: Some(40),
        ..AugmentOptions::default()
    };
    let summary = augment(&source, &out, &options).expect("augment");
    assert_eq!(summary.frames, 40);
    let real = TumSequence::open(&source).expect("source");
    let augmented = TumSequence::open(&out).expect("sg-dataset reads the output");
    assert_eq!(augmented.len(), 40);
    assert!(augmented.groundtruth().is_some());
    let annotations = Annotations::read(out.join("annotations.json")).expect("annotations");
    let mut composited = 0usize;
    for index in (0..40).step_by(13) {
        let a = real.load_frame(index).expect("real frame");
        let b = augmented.load_frame(index).expect("augmented frame");
        assert_eq!(a.timestamp, b.timestamp);
        let mask = image::open(out.join(format!("masks/{:.6}.png", a.timestamp)))
            .expect("mask")
            .to_luma8();
        let boxes = annotations.detections_at(a.timestamp);
        for (i, m) in mask.pixels().enumerate() {
            let (x, y) = ((i % 640) as u32, (i / 640) as u32);
            let (da, db) = (
                a.depth.raw.get_pixel(x, y)[0],
                b.depth.raw.get_pixel(x, y)[0],
            );
            if m[0] == 255 {
                composited += 1;
                // A person is only drawn in front of the real surface (or where it had none).
                assert!(
                    da == 0 || db <= da,
                    "pixel {x},{y}: person {db} behind real {da}"
                );
                assert!(db > 0);
                let (fx, fy) = (f64::from(x), f64::from(y));
                assert!(
                    boxes.iter().any(|d| fx >= d.x - 1.0
                        && fx <= d.x + d.w + 1.0
                        && fy >= d.y - 1.0
                        && fy <= d.y + d.h + 1.0),
                    "masked pixel {x},{y} lies in no person box"
                );
            } else {
                assert_eq!(da, db, "unmasked depth unchanged at {x},{y}");
                assert_eq!(
                    a.rgb.get_pixel(x, y),
                    b.rgb.get_pixel(x, y),
                    "unmasked colour unchanged at {x},{y}"
                );
            }
        }
    }
    assert!(
        composited > 5000,
        "people visible in the augmented frames ({composited} pixels)"
    );
}
