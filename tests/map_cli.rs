//! `sg-slam run --save-map FILE` and `sg-slam run --load-map FILE --localization-only` on a
//! short sg-sim sequence: the map file holds the tracking map, the octree, the objects and
//! the cloud exactly as the run wrote them to its own outputs; a localisation-only run tracks
//! every frame, makes no keyframe and leaves every part of the map bit-identical (the map it
//! saves again is the same file); corrupt or foreign map files are refused with a clear
//! message and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use sg_sim::Preset;
use sg_slam::system::map_file;

const FRAMES: usize = 60;

#[path = "common/sim_sequence.rs"]
mod sim_sequence;

/// One short walking_xyz sequence shared by the tests of this file.
fn sequence() -> &'static Path {
    sim_sequence::sim_sequence("map-cli", Preset::WalkingXyz, FRAMES, 11)
}

fn sg_slam_run(out: &Path, extra: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sg-slam"))
        .args(["run", "--no-progress", "--detector", "annotations"])
        .arg("--dataset")
        .arg(sequence())
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("sg-slam starts")
}

fn summary(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary"))
        .expect("summary parses")
}

/// The mapping run, once: its directory and map file.
fn mapping_run() -> &'static (PathBuf, PathBuf) {
    static RUN: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = sg_testdata::scratch_dir("map-cli-mapping");
        let run = dir.join("run");
        let map = dir.join("map.sgmap");
        let out = sg_slam_run(&run, &["--save-map".as_ref(), map.as_os_str()]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("map saved to"));
        (run, map)
    })
}

#[test]
fn saved_map_holds_the_runs_maps_exactly() {
    let (run, map) = mapping_run();
    let s = summary(run);
    let size = std::fs::metadata(map).unwrap().len();
    assert_eq!(s["map_file"]["saved_bytes"].as_u64(), Some(size));
    let loaded = map_file::load(
        map,
        sg_octree::OccupancyParams::default(),
        sg_semantic::DatabaseConfig::default(),
    )
    .expect("the map loads");
    // Tracking map: every keyframe of the run's KeyFrameTrajectory.txt, same poses.
    let keyframes = sg_dataset::read_tum_trajectory(run.join("KeyFrameTrajectory.txt")).unwrap();
    assert_eq!(loaded.map.keyframe_count(), keyframes.len());
    assert!(loaded.map.map_point_count() > 500);
    for (kf, written) in loaded.map.keyframes().zip(&keyframes.poses) {
        assert!((kf.timestamp - written.timestamp).abs() < 1e-6);
        let d =
            (kf.world_from_camera().translation.vector - written.pose.translation.vector).norm();
        assert!(d < 1e-5, "keyframe {} moved {d} m", kf.id);
    }
    // Octree: the same tree as the run's octomap.bt.
    let tree = loaded.octree.expect("octree section");
    assert_eq!(
        tree.to_bt_bytes(),
        std::fs::read(run.join("octomap.bt")).unwrap()
    );
    // Objects: the same database as objects.json.
    let objects = loaded.objects.expect("objects section");
    assert!(!objects.is_empty(), "the simulated scene has objects");
    assert_eq!(
        objects.to_json(),
        std::fs::read_to_string(run.join("objects.json")).unwrap()
    );
    // Cloud: the same points and colours as cloud.ply.
    let cloud = loaded.cloud.expect("cloud section");
    let written = sg_pointcloud::read_ply(run.join("cloud.ply")).unwrap();
    assert_eq!(cloud.points(), written.points());
    assert_eq!(cloud.len(), s["cloud_points"].as_u64().unwrap() as usize);
}

