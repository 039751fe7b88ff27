//! Reading the real fr1_xyz sequence, writing and re-reading sequences, and malformed inputs.

use std::path::{Path, PathBuf};

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sg_dataset::sequence::{parse_list_file, DEFAULT_MAX_DIFFERENCE};
use sg_dataset::{
    read_tum_trajectory, write_tum_trajectory, DatasetError, Trajectory, TumOptions, TumSequence,
    TumSequenceWriter,
};

fn fr1_xyz() -> PathBuf {
    sg_testdata::require("data/tum/fr1_xyz")
}

/// The file-name stem of an image, parsed as the timestamp TUM encodes in it.
fn stem_timestamp(path: &Path) -> f64 {
    path.file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse().ok())
        .expect("timestamp stem")
}

#[test]
fn fr1_xyz_pairs_are_what_associate_py_produces() {
    let root = fr1_xyz();
    let sequence = TumSequence::open(&root).unwrap();
    let rgb = parse_list_file(
        &std::fs::read_to_string(root.join("rgb.txt")).unwrap(),
        Path::new("rgb.txt"),
    )
    .unwrap();
    let depth = parse_list_file(
        &std::fs::read_to_string(root.join("depth.txt")).unwrap(),
        Path::new("depth.txt"),
    )
    .unwrap();
    assert_eq!((rgb.len(), depth.len()), (798, 798));
    let pairs = sequence.frame_pairs();
    let (unmatched_rgb, unmatched_depth) = sequence.unmatched();
    assert_eq!(pairs.len() + unmatched_rgb, rgb.len());
    assert_eq!(pairs.len() + unmatched_depth, depth.len());

    // In RGB time order, each frame used once, every pair within the bound, and the
    // timestamps are those of the files (TUM names files by their timestamp).
    for w in pairs.windows(2) {
        assert!(w[0].rgb.timestamp < w[1].rgb.timestamp);
    }
    let mut depth_used: Vec<f64> = pairs.iter().map(|p| p.depth.timestamp).collect();
    depth_used.sort_by(f64::total_cmp);
    depth_used.dedup();
    assert_eq!(depth_used.len(), pairs.len());
    for pair in pairs {
        assert!((pair.rgb.timestamp - pair.depth.timestamp).abs() < DEFAULT_MAX_DIFFERENCE);
        assert_eq!(pair.rgb.timestamp, stem_timestamp(&pair.rgb.path));
        assert_eq!(pair.depth.timestamp, stem_timestamp(&pair.depth.path));
    }

    // The greedy matching of associate.py is the unique matching in which every candidate pair
    // left out shares a frame with a chosen pair that comes earlier in associate.py's order
    // (smaller difference, then RGB time, then depth time). Check that for all candidates.
    let rank = |a: f64, b: f64| ((a - b).abs(), a, b);
    let chosen_rgb: std::collections::HashMap<u64, (f64, f64, f64)> = pairs
        .iter()
        .map(|p| {
            (
                p.rgb.timestamp.to_bits(),
                rank(p.rgb.timestamp, p.depth.timestamp),
            )
        })
        .collect();
    let chosen_depth: std::collections::HashMap<u64, (f64, f64, f64)> = pairs
        .iter()
        .map(|p| {
            (
                p.depth.timestamp.to_bits(),
                rank(p.rgb.timestamp, p.depth.timestamp),
            )
        })
        .collect();
    let earlier = |x: (f64, f64, f64), y: (f64, f64, f64)| {
        x.0.total_cmp(&y.0)
            .then(x.1.total_cmp(&y.1))
            .then(x.2.total_cmp(&y.2))
            .is_lt()
    };
    let mut candidates = 0;
    for r in &rgb {
        for d in &depth {
            if (r.timestamp - d.timestamp).abs() >= DEFAULT_MAX_DIFFERENCE {
                continue;
            }
            candidates += 1;
            let this = rank(r.timestamp, d.timestamp);
            let by_rgb = chosen_rgb.get(&r.timestamp.to_bits()).copied();
            let by_depth = chosen_depth.get(&d.timestamp.to_bits()).copied();
            if by_rgb == Some(this) && by_depth == Some(this) {
                continue; // chosen
            }
            let blocked = by_rgb.is_some_and(|c| earlier(c, this))
                || by_depth.is_some_and(|c| earlier(c, this));
            assert!(
                blocked,
                "candidate {} / {} should have been chosen",
                r.timestamp, d.timestamp
            );
        }
    }
    assert!(
        candidates > pairs.len(),
        "fr1_xyz has competing candidates; the test exercises the greedy rule"
    );
    println!(
        "fr1_xyz: {} pairs from {candidates} candidates",
        pairs.len()
    );
}

