//! New map points by triangulation between a keyframe and its covisible keyframes.
//!
//! Candidate pairs are keypoints without a map point in both keyframes. Without a vocabulary to
//! pre-group descriptors, every keypoint of the second keyframe is a candidate, filtered first by
//! the epipolar constraint (distance to the epipolar line within the 95% χ² gate of one
//! degree of freedom, `3.84 σ²` of the second keypoint's level), then by descriptor distance
//! (at most [`TH_LOW`]) with a best/second-best ratio test and the rotation histogram.
//!
//! Each match is placed by back-projecting the closer keypoint with a measured depth
//! ([`TriangulationSettings::prefer_depth`], default), or, without depth (or with that option
//! off), as ORB-SLAM2 does for RGB-D: linear (DLT) triangulation when the parallax between the
//! two viewing rays exceeds the parallax of the virtual stereo pair of either view (and is not
//! tiny for pure monocular pairs), otherwise back-projection of the view with depth whose
//! stereo parallax is the larger. The point must then lie in front of
//! both cameras, reproject within its χ² gate in both (`u_r` included for keypoints with depth)
//! and pass the scale-consistency test: the ratio of its distances to the two cameras must
//! agree with the ratio of the keypoints' pyramid scales within `1.5 · scale_factor`.

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Vector3, Vector4};
use sg_geometry::se3::skew;

use crate::data::{KeyFrame, KeyFrameId, Map};
use crate::matching::{RotationHistogram, TH_LOW};

/// Parameters of the triangulation step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulationSettings {
    /// Covisible keyframes paired with the new keyframe (ORB-SLAM2 RGB-D: 10).
    pub neighbours: usize,
    /// Best/second-best descriptor-distance ratio (0.8; the vocabulary grouping that ORB-SLAM2
    /// relies on instead is not available).
    pub ratio: f64,
    /// Apply the rotation-consistency histogram to the matches of a pair.
    pub check_orientation: bool,
    /// Largest cosine of the ray parallax accepted for a pair where neither keypoint has
    /// depth (0.9998, about 1.1°).
    pub max_mono_parallax_cos: f64,
    /// When either keypoint has a measured depth, place the point by back-projecting the
    /// closer one (then checked in both views like any triangulation) instead of choosing by
    /// parallax (ORB-SLAM2's rule, which models depth as a disparity with pixel noise on a 7.7 cm
    /// virtual baseline and so prefers two-view triangulation whenever the keyframes are
    /// further apart than that, although a depth camera measures close depth far better).
    pub prefer_depth: bool,
}

impl Default for TriangulationSettings {
    fn default() -> Self {
        Self {
            neighbours: 10,
            ratio: 0.8,
            check_orientation: true,
            max_mono_parallax_cos: 0.9998,
            prefer_depth: true,
        }
    }
}

/// A new point found between keypoint `index` of the new keyframe and `other_index` of
/// `other`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulatedPoint {
    /// World position.
    pub position: Point3<f64>,
    /// Keypoint in the new keyframe.
    pub index: usize,
    /// The paired keyframe.
    pub other: KeyFrameId,
    /// Keypoint in the paired keyframe.
    pub other_index: usize,
}

