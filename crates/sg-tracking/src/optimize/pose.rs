//! Motion-only pose optimisation with the RGB-D (virtual stereo) reprojection error.
//!
//! For a world point `P` and the pose `T_cw`, `p = T_cw P = (x, y, z)` projects to
//!
//! ```text
//! u = fx x / z + cx,   v = fy y / z + cy,   u_r = u - bf / z
//! ```
//!
//! An observation with depth measures `(u, v, u_r)` (3 dof, χ² gate 7.815 at 95%); one without
//! depth measures `(u, v)` (2 dof, gate 5.991). Each residual is weighted by the inverse
//! variance of its keypoint's pyramid level, `1 / s^(2 octave)`. The cost
//! `Σ ρ(eᵀ Ω e)` with the Huber kernel `ρ` (δ² = the gate) is minimised by Levenberg-Marquardt
//! on SE(3) with the left perturbation `T ← exp(ξ) T`, `ξ = (ρ, φ)`, whose Jacobian is
//! `∂p/∂ξ = [I | -[p]×]`. As in ORB-SLAM2 this runs in 4 rounds of 10 iterations; after each
//! round every observation is classified against its gate (outliers are left out of the next
//! round but re-checked after it), and the last round runs without the robust kernel.

use nalgebra::{Isometry3, Matrix3x6, Matrix6, Point3, Vector3, Vector6};
use sg_geometry::se3::{exp_se3, skew};

/// Pinhole intrinsics of undistorted pixels plus the virtual stereo `bf`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoIntrinsics {
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Baseline times fx (px·m).
    pub bf: f64,
}

/// One 2D-3D correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseObservation {
    /// World point.
    pub point: Point3<f64>,
    /// Measured undistorted column.
    pub u: f64,
    /// Measured undistorted row.
    pub v: f64,
    /// Measured virtual right column when the keypoint has depth.
    pub right_u: Option<f64>,
    /// Information weight `1 / σ²` of the keypoint's level.
    pub inv_sigma2: f64,
}

/// Parameters of [`optimize_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseOptimizerSettings {
    /// Classification rounds (ORB-SLAM2: 4).
    pub rounds: usize,
    /// LM iterations per round (10).
    pub iterations: usize,
    /// Rounds that use the Huber kernel; later rounds are plain least squares (3).
    pub robust_rounds: usize,
    /// χ² gate for 3-dof (depth) observations (7.815).
    pub chi2_stereo: f64,
    /// χ² gate for 2-dof observations (5.991).
    pub chi2_mono: f64,
}

impl Default for PoseOptimizerSettings {
    fn default() -> Self {
        Self {
            rounds: 4,
            iterations: 10,
            robust_rounds: 3,
            chi2_stereo: 7.815,
            chi2_mono: 5.991,
        }
    }
}

/// Result of [`optimize_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseResult {
    /// Optimised `T_cw`.
    pub camera_from_world: Isometry3<f64>,
    /// Per observation: true when inside its gate after the last round.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub inlier_count: usize,
}

struct Linearised {
    cost: f64,
    hessian: Matrix6<f64>,
    gradient: Vector6<f64>,
}

