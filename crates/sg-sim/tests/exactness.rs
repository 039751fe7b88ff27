//! Exactness of the simulator's ground truth against independent computations.

use std::path::Path;

use nalgebra::{Point2, Point3};
use sg_dataset::{read_tum_trajectory, Annotations, TumSequence};
use sg_geometry::RgbdCameraSettings;
use sg_sim::render::Renderer;
use sg_sim::shapes::Shape;
use sg_sim::sim::{project_box, WorldObject, DEPTH_FACTOR};
use sg_sim::{Preset, SimError, SimOptions, Simulation};

fn options(preset: Preset, frames: usize, seed: u64) -> SimOptions {
    SimOptions {
        frames: Some(frames),
        seed,
        ..SimOptions::new(preset)
    }
}

fn read_objects(dir: &Path) -> Vec<WorldObject> {
    let text = std::fs::read_to_string(dir.join("objects.json")).expect("objects.json");
    let value: serde_json::Value = serde_json::from_str(&text).expect("json");
    value["objects"]
        .as_array()
        .expect("objects array")
        .iter()
        .map(|o| {
            let v3 = |k: &str| -> [f64; 3] {
                let a = o[k].as_array().expect("array");
                [
                    a[0].as_f64().expect("f"),
                    a[1].as_f64().expect("f"),
                    a[2].as_f64().expect("f"),
                ]
            };
            let q = o["rotation_xyzw"].as_array().expect("q");
            WorldObject {
                class: o["class"].as_str().expect("class").to_string(),
                instance_id: o["instance_id"].as_u64().expect("id") as u32,
                centre: v3("centre"),
                size: v3("size"),
                rotation_xyzw: [0, 1, 2, 3].map(|i| q[i].as_f64().expect("f")),
                rotation_matrix: [[0.0; 3]; 3],
            }
        })
        .collect()
}

/// Depth of the room's walls, floor and ceiling equals the analytic ray-plane distance to
/// within the quantisation step (0.2 mm), at every pixel of a tilted, moving camera.
#[test]
fn depth_of_room_planes_is_exact() {
    let sim = Simulation::new(options(Preset::WalkingRpy, 100, 3)).expect("sim");
    let shell = sim.room().primitives[0].clone();
    let Shape::Room { half } = shell.shape else {
        panic!("first primitive is the room shell")
    };
    let camera = *sim.camera();
    let renderer = Renderer::new(camera);
    let library = sim.room().library.clone();
    for index in [0, 37, 99] {
        let scene_from_camera = sim.scene_from_camera(index);
        let frame = renderer.render(std::slice::from_ref(&shell), &library, &scene_from_camera);
        let centre = shell.centre.cast::<f64>();
        let (lo, hi) = (centre - half.cast::<f64>(), centre + half.cast::<f64>());
        let origin = scene_from_camera.translation.vector;
        let mut worst = 0.0f64;
        for v in 0..camera.height {
            for u in 0..camera.width {
                // Independent f64 ray: z = 1 in the camera, so the ray parameter is the depth.
                let ray = camera.back_project(&Point2::new(f64::from(u), f64::from(v)), 1.0);
                let d = scene_from_camera.rotation * ray.coords;
                let mut z = f64::INFINITY;
                for axis in 0..3 {
                    for bound in [lo[axis], hi[axis]] {
                        let t = (bound - origin[axis]) / d[axis];
                        if t > 0.0 && t < z {
                            let p = origin + d * t;
                            let inside = (0..3).all(|k| {
                                k == axis || (p[k] >= lo[k] - 1e-9 && p[k] <= hi[k] + 1e-9)
                            });
                            if inside {
                                z = t;
                            }
                        }
                    }
                }
                let i = (v * camera.width + u) as usize;
                let quantised = (f64::from(frame.depth[i]) * DEPTH_FACTOR).round() / DEPTH_FACTOR;
                let error = (quantised - z).abs();
                worst = worst.max(error);
            }
        }
        assert!(
            worst <= 0.5 / DEPTH_FACTOR + 2e-6,
            "frame {index}: worst depth error {worst} m"
        );
    }
}

