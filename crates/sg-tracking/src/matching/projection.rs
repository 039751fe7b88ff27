//! Matching by projection: map points (or the last frame's points) are projected with a pose
//! into a frame and matched against the keypoints in a window around the projection.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{RotationHistogram, TH_HIGH};
use crate::data::{Frame, MapPoint, MapPointId, MatchedPoint, RgbdCalibration};
use crate::feature::Descriptor;

/// A copy of the map-point data projection matching needs (so matching runs without the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPointView {
    /// The point.
    pub id: MapPointId,
    /// World position.
    pub position: Point3<f64>,
    /// Representative descriptor.
    pub descriptor: Descriptor,
    /// Mean viewing direction (unit).
    pub normal: Vector3<f64>,
    /// Scale-invariance range, lower end.
    pub min_distance: f64,
    /// Scale-invariance range, upper end.
    pub max_distance: f64,
}

impl From<&MapPoint> for MapPointView {
    fn from(p: &MapPoint) -> Self {
        Self {
            id: p.id,
            position: p.position,
            descriptor: p.descriptor,
            normal: p.normal,
            min_distance: p.min_distance,
            max_distance: p.max_distance,
        }
    }
}

/// What the frustum test needs of a point: implemented by [`MapPoint`] and [`MapPointView`].
pub trait FrustumPoint {
    /// World position.
    fn position(&self) -> Point3<f64>;
    /// Mean viewing direction (unit).
    fn normal(&self) -> Vector3<f64>;
    /// Scale-invariance range `(min, max)`.
    fn distance_range(&self) -> (f64, f64);
}

impl FrustumPoint for MapPoint {
    fn position(&self) -> Point3<f64> {
        self.position
    }
    fn normal(&self) -> Vector3<f64> {
        self.normal
    }
    fn distance_range(&self) -> (f64, f64) {
        (self.min_distance, self.max_distance)
    }
}

impl FrustumPoint for MapPointView {
    fn position(&self) -> Point3<f64> {
        self.position
    }
    fn normal(&self) -> Vector3<f64> {
        self.normal
    }
    fn distance_range(&self) -> (f64, f64) {
        (self.min_distance, self.max_distance)
    }
}

/// Where a map point falls in a frame (ORB-SLAM2's `isInFrustum` result).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrustumProjection {
    /// Projected undistorted column.
    pub u: f64,
    /// Projected row.
    pub v: f64,
    /// Projected virtual right column `u - bf / z`.
    pub right_u: f64,
    /// Predicted pyramid level.
    pub level: usize,
    /// Cosine between the viewing ray and the point's mean normal.
    pub view_cos: f64,
}

/// Projects a map point into a camera at `camera_from_world` if it is in front, inside the image
/// bounds, inside its scale-invariance range (with ORB-SLAM2's 0.8 / 1.2 slack) and seen at
/// less than the angle whose cosine is `min_view_cos` from its mean viewing direction.
pub fn project_in_frustum(
    point: &impl FrustumPoint,
    camera_from_world: &Isometry3<f64>,
    camera_centre: &Point3<f64>,
    calibration: &RgbdCalibration,
    min_view_cos: f64,
) -> Option<FrustumProjection> {
    let position = point.position();
    let p = camera_from_world * position;
    if p.z <= 0.0 {
        return None;
    }
    let camera = &calibration.camera;
    let inv_z = 1.0 / p.z;
    let u = camera.fx * p.x * inv_z + camera.cx;
    let v = camera.fy * p.y * inv_z + camera.cy;
    if !calibration.in_bounds(u, v) {
        return None;
    }
    let ray = position - camera_centre;
    let distance = ray.norm();
    let (min_distance, max_distance) = point.distance_range();
    if distance < 0.8 * min_distance || distance > 1.2 * max_distance {
        return None;
    }
    let view_cos = ray.dot(&point.normal()) / distance;
    if view_cos < min_view_cos {
        return None;
    }
    let level = calibration.pyramid.predict_level(distance, max_distance);
    Some(FrustumProjection {
        u,
        v,
        right_u: u - calibration.bf * inv_z,
        level,
        view_cos,
    })
}

/// Parameters of [`search_by_projection`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionSearch {
    /// Window multiplier (ORB-SLAM2 uses 3 for RGB-D local-map tracking).
    pub threshold: f64,
    /// Best/second-best ratio when both are on the same level (0.8).
    pub ratio: f64,
    /// Maximum descriptor distance.
    pub max_distance: u32,
    /// Apply the rotation-consistency check (off for local-map search, as in ORB-SLAM2).
    pub check_orientation: bool,
    /// Levels searched around the predicted one: `[level - below, level + above]`.
    pub levels_below: usize,
    /// See [`levels_below`](Self::levels_below).
    pub levels_above: usize,
}

impl Default for ProjectionSearch {
    fn default() -> Self {
        Self {
            threshold: 3.0,
            ratio: 0.8,
            max_distance: TH_HIGH,
            check_orientation: false,
            levels_below: 1,
            levels_above: 0,
        }
    }
}

