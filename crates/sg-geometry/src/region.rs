//! Axis-aligned image boxes (detections, dynamic regions).

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// An axis-aligned box in pixel coordinates: `x_min <= u < x_max`, `y_min <= v < y_max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox {
    /// Left edge (pixels).
    pub x_min: f64,
    /// Top edge (pixels).
    pub y_min: f64,
    /// Right edge (pixels, exclusive).
    pub x_max: f64,
    /// Bottom edge (pixels, exclusive).
    pub y_max: f64,
}

impl BoundingBox {
    /// A box from its corners (swapped corners are reordered).
    pub fn new(x_min: f64, y_min: f64, x_max: f64, y_max: f64) -> Self {
        Self {
            x_min: x_min.min(x_max),
            y_min: y_min.min(y_max),
            x_max: x_max.max(x_min),
            y_max: y_max.max(y_min),
        }
    }

    /// A box from its top-left corner and size (the layout of detection files).
    pub fn from_xywh(x: f64, y: f64, w: f64, h: f64) -> Self {
        Self::new(x, y, x + w, y + h)
    }

    /// Width in pixels.
    pub fn width(&self) -> f64 {
        self.x_max - self.x_min
    }

    /// Height in pixels.
    pub fn height(&self) -> f64 {
        self.y_max - self.y_min
    }

    /// Area in square pixels.
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }

    /// Centre of the box.
    pub fn centre(&self) -> Point2<f64> {
        Point2::new(
            0.5 * (self.x_min + self.x_max),
            0.5 * (self.y_min + self.y_max),
        )
    }

    /// True when every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.x_min.is_finite()
            && self.y_min.is_finite()
            && self.x_max.is_finite()
            && self.y_max.is_finite()
    }

    /// True when `p` lies inside (left/top edges inclusive, right/bottom exclusive).
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        p.x >= self.x_min && p.x < self.x_max && p.y >= self.y_min && p.y < self.y_max
    }

    /// Intersection box, `None` when the boxes do not overlap.
    pub fn intersection(&self, other: &Self) -> Option<Self> {
        let b = Self {
            x_min: self.x_min.max(other.x_min),
            y_min: self.y_min.max(other.y_min),
            x_max: self.x_max.min(other.x_max),
            y_max: self.y_max.min(other.y_max),
        };
        (b.x_max > b.x_min && b.y_max > b.y_min).then_some(b)
    }

    /// Intersection over union, 0 for disjoint or empty boxes.
    pub fn iou(&self, other: &Self) -> f64 {
        let inter = self.intersection(other).map_or(0.0, |b| b.area());
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }

    /// The box scaled about its centre by `factor` (e.g. 0.6 for the central 60%).
    pub fn scaled_about_centre(&self, factor: f64) -> Self {
        let c = self.centre();
        let (hw, hh) = (0.5 * self.width() * factor, 0.5 * self.height() * factor);
        Self::new(c.x - hw, c.y - hh, c.x + hw, c.y + hh)
    }

    /// The box clipped to an image of `width x height` pixels (`None` if nothing is left).
    pub fn clipped(&self, width: u32, height: u32) -> Option<Self> {
        self.intersection(&Self::new(0.0, 0.0, f64::from(width), f64::from(height)))
    }
}

/// An image region of a dynamic class with its dynamic weight `w` (SG-SLAM.md §2: person 5,
/// chair 2; static classes have 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WeightedRegion {
    /// The region.
    pub bbox: BoundingBox,
    /// Dynamic weight, finite and positive.
    pub weight: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = BoundingBox::from_xywh(0.0, 0.0, 10.0, 10.0);
        let b = BoundingBox::from_xywh(5.0, 0.0, 10.0, 10.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-15);
        assert_eq!(a.iou(&BoundingBox::from_xywh(20.0, 20.0, 1.0, 1.0)), 0.0);
        assert_eq!(a.iou(&a), 1.0);
    }

    #[test]
    fn containment_edges() {
        let a = BoundingBox::new(10.0, 10.0, 20.0, 20.0);
        assert!(a.contains(&Point2::new(10.0, 10.0)));
        assert!(!a.contains(&Point2::new(20.0, 15.0)));
        let c = a.scaled_about_centre(0.6);
        assert!((c.width() - 6.0).abs() < 1e-12 && (c.centre() - a.centre()).norm() < 1e-12);
    }
}