/// Written sequences: readable by sg-dataset, 3D boxes projected with the ground truth match
/// the annotated 2D boxes, annotated boxes match the rendered silhouettes, camera.yaml reads
/// back as the freiburg3 camera.
#[test]
fn boxes_poses_and_files_agree() {
    let dir = sg_testdata::scratch_dir("sg-sim-boxes");
    let sim = Simulation::new(options(Preset::WalkingXyz, 6, 11)).expect("sim");
    sim.write(&dir).expect("write");
    let sequence = TumSequence::open(&dir).expect("sg-dataset opens the sequence");
    assert_eq!(sequence.len(), 6);
    let groundtruth = read_tum_trajectory(dir.join("groundtruth.txt")).expect("groundtruth");
    assert_eq!(groundtruth.len(), 6);
    assert!(
        groundtruth.poses[0].pose.translation.vector.norm() < 1e-12,
        "world = first camera"
    );
    let annotations = Annotations::read(dir.join("annotations.json")).expect("annotations");
    let objects = read_objects(&dir);
    assert!(objects.iter().any(|o| o.class == "diningtable"));
    let settings = RgbdCameraSettings::from_file(dir.join("camera.yaml")).expect("camera.yaml");
    assert_eq!(settings, RgbdCameraSettings::tum_freiburg3());
    let camera = *sim.camera();
    let mut checked_exact = 0;
    for (index, pose) in groundtruth.poses.iter().enumerate() {
        let frame = sim.frame(index);
        assert_eq!(frame.timestamp, pose.timestamp);
        let detections = annotations.detections_at(pose.timestamp);
        // annotations.json holds the in-memory boxes (to JSON float round-trip precision).
        assert_eq!(detections.len(), frame.detections.len());
        for (d, e) in detections.iter().zip(&frame.detections) {
            assert_eq!((&d.class, d.instance_id), (&e.class, e.instance_id));
            for (x, y) in [(d.x, e.x), (d.y, e.y), (d.w, e.w), (d.h, e.h)] {
                assert!((x - y).abs() < 1e-9, "{x} vs {y}");
            }
        }
        for d in detections {
            let id = d.instance_id.expect("instance id");
            let (x0, y0, x1, y1) = (d.x, d.y, d.x + d.w, d.y + d.h);
            if let Some(object) = objects.iter().find(|o| o.instance_id == id) {
                let Some(p) = project_box(object, &pose.pose, &camera) else {
                    continue;
                };
                // The silhouette lies inside the projected 3D box ...
                assert!(
                    x0 >= p[0].max(-0.5) - 1.0
                        && y0 >= p[1].max(-0.5) - 1.0
                        && x1 <= p[2].min(639.5) + 1.0
                        && y1 <= p[3].min(479.5) + 1.0,
                    "{} #{id} frame {index}: box {:?} outside projection {:?}",
                    d.class,
                    [x0, y0, x1, y1],
                    p
                );
                // ... and equals it for the desk, whose silhouette is its whole box.
                let inside = p[0] >= -0.5 && p[1] >= -0.5 && p[2] <= 639.5 && p[3] <= 479.5;
                if object.class == "diningtable" && inside {
                    let clipped = p;
                    for (a, b) in [x0, y0, x1, y1].iter().zip(clipped) {
                        assert!(
                            (a - b).abs() <= 1.0,
                            "desk frame {index}: {:?} vs {:?}",
                            [x0, y0, x1, y1],
                            clipped
                        );
                    }
                    checked_exact += 1;
                }
            }
            // Fully visible objects: the box matches the extent of their rendered pixels.
            // (Not at the image border: there the continuous box reaches the border, half a pixel
            // beyond the last pixel centre, which a grazing silhouette can amplify.)
            let interior = x0 > 0.0 && y0 > 0.0 && x1 < 639.0 && y1 < 479.0;
            if d.visible_fraction == Some(1.0) && interior {
                let (mut u0, mut v0, mut u1, mut v1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
                for (i, &l) in frame.instance_ids.iter().enumerate() {
                    if u32::from(l) == id {
                        let (u, v) = ((i % 640) as i64, (i / 640) as i64);
                        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
                    }
                }
                // A pixel centre within ~0.01 px of the silhouette edge may fall either way in
                // single precision: 1 px plus that margin.
                for (a, b) in [(x0, u0), (y0, v0), (x1, u1), (y1, v1)] {
                    assert!(
                        (a - b as f64).abs() <= 1.02,
                        "{} #{id} frame {index}: box {a} vs pixels {b}",
                        d.class
                    );
                }
            }
        }
    }
    assert!(checked_exact >= 1, "the desk was checked");
}

/// The dynamic mask is 255 exactly where a person's surface is nearer than the static
/// scene's, computed by rendering people and room separately.
#[test]
fn dynamic_mask_is_exactly_the_nearest_person_pixels() {
    let dir = sg_testdata::scratch_dir("sg-sim-mask");
    let sim = Simulation::new(options(Preset::WalkingStatic, 3, 5)).expect("sim");
    sim.write(&dir).expect("write");
    let renderer = Renderer::new(*sim.camera());
    // Materials do not affect geometry: the room's library is enough for depth and coverage.
    let library = sim.room().library.clone();
    let mut person_pixels = 0;
    for index in 0..3 {
        let (primitives, first_person) = sim.primitives(index);
        let pose = sim.scene_from_camera(index);
        let room = renderer.render(&primitives[..first_person], &library, &pose);
        let people = renderer.render(&primitives[first_person..], &library, &pose);
        let timestamp = sim.timestamp(index);
        let mask = image::open(dir.join(format!("masks/{timestamp:.6}.png")))
            .expect("mask")
            .to_luma8();
        for i in 0..room.depth.len() {
            let person_nearest =
                !people.empty[i] && (room.empty[i] || people.depth[i] < room.depth[i]);
            let (x, y) = ((i % 640) as u32, (i / 640) as u32);
            assert_eq!(
                mask.get_pixel(x, y)[0] == 255,
                person_nearest,
                "frame {index} pixel {x},{y}"
            );
            person_pixels += usize::from(person_nearest);
        }
    }
    assert!(
        person_pixels > 1000,
        "people are in view ({person_pixels} pixels)"
    );
    let masks_list = std::fs::read_to_string(dir.join("masks.txt")).expect("masks.txt");
    assert_eq!(
        masks_list.lines().filter(|l| !l.starts_with('#')).count(),
        3
    );
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let name = path
                    .strip_prefix(dir)
                    .expect("prefix")
                    .to_string_lossy()
                    .into_owned();
                out.push((name, std::fs::read(&path).expect("read")));
            }
        }
    }
    out.sort();
    out
}

