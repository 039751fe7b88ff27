//! A ROS 1 bag in the TUM benchmark's own layout, written by Debian's Python `rosbag` from the
//! first fr1_xyz frames (`crates/sg-ros/tests/py/write_tum_bag.py`): rgb8 colour on
//! `/camera/rgb/image_color`, 32FC1 depth in metres on `/camera/depth/image`, the colour
//! camera's `/camera/rgb/camera_info`, and the motion-capture pose on `/tf`. Written with
//! uncompressed, bz2 and lz4 chunks, every bag holds the folder's frames bit for bit (the
//! shared fr1_xyz copy has JPEG colour images, so the writer is handed the pixels sg-slam's
//! decoder gives; depth is the 16-bit PNGs, converted to metres by Python), and
//! `sg-slam run --dataset x.bag` (the camera from the bag's camera info) gives the folder run's
//! trajectory when both map on the tracking thread (`--synchronous`).

use std::path::{Path, PathBuf};
use std::process::Command;

use sg_ros::bag::{Bag, Compression, RgbdBag, RgbdTopics};

#[path = "common/fr1_copy.rs"]
mod fr1_copy;
use fr1_copy::{fr1_copy, frame_count, sg_slam};

/// Frames of the copy: enough for keyframes and local mapping; bz2 at level 9 (rosbag's) takes
/// Python about 1.5 s a frame.
const FRAMES: usize = 24;

fn write_bag(sequence: &Path, raw: &Path, bag: &Path, compression: &str) -> std::process::Child {
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/sg-ros/tests/py/write_tum_bag.py");
    let camera = sg_geometry::RgbdCameraSettings::tum_freiburg1().camera;
    let d = camera.distortion;
    let numbers = [
        camera.fx, camera.fy, camera.cx, camera.cy, d.k1, d.k2, d.p1, d.p2, d.k3,
    ];
    Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(sequence)
        .arg(bag)
        .arg(compression)
        .args(numbers.iter().map(|v| format!("{v:.17e}")))
        .arg(raw)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("Debian's python3 (scripts/install-system-deps.sh installs python3-rosbag)")
}

fn wait_for(child: std::process::Child, what: &str) -> serde_json::Value {
    let out = child.wait_with_output().expect("writer");
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("counts")
}

