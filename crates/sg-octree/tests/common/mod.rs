//! Shared test and bench inputs: seeded synthetic scans and fr1_xyz depth frames back-projected
//! with their ground-truth poses, plus the leaf-by-leaf comparison with liboctomap.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};
use sg_octree::{OcTree, OcTreeKey};

/// A small seeded generator (xorshift64*), so scans are reproducible without extra crates.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// One scan: points in the world frame and the sensor origin.
pub struct Scan {
    pub points: Vec<Point3<f32>>,
    pub origin: Point3<f32>,
}

/// A room [-2, 2] x [-1.5, 1.5] x [0, 2.5] with a table-like box; `n` rays from `origin` in
/// random directions, each ending on the first surface hit, with +-1 cm noise along the ray.
pub fn synthetic_room_scan(origin: Point3<f64>, n: usize, seed: u64) -> Scan {
    let mut rng = Rng::new(seed);
    let room_min = Vector3::new(-2.0, -1.5, 0.0);
    let room_max = Vector3::new(2.0, 1.5, 2.5);
    let box_min = Vector3::new(0.5, -0.4, 0.0);
    let box_max = Vector3::new(1.3, 0.4, 0.75);
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        // Uniform direction on the sphere.
        let z = rng.range(-1.0, 1.0);
        let phi = rng.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        let d = Vector3::new(r * phi.cos(), r * phi.sin(), z);
        // Exit of the room from inside.
        let mut t_room = f64::MAX;
        for i in 0..3 {
            if d[i] > 0.0 {
                t_room = t_room.min((room_max[i] - origin[i]) / d[i]);
            } else if d[i] < 0.0 {
                t_room = t_room.min((room_min[i] - origin[i]) / d[i]);
            }
        }
        // Entry into the box (slab method), if any.
        let (mut t0, mut t1) = (0.0f64, f64::MAX);
        for i in 0..3 {
            if d[i].abs() < 1e-12 {
                if origin[i] < box_min[i] || origin[i] > box_max[i] {
                    t0 = f64::MAX;
                }
            } else {
                let a = (box_min[i] - origin[i]) / d[i];
                let b = (box_max[i] - origin[i]) / d[i];
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        let t = if t0 <= t1 && t0 > 0.0 {
            t0.min(t_room)
        } else {
            t_room
        };
        let t = t + rng.range(-0.01, 0.01);
        let p = origin + d * t;
        points.push(p.cast::<f32>());
    }
    Scan {
        points,
        origin: origin.cast::<f32>(),
    }
}

/// A scan whose end points lie exactly on a lattice of multiples of `step` (in f32), to
/// exercise key computation on cell borders.
pub fn lattice_scan(step: f32, origin: Point3<f32>) -> Scan {
    let mut points = Vec::new();
    for i in -30..=30 {
        for j in -30..=30 {
            points.push(Point3::new(i as f32 * step, j as f32 * step, 1.5));
            points.push(Point3::new(
                2.0,
                i as f32 * step,
                1.0 + j as f32 * step * 0.5,
            ));
        }
    }
    Scan { points, origin }
}

/// fr1 Kinect intrinsics (ORB-SLAM2's TUM1 values, see shared/data/README.md).
pub const FR1: [f64; 4] = [517.306408, 516.469215, 318.643040, 255.313989];

fn parse_timed_lines(text: &str) -> Vec<(f64, Vec<String>)> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let t: f64 = it.next()?.parse().ok()?;
            Some((t, it.map(str::to_string).collect()))
        })
        .collect()
}

