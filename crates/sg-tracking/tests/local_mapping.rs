//! Local mapping on synthetic keyframes with exact geometry: a grid of world points, each with
//! its own random descriptor, projected exactly into cameras whose poses are known. The checks
//! compare with that truth: triangulated positions, the number of distinct landmarks after
//! fusion, which keyframes the 90%-redundancy rule must erase (worked out by hand from the rule),
//! and the poses of erased keyframes recovered through the spanning tree.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::data::MatchedPoint;
use sg_tracking::mapping::{cull_keyframes, KeyFrameCullingSettings};
use sg_tracking::{
    DepthImage, Descriptor, Features, Frame, KeyFrame, KeyFrameId, KeyPoint, LocalMapper,
    LocalMapping, LocalMappingSettings, Map, MapPointId, RgbdCalibration, ScalePyramid,
};

struct Scene {
    calibration: Arc<RgbdCalibration>,
    points: Vec<Point3<f64>>,
    descriptors: Vec<Descriptor>,
}

impl Scene {
    /// A 14 x 10 grid of points on a slightly bumpy wall about 2 m in front of the origin.
    fn new(seed: u64) -> Self {
        let settings = RgbdCameraSettings::tum_freiburg3();
        let calibration = Arc::new(
            RgbdCalibration::new(&settings, ScalePyramid::new(8, 1.2)).expect("calibration"),
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::new();
        let mut descriptors = Vec::new();
        for row in 0..10 {
            for col in 0..14 {
                let x = -0.9 + 0.13 * f64::from(col);
                let y = -0.6 + 0.13 * f64::from(row);
                let z = 2.0 + 0.15 * ((f64::from(col) * 0.7).sin() + (f64::from(row) * 0.5).cos());
                points.push(Point3::new(x, y, z));
                let mut d = [0u8; 32];
                rng.fill(&mut d);
                descriptors.push(Descriptor(d));
            }
        }
        Self {
            calibration,
            points,
            descriptors,
        }
    }

    /// A frame at `world_from_camera` observing every visible point exactly; points for which
    /// `with_depth(index)` is false get no depth.
    fn frame(
        &self,
        id: u64,
        world_from_camera: &Isometry3<f64>,
        with_depth: impl Fn(usize) -> bool,
    ) -> (Frame, Vec<usize>) {
        let camera = &self.calibration.camera;
        let camera_from_world = world_from_camera.inverse();
        let (w, h) = (camera.width, camera.height);
        let mut depth = vec![0u16; (w * h) as usize];
        let mut keypoints = Vec::new();
        let mut descriptors = Vec::new();
        let mut which = Vec::new();
        for (i, p) in self.points.iter().enumerate() {
            let c = camera_from_world * p;
            let u = camera.fx * c.x / c.z + camera.cx;
            let v = camera.fy * c.y / c.z + camera.cy;
            if !(c.z > 0.1
                && u > 2.0
                && v > 2.0
                && u < f64::from(w) - 3.0
                && v < f64::from(h) - 3.0)
            {
                continue;
            }
            keypoints.push(KeyPoint {
                x: u,
                y: v,
                angle: 30.0,
                octave: 0,
                response: 1.0,
            });
            descriptors.push(self.descriptors[i]);
            which.push(i);
            if with_depth(i) {
                let pixel = (v.round() as u32 * w + u.round() as u32) as usize;
                depth[pixel] = (c.z * 5000.0).round() as u16;
            }
        }
        let depth = DepthImage::new(w, h, depth).expect("depth image");
        let frame = Frame::new(
            id,
            id as f64,
            Features {
                keypoints,
                descriptors,
            },
            Some(&depth),
            self.calibration.clone(),
        );
        (frame, which)
    }
}

fn pose(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, yaw, 0.0),
    )
}

/// Inserts a keyframe made from `frame` at its true pose; keypoints listed in `links` observe
/// the given map points, and keypoints in `create` get new points from depth.
fn insert(
    map: &mut Map,
    frame: &mut Frame,
    world_from_camera: &Isometry3<f64>,
    links: &[(usize, MapPointId)],
    create: impl Fn(usize) -> bool,
) -> KeyFrameId {
    let camera_from_world = world_from_camera.inverse();
    frame.camera_from_world = Some(camera_from_world);
    for &(k, id) in links {
        let position = map.map_point(id).expect("linked point").position;
        frame.map_points[k] = Some(MatchedPoint { id, position });
    }
    let kf = map.insert_keyframe(KeyFrame::from_frame(
        map.next_keyframe_id(),
        frame,
        camera_from_world,
    ));
    for k in 0..frame.len() {
        if create(k) && frame.map_points[k].is_none() {
            if let Some(p) = frame.unproject_to_world(k) {
                map.create_map_point(p, kf, k);
            }
        }
    }
    map.update_connections(kf);
    kf
}