#[test]
fn localization_only_run_tracks_every_frame_and_leaves_the_map_unchanged() {
    let (mapping, map) = mapping_run();
    let dir = sg_testdata::scratch_dir("map-cli-localization");
    let run = dir.join("run");
    let again = dir.join("again.sgmap");
    let out = sg_slam_run(
        &run,
        &[
            "--load-map".as_ref(),
            map.as_os_str(),
            "--localization-only".as_ref(),
            "--save-map".as_ref(),
            again.as_os_str(),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("localisation only"), "{stdout}");
    let s = summary(&run);
    assert_eq!(s["frames"].as_u64(), Some(FRAMES as u64));
    assert_eq!(
        s["tracked"].as_u64(),
        Some(FRAMES as u64),
        "every frame tracked"
    );
    assert_eq!(s["keyframes"].as_u64(), Some(0));
    assert_eq!(s["map_file"]["localization_only"], true);
    // The whole map (tracking map, octree, objects, cloud) saved again is the same file.
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(map).unwrap());
    // And the run's outputs are the loaded maps.
    for name in ["octomap.bt", "objects.json", "cloud.ply"] {
        assert_eq!(
            std::fs::read(run.join(name)).unwrap(),
            std::fs::read(mapping.join(name)).unwrap(),
            "{name}"
        );
    }
    let ate = |r: &Path| summary(r)["ate_rmse"].as_f64().expect("ate");
    println!(
        "sim walking_xyz {FRAMES} frames: mapping ATE {:.4} m, localisation-only ATE {:.4} m",
        ate(mapping),
        ate(&run)
    );
}

#[test]
fn bad_map_files_are_refused_clearly() {
    let (_, map) = mapping_run();
    let dir = sg_testdata::scratch_dir("map-cli-bad");
    let bytes = std::fs::read(map).unwrap();
    let mut flipped = bytes.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x10;
    let mut other_version = bytes.clone();
    other_version[8] = 2;
    let cases: [(&str, Vec<u8>, &str); 4] = [
        ("flipped.sgmap", flipped, "corrupt"),
        (
            "truncated.sgmap",
            bytes[..bytes.len() - 100].to_vec(),
            "truncated",
        ),
        ("version.sgmap", other_version, "version 2"),
        (
            "foreign.sgmap",
            b"# not a map\n".to_vec(),
            "not an sg-slam map file",
        ),
    ];
    for (name, content, message) in cases {
        let path = dir.join(name);
        std::fs::write(&path, content).unwrap();
        let out = sg_slam_run(
            &dir.join("run"),
            &[
                "--load-map".as_ref(),
                path.as_os_str(),
                "--localization-only".as_ref(),
            ],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} accepted");
        assert!(stderr.contains(message), "{name}: {stderr}");
        assert!(
            stderr.contains(name),
            "{name}: the message names the file: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    }
    // Localisation only needs a map.
    let out = sg_slam_run(&dir.join("run"), &["--localization-only".as_ref()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--load-map"));
}

/// Without `--localization-only` a loaded map is continued: its first frame is localised in
/// it, every frame is tracked and the extended map is saved and loads again.
#[test]
fn a_loaded_map_can_be_extended() {
    let (_, map) = mapping_run();
    let dir = sg_testdata::scratch_dir("map-cli-continue");
    let run = dir.join("run");
    let extended = dir.join("extended.sgmap");
    let out = sg_slam_run(
        &run,
        &[
            "--load-map".as_ref(),
            map.as_os_str(),
            "--save-map".as_ref(),
            extended.as_os_str(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&run);
    assert_eq!(
        s["tracked"].as_u64(),
        Some(FRAMES as u64),
        "every frame tracked"
    );
    assert_eq!(s["map_file"]["localization_only"], false);
    let loaded = map_file::load(
        &extended,
        sg_octree::OccupancyParams::default(),
        sg_semantic::DatabaseConfig::default(),
    )
    .expect("the extended map loads");
    let original = map_file::load(
        map,
        sg_octree::OccupancyParams::default(),
        sg_semantic::DatabaseConfig::default(),
    )
    .expect("the map loads");
    // Ids continue from the loaded map's counters.
    assert!(loaded.map.next_keyframe_id() >= original.map.next_keyframe_id());
    assert!(loaded.octree.is_some() && loaded.objects.is_some() && loaded.cloud.is_some());
}
