//! [`Detection`], [`BoundingBox`], the [`Detector`] trait and its input [`DetectionInput`].
//!
//! # For users
//!
//! Anything that implements [`Detector`] can be boxed (`Box<dyn Detector>`), lent (`&mut D`) or
//! moved into a [`DetectionWorker`](crate::DetectionWorker):
//!
//! ```
//! use sg_detect::{ClassTable, DetectError, Detection, DetectionInput, Detector, RgbImage};
//!
//! fn count_people(detector: &mut dyn Detector, image: &RgbImage) -> Result<usize, DetectError> {
//!     let detections = detector.detect(&DetectionInput::new(0, 0.0, image))?;
//!     Ok(detections.iter().filter(|d| d.label == "person").count())
//! }
//! ```
//!
//! # For implementors
//!
//! `detect` takes `&mut self`, so a backend owns its scratch buffers and network state; it is
//! fallible, and errors carry an [`ErrorKind`](crate::ErrorKind) (use [`DetectError::custom`] for
//! your own error type). Boxes are in source-image pixels, whatever size the network ran at.
//!
//! ```
//! use sg_detect::{BoundingBox, ClassTable, DetectError, Detection, DetectionInput, Detector};
//!
//! /// Reports one full-image "person" on every frame.
//! struct EverythingIsAPerson { classes: ClassTable }
//!
//! impl Detector for EverythingIsAPerson {
//!     fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
//!         let (w, h) = input.image.dimensions();
//!         let id = self.classes.id_of("person").expect("VOC has person");
//!         Ok(vec![Detection::new(id, "person", 1.0, BoundingBox::new(0.0, 0.0, w as f64, h as f64))])
//!     }
//!     fn classes(&self) -> &ClassTable { &self.classes }
//! }
//!
//! let mut detector = EverythingIsAPerson { classes: ClassTable::voc() };
//! let image = sg_detect::RgbImage::new(64, 48);
//! let found = detector.detect(&DetectionInput::new(7, 0.5, &image)).unwrap();
//! assert_eq!(found[0].bbox.width, 64.0);
//! ```

use image::RgbImage;

use crate::{ClassTable, DetectError};

/// An axis-aligned box in source-image pixels: top-left corner `(x, y)` and size.
///
/// Pixel convention: `x` grows to the right, `y` downwards; a box may extend past the image
/// border (networks predict such boxes; they are kept as predicted, not clipped).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoundingBox {
    /// Left edge (pixels).
    pub x: f64,
    /// Top edge (pixels).
    pub y: f64,
    /// Width (pixels, >= 0).
    pub width: f64,
    /// Height (pixels, >= 0).
    pub height: f64,
}

impl BoundingBox {
    /// A box from its top-left corner and size.
    pub fn new(x: f64, y: f64, width: f64, height: f64) -> Self {
        Self {
            x,
            y,
            width,
            height,
        }
    }

    /// A box from its centre and size.
    pub fn from_center(cx: f64, cy: f64, width: f64, height: f64) -> Self {
        Self::new(cx - 0.5 * width, cy - 0.5 * height, width, height)
    }

    /// Right edge `x + width`.
    pub fn right(&self) -> f64 {
        self.x + self.width
    }

    /// Bottom edge `y + height`.
    pub fn bottom(&self) -> f64 {
        self.y + self.height
    }

    /// Centre `(x + w/2, y + h/2)`.
    pub fn center(&self) -> (f64, f64) {
        (self.x + 0.5 * self.width, self.y + 0.5 * self.height)
    }

    /// Area `w * h` (0 for degenerate boxes).
    pub fn area(&self) -> f64 {
        self.width.max(0.0) * self.height.max(0.0)
    }

    /// Whether the pixel position `(u, v)` lies inside (edges included).
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= self.x && u <= self.right() && v >= self.y && v <= self.bottom()
    }

    /// Area of the intersection with `other` (0 when disjoint).
    pub fn intersection_area(&self, other: &BoundingBox) -> f64 {
        let w = self.right().min(other.right()) - self.x.max(other.x);
        let h = self.bottom().min(other.bottom()) - self.y.max(other.y);
        if w <= 0.0 || h <= 0.0 {
            0.0
        } else {
            w * h
        }
    }

    /// Intersection over union, `|A ∩ B| / |A ∪ B|`, in [0, 1] (0 when both are empty).
    pub fn iou(&self, other: &BoundingBox) -> f64 {
        let inter = self.intersection_area(other);
        let union = self.area() + other.area() - inter;
        if union <= 0.0 {
            0.0
        } else {
            inter / union
        }
    }

    /// Whether all four numbers are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite()
            && self.y.is_finite()
            && self.width.is_finite()
            && self.height.is_finite()
    }
}

/// One detected object in one image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// Index into the detector's [`ClassTable`].
    pub class_id: usize,
    /// Class name in the system vocabulary (PASCAL VOC names where a VOC class exists).
    pub label: String,
    /// Confidence in [0, 1].
    pub score: f32,
    /// Box in source-image pixels.
    pub bbox: BoundingBox,
    /// Identity of the object across frames, when the source knows it (annotation files,
    /// simulators); `None` for CNN detectors.
    pub instance_id: Option<u32>,
}

impl Detection {
    /// A detection without instance id.
    pub fn new(class_id: usize, label: impl Into<String>, score: f32, bbox: BoundingBox) -> Self {
        Self {
            class_id,
            label: label.into(),
            score,
            bbox,
            instance_id: None,
        }
    }
}

