//! Local bundle adjustment: keyframe poses and map points from RGB-D (virtual stereo)
//! observations, Levenberg-Marquardt with the Schur complement on the points.
//!
//! The residual of one observation is the one of [`optimize_pose`](super::optimize_pose):
//! `e = π(T_cw P) - (u, v, u_r)` (the `u_r` row only for keypoints with depth), weighted by
//! `1 / σ²` of the keypoint's level, under a Huber kernel with `δ²` equal to the χ² gate (7.815
//! for 3 dof, 5.991 for 2 dof). Poses are updated on the left, `T ← exp(ξ) T`; points additively.
//!
//! One LM iteration linearises every active observation, accumulates the 6x6 pose blocks, the
//! 3x3 point blocks and the 6x3 pose-point blocks, eliminates the points
//! (`S = H_pp - H_pl H_ll⁻¹ H_lp`, a dense `6n x 6n` system for the `n` free poses, solved by
//! Cholesky), back-substitutes the point steps and accepts the step when the robust cost drops
//! (damping `λ` divided by 10) or rejects it (`λ` times 10). Fixed keyframes contribute their
//! observations but no unknowns.
//!
//! [`local_bundle_adjustment`] runs ORB-SLAM2's schedule: 5 iterations with the kernel; then
//! (unless aborted) every observation outside its gate or behind its camera is left out and 10
//! iterations run without the kernel; finally the observations outside their gate are reported
//! as outliers (the caller erases them from the map). An abort flag is polled between
//! iterations, so a new keyframe can interrupt the adjustment.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Matrix3x6, Matrix6, Matrix6x3, Point3};
use nalgebra::{Vector3, Vector6};
use sg_geometry::se3::{exp_se3, skew};

use super::pose::{renormalized, StereoIntrinsics};

/// A keyframe pose of a bundle-adjustment problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundlePose {
    /// `T_cw`.
    pub camera_from_world: Isometry3<f64>,
    /// A fixed pose contributes observations but is not optimised.
    pub fixed: bool,
}

/// One observation of point `point` by keyframe `keyframe` (indices into the problem).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleObservation {
    /// Index into [`BundleProblem::poses`].
    pub keyframe: usize,
    /// Index into [`BundleProblem::points`].
    pub point: usize,
    /// Measured undistorted column.
    pub u: f64,
    /// Measured undistorted row.
    pub v: f64,
    /// Measured virtual right column for keypoints with depth.
    pub right_u: Option<f64>,
    /// `1 / σ²` of the keypoint's pyramid level.
    pub inv_sigma2: f64,
}

/// A bundle-adjustment problem.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleProblem {
    /// Keyframe poses.
    pub poses: Vec<BundlePose>,
    /// Point positions (world).
    pub points: Vec<Point3<f64>>,
    /// Observations.
    pub observations: Vec<BundleObservation>,
    /// Camera intrinsics of undistorted pixels and `bf`.
    pub intrinsics: StereoIntrinsics,
}

/// Parameters of [`local_bundle_adjustment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalBaSettings {
    /// LM iterations of the first, robust pass (ORB-SLAM2: 5).
    pub first_iterations: usize,
    /// LM iterations of the second pass without outliers and without the kernel (10).
    pub second_iterations: usize,
    /// χ² gate (and Huber δ²) of 3-dof observations (7.815).
    pub chi2_stereo: f64,
    /// χ² gate (and Huber δ²) of 2-dof observations (5.991).
    pub chi2_mono: f64,
    /// Initial LM damping relative to the largest diagonal entry of the Hessian (1e-5).
    pub initial_lambda: f64,
    /// A pass ends early when an accepted step lowers the cost by less than this fraction
    /// (1e-6): converged.
    pub min_relative_decrease: f64,
}

impl Default for LocalBaSettings {
    fn default() -> Self {
        Self {
            first_iterations: 5,
            second_iterations: 10,
            chi2_stereo: 7.815,
            chi2_mono: 5.991,
            initial_lambda: 1e-5,
            min_relative_decrease: 1e-6,
        }
    }
}

