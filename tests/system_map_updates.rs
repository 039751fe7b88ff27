//! The system's live map outputs ([`System::subscribe_map_updates`]), what a ROS node
//! publishes while the run goes on, against the simulator's truth on an sg-sim walking_xyz
//! sequence: every keyframe's cloud arrives with the people masked out (checked against the
//! rendered person masks), and the snapshots taken every few keyframes hold an octree that
//! agrees with the true geometry, a grid, and objects that are true objects.
//!
//! [`System::subscribe_map_updates`]: sg_slam::system::System::subscribe_map_updates

use sg_detect::AnnotationDetector;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_slam::system::{self, MapUpdate};

#[path = "common/octree_truth.rs"]
mod octree_truth;
use octree_truth::octree_agreement;

const FRAMES: usize = 90;
const SNAPSHOT_EVERY: u64 = 3;

#[test]
fn live_keyframe_clouds_are_masked_and_snapshots_follow_the_map() {
    let root = sg_testdata::scratch_dir("system-map-updates");
    let sequence_dir = root.join("sequence");
    let run_dir = root.join("run");
    let options = SimOptions {
        frames: Some(FRAMES),
        seed: 5,
        ..SimOptions::new(Preset::WalkingXyz)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    let sim = Simulation::new(options).expect("simulation");
    sim.write(&sequence_dir).expect("sequence written");
    let detector =
        AnnotationDetector::open(&sequence_dir.join("annotations.json")).expect("annotations");
    // Unbounded: the test keeps every update (a live node uses a bounded channel).
    let (sender, updates) = crossbeam_channel::unbounded();
    let summary = system::run_sequence(
        &sequence_dir,
        &run_dir,
        system::RunOptions {
            detector: Some(Box::new(detector)),
            map_updates: Some((sender, SNAPSHOT_EVERY)),
            ..system::RunOptions::default()
        },
    )
    .expect("system runs");
    let updates: Vec<MapUpdate> = updates.try_iter().collect();
    let keyframe_clouds: Vec<_> = updates
        .iter()
        .filter_map(|u| match u {
            MapUpdate::KeyframeCloud(k) => Some(k.clone()),
            MapUpdate::Snapshot(_) => None,
        })
        .collect();
    let snapshots: Vec<_> = updates
        .iter()
        .filter_map(|u| match u {
            MapUpdate::Snapshot(s) => Some(s.clone()),
            MapUpdate::KeyframeCloud(_) => None,
        })
        .collect();
    println!(
        "{} keyframes mapped, {} keyframe clouds, {} snapshots",
        summary.keyframes,
        keyframe_clouds.len(),
        snapshots.len()
    );
    // One cloud per keyframe the mapping thread received, in order; a snapshot every
    // SNAPSHOT_EVERY of them.
    assert_eq!(keyframe_clouds.len() as u64, summary.keyframes);
    assert!(keyframe_clouds.len() >= 6, "{}", keyframe_clouds.len());
    assert!(keyframe_clouds
        .windows(2)
        .all(|w| w[0].frame_id < w[1].frame_id));
    let expected: Vec<u64> = (1..=summary.keyframes / SNAPSHOT_EVERY)
        .map(|k| k * SNAPSHOT_EVERY)
        .collect();
    let got: Vec<u64> = snapshots.iter().map(|s| s.keyframes).collect();
    assert_eq!(got, expected);

    // The people are masked out of every keyframe cloud: its points, seen from the keyframe's
    // pose, fall on the rendered person mask of that frame for at most 1% of them, while the
    // frames' valid depth shows people at a clearly larger share.
    let camera = *sim.camera();
    let (mut on_person, mut points, mut person_pixels, mut depth_pixels) = (0, 0, 0, 0);
    for keyframe in &keyframe_clouds {
        let frame = sim.frame(keyframe.frame_id as usize);
        let camera_from_world = keyframe.world_from_camera.inverse();
        for p in keyframe.cloud.points() {
            let world = nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let Some(pixel) = camera.project_undistorted(&(camera_from_world * world)) else {
                continue;
            };
            let (u, v) = (pixel.x.round(), pixel.y.round());
            if u < 0.0 || v < 0.0 || u >= f64::from(camera.width) || v >= f64::from(camera.height) {
                continue;
            }
            points += 1;
            on_person += usize::from(frame.dynamic_mask.get_pixel(u as u32, v as u32)[0] > 0);
        }
        for (i, &z) in frame.depth_metres.iter().enumerate() {
            if z > 0.0 && z.is_finite() {
                depth_pixels += 1;
                person_pixels += usize::from(frame.dynamic_mask.as_raw()[i] > 0);
            }
        }
    }
    let cloud_share = on_person as f64 / points.max(1) as f64;
    let image_share = person_pixels as f64 / depth_pixels.max(1) as f64;
    println!(
        "keyframe clouds: {on_person} of {points} points on a person ({cloud_share:.4}); \
         people in the keyframes' depth: {image_share:.4}"
    );
    assert!(points > 10_000, "{points}");
    assert!(
        image_share >= 0.03,
        "too few people in view to test: {image_share}"
    );
    assert!(cloud_share <= 0.01, "{cloud_share}");

    // The last snapshot: an octree on the true surfaces, a grid, and true objects only.
    let last = snapshots.last().expect("a snapshot");
    let frames: Vec<_> = (0..FRAMES).step_by(15).map(|i| sim.frame(i)).collect();
    let frames: Vec<&sg_sim::SimFrame> = frames.iter().collect();
    let (agree, observed) = octree_agreement(&last.octree, &frames, &camera);
    let fraction = agree as f64 / observed.max(1) as f64;
    println!(
        "last snapshot ({} keyframes): octree {agree} / {observed} agree; {} cloud points; \
         {} objects",
        last.keyframes,
        last.cloud.len(),
        last.objects.len()
    );
    assert!(observed > 1000, "{observed}");
    assert!(fraction >= 0.95, "{fraction}");
    let grid = last.grid.as_ref().expect("a grid");
    assert!(grid.cells.iter().any(|&c| c > 50), "no occupied grid cell");
    // The snapshots grow with the map (no loop here: nothing moves back).
    assert_eq!(last.corrections, 0);
    assert!(snapshots
        .windows(2)
        .all(|w| w[0].cloud.len() <= w[1].cloud.len()));
    assert!(snapshots[0].cloud.len() < last.cloud.len());
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(sequence_dir.join("objects.json")).expect("gt objects"),
    )
    .expect("gt json");
    let truth = system::groundtruth_object_list(&truth);
    let matched = system::match_objects(&last.objects, &truth, 0.5);
    println!("last snapshot objects: {matched:?}");
    assert!(matched.found >= 1, "{matched:?}");
    assert!(last.objects.iter().all(|o| o.class != "person"));
    std::fs::remove_dir_all(&root).ok();
}
