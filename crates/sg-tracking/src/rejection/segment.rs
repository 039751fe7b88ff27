//! Depth segmentation of dynamic-object boxes (an RGB-D refinement of the fused rule).
//!
//! A detector's box is a coarse proxy of the object: on sg-sim's walking sequences only about
//! a quarter of the keypoints inside a person box lie on the person, and about two thirds of
//! the keypoints on a person move less than one pixel between consecutive frames against the
//! ground-truth static-world prediction (people pause, turn, move slowly or along the epipolar
//! lines), so neither the box nor the epipolar distance alone tells person from background.
//! With depth the person can be cut out of its box: the person is the dominant depth layer in
//! the central part of its box, and a keypoint whose depth lies in that layer is on the person.
//!
//! [`ForegroundModel::estimate`] finds that layer (mode of a depth histogram over the central
//! window, refined by the median of the samples near the mode), then grows the object from the
//! central samples in that layer over a grid of the box: a neighbour joins when its depth is
//! continuous with the cell it is reached from ([`SegmentationSettings::max_depth_step`]) and
//! within the layer. Surfaces at the object's depth that touch it only through a depth jump
//! (a chair back, the wall behind) stay out. [`ForegroundModel::contains`] tests a keypoint
//! against the grown region and its depth against the layer.

use sg_geometry::BoundingBox;

use crate::DepthImage;

/// Settings of the depth segmentation of dynamic boxes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentationSettings {
    /// Segment dynamic boxes by depth in the fused mode (true). When false, or without a
    /// depth image, the fused rule of SG-SLAM.md §2 applies to the whole box.
    pub enabled: bool,
    /// Pixels added on each side of a dynamic box before segmentation, to cover box jitter and
    /// a person's motion between the detector's image and the keypoints (8).
    pub margin: f64,
    /// Half width of the depth layer around the person's depth, metres (0.4: a walking person
    /// with swinging arms and legs is about 0.6-0.8 m deep).
    pub depth_tolerance: f64,
    /// Sampling stride of the depth image inside the central window, pixels (4).
    pub stride: u32,
    /// Fewest valid depth samples for a layer estimate (20); fewer: the box is not segmented.
    pub min_samples: usize,
    /// Largest depth difference between neighbouring grid cells (`stride` pixels apart) of
    /// one object, as a fraction of their depth (0.03: 6 cm at 2 m).
    pub max_depth_step: f64,
    /// Frames a dynamic box is held when the detector misses it in the next frame (1). Held
    /// boxes are only used for segmentation, never as boxes of the current frame's detections.
    pub hold_frames: u32,
}

impl Default for SegmentationSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            margin: 8.0,
            depth_tolerance: 0.4,
            stride: 4,
            min_samples: 20,
            max_depth_step: 0.03,
            hold_frames: 1,
        }
    }
}

/// The depth layer of one dynamic object in its box.
#[derive(Debug, Clone, PartialEq)]
pub struct ForegroundModel {
    /// The (dilated) box, raw pixels.
    pub bbox: BoundingBox,
    /// The object's depth, metres.
    pub depth: f64,
    /// Half width of the layer, metres.
    pub tolerance: f64,
    /// Grid origin (pixel of cell (0, 0)) and stride.
    origin: (i64, i64),
    stride: i64,
    /// Grid size in cells.
    cells: (usize, usize),
    /// Cells of the grown object, row-major.
    region: Vec<bool>,
}