/// Result of a bundle adjustment.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleResult {
    /// Optimised poses (fixed ones unchanged), index-aligned with the problem.
    pub camera_from_world: Vec<Isometry3<f64>>,
    /// Optimised points.
    pub points: Vec<Point3<f64>>,
    /// Per observation: false when it is outside its χ² gate or behind the camera at the end.
    pub inliers: Vec<bool>,
    /// LM iterations run (accepted or not).
    pub iterations: usize,
    /// Robust cost before the first iteration.
    pub initial_cost: f64,
    /// Non-robust cost of the inlier observations at the end.
    pub final_cost: f64,
    /// True when the abort flag stopped the adjustment early.
    pub aborted: bool,
}

/// The whole-problem state an LM run works on.
#[derive(Debug, Clone)]
pub struct LmState {
    /// Current poses.
    pub poses: Vec<Isometry3<f64>>,
    /// Current points.
    pub points: Vec<Point3<f64>>,
}

/// Residual, pose Jacobian and point Jacobian of one observation; `None` when the point is
/// (nearly) on or behind the camera plane.
fn linearise_observation(
    pose: &Isometry3<f64>,
    point: &Point3<f64>,
    obs: &BundleObservation,
    k: &StereoIntrinsics,
) -> Option<(Vector3<f64>, Matrix3x6<f64>, Matrix3<f64>)> {
    let p = pose * point;
    if p.z.is_nan() || p.z <= 1e-6 {
        return None;
    }
    let inv_z = 1.0 / p.z;
    let inv_z2 = inv_z * inv_z;
    let u = k.fx * p.x * inv_z + k.cx;
    let v = k.fy * p.y * inv_z + k.cy;
    let mut d_proj = Matrix3::zeros();
    d_proj[(0, 0)] = k.fx * inv_z;
    d_proj[(0, 2)] = -k.fx * p.x * inv_z2;
    d_proj[(1, 1)] = k.fy * inv_z;
    d_proj[(1, 2)] = -k.fy * p.y * inv_z2;
    let e = match obs.right_u {
        Some(ur) => {
            d_proj[(2, 0)] = d_proj[(0, 0)];
            d_proj[(2, 2)] = d_proj[(0, 2)] + k.bf * inv_z2;
            Vector3::new(u - obs.u, v - obs.v, u - k.bf * inv_z - ur)
        }
        None => Vector3::new(u - obs.u, v - obs.v, 0.0),
    };
    let mut d_pose = Matrix3x6::zeros();
    d_pose
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    d_pose
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-skew(&p.coords)));
    let j_pose = d_proj * d_pose;
    let j_point = d_proj * pose.rotation.to_rotation_matrix().matrix();
    Some((e, j_pose, j_point))
}

/// `χ²` of an observation and whether it is in front of the camera.
pub fn observation_chi2(
    pose: &Isometry3<f64>,
    point: &Point3<f64>,
    obs: &BundleObservation,
    k: &StereoIntrinsics,
) -> Option<f64> {
    let p = pose * point;
    if p.z.is_nan() || p.z <= 1e-6 {
        return None;
    }
    let u = k.fx * p.x / p.z + k.cx;
    let v = k.fy * p.y / p.z + k.cy;
    let mut e2 = (u - obs.u).powi(2) + (v - obs.v).powi(2);
    if let Some(ur) = obs.right_u {
        e2 += (u - k.bf / p.z - ur).powi(2);
    }
    Some(e2 * obs.inv_sigma2)
}

fn gate(obs: &BundleObservation, settings: &LocalBaSettings) -> f64 {
    if obs.right_u.is_some() {
        settings.chi2_stereo
    } else {
        settings.chi2_mono
    }
}

fn huber(chi2: f64, delta2: f64) -> (f64, f64) {
    if chi2 > delta2 {
        let s = chi2.sqrt();
        let delta = delta2.sqrt();
        (2.0 * delta * s - delta2, delta / s)
    } else {
        (chi2, 1.0)
    }
}

/// Robust (or plain) cost of the active observations; an observation behind its camera costs
/// a large constant so a step moving points behind cameras is rejected.
pub fn total_cost(
    problem: &BundleProblem,
    state: &LmState,
    active: &[bool],
    settings: &LocalBaSettings,
    robust: bool,
) -> f64 {
    let mut cost = 0.0;
    for (obs, _) in problem.observations.iter().zip(active).filter(|(_, a)| **a) {
        match observation_chi2(
            &state.poses[obs.keyframe],
            &state.points[obs.point],
            obs,
            &problem.intrinsics,
        ) {
            Some(chi2) if robust => cost += huber(chi2, gate(obs, settings)).0,
            Some(chi2) => cost += chi2,
            None => cost += 1e6,
        }
    }
    cost
}