#[test]
fn fr1_xyz_frames_decode_with_depth_in_metres() {
    let sequence = TumSequence::open(fr1_xyz()).unwrap();
    assert_eq!(sequence.name(), "fr1_xyz");
    let groundtruth = sequence.groundtruth().expect("fr1_xyz has ground truth");
    assert_eq!(groundtruth.len(), 3000);
    let last = sequence.len() - 1;
    for index in [0, last] {
        let frame = sequence.load_frame(index).unwrap();
        let pair = &sequence.frame_pairs()[index];
        assert_eq!(frame.index, index);
        assert_eq!(frame.timestamp, pair.rgb.timestamp);
        assert_eq!(frame.depth_timestamp, pair.depth.timestamp);
        assert_eq!(frame.rgb.dimensions(), (640, 480));
        assert_eq!((frame.depth.width(), frame.depth.height()), (640, 480));
        // Metres are raw / 5000, 0 means no measurement.
        let metres = frame.depth.to_metres();
        let mut valid = Vec::new();
        for (i, raw) in frame.depth.raw.as_raw().iter().enumerate() {
            let (x, y) = ((i % 640) as u32, (i / 640) as u32);
            if *raw == 0 {
                assert_eq!(frame.depth.metres(x, y), None);
                assert_eq!(metres[i], 0.0);
            } else {
                assert_eq!(frame.depth.metres(x, y), Some(f64::from(*raw) / 5000.0));
                valid.push(f64::from(*raw) / 5000.0);
            }
        }
        // A Kinect v1 over a desk: most pixels measured, between its 0.5 m and ~5 m range.
        assert!(valid.len() > 640 * 480 / 2, "{} valid depths", valid.len());
        valid.sort_by(f64::total_cmp);
        let median = valid[valid.len() / 2];
        assert!((0.5..5.0).contains(&median), "median depth {median} m");
        // A real JPEG is not flat.
        let first = frame.rgb.get_pixel(0, 0);
        assert!(frame.rgb.pixels().any(|p| p != first));
    }
    // The ground truth spans the frames (motion capture has a short dropout mid-sequence).
    let times = groundtruth.timestamps();
    let pairs = sequence.frame_pairs();
    assert!(
        times[0] <= pairs[0].rgb.timestamp && pairs[last].rgb.timestamp <= times[times.len() - 1]
    );
    let covered = pairs
        .iter()
        .filter(|p| groundtruth.nearest(p.rgb.timestamp, 0.01).is_some())
        .count();
    assert!(
        covered + 5 >= pairs.len(),
        "{covered} of {} frames have ground truth",
        pairs.len()
    );
}

fn test_pose(i: usize) -> Isometry3<f64> {
    let t = i as f64;
    Isometry3::from_parts(
        Translation3::new(0.1 * t + 1.0 / 3.0, -0.2 * t.sin(), 1e-9 * t),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.01 * t, -0.3 + 0.001 * t, 2.0 / 7.0)),
    )
}

