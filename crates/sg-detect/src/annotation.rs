//! [`AnnotationDetector`]: detections stored in an sg-dataset annotation file.
//!
//! For synthetic sequences (sg-sim writes `annotations.json` with exact boxes) and for users who
//! run any other detector offline. The file is read through sg-dataset's
//! [`Annotations`](sg_dataset::Annotations) (one parser for the format, owned there); frames are
//! found by the input's timestamp (nearest within `sg_dataset::annotations::TIMESTAMP_TOLERANCE`);
//! a frame missing from the file has no detections.
//!
//! The class table is VOC-20 by default; class names of the file that are not in the table
//! (say `cup` from a COCO detector run offline) are appended to it with default flags (static,
//! weight 1), so every box keeps its label and a stable class id.
//!
//! ```
//! use sg_dataset::{AnnotatedBox, Annotations};
//! use sg_detect::{AnnotationDetector, DetectionInput, Detector, RgbImage};
//!
//! let mut annotations = Annotations::new(64, 48);
//! let person = AnnotatedBox {
//!     class: "person".into(), score: 1.0, x: 1.0, y: 2.0, w: 10.0, h: 20.0,
//!     instance_id: Some(4), visible_fraction: None,
//! };
//! annotations.insert(0.5, vec![person]).unwrap();
//! let mut detector = AnnotationDetector::new(annotations, sg_detect::ClassTable::voc()).unwrap();
//! let image = RgbImage::new(64, 48);
//! let found = detector.detect(&DetectionInput::new(0, 0.5, &image)).unwrap();
//! assert_eq!(found[0].instance_id, Some(4));
//! assert!(detector.detect(&DetectionInput::new(1, 0.6, &image)).unwrap().is_empty());
//! ```

use std::path::{Path, PathBuf};

use sg_dataset::Annotations;

use crate::classes::ClassInfo;
use crate::{BoundingBox, ClassTable, DetectError, Detection, DetectionInput, Detector, ErrorKind};

/// A [`Detector`] that returns the boxes stored for each frame in an annotation file.
#[derive(Debug, Clone)]
pub struct AnnotationDetector {
    annotations: Annotations,
    classes: ClassTable,
    score_threshold: f32,
    source: Option<PathBuf>,
}

impl AnnotationDetector {
    /// Reads an annotation file (`annotations.json`) with the VOC class table.
    pub fn open(path: &Path) -> Result<Self, DetectError> {
        Self::open_with_classes(path, ClassTable::voc())
    }

    /// Reads an annotation file with a given class table (extended by the file's other names).
    pub fn open_with_classes(path: &Path, classes: ClassTable) -> Result<Self, DetectError> {
        let annotations = Annotations::read(path).map_err(|e| DetectError::InvalidConfig {
            source_name: Some(path.to_path_buf()),
            reason: format!("cannot read the annotation file: {e}"),
        })?;
        let mut detector = Self::new(annotations, classes)?;
        detector.source = Some(path.to_path_buf());
        Ok(detector)
    }

    /// Wraps loaded annotations; class names not in `classes` are appended to it.
    pub fn new(annotations: Annotations, classes: ClassTable) -> Result<Self, DetectError> {
        let mut infos: Vec<ClassInfo> = classes.iter().cloned().collect();
        let mut extended = false;
        for frame in annotations.frames() {
            for b in &frame.detections {
                if classes.id_of(&b.class).is_none()
                    && !infos
                        .iter()
                        .any(|c| c.name == crate::canonical_name(&b.class))
                {
                    infos.push(ClassInfo::with_defaults(&b.class));
                    extended = true;
                }
            }
        }
        let classes = if extended {
            let names: Vec<String> = infos.iter().map(|c| c.model_name.clone()).collect();
            let mut table = ClassTable::from_names(&names)?;
            for info in &infos {
                table.set_dynamic(&info.name, info.dynamic, info.dynamic_weight)?;
            }
            table
        } else {
            classes
        };
        Ok(Self {
            annotations,
            classes,
            score_threshold: 0.0,
            source: None,
        })
    }

    /// Only boxes with a score at least `threshold` are returned (default 0: all).
    pub fn with_score_threshold(mut self, threshold: f32) -> Self {
        self.score_threshold = threshold;
        self
    }

    /// The annotations.
    pub fn annotations(&self) -> &Annotations {
        &self.annotations
    }
}