/// Matches map points into `frame` (whose pose is set) by projection. `points` are
/// candidates with their frustum projection; points already matched in the frame are skipped
/// by the caller. A keypoint already matched is not taken again. With `check_orientation` and
/// `reference_angles` (the angle of each candidate's keypoint in a reference view) the rotation
/// histogram check drops inconsistent matches. The window radius is
/// `threshold · r(view_cos) · s^level` with `r = 2.5` for nearly frontal views
/// (`cos > 0.998`) and 4 otherwise; keypoints with depth must also agree in `u_r` within the
/// window. Returns the number of new matches.
pub fn search_by_projection(
    frame: &mut Frame,
    points: &[(MapPointView, FrustumProjection)],
    reference_angles: Option<&[f64]>,
    search: &ProjectionSearch,
) -> usize {
    let scale_factors = frame.calibration.pyramid.scale_factors.clone();
    let top_level = scale_factors.len().saturating_sub(1);
    let mut histogram = RotationHistogram::default();
    let mut matched: Vec<usize> = Vec::new();
    for (k, (point, proj)) in points.iter().enumerate() {
        let view_radius = if proj.view_cos > 0.998 { 2.5 } else { 4.0 };
        let radius = search.threshold * view_radius * scale_factors[proj.level.min(top_level)];
        let levels = (
            proj.level.saturating_sub(search.levels_below),
            (proj.level + search.levels_above).min(top_level),
        );
        let mut best = (u32::MAX, usize::MAX, 0usize);
        let mut second = (u32::MAX, usize::MAX);
        for idx in frame.features_in_area(proj.u, proj.v, radius, levels) {
            if frame.map_points[idx].is_some() {
                continue;
            }
            let ur = frame.right_u[idx];
            if ur >= 0.0 && (proj.right_u - ur).abs() > radius {
                continue;
            }
            let d = point.descriptor.distance(&frame.descriptors[idx]);
            let level = frame.keypoints_undistorted[idx].octave;
            if d < best.0 {
                second = (best.0, best.2);
                best = (d, idx, level);
            } else if d < second.0 {
                second = (d, level);
            }
        }
        if best.0 > search.max_distance {
            continue;
        }
        if best.2 == second.1 && (best.0 as f64) > search.ratio * second.0 as f64 {
            continue;
        }
        frame.map_points[best.1] = Some(MatchedPoint {
            id: point.id,
            position: point.position,
        });
        frame.outliers[best.1] = false;
        if let (true, Some(angles)) = (search.check_orientation, reference_angles) {
            if let Some(&angle) = angles.get(k) {
                histogram.add(
                    matched.len(),
                    angle,
                    frame.keypoints_undistorted[best.1].angle,
                );
            }
        }
        matched.push(best.1);
    }
    let mut count = matched.len();
    if search.check_orientation && reference_angles.is_some() {
        for k in histogram.inconsistent() {
            frame.map_points[matched[k]] = None;
            count -= 1;
        }
    }
    count
}

/// Matches the last frame's matched points into `current` (whose predicted pose is set), as
/// ORB-SLAM2's motion-model search: window `threshold · s^octave` around the projection, on the
/// last keypoint's level or coarser when the camera moves forward, finer when it moves backward,
/// the neighbouring levels otherwise; distance at most [`TH_HIGH`]; `u_r` agreement for keypoints
/// with depth; rotation-consistency check when `check_orientation`. The last frame's keypoint
/// descriptor stands for the point. Returns the number of matches.
pub fn search_last_frame(
    current: &mut Frame,
    last: &Frame,
    threshold: f64,
    check_orientation: bool,
) -> usize {
    let (Some(tcw), Some(tlw)) = (current.camera_from_world, last.camera_from_world) else {
        return 0;
    };
    let calibration = current.calibration.clone();
    let camera = &calibration.camera;
    let scale_factors = &calibration.pyramid.scale_factors;
    let top_level = scale_factors.len().saturating_sub(1);
    // Camera centre of the current frame in the last frame's coordinates.
    let t_lc = tlw * tcw.inverse();
    let forward = t_lc.translation.vector.z > calibration.baseline;
    let backward = -t_lc.translation.vector.z > calibration.baseline;
    let mut histogram = RotationHistogram::default();
    let mut matched: Vec<(usize, usize)> = Vec::new();
    for (i, m) in last.map_points.iter().enumerate() {
        let Some(m) = m else { continue };
        if last.outliers[i] {
            continue;
        }
        let p = tcw * m.position;
        if p.z <= 0.0 {
            continue;
        }
        let inv_z = 1.0 / p.z;
        let u = camera.fx * p.x * inv_z + camera.cx;
        let v = camera.fy * p.y * inv_z + camera.cy;
        if !calibration.in_bounds(u, v) {
            continue;
        }
        let right_u = u - calibration.bf * inv_z;
        let octave = last.keypoints_undistorted[i].octave;
        let radius = threshold * scale_factors[octave.min(top_level)];
        let levels = if forward {
            (octave, top_level)
        } else if backward {
            (0, octave)
        } else {
            (octave.saturating_sub(1), (octave + 1).min(top_level))
        };
        let descriptor = last.descriptors[i];
        let mut best = (u32::MAX, usize::MAX);
        for idx in current.features_in_area(u, v, radius, levels) {
            if current.map_points[idx].is_some() {
                continue;
            }
            let ur = current.right_u[idx];
            if ur >= 0.0 && (right_u - ur).abs() > radius {
                continue;
            }
            let d = descriptor.distance(&current.descriptors[idx]);
            if d < best.0 {
                best = (d, idx);
            }
        }
        if best.0 <= TH_HIGH {
            current.map_points[best.1] = Some(*m);
            current.outliers[best.1] = false;
            if check_orientation {
                histogram.add(
                    matched.len(),
                    last.keypoints_undistorted[i].angle,
                    current.keypoints_undistorted[best.1].angle,
                );
            }
            matched.push((i, best.1));
        }
    }
    let mut count = matched.len();
    if check_orientation {
        for k in histogram.inconsistent() {
            current.map_points[matched[k].1] = None;
            count -= 1;
        }
    }
    count
}