/// The map point observed by keypoint `k` of keyframe `kf`.
fn point_of(map: &Map, kf: KeyFrameId, k: usize) -> Option<MapPointId> {
    map.keyframe(kf).and_then(|f| f.map_points[k])
}

fn settings_without_ba() -> LocalMappingSettings {
    LocalMappingSettings {
        local_ba: false,
        cull_keyframes: false,
        ..LocalMappingSettings::default()
    }
}

#[test]
fn triangulates_points_without_depth_at_their_true_positions() {
    let scene = Scene::new(1);
    let mut map = Map::new();
    let pose_a = pose(0.0, 0.0, 0.0);
    let pose_b = pose(0.3, 0.05, -0.05);
    // Even-numbered points have depth (and become map points in A, shared by B); odd ones have
    // none, so only triangulation can create them.
    let has_depth = |i: usize| i % 2 == 0;
    let (mut frame_a, which_a) = scene.frame(0, &pose_a, has_depth);
    let a = insert(&mut map, &mut frame_a, &pose_a, &[], |_| true);
    let (mut frame_b, which_b) = scene.frame(1, &pose_b, has_depth);
    let links: Vec<(usize, MapPointId)> = which_b
        .iter()
        .enumerate()
        .filter(|(_, &i)| has_depth(i))
        .filter_map(|(k, &i)| {
            let ka = which_a.iter().position(|&j| j == i)?;
            Some((k, point_of(&map, a, ka)?))
        })
        .collect();
    assert!(links.len() > 40, "{} shared points", links.len());
    let b = insert(&mut map, &mut frame_b, &pose_b, &links, |_| false);
    let before = map.map_point_count();
    let shared = map.into_shared();
    let mapping = LocalMapping::new(shared.clone(), settings_without_ba());
    let report = mapping.process_keyframe(b, &|| false, None);
    let map = shared.read();
    let odd_in_both = which_b
        .iter()
        .filter(|&&i| !has_depth(i) && which_a.contains(&i))
        .count();
    assert!(odd_in_both > 40);
    assert_eq!(report.triangulated, odd_in_both, "{report:?}");
    assert_eq!(map.map_point_count(), before + odd_in_both);
    for (k, &i) in which_b.iter().enumerate() {
        if has_depth(i) || !which_a.contains(&i) {
            continue;
        }
        let id = point_of(&map, b, k).expect("triangulated point linked to B");
        let p = map.map_point(id).expect("point");
        assert!(
            (p.position - scene.points[i]).norm() < 1e-6,
            "{} vs {}",
            p.position,
            scene.points[i]
        );
        assert_eq!(p.observation_count(), 2);
    }
}

#[test]
fn fusion_merges_duplicate_points_of_neighbouring_keyframes() {
    let scene = Scene::new(2);
    let mut map = Map::new();
    let pose_a = pose(0.0, 0.0, 0.0);
    let pose_b = pose(0.05, 0.0, 0.0);
    let (mut frame_a, which_a) = scene.frame(0, &pose_a, |_| true);
    let a = insert(&mut map, &mut frame_a, &pose_a, &[], |_| true);
    let (mut frame_b, which_b) = scene.frame(1, &pose_b, |_| true);
    // B tracked only the first 30 of the points it sees (enough for a covisibility edge); the
    // tracker created duplicates of all the others from B's depth.
    let links: Vec<(usize, MapPointId)> = which_b
        .iter()
        .enumerate()
        .take(30)
        .filter_map(|(k, &i)| {
            let ka = which_a.iter().position(|&j| j == i)?;
            Some((k, point_of(&map, a, ka)?))
        })
        .collect();
    let b = insert(&mut map, &mut frame_b, &pose_b, &links, |_| true);
    let union: std::collections::BTreeSet<usize> =
        which_a.iter().chain(&which_b).copied().collect();
    assert!(
        map.map_point_count() > union.len() + 50,
        "duplicates exist before fusion"
    );
    let shared = map.into_shared();
    let mapping = LocalMapping::new(shared.clone(), settings_without_ba());
    let report = mapping.process_keyframe(b, &|| false, None);
    let map = shared.read();
    assert!(report.fusion_ran);
    // One map point per world point, each seen by both keyframes where both see it.
    assert_eq!(map.map_point_count(), union.len(), "{report:?}");
    for (k, &i) in which_b.iter().enumerate() {
        let id = point_of(&map, b, k).expect("B keeps a point on every keypoint");
        if let Some(ka) = which_a.iter().position(|&j| j == i) {
            assert_eq!(point_of(&map, a, ka), Some(id), "world point {i}");
        }
    }
    // The covisibility weight now counts every shared point.
    let shared_points = which_b.iter().filter(|i| which_a.contains(i)).count();
    assert_eq!(
        map.keyframe(b).and_then(|k| k.connections.get(&a)).copied(),
        Some(shared_points)
    );
}

