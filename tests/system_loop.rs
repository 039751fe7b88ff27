//! Loop closing in the whole System, against the simulator's exact ground truth: the camera
//! circles the furnished room ([`RoomLoop`]: a 10 m lap in 10 s, Kinect-v1 depth noise, no
//! people) and comes back to its start; every second frame is tracked. Run twice, with loop closing on (the default) and off:
//! - a loop is closed, a global BA follows, and the end-point drift (the frame back at the start, no alignment: both
//!   trajectories start at the identity) is at least halved;
//! - the dense cloud and the octree are corrected with the keyframes (the reference code never
//!   corrected its dense map): the cloud's points lie closer to the true surfaces than those
//!   of the run without loop closing (distance along the viewing ray to the exact rendered
//!   depth, seen from ground-truth poses), and the rebuilt octree still agrees with the true
//!   geometry;
//! - semantic mapping runs through the corrections (objects moved with their keyframes;
//!   reported against the simulator's objects).

use std::sync::Arc;

#[path = "common/octree_truth.rs"]
mod octree_truth;
use octree_truth::octree_agreement;

use nalgebra::Isometry3;
use sg_dataset::Annotations;
use sg_detect::{AnnotationDetector, ClassTable};
use sg_geometry::RgbdCameraSettings;
use sg_semantic::{DatabaseConfig, ObjectDatabase, SemanticObject};
use sg_sim::{DepthNoise, Preset, RoomLoop, SimFrame, SimOptions, Simulation};
use sg_slam::system::{match_objects, RunSummary, System, SystemSettings};

/// Every `STEP`-th frame of the 30 fps replay is tracked (15 fps: 6.7 cm and 2.4 degrees
/// between frames).
const STEP: usize = 2;
/// Every `CHECK_EVERY`-th tracked frame is a ground-truth view for the map checks.
const CHECK_EVERY: usize = 8;
/// Every `POINT_EVERY`-th cloud point is checked.
const POINT_EVERY: usize = 4;

struct Rendered {
    frames: Vec<SimFrame>,
    objects: Vec<(String, [f64; 3])>,
    camera: RgbdCameraSettings,
    lap_seconds: f64,
}