/// Same seed, same bytes; another seed, other images.
#[test]
fn identical_seeds_give_identical_bytes() {
    let write = |name: &str, seed: u64| {
        let dir = sg_testdata::scratch_dir(name);
        let mut o = options(Preset::WalkingXyz, 2, seed);
        o.depth_noise = Some(sg_sim::DepthNoise::kinect(seed));
        Simulation::new(o).expect("sim").write(&dir).expect("write");
        files(&dir)
    };
    let a = write("sg-sim-seed-a", 42);
    let b = write("sg-sim-seed-b", 42);
    assert_eq!(a.len(), b.len());
    for ((na, da), (nb, db)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(da == db, "{na} differs between identical runs");
    }
    let c = write("sg-sim-seed-c", 43);
    let rgb = |f: &[(String, Vec<u8>)]| {
        f.iter()
            .find(|(n, _)| n.starts_with("rgb/"))
            .map(|(_, d)| d.clone())
    };
    assert_ne!(rgb(&a), rgb(&c));
}

/// Bad arguments give clear errors.
#[test]
fn bad_arguments_are_clear_errors() {
    let err = "walking_sideways"
        .parse::<Preset>()
        .expect_err("unknown preset");
    assert!(
        err.to_string().contains("walking_sideways") && err.to_string().contains("sitting_static")
    );

    // An output path below a regular file cannot be created.
    let scratch = sg_testdata::scratch_dir("sg-sim-bad");
    let file = scratch.join("a-file");
    std::fs::write(&file, b"x").expect("write");
    let sim = Simulation::new(options(Preset::Static, 1, 0)).expect("sim");
    match sim.write(&file.join("out")) {
        Err(SimError::OutputDir { path, .. }) => assert_eq!(path, file.join("out")),
        other => panic!("expected OutputDir error, got {other:?}"),
    }
    match sim.write(&file) {
        Err(SimError::OutputDir { reason, .. }) => assert!(reason.contains("not a directory")),
        other => panic!("expected OutputDir error, got {other:?}"),
    }
    // A sequence without ground truth cannot be augmented.
    let seq = scratch.join("no-gt");
    sim.write(&seq).expect("write");
    std::fs::remove_file(seq.join("groundtruth.txt")).expect("remove");
    match sg_sim::augment(
        &seq,
        &scratch.join("aug"),
        &sg_sim::AugmentOptions::default(),
    ) {
        Err(SimError::AugmentSource { reason, .. }) => {
            assert!(reason.contains("groundtruth"), "{reason}")
        }
        other => panic!("expected AugmentSource error, got {other:?}"),
    }
    assert!(
        Simulation::new(options(Preset::Static, 0, 0)).is_err(),
        "zero frames"
    );
}

