//! The whole System (`sg` rejection, the sequence's person boxes degraded like a real detector:
//! 10% missed, 5 px jitter; relocalisation and loop closing on, as `sg-slam run` runs) over
//! the five fr3-like sg-sim presets at full length, checking every loop it accepts against
//! the simulator's exact ground truth: a loop whose verified relative pose `T_current,loop`
//! is off by more than 5 cm or 2 degrees is a false loop.
//!
//! ```text
//! cargo run --release --example loop_presets_system -- [--frames N] [--presets walking_rpy,...]
//! ```

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use nalgebra::Isometry3;
use sg_dataset::Annotations;
use sg_detect::{AnnotationDetector, ClassTable};
use sg_geometry::RgbdCameraSettings;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_slam::system::{System, SystemSettings};
use sg_tracking::rejection::degrade::{DegradeSettings, DegradedDetector};
use sg_tracking::TrackingState;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let max_frames: Option<usize> = value("--frames").and_then(|v| v.parse().ok());
    let presets: Vec<Preset> = match value("--presets") {
        Some(list) => list
            .split(',')
            .map(|p| p.parse().map_err(|e| anyhow::anyhow!("{p}: {e}")))
            .collect::<anyhow::Result<_>>()?,
        None => vec![
            Preset::WalkingXyz,
            Preset::WalkingStatic,
            Preset::WalkingRpy,
            Preset::WalkingHalfsphere,
            Preset::SittingStatic,
        ],
    };
    println!("| preset | frames | tracked | keyframes | loops | false loops | worst loop error | ATE (m) |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut total_false = 0;
    for preset in presets {
        let t = Instant::now();
        let options = SimOptions {
            frames: max_frames,
            seed: 1,
            ..SimOptions::new(preset)
        }
        .with_shared_dir(&sg_testdata::shared_dir());
        let sim = Simulation::new(options)?;
        let camera = RgbdCameraSettings {
            camera: *sim.camera(),
            ..RgbdCameraSettings::tum_freiburg3()
        };
        let frames: Vec<_> = (0..sim.len()).map(|i| sim.frame(i)).collect();
        let mut annotations = Annotations::new(camera.camera.width, camera.camera.height);
        for frame in &frames {
            annotations.insert(frame.timestamp, frame.detections.clone())?;
        }
        let detector = DegradedDetector::new(
            AnnotationDetector::new(annotations, ClassTable::voc())?,
            DegradeSettings::default(),
        );
        let mut system = System::new(SystemSettings::new(camera), Some(Box::new(detector)))?;
        let groundtruth: BTreeMap<u64, Isometry3<f64>> = frames
            .iter()
            .map(|f| (f.timestamp.to_bits(), f.world_from_camera))
            .collect();
        let mut loop_info = Vec::new();
        let mut tracked = 0;
        for frame in &frames {
            let record = system.track(
                frame.index as u64,
                frame.timestamp,
                Arc::new(frame.rgb.clone()),
                frame.depth.as_raw().clone(),
            )?;
            tracked += usize::from(record.report.state == TrackingState::Ok);
            let tracker = system.tracker();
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
        let keyframes = system.tracker().map().read().keyframe_count();
        let out = sg_testdata::scratch_dir(&format!("loop-presets-system-{preset}"));
        let gt = sg_geometry::trajectory::Trajectory::new(
            frames
                .iter()
                .map(|f| sg_geometry::trajectory::StampedPose {
                    timestamp: f.timestamp,
                    pose: f.world_from_camera,
                })
                .collect(),
        );
        drop(frames);
        let summary = system.shutdown(&out, Some(&gt), None)?;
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
            eprintln!(
                "  {preset}: loop {} <-> {} ({} matches): error {et:.3} m {er:.2} deg",
                closure.current, closure.loop_keyframe, closure.matches
            );
        }
        total_false += false_loops;
        println!(
            "| {preset} | {} | {tracked} | {keyframes} | {} | {false_loops} | {:.3} m / {:.2} deg | {} | ({:.0} s)",
            summary.frames,
            loop_info.len(),
            worst.0,
            worst.1,
            summary.ate_rmse.map_or("n/a".into(), |a| format!("{a:.4}")),
            t.elapsed().as_secs_f64()
        );
        let _ = std::fs::remove_dir_all(&out);
    }
    println!("false loops in total: {total_false}");
    Ok(())
}