/// What a [`Detector`] is given: the frame's id and timestamp, and its colour image.
///
/// The id and timestamp let file-backed detectors (the
/// [`AnnotationDetector`](crate::AnnotationDetector)) find the frame; CNN backends use only the
/// image.
#[derive(Debug, Clone, Copy)]
pub struct DetectionInput<'a> {
    /// Frame number in the sequence.
    pub frame_id: u64,
    /// Capture time in seconds (the RGB timestamp of `rgb.txt` for TUM sequences).
    pub timestamp: f64,
    /// The colour image, 8-bit RGB.
    pub image: &'a RgbImage,
}

impl<'a> DetectionInput<'a> {
    /// Bundles a frame's id, timestamp and image.
    pub fn new(frame_id: u64, timestamp: f64, image: &'a RgbImage) -> Self {
        Self {
            frame_id,
            timestamp,
            image,
        }
    }
}

/// An object detector: image in, boxes out.
///
/// Object-safe and `Send`, so it can be boxed and moved into the detection thread. Methods take
/// `&mut self` and are fallible; see the [module docs](self) for examples.
pub trait Detector: Send {
    /// Detects objects in one frame. Boxes are in source-image pixels; the order is by
    /// decreasing score.
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError>;

    /// The classes this detector reports (`Detection::class_id` indexes this table).
    fn classes(&self) -> &ClassTable;

    /// A short human-readable name of the backend and model, for logs.
    fn name(&self) -> String {
        "detector".to_string()
    }

    /// What the detector found suspicious about itself when it was loaded (e.g. NaN outputs
    /// from damaged weights); empty when nothing.
    fn warnings(&self) -> Vec<String> {
        Vec::new()
    }
}

impl<T: Detector + ?Sized> Detector for &mut T {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        (**self).detect(input)
    }

    fn classes(&self) -> &ClassTable {
        (**self).classes()
    }

    fn name(&self) -> String {
        (**self).name()
    }

    fn warnings(&self) -> Vec<String> {
        (**self).warnings()
    }
}

impl<T: Detector + ?Sized> Detector for Box<T> {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        (**self).detect(input)
    }

    fn classes(&self) -> &ClassTable {
        (**self).classes()
    }

    fn name(&self) -> String {
        (**self).name()
    }

    fn warnings(&self) -> Vec<String> {
        (**self).warnings()
    }
}

/// Greedy non-maximum suppression, as OpenCV's `dnn::NMSBoxes` does it: candidates are visited
/// by decreasing score (ties keep their input order) and a candidate is kept when its IoU with
/// every already kept box is at most `iou_threshold`. With `per_class`, boxes of different
/// classes never suppress each other.
///
/// Returns the kept detections by decreasing score. Candidates with a NaN score are dropped.
pub fn non_maximum_suppression(
    mut candidates: Vec<Detection>,
    iou_threshold: f64,
    per_class: bool,
) -> Vec<Detection> {
    candidates.retain(|d| !d.score.is_nan());
    // Stable sort: equal scores keep their input order, like OpenCV's stable_sort.
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Detection> = Vec::with_capacity(candidates.len());
    for candidate in candidates {
        let suppressed = kept.iter().any(|k| {
            (!per_class || k.class_id == candidate.class_id)
                && k.bbox.iou(&candidate.bbox) > iou_threshold
        });
        if !suppressed {
            kept.push(candidate);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(class_id: usize, score: f32, x: f64, y: f64, w: f64, h: f64) -> Detection {
        Detection::new(
            class_id,
            format!("c{class_id}"),
            score,
            BoundingBox::new(x, y, w, h),
        )
    }

    #[test]
    fn iou_of_known_boxes() {
        let a = BoundingBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BoundingBox::new(5.0, 0.0, 10.0, 10.0);
        // intersection 50, union 150
        assert!((a.iou(&b) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(a.iou(&a), 1.0);
        let far = BoundingBox::new(20.0, 20.0, 1.0, 1.0);
        assert_eq!(a.iou(&far), 0.0);
        let empty = BoundingBox::new(0.0, 0.0, 0.0, 0.0);
        assert_eq!(empty.iou(&empty), 0.0);
    }

    #[test]
    fn nms_suppresses_overlaps_of_the_same_class_only() {
        let candidates = vec![
            det(0, 0.5, 1.0, 0.0, 10.0, 10.0), // IoU 0.818 with the 0.9 box: suppressed
            det(0, 0.9, 0.0, 0.0, 10.0, 10.0),
            det(1, 0.7, 0.0, 0.0, 10.0, 10.0), // other class: kept
            det(0, 0.4, 5.0, 0.0, 10.0, 10.0), // IoU 1/3 with the 0.9 box: kept at 0.45
        ];
        let kept = non_maximum_suppression(candidates.clone(), 0.45, true);
        let scores: Vec<f32> = kept.iter().map(|d| d.score).collect();
        assert_eq!(scores, vec![0.9, 0.7, 0.4]);
        let kept_any = non_maximum_suppression(candidates, 0.45, false);
        let scores: Vec<f32> = kept_any.iter().map(|d| d.score).collect();
        assert_eq!(scores, vec![0.9, 0.4]);
    }

    #[test]
    fn nms_drops_nan_scores() {
        let kept = non_maximum_suppression(vec![det(0, f32::NAN, 0.0, 0.0, 1.0, 1.0)], 0.5, true);
        assert!(kept.is_empty());
    }
}
