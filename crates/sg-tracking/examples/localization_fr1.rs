//! Map save/load and localisation-only tracking on the full TUM fr1/xyz sequence:
//! a mapping run, the map saved (size, time), loaded (time), a localisation-only run against
//! it (frames tracked, ATE next to the mapping run's) and a check that the map is unchanged.
//!
//! ```text
//! cargo run --release -p sg-tracking --example localization_fr1 -- [--frames N] [--sync]
//! ```
//! `--sync` maps with synchronous local mapping (deterministic) instead of the thread.

use std::collections::BTreeMap;
use std::time::Instant;

use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::persist;
use sg_tracking::{LocalMappingMode, Tracker, TrackerSettings, TrackingState};

#[path = "../tests/common/fr1.rs"]
mod fr1;
use fr1::{ate, images};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames_arg = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse::<usize>().ok());
    let sync = args.iter().any(|a| a == "--sync");
    let camera = RgbdCameraSettings::tum_freiburg1();
    let dir = sg_testdata::require("data/tum/fr1_xyz");
    let sequence = TumSequence::open_with_settings(dir, &camera).expect("fr1_xyz opens");
    let frames = frames_arg.map_or(sequence.len(), |n| n.min(sequence.len()));
    let loaded: Vec<_> = (0..frames).map(|i| images(&sequence, i)).collect();

    let settings = TrackerSettings {
        local_mapping: if sync {
            LocalMappingMode::Synchronous
        } else {
            LocalMappingMode::Thread
        },
        ..TrackerSettings::default()
    };
    let mut tracker = Tracker::new(settings, &camera).expect("tracker");
    let start = Instant::now();
    let mut mapped = 0;
    for (grey, depth, t) in &loaded {
        if tracker.track_rgbd(grey, depth, *t).expect("tracks").state == TrackingState::Ok {
            mapped += 1;
        }
    }
    let mapping_ate = ate(&sequence, tracker.camera_trajectory());
    let mapping_s = start.elapsed().as_secs_f64();
    let map = tracker.map().read().clone();
    drop(tracker);

    let path = sg_testdata::scratch_dir("localization_fr1").join("fr1_xyz.sgmap");
    let t = Instant::now();
    let bytes = persist::save(&path, &map, &BTreeMap::new()).expect("saves");
    let save_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let file = persist::load(&path).expect("loads");
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    assert!(file.map == map, "round trip differs");

    let mut tracker = Tracker::new(TrackerSettings::default(), &camera).expect("tracker");
    tracker.load_map(file.map).expect("map fits");
    tracker.set_localization_only(true);
    let start = Instant::now();
    let mut lost = Vec::new();
    for (k, (grey, depth, t)) in loaded.iter().enumerate() {
        if tracker.track_rgbd(grey, depth, *t).expect("tracks").state != TrackingState::Ok {
            lost.push(k);
        }
    }
    let localization_s = start.elapsed().as_secs_f64();
    let localization_ate = ate(&sequence, tracker.camera_trajectory());
    let unchanged = *tracker.map().read() == map;
    std::fs::remove_file(&path).ok();

    println!(
        "fr1_xyz, {frames} frames, mapping with {} local mapping",
        if sync { "synchronous" } else { "threaded" }
    );
    println!(
        "  map: {} keyframes, {} map points; file {bytes} bytes ({:.2} MiB); save {save_ms:.1} ms, load {load_ms:.1} ms",
        map.keyframe_count(),
        map.map_point_count(),
        bytes as f64 / (1024.0 * 1024.0)
    );
    println!("  mapping run:           tracked {mapped}/{frames}, ATE RMSE {mapping_ate:.5} m, {mapping_s:.1} s");
    println!(
        "  localisation-only run: tracked {}/{frames}, ATE RMSE {localization_ate:.5} m, {localization_s:.1} s, lost {lost:?}",
        frames - lost.len()
    );
    println!("  map unchanged after the localisation-only run: {unchanged}");
}