/// The hand-written sparse Schur-complement Levenberg-Marquardt solver.
#[derive(Debug)]
pub struct SchurLm<'a> {
    problem: &'a BundleProblem,
    /// Slot of each pose among the free ones.
    pose_slot: Vec<Option<usize>>,
    free_count: usize,
    /// Observations grouped by point (indices into `problem.observations`).
    by_point: Vec<Vec<usize>>,
    lambda: Option<f64>,
    settings: LocalBaSettings,
}

impl<'a> SchurLm<'a> {
    /// Prepares the solver for `problem`.
    pub fn new(problem: &'a BundleProblem, settings: LocalBaSettings) -> Self {
        let mut pose_slot = vec![None; problem.poses.len()];
        let mut free_count = 0;
        for (slot, pose) in pose_slot.iter_mut().zip(&problem.poses) {
            if !pose.fixed {
                *slot = Some(free_count);
                free_count += 1;
            }
        }
        let mut by_point = vec![Vec::new(); problem.points.len()];
        for (i, obs) in problem.observations.iter().enumerate() {
            if obs.point < by_point.len() && obs.keyframe < problem.poses.len() {
                by_point[obs.point].push(i);
            }
        }
        Self {
            problem,
            pose_slot,
            free_count,
            by_point,
            lambda: None,
            settings,
        }
    }

    /// The starting state of the problem.
    pub fn initial_state(&self) -> LmState {
        LmState {
            poses: self
                .problem
                .poses
                .iter()
                .map(|p| p.camera_from_world)
                .collect(),
            points: self.problem.points.clone(),
        }
    }

    /// Runs up to `iterations` LM iterations on `state` using the `active` observations, with
    /// or without the Huber kernel; stops early when `abort` is set or when no step improves.
    /// Returns the number of iterations run.
    pub fn run(
        &mut self,
        state: &mut LmState,
        active: &[bool],
        iterations: usize,
        robust: bool,
        abort: Option<&AtomicBool>,
    ) -> usize {
        let problem = self.problem;
        let k = &problem.intrinsics;
        let n = self.free_count;
        let mut done = 0;
        let mut cost = total_cost(problem, state, active, &self.settings, robust);
        // Per-observation pose-point block, reused across iterations.
        let mut hpl: Vec<Matrix6x3<f64>> = vec![Matrix6x3::zeros(); problem.observations.len()];
        let mut converged = false;
        while done < iterations {
            if abort.is_some_and(|a| a.load(Ordering::Relaxed)) {
                break;
            }
            done += 1;
            // Linearise.
            let mut hpp = vec![Matrix6::<f64>::zeros(); n];
            let mut gp = vec![Vector6::<f64>::zeros(); n];
            let mut hll = vec![Matrix3::<f64>::zeros(); problem.points.len()];
            let mut gl = vec![Vector3::<f64>::zeros(); problem.points.len()];
            let mut max_diag: f64 = 0.0;
            for (i, obs) in problem.observations.iter().enumerate() {
                hpl[i] = Matrix6x3::zeros();
                if !active[i] {
                    continue;
                }
                let Some((e, j_pose, j_point)) = linearise_observation(
                    &state.poses[obs.keyframe],
                    &state.points[obs.point],
                    obs,
                    k,
                ) else {
                    continue;
                };
                let chi2 = e.norm_squared() * obs.inv_sigma2;
                let weight = if robust {
                    huber(chi2, gate(obs, &self.settings)).1
                } else {
                    1.0
                };
                let w = weight * obs.inv_sigma2;
                let jlt = j_point.transpose() * w;
                hll[obs.point] += jlt * j_point;
                gl[obs.point] += jlt * e;
                if let Some(slot) = self.pose_slot[obs.keyframe] {
                    let jpt = j_pose.transpose() * w;
                    hpp[slot] += jpt * j_pose;
                    gp[slot] += jpt * e;
                    hpl[i] = jpt * j_point;
                }
            }
            for h in &hpp {
                for d in 0..6 {
                    max_diag = max_diag.max(h[(d, d)]);
                }
            }
            for h in &hll {
                for d in 0..3 {
                    max_diag = max_diag.max(h[(d, d)]);
                }
            }
            let lambda = *self
                .lambda
                .get_or_insert(self.settings.initial_lambda * max_diag.max(1e-12));
            // Try steps with increasing damping until one lowers the cost.
            let mut accepted = false;
            for _ in 0..10 {
                let lambda_now = self.lambda.unwrap_or(lambda);
                let Some((dp, dl)) =
                    self.solve_damped(&hpp, &gp, &hll, &gl, &hpl, active, lambda_now)
                else {
                    self.lambda = Some(lambda_now * 10.0);
                    continue;
                };
                let candidate = apply_step(state, &self.pose_slot, &dp, &dl);
                let new_cost = total_cost(problem, &candidate, active, &self.settings, robust);
                if new_cost.is_finite() && new_cost < cost {
                    let relative = (cost - new_cost) / cost.max(1e-300);
                    *state = candidate;
                    cost = new_cost;
                    self.lambda = Some((lambda_now / 10.0).max(1e-12));
                    accepted = true;
                    converged = relative < self.settings.min_relative_decrease;
                    break;
                }
                self.lambda = Some(lambda_now * 10.0);
            }
            if !accepted || converged {
                break;
            }
        }
        done
    }