impl ForegroundModel {
    /// Estimates the dominant depth layer of the central window of `bbox` (the middle half of
    /// its width, 10-90% of its height) in `depth` (raw units, `metres = raw / depth_factor`).
    /// `None` when the window has fewer than `settings.min_samples` valid samples.
    pub fn estimate(
        bbox: &BoundingBox,
        depth: &DepthImage,
        depth_factor: f64,
        settings: &SegmentationSettings,
    ) -> Option<Self> {
        if !(bbox.is_finite() && depth_factor.is_finite() && depth_factor > 0.0) {
            return None;
        }
        let w = f64::from(depth.width());
        let h = f64::from(depth.height());
        let x0 = (bbox.x_min + 0.25 * bbox.width()).clamp(0.0, w - 1.0);
        let x1 = (bbox.x_max - 0.25 * bbox.width()).clamp(0.0, w - 1.0);
        let y0 = (bbox.y_min + 0.1 * bbox.height()).clamp(0.0, h - 1.0);
        let y1 = (bbox.y_max - 0.1 * bbox.height()).clamp(0.0, h - 1.0);
        let stride = settings.stride.max(1) as usize;
        let mut samples = Vec::new();
        for v in (y0.round() as i64..=y1.round() as i64).step_by(stride) {
            for u in (x0.round() as i64..=x1.round() as i64).step_by(stride) {
                if let Some(raw) = depth.get(u, v).filter(|&r| r > 0) {
                    samples.push(f64::from(raw) / depth_factor);
                }
            }
        }
        if samples.len() < settings.min_samples.max(1) {
            return None;
        }
        // Mode of a 10 cm histogram, then the median of the samples within the tolerance.
        const BIN: f64 = 0.1;
        let max_depth = samples.iter().copied().fold(0.0, f64::max);
        let bins = (max_depth / BIN).floor() as usize + 1;
        let mut histogram = vec![0usize; bins];
        for &z in &samples {
            histogram[((z / BIN).floor() as usize).min(bins - 1)] += 1;
        }
        // Smooth over three bins so a layer split across a bin edge still wins.
        let score = |i: usize| {
            histogram[i]
                + i.checked_sub(1).map_or(0, |j| histogram[j])
                + histogram.get(i + 1).copied().unwrap_or(0)
        };
        let mode_bin = (0..bins).max_by_key(|&i| (score(i), std::cmp::Reverse(i)))?;
        let mode = (mode_bin as f64 + 0.5) * BIN;
        let mut near: Vec<f64> = samples
            .into_iter()
            .filter(|z| (z - mode).abs() <= settings.depth_tolerance)
            .collect();
        if near.is_empty() {
            return None;
        }
        near.sort_by(f64::total_cmp);
        let layer_depth = near[near.len() / 2];
        let tolerance = settings.depth_tolerance;

        // Region growing over a grid of the box, seeded by the central samples in the layer.
        let stride_i = stride as i64;
        let gx0 = bbox.x_min.max(0.0).round() as i64;
        let gy0 = bbox.y_min.max(0.0).round() as i64;
        let gx1 = bbox.x_max.min(w - 1.0).round() as i64;
        let gy1 = bbox.y_max.min(h - 1.0).round() as i64;
        if gx1 < gx0 || gy1 < gy0 {
            return None;
        }
        let nx = ((gx1 - gx0) / stride_i + 1) as usize;
        let ny = ((gy1 - gy0) / stride_i + 1) as usize;
        let cell_depth: Vec<f64> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| {
                depth
                    .get(gx0 + i as i64 * stride_i, gy0 + j as i64 * stride_i)
                    .filter(|&r| r > 0)
                    .map_or(f64::NAN, |r| f64::from(r) / depth_factor)
            })
            .collect();
        let in_layer = |z: f64| (z - layer_depth).abs() <= tolerance;
        let seed_tolerance = 0.5 * tolerance;
        let mut region = vec![false; nx * ny];
        let mut queue = std::collections::VecDeque::new();
        for j in 0..ny {
            for i in 0..nx {
                let (u, v) = (
                    (gx0 + i as i64 * stride_i) as f64,
                    (gy0 + j as i64 * stride_i) as f64,
                );
                let z = cell_depth[j * nx + i];
                if u >= x0
                    && u <= x1
                    && v >= y0
                    && v <= y1
                    && (z - layer_depth).abs() <= seed_tolerance
                {
                    region[j * nx + i] = true;
                    queue.push_back((i, j));
                }
            }
        }
        while let Some((i, j)) = queue.pop_front() {
            let z = cell_depth[j * nx + i];
            let neighbours = [
                (i.wrapping_sub(1), j),
                (i + 1, j),
                (i, j.wrapping_sub(1)),
                (i, j + 1),
            ];
            for (a, b) in neighbours {
                if a >= nx || b >= ny || region[b * nx + a] {
                    continue;
                }
                let zn = cell_depth[b * nx + a];
                if zn.is_finite() && in_layer(zn) && (zn - z).abs() <= settings.max_depth_step * z {
                    region[b * nx + a] = true;
                    queue.push_back((a, b));
                }
            }
        }
        Some(Self {
            bbox: *bbox,
            depth: layer_depth,
            tolerance,
            origin: (gx0, gy0),
            stride: stride_i,
            cells: (nx, ny),
            region,
        })
    }

    /// Fraction of the box's grid cells in the grown object.
    pub fn fill(&self) -> f64 {
        if self.region.is_empty() {
            0.0
        } else {
            self.region.iter().filter(|&&r| r).count() as f64 / self.region.len() as f64
        }
    }

    /// True when a cell of the grown object lies in the square of half side `radius` around
    /// pixel `(x, y)` (for instance an optical-flow window straddling the object).
    pub fn overlaps_window(&self, x: f64, y: f64, radius: f64) -> bool {
        if !(x.is_finite() && y.is_finite() && radius.is_finite()) {
            return false;
        }
        let s = self.stride as f64;
        let (nx, ny) = (self.cells.0 as i64, self.cells.1 as i64);
        let i0 = (((x - radius) - self.origin.0 as f64) / s).ceil().max(0.0) as i64;
        let i1 = (((x + radius) - self.origin.0 as f64) / s).floor() as i64;
        let j0 = (((y - radius) - self.origin.1 as f64) / s).ceil().max(0.0) as i64;
        let j1 = (((y + radius) - self.origin.1 as f64) / s).floor() as i64;
        (j0..=j1.min(ny - 1))
            .any(|j| (i0..=i1.min(nx - 1)).any(|i| self.region[(j * nx + i) as usize]))
    }

    /// True when pixel `(x, y)` is inside the box, next to a cell of the grown object (the
    /// nearest cell or one of its 8 neighbours), and its depth (metres) lies in the layer.
    pub fn contains(&self, x: f64, y: f64, depth_metres: f64) -> bool {
        if !(self.bbox.contains(&nalgebra::Point2::new(x, y))
            && (depth_metres - self.depth).abs() <= self.tolerance)
        {
            return false;
        }
        let i = ((x - self.origin.0 as f64) / self.stride as f64).round() as i64;
        let j = ((y - self.origin.1 as f64) / self.stride as f64).round() as i64;
        let (nx, ny) = (self.cells.0 as i64, self.cells.1 as i64);
        (-1..=1).any(|dj| {
            (-1..=1).any(|di| {
                let (a, b) = (i + di, j + dj);
                a >= 0 && b >= 0 && a < nx && b < ny && self.region[(b * nx + a) as usize]
            })
        })
    }
}