fn residual(
    pose: &Isometry3<f64>,
    obs: &PoseObservation,
    k: &StereoIntrinsics,
) -> Option<(Vector3<f64>, Matrix3x6<f64>, bool)> {
    let p = pose * obs.point;
    // Also rejects NaN depths.
    if p.z.is_nan() || p.z <= 1e-9 {
        return None;
    }
    let inv_z = 1.0 / p.z;
    let u = k.fx * p.x * inv_z + k.cx;
    let v = k.fy * p.y * inv_z + k.cy;
    let inv_z2 = inv_z * inv_z;
    // d(u, v, u_r)/dp
    let mut d_proj = nalgebra::Matrix3::zeros();
    d_proj[(0, 0)] = k.fx * inv_z;
    d_proj[(0, 2)] = -k.fx * p.x * inv_z2;
    d_proj[(1, 1)] = k.fy * inv_z;
    d_proj[(1, 2)] = -k.fy * p.y * inv_z2;
    d_proj[(2, 0)] = d_proj[(0, 0)];
    d_proj[(2, 2)] = d_proj[(0, 2)] + k.bf * inv_z2;
    let mut d_p = Matrix3x6::zeros();
    d_p.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&nalgebra::Matrix3::identity());
    d_p.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-skew(&p.coords)));
    let jacobian = d_proj * d_p;
    let (e, stereo) = match obs.right_u {
        Some(ur) => (
            Vector3::new(u - obs.u, v - obs.v, (u - k.bf * inv_z) - ur),
            true,
        ),
        None => (Vector3::new(u - obs.u, v - obs.v, 0.0), false),
    };
    Some((e, jacobian, stereo))
}

fn chi2_of(
    pose: &Isometry3<f64>,
    obs: &PoseObservation,
    k: &StereoIntrinsics,
) -> Option<(f64, bool)> {
    residual(pose, obs, k).map(|(e, _, stereo)| (e.norm_squared() * obs.inv_sigma2, stereo))
}

fn linearise(
    pose: &Isometry3<f64>,
    observations: &[PoseObservation],
    active: &[bool],
    k: &StereoIntrinsics,
    settings: &PoseOptimizerSettings,
    robust: bool,
) -> Linearised {
    let mut out = Linearised {
        cost: 0.0,
        hessian: Matrix6::zeros(),
        gradient: Vector6::zeros(),
    };
    for (obs, _) in observations.iter().zip(active).filter(|(_, &a)| a) {
        let Some((e, mut j, stereo)) = residual(pose, obs, k) else {
            continue;
        };
        if !stereo {
            j.row_mut(2).fill(0.0);
        }
        let chi2 = e.norm_squared() * obs.inv_sigma2;
        let delta2 = if stereo {
            settings.chi2_stereo
        } else {
            settings.chi2_mono
        };
        let (rho, weight) = if robust && chi2 > delta2 {
            let s = chi2.sqrt();
            let delta = delta2.sqrt();
            (2.0 * delta * s - delta2, delta / s)
        } else {
            (chi2, 1.0)
        };
        out.cost += rho;
        let w = weight * obs.inv_sigma2;
        out.hessian += w * j.transpose() * j;
        out.gradient += w * j.transpose() * e;
    }
    out
}

fn cost_only(
    pose: &Isometry3<f64>,
    observations: &[PoseObservation],
    active: &[bool],
    k: &StereoIntrinsics,
    settings: &PoseOptimizerSettings,
    robust: bool,
) -> f64 {
    let mut cost = 0.0;
    for (obs, _) in observations.iter().zip(active).filter(|(_, &a)| a) {
        match chi2_of(pose, obs, k) {
            Some((chi2, stereo)) => {
                let delta2 = if stereo {
                    settings.chi2_stereo
                } else {
                    settings.chi2_mono
                };
                cost += if robust && chi2 > delta2 {
                    2.0 * delta2.sqrt() * chi2.sqrt() - delta2
                } else {
                    chi2
                };
            }
            None => cost += 1e12,
        }
    }
    cost
}

/// `pose` with its rotation quaternion renormalised. Composing poses accumulates rounding in
/// the quaternion norm, and products like the constant-velocity prediction `(T_c T_l⁻¹) T_c`
/// amplify it geometrically, so composed poses that are kept are renormalised.
pub fn renormalized(pose: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        pose.translation,
        nalgebra::UnitQuaternion::new_normalize(*pose.rotation.quaternion()),
    )
}

