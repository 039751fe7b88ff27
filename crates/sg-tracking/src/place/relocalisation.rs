//! Relocalisation of a frame against the map (ORB-SLAM2's `Relocalization`, RGB-D): candidate
//! keyframes from the [`KeyFrameDatabase`], bag-of-words-guided descriptor matching, an absolute
//! pose in RANSAC, pose optimisation, and projection of the candidate's other points to reach
//! enough inliers.
//!
//! Two RANSAC solvers ([`PnpSolver`]):
//! - [`PnpSolver::RigidDepth`] (default): minimal samples of 3 matches whose keypoints have a
//!   depth, the rigid transform between their back-projected camera points and the map points
//!   (closed-form, Umeyama without scale), scored by reprojection of *all* matches (those
//!   without depth too). Seeded ([`RelocalisationSettings::seed`]), pure Rust.
//! - [`PnpSolver::OpenCvEpnp`]: OpenCV's `solvePnPRansac` with EPnP on the same matches (2D
//!   only), the peer it is measured against (OpenCV's RNG is reseeded with the same seed).
//!
//! A match is a RANSAC inlier when its reprojection error is within the χ² 2-dof gate
//! (5.991 σ², σ the keypoint level's scale) — the pose optimiser's own gate.

use std::collections::BTreeSet;

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::database::KeyFrameDatabase;
use super::vocabulary::FeatureVector;
use crate::data::{Frame, KeyFrame, KeyFrameId, Map, MatchedPoint};
use crate::matching::{
    project_in_frustum, search_by_projection, MapPointView, ProjectionSearch, RotationHistogram,
    TH_LOW,
};
use crate::optimize::pose::optimise_frame_pose;
use crate::optimize::PoseOptimizerSettings;

/// Which absolute-pose solver runs inside RANSAC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PnpSolver {
    /// 3-point rigid alignment using the frame's depth (seeded, pure Rust).
    #[default]
    RigidDepth,
    /// OpenCV `solvePnPRansac` with `SOLVEPNP_EPNP` (2D-3D only).
    OpenCvEpnp,
}

/// Parameters of [`relocalise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelocalisationSettings {
    /// Bag-of-words matches a candidate needs before RANSAC (ORB-SLAM2: 15).
    pub min_bow_matches: usize,
    /// Best/second-best ratio of the bag-of-words matching (0.75).
    pub bow_ratio: f64,
    /// RANSAC iterations per candidate (300).
    pub ransac_iterations: usize,
    /// RANSAC inliers a pose needs (10).
    pub min_ransac_inliers: usize,
    /// Inliers after optimisation (and projection of the candidate's points) that make a
    /// relocalisation (50).
    pub min_inliers: usize,
    /// Candidates tried at most, best group first (10).
    pub max_candidates: usize,
    /// The solver in RANSAC.
    pub solver: PnpSolver,
    /// RANSAC seed (combined with the frame id, so every frame is reproducible).
    pub seed: u64,
}

impl Default for RelocalisationSettings {
    fn default() -> Self {
        Self {
            min_bow_matches: 15,
            bow_ratio: 0.75,
            ransac_iterations: 300,
            min_ransac_inliers: 10,
            min_inliers: 50,
            max_candidates: 10,
            solver: PnpSolver::RigidDepth,
            seed: 0x7e10c,
        }
    }
}

/// A successful relocalisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relocalisation {
    /// The candidate keyframe the frame was localised against.
    pub keyframe: KeyFrameId,
    /// Inliers of the final pose optimisation.
    pub inliers: usize,
    /// Candidates tried (including the successful one).
    pub candidates_tried: usize,
}

