//! One local bundle adjustment on the same synthetic problem (10 free + 3 fixed keyframes,
//! 2000 points, RGB-D observations with level-scaled noise and 3% gross outliers; see
//! `sg_tracking::optimize::synthetic`).
//!
//! - `schur_lm_nalgebra/orb_slam2_schedule`: what local mapping runs (5 robust iterations,
//!   outlier removal, up to 10 plain iterations).
//! - `*/huber_15`: every candidate on the same single pass, Huber kernel (δ² = χ² gate on the
//!   whitened residual), at most 15 LM iterations, from the same start: the hand-written sparse
//!   Schur LM, and with `--features solver-comparison` apex-solver (explicit sparse Schur),
//!   factrs and tiny-solver (both sparse Cholesky of the full system, autodiff Jacobians).
//!
//! Accuracy is printed before the timings: the robust cost of the result under the same cost
//! function, RMS camera-centre error of the free poses and RMS point error against the exact
//! truth.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo bench -p sg-tracking --bench local_ba [--features solver-comparison]
//! ```

#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Isometry3;
use sg_tracking::optimize::local_ba::{total_cost, LmState};
use sg_tracking::optimize::synthetic::{SyntheticBundle, SyntheticProblem};
use sg_tracking::optimize::{local_bundle_adjustment, BundleProblem, LocalBaSettings, SchurLm};

/// The single-pass robust solve with the hand-written solver.
fn schur_huber(problem: &BundleProblem, iterations: usize) -> LmState {
    let settings = LocalBaSettings::default();
    let mut lm = SchurLm::new(problem, settings);
    let mut state = lm.initial_state();
    let all = vec![true; problem.observations.len()];
    lm.run(&mut state, &all, iterations, true, None);
    state
}

fn report(name: &str, synthetic: &SyntheticProblem, state: &LmState) {
    let problem = &synthetic.problem;
    let all = vec![true; problem.observations.len()];
    let cost = total_cost(problem, state, &all, &LocalBaSettings::default(), true);
    println!(
        "{name}: robust cost {cost:.1}, pose RMSE {:.6} m, point RMSE {:.6} m",
        synthetic.pose_rmse(&state.poses),
        synthetic.point_rmse(&state.points)
    );
}

fn bench(c: &mut Criterion) {
    let synthetic = SyntheticBundle::default().generate();
    let problem = &synthetic.problem;
    let settings = LocalBaSettings::default();
    println!(
        "problem: {} poses ({} free), {} points, {} observations ({} gross outliers)",
        problem.poses.len(),
        problem.poses.iter().filter(|p| !p.fixed).count(),
        problem.points.len(),
        problem.observations.len(),
        synthetic.outliers.iter().filter(|o| **o).count()
    );
    let start = LmState {
        poses: problem.poses.iter().map(|p| p.camera_from_world).collect(),
        points: problem.points.clone(),
    };
    report("start", &synthetic, &start);
    let result = local_bundle_adjustment(problem, &settings, None);
    let flagged = result.inliers.iter().filter(|i| !**i).count();
    let true_flagged = result
        .inliers
        .iter()
        .zip(&synthetic.outliers)
        .filter(|(i, o)| !**i && **o)
        .count();
    report(
        &format!(
            "schur_lm_nalgebra/orb_slam2_schedule ({} iterations, {flagged} flagged, {true_flagged} of them true outliers)",
            result.iterations
        ),
        &synthetic,
        &LmState {
            poses: result.camera_from_world.clone(),
            points: result.points.clone(),
        },
    );
    report(
        "schur_lm_nalgebra/huber_15",
        &synthetic,
        &schur_huber(problem, 15),
    );
    #[cfg(feature = "solver-comparison")]
    let factrs_ok = {
        match candidates::apex(problem, 15) {
            Ok(state) => report("apex_solver/huber_15", &synthetic, &state),
            Err(e) => println!("apex_solver/huber_15: failed: {e}"),
        }
        // factrs panics on this problem (see `candidates::factrs`); report it and go on.
        let ok = match std::panic::catch_unwind(|| candidates::factrs(problem, 15)) {
            Ok(Ok(state)) => {
                report("factrs/huber_15", &synthetic, &state);
                true
            }
            Ok(Err(e)) => {
                println!("factrs/huber_15: failed: {e}");
                false
            }
            Err(_) => {
                println!("factrs/huber_15: panicked (message above)");
                false
            }
        };
        match candidates::tiny(problem, 15) {
            Ok(state) => report("tiny_solver/huber_15", &synthetic, &state),
            Err(e) => println!("tiny_solver/huber_15: failed: {e}"),
        }
        ok
    };
    let mut group = c.benchmark_group("local_ba");
    group.sample_size(10);
    group.bench_function("schur_lm_nalgebra/orb_slam2_schedule", |b| {
        b.iter(|| local_bundle_adjustment(problem, &settings, None))
    });
    group.bench_function("schur_lm_nalgebra/huber_15", |b| {
        b.iter(|| schur_huber(problem, 15))
    });
    #[cfg(feature = "solver-comparison")]
    {
        group.bench_function("apex_solver/huber_15", |b| {
            b.iter(|| candidates::apex(problem, 15))
        });
        if factrs_ok {
            group.bench_function("factrs/huber_15", |b| {
                b.iter(|| candidates::factrs(problem, 15))
            });
        }
        group.bench_function("tiny_solver/huber_15", |b| {
            b.iter(|| candidates::tiny(problem, 15))
        });
    }
    group.finish();
}