fn run(args: &[&str], dataset: &Path, out: &Path) {
    let mut argv: Vec<std::ffi::OsString> = vec![
        "run".into(),
        "--dataset".into(),
        dataset.into(),
        "--out".into(),
        out.into(),
        "--detector".into(),
        "none".into(),
        "--no-progress".into(),
        "--synchronous".into(),
    ];
    argv.extend(args.iter().map(Into::into));
    let refs: Vec<&std::ffi::OsStr> = argv.iter().map(|a| a.as_os_str()).collect();
    let output = sg_slam(&refs);
    assert!(
        output.status.success(),
        "sg-slam run --dataset {}: {}",
        dataset.display(),
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn tum_layout_bags_with_every_chunk_compression_run_like_the_folder() {
    let sequence = fr1_copy("ros-tum-bag", FRAMES);
    let dir: PathBuf = sequence.parent().expect("scratch").to_path_buf();
    let camera = sg_geometry::RgbdCameraSettings::tum_freiburg1();
    let folder = sg_dataset::TumSequence::open_with_settings(&sequence, &camera).expect("open");
    let frames = folder.len();
    // The colour pixels as sg-slam's folder loader decodes the copy's JPEG images.
    let raw = dir.join("raw_rgb");
    std::fs::create_dir_all(&raw).expect("raw folder");
    for i in 0..frames {
        let frame = folder.load_frame(i).expect("folder frame");
        std::fs::write(raw.join(format!("{i:06}.rgb")), frame.rgb.as_raw()).expect("raw rgb");
    }
    let compressions = [
        ("none", Compression::None),
        ("bz2", Compression::Bz2),
        ("lz4", Compression::Lz4),
    ];
    let writers: Vec<_> = compressions
        .iter()
        .map(|(name, _)| {
            let path = dir.join(format!("fr1_xyz_{name}.bag"));
            let child = write_bag(&sequence, &raw, &path, name);
            (path, child)
        })
        .collect();
    // Colour images without a depth image within 0.02 s are left out of the copy.
    assert_eq!(frames, frame_count(&sequence));
    assert!(frames >= FRAMES * 3 / 4, "{frames} associated frames");
    let mut paths = Vec::new();
    for ((path, child), (name, compression)) in writers.into_iter().zip(compressions) {
        let counts = wait_for(child, &format!("write_tum_bag.py {name}"));
        assert_eq!(counts["/camera/rgb/image_color"], frames);
        assert_eq!(counts["/camera/depth/image"], frames);
        // The mocap pose at 100 Hz over the images' span.
        let tf = counts["/tf"].as_u64().expect("tf count") as usize;
        assert!(tf > 2 * frames, "{tf} tf messages");

        let raw = Bag::open(&path).expect("bag opens");
        let chunks = raw.chunk_compressions();
        assert!(
            !chunks.is_empty() && chunks.iter().all(|c| *c == compression),
            "{name}: {chunks:?}"
        );
        assert_eq!(raw.topic_type("/tf"), Some("tf2_msgs/TFMessage"));
        assert_eq!(raw.messages_on("/tf").len(), tf);
        drop(raw);

        // Frames: the folder's stamps, colour bytes and raw depth (32FC1 metres back to
        // DepthMapFactor 5000 units), bit for bit.
        let mut bag = RgbdBag::open(&path, &RgbdTopics::default(), 0.02).expect("pairs");
        assert_eq!((bag.len(), bag.unmatched()), (frames, (0, 0)), "{name}");
        assert_eq!(bag.camera().expect("camera info"), camera.camera, "{name}");
        for i in 0..frames {
            let a = folder.load_frame(i).expect("folder frame");
            let b = bag
                .load_frame(i, camera.depth_map_factor)
                .expect("bag frame");
            assert!((a.timestamp - b.timestamp).abs() < 1e-6, "{name} frame {i}");
            assert!(
                a.rgb.as_raw() == b.rgb.as_raw(),
                "{name}: colour of frame {i}"
            );
            assert!(
                a.depth.raw.as_raw() == &b.depth,
                "{name}: depth of frame {i}"
            );
        }
        paths.push(path);
    }

    // `sg-slam run` on the bz2 bag (TUM ships bz2 chunks), the camera from its camera info;
    // the folder run with the settings the bag run derived, so only the input path differs.
    let bag_out = dir.join("out_bag");
    run(&[], &paths[1], &bag_out);
    let derived = bag_out.join("camera_from_bag.yaml");
    let derived_settings = sg_geometry::RgbdCameraSettings::from_file(&derived).expect("derived");
    assert_eq!(derived_settings.camera, camera.camera);
    let folder_out = dir.join("out_folder");
    run(
        &["--config", derived.to_str().expect("utf-8 path")],
        &sequence,
        &folder_out,
    );
    let read = |d: &Path| {
        sg_dataset::read_tum_trajectory(d.join("CameraTrajectory.txt")).expect("trajectory")
    };
    let (a, b) = (read(&folder_out), read(&bag_out));
    assert_eq!(a.len(), frames, "every frame tracked");
    assert_eq!(a.timestamps(), b.timestamps());
    let largest = a
        .poses
        .iter()
        .zip(&b.poses)
        .map(|(p, q)| (p.pose.translation.vector - q.pose.translation.vector).norm())
        .fold(0.0f64, f64::max);
    eprintln!(
        "fr1_xyz {frames} frames: bz2 bag vs folder, largest position difference {largest} m"
    );
    // Identical input (checked above) and synchronous mapping: the same trajectory.
    assert!(largest < 1e-9, "{largest}");
    std::fs::remove_dir_all(&dir).ok();
}