/// Objects are placed in the first camera's frame consistently with the scene: the desk
/// centre, transformed back with scene_from_world, is where the room builder put it.
#[test]
fn objects_are_in_the_first_camera_frame() {
    let sim = Simulation::new(options(Preset::Static, 1, 0)).expect("sim");
    let desk = sim
        .world_objects()
        .into_iter()
        .find(|o| o.class == "diningtable")
        .expect("desk");
    let scene = sim.scene_from_world() * Point3::from(desk.centre);
    // Geometry is single precision: 1e-6 m.
    assert!(
        (scene.x - 0.0).abs() < 1e-6
            && (scene.y - 1.6).abs() < 1e-6
            && (scene.z - 0.38).abs() < 1e-6,
        "{scene}"
    );
}

/// The visible (modal) boxes lie inside the amodal annotation boxes (to the half pixel a
/// pixel cell reaches beyond the silhouette through its centre), and the exact world
/// bounds of each object's geometry contain every pixel where the object is seen (depth
/// back-projected with the ground-truth pose) and lie inside the axis-aligned hull of the
/// object's rotated ground-truth box.
#[test]
fn visible_boxes_and_world_bounds_agree_with_the_rendered_pixels() {
    let sim = Simulation::new(options(Preset::Static, 240, 3)).expect("sim");
    let camera = *sim.camera();
    let bounds = sim.world_object_bounds();
    let objects = sim.world_objects();
    assert_eq!(bounds.len(), objects.len());
    for (b, o) in bounds.iter().zip(&objects) {
        assert_eq!(b.instance_id, o.instance_id);
        let r = o.rotation_matrix;
        for (i, row) in r.iter().enumerate() {
            let half: f64 = (0..3).map(|k| row[k].abs() * o.size[k]).sum::<f64>() / 2.0;
            assert!(
                b.min[i] >= o.centre[i] - half - 1e-6 && b.max[i] <= o.centre[i] + half + 1e-6,
                "{} #{}: bounds {:?}..{:?} outside its box hull",
                b.class,
                b.instance_id,
                b.min,
                b.max
            );
        }
    }
    let mut checked = 0usize;
    for index in [0, 120, 239] {
        let frame = sim.frame(index);
        let visible = frame.visible_detections();
        assert_eq!(visible.len(), frame.detections.len());
        for (v, a) in visible.iter().zip(&frame.detections) {
            assert_eq!(v.instance_id, a.instance_id);
            assert!(
                // A pixel whose centre is inside the silhouette covers up to half a pixel
                // beyond it.
                v.x >= a.x - 0.5
                    && v.y >= a.y - 0.5
                    && v.x + v.w <= a.x + a.w + 0.5
                    && v.y + v.h <= a.y + a.h + 0.5,
                "visible box {v:?} outside amodal box {a:?}"
            );
        }
        let w = camera.width as usize;
        for (p, &label) in frame.instance_ids.iter().enumerate() {
            let Some(b) = bounds.iter().find(|b| b.instance_id == u32::from(label)) else {
                continue;
            };
            let z = f64::from(frame.depth_metres[p]);
            let pixel = Point2::new((p % w) as f64, (p / w) as f64);
            let x = frame.world_from_camera * camera.back_project(&pixel, z);
            for k in 0..3 {
                assert!(
                    x[k] >= b.min[k] - 1e-3 && x[k] <= b.max[k] + 1e-3,
                    "frame {index}: pixel {pixel:?} of {} #{} at {x:?} outside {:?}..{:?}",
                    b.class,
                    b.instance_id,
                    b.min,
                    b.max
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 10_000, "{checked} object pixels checked");
}
