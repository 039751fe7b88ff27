//! Localising a frame in a loaded map without any pose prior (the first frame of a
//! localisation-only run, or a frame after tracking was lost in one), without a place
//! vocabulary:
//!
//! 1. *rank* every keyframe by the number of brute-force descriptor matches (distance at most
//!    [`TH_LOW`](crate::matching::TH_LOW), ratio test) between a subsample of the frame's
//!    keypoints with depth and the keyframe's map points;
//! 2. for the best [`MapLocalizerSettings::candidates`] keyframes, match all keypoints with
//!    depth against the keyframe's map points (each map point at most once) and fit `T_cw` in
//!    a seeded RANSAC: minimal samples of 3 matches, the rigid transform from the map points
//!    to the back-projected keypoints (Umeyama without scale,
//!    [`sg_geometry::trajectory::umeyama`]), inliers by the pose optimiser's χ² 3-dof gate
//!    (7.815 σ²) on `(u, v, u_r)`; the best model is refitted on its inliers.
//!
//! The tracker then optimises the pose from these matches and tracks the local map.

use nalgebra::{Isometry3, Point2, Point3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::data::{Frame, KeyFrameId, Map, MapPointId};
use crate::feature::Descriptor;
use crate::matching::TH_LOW;

/// Parameters of [`localize_frame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapLocalizerSettings {
    /// Keyframes tried with RANSAC (3).
    pub candidates: usize,
    /// Every `ranking_stride`-th keypoint with depth is used to rank keyframes (4).
    pub ranking_stride: usize,
    /// Ratio between the best and second-best descriptor distance (0.8).
    pub ratio: f64,
    /// RANSAC iterations per candidate (200).
    pub iterations: usize,
    /// Inliers a pose needs (30, as many as local-map tracking asks for).
    pub min_inliers: usize,
    /// RANSAC seed (mixed with the frame id).
    pub seed: u64,
}

impl Default for MapLocalizerSettings {
    fn default() -> Self {
        Self {
            candidates: 3,
            ranking_stride: 4,
            ratio: 0.8,
            iterations: 200,
            min_inliers: 30,
            seed: 0x5eed_10ca,
        }
    }
}

/// A pose found by [`localize_frame`].
#[derive(Debug, Clone, PartialEq)]
pub struct MapLocalization {
    /// The keyframe whose points gave the pose.
    pub keyframe: KeyFrameId,
    /// `T_cw`.
    pub camera_from_world: Isometry3<f64>,
    /// Inlier matches `(frame keypoint, map point, map point position)`.
    pub matches: Vec<(usize, MapPointId, Point3<f64>)>,
}

/// χ² 3-dof gate of the pose optimiser.
const CHI2_STEREO: f64 = 7.815;

fn best_two(
    d: &Descriptor,
    candidates: &[(MapPointId, Descriptor, Point3<f64>)],
) -> (u32, u32, usize) {
    let (mut best, mut second, mut index) = (u32::MAX, u32::MAX, 0);
    for (k, (_, c, _)) in candidates.iter().enumerate() {
        let dist = d.distance(c);
        if dist < best {
            second = best;
            best = dist;
            index = k;
        } else if dist < second {
            second = dist;
        }
    }
    (best, second, index)
}

fn accepted(best: u32, second: u32, ratio: f64) -> bool {
    best <= TH_LOW && (second == u32::MAX || f64::from(best) < ratio * f64::from(second))
}