#[test]
fn trajectory_round_trip_is_exact() {
    let dir = sg_testdata::scratch_dir("dataset-trajectory-round-trip");
    let mut trajectory = Trajectory::default();
    for i in 0..200 {
        trajectory.push(
            1_341_846_316.034204 + i as f64 / 30.0 + 1e-7 / 3.0,
            test_pose(i),
        );
    }
    let path = dir.join("traj.txt");
    write_tum_trajectory(&path, &trajectory, Some("estimate\nt tx ty tz qx qy qz qw")).unwrap();
    let back = read_tum_trajectory(&path).unwrap();
    assert_eq!(back.len(), trajectory.len());
    for (a, b) in trajectory.poses.iter().zip(&back.poses) {
        assert_eq!(a.timestamp.to_bits(), b.timestamp.to_bits());
        assert_eq!(a.pose.translation.vector, b.pose.translation.vector);
        assert_eq!(
            a.pose.rotation.quaternion().coords,
            b.pose.rotation.quaternion().coords
        );
    }
    // And again from what was read: a real file (normalised on read) is a fixed point after one
    // read, whatever its quaternion signs.
    let groundtruth = read_tum_trajectory(fr1_xyz().join("groundtruth.txt")).unwrap();
    write_tum_trajectory(&path, &groundtruth, None).unwrap();
    assert_eq!(read_tum_trajectory(&path).unwrap(), groundtruth);
}

#[test]
fn written_sequences_read_back_exactly() {
    let dir = sg_testdata::scratch_dir("dataset-writer");
    let mut writer = TumSequenceWriter::create(&dir).unwrap();
    let mut groundtruth = Trajectory::default();
    let (w, h) = (40u32, 30u32);
    let mut expected = Vec::new();
    for i in 0..5u32 {
        let t = 1000.0 + f64::from(i) / 30.0;
        let rgb = RgbImage::from_fn(w, h, |x, y| {
            Rgb([(x * 6 + i) as u8, (y * 8) as u8, (x ^ y) as u8])
        });
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
            Luma([if x == y {
                0
            } else {
                1000 + 37 * x as u16 + 991 * y as u16 + i as u16
            }])
        });
        writer.write_frame(t, &rgb, t + 0.004, &depth).unwrap();
        groundtruth.push(sg_dataset::tum_timestamp(t), test_pose(i as usize));
        expected.push((t, rgb, depth));
    }
    // Going back in time is refused.
    let err = writer
        .write_frame(999.0, &expected[0].1, 999.0, &expected[0].2)
        .unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::InvalidArgument {
                name: "rgb_timestamp",
                ..
            }
        ),
        "{err}"
    );
    writer.write_groundtruth(&groundtruth).unwrap();
    writer.finish().unwrap();

    for options in [
        TumOptions::default(),
        TumOptions {
            use_associations_file: false,
            ..TumOptions::default()
        },
    ] {
        let sequence = TumSequence::open_with(&dir, options).unwrap();
        assert_eq!(sequence.len(), 5);
        assert_eq!(sequence.groundtruth(), Some(&groundtruth));
        for (frame, (t, rgb, depth)) in sequence.frames().zip(&expected) {
            let frame = frame.unwrap();
            assert_eq!(frame.timestamp, sg_dataset::tum_timestamp(*t));
            assert_eq!(&frame.rgb, rgb);
            assert_eq!(&frame.depth.raw, depth);
        }
    }
}

/// A tiny valid sequence to break in various ways.
fn small_sequence(name: &str) -> PathBuf {
    let dir = sg_testdata::scratch_dir(name);
    let mut writer = TumSequenceWriter::create(&dir).expect("create");
    for i in 0..3u32 {
        let t = 5.0 + f64::from(i) * 0.1;
        let rgb = RgbImage::from_pixel(8, 6, Rgb([1, 2, 3]));
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(8, 6, Luma([5000]));
        writer.write_frame(t, &rgb, t, &depth).expect("write");
    }
    writer.finish().expect("finish");
    std::fs::remove_file(dir.join("associations.txt")).expect("remove");
    dir
}

fn assert_message(err: &DatasetError, needles: &[&str]) {
    let message = err.to_string();
    for needle in needles {
        assert!(
            message.contains(needle),
            "`{message}` should contain `{needle}`"
        );
    }
}