/// `bbox` grown by `margin` pixels on each side.
pub fn dilate(bbox: &BoundingBox, margin: f64) -> BoundingBox {
    BoundingBox::new(
        bbox.x_min - margin,
        bbox.y_min - margin,
        bbox.x_max + margin,
        bbox.y_max + margin,
    )
}

/// Intersection over union of two boxes (0 when disjoint or degenerate).
pub fn iou(a: &BoundingBox, b: &BoundingBox) -> f64 {
    let Some(i) = a.intersection(b) else {
        return 0.0;
    };
    let union = a.area() + b.area() - i.area();
    if union > 0.0 {
        i.area() / union
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_image(width: u32, height: u32, f: impl Fn(u32, u32) -> u16) -> DepthImage {
        let data = (0..height)
            .flat_map(|v| (0..width).map(move |u| (u, v)))
            .map(|(u, v)| f(u, v))
            .collect();
        DepthImage::new(width, height, data).unwrap()
    }

    #[test]
    fn finds_the_person_layer_in_front_of_a_wall() {
        // Wall at 4 m, a 'person' column at 2 m covering the middle third of the box.
        let depth = depth_image(
            200,
            200,
            |u, _| if (80..120).contains(&u) { 10000 } else { 20000 },
        );
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        assert!(model.contains(100.0, 100.0, 2.1));
        assert!(!model.contains(50.0, 100.0, 4.0));
        assert!(!model.contains(170.0, 100.0, 2.0), "outside the box");
    }

    #[test]
    fn a_surface_at_the_same_depth_behind_a_gap_is_not_the_object() {
        // Person column at 2 m, a 'chair back' at 2.1 m separated from it by the wall (4 m).
        let depth = depth_image(200, 200, |u, _| match u {
            80..=119 => 10000,
            140..=150 => 10500,
            _ => 20000,
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!(model.contains(100.0, 60.0, 2.0));
        assert!(
            !model.contains(146.0, 60.0, 2.1),
            "separated by a depth jump"
        );
        assert!(
            model.overlaps_window(126.0, 60.0, 10.5),
            "window reaches the cell at u = 116"
        );
        assert!(!model.overlaps_window(135.0, 60.0, 10.0));
        // The person column is a third of the box width and 100% of its height.
        assert!(
            (model.fill() - 40.0 / 121.0).abs() < 0.05,
            "{}",
            model.fill()
        );
    }

    #[test]
    fn no_valid_depth_gives_no_model() {
        let depth = depth_image(64, 64, |_, _| 0);
        let bbox = BoundingBox::new(0.0, 0.0, 63.0, 63.0);
        assert!(
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .is_none()
        );
        let bad = BoundingBox::new(f64::NAN, 0.0, 10.0, 10.0);
        assert!(
            ForegroundModel::estimate(&bad, &depth, 5000.0, &SegmentationSettings::default())
                .is_none()
        );
    }

    #[test]
    fn iou_of_known_boxes() {
        let a = BoundingBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BoundingBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((iou(&a, &b) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(iou(&a, &BoundingBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
    }
}
