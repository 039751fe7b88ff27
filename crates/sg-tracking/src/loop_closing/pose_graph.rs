//! SE(3) pose-graph optimisation (the essential graph of ORB-SLAM2 without scale, as RGB-D
//! needs): vertices are keyframe poses `T_iw`, an edge `(i, j, T_ij)` measures `T_i T_j⁻¹`;
//! the residual is `e_ij = log(T_ij⁻¹ T_i T_j⁻¹)` (translation first, then rotation, see
//! [`sg_geometry::se3::log_se3`]) with unit information. Gauss-Newton with Levenberg damping on
//! left perturbations `T_i ← exp(δ_i) T_i`, numeric Jacobians (central differences), a dense
//! normal matrix (the essential graph of a room-scale map has at most a few hundred vertices).

use nalgebra::{DMatrix, DVector, Isometry3, Vector6};
use sg_geometry::se3::{exp_se3, log_se3};

/// One relative-pose constraint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEdge {
    /// First vertex (index into the pose list).
    pub i: usize,
    /// Second vertex.
    pub j: usize,
    /// Measured `T_i T_j⁻¹`.
    pub i_from_j: Isometry3<f64>,
    /// Weight of the edge (information scale).
    pub weight: f64,
}

fn residual_of(e: &PoseEdge, ti: &Isometry3<f64>, tj: &Isometry3<f64>) -> Vector6<f64> {
    log_se3(&(e.i_from_j.inverse() * ti * tj.inverse()))
}

fn residual(poses: &[Isometry3<f64>], e: &PoseEdge) -> Vector6<f64> {
    residual_of(e, &poses[e.i], &poses[e.j])
}

/// Total weighted squared error of the graph.
pub fn graph_cost(poses: &[Isometry3<f64>], edges: &[PoseEdge]) -> f64 {
    edges
        .iter()
        .map(|e| e.weight * residual(poses, e).norm_squared())
        .sum()
}