    /// Solves the damped normal equations by eliminating the points; `None` when the reduced
    /// system is not positive definite.
    #[allow(clippy::too_many_arguments)]
    fn solve_damped(
        &self,
        hpp: &[Matrix6<f64>],
        gp: &[Vector6<f64>],
        hll: &[Matrix3<f64>],
        gl: &[Vector3<f64>],
        hpl: &[Matrix6x3<f64>],
        active: &[bool],
        lambda: f64,
    ) -> Option<(DVector<f64>, Vec<Vector3<f64>>)> {
        let problem = self.problem;
        let n = self.free_count;
        // Upper-triangle 6x6 blocks of the reduced system, row-major over (a, b >= a).
        let mut blocks = vec![Matrix6::<f64>::zeros(); n * n];
        let mut rhs = DVector::<f64>::zeros(6 * n);
        for j in 0..n {
            let mut block = hpp[j];
            for d in 0..6 {
                block[(d, d)] += lambda;
            }
            blocks[j * n + j] = block;
            rhs.fixed_rows_mut::<6>(6 * j).copy_from(&(-gp[j]));
        }
        let mut hll_inv = vec![Matrix3::<f64>::zeros(); problem.points.len()];
        let mut slots: Vec<(usize, usize, Matrix6x3<f64>)> = Vec::new();
        for (i, observations) in self.by_point.iter().enumerate() {
            let mut h = hll[i];
            for d in 0..3 {
                h[(d, d)] += lambda;
            }
            let Some(inv) = h.try_inverse() else {
                continue;
            };
            if !inv.iter().all(|x| x.is_finite()) {
                continue;
            }
            hll_inv[i] = inv;
            if n == 0 {
                continue;
            }
            slots.clear();
            slots.extend(
                observations
                    .iter()
                    .filter(|&&o| active[o])
                    .filter_map(|&o| {
                        self.pose_slot[problem.observations[o].keyframe]
                            .map(|s| (o, s, hpl[o] * inv))
                    }),
            );
            for (ka, &(oa, a, ref wa)) in slots.iter().enumerate() {
                let mut r = rhs.fixed_rows_mut::<6>(6 * a);
                r += wa * gl[i];
                for &(ob, b, ref wb) in &slots[ka..] {
                    if b >= a {
                        sub_outer(&mut blocks[a * n + b], wa, &hpl[ob]);
                    } else {
                        sub_outer(&mut blocks[b * n + a], wb, &hpl[oa]);
                    }
                    if a == b && oa != ob {
                        // Two observations of one point by the same keyframe cannot occur in
                        // a map, but keep the block symmetric if they do.
                        sub_outer(&mut blocks[a * n + a], wb, &hpl[oa]);
                    }
                }
            }
        }
        let mut s = DMatrix::<f64>::zeros(6 * n, 6 * n);
        for a in 0..n {
            for b in a..n {
                let block = &blocks[a * n + b];
                s.fixed_view_mut::<6, 6>(6 * a, 6 * b).copy_from(block);
                if a != b {
                    s.fixed_view_mut::<6, 6>(6 * b, 6 * a)
                        .copy_from(&block.transpose());
                }
            }
        }
        let dp = if n > 0 {
            let chol = s.cholesky()?;
            chol.solve(&rhs)
        } else {
            DVector::zeros(0)
        };
        if !dp.iter().all(|x| x.is_finite()) {
            return None;
        }
        let mut dl = vec![Vector3::zeros(); problem.points.len()];
        for (i, observations) in self.by_point.iter().enumerate() {
            let mut r = -gl[i];
            for &o in observations {
                if !active[o] {
                    continue;
                }
                if let Some(slot) = self.pose_slot[problem.observations[o].keyframe] {
                    r -= hpl[o].transpose() * dp.fixed_rows::<6>(6 * slot);
                }
            }
            dl[i] = hll_inv[i] * r;
        }
        Some((dp, dl))
    }
}

