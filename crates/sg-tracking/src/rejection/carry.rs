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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rejection::segment::SegmentationSettings;
    use crate::DepthImage;

    fn keypoint(x: f64, y: f64) -> KeyPoint {
        KeyPoint {
            x,
            y,
            angle: 0.0,
            octave: 0,
            response: 0.0,
        }
    }

    /// A person column at 2 m (x 80-120, y 30-170) in front of a wall at 4 m, and its model.
    fn person() -> (BoundingBox, ForegroundModel) {
        let (w, h) = (200u32, 200u32);
        let data = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .map(|(u, v)| {
                if (80..120).contains(&u) && (30..=170).contains(&v) {
                    10000
                } else {
                    20000
                }
            })
            .collect();
        let depth = DepthImage::new(w, h, data).expect("depth");
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .expect("model");
        (bbox, model)
    }

    #[test]
    fn a_held_box_moves_with_the_flow_of_its_object_not_the_background() {
        let (bbox, model) = person();
        let mut keypoints = Vec::new();
        let mut previous = Vec::new();
        // Ten tracks on the person moved by (+6, -2); twenty background tracks inside the box
        // that did not move (a static camera).
        for k in 0..10 {
            let p = Point2::new(90.0 + 2.0 * k as f64, 60.0 + 8.0 * k as f64);
            previous.push(Some(p));
            keypoints.push(keypoint(p.x + 6.0, p.y - 2.0));
        }
        for k in 0..20 {
            let p = Point2::new(45.0 + (k % 2) as f64 * 100.0, 30.0 + 7.0 * k as f64);
            previous.push(Some(p));
            keypoints.push(keypoint(p.x, p.y));
        }
        previous.push(None);
        keypoints.push(keypoint(100.0, 100.0));
        let moved = carried_box(&bbox, &keypoints, &previous, &[model], 4.0);
        assert_eq!(
            (moved.x_min, moved.y_min, moved.x_max, moved.y_max),
            (
                bbox.x_min + 6.0,
                bbox.y_min - 2.0,
                bbox.x_max + 6.0,
                bbox.y_max - 2.0
            )
        );
    }

    #[test]
    fn a_held_box_with_too_few_object_tracks_stays() {
        let (bbox, model) = person();
        let previous: Vec<_> = (0..MIN_CARRY_TRACKS - 1)
            .map(|k| Some(Point2::new(100.0, 40.0 + 10.0 * k as f64)))
            .collect();
        let keypoints: Vec<_> = previous
            .iter()
            .map(|p| keypoint(p.unwrap().x + 9.0, p.unwrap().y))
            .collect();
        assert_eq!(
            carried_box(&bbox, &keypoints, &previous, &[model], 4.0),
            bbox
        );
    }
}
