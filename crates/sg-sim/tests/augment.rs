//! Augmenting the real fr1/xyz sequence with people (needs the shared data).

use sg_dataset::{Annotations, TumSequence};
use sg_sim::{augment, AugmentOptions, Compositing, Placement};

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

/// The sequence's ground-truth poses sorted by time, as `sg_sim::augment::interpolate` takes them.
fn sorted_truth(sequence: &TumSequence) -> Vec<(f64, nalgebra::Isometry3<f64>)> {
    let mut truth: Vec<(f64, nalgebra::Isometry3<f64>)> = sequence
        .groundtruth()
        .expect("ground truth")
        .poses
        .iter()
        .map(|p| (p.timestamp, p.pose))
        .collect();
    truth.sort_by(|a, b| a.0.total_cmp(&b.0));
    truth
}

/// Fraction of the composited person pixels at least 0.3 m above the floor whose real surface
/// lies less than 0.1 m behind the person (the person touches or stands inside it), over every
/// 5th frame of an augmentation of fr1_xyz's first 120 frames with 4 actors.
fn touching_fraction(body_radius: f64) -> (f64, usize) {
    let source = sg_testdata::require("data/tum/fr1_xyz");
    let out = sg_testdata::scratch_dir(&format!("sg-sim-augment-free-{body_radius}"));
    let options = AugmentOptions {
        actors: 4,
        seed: 5,
        frames: Some(120),
        body_radius,
        ..AugmentOptions::default()
    };
    augment(&source, &out, &options).expect("augment");
    let settings = sg_geometry::RgbdCameraSettings::tum_freiburg1();
    let real = TumSequence::open(&source).expect("source");
    let augmented = TumSequence::open(&out).expect("output");
    let truth = sorted_truth(&real);
    let (mut body, mut touching) = (0usize, 0usize);
    for index in (0..augmented.len()).step_by(5) {
        let a = real.load_frame(index).expect("real frame");
        let b = augmented.load_frame(index).expect("augmented frame");
        let Some(mocap_from_camera) = sg_sim::augment::interpolate(&truth, a.timestamp) else {
            continue;
        };
        let mask = image::open(out.join(format!("masks/{:.6}.png", a.timestamp)))
            .expect("mask")
            .to_luma8();
        for (x, y, m) in mask.enumerate_pixels() {
            let (da, db) = (
                a.depth.raw.get_pixel(x, y)[0],
                b.depth.raw.get_pixel(x, y)[0],
            );
            if m[0] != 255 || da == 0 || db == 0 {
                continue;
            }
            let person = f64::from(db) / settings.depth_map_factor;
            let surface = f64::from(da) / settings.depth_map_factor;
            let point = mocap_from_camera
                * settings
                    .camera
                    .back_project(&nalgebra::Point2::new(f64::from(x), f64::from(y)), person);
            if point.z < 0.3 {
                continue;
            }
            body += 1;
            touching += usize::from(surface - person < 0.1);
        }
    }
    (touching as f64 / body.max(1) as f64, body)
}

#[test]
fn people_walk_in_the_free_space_of_the_real_scene() {
    // Placed by distance alone, people stand in fr1_xyz's desk: their bodies meet the desk
    // and the things on it at the same depth.
    let (by_distance, seen_by_distance) = touching_fraction(0.0);
    // Placed in the free space seen by the camera (the default), they touch little: what is
    // left is an arm passing the desk's side, seen at a grazing angle at the image border.
    let (free, seen_free) = touching_fraction(AugmentOptions::default().body_radius);
    eprintln!(
        "touching: by distance {by_distance:.4} of {seen_by_distance} px, free space {free:.4} of {seen_free} px"
    );
    assert!(seen_free > 2000, "people are visible ({seen_free} px)");
    assert!(
        free < 0.02,
        "free-space placement touches the scene: {free:.4}"
    );
    assert!(
        by_distance > 4.0 * free.max(0.002),
        "the measure tells the placements apart: {by_distance:.4} against {free:.4}"
    );
}

#[test]
fn people_in_front_are_pasted_with_their_own_depth_at_their_distances() {
    let source = sg_testdata::require("data/tum/fr1_xyz");
    let out = sg_testdata::scratch_dir("sg-sim-augment-in-front");
    let (nearest, farthest) = (0.8, 2.5);
    let options = AugmentOptions {
        actors: 3,
        seed: 4,
        frames: Some(60),
        placement: Placement::InFront {
            nearest,
            farthest,
            compositing: Compositing::Paste,
        },
        ..AugmentOptions::default()
    };
    augment(&source, &out, &options).expect("augment");
    let settings = sg_geometry::RgbdCameraSettings::tum_freiburg1();
    let real = TumSequence::open(&source).expect("source");
    let augmented = TumSequence::open(&out).expect("output");
    let truth = sorted_truth(&real);
    let first =
        sg_sim::augment::interpolate(&truth, real.load_frame(0).expect("first frame").timestamp)
            .expect("first pose");
    // The walking lines lie `nearest..farthest` in front of the first camera along its
    // horizontal viewing direction; a body point is within a body's half depth and a walker's
    // reach of its line, so its horizontal distance ahead of the first camera is bounded.
    let forward = first.rotation * nalgebra::Vector3::z();
    let forward = nalgebra::Vector3::new(forward.x, forward.y, 0.0).normalize();
    let (mut person_pixels, mut pasted_over_nearer, mut covered) = (0usize, 0usize, 0usize);
    for index in (0..augmented.len()).step_by(6) {
        let a = real.load_frame(index).expect("real frame");
        let b = augmented.load_frame(index).expect("augmented frame");
        let mocap_from_camera = sg_sim::augment::interpolate(&truth, a.timestamp).expect("pose");
        let mask = image::open(out.join(format!("masks/{:.6}.png", a.timestamp)))
            .expect("mask")
            .to_luma8();
        for (x, y, m) in mask.enumerate_pixels() {
            let (da, db) = (
                a.depth.raw.get_pixel(x, y)[0],
                b.depth.raw.get_pixel(x, y)[0],
            );
            if m[0] != 255 {
                assert_eq!(da, db, "unmasked depth unchanged at {x},{y}");
                assert_eq!(a.rgb.get_pixel(x, y), b.rgb.get_pixel(x, y));
                continue;
            }
            covered += 1;
            assert!(db > 0, "a pasted person has depth at {x},{y}");
            let depth = f64::from(db) / settings.depth_map_factor;
            let point = mocap_from_camera
                * settings
                    .camera
                    .back_project(&nalgebra::Point2::new(f64::from(x), f64::from(y)), depth);
            let ahead = (point.coords - first.translation.vector).dot(&forward);
            assert!(
                ahead > nearest - 0.45 && ahead < farthest + 0.45,
                "pixel {x},{y} of frame {index}: a person {ahead:.2} m ahead of the first camera"
            );
            person_pixels += 1;
            pasted_over_nearer += usize::from(da > 0 && da < db);
        }
    }
    assert!(
        covered > 20_000,
        "people are visible ({covered} px in 10 frames)"
    );
    // Pasted, not depth-tested: in fr1_xyz's room the desk is nearer than some of them.
    assert!(
        pasted_over_nearer > 0,
        "some of {person_pixels} person pixels lie over a nearer real surface"
    );
}
