//! A seeded synthetic local-BA problem shaped like the ones local mapping builds on TUM
//! sequences (for benchmarks and solver comparisons): free keyframes on a short handheld-like
//! path, a few fixed keyframes before them, points 0.8-3.5 m in front, each seen by the
//! keyframes it projects into, most with depth; pixel noise, a share of gross outliers, and
//! perturbed starting poses and points. The exact poses and points are returned for scoring.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use sg_geometry::se3::exp_se3;

use super::{BundleObservation, BundlePose, BundleProblem, StereoIntrinsics};

/// Shape of a synthetic problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticBundle {
    /// Free keyframes (10).
    pub free_keyframes: usize,
    /// Fixed keyframes (3).
    pub fixed_keyframes: usize,
    /// Points (2000).
    pub points: usize,
    /// Share of observations with depth (0.8).
    pub depth_share: f64,
    /// Pixel noise σ (0.7 px at level 0, scaled by the level).
    pub pixel_sigma: f64,
    /// Share of observations replaced by gross outliers (0.03).
    pub outlier_share: f64,
    /// σ of the starting pose perturbation, translation metres / rotation radians (0.01).
    pub pose_sigma: f64,
    /// σ of the starting point perturbation (metres, 0.01).
    pub point_sigma: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for SyntheticBundle {
    fn default() -> Self {
        Self {
            free_keyframes: 10,
            fixed_keyframes: 3,
            points: 2000,
            depth_share: 0.8,
            pixel_sigma: 0.7,
            outlier_share: 0.03,
            pose_sigma: 0.01,
            point_sigma: 0.01,
            seed: 1,
        }
    }
}

/// A synthetic problem with its truth.
#[derive(Debug, Clone)]
pub struct SyntheticProblem {
    /// The problem to solve (perturbed start, noisy observations).
    pub problem: BundleProblem,
    /// True `T_cw` of every pose.
    pub true_poses: Vec<Isometry3<f64>>,
    /// True points.
    pub true_points: Vec<Point3<f64>>,
    /// Observations that are gross outliers.
    pub outliers: Vec<bool>,
}

/// The TUM freiburg1 intrinsics with ORB-SLAM2's `bf = 40`.
pub const FREIBURG1: StereoIntrinsics = StereoIntrinsics {
    fx: 517.306408,
    fy: 516.469215,
    cx: 318.643040,
    cy: 255.313989,
    bf: 40.0,
};

impl SyntheticBundle {
    /// Generates the problem.
    pub fn generate(&self) -> SyntheticProblem {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let k = FREIBURG1;
        let total = self.free_keyframes + self.fixed_keyframes;
        let true_poses: Vec<Isometry3<f64>> = (0..total)
            .map(|i| {
                let t = i as f64 - self.fixed_keyframes as f64;
                let world_from_camera = Isometry3::from_parts(
                    Translation3::new(0.04 * t, 0.02 * (0.7 * t).sin(), 0.015 * t),
                    UnitQuaternion::from_euler_angles(0.02 * (0.5 * t).cos(), 0.025 * t, 0.01 * t),
                );
                world_from_camera.inverse()
            })
            .collect();
        let true_points: Vec<Point3<f64>> = (0..self.points)
            .map(|_| {
                let z: f64 = rng.random_range(0.8..3.5);
                Point3::new(
                    rng.random_range(-0.55..0.75) * z,
                    rng.random_range(-0.45..0.5) * z,
                    z,
                )
            })
            .collect();
        let levels = 8;
        let mut observations = Vec::new();
        let mut outliers = Vec::new();
        let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
        for (j, p) in true_points.iter().enumerate() {
            let octave = rng.random_range(0..levels);
            for (i, pose) in true_poses.iter().enumerate() {
                let c = pose * p;
                if c.z <= 0.1 {
                    continue;
                }
                let u = k.fx * c.x / c.z + k.cx;
                let v = k.fy * c.y / c.z + k.cy;
                if !((0.0..640.0).contains(&u) && (0.0..480.0).contains(&v)) {
                    continue;
                }
                let sigma = self.pixel_sigma * 1.2f64.powi(octave);
                let nu = sigma * unit.sample(&mut rng);
                let mut obs = BundleObservation {
                    keyframe: i,
                    point: j,
                    u: u + nu,
                    v: v + sigma * unit.sample(&mut rng),
                    right_u: rng
                        .random_bool(self.depth_share)
                        .then(|| u - k.bf / c.z + nu + 0.5 * sigma * unit.sample(&mut rng)),
                    inv_sigma2: 1.0 / 1.2f64.powi(2 * octave),
                };
                let gross = rng.random_bool(self.outlier_share);
                if gross {
                    obs.u += rng.random_range(10.0..40.0)
                        * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    obs.v += rng.random_range(-30.0..30.0);
                }
                observations.push(obs);
                outliers.push(gross);
            }
        }
        let poses = true_poses
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                let fixed = i < self.fixed_keyframes;
                let start = if fixed {
                    *pose
                } else {
                    let xi = Vector6::from_fn(|_, _| self.pose_sigma * unit.sample(&mut rng));
                    exp_se3(&xi) * pose
                };
                BundlePose {
                    camera_from_world: start,
                    fixed,
                }
            })
            .collect();
        let points = true_points
            .iter()
            .map(|p| p + Vector3::from_fn(|_, _| self.point_sigma * unit.sample(&mut rng)))
            .collect();
        SyntheticProblem {
            problem: BundleProblem {
                poses,
                points,
                observations,
                intrinsics: k,
            },
            true_poses,
            true_points,
            outliers,
        }
    }
}

impl SyntheticProblem {
    /// RMS camera-centre error of the free poses against the truth (metres).
    pub fn pose_rmse(&self, camera_from_world: &[Isometry3<f64>]) -> f64 {
        let mut sum = 0.0;
        let mut n = 0;
        for ((est, truth), pose) in camera_from_world
            .iter()
            .zip(&self.true_poses)
            .zip(&self.problem.poses)
        {
            if pose.fixed {
                continue;
            }
            let d = est.inverse().translation.vector - truth.inverse().translation.vector;
            sum += d.norm_squared();
            n += 1;
        }
        (sum / n.max(1) as f64).sqrt()
    }

    /// RMS point error against the truth (metres).
    pub fn point_rmse(&self, points: &[Point3<f64>]) -> f64 {
        let sum: f64 = points
            .iter()
            .zip(&self.true_points)
            .map(|(a, b)| (a - b).norm_squared())
            .sum();
        (sum / points.len().max(1) as f64).sqrt()
    }
}