/// `block -= a · bᵀ` for 6x3 `a`, `b` (column-major slices; the inner loop vectorises).
#[inline(always)]
fn sub_outer(block: &mut Matrix6<f64>, a: &Matrix6x3<f64>, b: &Matrix6x3<f64>) {
    let a = a.as_slice();
    let b = b.as_slice();
    let out = block.as_mut_slice();
    for c in 0..6 {
        let (b0, b1, b2) = (b[c], b[6 + c], b[12 + c]);
        let column = &mut out[6 * c..6 * c + 6];
        for r in 0..6 {
            column[r] -= a[r] * b0 + a[6 + r] * b1 + a[12 + r] * b2;
        }
    }
}

fn apply_step(
    state: &LmState,
    pose_slot: &[Option<usize>],
    dp: &DVector<f64>,
    dl: &[Vector3<f64>],
) -> LmState {
    let poses = state
        .poses
        .iter()
        .zip(pose_slot)
        .map(|(pose, slot)| match slot {
            Some(j) => {
                let xi = Vector6::from_iterator(dp.fixed_rows::<6>(6 * j).iter().copied());
                renormalized(&(exp_se3(&xi) * pose))
            }
            None => *pose,
        })
        .collect();
    let points = state.points.iter().zip(dl).map(|(p, d)| p + d).collect();
    LmState { poses, points }
}

/// Marks the observations whose χ² exceeds the gate or whose point is behind the camera.
pub fn classify_observations(
    problem: &BundleProblem,
    state: &LmState,
    settings: &LocalBaSettings,
) -> Vec<bool> {
    problem
        .observations
        .iter()
        .map(|obs| {
            observation_chi2(
                &state.poses[obs.keyframe],
                &state.points[obs.point],
                obs,
                &problem.intrinsics,
            )
            .is_some_and(|chi2| chi2 <= gate(obs, settings))
        })
        .collect()
}

fn valid_observation(problem: &BundleProblem, obs: &BundleObservation) -> bool {
    obs.keyframe < problem.poses.len()
        && obs.point < problem.points.len()
        && obs.u.is_finite()
        && obs.v.is_finite()
        && obs.right_u.is_none_or(f64::is_finite)
        && obs.inv_sigma2.is_finite()
        && obs.inv_sigma2 > 0.0
        && problem.points[obs.point]
            .coords
            .iter()
            .all(|c| c.is_finite())
}