/// Whitening factor and Huber δ of an observation.
#[allow(dead_code)]
fn weights(obs: &sg_tracking::optimize::BundleObservation) -> (f64, f64) {
    let settings = LocalBaSettings::default();
    let gate = if obs.right_u.is_some() {
        settings.chi2_stereo
    } else {
        settings.chi2_mono
    };
    (obs.inv_sigma2.sqrt(), gate.sqrt())
}

#[allow(dead_code)]
fn isometry_from_matrix(m: &nalgebra::Matrix4<f64>) -> Isometry3<f64> {
    let rotation =
        nalgebra::Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

#[cfg(feature = "solver-comparison")]
mod candidates {
    use super::*;
    use nalgebra::Point3;
    use sg_tracking::optimize::{BundleObservation, StereoIntrinsics};

    // ---------------------------------------------------------------- apex-solver
    use apex_solver::apex_manifolds::se3::SE3 as ApexSe3;
    use apex_solver::apex_manifolds::{LieGroup, ManifoldType};
    use apex_solver::core::loss_functions::HuberLoss as ApexHuber;
    use apex_solver::core::problem::Problem as ApexProblem;
    use apex_solver::linalg::{JacobianMode, LinearSolverType};
    use apex_solver::optimizer::levenberg_marquardt::{
        LevenbergMarquardt, LevenbergMarquardtConfig,
    };
    use faer::prelude::ReborrowMut;

    struct ApexRgbd {
        obs: BundleObservation,
        k: StereoIntrinsics,
        sqrt_info: f64,
    }

    impl apex_solver::Factor for ApexRgbd {
        fn linearize(
            &self,
            params: &[&[f64]],
            residual: &mut [f64],
            jacobian: Option<faer::mat::MatMut<'_, f64>>,
        ) {
            let pose = ApexSe3::from_param_slice(params[0]);
            let p_world = nalgebra033::Vector3::new(params[1][0], params[1][1], params[1][2]);
            let mut j_pose = ApexSe3::zero_jacobian();
            let mut j_point = nalgebra033::Matrix3::zeros();
            let p = pose.act(&p_world, Some(&mut j_pose), Some(&mut j_point));
            let dim = self.residual_dim();
            if p.z <= 1e-6 {
                for r in residual.iter_mut() {
                    *r = 1e3;
                }
                if let Some(mut jac) = jacobian {
                    for r in 0..dim {
                        for c in 0..9 {
                            *jac.rb_mut().get_mut(r, c) = 0.0;
                        }
                    }
                }
                return;
            }
            let k = &self.k;
            let inv_z = 1.0 / p.z;
            let u = k.fx * p.x * inv_z + k.cx;
            let v = k.fy * p.y * inv_z + k.cy;
            residual[0] = self.sqrt_info * (u - self.obs.u);
            residual[1] = self.sqrt_info * (v - self.obs.v);
            let mut d_proj = nalgebra033::Matrix3::zeros();
            d_proj[(0, 0)] = k.fx * inv_z;
            d_proj[(0, 2)] = -k.fx * p.x * inv_z * inv_z;
            d_proj[(1, 1)] = k.fy * inv_z;
            d_proj[(1, 2)] = -k.fy * p.y * inv_z * inv_z;
            if let Some(ur) = self.obs.right_u {
                residual[2] = self.sqrt_info * (u - k.bf * inv_z - ur);
                d_proj[(2, 0)] = d_proj[(0, 0)];
                d_proj[(2, 2)] = d_proj[(0, 2)] + k.bf * inv_z * inv_z;
            }
            if let Some(mut jac) = jacobian {
                let jp = d_proj * j_pose.fixed_view::<3, 6>(0, 0);
                let jl = d_proj * j_point;
                for r in 0..dim {
                    for c in 0..6 {
                        *jac.rb_mut().get_mut(r, c) = self.sqrt_info * jp[(r, c)];
                    }
                    for c in 0..3 {
                        *jac.rb_mut().get_mut(r, 6 + c) = self.sqrt_info * jl[(r, c)];
                    }
                }
            }
        }

        fn residual_dim(&self) -> usize {
            if self.obs.right_u.is_some() {
                3
            } else {
                2
            }
        }

        fn jacobian_shape(&self) -> (usize, usize) {
            (self.residual_dim(), 9)
        }
    }

    pub fn apex(problem: &BundleProblem, iterations: usize) -> Result<LmState, String> {
        let mut p = ApexProblem::new(JacobianMode::Sparse);
        let mut pose_keys = Vec::new();
        for pose in &problem.poses {
            let t = pose.camera_from_world.translation.vector;
            let q = pose.camera_from_world.rotation;
            let key = p.add_variable(
                ManifoldType::SE3,
                nalgebra033::DVector::from_vec(vec![t.x, t.y, t.z, q.w, q.i, q.j, q.k]),
            );
            if pose.fixed {
                for d in 0..6 {
                    p.fix_variable(key, d);
                }
            }
            pose_keys.push(key);
        }
        let mut point_keys = Vec::new();
        for point in &problem.points {
            let key = p.add_variable(
                ManifoldType::RN,
                nalgebra033::DVector::from_vec(vec![point.x, point.y, point.z]),
            );
            p.mark_for_elimination(key);
            point_keys.push(key);
        }
        for obs in &problem.observations {
            let (sqrt_info, delta) = weights(obs);
            let loss = ApexHuber::new(delta).map_err(|e| e.to_string())?;
            p.add_residual_block(
                &[pose_keys[obs.keyframe], point_keys[obs.point]],
                Box::new(ApexRgbd {
                    obs: *obs,
                    k: problem.intrinsics,
                    sqrt_info,
                }),
                Some(Box::new(loss)),
            );
        }
        let config = LevenbergMarquardtConfig::for_bundle_adjustment()
            .with_linear_solver_type(LinearSolverType::ExplicitSparseSchur)
            .with_max_iterations(iterations);
        let mut solver = LevenbergMarquardt::with_config(config);
        let result = solver.optimize(&mut p).map_err(|e| e.to_string())?;
        let poses = pose_keys
            .iter()
            .map(|k| {
                let s = result.parameters[*k].as_param_slice();
                Isometry3::from_parts(
                    nalgebra::Translation3::new(s[0], s[1], s[2]),
                    nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                        s[3], s[4], s[5], s[6],
                    )),
                )
            })
            .collect();
        let points = point_keys
            .iter()
            .map(|k| {
                let s = result.parameters[*k].as_param_slice();
                Point3::new(s[0], s[1], s[2])
            })
            .collect();
        Ok(LmState { poses, points })
    }

    // ---------------------------------------------------------------- factrs
    use factrs::core::{Graph, Huber, LevenMarquardt, Values, SE3, SO3};
    use factrs::linalg::{Const, ForwardProp, Numeric, VectorX};
    use factrs::residuals::{Residual1, Residual2};
    use factrs::traits::{Optimizer, Variable};
    use factrs::variables::{MatrixLieGroup, VectorVar3};

    use factrs::assign_symbols;
    assign_symbols!(X: SE3; L: VectorVar3);

    fn project<T: Numeric>(
        p: nalgebra::Vector3<T>,
        obs: &BundleObservation,
        k: &StereoIntrinsics,
        sqrt_info: f64,
    ) -> VectorX<T> {
        let c = |x: f64| T::from_subset(&x);
        let inv_z = T::one() / p.z;
        let u = c(k.fx) * p.x * inv_z + c(k.cx);
        let v = c(k.fy) * p.y * inv_z + c(k.cy);
        let s = c(sqrt_info);
        match obs.right_u {
            Some(ur) => VectorX::from_vec(vec![
                s * (u - c(obs.u)),
                s * (v - c(obs.v)),
                s * (u - c(k.bf) * inv_z - c(ur)),
            ]),
            None => VectorX::from_vec(vec![s * (u - c(obs.u)), s * (v - c(obs.v))]),
        }
    }

    #[derive(Clone, Debug)]
    struct FactrsRgbd<const D: usize> {
        obs: BundleObservation,
        k: StereoIntrinsics,
        sqrt_info: f64,
    }

    #[factrs::mark]
    impl<const D: usize> Residual2 for FactrsRgbd<D> {
        type Differ = ForwardProp<Const<9>>;
        type V1 = SE3;
        type V2 = VectorVar3;
        type DimIn = Const<9>;
        type DimOut = Const<D>;

        fn residual2<T: Numeric>(&self, pose: SE3<T>, point: VectorVar3<T>) -> VectorX<T> {
            let p = pose.apply(point.0.as_view());
            project(p, &self.obs, &self.k, self.sqrt_info)
        }
    }

    /// An observation by a fixed keyframe: the pose is a constant of the residual.
    #[derive(Clone, Debug)]
    struct FactrsRgbdFixed<const D: usize> {
        obs: BundleObservation,
        k: StereoIntrinsics,
        sqrt_info: f64,
        pose: SE3,
    }

    #[factrs::mark]
    impl<const D: usize> Residual1 for FactrsRgbdFixed<D> {
        type Differ = ForwardProp<Const<3>>;
        type V1 = VectorVar3;
        type DimIn = Const<3>;
        type DimOut = Const<D>;

        fn residual1<T: Numeric>(&self, point: VectorVar3<T>) -> VectorX<T> {
            let pose = self.pose.cast::<T>();
            let p = pose.apply(point.0.as_view());
            project(p, &self.obs, &self.k, self.sqrt_info)
        }
    }

    fn factrs_pose(pose: &Isometry3<f64>) -> SE3 {
        let q = pose.rotation;
        let t = pose.translation.vector;
        SE3::from_rot_trans(
            SO3::from_xyzw(q.i, q.j, q.k, q.w),
            nalgebra::Vector3::new(t.x, t.y, t.z),
        )
    }

    pub fn factrs(problem: &BundleProblem, iterations: usize) -> Result<LmState, String> {
        use factrs::containers::FactorBuilder;
        let mut values = Values::new();
        for (i, pose) in problem.poses.iter().enumerate() {
            if !pose.fixed {
                values.insert(X(i as u32), factrs_pose(&pose.camera_from_world));
            }
        }
        for (j, p) in problem.points.iter().enumerate() {
            values.insert(L(j as u32), VectorVar3::new(p.x, p.y, p.z));
        }
        let mut graph = Graph::new();
        for obs in &problem.observations {
            let (sqrt_info, delta) = weights(obs);
            let k = problem.intrinsics;
            let pose = &problem.poses[obs.keyframe];
            let x = X(obs.keyframe as u32);
            let l = L(obs.point as u32);
            let factor = match (obs.right_u.is_some(), pose.fixed) {
                (true, false) => FactorBuilder::new2(
                    FactrsRgbd::<3> {
                        obs: *obs,
                        k,
                        sqrt_info,
                    },
                    x,
                    l,
                )
                .robust(Huber::new(delta))
                .build(),
                (false, false) => FactorBuilder::new2(
                    FactrsRgbd::<2> {
                        obs: *obs,
                        k,
                        sqrt_info,
                    },
                    x,
                    l,
                )
                .robust(Huber::new(delta))
                .build(),
                (true, true) => FactorBuilder::new1(
                    FactrsRgbdFixed::<3> {
                        obs: *obs,
                        k,
                        sqrt_info,
                        pose: factrs_pose(&pose.camera_from_world),
                    },
                    l,
                )
                .robust(Huber::new(delta))
                .build(),
                (false, true) => FactorBuilder::new1(
                    FactrsRgbdFixed::<2> {
                        obs: *obs,
                        k,
                        sqrt_info,
                        pose: factrs_pose(&pose.camera_from_world),
                    },
                    l,
                )
                .robust(Huber::new(delta))
                .build(),
            };
            graph.add_factor(factor);
        }
        let mut params = factrs::optimizers::LevenParams::default();
        params.base.max_iterations = iterations;
        // factrs 0.3 on this problem: with diagonal (Marquardt) damping it panics in
        // `LevenMarquardt::step` (`jtj[(i, i)]` on the sparse JᵀJ is None: unwrap at
        // levenberg_marquardt.rs:142); with identity damping the first Cholesky fails
        // (`NonPositivePivot`, solvers.rs:61, a panic): its initial λ is a private 1e-10 and the
        // problem has points seen once without depth (rank-deficient blocks that every other
        // candidate's damping handles).
        params.diagonal_damping = false;
        let mut opt = LevenMarquardt::new(params, graph);
        let result = match opt.optimize(values) {
            Ok(v) => v,
            Err(factrs::optimizers::OptError::MaxIterations(v)) => v,
            Err(e) => return Err(format!("{e:?}")),
        };
        let poses = problem
            .poses
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                if pose.fixed {
                    Ok(pose.camera_from_world)
                } else {
                    let v: &SE3 = result.get(X(i as u32)).ok_or("missing pose")?;
                    Ok(isometry_from_matrix(&v.to_matrix()))
                }
            })
            .collect::<Result<Vec<_>, String>>()?;
        let points = (0..problem.points.len())
            .map(|j| {
                let v: &VectorVar3 = result.get(L(j as u32)).ok_or("missing point")?;
                Ok(Point3::new(v.0[0], v.0[1], v.0[2]))
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(LmState { poses, points })
    }

    // ---------------------------------------------------------------- tiny-solver
    use std::collections::HashMap;
    use tiny_solver::na;

    /// Pose parameters: rotation vector then translation of `T_cw`.
    struct TinyRgbd {
        obs: BundleObservation,
        k: StereoIntrinsics,
        sqrt_info: f64,
        /// `Some` for an observation by a fixed keyframe (then the only parameter is the point).
        fixed_pose: Option<[f64; 6]>,
    }

    impl<T: na::RealField> tiny_solver::factors::Factor<T> for TinyRgbd {
        fn residual_func(&self, params: &[na::DVector<T>]) -> na::DVector<T> {
            let c = |x: f64| T::from_f64(x).unwrap_or_else(T::zero);
            let (pose, point) = match self.fixed_pose {
                Some(p) => (
                    na::DVector::from_iterator(6, p.iter().map(|v| c(*v))),
                    &params[0],
                ),
                None => (params[0].clone(), &params[1]),
            };
            let rotation = na::Rotation3::new(na::Vector3::new(
                pose[0].clone(),
                pose[1].clone(),
                pose[2].clone(),
            ));
            let p = rotation
                * na::Vector3::new(point[0].clone(), point[1].clone(), point[2].clone())
                + na::Vector3::new(pose[3].clone(), pose[4].clone(), pose[5].clone());
            let k = &self.k;
            let inv_z = T::one() / p.z.clone();
            let u = c(k.fx) * p.x.clone() * inv_z.clone() + c(k.cx);
            let v = c(k.fy) * p.y.clone() * inv_z.clone() + c(k.cy);
            let s = c(self.sqrt_info);
            match self.obs.right_u {
                Some(ur) => na::DVector::from_vec(vec![
                    s.clone() * (u.clone() - c(self.obs.u)),
                    s.clone() * (v - c(self.obs.v)),
                    s * (u - c(k.bf) * inv_z - c(ur)),
                ]),
                None => na::DVector::from_vec(vec![
                    s.clone() * (u - c(self.obs.u)),
                    s * (v - c(self.obs.v)),
                ]),
            }
        }
    }

    fn pose_vector(pose: &Isometry3<f64>) -> [f64; 6] {
        let r = pose.rotation.scaled_axis();
        let t = pose.translation.vector;
        [r.x, r.y, r.z, t.x, t.y, t.z]
    }

    pub fn tiny(problem: &BundleProblem, iterations: usize) -> Result<LmState, String> {
        use tiny_solver::optimizer::Optimizer as _;
        let mut p = tiny_solver::Problem::new();
        let mut initial: HashMap<String, na::DVector<f64>> = HashMap::new();
        for (i, pose) in problem.poses.iter().enumerate() {
            if !pose.fixed {
                initial.insert(
                    format!("x{i}"),
                    na::DVector::from_row_slice(&pose_vector(&pose.camera_from_world)),
                );
            }
        }
        for (j, point) in problem.points.iter().enumerate() {
            initial.insert(
                format!("l{j}"),
                na::DVector::from_row_slice(&[point.x, point.y, point.z]),
            );
        }
        for obs in &problem.observations {
            let (sqrt_info, delta) = weights(obs);
            let pose = &problem.poses[obs.keyframe];
            let dim = if obs.right_u.is_some() { 3 } else { 2 };
            let factor = TinyRgbd {
                obs: *obs,
                k: problem.intrinsics,
                sqrt_info,
                fixed_pose: pose.fixed.then(|| pose_vector(&pose.camera_from_world)),
            };
            let x = format!("x{}", obs.keyframe);
            let l = format!("l{}", obs.point);
            let keys: Vec<&str> = if pose.fixed { vec![&l] } else { vec![&x, &l] };
            p.add_residual_block(
                dim,
                &keys,
                Box::new(factor),
                Some(Box::new(tiny_solver::loss_functions::HuberLoss::new(delta))),
            );
        }
        let options = tiny_solver::optimizer::OptimizerOptions {
            max_iteration: iterations,
            ..Default::default()
        };
        let optimizer = tiny_solver::LevenbergMarquardtOptimizer::default();
        let result = optimizer
            .optimize(&p, &initial, Some(options))
            .ok_or("tiny-solver returned no solution")?;
        let poses = problem
            .poses
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                if pose.fixed {
                    return Ok(pose.camera_from_world);
                }
                let v = result.get(&format!("x{i}")).ok_or("missing pose")?;
                Ok(Isometry3::from_parts(
                    nalgebra::Translation3::new(v[3], v[4], v[5]),
                    nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(
                        v[0], v[1], v[2],
                    )),
                ))
            })
            .collect::<Result<Vec<_>, String>>()?;
        let points = (0..problem.points.len())
            .map(|j| {
                let v = result.get(&format!("l{j}")).ok_or("missing point")?;
                Ok(Point3::new(v[0], v[1], v[2]))
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(LmState { poses, points })
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
