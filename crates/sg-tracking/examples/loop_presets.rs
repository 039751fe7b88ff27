//! Runs the tracker with relocalisation and loop closing over the five fr3-like sg-sim presets
//! (people walking or sitting, the real fr3 camera paths replayed from the shared ground truth)
//! and checks every accepted loop against the exact ground truth: a loop whose verified
//! relative pose `T_current,loop` is off by more than 5 cm or 2 degrees is a false loop.
//! Dynamic-feature rejection is off (the harder case for place recognition), or with
//! `--oracle` the ground-truth person masks drop the keypoints on people (a perfect rejector).
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --profile test -p sg-tracking --example loop_presets -- \
//!     [--step 2] [--frames N] [--thread] [--presets walking_rpy,sitting_static] [--oracle]
//! ```

use std::sync::Arc;
use std::time::Instant;

use sg_geometry::RgbdCameraSettings;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_tracking::loop_closing::LoopClosingSettings;
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::{
    DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings, TrackingState,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let step: usize = value("--step").and_then(|v| v.parse().ok()).unwrap_or(2);
    let max_frames: Option<usize> = value("--frames").and_then(|v| v.parse().ok());
    let oracle = args.iter().any(|a| a == "--oracle");
    let mode = if args.iter().any(|a| a == "--thread") {
        LocalMappingMode::Thread
    } else {
        LocalMappingMode::Synchronous
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/orb_k10_l4.sgvoc");
    let vocabulary = Arc::new(Vocabulary::load(&path).expect("vocabulary"));
    let presets: Vec<Preset> = match value("--presets") {
        Some(list) => list
            .split(',')
            .map(|p| p.parse().expect("preset name"))
            .collect(),
        None => vec![
            Preset::WalkingXyz,
            Preset::WalkingStatic,
            Preset::WalkingRpy,
            Preset::WalkingHalfsphere,
            Preset::SittingStatic,
        ],
    };
    println!("| preset | frames | tracked | keyframes | loops | false loops | worst loop error |");
    println!("|---|---|---|---|---|---|---|");
    let mut total_false = 0;
    for preset in presets {
        let t = Instant::now();
        let options = SimOptions {
            frames: max_frames,
            seed: 1,
            ..SimOptions::new(preset)
        }
        .with_shared_dir(&sg_testdata::shared_dir());
        let sim = Simulation::new(options).expect("simulation");
        let camera = RgbdCameraSettings {
            camera: *sim.camera(),
            ..RgbdCameraSettings::tum_freiburg3()
        };
        let settings = TrackerSettings {
            local_mapping: mode,
            ..TrackerSettings::default()
        };
        let mut tracker = Tracker::new(settings, &camera).expect("tracker");
        tracker.enable_relocalisation(vocabulary.clone(), RelocalisationSettings::default());
        tracker
            .enable_loop_closing(LoopClosingSettings::default())
            .expect("loop closing");
        let mut groundtruth = std::collections::BTreeMap::new();
        let mut loop_info = Vec::new();
        let (mut frames, mut tracked) = (0, 0);
        for index in (0..sim.len()).step_by(step) {
            let frame = sim.frame(index);
            let grey = GrayImage::from_interleaved_rgb(
                frame.rgb.width(),
                frame.rgb.height(),
                frame.rgb.as_raw(),
                true,
            )
            .expect("grey");
            let depth = DepthImage::new(
                frame.depth.width(),
                frame.depth.height(),
                frame.depth.into_raw(),
            )
            .expect("depth");
            groundtruth.insert(frame.timestamp.to_bits(), frame.world_from_camera);
            let report = if oracle {
                // Oracle rejection: keypoints where a person is the nearest surface are dropped.
                let mut features = tracker.extract(&grey).expect("ORB");
                let keep: Vec<bool> = features
                    .keypoints
                    .iter()
                    .map(|kp| {
                        let (x, y) = (kp.x.round().max(0.0) as u32, kp.y.round().max(0.0) as u32);
                        frame
                            .dynamic_mask
                            .get_pixel_checked(x, y)
                            .is_none_or(|p| p.0[0] == 0)
                    })
                    .collect();
                features.retain_flagged(&keep);
                tracker
                    .track_features(features, &depth, frame.timestamp)
                    .expect("tracking")
            } else {
                tracker
                    .track_rgbd(&grey, &depth, frame.timestamp)
                    .expect("tracking")
            };
            frames += 1;
            tracked += usize::from(report.state == TrackingState::Ok);
            while loop_info.len() < tracker.loop_closures().len() {
                let closure = tracker.loop_closures()[loop_info.len()].clone();
                let map = tracker.map();
                let map = map.read();
                let info = map
                    .keyframe(closure.current)
                    .zip(map.keyframe(closure.loop_keyframe))
                    .map(|(c, l)| (c.timestamp, l.timestamp, l.camera_from_world));
                loop_info.push((closure, info));
            }
        }
        let mut false_loops = 0;
        let mut worst: (f64, f64) = (0.0, 0.0);
        for (closure, info) in &loop_info {
            let Some((tc, tl, loop_pose)) = info else {
                false_loops += 1;
                continue;
            };
            let (Some(gc), Some(gl)) = (
                groundtruth.get(&tc.to_bits()),
                groundtruth.get(&tl.to_bits()),
            ) else {
                false_loops += 1;
                continue;
            };
            let truth = gc.inverse() * gl;
            let estimated = closure.current_camera_from_world * loop_pose.inverse();
            let error = truth.inverse() * estimated;
            let (et, er) = (
                error.translation.vector.norm(),
                error.rotation.angle().to_degrees(),
            );
            worst = (worst.0.max(et), worst.1.max(er));
            if et > 0.05 || er > 2.0 {
                false_loops += 1;
            }
            let change = closure.current_camera_from_world_before.inverse()
                * closure.current_camera_from_world;
            eprintln!(
                "  {preset}: loop {} <-> {} ({} matches): error {et:.3} m {er:.2} deg; correction {:.3} m {:.2} deg",
                closure.current,
                closure.loop_keyframe,
                closure.matches,
                (closure.current_camera_from_world_before.inverse().translation.vector
                    - closure.current_camera_from_world.inverse().translation.vector)
                    .norm(),
                change.rotation.angle().to_degrees()
            );
        }
        total_false += false_loops;
        println!(
            "| {preset} | {frames} | {tracked} | {} | {} | {false_loops} | {:.3} m / {:.2} deg | ({:.0} s)",
            tracker.map().read().keyframe_count(),
            loop_info.len(),
            worst.0,
            worst.1,
            t.elapsed().as_secs_f64()
        );
    }
    println!("false loops in total: {total_false}");
}