/// Optimises `poses` in place; `fixed[i]` vertices do not move. Returns the final cost.
pub fn optimise_pose_graph(
    poses: &mut [Isometry3<f64>],
    fixed: &[bool],
    edges: &[PoseEdge],
    iterations: usize,
) -> f64 {
    let n = poses.len();
    // Index of each free vertex in the state vector.
    let mut slot = vec![usize::MAX; n];
    let mut free = 0;
    for (i, s) in slot.iter_mut().enumerate() {
        if !fixed.get(i).copied().unwrap_or(false) {
            *s = free;
            free += 1;
        }
    }
    let mut cost = graph_cost(poses, edges);
    if free == 0 || edges.is_empty() {
        return cost;
    }
    let mut lambda = 1e-6;
    let h = 1e-6;
    for _ in 0..iterations {
        let mut hessian = DMatrix::<f64>::zeros(6 * free, 6 * free);
        let mut gradient = DVector::<f64>::zeros(6 * free);
        for e in edges {
            let r = residual(poses, e);
            let mut jacobians: [Option<nalgebra::Matrix6<f64>>; 2] = [None, None];
            for (k, v) in [e.i, e.j].into_iter().enumerate() {
                if slot[v] == usize::MAX {
                    continue;
                }
                let mut jac = nalgebra::Matrix6::zeros();
                for d in 0..6 {
                    let mut delta = Vector6::zeros();
                    delta[d] = h;
                    let plus = exp_se3(&delta) * poses[v];
                    delta[d] = -h;
                    let minus = exp_se3(&delta) * poses[v];
                    let (rp, rm) = if k == 0 {
                        (
                            residual_of(e, &plus, &poses[e.j]),
                            residual_of(e, &minus, &poses[e.j]),
                        )
                    } else {
                        (
                            residual_of(e, &poses[e.i], &plus),
                            residual_of(e, &poses[e.i], &minus),
                        )
                    };
                    jac.set_column(d, &((rp - rm) / (2.0 * h)));
                }
                jacobians[k] = Some(jac);
            }
            let verts = [e.i, e.j];
            for a in 0..2 {
                let Some(ja) = jacobians[a] else { continue };
                let sa = 6 * slot[verts[a]];
                let g = ja.transpose() * r * e.weight;
                for d in 0..6 {
                    gradient[sa + d] += g[d];
                }
                for b in 0..2 {
                    let Some(jb) = jacobians[b] else { continue };
                    let sb = 6 * slot[verts[b]];
                    let block = ja.transpose() * jb * e.weight;
                    for r0 in 0..6 {
                        for c0 in 0..6 {
                            hessian[(sa + r0, sb + c0)] += block[(r0, c0)];
                        }
                    }
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut damped = hessian.clone();
            for d in 0..6 * free {
                damped[(d, d)] += lambda * hessian[(d, d)].max(1e-9) + 1e-12;
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-&gradient));
            let mut candidate = poses.to_vec();
            for v in 0..n {
                if slot[v] == usize::MAX {
                    continue;
                }
                let s = 6 * slot[v];
                let delta = Vector6::new(
                    step[s],
                    step[s + 1],
                    step[s + 2],
                    step[s + 3],
                    step[s + 4],
                    step[s + 5],
                );
                candidate[v] = exp_se3(&delta) * poses[v];
            }
            let new_cost = graph_cost(&candidate, edges);
            if new_cost.is_finite() && new_cost <= cost {
                poses.copy_from_slice(&candidate);
                improved = cost - new_cost > 1e-12 * cost.max(1e-12);
                cost = new_cost;
                lambda = (lambda * 0.1).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    cost
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A square loop of 8 poses whose odometry edges carry a small rotation error; the loop edge
    /// (exact) pulls the drifted chain back: the optimised poses are closer to the truth than the
    /// chained odometry, and the fixed first pose does not move.
    #[test]
    fn loop_edge_removes_drift() {
        let truth: Vec<Isometry3<f64>> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 8.0;
                Isometry3::from_parts(
                    Translation3::new(2.0 * a.cos(), 2.0 * a.sin(), 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
                )
                .inverse()
            })
            .collect();
        let bias = Isometry3::from_parts(
            Translation3::new(0.02, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.01),
        );
        let mut edges = Vec::new();
        let mut chained = vec![truth[0]];
        for k in 1..8 {
            // Measured T_{k-1} T_k^-1 with a bias.
            let measured = truth[k - 1] * truth[k].inverse() * bias;
            edges.push(PoseEdge {
                i: k - 1,
                j: k,
                i_from_j: measured,
                weight: 1.0,
            });
            let previous = chained[k - 1];
            chained.push(measured.inverse() * previous);
        }
        edges.push(PoseEdge {
            i: 7,
            j: 0,
            i_from_j: truth[7] * truth[0].inverse(),
            weight: 1.0,
        });
        let error = |poses: &[Isometry3<f64>]| -> f64 {
            poses
                .iter()
                .zip(&truth)
                .map(|(p, t)| {
                    (p.inverse().translation.vector - t.inverse().translation.vector).norm()
                })
                .fold(0.0, f64::max)
        };
        let before = error(&chained);
        let mut poses = chained.clone();
        let mut fixed = vec![false; 8];
        fixed[0] = true;
        let cost_before = graph_cost(&poses, &edges);
        let cost = optimise_pose_graph(&mut poses, &fixed, &edges, 20);
        let after = error(&poses);
        assert!(cost < 0.1 * cost_before, "{cost} vs {cost_before}");
        assert!(after < 0.5 * before, "{after} vs {before}");
        assert_eq!(poses[0], chained[0]);
    }

    /// With consistent exact edges the truth is a fixed point.
    #[test]
    fn exact_graph_is_a_fixed_point() {
        let truth: Vec<Isometry3<f64>> = (0..4)
            .map(|k| {
                Isometry3::from_parts(
                    Translation3::new(k as f64, 0.5 * k as f64, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * k as f64),
                )
            })
            .collect();
        let edges: Vec<PoseEdge> = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| PoseEdge {
                i,
                j,
                i_from_j: truth[i] * truth[j].inverse(),
                weight: 1.0,
            })
            .collect();
        let mut poses = truth.clone();
        let cost = optimise_pose_graph(&mut poses, &[true, false, false, false], &edges, 10);
        assert!(cost < 1e-18);
        for (p, t) in poses.iter().zip(&truth) {
            assert!((p.translation.vector - t.translation.vector).norm() < 1e-9);
        }
    }
}