/// Fundamental matrix `F12` with `x1ᵀ F12 x2 = 0` for undistorted pixels of two keyframes.
fn fundamental(kf1: &KeyFrame, kf2: &KeyFrame) -> Matrix3<f64> {
    let t12: Isometry3<f64> = kf1.camera_from_world * kf2.world_from_camera();
    let r12 = t12.rotation.to_rotation_matrix().into_inner();
    let c = &kf1.calibration.camera;
    let k = Matrix3::new(c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
    let k_inv = k.try_inverse().unwrap_or_else(Matrix3::identity);
    k_inv.transpose() * skew(&t12.translation.vector) * r12 * k_inv
}

/// Matches free keypoints of `kf1` and `kf2` under the epipolar constraint (module docs).
fn search_for_triangulation(
    kf1: &KeyFrame,
    skip1: &[bool],
    kf2: &KeyFrame,
    settings: &TriangulationSettings,
) -> Vec<(usize, usize)> {
    let f12 = fundamental(kf1, kf2);
    let sigma2 = &kf1.calibration.pyramid.level_sigma2;
    let free2: Vec<usize> = (0..kf2.keypoints.len())
        .filter(|&j| kf2.map_points[j].is_none())
        .collect();
    let mut taken = vec![false; kf2.keypoints.len()];
    let mut best_for2: Vec<Option<(u32, usize)>> = vec![None; kf2.keypoints.len()];
    let mut candidates: Vec<(usize, usize, u32)> = Vec::new();
    for (i, (slot, &skip)) in kf1.map_points.iter().zip(skip1).enumerate() {
        if slot.is_some() || skip {
            continue;
        }
        let kp1 = &kf1.keypoints[i];
        // Epipolar line in image 2: l2 = x1ᵀ F12.
        let a = kp1.x * f12[(0, 0)] + kp1.y * f12[(1, 0)] + f12[(2, 0)];
        let b = kp1.x * f12[(0, 1)] + kp1.y * f12[(1, 1)] + f12[(2, 1)];
        let c = kp1.x * f12[(0, 2)] + kp1.y * f12[(1, 2)] + f12[(2, 2)];
        let norm = a * a + b * b;
        if norm <= 0.0 || !norm.is_finite() {
            continue;
        }
        let mut best = (u32::MAX, usize::MAX);
        let mut second = u32::MAX;
        for &j in &free2 {
            let kp2 = &kf2.keypoints[j];
            let num = a * kp2.x + b * kp2.y + c;
            let level2 = kp2.octave.min(sigma2.len().saturating_sub(1));
            if num * num / norm >= 3.84 * sigma2.get(level2).copied().unwrap_or(1.0) {
                continue;
            }
            let d = kf1.descriptors[i].distance(&kf2.descriptors[j]);
            if d < best.0 {
                second = best.0;
                best = (d, j);
            } else if d < second {
                second = d;
            }
        }
        if best.0 > TH_LOW || (best.0 as f64) > settings.ratio * second as f64 {
            continue;
        }
        candidates.push((i, best.1, best.0));
    }
    // One keypoint of kf2 goes to its best kf1 keypoint.
    for &(i, j, d) in &candidates {
        if best_for2[j].is_none_or(|(bd, _)| d < bd) {
            best_for2[j] = Some((d, i));
        }
    }
    let mut matches: Vec<(usize, usize)> = Vec::new();
    let mut histogram = RotationHistogram::default();
    for &(i, j, _) in &candidates {
        if best_for2[j].is_some_and(|(_, bi)| bi == i) && !taken[j] {
            taken[j] = true;
            histogram.add(
                matches.len(),
                kf1.keypoints[i].angle,
                kf2.keypoints[j].angle,
            );
            matches.push((i, j));
        }
    }
    if settings.check_orientation {
        let mut drop: Vec<usize> = histogram.inconsistent();
        drop.sort_unstable();
        for k in drop.into_iter().rev() {
            matches.swap_remove(k);
        }
        matches.sort_unstable();
    }
    matches
}

/// Normalised camera coordinates of an undistorted pixel.
fn normalised(kf: &KeyFrame, u: f64, v: f64) -> Vector3<f64> {
    let c = &kf.calibration.camera;
    Vector3::new((u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.0)
}

/// DLT triangulation from two normalised observations.
fn triangulate_linear(
    x1: &Vector3<f64>,
    x2: &Vector3<f64>,
    t1: &Isometry3<f64>,
    t2: &Isometry3<f64>,
) -> Option<Point3<f64>> {
    let p1 = t1.to_homogeneous();
    let p2 = t2.to_homogeneous();
    let mut a = Matrix4::zeros();
    a.set_row(0, &(x1.x * p1.row(2) - p1.row(0)));
    a.set_row(1, &(x1.y * p1.row(2) - p1.row(1)));
    a.set_row(2, &(x2.x * p2.row(2) - p2.row(0)));
    a.set_row(3, &(x2.y * p2.row(2) - p2.row(1)));
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    // Smallest singular value's right vector.
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let x: Vector4<f64> = v_t.row(k).transpose();
    if x[3].abs() < 1e-12 || !x.iter().all(|c| c.is_finite()) {
        return None;
    }
    Some(Point3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3]))
}

/// Reprojection test of `position` against keypoint `i` of `kf`.
fn reprojects(kf: &KeyFrame, i: usize, position: &Point3<f64>) -> bool {
    let p = kf.camera_from_world * position;
    if p.z <= 0.0 {
        return false;
    }
    let c = &kf.calibration.camera;
    let u = c.fx * p.x / p.z + c.cx;
    let v = c.fy * p.y / p.z + c.cy;
    let kp = &kf.keypoints[i];
    let sigma2 = kf
        .calibration
        .pyramid
        .level_sigma2
        .get(kp.octave)
        .copied()
        .unwrap_or(1.0);
    let mut e2 = (u - kp.x).powi(2) + (v - kp.y).powi(2);
    let ur = kf.right_u[i];
    if ur >= 0.0 {
        e2 += (u - kf.calibration.bf / p.z - ur).powi(2);
        e2 <= 7.8 * sigma2
    } else {
        e2 <= 5.991 * sigma2
    }
}

