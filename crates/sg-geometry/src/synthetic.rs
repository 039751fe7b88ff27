//! Seeded synthetic two-view scenes with exact ground truth, for tests and benchmarks.
//!
//! A [`TwoViewScene`] places random 3D points in front of a camera, moves the camera by a known
//! `prev_from_cur` motion and projects the points into both views, so the true fundamental
//! matrix `F = K⁻ᵀ [t]× R K⁻¹` and every correspondence are known exactly. Noise and outliers
//! are added on request, always from an explicit seed.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::PinholeCamera;
use crate::se3::skew;

/// Settings of a synthetic two-view scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoViewSceneSettings {
    /// Number of correspondences (inliers + outliers).
    pub num_points: usize,
    /// Fraction of correspondences replaced by random pixel pairs (0..1).
    pub outlier_ratio: f64,
    /// Standard deviation (pixels) of Gaussian noise on every coordinate of the inliers.
    pub noise_px: f64,
    /// Depth range of the 3D points in the current camera (metres).
    pub depth_range: (f64, f64),
    /// Motion of the camera: pose of the current camera in the previous camera's frame
    /// (`prev_from_cur`).
    pub prev_from_cur: Isometry3<f64>,
    /// An outlier's previous pixel is at least this far (pixels) from the true epipolar line,
    /// in both images.
    pub outlier_min_distance_px: f64,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for TwoViewSceneSettings {
    fn default() -> Self {
        Self {
            num_points: 200,
            outlier_ratio: 0.0,
            noise_px: 0.0,
            depth_range: (1.0, 6.0),
            prev_from_cur: Isometry3::from_parts(
                Translation3::new(0.12, -0.03, 0.05),
                UnitQuaternion::from_euler_angles(0.02, -0.05, 0.01),
            ),
            outlier_min_distance_px: 10.0,
            seed: 1,
        }
    }
}

/// Correspondences between two views with their truth.
#[derive(Debug, Clone)]
pub struct TwoViewScene {
    /// The camera of both views.
    pub camera: PinholeCamera,
    /// Pixels in the current image.
    pub current: Vec<Point2<f64>>,
    /// Pixels in the previous image.
    pub previous: Vec<Point2<f64>>,
    /// True when the pair is a real (possibly noisy) correspondence, false for an outlier.
    pub is_inlier: Vec<bool>,
    /// The 3D points in the current camera frame (outliers get the point they replaced).
    pub points_current: Vec<Point3<f64>>,
    /// The true fundamental matrix (unit Frobenius norm, largest entry positive).
    pub fundamental: Matrix3<f64>,
    /// The motion used.
    pub prev_from_cur: Isometry3<f64>,
}

/// The true fundamental matrix `K⁻ᵀ [t]× R K⁻¹` of a motion `prev_from_cur = (R, t)`, so that
/// `p_prevᵀ F p_cur = 0`, scaled to unit Frobenius norm with its largest entry positive.
pub fn fundamental_from_motion(
    camera: &PinholeCamera,
    prev_from_cur: &Isometry3<f64>,
) -> Matrix3<f64> {
    let k = camera.intrinsic_matrix();
    let k_inv = k.try_inverse().unwrap_or_else(Matrix3::identity);
    let r = prev_from_cur.rotation.to_rotation_matrix().into_inner();
    let t: Vector3<f64> = prev_from_cur.translation.vector;
    let f = k_inv.transpose() * skew(&t) * r * k_inv;
    let mut f = f / f.norm();
    let largest = f
        .iter()
        .copied()
        .fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
    if largest < 0.0 {
        f = -f;
    }
    f
}

/// Draws a standard normal sample (Box-Muller) from `rng`.
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl TwoViewScene {
    /// Generates a scene seen by `camera` (its distortion is ignored: pixels are ideal pinhole
    /// pixels). Points are drawn until `num_points` project inside both images.
    pub fn generate(camera: &PinholeCamera, settings: &TwoViewSceneSettings) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        let mut current = Vec::with_capacity(settings.num_points);
        let mut previous = Vec::with_capacity(settings.num_points);
        let mut points_current = Vec::with_capacity(settings.num_points);
        let mut guard = 0usize;
        while current.len() < settings.num_points && guard < 1000 * settings.num_points.max(1) {
            guard += 1;
            let u = rng.random_range(0.0..w);
            let v = rng.random_range(0.0..h);
            let z = rng.random_range(settings.depth_range.0..settings.depth_range.1);
            let p_cur = camera.back_project_undistorted(&Point2::new(u, v), z);
            let p_prev = settings.prev_from_cur * p_cur;
            let Some(q) = camera.project_undistorted(&p_prev) else {
                continue;
            };
            if !camera.contains(&q) {
                continue;
            }
            current.push(Point2::new(u, v));
            previous.push(q);
            points_current.push(p_cur);
        }
        let n = current.len();
        let mut is_inlier = vec![true; n];
        let num_outliers = (settings.outlier_ratio.clamp(0.0, 1.0) * n as f64).round() as usize;
        // Choose outlier indices by a seeded partial shuffle.
        let mut order: Vec<usize> = (0..n).collect();
        for i in 0..num_outliers.min(n) {
            let j = rng.random_range(i..n);
            order.swap(i, j);
            let idx = order[i];
            is_inlier[idx] = false;
            // A random previous pixel that violates the true epipolar constraint by more than
            // `outlier_min_distance_px` in both images. (A random pixel on or near the epipolar
            // line satisfies F: no F-based method can or should call it an outlier.)
            let true_f = fundamental_from_motion(camera, &settings.prev_from_cur);
            for _ in 0..10_000 {
                let q = Point2::new(rng.random_range(0.0..w), rng.random_range(0.0..h));
                let d_prev =
                    crate::fundamental::epipolar_distance_in_previous(&true_f, &current[idx], &q);
                let d_cur =
                    crate::fundamental::epipolar_distance_in_current(&true_f, &current[idx], &q);
                let min_d = settings.outlier_min_distance_px;
                if d_prev > min_d && d_cur > min_d {
                    previous[idx] = q;
                    break;
                }
            }
        }
        if settings.noise_px > 0.0 {
            for i in 0..n {
                if is_inlier[i] {
                    current[i].x += settings.noise_px * standard_normal(&mut rng);
                    current[i].y += settings.noise_px * standard_normal(&mut rng);
                    previous[i].x += settings.noise_px * standard_normal(&mut rng);
                    previous[i].y += settings.noise_px * standard_normal(&mut rng);
                }
            }
        }
        Self {
            camera: *camera,
            current,
            previous,
            is_inlier,
            points_current,
            fundamental: fundamental_from_motion(camera, &settings.prev_from_cur),
            prev_from_cur: settings.prev_from_cur,
        }
    }
}
