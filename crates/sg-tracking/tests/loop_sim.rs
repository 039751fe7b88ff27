//! Loop closing on an sg-sim loop trajectory with exact ground truth: the camera circles the
//! furnished room (radius 1.59 m, a 10 m path in 10 s, looking at the circle's centre, pitched
//! 10° down, Kinect-v1 depth noise), returns to its start and goes on for 5% of a lap. The
//! trajectory is an ordinary TUM ground-truth file that sg-sim replays (`static` preset: no
//! people; the file's first pose is the preset's start, so the replay is exact).
//!
//! Checked: a loop is closed, its verified relative pose agrees with the ground truth, and the
//! end-point drift (the pose error of the frame back at the start, no alignment: both
//! trajectories start at the identity) is at least halved compared with the same run without
//! loop closing. Local mapping runs synchronously (deterministic).

use std::sync::Arc;

use nalgebra::Isometry3;
use sg_geometry::RgbdCameraSettings;
use sg_sim::{DepthNoise, Preset, RoomLoop, SimOptions, Simulation};
use sg_tracking::loop_closing::LoopClosingSettings;
use sg_tracking::place::{RelocalisationSettings, Vocabulary};
use sg_tracking::{DepthImage, GrayImage, LocalMappingMode, Tracker, TrackerSettings};

const LAP_SECONDS: f64 = 10.0;
const RADIUS: f64 = 1.59;
const EXTRA: f64 = 0.05;
const STEP: usize = 2;

fn vocabulary() -> Arc<Vocabulary> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/orb_k10_l4.sgvoc");
    Arc::new(Vocabulary::load(&path).expect("the project's vocabulary loads"))
}

struct Rendered {
    frames: Vec<(GrayImage, DepthImage, f64)>,
    groundtruth: Vec<Isometry3<f64>>,
    camera: RgbdCameraSettings,
}