/// Matches the map points of `keyframe` to `frame` through the direct indices: within each
/// vocabulary node both share, every keyframe keypoint with a map point takes the closest frame
/// keypoint (Hamming distance at most [`TH_LOW`], best below `ratio` times the second best);
/// a frame keypoint keeps its closest claimant; the rotation check drops inconsistent matches.
/// Returns `(frame keypoint, matched point)` pairs, by frame keypoint.
pub fn search_by_bow(
    keyframe: &KeyFrame,
    keyframe_features: &FeatureVector,
    frame: &Frame,
    frame_features: &FeatureVector,
    map: &Map,
    ratio: f64,
) -> Vec<(usize, MatchedPoint)> {
    let (a, b) = (keyframe_features.groups(), frame_features.groups());
    let (mut i, mut j) = (0, 0);
    // Per frame keypoint: (distance, keyframe keypoint, point).
    let mut claimed: Vec<Option<(u32, usize, MatchedPoint)>> = vec![None; frame.len()];
    while i < a.len() && j < b.len() {
        match a[i].0.cmp(&b[j].0) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                for &kf_index in &a[i].1 {
                    let Some(point) = keyframe
                        .map_points
                        .get(kf_index)
                        .copied()
                        .flatten()
                        .and_then(|id| map.map_point(id))
                    else {
                        continue;
                    };
                    let descriptor = &keyframe.descriptors[kf_index];
                    let mut best = (u32::MAX, usize::MAX);
                    let mut second = u32::MAX;
                    for &f in &b[j].1 {
                        let d = descriptor.distance(&frame.descriptors[f]);
                        if d < best.0 {
                            second = best.0;
                            best = (d, f);
                        } else if d < second {
                            second = d;
                        }
                    }
                    if best.0 > TH_LOW || f64::from(best.0) >= ratio * f64::from(second) {
                        continue;
                    }
                    let slot = &mut claimed[best.1];
                    if slot.is_none_or(|(d, _, _)| best.0 < d) {
                        *slot = Some((
                            best.0,
                            kf_index,
                            MatchedPoint {
                                id: point.id,
                                position: point.position,
                            },
                        ));
                    }
                }
                i += 1;
                j += 1;
            }
        }
    }
    let mut matches: Vec<(usize, usize, MatchedPoint)> = claimed
        .into_iter()
        .enumerate()
        .filter_map(|(f, c)| c.map(|(_, k, p)| (f, k, p)))
        .collect();
    // One map point per frame keypoint and one frame keypoint per map point.
    let mut points_seen = BTreeSet::new();
    matches.retain(|(_, _, p)| points_seen.insert(p.id));
    let mut histogram = RotationHistogram::default();
    for (n, (f, k, _)) in matches.iter().enumerate() {
        histogram.add(
            n,
            keyframe.keypoints[*k].angle,
            frame.keypoints_undistorted[*f].angle,
        );
    }
    let drop: BTreeSet<usize> = histogram.inconsistent().into_iter().collect();
    matches
        .into_iter()
        .enumerate()
        .filter(|(n, _)| !drop.contains(n))
        .map(|(_, (f, _, p))| (f, p))
        .collect()
}

/// Optimises the frame pose from its matches and drops the outlier matches (the frame keeps
/// only inliers, none flagged); returns the inlier count.
pub(crate) fn optimise_and_discard(frame: &mut Frame, settings: &PoseOptimizerSettings) -> usize {
    let inliers = optimise_frame_pose(frame, settings);
    for (point, outlier) in frame.map_points.iter_mut().zip(frame.outliers.iter_mut()) {
        if point.is_some() {
            if *outlier {
                *point = None;
            }
            *outlier = false;
        }
    }
    inliers
}

/// Squared reprojection error of a match under `pose` against its χ² gate: true if inside.
fn reprojects(frame: &Frame, index: usize, point: &Point3<f64>, pose: &Isometry3<f64>) -> bool {
    let p = pose * point;
    if p.z.is_nan() || p.z <= 1e-6 {
        return false;
    }
    let c = &frame.calibration.camera;
    let u = c.fx * p.x / p.z + c.cx;
    let v = c.fy * p.y / p.z + c.cy;
    let kp = &frame.keypoints_undistorted[index];
    let sigma2 = frame
        .calibration
        .pyramid
        .level_sigma2
        .get(kp.octave)
        .copied()
        .unwrap_or(1.0);
    let e2 = (u - kp.x).powi(2) + (v - kp.y).powi(2);
    e2 <= 5.991 * sigma2
}