fn render() -> Rendered {
    let dir = sg_testdata::scratch_dir("system-loop-gt");
    let path = RoomLoop::default();
    path.write_groundtruth(&dir, Preset::Static)
        .expect("loop ground truth written");
    let frames = (sg_sim::sim::FPS * path.duration()) as usize;
    let mut options = SimOptions {
        frames: Some(frames),
        seed: 5,
        depth_noise: Some(DepthNoise::kinect(5)),
        ..SimOptions::new(Preset::Static)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    options.groundtruth_dir = Some(dir);
    let sim = Simulation::new(options).expect("simulation");
    assert!(matches!(
        sim.trajectory_source(),
        sg_sim::TrajectorySource::Replayed(_)
    ));
    let camera = RgbdCameraSettings {
        camera: *sim.camera(),
        ..RgbdCameraSettings::tum_freiburg3()
    };
    Rendered {
        objects: sim
            .world_objects()
            .into_iter()
            .map(|o| (o.class, o.centre))
            .collect(),
        frames: (0..sim.len()).step_by(STEP).map(|i| sim.frame(i)).collect(),
        camera,
        lap_seconds: path.lap_seconds,
    }
}

struct Run {
    objects: Vec<SemanticObject>,
    summary: RunSummary,
    trajectory: Vec<(f64, Isometry3<f64>)>,
    cloud: sg_pointcloud::PointCloud,
    tree: sg_octree::OcTree,
}

fn run(rendered: &Rendered, loop_closing: bool, name: &str) -> Run {
    let mut settings = SystemSettings::new(rendered.camera);
    settings.mapping.loop_closing = loop_closing;
    let mut annotations =
        Annotations::new(rendered.camera.camera.width, rendered.camera.camera.height);
    for frame in &rendered.frames {
        annotations
            .insert(frame.timestamp, frame.visible_detections())
            .expect("annotations");
    }
    let detector = AnnotationDetector::new(annotations, ClassTable::voc()).expect("detector");
    // Objects only where loop closing moves them.
    settings.mapping.semantic = loop_closing;
    let mut system = System::new(settings, Some(Box::new(detector))).expect("system starts");
    for frame in &rendered.frames {
        system
            .track(
                frame.index as u64,
                frame.timestamp,
                Arc::new(frame.rgb.clone()),
                frame.depth.as_raw().clone(),
            )
            .expect("frame tracked");
    }
    let out = sg_testdata::scratch_dir(name);
    let summary = system.shutdown(&out, None, None).expect("outputs written");
    let trajectory = sg_dataset::read_tum_trajectory(out.join("CameraTrajectory.txt"))
        .expect("trajectory reads")
        .poses
        .iter()
        .map(|p| (p.timestamp, p.pose))
        .collect();
    let objects = ObjectDatabase::load(&out.join("objects.json"), DatabaseConfig::default())
        .expect("objects.json reads")
        .confirmed()
        .cloned()
        .collect();
    Run {
        objects,
        summary,
        trajectory,
        cloud: sg_pointcloud::read_ply(out.join("cloud.ply")).expect("cloud reads"),
        tree: sg_octree::OcTree::read_bt(out.join("octomap.bt")).expect("octree reads"),
    }
}

/// Distance (m) along the viewing ray between each cloud point and the exact rendered depth,
/// in the ground-truth view where the point is nearest its surface (points seen in no view
/// are left out); returns (median, 90th percentile, points used).
fn cloud_surface_error(
    cloud: &sg_pointcloud::PointCloud,
    views: &[&SimFrame],
    camera: &RgbdCameraSettings,
) -> (f64, f64, usize) {
    let camera = camera.camera;
    let mut errors: Vec<f64> = Vec::new();
    for p in cloud.points().iter().step_by(POINT_EVERY) {
        let world = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let mut best = f64::INFINITY;
        for view in views {
            let in_camera = view.world_from_camera.inverse() * world;
            if in_camera.z < 0.3 {
                continue;
            }
            let Some(pixel) = camera.project_undistorted(&in_camera) else {
                continue;
            };
            let (u, v) = (pixel.x.round(), pixel.y.round());
            if u < 0.0 || v < 0.0 || u >= camera.width as f64 || v >= camera.height as f64 {
                continue;
            }
            let z = view.depth_metres[(v as u32 * camera.width + u as u32) as usize] as f64;
            if z <= 0.0 {
                continue;
            }
            best = best.min((in_camera.z - z).abs());
        }
        if best.is_finite() {
            errors.push(best);
        }
    }
    errors.sort_by(f64::total_cmp);
    let at = |q: f64| errors[((errors.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), errors.len())
}

#[test]
fn a_closed_loop_corrects_trajectory_cloud_and_octree() {
    let start = std::time::Instant::now();
    let rendered = render();
    println!(
        "rendered {} frames in {:.1} s",
        rendered.frames.len(),
        start.elapsed().as_secs_f64()
    );
    let open = run(&rendered, false, "system-loop-open");
    let closed = run(&rendered, true, "system-loop-closed");
    println!(
        "open: {} loops; closed: {} loops, {} global BAs, {:.0} ms of map correction; {:.1} s",
        open.summary.loops_closed,
        closed.summary.loops_closed,
        closed.summary.global_bundle_adjustments,
        closed.summary.loop_correction_ms,
        start.elapsed().as_secs_f64()
    );
    assert_eq!(open.summary.loops_closed, 0);
    assert!(closed.summary.loops_closed >= 1, "no loop closed");
    assert!(
        closed.summary.global_bundle_adjustments >= 1,
        "no global BA after the loop"
    );
    assert!(closed.summary.tracked >= rendered.frames.len() - 2);

    // End-point drift: the frame back at the start after one lap.
    let end = rendered
        .frames
        .iter()
        .position(|f| f.timestamp - rendered.frames[0].timestamp >= rendered.lap_seconds - 1e-6)
        .expect("the sequence goes past one lap");
    let truth = rendered.frames[end].world_from_camera;
    assert!(truth.translation.vector.norm() < 1e-3, "replay is exact");
    let drift = |run: &Run| {
        let t = rendered.frames[end].timestamp;
        let (_, pose) = run
            .trajectory
            .iter()
            .find(|(s, _)| (s - t).abs() < 1e-6)
            .expect("end frame tracked");
        (pose.translation.vector - truth.translation.vector).norm()
    };
    let (drift_open, drift_closed) = (drift(&open), drift(&closed));
    println!("end-point drift: open {drift_open:.4} m, closed {drift_closed:.4} m");
    assert!(
        drift_closed <= 0.5 * drift_open,
        "drift {drift_closed} vs {drift_open}"
    );

    // The maps followed the keyframes.
    let views: Vec<&SimFrame> = rendered.frames.iter().step_by(CHECK_EVERY).collect();
    let (median_open, p90_open, n_open) =
        cloud_surface_error(&open.cloud, &views, &rendered.camera);
    let (median_closed, p90_closed, n_closed) =
        cloud_surface_error(&closed.cloud, &views, &rendered.camera);
    println!(
        "cloud to true surface: open median {median_open:.4} p90 {p90_open:.4} ({n_open} points); \
         closed median {median_closed:.4} p90 {p90_closed:.4} ({n_closed} points)"
    );
    assert!(p90_closed < p90_open, "{p90_closed} vs {p90_open}");
    let fraction = |tree| {
        let (agree, seen) = octree_agreement(tree, &views, &rendered.camera.camera);
        (agree as f64 / seen.max(1) as f64, seen)
    };
    let (agree_open, seen_open) = fraction(&open.tree);
    let (agree_closed, seen_closed) = fraction(&closed.tree);
    println!(
        "octree agreement: open {agree_open:.4} of {seen_open}, closed {agree_closed:.4} of {seen_closed}"
    );
    assert!(seen_closed > 1000);
    // The objects moved with their keyframes (the motion itself is checked exactly in
    // sg-semantic's tests/correction.rs; their accuracy is the semantic mapper's, checked in
    // tests/system_objects.rs): reported here.
    assert!(open.objects.is_empty());
    let objects = match_objects(&closed.objects, &rendered.objects, 0.5);
    println!("objects after the loop: {objects:?}");
    assert!(agree_closed >= 0.95, "{agree_closed}");
}