fn render() -> Rendered {
    let dir = sg_testdata::scratch_dir("loop_sim");
    RoomLoop {
        radius: RADIUS,
        lap_seconds: LAP_SECONDS,
        extra_laps: EXTRA,
        ..RoomLoop::default()
    }
    .write_groundtruth(&dir, Preset::Static)
    .expect("loop ground truth written");
    let frames = (30.0 * LAP_SECONDS * (1.0 + EXTRA)) as usize;
    let mut options = SimOptions {
        frames: Some(frames),
        seed: 5,
        depth_noise: Some(DepthNoise::kinect(5)),
        ..SimOptions::new(Preset::Static)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    options.groundtruth_dir = Some(dir.clone());
    let sim = Simulation::new(options).expect("simulation");
    assert!(matches!(
        sim.trajectory_source(),
        sg_sim::TrajectorySource::Replayed(_)
    ));
    let camera = RgbdCameraSettings {
        camera: *sim.camera(),
        ..RgbdCameraSettings::tum_freiburg3()
    };
    let mut out = Vec::new();
    let mut groundtruth = Vec::new();
    // Every second frame of the 30 fps replay: 15 fps, 6.7 cm and 2.4 degrees between frames.
    for index in (0..sim.len()).step_by(STEP) {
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
        out.push((grey, depth, frame.timestamp));
        groundtruth.push(frame.world_from_camera);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Rendered {
        frames: out,
        groundtruth,
        camera,
    }
}

struct Run {
    global_bas: usize,
    trajectory: Vec<(f64, Isometry3<f64>)>,
    closures: Vec<sg_tracking::loop_closing::LoopClosure>,
    /// Per closure: the loop keyframe's pose right after it, and the frame times of the two
    /// keyframes.
    loop_keyframes: Vec<(Isometry3<f64>, f64, f64)>,
}

/// How a run closes loops.
#[derive(Clone, Copy, PartialEq)]
enum Loops {
    Off,
    /// Essential graph only.
    EssentialGraph,
    /// Essential graph, then the global BA.
    GlobalBa,
}

fn run(rendered: &Rendered, loops: Loops) -> Run {
    let settings = TrackerSettings {
        local_mapping: LocalMappingMode::Synchronous,
        ..TrackerSettings::default()
    };
    let mut tracker = Tracker::new(settings, &rendered.camera).expect("tracker");
    tracker.enable_relocalisation(vocabulary(), RelocalisationSettings::default());
    if loops != Loops::Off {
        tracker
            .enable_loop_closing(LoopClosingSettings {
                global_bundle_adjustment: loops == Loops::GlobalBa,
                ..LoopClosingSettings::default()
            })
            .expect("loop closing");
    }
    let mut loop_keyframes = Vec::new();
    let mut seen = 0;
    for (grey, depth, t) in &rendered.frames {
        tracker.track_rgbd(grey, depth, *t).expect("tracking runs");
        // The loop keyframe's pose right after a closure (it is the essential graph's fixed
        // vertex; a global BA may refine it later).
        while seen < tracker.loop_closures().len() {
            let closure = &tracker.loop_closures()[seen];
            let map = tracker.map();
            let map = map.read();
            let current = map.keyframe(closure.current).expect("current keyframe");
            let other = map.keyframe(closure.loop_keyframe).expect("loop keyframe");
            let loop_pose = closure
                .corrections
                .iter()
                .find(|c| c.keyframe == closure.loop_keyframe)
                .expect("the loop keyframe's correction")
                .world_from_camera_after
                .inverse();
            loop_keyframes.push((loop_pose, current.timestamp, other.timestamp));
            seen += 1;
        }
    }
    Run {
        global_bas: tracker.global_bundle_adjustments(),
        trajectory: tracker.camera_trajectory(),
        closures: tracker.loop_closures().to_vec(),
        loop_keyframes,
    }
}

fn pose_at(run: &Run, t: f64) -> Option<Isometry3<f64>> {
    run.trajectory
        .iter()
        .find(|(s, _)| (s - t).abs() < 1e-6)
        .map(|(_, p)| *p)
}

#[test]
fn loop_closing_halves_end_point_drift_on_a_sim_loop() {
    let start = std::time::Instant::now();
    let rendered = render();
    println!(
        "rendered {} frames in {:.1} s",
        rendered.frames.len(),
        start.elapsed().as_secs_f64()
    );
    let end = (30.0 * LAP_SECONDS) as usize / STEP;
    let t_end = rendered.frames[end].2;
    let truth_end = rendered.groundtruth[end];
    // The replay maps the file onto the scene exactly: back at the start after one lap.
    assert!(truth_end.translation.vector.norm() < 1e-3);

    let open = run(&rendered, Loops::Off);
    let t = std::time::Instant::now();
    let closed = run(&rendered, Loops::GlobalBa);
    println!(
        "tracked with loop closing in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert!(open.closures.is_empty());
    let graph_only = run(&rendered, Loops::EssentialGraph);
    assert_eq!(graph_only.global_bas, 0);
    assert!(closed.global_bas >= 1, "a global BA ran after the loop");
    // The whole trajectory against the ground truth (no alignment: both start at the
    // identity): the global BA refines what the essential graph left.
    let rmse = |r: &Run| {
        let errors: Vec<f64> = rendered
            .frames
            .iter()
            .zip(&rendered.groundtruth)
            .filter_map(|((_, _, t), truth)| {
                pose_at(r, *t)
                    .map(|p| (p.translation.vector - truth.translation.vector).norm_squared())
            })
            .collect();
        (errors.iter().sum::<f64>() / errors.len() as f64).sqrt()
    };
    let (rmse_open, rmse_graph, rmse_ba) = (rmse(&open), rmse(&graph_only), rmse(&closed));
    println!(
        "trajectory error rmse (no alignment): no loop closing {rmse_open:.4} m, essential graph {rmse_graph:.4} m, \
         + global BA {rmse_ba:.4} m"
    );
    assert!(rmse_graph < rmse_open, "{rmse_graph} vs {rmse_open}");
    assert!(rmse_ba <= rmse_graph, "{rmse_ba} vs {rmse_graph}");
    let drift = |r: &Run| {
        let p = pose_at(r, t_end).expect("end frame tracked");
        (p.translation.vector - truth_end.translation.vector).norm()
    };
    let (before, after) = (drift(&open), drift(&closed));
    let frame_of = |t: f64| {
        rendered
            .frames
            .iter()
            .position(|f| (f.2 - t).abs() < 1e-6)
            .expect("keyframe time")
    };
    for (closure, (loop_pose, t_current, t_loop)) in
        closed.closures.iter().zip(&closed.loop_keyframes)
    {
        let (i, j) = (frame_of(*t_current), frame_of(*t_loop));
        let truth = rendered.groundtruth[i].inverse() * rendered.groundtruth[j];
        let estimated = closure.current_camera_from_world * loop_pose.inverse();
        let error = truth.inverse() * estimated;
        println!(
            "loop {} (frame {i}) <-> {} (frame {j}): {} matches, {} fused; relative pose error {:.3} m {:.2} deg",
            closure.current,
            closure.loop_keyframe,
            closure.matches,
            closure.fused_points,
            error.translation.vector.norm(),
            error.rotation.angle().to_degrees()
        );
        assert!(error.translation.vector.norm() < 0.05);
        assert!(error.rotation.angle() < 2f64.to_radians());
    }
    println!(
        "sim loop ({} frames): end-point drift without loop closing {before:.4} m, with {after:.4} m ({} loop(s))",
        rendered.frames.len(),
        closed.closures.len()
    );
    assert!(!closed.closures.is_empty(), "a loop is closed");
    assert!(after <= 0.5 * before, "drift {after} vs {before}");
}