impl Detector for AnnotationDetector {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        let (width, height) = input.image.dimensions();
        if (width, height) != (self.annotations.image_width, self.annotations.image_height) {
            return Err(DetectError::custom(
                ErrorKind::InvalidInput,
                format!(
                    "frame {} is {width}x{height} but the annotations{} are for {}x{} images",
                    input.frame_id,
                    self.source
                        .as_ref()
                        .map(|p| format!(" {}", p.display()))
                        .unwrap_or_default(),
                    self.annotations.image_width,
                    self.annotations.image_height
                ),
            ));
        }
        let mut detections: Vec<Detection> = self
            .annotations
            .detections_at(input.timestamp)
            .iter()
            .filter(|b| b.score as f32 >= self.score_threshold)
            .filter_map(|b| {
                // Every name is in the table (extended in `new`).
                let class_id = self.classes.id_of(&b.class)?;
                let label = self.classes.name(class_id)?.to_string();
                Some(Detection {
                    class_id,
                    label,
                    score: b.score as f32,
                    bbox: BoundingBox::new(b.x, b.y, b.w, b.h),
                    instance_id: b.instance_id,
                })
            })
            .collect();
        detections.sort_by(|a, b| b.score.total_cmp(&a.score));
        Ok(detections)
    }

    fn classes(&self) -> &ClassTable {
        &self.classes
    }

    fn name(&self) -> String {
        match &self.source {
            Some(path) => format!("annotations:{}", path.display()),
            None => "annotations".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sg_dataset::AnnotatedBox;

    fn boxed(class: &str, score: f64, x: f64) -> AnnotatedBox {
        AnnotatedBox {
            class: class.into(),
            score,
            x,
            y: 10.0,
            w: 30.0,
            h: 40.0,
            instance_id: None,
            visible_fraction: None,
        }
    }

    #[test]
    fn returns_exactly_the_boxes_of_the_frame_with_voc_ids() {
        let mut annotations = Annotations::new(640, 480);
        annotations
            .insert(
                1305031102.175304,
                vec![boxed("chair", 0.6, 5.0), boxed("person", 0.9, 100.0)],
            )
            .unwrap();
        annotations
            .insert(1305031102.211214, vec![boxed("tvmonitor", 0.8, 7.0)])
            .unwrap();
        annotations.insert(1305031102.243211, vec![]).unwrap();
        let mut detector = AnnotationDetector::new(annotations, ClassTable::voc()).unwrap();
        let image = image::RgbImage::new(640, 480);
        let first = detector
            .detect(&DetectionInput::new(0, 1305031102.175304, &image))
            .unwrap();
        assert_eq!(first.len(), 2);
        assert_eq!((first[0].label.as_str(), first[0].class_id), ("person", 14));
        assert_eq!(first[0].bbox, BoundingBox::new(100.0, 10.0, 30.0, 40.0));
        assert_eq!((first[1].label.as_str(), first[1].class_id), ("chair", 8));
        let second = detector
            .detect(&DetectionInput::new(1, 1305031102.211214, &image))
            .unwrap();
        assert_eq!(second.len(), 1);
        assert_eq!(second[0].class_id, 19);
        // Empty frame, missing frame, and a timestamp off by more than the tolerance.
        for t in [1305031102.243211, 1305031103.0, 1305031102.1755] {
            assert!(
                detector
                    .detect(&DetectionInput::new(2, t, &image))
                    .unwrap()
                    .is_empty(),
                "{t}"
            );
        }
    }

    #[test]
    fn unknown_classes_extend_the_table_and_coco_names_map_to_voc() {
        let mut annotations = Annotations::new(64, 48);
        annotations
            .insert(
                1.0,
                vec![
                    boxed("cup", 0.5, 0.0),
                    boxed("tv", 0.7, 1.0),
                    boxed("couch", 0.2, 2.0),
                ],
            )
            .unwrap();
        let mut detector = AnnotationDetector::new(annotations, ClassTable::voc())
            .unwrap()
            .with_score_threshold(0.3);
        assert_eq!(detector.classes().len(), 21);
        assert_eq!(detector.classes().name(20), Some("cup"));
        let image = image::RgbImage::new(64, 48);
        let found = detector
            .detect(&DetectionInput::new(0, 1.0, &image))
            .unwrap();
        let labels: Vec<&str> = found.iter().map(|d| d.label.as_str()).collect();
        assert_eq!(labels, vec!["tvmonitor", "cup"]);
        assert_eq!(found[1].class_id, 20);
    }

    #[test]
    fn a_frame_of_the_wrong_size_is_an_invalid_input() {
        let mut detector =
            AnnotationDetector::new(Annotations::new(640, 480), ClassTable::voc()).unwrap();
        let image = image::RgbImage::new(320, 240);
        let err = detector
            .detect(&DetectionInput::new(3, 0.0, &image))
            .unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidInput);
        assert!(err.to_string().contains("640x480"), "{err}");
    }

    #[test]
    fn files_are_read_through_sg_dataset_with_located_errors() {
        let dir = sg_testdata::scratch_dir("sg-detect-annotation-file");
        let path = dir.join("annotations.json");
        let mut annotations = Annotations::new(64, 48);
        annotations
            .insert(2.5, vec![boxed("person", 1.0, 3.0)])
            .unwrap();
        annotations.write(&path).unwrap();
        let mut detector = AnnotationDetector::open(&path).unwrap();
        let image = image::RgbImage::new(64, 48);
        assert_eq!(
            detector
                .detect(&DetectionInput::new(0, 2.5, &image))
                .unwrap()
                .len(),
            1
        );
        std::fs::write(&path, "{\"format\": \"sg-annotations\", \"version\": 2}").unwrap();
        let err = AnnotationDetector::open(&path).unwrap_err();
        assert!(err.to_string().contains("annotations.json"), "{err}");
    }
}
