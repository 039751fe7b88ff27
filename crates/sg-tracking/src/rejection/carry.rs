//! Carrying a dynamic region the detector missed forward with the object's own flow.
//!
//! When the detector misses a person in a frame, the region of the previous frame is held
//! ([`SegmentationSettings::hold_frames`](super::segment::SegmentationSettings::hold_frames)).
//! A person moves between frames, so the held box is moved by the median flow of the
//! keypoints that were on the person's segmented object in the previous image: the flow the
//! rejection stage has already computed (each current keypoint's partner in the previous
//! image).

use nalgebra::Point2;
use sg_geometry::BoundingBox;

use super::segment::ForegroundModel;
use crate::KeyPoint;

/// Fewest tracks on the previous object needed to move a held box; with fewer the box stays.
pub const MIN_CARRY_TRACKS: usize = 8;

/// `bbox` (a region of the previous image) moved by the median flow, previous image to
/// current, of the keypoints whose partner in the previous image lies inside `bbox` and on
/// one of `previous_objects` (within `radius` pixels of an object cell). Unmoved when fewer
/// than [`MIN_CARRY_TRACKS`] such tracks exist.
pub fn carried_box(
    bbox: &BoundingBox,
    keypoints: &[KeyPoint],
    previous_points: &[Option<Point2<f64>>],
    previous_objects: &[ForegroundModel],
    radius: f64,
) -> BoundingBox {
    let (mut dx, mut dy): (Vec<f64>, Vec<f64>) = keypoints
        .iter()
        .zip(previous_points)
        .filter_map(|(k, p)| {
            let p = (*p)?;
            (bbox.contains(&p)
                && previous_objects
                    .iter()
                    .any(|m| m.overlaps_window(p.x, p.y, radius)))
            .then(|| (k.x - p.x, k.y - p.y))
        })
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .unzip();
    if dx.len() < MIN_CARRY_TRACKS {
        return *bbox;
    }
    let (mx, my) = (median(&mut dx), median(&mut dy));
    BoundingBox {
        x_min: bbox.x_min + mx,
        y_min: bbox.y_min + my,
        x_max: bbox.x_max + mx,
        y_max: bbox.y_max + my,
    }
}

fn median(values: &mut [f64]) -> f64 {
    let middle = values.len() / 2;
    values.select_nth_unstable_by(middle, f64::total_cmp);
    values[middle]
}