/// ORB-SLAM2's local bundle adjustment schedule (module docs). Invalid observations (NaN,
/// out-of-range indices) are ignored and reported as outliers.
pub fn local_bundle_adjustment(
    problem: &BundleProblem,
    settings: &LocalBaSettings,
    abort: Option<&AtomicBool>,
) -> BundleResult {
    let valid: Vec<bool> = problem
        .observations
        .iter()
        .map(|o| valid_observation(problem, o))
        .collect();
    // Invalid observations are dropped from the working copy (and reported as outliers);
    // points with a non-finite start get no valid observation and are returned unchanged.
    let kept: Vec<usize> = (0..problem.observations.len())
        .filter(|&i| valid[i])
        .collect();
    let safe = BundleProblem {
        poses: problem.poses.clone(),
        points: problem
            .points
            .iter()
            .map(|p| {
                if p.coords.iter().all(|c| c.is_finite()) {
                    *p
                } else {
                    Point3::origin()
                }
            })
            .collect(),
        observations: kept.iter().map(|&i| problem.observations[i]).collect(),
        intrinsics: problem.intrinsics,
    };
    let all = vec![true; safe.observations.len()];
    let mut solver = SchurLm::new(&safe, *settings);
    let mut state = solver.initial_state();
    let initial_cost = total_cost(&safe, &state, &all, settings, true);
    let mut iterations = solver.run(&mut state, &all, settings.first_iterations, true, abort);
    let mut aborted = abort.is_some_and(|a| a.load(Ordering::Relaxed));
    if !aborted {
        let active = classify_observations(&safe, &state, settings);
        let mut second = SchurLm::new(&safe, *settings);
        iterations += second.run(
            &mut state,
            &active,
            settings.second_iterations,
            false,
            abort,
        );
        aborted = abort.is_some_and(|a| a.load(Ordering::Relaxed));
    }
    let safe_inliers = classify_observations(&safe, &state, settings);
    let final_cost = total_cost(&safe, &state, &safe_inliers, settings, false);
    let mut inliers = vec![false; problem.observations.len()];
    for (k, &i) in kept.iter().enumerate() {
        inliers[i] = safe_inliers[k];
    }
    let mut points = state.points;
    for (out, original) in points.iter_mut().zip(&problem.points) {
        if !original.coords.iter().all(|c| c.is_finite()) {
            *out = *original;
        }
    }
    BundleResult {
        camera_from_world: state.poses,
        points,
        inliers,
        iterations,
        initial_cost,
        final_cost,
        aborted,
    }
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

    /// Cameras on a 0.1 m-step arc looking at a box of points 1.5-4 m away; exact observations.
    fn scene(seed: u64, cameras: usize, points: usize, depth_every: usize) -> BundleProblem {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let poses: Vec<BundlePose> = (0..cameras)
            .map(|i| {
                let t = i as f64;
                let world_from_camera = Isometry3::from_parts(
                    Translation3::new(0.1 * t, 0.03 * t, 0.02 * t),
                    UnitQuaternion::from_euler_angles(0.01 * t, -0.02 * t, 0.005 * t),
                );
                BundlePose {
                    camera_from_world: world_from_camera.inverse(),
                    fixed: false,
                }
            })
            .collect();
        let pts: Vec<Point3<f64>> = (0..points)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.5..2.0),
                    rng.random_range(-1.0..1.2),
                    rng.random_range(1.5..4.0),
                )
            })
            .collect();
        let mut observations = Vec::new();
        for (j, p) in pts.iter().enumerate() {
            for (i, pose) in poses.iter().enumerate() {
                let c = pose.camera_from_world * p;
                let u = K.fx * c.x / c.z + K.cx;
                let v = K.fy * c.y / c.z + K.cy;
                if c.z > 0.2 && (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v) {
                    observations.push(BundleObservation {
                        keyframe: i,
                        point: j,
                        u,
                        v,
                        right_u: ((i + j) % depth_every == 0).then_some(u - K.bf / c.z),
                        inv_sigma2: 1.0 / 1.2f64.powi(2 * ((i + 2 * j) % 3) as i32),
                    });
                }
            }
        }
        BundleProblem {
            poses,
            points: pts,
            observations,
            intrinsics: K,
        }
    }

    fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        ((a.inverse() * b).to_homogeneous() - nalgebra::Matrix4::identity())
            .abs()
            .max()
    }

    #[test]
    fn recovers_exact_solution_from_perturbed_start() {
        let truth = scene(3, 8, 400, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut problem = truth.clone();
        problem.poses[0].fixed = true;
        problem.poses[1].fixed = true;
        for pose in problem.poses.iter_mut().skip(2) {
            let xi = Vector6::from_fn(|_, _| rng.random_range(-0.01..0.01));
            pose.camera_from_world = exp_se3(&xi) * pose.camera_from_world;
        }
        for p in &mut problem.points {
            *p += Vector3::from_fn(|_, _| rng.random_range(-0.02..0.02));
        }
        let settings = LocalBaSettings {
            first_iterations: 10,
            second_iterations: 20,
            ..LocalBaSettings::default()
        };
        let result = local_bundle_adjustment(&problem, &settings, None);
        assert!(result.inliers.iter().all(|&i| i));
        for (est, t) in result.camera_from_world.iter().zip(&truth.poses) {
            assert!(pose_error(est, &t.camera_from_world) < 1e-6);
        }
        // Every point seen twice or with depth is determined.
        for (j, (est, t)) in result.points.iter().zip(&truth.points).enumerate() {
            let obs: Vec<_> = truth.observations.iter().filter(|o| o.point == j).collect();
            if obs.len() >= 2 || obs.iter().any(|o| o.right_u.is_some()) {
                assert!((est - t).norm() < 1e-6, "{est} vs {t}");
            }
        }
        assert!(result.final_cost < 1e-8 && result.initial_cost > 1.0);
        // Fixed poses did not move.
        assert_eq!(
            result.camera_from_world[0],
            problem.poses[0].camera_from_world
        );
    }

    #[test]
    fn flags_gross_outliers_and_keeps_accuracy() {
        let truth = scene(5, 10, 600, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut problem = truth.clone();
        problem.poses[0].fixed = true;
        for pose in problem.poses.iter_mut().skip(1) {
            let xi = Vector6::from_fn(|_, _| rng.random_range(-0.005..0.005));
            pose.camera_from_world = exp_se3(&xi) * pose.camera_from_world;
        }
        let mut gross = vec![false; problem.observations.len()];
        for (i, obs) in problem.observations.iter_mut().enumerate() {
            let nu = rng.random_range(-0.5..0.5);
            obs.u += nu;
            obs.v += rng.random_range(-0.5..0.5);
            obs.right_u = obs.right_u.map(|r| r + nu + rng.random_range(-0.3..0.3));
            if i % 23 == 0 {
                obs.u += rng.random_range(15.0..40.0);
                gross[i] = true;
            }
        }
        let result = local_bundle_adjustment(&problem, &LocalBaSettings::default(), None);
        for (i, &g) in gross.iter().enumerate() {
            if g {
                assert!(!result.inliers[i], "gross outlier {i} kept");
            }
        }
        let kept = result.inliers.iter().filter(|&&i| i).count();
        assert!(kept as f64 > 0.9 * problem.observations.len() as f64);
        for (est, t) in result.camera_from_world.iter().zip(&truth.poses).skip(1) {
            let dt = (est.inverse().translation.vector
                - t.camera_from_world.inverse().translation.vector)
                .norm();
            assert!(dt < 2e-3, "translation error {dt}");
        }
    }

    #[test]
    fn abort_flag_stops_before_the_first_iteration() {
        let problem = scene(1, 4, 100, 2);
        let abort = AtomicBool::new(true);
        let result = local_bundle_adjustment(&problem, &LocalBaSettings::default(), Some(&abort));
        assert!(result.aborted);
        assert_eq!(result.iterations, 0);
        assert_eq!(result.points, problem.points);
    }

    #[test]
    fn abort_flag_raised_by_another_thread_interrupts_a_running_adjustment() {
        let problem = crate::optimize::synthetic::SyntheticBundle {
            points: 4000,
            ..Default::default()
        }
        .generate()
        .problem;
        let abort = std::sync::Arc::new(AtomicBool::new(false));
        let raiser = {
            let abort = abort.clone();
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_millis(1));
                abort.store(true, Ordering::SeqCst);
            })
        };
        let result = local_bundle_adjustment(&problem, &LocalBaSettings::default(), Some(&abort));
        raiser.join().expect("raiser thread");
        let full = local_bundle_adjustment(&problem, &LocalBaSettings::default(), None);
        // The flag went up while the adjustment was running (it takes far longer than 1 ms).
        assert!(result.aborted);
        assert!(
            result.iterations < full.iterations,
            "{} vs {}",
            result.iterations,
            full.iterations
        );
        assert!(!full.aborted);
    }

    #[test]
    fn invalid_observations_are_outliers_not_panics() {
        let mut problem = scene(1, 3, 50, 2);
        problem.observations[0].u = f64::NAN;
        problem.observations[1].point = 10_000;
        problem.points[5] = Point3::new(f64::NAN, 0.0, 1.0);
        let result = local_bundle_adjustment(&problem, &LocalBaSettings::default(), None);
        assert!(!result.inliers[0] && !result.inliers[1]);
        assert!(result.points[5].x.is_nan());
        assert!(result.camera_from_world.iter().all(|p| p
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())));
    }
}