/// Localises `frame` in `map` (see the [module docs](self)); `None` when no candidate keyframe
/// gives a pose with [`MapLocalizerSettings::min_inliers`] inliers.
pub fn localize_frame(
    map: &Map,
    frame: &Frame,
    settings: &MapLocalizerSettings,
) -> Option<MapLocalization> {
    let with_depth: Vec<usize> = (0..frame.len())
        .filter(|&i| frame.depths[i] > 0.0)
        .collect();
    if with_depth.len() < 3 {
        return None;
    }
    let points_of = |kf: &crate::data::KeyFrame| -> Vec<(MapPointId, Descriptor, Point3<f64>)> {
        kf.map_points
            .iter()
            .flatten()
            .filter_map(|id| map.map_point(*id))
            .map(|p| (p.id, p.descriptor, p.position))
            .collect()
    };
    let stride = settings.ranking_stride.max(1);
    let mut ranked: Vec<(usize, KeyFrameId)> = map
        .keyframes()
        .map(|kf| {
            let points = points_of(kf);
            let score = with_depth
                .iter()
                .step_by(stride)
                .filter(|&&i| {
                    let (b, s, _) = best_two(&frame.descriptors[i], &points);
                    accepted(b, s, settings.ratio)
                })
                .count();
            (score, kf.id)
        })
        .collect();
    ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let camera = &frame.calibration.camera;
    let inv_sigma2 = &frame.calibration.pyramid.inv_level_sigma2;
    let bf = frame.calibration.bf;
    let mut best: Option<MapLocalization> = None;
    for &(score, kf_id) in ranked.iter().take(settings.candidates) {
        if score == 0 {
            break;
        }
        let Some(kf) = map.keyframe(kf_id) else {
            continue;
        };
        let points = points_of(kf);
        // Frame keypoint -> candidate point, each point kept for its closest keypoint.
        let mut by_point: std::collections::BTreeMap<usize, (u32, usize)> = Default::default();
        for &i in &with_depth {
            let (b, s, k) = best_two(&frame.descriptors[i], &points);
            if accepted(b, s, settings.ratio) && by_point.get(&k).is_none_or(|(d, _)| b < *d) {
                by_point.insert(k, (b, i));
            }
        }
        let matches: Vec<(usize, usize)> = by_point.iter().map(|(k, (_, i))| (*i, *k)).collect();
        if matches.len() < settings.min_inliers.max(3) {
            continue;
        }
        let camera_points: Vec<Vector3<f64>> = matches
            .iter()
            .map(|&(i, _)| {
                let kp = &frame.keypoints_undistorted[i];
                camera
                    .back_project_undistorted(&Point2::new(kp.x, kp.y), frame.depths[i])
                    .coords
            })
            .collect();
        let world_points: Vec<Vector3<f64>> =
            matches.iter().map(|&(_, k)| points[k].2.coords).collect();
        let inliers_of = |pose: &Isometry3<f64>| -> Vec<usize> {
            (0..matches.len())
                .filter(|&m| {
                    let (i, _) = matches[m];
                    let p = pose * Point3::from(world_points[m]);
                    if p.z <= 0.0 {
                        return false;
                    }
                    let u = camera.fx * p.x / p.z + camera.cx;
                    let v = camera.fy * p.y / p.z + camera.cy;
                    let ur = u - bf / p.z;
                    let kp = &frame.keypoints_undistorted[i];
                    let e2 =
                        (u - kp.x).powi(2) + (v - kp.y).powi(2) + (ur - frame.right_u[i]).powi(2);
                    let w = inv_sigma2.get(kp.octave).copied().unwrap_or(1.0);
                    e2 * w <= CHI2_STEREO
                })
                .collect()
        };
        let fit = |subset: &[usize]| -> Option<Isometry3<f64>> {
            let source: Vec<Vector3<f64>> = subset.iter().map(|&m| world_points[m]).collect();
            let target: Vec<Vector3<f64>> = subset.iter().map(|&m| camera_points[m]).collect();
            let s = sg_geometry::trajectory::umeyama(&source, &target, false).ok()?;
            Some(Isometry3::from_parts(
                Translation3::from(s.translation),
                s.rotation,
            ))
        };
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed ^ frame.id ^ (kf_id.0 << 32));
        let mut best_inliers: Vec<usize> = Vec::new();
        let n = matches.len();
        for _ in 0..settings.iterations {
            let a = rng.random_range(0..n);
            let b = rng.random_range(0..n);
            let c = rng.random_range(0..n);
            if a == b || b == c || a == c {
                continue;
            }
            let Some(pose) = fit(&[a, b, c]) else {
                continue;
            };
            let inliers = inliers_of(&pose);
            if inliers.len() > best_inliers.len() {
                best_inliers = inliers;
            }
        }
        if best_inliers.len() < settings.min_inliers.max(3) {
            continue;
        }
        let Some(pose) = fit(&best_inliers) else {
            continue;
        };
        let inliers = inliers_of(&pose);
        if inliers.len() < settings.min_inliers
            || best
                .as_ref()
                .is_some_and(|b| b.matches.len() >= inliers.len())
        {
            continue;
        }
        best = Some(MapLocalization {
            keyframe: kf_id,
            camera_from_world: pose,
            matches: inliers
                .iter()
                .map(|&m| {
                    let (i, k) = matches[m];
                    (i, points[k].0, points[k].2)
                })
                .collect(),
        });
    }
    best
}