#[test]
fn malformed_inputs_name_file_and_line() {
    // A bad list line.
    let dir = small_sequence("dataset-bad-line");
    let mut text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
    text.push_str("5.3x depth/whatever.png\n");
    std::fs::write(dir.join("depth.txt"), text).unwrap();
    let err = TumSequence::open(&dir).unwrap_err();
    assert_message(&err, &["depth.txt:6:", "`5.3x` is not a valid timestamp"]);

    // A listed file that does not exist.
    let dir = small_sequence("dataset-missing");
    std::fs::remove_file(dir.join("rgb/5.100000.png")).unwrap();
    let err = TumSequence::open(&dir).unwrap_err();
    assert!(
        matches!(err, DatasetError::MissingFile { line: 4, .. }),
        "{err}"
    );
    assert_message(&err, &["rgb.txt:4:", "rgb/5.100000.png"]);

    // Missing list file.
    let dir = small_sequence("dataset-no-list");
    std::fs::remove_file(dir.join("depth.txt")).unwrap();
    assert_message(&TumSequence::open(&dir).unwrap_err(), &["depth.txt"]);

    // 8-bit depth.
    let dir = small_sequence("dataset-8bit");
    image::GrayImage::from_pixel(8, 6, Luma([7]))
        .save(dir.join("depth/5.200000.png"))
        .unwrap();
    let sequence = TumSequence::open(&dir).unwrap();
    sequence.load_frame(1).unwrap();
    let err = sequence.load_frame(2).unwrap_err();
    assert!(
        matches!(err, DatasetError::WrongDepthFormat { line: 5, .. }),
        "{err}"
    );
    assert_message(&err, &["depth/5.200000.png", "depth.txt:5", "16-bit", "L8"]);

    // Wrong size: against the settings, and depth against RGB.
    let dir = small_sequence("dataset-size");
    let options = TumOptions {
        expected_size: Some((640, 480)),
        ..TumOptions::default()
    };
    let err = TumSequence::open_with(&dir, options)
        .unwrap()
        .load_frame(0)
        .unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::WrongImageSize {
                got: (8, 6),
                expected: (640, 480),
                ..
            }
        ),
        "{err}"
    );
    assert_message(&err, &["rgb/5.000000.png", "rgb.txt:3", "8x6", "640x480"]);
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(4, 6, Luma([1]))
        .save(dir.join("depth/5.100000.png"))
        .unwrap();
    let err = TumSequence::open(&dir).unwrap().load_frame(1).unwrap_err();
    assert_message(
        &err,
        &["depth/5.100000.png", "depth.txt:4", "4x6", "expected 8x6"],
    );

    // A truncated (unreadable) image.
    let dir = small_sequence("dataset-truncated");
    let path = dir.join("rgb/5.000000.png");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = TumSequence::open(&dir).unwrap().load_frame(0).unwrap_err();
    assert!(matches!(err, DatasetError::Image { line: 3, .. }), "{err}");
    assert_message(&err, &["rgb/5.000000.png", "rgb.txt:3"]);

    // A bad ground-truth line.
    let dir = small_sequence("dataset-bad-gt");
    std::fs::write(
        dir.join("groundtruth.txt"),
        "# gt\n5.0 0 0 0 0 0 0 1\n5.1 0 0 0 0 0 1\n",
    )
    .unwrap();
    assert_message(
        &TumSequence::open(&dir).unwrap_err(),
        &["groundtruth.txt:3:", "expected 8 fields"],
    );

    // A bad associations line.
    let dir = small_sequence("dataset-bad-assoc");
    std::fs::write(dir.join("associations.txt"), "5.0 rgb/5.000000.png 5.0\n").unwrap();
    assert_message(
        &TumSequence::open(&dir).unwrap_err(),
        &["associations.txt:1:", "found 3 fields"],
    );

    // Nothing associates.
    let dir = small_sequence("dataset-empty");
    std::fs::write(
        dir.join("depth.txt"),
        "# nothing near\n100.0 depth/5.000000.png\n",
    )
    .unwrap();
    assert!(matches!(
        TumSequence::open(&dir).unwrap_err(),
        DatasetError::EmptySequence { .. }
    ));
}