#[test]
fn culls_keyframes_whose_points_three_others_see_and_keeps_their_poses() {
    let scene = Scene::new(3);
    let mut map = Map::new();
    let poses: Vec<Isometry3<f64>> = (0..5)
        .map(|k| pose(0.01 * f64::from(k), 0.0, 0.0))
        .collect();
    let (mut frame0, which0) = scene.frame(0, &poses[0], |_| true);
    let first = insert(&mut map, &mut frame0, &poses[0], &[], |_| true);
    let mut ids = vec![first];
    for (k, p) in poses.iter().enumerate().skip(1) {
        let (mut frame, which) = scene.frame(k as u64, p, |_| true);
        let links: Vec<(usize, MapPointId)> = which
            .iter()
            .enumerate()
            .filter_map(|(kk, &i)| {
                let k0 = which0.iter().position(|&j| j == i)?;
                Some((kk, point_of(&map, first, k0)?))
            })
            .collect();
        ids.push(insert(&mut map, &mut frame, p, &links, |_| false));
    }
    for id in &ids {
        map.update_connections(*id);
    }
    // Every point is seen by all five keyframes at level 0. Checked in order of decreasing
    // covisibility from the last keyframe (ties by id): KF0 is the origin and stays; KF1 is seen
    // by 4 others: erased; KF2 then by 3 (0, 3, 4): erased; KF3 then by 2 only: kept.
    let last = *ids.last().expect("five keyframes");
    let truth_poses: Vec<Isometry3<f64>> = ids
        .iter()
        .map(|id| map.keyframe(*id).expect("kf").camera_from_world)
        .collect();
    let erased = cull_keyframes(&mut map, last, &KeyFrameCullingSettings::default());
    assert_eq!(erased, vec![ids[1], ids[2]]);
    assert_eq!(map.keyframe_count(), 3);
    for (id, truth) in ids.iter().zip(&truth_poses) {
        let resolved = map.camera_from_world_resolved(*id).expect("resolved pose");
        let error = (resolved.inverse() * truth).translation.vector.norm();
        assert!(error < 1e-12, "{id}: {error}");
    }
    // Erased keyframes no longer observe anything; the spanning tree stays connected.
    for p in map.map_points() {
        assert!(!p.observations.contains_key(&ids[1]) && !p.observations.contains_key(&ids[2]));
    }
    for id in [ids[3], ids[4]] {
        let mut current = id;
        let mut steps = 0;
        while let Some(parent) = map.keyframe(current).and_then(|k| k.parent) {
            assert!(
                map.keyframe(parent).is_some(),
                "parent {parent} of {current} erased"
            );
            current = parent;
            steps += 1;
            assert!(steps < 10);
        }
        assert_eq!(current, first);
    }
}

#[test]
fn mapping_thread_processes_every_keyframe_and_stops_on_drop() {
    let scene = Scene::new(4);
    let mut map = Map::new();
    let poses: Vec<Isometry3<f64>> = (0..6)
        .map(|k| pose(0.12 * f64::from(k), 0.0, -0.02 * f64::from(k)))
        .collect();
    let (mut frame0, which0) = scene.frame(0, &poses[0], |_| true);
    let first = insert(&mut map, &mut frame0, &poses[0], &[], |_| true);
    let shared = map.into_shared();
    let mapper =
        LocalMapper::spawn(shared.clone(), LocalMappingSettings::default()).expect("thread");
    mapper.submit(first);
    let mut ids = vec![first];
    for (k, p) in poses.iter().enumerate().skip(1) {
        let (mut frame, which) = scene.frame(k as u64, p, |i| i % 3 != 0);
        let mut map = shared.write();
        let links: Vec<(usize, MapPointId)> = which
            .iter()
            .enumerate()
            .filter_map(|(kk, &i)| {
                let k0 = which0.iter().position(|&j| j == i)?;
                Some((kk, map.resolve_map_point(point_of(&map, first, k0)?)?))
            })
            .filter(|(_, id)| map.map_point(*id).is_some())
            .take(40)
            .collect();
        let id = insert(&mut map, &mut frame, p, &links, |kk| kk % 2 == 0);
        drop(map);
        mapper.submit(id);
        ids.push(id);
    }
    mapper.wait_idle();
    assert!(mapper.is_idle());
    let reports = mapper.reports();
    assert_eq!(reports.len(), ids.len());
    for (r, id) in reports.iter().zip(&ids) {
        assert_eq!(r.keyframe, *id);
    }
    // With exact observations the BA does not move the keyframes off their true poses.
    let map = shared.read();
    for (id, truth) in ids.iter().zip(&poses) {
        if let Some(pose) = map.camera_from_world_resolved(*id) {
            let error = (pose.inverse().translation.vector - truth.translation.vector).norm();
            assert!(error < 1e-3, "{id}: {error}");
        }
    }
    drop(map);
    drop(mapper);
    assert!(shared.try_write().is_some(), "no lock left held");
}