/// Rigid 3-point RANSAC using the frame's depth. Returns `T_cw` and its inlier flags.
pub(crate) fn ransac_rigid(
    frame: &Frame,
    matches: &[(usize, MatchedPoint)],
    settings: &RelocalisationSettings,
    rng: &mut ChaCha8Rng,
) -> Option<(Isometry3<f64>, Vec<bool>)> {
    let camera = &frame.calibration.camera;
    let with_depth: Vec<(usize, Vector3<f64>)> = matches
        .iter()
        .enumerate()
        .filter_map(|(m, (f, _))| {
            let z = frame.depths[*f];
            (z > 0.0).then(|| {
                let kp = &frame.keypoints_undistorted[*f];
                (
                    m,
                    camera
                        .back_project_undistorted(&Point2::new(kp.x, kp.y), z)
                        .coords,
                )
            })
        })
        .collect();
    if with_depth.len() < 3 {
        return None;
    }
    let mut best: Option<(usize, Isometry3<f64>)> = None;
    for _ in 0..settings.ransac_iterations {
        let mut pick = [0usize; 3];
        for k in 0..3 {
            loop {
                let c = rng.random_range(0..with_depth.len());
                if !pick[..k].contains(&c) {
                    pick[k] = c;
                    break;
                }
            }
        }
        let world: Vec<Vector3<f64>> = pick
            .iter()
            .map(|&c| matches[with_depth[c].0].1.position.coords)
            .collect();
        let cam: Vec<Vector3<f64>> = pick.iter().map(|&c| with_depth[c].1).collect();
        // A rigid motion keeps distances: reject inconsistent samples before solving.
        let consistent = (0..3).all(|a| {
            let b = (a + 1) % 3;
            let dw = (world[a] - world[b]).norm();
            let dc = (cam[a] - cam[b]).norm();
            (dw - dc).abs() <= 0.02 + 0.05 * dw
        });
        if !consistent {
            continue;
        }
        let Ok(sim) = sg_geometry::trajectory::umeyama(&world, &cam, false) else {
            continue;
        };
        let pose = Isometry3::from_parts(Translation3::from(sim.translation), sim.rotation);
        let inliers = matches
            .iter()
            .filter(|(f, p)| reprojects(frame, *f, &p.position, &pose))
            .count();
        if best.as_ref().is_none_or(|(n, _)| inliers > *n) {
            best = Some((inliers, pose));
        }
    }
    let (count, pose) = best?;
    if count < settings.min_ransac_inliers {
        return None;
    }
    let flags = matches
        .iter()
        .map(|(f, p)| reprojects(frame, *f, &p.position, &pose))
        .collect();
    Some((pose, flags))
}

/// OpenCV EPnP in RANSAC on the same matches.
fn ransac_opencv(
    frame: &Frame,
    matches: &[(usize, MatchedPoint)],
    settings: &RelocalisationSettings,
    seed: u64,
) -> Option<(Isometry3<f64>, Vec<bool>)> {
    use opencv::core::{Mat, Point2f, Point3f, Vector};
    use opencv::prelude::*;
    if matches.len() < 4 {
        return None;
    }
    let object: Vector<Point3f> = matches
        .iter()
        .map(|(_, p)| {
            Point3f::new(
                p.position.x as f32,
                p.position.y as f32,
                p.position.z as f32,
            )
        })
        .collect();
    let image: Vector<Point2f> = matches
        .iter()
        .map(|(f, _)| {
            let kp = &frame.keypoints_undistorted[*f];
            Point2f::new(kp.x as f32, kp.y as f32)
        })
        .collect();
    let c = &frame.calibration.camera;
    let k = Mat::from_slice_2d(&[[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]]).ok()?;
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    let mut inliers: Vector<i32> = Vector::new();
    opencv::core::set_rng_seed(seed as i32).ok()?;
    // Threshold: the 2-dof gate at level 1 (about 2.9 px).
    let threshold = (5.991f64 * 1.44).sqrt() as f32;
    let ok = opencv::calib3d::solve_pnp_ransac(
        &object,
        &image,
        &k,
        &opencv::core::no_array(),
        &mut rvec,
        &mut tvec,
        false,
        settings.ransac_iterations as i32,
        threshold,
        0.99,
        &mut inliers,
        opencv::calib3d::SOLVEPNP_EPNP,
    )
    .ok()?;
    if !ok || inliers.len() < settings.min_ransac_inliers {
        return None;
    }
    let r = |m: &Mat, i: i32| m.at::<f64>(i).ok().copied();
    let axis_angle = Vector3::new(r(&rvec, 0)?, r(&rvec, 1)?, r(&rvec, 2)?);
    let t = Vector3::new(r(&tvec, 0)?, r(&tvec, 1)?, r(&tvec, 2)?);
    if !axis_angle.iter().chain(t.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let pose = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(axis_angle),
    );
    let mut flags = vec![false; matches.len()];
    for i in inliers.iter() {
        if let Some(f) = flags.get_mut(i as usize) {
            *f = true;
        }
    }
    Some((pose, flags))
}

/// Tries to localise `frame` (features set, pose unknown) against the map. On success the
/// frame's pose and matches are set (inliers only) and the result names the keyframe; on
/// failure the frame's matches are cleared and its pose is `None`.
pub fn relocalise(
    frame: &mut Frame,
    database: &KeyFrameDatabase,
    map: &Map,
    settings: &RelocalisationSettings,
    pose_settings: &PoseOptimizerSettings,
) -> Option<Relocalisation> {
    let (bow, features) = database.vocabulary().transform(&frame.descriptors);
    let candidates: Vec<KeyFrameId> = database
        .relocalisation_candidates(&bow, map)
        .iter()
        .map(|c| c.keyframe)
        .collect();
    localise_against(
        frame,
        &features,
        &candidates,
        database,
        map,
        settings,
        pose_settings,
    )
}