/// Triangulates the matched pair, or `None` when a check fails (module docs).
fn triangulate_pair(
    kf1: &KeyFrame,
    i: usize,
    kf2: &KeyFrame,
    j: usize,
    settings: &TriangulationSettings,
) -> Option<Point3<f64>> {
    let kp1 = &kf1.keypoints[i];
    let kp2 = &kf2.keypoints[j];
    let x1 = normalised(kf1, kp1.x, kp1.y);
    let x2 = normalised(kf2, kp2.x, kp2.y);
    let ray1 = kf1.world_from_camera().rotation * x1;
    let ray2 = kf2.world_from_camera().rotation * x2;
    let cos_rays = ray1.dot(&ray2) / (ray1.norm() * ray2.norm());
    let baseline = kf1.calibration.baseline;
    let stereo_cos = |z: f64| {
        if z > 0.0 {
            (2.0 * (baseline / 2.0).atan2(z)).cos()
        } else {
            2.0
        }
    };
    let (z1, z2) = (kf1.depths[i], kf2.depths[j]);
    let cos_stereo1 = stereo_cos(z1);
    let cos_stereo2 = stereo_cos(z2);
    let cos_stereo = cos_stereo1.min(cos_stereo2);
    let from_depth = || {
        if z1 > 0.0 && (z2 <= 0.0 || z1 <= z2) {
            kf1.unproject_to_world(i)
        } else if z2 > 0.0 {
            kf2.unproject_to_world(j)
        } else {
            None
        }
    };
    let position = if settings.prefer_depth && (z1 > 0.0 || z2 > 0.0) {
        from_depth()?
    } else if cos_rays < cos_stereo
        && cos_rays > 0.0
        && (z1 > 0.0 || z2 > 0.0 || cos_rays < settings.max_mono_parallax_cos)
    {
        triangulate_linear(&x1, &x2, &kf1.camera_from_world, &kf2.camera_from_world)?
    } else if z1 > 0.0 && cos_stereo1 < cos_stereo2 {
        kf1.unproject_to_world(i)?
    } else if z2 > 0.0 && cos_stereo2 < cos_stereo1 {
        kf2.unproject_to_world(j)?
    } else {
        return None;
    };
    if !reprojects(kf1, i, &position) || !reprojects(kf2, j, &position) {
        return None;
    }
    let d1 = (position - kf1.camera_centre()).norm();
    let d2 = (position - kf2.camera_centre()).norm();
    if d1 <= 0.0 || d2 <= 0.0 {
        return None;
    }
    let pyramid = &kf1.calibration.pyramid;
    let s1 = pyramid
        .scale_factors
        .get(kp1.octave)
        .copied()
        .unwrap_or(1.0);
    let s2 = pyramid
        .scale_factors
        .get(kp2.octave)
        .copied()
        .unwrap_or(1.0);
    let ratio_distance = d2 / d1;
    let ratio_octave = s1 / s2;
    let factor = 1.5 * pyramid.scale_factor;
    if ratio_distance * factor < ratio_octave || ratio_distance > ratio_octave * factor {
        return None;
    }
    Some(position)
}

/// Finds new points between `current` and its best covisible keyframes (read-only).
pub fn find_new_points(
    map: &Map,
    current: KeyFrameId,
    settings: &TriangulationSettings,
) -> Vec<TriangulatedPoint> {
    let Some(kf1) = map.keyframe(current) else {
        return Vec::new();
    };
    let centre1 = kf1.camera_centre();
    let mut out = Vec::new();
    // Keypoints of kf1 paired in an earlier neighbour are not paired again.
    let mut used1 = vec![false; kf1.keypoints.len()];
    let neighbours: Vec<KeyFrameId> = kf1.best_covisibles(settings.neighbours).collect();
    for other in neighbours {
        let Some(kf2) = map.keyframe(other) else {
            continue;
        };
        let baseline = (kf2.camera_centre() - centre1).norm();
        if baseline < kf1.calibration.baseline {
            continue;
        }
        for (i, j) in search_for_triangulation(kf1, &used1, kf2, settings) {
            if let Some(position) = triangulate_pair(kf1, i, kf2, j, settings) {
                used1[i] = true;
                out.push(TriangulatedPoint {
                    position,
                    index: i,
                    other,
                    other_index: j,
                });
            }
        }
    }
    out
}

/// Inserts triangulated points (skipping slots taken meanwhile); returns the number created.
pub fn insert_new_points(
    map: &mut Map,
    current: KeyFrameId,
    points: &[TriangulatedPoint],
) -> usize {
    let mut created = 0;
    for p in points {
        let free = map
            .keyframe(p.other)
            .is_some_and(|k| k.map_points.get(p.other_index).is_some_and(|m| m.is_none()));
        if !free {
            continue;
        }
        let Some(id) = map.create_map_point(p.position, current, p.index) else {
            continue;
        };
        map.add_observation(id, p.other, p.other_index);
        created += 1;
    }
    created
}