/// Optimises `T_cw` from 2D-3D correspondences (module docs give the model). With fewer than
/// 3 usable observations the initial pose is returned with no inliers.
pub fn optimize_pose(
    initial: &Isometry3<f64>,
    observations: &[PoseObservation],
    intrinsics: &StereoIntrinsics,
    settings: &PoseOptimizerSettings,
) -> PoseResult {
    let n = observations.len();
    let mut pose = renormalized(initial);
    let mut active: Vec<bool> = observations
        .iter()
        .map(|o| {
            o.point.coords.iter().all(|c| c.is_finite())
                && o.u.is_finite()
                && o.v.is_finite()
                && o.right_u.is_none_or(f64::is_finite)
                && o.inv_sigma2.is_finite()
                && o.inv_sigma2 > 0.0
        })
        .collect();
    let valid = active.clone();
    if active.iter().filter(|&&a| a).count() < 3 {
        return PoseResult {
            camera_from_world: pose,
            inliers: vec![false; n],
            inlier_count: 0,
        };
    }
    for round in 0..settings.rounds {
        let robust = round < settings.robust_rounds;
        let mut lambda = 1e-4;
        for _ in 0..settings.iterations {
            let lin = linearise(&pose, observations, &active, intrinsics, settings, robust);
            let mut accepted = false;
            for _ in 0..8 {
                let mut h = lin.hessian;
                for d in 0..6 {
                    h[(d, d)] += lambda * lin.hessian[(d, d)].max(1e-9);
                }
                let Some(step) = h.cholesky().map(|c| c.solve(&(-lin.gradient))) else {
                    lambda *= 10.0;
                    continue;
                };
                let candidate = renormalized(&(exp_se3(&step) * pose));
                let cost = cost_only(
                    &candidate,
                    observations,
                    &active,
                    intrinsics,
                    settings,
                    robust,
                );
                if cost <= lin.cost {
                    pose = candidate;
                    lambda = (lambda * 0.1).max(1e-9);
                    accepted = step.norm() > 1e-12;
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        // Classify every valid observation with the current pose.
        for i in 0..n {
            if !valid[i] {
                continue;
            }
            active[i] = match chi2_of(&pose, &observations[i], intrinsics) {
                Some((chi2, stereo)) => {
                    chi2 <= if stereo {
                        settings.chi2_stereo
                    } else {
                        settings.chi2_mono
                    }
                }
                None => false,
            };
        }
        if active.iter().filter(|&&a| a).count() < 10 {
            break;
        }
    }
    let inlier_count = active.iter().filter(|&&a| a).count();
    PoseResult {
        camera_from_world: pose,
        inliers: active,
        inlier_count,
    }
}

/// Optimises `frame`'s pose from its matched map points (undistorted keypoints, the virtual
/// right coordinate where there is depth, the level's inverse variance) starting from its
/// current pose; flags the matches the optimiser found to be outliers in `frame.outliers`.
/// Returns the inlier count (0 when the frame has no pose).
pub(crate) fn optimise_frame_pose(
    frame: &mut crate::data::Frame,
    settings: &PoseOptimizerSettings,
) -> usize {
    let Some(initial) = frame.camera_from_world else {
        return 0;
    };
    let inv_sigma2 = &frame.calibration.pyramid.inv_level_sigma2;
    let mut indices = Vec::new();
    let mut observations = Vec::new();
    for (i, m) in frame.map_points.iter().enumerate() {
        let Some(m) = m else { continue };
        let kp = &frame.keypoints_undistorted[i];
        let ur = frame.right_u[i];
        observations.push(PoseObservation {
            point: m.position,
            u: kp.x,
            v: kp.y,
            right_u: (ur >= 0.0).then_some(ur),
            inv_sigma2: inv_sigma2.get(kp.octave).copied().unwrap_or(1.0),
        });
        indices.push(i);
    }
    let c = &frame.calibration.camera;
    let intrinsics = StereoIntrinsics {
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        bf: frame.calibration.bf,
    };
    let result = optimize_pose(&initial, &observations, &intrinsics, settings);
    frame.camera_from_world = Some(result.camera_from_world);
    for (k, &i) in indices.iter().enumerate() {
        frame.outliers[i] = !result.inliers[k];
    }
    result.inlier_count
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const K: StereoIntrinsics = StereoIntrinsics {
        fx: 517.3,
        fy: 516.5,
        cx: 318.6,
        cy: 255.3,
        bf: 40.0,
    };

    fn scene(seed: u64, n: usize) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(1.0..4.0),
                )
            })
            .collect()
    }

    fn observe(pose: &Isometry3<f64>, points: &[Point3<f64>], depth: bool) -> Vec<PoseObservation> {
        points
            .iter()
            .filter_map(|p| {
                let c = pose * p;
                let u = K.fx * c.x / c.z + K.cx;
                let v = K.fy * c.y / c.z + K.cy;
                (c.z > 0.1 && (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v)).then_some(
                    PoseObservation {
                        point: *p,
                        u,
                        v,
                        right_u: depth.then_some(u - K.bf / c.z),
                        inv_sigma2: 1.0,
                    },
                )
            })
            .collect()
    }

    fn true_pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.12, -0.05, 0.2),
            UnitQuaternion::from_euler_angles(0.05, -0.08, 0.03),
        )
    }

    #[test]
    fn recovers_exact_pose_from_perturbed_start() {
        let truth = true_pose();
        for depth in [true, false] {
            let obs = observe(&truth, &scene(1, 300), depth);
            assert!(obs.len() > 150);
            let start = exp_se3(&Vector6::new(0.05, -0.03, 0.04, 0.03, -0.02, 0.04)) * truth;
            let r = optimize_pose(&start, &obs, &K, &PoseOptimizerSettings::default());
            let err = (r.camera_from_world.inverse() * truth).to_homogeneous()
                - nalgebra::Matrix4::identity();
            assert!(err.abs().max() < 1e-6, "depth {depth}: {err}");
            assert_eq!(r.inlier_count, obs.len());
        }
    }

    #[test]
    fn rejects_gross_outliers_and_keeps_accuracy() {
        let truth = true_pose();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut obs = observe(&truth, &scene(2, 400), true);
        // Gaussian-ish pixel noise (σ ≈ 0.5 px) on all, gross errors on 20%.
        let mut is_outlier = vec![false; obs.len()];
        for (i, o) in obs.iter_mut().enumerate() {
            let nu: f64 = rng.random_range(-0.8..0.8);
            let nv: f64 = rng.random_range(-0.8..0.8);
            o.u += nu;
            o.v += nv;
            o.right_u = o.right_u.map(|r| r + nu);
            if i % 5 == 0 {
                o.u += rng.random_range(20.0..60.0);
                o.v -= rng.random_range(20.0..60.0);
                is_outlier[i] = true;
            }
        }
        let start = exp_se3(&Vector6::new(0.02, 0.02, -0.02, 0.01, 0.01, -0.01)) * truth;
        let r = optimize_pose(&start, &obs, &K, &PoseOptimizerSettings::default());
        for (i, &outlier) in is_outlier.iter().enumerate() {
            if outlier {
                assert!(!r.inliers[i], "gross outlier {i} classified inlier");
            }
        }
        let t_err = (r.camera_from_world.translation.vector - truth.translation.vector).norm();
        let r_err = (r.camera_from_world.rotation.inverse() * truth.rotation).angle();
        assert!(t_err < 5e-3 && r_err < 2e-3, "t {t_err} r {r_err}");
        assert!(r.inlier_count as f64 > 0.7 * obs.len() as f64);
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let pose = Isometry3::identity();
        let r = optimize_pose(&pose, &[], &K, &PoseOptimizerSettings::default());
        assert_eq!(r.inlier_count, 0);
        let nan = PoseObservation {
            point: Point3::new(f64::NAN, 0.0, 1.0),
            u: 1.0,
            v: 1.0,
            right_u: None,
            inv_sigma2: 1.0,
        };
        let r = optimize_pose(&pose, &[nan; 5], &K, &PoseOptimizerSettings::default());
        assert_eq!(r.inlier_count, 0);
        assert_eq!(r.camera_from_world, pose);
    }
}