/// [`relocalise`] against the given keyframes, in order, instead of the database's candidates
/// (the tracker tries its reference keyframe and its best covisible keyframes first: a fast
/// turn or a blurred frame the projection searches could not match is most often still seen
/// from there). At most [`RelocalisationSettings::max_candidates`] are tried.
pub fn relocalise_against(
    frame: &mut Frame,
    keyframes: &[KeyFrameId],
    database: &KeyFrameDatabase,
    map: &Map,
    settings: &RelocalisationSettings,
    pose_settings: &PoseOptimizerSettings,
) -> Option<Relocalisation> {
    let (_, features) = database.vocabulary().transform(&frame.descriptors);
    localise_against(
        frame,
        &features,
        keyframes,
        database,
        map,
        settings,
        pose_settings,
    )
}

/// Tries the candidates in order: bag-of-words matching, RANSAC, optimisation, projection of
/// the candidate's other points (the module docs).
fn localise_against(
    frame: &mut Frame,
    features: &FeatureVector,
    candidates: &[KeyFrameId],
    database: &KeyFrameDatabase,
    map: &Map,
    settings: &RelocalisationSettings,
    pose_settings: &PoseOptimizerSettings,
) -> Option<Relocalisation> {
    frame.map_points.iter_mut().for_each(|m| *m = None);
    frame.outliers.iter_mut().for_each(|o| *o = false);
    frame.camera_from_world = None;
    if frame.is_empty() {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed ^ frame.id.wrapping_mul(0x9e37_79b9));
    let mut tried = 0;
    for &candidate in candidates.iter().take(settings.max_candidates) {
        let (Some(kf), Some(entry)) = (map.keyframe(candidate), database.entry(candidate)) else {
            continue;
        };
        tried += 1;
        let matches = search_by_bow(
            kf,
            &entry.features,
            frame,
            features,
            map,
            settings.bow_ratio,
        );
        if matches.len() < settings.min_bow_matches {
            continue;
        }
        let model = match settings.solver {
            PnpSolver::RigidDepth => ransac_rigid(frame, &matches, settings, &mut rng),
            PnpSolver::OpenCvEpnp => ransac_opencv(frame, &matches, settings, rng.random()),
        };
        let Some((pose, inliers)) = model else {
            continue;
        };
        frame.map_points.iter_mut().for_each(|m| *m = None);
        for ((f, p), inlier) in matches.iter().zip(&inliers) {
            if *inlier {
                frame.map_points[*f] = Some(*p);
            }
        }
        frame.camera_from_world = Some(pose);
        let mut good = optimise_and_discard(frame, pose_settings);
        if good < 10 {
            continue;
        }
        // The candidate's other points, by projection: wide window first, then narrow.
        for (window, max_distance) in [(10.0, 100), (3.0, 64)] {
            if good >= settings.min_inliers {
                break;
            }
            let Some(current) = frame.camera_from_world else {
                break;
            };
            let centre = current.inverse() * Point3::origin();
            let found: BTreeSet<_> = frame.map_points.iter().flatten().map(|m| m.id).collect();
            let mut points = Vec::new();
            let mut angles = Vec::new();
            for (i, id) in kf.map_points.iter().enumerate() {
                let Some(p) = id
                    .filter(|id| !found.contains(id))
                    .and_then(|id| map.map_point(id))
                else {
                    continue;
                };
                let view = MapPointView::from(p);
                if let Some(proj) =
                    project_in_frustum(&view, &current, &centre, &frame.calibration, 0.5)
                {
                    points.push((view, proj));
                    angles.push(kf.keypoints[i].angle);
                }
            }
            let search = ProjectionSearch {
                threshold: window / 2.5,
                ratio: 0.9,
                max_distance,
                check_orientation: true,
                levels_below: 1,
                levels_above: 1,
            };
            let added = search_by_projection(frame, &points, Some(&angles), &search);
            if added + good >= 30 {
                good = optimise_and_discard(frame, pose_settings);
            }
        }
        if good >= settings.min_inliers {
            return Some(Relocalisation {
                keyframe: candidate,
                inliers: good,
                candidates_tried: tried,
            });
        }
    }
    frame.map_points.iter_mut().for_each(|m| *m = None);
    frame.camera_from_world = None;
    None
}