/// `count` depth frames of fr1_xyz, every `frame_step`-th, back-projected with pixel stride
/// `stride` and transformed to the world with the ground-truth pose nearest in time.
pub fn fr1_xyz_scans(count: usize, frame_step: usize, stride: u32) -> Vec<Scan> {
    let root = sg_testdata::require("data/tum/fr1_xyz");
    let depth_list = std::fs::read_to_string(root.join("depth.txt")).expect("depth.txt");
    let gt_text = std::fs::read_to_string(root.join("groundtruth.txt")).expect("groundtruth.txt");
    let depth = parse_timed_lines(&depth_list);
    let gt: Vec<(f64, [f64; 7])> = parse_timed_lines(&gt_text)
        .into_iter()
        .filter_map(|(t, v)| {
            let n: Vec<f64> = v.iter().filter_map(|s| s.parse().ok()).collect();
            (n.len() == 7).then(|| (t, [n[0], n[1], n[2], n[3], n[4], n[5], n[6]]))
        })
        .collect();
    assert!(gt.len() > 1000, "ground truth too short");
    let [fx, fy, cx, cy] = FR1;
    (0..count)
        .map(|i| {
            let (t, files) = &depth[i * frame_step];
            let path = root.join(&files[0]);
            let pose = gt
                .iter()
                .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
                .expect("ground truth")
                .1;
            let rotation = UnitQuaternion::from_quaternion(Quaternion::new(
                pose[6], pose[3], pose[4], pose[5],
            ));
            let translation = Vector3::new(pose[0], pose[1], pose[2]);
            let img = image::open(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                .into_luma16();
            let mut points = Vec::new();
            for v in (0..img.height()).step_by(stride as usize) {
                for u in (0..img.width()).step_by(stride as usize) {
                    let raw = img.get_pixel(u, v).0[0];
                    if raw == 0 {
                        continue;
                    }
                    let z = f64::from(raw) / 5000.0;
                    let p = Vector3::new(
                        (f64::from(u) - cx) * z / fx,
                        (f64::from(v) - cy) * z / fy,
                        z,
                    );
                    let w = rotation * p + translation;
                    points.push(Point3::new(w.x as f32, w.y as f32, w.z as f32));
                }
            }
            Scan {
                points,
                origin: Point3::from(translation).cast::<f32>(),
            }
        })
        .collect()
}

pub fn flat(points: &[Point3<f32>]) -> Vec<[f32; 3]> {
    points.iter().map(|p| [p.x, p.y, p.z]).collect()
}

/// Leaf-by-leaf agreement of two trees.
#[derive(Debug)]
pub struct Agreement {
    pub ours: usize,
    pub theirs: usize,
    /// Leaves present in both at the same key and depth with the same state.
    pub same_state: usize,
    /// Of those, the largest log-odds difference.
    pub max_log_odds_diff: f32,
    /// Union of leaves.
    pub union: usize,
}

impl Agreement {
    pub fn fraction(&self) -> f64 {
        self.same_state as f64 / self.union.max(1) as f64
    }
}

pub fn leaf_map_ours(tree: &OcTree) -> HashMap<(OcTreeKey, u8), f32> {
    tree.leaves()
        .map(|l| ((l.key, l.depth), l.log_odds))
        .collect()
}

pub fn leaf_map_theirs(tree: &octomap_sys::OcTree) -> HashMap<(OcTreeKey, u8), f32> {
    tree.leaves()
        .into_iter()
        .map(|l| {
            (
                (OcTreeKey::from_center_key(l.key, l.depth), l.depth),
                l.log_odds,
            )
        })
        .collect()
}

pub fn compare(ours: &OcTree, theirs: &octomap_sys::OcTree) -> Agreement {
    let a = leaf_map_ours(ours);
    let b = leaf_map_theirs(theirs);
    let threshold = theirs.log_odds_params().threshold;
    let mut same_state = 0;
    let mut max_diff = 0.0f32;
    for (k, va) in &a {
        if let Some(vb) = b.get(k) {
            if (*va >= threshold) == (*vb >= threshold) {
                same_state += 1;
                max_diff = max_diff.max((va - vb).abs());
            }
        }
    }
    let union = a.len() + b.iter().filter(|(k, _)| !a.contains_key(k)).count();
    Agreement {
        ours: a.len(),
        theirs: b.len(),
        same_state,
        max_log_odds_diff: max_diff,
        union,
    }
}

pub fn run_tool(program: &str, args: &[&Path]) -> std::process::Output {
    std::process::Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program} (octomap-tools installed?): {e}"))
}
